"""The cameras of a run, resolved from the scenario: optics, mounting, rate, onboard catalogue,
failures — the pure part of running several cameras in one loop.

- Mounting: ``dcm_CB`` maps B components to C components (rows: the C axes in B). From a
  boresight b̂ (+z_C) and a roll φ: x₀ = the B axis x (or y when b̂ is within 25° of x)
  made perpendicular to b̂ (Gram–Schmidt), y₀ = b̂ × x₀, then both turned by φ about b̂.
- Field of view: the scene camera with its focal length set so that the square field is
  ``fov_deg`` wide, f = (w/2)·pitch / tan(FOV/2) (pinhole).
- Schedule: every camera exposes on the loop's integer-ns clock at its own period; the base
  tick is the greatest common divisor of the periods, so a 10 Hz NAVCAM and a 4 Hz star
  tracker run on a 20 Hz loop (100 ms, 250 ms → 50 ms). Periods with no common divisor of
  at least 1 ms (10 Hz and 3 Hz: 100 ms and 333.333… ms) are refused.
- Dust hits: an impact disables a camera when its point (gnc.dust.DustImpact.point_B_m, on
  a shield panel) lies within the aperture disc, |p − c| ≤ r.
- Onboard catalogue: the DPU's own star list (a campaign parameter): the named catalogue
  at its magnitude limit, propagated to the scene epoch (or a stale one), optionally turned
  by a frame rotation u' = R u, and aberrated with the observer's velocity (the OBC's
  velocity upload: the DPU's star solution is then free of the v/c shift).

Assumptions and limitations: the aperture is a disc in the shield plane (the test is a
sphere test, exact for points on that plane); only individually sampled grains can hit an
aperture (the averaged swarm of small grains pits optics but is not modelled as a loss).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import reduce
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from gnc.timebase import NS_PER_S
from harness.scenario import (
    Aperture,
    CameraFailure,
    CameraSettings,
    CameraSpec,
    DisplaySettings,
    DpuSettings,
    OnboardCatalogue,
    Scenario,
)
from renderer.scene import CameraIntrinsics
from renderer.stars import aberrate, load_catalogue, space_motion_directions_N

__all__ = [
    "ResolvedCamera",
    "aperture_hit",
    "base_tick_ns",
    "failure_at",
    "mounting_dcm_CB",
    "onboard_catalogue_arrays",
    "resolve_cameras",
    "star_tracker_sigma_rad",
    "with_fov",
]

_MIN_TICK_NS = 1_000_000
_ARCSEC = math.pi / (180.0 * 3600.0)


@dataclass(frozen=True, slots=True)
class ResolvedCamera:
    """One camera with every default filled in."""

    name: str
    role: str  # navcam | wide | star_tracker
    intrinsics: CameraIntrinsics
    dcm_CB: NDArray[np.float64]
    period_ns: int
    display: DisplaySettings
    camera: CameraSettings
    dpu: DpuSettings
    aperture: Aperture | None
    failures: tuple[CameraFailure, ...]

    @property
    def navigates(self) -> bool:
        return self.role != "star_tracker"

    @property
    def rate_hz(self) -> float:
        return NS_PER_S / self.period_ns


def mounting_dcm_CB(
    boresight_B: ArrayLike = (0.0, 0.0, 1.0),
    roll_rad: float = 0.0,
    dcm_CB: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """dcm_CB from an explicit matrix (checked orthonormal, det +1) or boresight + roll."""
    if dcm_CB is not None:
        M = np.asarray(dcm_CB, dtype=np.float64)
        if M.shape != (3, 3) or not np.allclose(M @ M.T, np.eye(3), atol=1e-6):
            raise ValueError(f"dcm_CB must be an orthonormal 3×3 matrix, got {M.tolist()}")
        if np.linalg.det(M) < 0:
            raise ValueError(f"dcm_CB must be a rotation (det +1), got det {np.linalg.det(M)}")
        return M
    z = np.asarray(boresight_B, dtype=np.float64)
    nz = float(np.linalg.norm(z))
    if nz == 0:
        raise ValueError("boresight_B must be a non-zero vector, got (0, 0, 0)")
    z = z / nz
    hint = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < math.cos(math.radians(25)) else np.array(
        [0.0, 1.0, 0.0]
    )
    x = hint - (hint @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = math.cos(roll_rad), math.sin(roll_rad)
    x, y = c * x + s * y, -s * x + c * y
    return np.stack([x, y, z])


def with_fov(cam: CameraIntrinsics, fov_deg: float) -> CameraIntrinsics:
    """The camera with its focal length changed so that its field is ``fov_deg`` across x."""
    f_mm = (cam.width_px / 2) * cam.pixel_pitch_um * 1e-3 / math.tan(math.radians(fov_deg) / 2)
    return dataclasses.replace(cam, focal_length_mm=f_mm)


def base_tick_ns(periods_ns: list[int]) -> int:
    """The loop's tick: the greatest common divisor of the camera periods (≥ 1 ms)."""
    tick = reduce(math.gcd, periods_ns)
    if tick < _MIN_TICK_NS:
        raise ValueError(
            f"camera periods {periods_ns} ns have a common tick of {tick} ns; expected rates "
            "whose periods share a divisor of at least 1 ms (e.g. 10 Hz with 4 Hz, not 3 Hz)"
        )
    return tick


def aperture_hit(point_B_m: ArrayLike, aperture: Aperture | None) -> bool:
    """Whether an impact point lies inside the camera's aperture disc."""
    if aperture is None:
        return False
    d = np.asarray(point_B_m, dtype=np.float64) - np.asarray(aperture.centre_B_m)
    return bool(float(d @ d) <= aperture.radius_m**2)


def failure_at(failures: tuple[CameraFailure, ...], t_s: float) -> str | None:
    """``camera`` or ``link`` if a scripted failure holds at ``t_s`` (camera wins), else None."""
    active = [
        f.what for f in failures if f.t_s <= t_s and (f.until_s is None or t_s < f.until_s)
    ]
    if "camera" in active:
        return "camera"
    return "link" if active else None


def star_tracker_sigma_rad(
    centroid_sigma_px: float, width_px: int, fov_rad: float, n_stars: int
) -> float:
    """A star tracker's attitude 1σ, its worst axis (roll about the boresight), from Liebe
    (2002, "Accuracy performance of star trackers — a tutorial", IEEE TAES 38(2), eqs. 2–3):
    cross-boresight σ_cb = FOV·σ_px / (N_px √N★), roll σ_roll = σ_px / (0.3825 N_px √N★).

    The roll error is 1/(0.3825·FOV) ≈ 7.5 times the cross-boresight one for a 20° field;
    for a navigation camera mounted across the tracker's boresight it is the roll that
    rotates the LOS, so the isotropic σ used to weigh the fused LOS is the larger one."""
    root_n = math.sqrt(max(n_stars, 1))
    cross = fov_rad * centroid_sigma_px / (width_px * root_n)
    roll = centroid_sigma_px / (0.3825 * width_px * root_n)
    return max(cross, roll)


def resolve_cameras(sc: Scenario, scene_camera: CameraIntrinsics) -> tuple[ResolvedCamera, ...]:
    """The scenario's cameras (or its one NAVCAM) with defaults from the top-level keys."""
    out = []
    for spec in sc.camera_specs():
        out.append(_resolve(sc, spec, scene_camera))
    return tuple(out)


def _resolve(sc: Scenario, spec: CameraSpec, scene_camera: CameraIntrinsics) -> ResolvedCamera:
    if spec.intrinsics is not None:
        cam = spec.intrinsics
        if spec.fov_deg is not None:
            cam = with_fov(cam, spec.fov_deg)
        if spec.size_px is not None:
            cam = cam.with_size(spec.size_px, spec.size_px)
    else:
        cam = scene_camera if spec.fov_deg is None else with_fov(scene_camera, spec.fov_deg)
        if spec.size_px is not None:
            cam = cam.with_size(spec.size_px, spec.size_px)
    rate = spec.rate_hz if spec.rate_hz is not None else sc.time.camera_rate_hz
    return ResolvedCamera(
        name=spec.name,
        role=spec.role,
        intrinsics=cam,
        dcm_CB=mounting_dcm_CB(spec.boresight_B, math.radians(spec.roll_deg), spec.dcm_CB),
        period_ns=round(NS_PER_S / rate),
        display=spec.display if spec.display is not None else sc.display,
        camera=spec.camera if spec.camera is not None else sc.camera,
        dpu=spec.dpu if spec.dpu is not None else sc.dpu,
        aperture=spec.aperture,
        failures=spec.failures,
    )


def onboard_catalogue_arrays(
    onboard: OnboardCatalogue,
    default_mag_limit: float,
    scene_epoch_jyear: float,
    resolve: Callable[[str], Path] = Path,
    v_obs_km_s: ArrayLike = (0.0, 0.0, 0.0),
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """(u_N (M, 3), ids, V mags) of a DPU's onboard catalogue; aberrated with
    ``v_obs_km_s`` (barycentric, N components) unless ``onboard.aberration`` is False."""
    path = None if onboard.path is None else resolve(onboard.path)
    mag = onboard.mag_limit if onboard.mag_limit is not None else default_mag_limit
    cat = load_catalogue(onboard.catalogue, path, mag, onboard.epoch_jyear)
    epoch = (
        onboard.propagate_to_jyear if onboard.propagate_to_jyear is not None else scene_epoch_jyear
    )
    u_N = space_motion_directions_N(cat, epoch)
    rot = np.asarray(onboard.rotation_arcsec, dtype=np.float64) * _ARCSEC
    if np.any(rot != 0):
        u_N = u_N @ Rotation.from_rotvec(rot).as_matrix().T
    if onboard.aberration:
        u_N = aberrate(u_N, v_obs_km_s)
    return u_N, cat.hip_id.astype(np.int64), cat.vmag
