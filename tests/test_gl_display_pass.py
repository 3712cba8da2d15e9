"""Validates the GPU drive-level mapping (renderer.gl.display_pass) against the CPU driver.

Reference: harness.display.driver.DisplayDriver's numpy path (np.interp of the calibration
in float64, then ⌊d + u⌋ / rint), itself tested in tests/test_display_driver.py. Criterion:
bit-identical uint16 drive levels and the same clipped fraction, for 8/10/12-bit gamma
panels and a measured-looking LUT, with temporal, spatial and no dither, on frames built to
land on the hard places: exactly on calibration nodes, within float32 rounding of a level
boundary, below black and above full drive.
"""

from __future__ import annotations

import numpy as np
import pytest
from gl_fixtures import gl_ctx, gl_errors, gl_renderer  # noqa: F401

from harness.display.calibration import DisplayCalibration
from harness.display.driver import DisplayDriver, clip_thresholds
from harness.display.model import DisplayModel
from renderer.gl.display_pass import DisplayPass, DriveTable, float32_drive_error, two_pieces

pytestmark = pytest.mark.gl


@pytest.fixture(scope="session")
def display_pass(gl_ctx):  # noqa: F811
    # one pass for the session: on Mesa, creating a framebuffer after releasing another
    # raises GL_INVALID_OPERATION in moderngl's rebinding (see renderer/gl/frame.py)
    dp = DisplayPass(gl_ctx)
    yield dp
    with gl_ctx:
        dp.release()


W, H = 96, 64


def nominal(model: DisplayModel) -> DisplayCalibration:
    levels = np.arange(model.max_drive + 1)
    return DisplayCalibration(
        model.bit_depth,
        tuple(int(v) for v in levels),
        tuple(model.emitted_radiance(levels).tolist()),
    )


def hard_frame(
    cal: DisplayCalibration,
    gain: float,
    rng: np.random.Generator,
    u: np.ndarray | None = None,
    shape: tuple[int, int] = (H, W),
) -> np.ndarray:
    """float32 radiance: a log-uniform spread, the calibration's nodes and the targets of
    half-integer levels (the rint boundaries) divided by the gain, below and above range;
    with the frame's temporal dither ``u``, a third of the pixels aimed at d + u = an
    integer (the ⌊·⌋ boundaries)."""
    x = np.asarray(cal.radiance)
    d = np.asarray(cal.drive_levels, dtype=np.float64)
    n = shape[0] * shape[1]
    spread = np.exp(rng.uniform(np.log(x[0] * 0.5), np.log(x[-1] * 1.2), n // 2))
    nodes = rng.choice(x, n // 4)
    halves = np.interp(rng.uniform(d[0], d[-1], n - n // 2 - n // 4).round() + 0.5, d, x)
    frame = np.concatenate([spread, nodes, halves]) / gain
    rng.shuffle(frame)
    if u is not None:
        at = rng.random(n) < 1 / 3
        k = rng.integers(1, int(d[-1]), n)
        frame[at] = np.interp(k[at] - u.reshape(-1)[at], d, x) / gain
    return frame.reshape(shape).astype(np.float32)


MODELS = [
    DisplayModel(width_px=W, height_px=H, bit_depth=10, dither="temporal"),
    DisplayModel(width_px=W, height_px=H, bit_depth=8, dither="none"),
    DisplayModel(width_px=W, height_px=H, bit_depth=12, dither="spatial", gamma=2.4),
    DisplayModel(
        width_px=W,
        height_px=H,
        bit_depth=8,
        dither="temporal",
        lut=tuple(
            np.linspace(0, 1, 256) ** 1.8 * 0.97 + 0.03 * np.sin(np.linspace(0, 1, 256) * np.pi / 2)
        ),
    ),
]


@pytest.mark.parametrize(
    "model", MODELS, ids=lambda m: f"{m.bit_depth}bit-{m.dither}" + ("-lut" if m.lut else "")
)
def test_drive_levels_against_cpu_driver(display_pass: DisplayPass, model: DisplayModel) -> None:
    """Validation Test Description: three frames of hard values through two drivers with the
    same seed, one on the CPU, one with the GL pass; every drive level equal (0 LSB) and the
    clipped fractions equal; the dither streams stay in step across frames."""
    cal = nominal(model)
    cpu = DisplayDriver(model, cal, seed=7, scene_gain=0.8)
    gpu = DisplayDriver(model, cal, seed=7, scene_gain=0.8)
    rng = np.random.default_rng(11)
    stream = np.random.default_rng(7)  # the drivers' dither stream, to aim at its boundaries
    for gain in (0.8, 1.0 / 3.0, 2.5):
        cpu.scene_gain = gpu.scene_gain = gain
        u = stream.random((H, W), dtype=np.float32) if model.dither == "temporal" else None
        frame = hard_frame(cal, gain, rng, u)
        want = cpu.drive_levels(frame.astype(np.float64))
        got = gpu.drive_levels(frame, gpu=display_pass)
        assert got.dtype == np.uint16
        np.testing.assert_array_equal(got, want)
        assert gpu.clipped_fraction == cpu.clipped_fraction


@pytest.mark.parametrize("width", [96, 90, 91], ids=lambda w: f"w{w}")
@pytest.mark.parametrize("dither", ["temporal", "spatial"])
def test_every_packing_against_cpu_driver(
    display_pass: DisplayPass, width: int, dither: str
) -> None:
    """Validation Test Description: frames 96, 90 and 91 px wide are mapped 4, 2 and 1
    pixels a fragment (the host bytes read as a 4-, 2- or 1-channel texture); each level
    equals the CPU driver's (0 LSB) over two frames, the dither stream in step, and the
    levels read back have the frame's shape."""
    model = DisplayModel(width_px=width, height_px=H, bit_depth=10, dither=dither)
    cal = nominal(model)
    assert display_pass.pack_for(width) == (4 if width % 4 == 0 else 2 if width % 2 == 0 else 1)
    cpu = DisplayDriver(model, cal, seed=3, scene_gain=0.7)
    gpu = DisplayDriver(model, cal, seed=3, scene_gain=0.7)
    rng = np.random.default_rng(width)
    for _ in range(2):
        frame = hard_frame(cal, 0.7, rng, shape=(H, width))
        got = gpu.drive_levels(frame, gpu=display_pass)
        assert got.shape == (H, width)
        np.testing.assert_array_equal(got, cpu.drive_levels(frame.astype(np.float64)))


def test_a_new_spatial_pattern_is_uploaded_after_the_last_is_freed(
    display_pass: DisplayPass, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Validation Test Description: one driver after another on the same pass (as runs in
    one process share a renderer), each with its own seeded spatial pattern, the last one
    freed first: the levels equal the CPU driver's (0 LSB) every time. The pass once keyed
    its pattern upload on id(), which CPython gives again to a new object once the old one
    is freed (it happened in this file's run order); id() made constant here stands for
    that reuse, deterministically."""
    import renderer.gl.display_pass as dp_module

    monkeypatch.setattr(dp_module, "id", lambda obj: 0, raising=False)
    model = DisplayModel(width_px=W, height_px=H, bit_depth=10, dither="spatial")
    cal = nominal(model)
    frame = hard_frame(cal, 1.0, np.random.default_rng(4))
    f64 = frame.astype(np.float64)
    for seed in range(3):
        gpu = DisplayDriver(model, cal, seed=seed)
        want = DisplayDriver(model, cal, seed=seed).drive_levels(f64)
        np.testing.assert_array_equal(gpu.drive_levels(frame, gpu=display_pass), want)
        del gpu


def test_float32_bound_covers_the_measured_error() -> None:
    """Validation Test Description: the bound used to flag fragments for the CPU redo
    exceeds the largest |float32 − float64| level of numpy float32 emulations of both of the
    pass's paths — the search form s_j·(x − x_j) + d_j and the two-piece form
    min/max(a·x + c) per bucket — over 10⁶ targets on a 10-bit gamma-2.2 panel (the
    reference: np.interp in float64); by construction the bound holds a factor 4."""
    model = DisplayModel(bit_depth=10)
    cal = nominal(model)
    t = DriveTable.of(np.asarray(cal.radiance), np.asarray(cal.drive_levels))
    x = np.exp(
        np.random.default_rng(2).uniform(np.log(t.radiance[0]), np.log(t.radiance[-1]), 10**6)
    )
    want = np.interp(x, t.radiance, t.drive)
    xf = x.astype(np.float32)
    j = np.clip(
        np.searchsorted(t.radiance.astype(np.float32), xf, side="right") - 1, 0, t.radiance.size - 2
    )
    search = (
        t.slope.astype(np.float32)[j] * (xf - t.radiance.astype(np.float32)[j])
        + t.drive.astype(np.float32)[j]
    )
    key0, shift, brackets, steps = t.buckets()
    assert steps <= 1  # the two-piece path is the one this panel takes
    p = two_pieces(t, brackets)[np.clip((xf.view(np.int32) - key0) >> shift, 0, len(brackets) - 1)]
    f, g = p[:, 0] * xf + p[:, 1], p[:, 2] * xf + p[:, 3]
    pieces = np.where(p[:, 2] < p[:, 0], np.minimum(f, g), np.maximum(f, g))
    bound = float32_drive_error(t)
    for got in (search, pieces):
        err = np.max(np.abs(got.astype(np.float64) - want))
        assert err < bound / 4 * 1.5
    assert bound < 0.01


@pytest.mark.parametrize("gain", [0.3, 1.0, 7.123456789, 1e-3])
def test_clip_thresholds_decide_as_float64(gain: float) -> None:
    """Validation Test Description: for the float32 neighbours of the thresholds (±64 ulp),
    ``a < t_lo`` and ``a > t_hi`` equal the driver's float64 tests a·gain < lo, > hi."""
    lo, hi = 1e-5, 1.0
    t_lo, t_hi = clip_thresholds(gain, lo, hi)
    for t in (t_lo, t_hi):
        a = np.float32(t) + np.arange(-64, 65, dtype=np.float32) * np.spacing(np.float32(t))
        prod = a.astype(np.float64) * gain
        np.testing.assert_array_equal(a < t_lo, prod < lo)
        np.testing.assert_array_equal(a > t_hi, prod > hi)


@pytest.mark.parametrize("gpu_display", [True, None])
def test_image_chain_gpu_display_against_cpu_display(
    gl_renderer,  # noqa: F811
    gpu_display: bool | None,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Validation Test Description: two image chains with the same seed on the same GL
    renderer, one mapping drive levels on the GPU and one on the CPU (the reference), show
    the camera the same light (float32, 0 ulp) with the same gain and clipped fraction over
    three frames of a 1000 km coma scene with the 10-bit temporal-dither demo panel; the
    default (``gpu_display=None``) maps on the GPU, once a frame, on llvmpipe too."""
    calls: list[int] = []
    render = DisplayPass.render

    def counted(self, *a, **k):  # noqa: ANN001, ANN002, ANN003, ANN202
        calls.append(1)
        return render(self, *a, **k)

    monkeypatch.setattr(DisplayPass, "render", counted)
    from harness.orchestrator.chain import ImageChain
    from harness.scenario import DisplaySettings
    from renderer.coma_model import default_coma
    from renderer.scene import NAVCAM, CameraPose, Comet, Nucleus, Scene, Sun

    cam = NAVCAM.with_size(80, 64)
    scene = Scene(
        pose=CameraPose.looking_at((1000.0, 50.0, 20.0)),
        camera=cam,
        sun=Sun(s_hat_N=(0.6, 0.8, 0.0)),
        comet=Comet(nucleus=Nucleus(radius_km=2.0), coma=default_coma()),
    )
    chains = [
        ImageChain(
            cam, DisplaySettings(), backend="gl", seed=3, gl_renderer=gl_renderer, gpu_display=on
        )
        for on in (False, gpu_display)
    ]
    omega = np.array([1e-4, -2e-4, 0.0])
    for _ in range(3):
        cpu, gpu = (c.frame(scene, omega, 0.05) for c in chains)
        np.testing.assert_array_equal(gpu.shown, cpu.shown)
        assert (gpu.display_gain, gpu.clipped_fraction) == (cpu.display_gain, cpu.clipped_fraction)
    np.testing.assert_array_equal(chains[1].sink.last_drive, chains[0].sink.last_drive)
    assert len(calls) == 3
    for c in chains:
        c.close()


def test_prewarp_and_marker_hooks_run_in_frame_order(display_pass: DisplayPass) -> None:
    """Validation Test Description: with a pre-warp hook that swaps in another frame (as
    renderer.gl.prewarp_pass.PrewarpPass.run returns its warped texture) the levels are
    those of the hook's frame, equal to the CPU driver's on that frame; the marker hook is
    called once, after the mapping, with the drive-level framebuffer it may stamp."""
    model = DisplayModel(width_px=W, height_px=H, bit_depth=10, dither="none")
    cal = nominal(model)
    rng = np.random.default_rng(5)
    shown, warped = (hard_frame(cal, 1.0, rng) for _ in range(2))
    warped_tex = display_pass.ctx.texture((W, H), 1, warped.tobytes(), dtype="f4")
    calls: list[str] = []

    def prewarp(src):  # noqa: ANN001, ANN202
        calls.append("prewarp")
        return warped_tex

    def marker(fbo):  # noqa: ANN001, ANN202
        calls.append("marker")
        assert fbo.size == (W, H)

    display_pass.prewarp, display_pass.marker = prewarp, marker
    try:
        got = DisplayDriver(model, cal).drive_levels(shown, gpu=display_pass)
    finally:
        display_pass.prewarp = display_pass.marker = None
    assert calls == ["prewarp", "marker"]
    want = DisplayDriver(model, cal).drive_levels(warped.astype(np.float64))
    np.testing.assert_array_equal(got, want)
