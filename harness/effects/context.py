"""What an effect model is asked about: one frame's inputs and the scene bounds they share.

:class:`FrameContext` exposes the :class:`~harness.effects.budget.EffectContext` fields
explicitly (``scene``, ``camera_model``, ``exposure_s``, ``budget``, ``omega``, ...) and
the scene quantities several models share as cached properties, each computed once per
frame on first use; ``decided`` holds the decisions already made (name → on).

The expensive bounds come from a :class:`BoundSource`: the default one computes them from
the frame alone; :class:`harness.effects.planner.EffectPlanner` passes one that keeps them
across ticks while the geometry stays inside the region they were proven for.

Assumptions and limitations: a FrameContext belongs to one frame (its caches never see
another scene).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from functools import cached_property
from typing import TypeVar, cast

import numpy as np
from numpy.typing import NDArray

from dpu_interfaces.sim.camera import CameraModel
from gnc.dust import DustImpactParams
from gnc.dynamics import SpacecraftParams
from harness.display.model import DisplayModel
from harness.effects.budget import EffectContext, ErrorBudget, read_noise_radiance
from harness.effects.scene_bounds import (
    FieldGeometry,
    StarBound,
    brightest_star,
    coma_peak_radiance,
    expected_grains_upper_bound,
    field_geometry,
    footprint_reach_bound_km,
    nucleus_peak_radiance,
    shadow_radiance_bound,
)
from renderer.grains import expected_grains_in_frame, grain_peak_radiance
from renderer.scene import Scene
from renderer.tail import (
    TailConfig,
    field_within_join_radius,
    join_radius_km,
    tail_peak_radiance,
)

__all__ = ["BoundSource", "FrameContext", "half_step_radiance"]

_T = TypeVar("_T")


@functools.lru_cache(maxsize=8)
def _display_levels(display: DisplayModel) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The display's emitted radiance per drive level and the steps between them."""
    emitted = display.emitted_radiance(np.arange(display.max_drive + 1))
    return emitted, np.diff(emitted)


def half_step_radiance(display: DisplayModel, up_to: float) -> float:
    """Half the largest drive step of ``display`` up to the radiance ``up_to``."""
    emitted, steps = _display_levels(display)
    reach = int(np.searchsorted(emitted, up_to, side="right"))
    return 0.5 * float(np.max(steps[: max(min(reach, steps.size), 1)]))


class BoundSource:
    """The expensive scene bounds, computed from the frame alone (no memory)."""

    def stars(self, frame: FrameContext) -> StarBound:
        """The stars the bound counts and the brightest one's peak pixel radiance."""
        stars, peak = brightest_star(frame.scene)
        vmag = float(np.min(stars.vmag)) if len(stars) else math.inf
        return StarBound(len(stars), vmag, peak)

    def shadow_peak_radiance(self, frame: FrameContext) -> float:
        return float(np.max(shadow_radiance_bound(frame.scene)))

    def dust_impacts(
        self, frame: FrameContext, exact: Callable[[], tuple[float, float]]
    ) -> tuple[float, float]:
        """The dust model's (expected impacts, expected pointing change [px]): ``exact()``
        here (a source with memory may answer with proven lower bounds)."""
        return exact()

    def expected_grains(self, frame: FrameContext, enough: float) -> float:
        """Expected grains above one pixel's read noise in the frame: the closed-form upper
        bound when that is already ≤ ``enough`` (whoever asks then has its answer), else
        the view-pyramid integral."""
        sigma = frame.read_noise_radiance
        upper = expected_grains_upper_bound(frame.scene, frame.exposure_s, sigma,
                                            frame.geometry)
        if upper <= enough:
            return upper
        return expected_grains_in_frame(frame.scene, frame.exposure_s, sigma)


class FrameContext:
    """One frame as the models see it (module docstring)."""

    def __init__(self, inputs: EffectContext, source: BoundSource | None = None) -> None:
        self.inputs = inputs
        # The inputs, copied once (the models read them ~100 times a frame; treat them as
        # read-only, like the frozen EffectContext they come from).
        self.scene: Scene = inputs.scene
        self.camera_model: CameraModel = inputs.camera_model
        self.exposure_s: float = inputs.exposure_s
        self.budget: ErrorBudget = inputs.budget
        self.omega: NDArray[np.float64] = inputs.omega
        self.display: DisplayModel | None = inputs.display
        self.frame_interval_s: float = inputs.frame_interval_s
        self.dust: DustImpactParams | None = inputs.dust
        self.spacecraft: SpacecraftParams = inputs.spacecraft
        self.source = source if source is not None else BoundSource()
        self.decided: dict[str, bool] = {}
        self._tail: dict[TailConfig, float] = {}
        self._within: dict[TailConfig, bool] = {}
        self._grains: dict[float, float] = {}
        self._memo: dict[str, object] = {}
        # False when the shadow bound is a lower bound of the frame's largest pixel that
        # already proves it over the budget (EffectPlanner's witness pixels)
        self.shadow_exact = True
        # False when the dust model's expectation is a lower bound that proves it on
        self.dust_exact = True

    def memo(self, key: str, compute: Callable[[], _T]) -> _T:
        """``compute()`` once per frame under ``key`` (several models' bounds and bases
        read the same quantity)."""
        if key not in self._memo:
            self._memo[key] = compute()
        return cast(_T, self._memo[key])

    @cached_property
    def dn_per_radiance(self) -> float:
        return self.inputs.dn_per_radiance

    @cached_property
    def speed_km_s(self) -> float:
        """|v| of the observer [km/s] (aberration, dust)."""
        return float(np.linalg.norm(self.scene.pose.v_CN_N_km_s))

    @cached_property
    def rate_rad_s(self) -> float:
        """|ω| during the exposure [rad/s] (smear)."""
        return float(np.linalg.norm(self.omega))

    @property
    def pixel_scale(self) -> float:
        """Pixels in units of 256² (the cost tables' unit)."""
        cam = self.scene.camera
        return cam.width_px * cam.height_px / 65536.0

    # ---------------------------------------------------------------- shared bounds
    @cached_property
    def geometry(self) -> FieldGeometry:
        return field_geometry(self.scene)

    @cached_property
    def star_bound(self) -> StarBound:
        if self.scene.effects.stars is False:
            return StarBound(0, math.inf, 0.0)
        return self.source.stars(self)

    @property
    def star_peak_dn(self) -> float:
        return self.star_bound.peak_radiance * self.dn_per_radiance

    @cached_property
    def coma_peak_dn(self) -> float:
        return coma_peak_radiance(self.scene, self.geometry) * self.dn_per_radiance

    @cached_property
    def nucleus_peak_dn(self) -> float:
        return nucleus_peak_radiance(self.scene, self.geometry) * self.dn_per_radiance

    @property
    def image_peak_dn(self) -> float:
        stars = self.star_peak_dn if self.decided.get("stars", True) else 0.0
        return self.coma_peak_dn + self.nucleus_peak_dn + stars

    @cached_property
    def shadow_peak_dn(self) -> float:
        """Largest coma radiance the nucleus shadow removes from a pixel, in DN."""
        return self.source.shadow_peak_radiance(self) * self.dn_per_radiance

    def field_within_join_radius(self, config: TailConfig) -> bool:
        """renderer.tail.field_within_join_radius, answered by the closed-form reach of
        :func:`footprint_reach_bound_km` where that is already inside (it bounds the
        exact corners' reach, so it can only say yes where they do)."""
        if config not in self._within:
            rho_j = join_radius_km(self.scene.sun.r_h_au, config)
            # the exact test's own 1e-6 margin, and 1e-9 for its corner arithmetic's rounding
            inside = footprint_reach_bound_km(self.scene) * (1.0 + 1e-6) * (1.0 + 1e-9) < rho_j
            self._within[config] = inside or field_within_join_radius(self.scene, config)
        return self._within[config]

    def tail_peak_dn(self, config: TailConfig) -> float:
        if config not in self._tail:
            self._tail[config] = tail_peak_radiance(self.scene, config) * self.dn_per_radiance
        return self._tail[config]

    @cached_property
    def read_noise_radiance(self) -> float:
        return read_noise_radiance(self.camera_model, self.exposure_s)

    def expected_grains(self, enough: float) -> float:
        """Expected resolved grains in the frame, exact unless an upper bound ≤ ``enough``
        already answers (BoundSource.expected_grains)."""
        if enough not in self._grains:
            self._grains[enough] = self.source.expected_grains(self, enough)
        return self._grains[enough]

    def grain_peak_dn(self, p_exceed: float) -> float:
        peak = grain_peak_radiance(self.scene, self.exposure_s, self.read_noise_radiance,
                                   p_exceed)
        return peak * self.dn_per_radiance
