"""The effect planner of a loop: frame after frame, keeping the expensive bounds between them.

:func:`harness.effects.plan_effects` judges one frame from scratch; a closed loop calls
``EffectPlanner(budget).plan(scene, camera_model, exposure_s, ...)`` each tick instead.
The decisions are those of the same models; what changes is where three expensive scene
bounds come from (each a :class:`~harness.effects.context.BoundSource` method):

- **stars** (the brightest star in the field, ~5 ms when the catalogue is projected each
  tick): the star field's catalogue is kept brightest first, with its directions at the
  epoch, and each tick one pass over it finds the brightest star inside the cone that
  circumscribes the field, widened by the PSF margin and by |v|/c for aberration
  (``scene_bounds.brightest_star_in_cone``): an upper bound of the field's brightest, so
  a skip it allows is proven. The pass runs over a cone of the table 5° wider than the
  field's, kept while the field's cone stays inside it (so it counts the same stars).
- **shadow** (the shadow cylinder's column per pixel, 2–30 ms over the fly-by): the last
  full computation's ``witnesses`` brightest pixels are kept, and each tick the exact
  per-ray bound is evaluated at those pixels only (``scene_bounds.shadow_radiance_at``,
  the same arithmetic as the full map). Their largest is a lower bound of this frame's
  largest pixel, so while it exceeds the budget at this frame's exposure the shadow runs
  exactly where the from-scratch plan runs it (that plan's largest is ≥ it, > the
  budget); the moment it does not, the full map is computed for this frame (and the
  witnesses renewed), so a skip always rests on this frame's own bound. The margin that
  decides re-evaluation is thus this frame's, not a guess of how fast the geometry moves.
- **dust impacts** (their expected count and pointing change, from the coma's density at
  the spacecraft): the last exact pair is kept with r̂, |r|² and |v| of its tick and each
  bin's angular factor f_i = 1 + K1 c + K2 c² there (c = r̂·ŝ). The count is
  ∝ v Σ_i C_i f_i / r² and the pointing change ∝ v² Σ_i C_i f_i m_i / r² (all terms ≥ 0),
  and |Δc| ≤ |r̂ − r̂₀| moves each f_i by ≤ (|K1| + 2|K2|)·|Δc|, so with
  κ = min_i (1 − (|K1| + 2|K2|) |r̂ − r̂₀| / f_i,0) this tick's values are
  ≥ κ (v/v₀) (r₀/r)² and κ (v/v₀)² (r₀/r)² times the kept ones, while the spacecraft is
  inside the coma's shell and the dust model, spacecraft, Sun, frame interval and focal
  length are the same. Those lower bounds are used only when they already put the effect
  over the DN budget (on exactly where the exact pair puts it); otherwise the pair is
  computed for this frame.
- **grains** need no memory: a closed-form upper bound of their expected count
  (``scene_bounds.expected_grains_upper_bound``) answers wherever it is already below
  ``p_exceed`` (the whole demo fly-by: ≤ 2e-3 against 1e-2), the view-pyramid integral
  elsewhere.

A running shadow's or dust effect's ``bound_dn`` in the record may therefore be a lower
bound of the frame's that already proves it over the budget (its reason says so); a
skipped effect's bound is always the one a from-scratch plan computes for this frame.

Assumptions and limitations: one planner per loop (the caches are keyed by camera, so
several cameras may share one); not thread-safe.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dpu_interfaces.sim.camera import CameraModel
from harness.effects.budget import EffectContext, ErrorBudget
from harness.effects.context import BoundSource, FrameContext
from harness.effects.models import EffectModel
from harness.effects.plan import EffectPlan, decide_frame
from harness.effects.scene_bounds import (
    StarBound,
    StarTable,
    brightest_star_in_cone,
    field_cone_rad,
    shadow_radiance_at,
    shadow_radiance_bound,
)
from renderer.scene import Scene, StarField

__all__ = ["EffectPlanner"]

_STAR_PAD_RAD = math.radians(5.0)  # the kept star cone's margin about the field's
# Relative slack on a witness pixel's value: its ray-at-a-time arithmetic agrees with the
# full map's to ≲ (range / R) · 2⁻⁵² (≤ 4e-11 measured on 160 random cameras out to 10⁵ km,
# tests/test_effects_planner.py), so a witness over budget·(1 + this) is over it there too.
_WITNESS_SLACK = 1e-9


@dataclass
class _DustEntry:
    """The dust bound of an earlier tick and what it was computed for."""

    dust: object  # the loop's DustImpactParams
    spacecraft: object
    interval_s: float
    fx_px: float
    s_hat: tuple[float, float, float]  # the Sun direction it was computed with
    r_hat: NDArray[np.float64]  # unit direction nucleus → spacecraft at that tick
    r2_km2: float  # |r|² at that tick
    speed_km_s: float
    n: float  # expected impacts
    shift_px: float  # expected pointing change
    f0: NDArray[np.float64]  # each bin's angular factor 1 + K1 c + K2 c² at that tick
    slope: NDArray[np.float64]  # each bin's |K1| + 2|K2| ≥ |df/dc|


def _dust_entry(frame: FrameContext, n: float, shift: float) -> _DustEntry:
    scene, dust = frame.scene, frame.dust
    assert dust is not None
    r = scene.pose.r_C
    r2 = float(r @ r)
    r_hat = r / math.sqrt(r2)
    s_hat = scene.sun.s_hat
    c = float(r_hat @ s_hat)
    k1 = np.array([b.K1 for b in dust.bins])
    k2 = np.array([b.K2 for b in dust.bins])
    return _DustEntry(dust, frame.spacecraft, frame.frame_interval_s, scene.camera.fx_px,
                      tuple(float(x) for x in s_hat), r_hat, r2, frame.speed_km_s, n, shift,
                      1.0 + k1 * c + k2 * c * c, np.abs(k1) + 2.0 * np.abs(k2))


@dataclass
class _ShadowEntry:
    pixels: NDArray[np.intp]  # flat indices of the last full map's brightest pixels


class _CachingSource(BoundSource):
    """A BoundSource with memory across ticks (module docstring)."""

    def __init__(self, planner: EffectPlanner) -> None:
        self.planner = planner
        self.stars_computed = 0
        self.shadows_computed = 0  # full per-pixel maps
        self.shadows_witnessed = 0  # ticks whose witness pixels proved the shadow on
        self._tables: dict[StarField, StarTable] = {}
        self._local: dict[StarField, tuple[NDArray[np.float64], float, StarTable]] = {}
        self._shadow: dict[object, _ShadowEntry] = {}
        self._dust: dict[object, _DustEntry] = {}
        self.dust_kept = 0  # ticks whose kept dust lower bound proved the effect on

    def stars(self, frame: FrameContext) -> StarBound:
        scene = frame.scene
        key = scene.stars
        table = self._tables.get(key)
        if table is None:
            self.stars_computed += 1
            table = self._tables[key] = StarTable.of(key)
        # A cone of the table about an earlier boresight, kept while the field's cone
        # stays inside it (then it holds every star the whole table would count).
        axis = np.asarray(scene.pose.dcm_CN[2], dtype=np.float64)
        reach = field_cone_rad(scene)
        local = self._local.get(key)
        if local is not None:
            off = math.acos(max(-1.0, min(1.0, float(axis @ local[0]))))
            if off + reach <= local[1]:
                return brightest_star_in_cone(scene, local[2])
        radius = reach + _STAR_PAD_RAD
        self._local[key] = (axis, radius, table.within(axis, radius))
        return brightest_star_in_cone(scene, self._local[key][2])

    def dust_impacts(
        self, frame: FrameContext, exact: Callable[[], tuple[float, float]]
    ) -> tuple[float, float]:
        scene, dust = frame.scene, frame.dust
        entry = self._dust.get(scene.camera)
        if (
            entry is not None and dust is not None
            and (entry.dust is dust or entry.dust == dust)
            and (entry.spacecraft is frame.spacecraft or entry.spacecraft == frame.spacecraft)
            and entry.interval_s == frame.frame_interval_s
            and entry.fx_px == scene.camera.fx_px and entry.n > 0
            and entry.s_hat == tuple(float(x) for x in scene.sun.s_hat)
        ):
            r = scene.pose.r_C
            r2 = float(r @ r)
            inside = r2 >= dust.R_nucleus_km**2 and (
                dust.R_max_km is None or r2 <= dust.R_max_km**2)
            # each bin's angular factor moved by ≤ slope·|Δc|, |Δc| ≤ |r̂ − r̂₀| (module
            # docstring); 1e-12 for the arithmetic
            delta = float(np.linalg.norm(r / math.sqrt(r2) - entry.r_hat))
            keep = float(np.min(1.0 - entry.slope * delta / entry.f0)) if inside else 0.0
            if keep > 0:
                geo = keep * entry.r2_km2 / r2 * (1.0 - 1e-12)
                v = frame.speed_km_s / entry.speed_km_s
                n_lb, shift_lb = entry.n * geo * v, entry.shift_px * geo * v * v
                if frame.image_peak_dn * min(1.0, shift_lb) > frame.budget.dn:
                    self.dust_kept += 1
                    frame.dust_exact = False
                    return n_lb, shift_lb
        n, shift = exact()
        if dust is not None and dust.bins:
            self._dust[scene.camera] = _dust_entry(frame, n, shift)
        return n, shift

    def shadow_peak_radiance(self, frame: FrameContext) -> float:
        scene = frame.scene
        entry = self._shadow.get(scene.camera)
        if entry is not None and entry.pixels.size:
            # A lower bound of this frame's largest pixel: over the budget, it proves the
            # shadow on exactly as the full map would (module docstring).
            lower = float(np.max(shadow_radiance_at(scene, entry.pixels)))
            if lower * (1.0 - _WITNESS_SLACK) * frame.dn_per_radiance > frame.budget.dn:
                self.shadows_witnessed += 1
                frame.shadow_exact = False
                return lower
        self.shadows_computed += 1
        full = shadow_radiance_bound(scene).ravel()
        k = min(self.planner.witnesses, full.size)
        top = np.argpartition(full, full.size - k)[full.size - k:] if k else full[:0]
        self._shadow[scene.camera] = _ShadowEntry(np.sort(top[full[top] > 0.0]))
        return float(np.max(full))


class EffectPlanner:
    """Plans a loop's frames with the registered (or given) models, keeping the expensive
    bounds between frames (module docstring).

    >>> planner = EffectPlanner(ErrorBudget(dn=0.1, px=0.01))          # doctest: +SKIP
    >>> plan = planner.plan(scene, camera_model, exposure_s)           # doctest: +SKIP
    """

    def __init__(
        self,
        budget: ErrorBudget | None = None,
        models: Iterable[EffectModel] | None = None,
        witnesses: int = 4,
    ) -> None:
        if witnesses < 1:
            raise ValueError(f"an effect planner needs ≥ 1 shadow witness pixel; got {witnesses}")
        self.budget = budget or ErrorBudget()
        self.models = None if models is None else tuple(models)
        self.witnesses = witnesses
        self.ticks = 0
        self._source = _CachingSource(self)

    @property
    def recomputed(self) -> dict[str, int]:
        """How often each kept quantity was computed afresh (star tables, full shadow maps)
        and how often the shadow's witness pixels answered instead (``shadow_witnessed``)."""
        src = self._source
        return {"stars": src.stars_computed, "shadow": src.shadows_computed,
                "shadow_witnessed": src.shadows_witnessed, "dust_kept": src.dust_kept}

    def plan(
        self, scene: Scene, camera_model: CameraModel, exposure_s: float, **context: Any
    ) -> EffectPlan:
        """Decide every effect of this tick's frame (``context``: as
        :func:`harness.effects.plan_effects`)."""
        t0 = (time.perf_counter(), time.thread_time())
        ctx = EffectContext(scene, camera_model, exposure_s, self.budget, **context)
        plan = decide_frame(FrameContext(ctx, self._source), self.models, t0)
        self.ticks += 1
        return plan
