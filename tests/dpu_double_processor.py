"""A test double FrameProcessor: reports the brightest pixel as the NSO (no real DPU logic)."""

from __future__ import annotations

import numpy as np

from dpu_interfaces.protocol import DpuMode, LockState, Nso, Telemetry


class BrightestPixelProcessor:
    """Telemetry with one NSO at the brightest pixel; counts its resets."""

    def __init__(self) -> None:
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def process(self, frame_id: int, image: np.ndarray, t_mid_ns: int) -> Telemetry:
        y, x = np.unravel_index(int(np.argmax(image)), image.shape)
        return Telemetry(
            frame_id=frame_id,
            t_mid_ns=t_mid_ns,
            exposure_time_us=1000,
            gain_e_per_dn=1.0,
            mode=DpuMode.TRACK,
            lock_state=LockState.NSO_LOCKED,
            q_CN=(0.0, 0.0, 0.0, 1.0),
            q_valid=False,
            nsos=(Nso(float(x), float(y), float(image[y, x]), 1.0, 10.0),),
        )


def make_processor() -> BrightestPixelProcessor:
    return BrightestPixelProcessor()


class SlowProcessor(BrightestPixelProcessor):
    """As BrightestPixelProcessor, but each frame takes ``delay_s`` (a busy DPU)."""

    def __init__(self, delay_s: float) -> None:
        super().__init__()
        self.delay_s = delay_s

    def process(self, frame_id: int, image: np.ndarray, t_mid_ns: int) -> Telemetry:
        import time

        time.sleep(self.delay_s)
        return super().process(frame_id, image, t_mid_ns)


def make_slow_processor() -> SlowProcessor:
    """1.5 s per frame: three times the 0.5 s watchdog of the busy-DPU test."""
    return SlowProcessor(1.5)
