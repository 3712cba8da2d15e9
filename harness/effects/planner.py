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
- **shadow** (the shadow cylinder's column per pixel, 3–5 ms near the nucleus): a value
  from an earlier tick is reused only to keep the shadow running — while it still exceeds
  the budget at this frame's exposure, for ``recheck_ticks`` ticks and within
  ``recheck_range`` of the range it was computed at. It can never skip the shadow: a frame
  whose reused value would be within the budget is recomputed exactly.
- **grains** need no memory: a closed-form upper bound of their expected count
  (``scene_bounds.expected_grains_upper_bound``) answers wherever it is already below
  ``p_exceed`` (the whole demo fly-by: ≤ 2e-3 against 1e-2), the view-pyramid integral
  elsewhere.

A running effect's ``bound_dn`` in the record may therefore be an earlier tick's (it only
ever kept the effect on); a skipped effect's bound is always one that holds for this frame.

Assumptions and limitations: one planner per loop (the caches are keyed by camera, so
several cameras may share one); not thread-safe.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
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
)
from renderer.scene import Scene, StarField

__all__ = ["EffectPlanner"]

_STAR_PAD_RAD = math.radians(5.0)  # the kept star cone's margin about the field's


@dataclass
class _ShadowEntry:
    range_km: float
    tick: int
    radiance: float  # [W m⁻² sr⁻¹ nm⁻¹]


class _CachingSource(BoundSource):
    """A BoundSource with memory across ticks (module docstring)."""

    def __init__(self, planner: EffectPlanner) -> None:
        self.planner = planner
        self.stars_computed = 0
        self.shadows_computed = 0
        self._tables: dict[StarField, StarTable] = {}
        self._local: dict[StarField, tuple[NDArray[np.float64], float, StarTable]] = {}
        self._shadow: dict[object, _ShadowEntry] = {}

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

    def shadow_peak_radiance(self, frame: FrameContext) -> float:
        scene = frame.scene
        p = self.planner
        range_km = float(np.linalg.norm(scene.pose.r_C))
        entry = self._shadow.get(scene.camera)
        if (
            entry is not None
            and p.ticks - entry.tick <= p.recheck_ticks
            and abs(range_km - entry.range_km) <= p.recheck_range * entry.range_km
            and entry.radiance * frame.dn_per_radiance > frame.budget.dn
        ):
            return entry.radiance  # keeps the shadow on, never skips it
        self.shadows_computed += 1
        value = super().shadow_peak_radiance(frame)
        self._shadow[scene.camera] = _ShadowEntry(range_km, p.ticks, value)
        return value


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
        recheck_ticks: int = 20,
        recheck_range: float = 0.05,
    ) -> None:
        if not (recheck_ticks >= 0 and recheck_range >= 0):
            raise ValueError(
                "an effect planner needs recheck_ticks ≥ 0 and recheck_range ≥ 0; got "
                f"{recheck_ticks} and {recheck_range}"
            )
        self.budget = budget or ErrorBudget()
        self.models = None if models is None else tuple(models)
        self.recheck_ticks = recheck_ticks
        self.recheck_range = recheck_range
        self.ticks = 0
        self._source = _CachingSource(self)

    @property
    def recomputed(self) -> dict[str, int]:
        """How often each kept quantity was computed afresh (star tables, shadow bounds)."""
        return {"stars": self._source.stars_computed, "shadow": self._source.shadows_computed}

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
