"""The frame's error budget and the context an effect model is judged in.

An effect may be skipped when its contribution to the frame stays within the budget: at most
``dn`` in any pixel of the expected (noise-free) camera image and at most ``px`` in the
comet's centre of brightness or a star centroid (DESIGN.md §9; defaults 0.1 DN, 0.01 px).

:class:`EffectContext` holds what every model needs: the scene, the camera model (exposure,
aperture, QE, gain convert radiance to DN), the exposure, the attitude rate during it, the
display in the loop (if any), the frame interval and the dust model (if any). Its
``dn_per_radiance`` is the camera equation of DESIGN.md §4 divided by the gain.

Assumptions and limitations: the camera model's intrinsics are the scene's camera (the
planner refuses a mismatch: radiance → DN would use the wrong pixel étendue).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from dpu_interfaces.sim.camera import CameraModel
from gnc.dust import DustImpactParams
from gnc.dynamics import SpacecraftParams
from harness.display.model import DisplayModel
from renderer.scene import Scene

__all__ = ["EffectContext", "ErrorBudget", "PlannerInputError", "read_noise_radiance"]


def read_noise_radiance(model: CameraModel, exposure_s: float) -> float:
    """One pixel's read noise σ as a radiance [W m⁻² sr⁻¹ nm⁻¹] at ``exposure_s``: the
    grains effect's resolution threshold. Read noise only, so that the threshold does not
    move when the planner drops the dark-current term (its shot noise, √(dark·t) e⁻, is
    ≪ the read noise at navigation-camera exposures)."""
    sigma_e = max(model.read_noise_e, 1e-3)
    return sigma_e / (model.electrons_per_radiance_s * exposure_s)


class PlannerInputError(ValueError):
    """The planner was given inputs it cannot judge a frame from."""


@dataclass(frozen=True, slots=True)
class ErrorBudget:
    """Largest change an effect may make and still be skipped."""

    dn: float = 0.1  # [DN] any pixel of the expected camera image
    px: float = 0.01  # [px] comet centre of brightness, star centroids

    def __post_init__(self) -> None:
        if not (self.dn >= 0 and self.px >= 0):
            raise PlannerInputError(
                f"an error budget must be non-negative; got {self.dn} DN and {self.px} px"
            )


@dataclass(frozen=True, slots=True)
class EffectContext:
    """Everything an effect model's cost and bounds are computed from."""

    scene: Scene
    camera_model: CameraModel
    exposure_s: float  # [s]
    budget: ErrorBudget = ErrorBudget()
    omega_CN_C_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [rad/s] during exposure
    display: DisplayModel | None = None  # None: the camera sees the radiance directly
    frame_interval_s: float = 1.0  # [s] time since the previous frame (dust fluence)
    dust: DustImpactParams | None = None  # None: no dust model in this loop
    spacecraft: SpacecraftParams = field(default_factory=SpacecraftParams)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.exposure_s) and self.exposure_s > 0):
            raise PlannerInputError(f"expected a positive exposure [s], got {self.exposure_s!r}")
        if self.frame_interval_s < 0:
            raise PlannerInputError(
                f"expected a non-negative frame interval [s], got {self.frame_interval_s!r}"
            )
        cam, sc = self.camera_model.intrinsics, self.scene.camera
        if (cam.width_px, cam.height_px, cam.pixel_pitch_um) != (
            sc.width_px,
            sc.height_px,
            sc.pixel_pitch_um,
        ):
            raise PlannerInputError(
                "the camera model's intrinsics must be the scene's camera; got "
                f"{cam.width_px}x{cam.height_px} at {cam.pixel_pitch_um} µm for a scene camera "
                f"of {sc.width_px}x{sc.height_px} at {sc.pixel_pitch_um} µm"
            )

    @property
    def dn_per_radiance(self) -> float:
        """DN per (W m⁻² sr⁻¹ nm⁻¹) in one pixel at this exposure (DESIGN.md §4 ÷ gain)."""
        m = self.camera_model
        return m.electrons_per_radiance_s * self.exposure_s / m.gain_e_per_dn

    @property
    def omega(self) -> NDArray[np.float64]:
        return np.asarray(self.omega_CN_C_rad_s, dtype=np.float64)
