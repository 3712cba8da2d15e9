"""Automatic shutter (exposure) control law of the navigation camera.

A multiplicative (log-domain proportional) controller on the brightest object in the ROI:
the exposure for frame k+1 is

    t_{k+1} = clip(t_k · clip(target / m_k, 1/max_step, max_step), t_min, t_max)

where ``m_k`` is the brightest-pixel signal above bias as a fraction of the ADC's full scale
and ``target`` the level to hold it at (default 0.5, leaving 6 dB of headroom for the
frame-to-frame brightening of a fly-by). A saturated frame says only "too bright by an
unknown factor", so it cuts the exposure by ``saturation_cut`` instead. Working in the log of
the exposure makes the loop's step response the same at 10⁻⁵ s and at 1 s, which a 10⁴×
brightness range over the fly-by needs.

Assumptions and limitations: the camera responds linearly below saturation and the
brightness changes by less than ``max_step``× per frame once tracked; the law holds the peak,
not the mean (the nucleus must not saturate; faint coma is allowed to sink into the noise).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["AutoShutter"]


@dataclass(frozen=True, slots=True)
class AutoShutter:
    t_min_s: float = 1e-5
    t_max_s: float = 1.0
    target_fraction: float = 0.5
    saturation_fraction: float = 0.98  # m_k at or above this counts as saturated
    saturation_cut: float = 8.0
    max_step: float = 4.0

    def __post_init__(self) -> None:
        if not 0 < self.t_min_s < self.t_max_s:
            raise ValueError(
                f"AutoShutter expected 0 < t_min_s < t_max_s; got {self.t_min_s}, {self.t_max_s}"
            )
        if not 0 < self.target_fraction < self.saturation_fraction <= 1:
            raise ValueError(
                "AutoShutter expected 0 < target_fraction < saturation_fraction <= 1; got "
                f"{self.target_fraction}, {self.saturation_fraction}"
            )

    def next_exposure_s(self, exposure_s: float, peak_fraction: float) -> float:
        """The exposure for the next frame given this frame's exposure and peak level.

        ``peak_fraction`` is (brightest pixel − bias) / (full scale − bias).
        """
        if peak_fraction >= self.saturation_fraction:
            factor = 1.0 / self.saturation_cut
        elif peak_fraction <= 0.0:
            factor = self.max_step
        else:
            factor = min(
                max(self.target_fraction / peak_fraction, 1 / self.max_step), self.max_step
            )
        return min(max(exposure_s * factor, self.t_min_s), self.t_max_s)
