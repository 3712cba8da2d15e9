"""The effect planner: one decision per effect, from the scene's switches and the models.

For every registered model (registry order) the planner reads the scene's switch:
``True``/``False`` is forced and kept; ``None`` is the planner's to decide, and the effect is
skipped exactly when every bound it has is within the budget (``bound_dn ≤ budget.dn`` and,
for a position effect, ``bound_px ≤ budget.px``). Each decision keeps the bound it claimed,
the cost estimate and the reason as a sentence; the plan resolves into a
:class:`renderer.scene.Effects` with no ``None`` left, a camera model with the skipped noise
terms removed, and a flat record for per-frame telemetry.

Switches without a model (``coma``, ``nucleus``) resolve ``None`` to on.

Assumptions and limitations: a decision is the frame's own; with
:class:`harness.effects.planner.EffectPlanner` the bounds behind it may come from an
earlier frame where they are proven to hold (or, for an effect that runs, where they
can only keep it running); a forced effect's bounds are not evaluated (it runs whatever
they are).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from dpu_interfaces.sim.camera import CameraModel
from harness.effects.budget import EffectContext, ErrorBudget
from harness.effects.context import FrameContext
from harness.effects.models import COMA_GRID_SHARE, EffectModel
from harness.effects.registry import registered_models
from renderer.scene import Effects, Scene

__all__ = ["EffectDecision", "EffectPlan", "decide_frame", "plan_effects"]

_EFFECT_FIELDS = tuple(f.name for f in dataclasses.fields(Effects))


@dataclass(frozen=True, slots=True)
class EffectDecision:
    """One effect's decision for one frame."""

    name: str  # an Effects field, or a sub-term such as "noise.dark"
    on: bool
    forced: bool  # the scene set the switch; the planner kept it
    bound_dn: float | None  # [DN] claimed bound on any pixel (None: not evaluated)
    bound_px: float | None  # [px] claimed bound on a centroid (None: not a position effect)
    cost_ms: float | None  # [ms] estimate of running it
    reason: str

    def to_record(self) -> dict[str, Any]:
        def num(x: float | None) -> float | None:
            return None if x is None or math.isnan(x) else float(x)

        return {
            "on": self.on,
            "forced": self.forced,
            "bound_dn": num(self.bound_dn),
            "bound_px": num(self.bound_px),
            "cost_ms": num(self.cost_ms),
            "reason": self.reason,
        }


@dataclass(frozen=True, slots=True)
class EffectPlan:
    decisions: tuple[EffectDecision, ...]
    budget: ErrorBudget
    planning_ms: float  # [ms] what planning this frame cost
    # [W m⁻² sr⁻¹ nm⁻¹] the adaptive coma grid's tolerance (renderer.reference.render's
    # coma_tolerance) when coma_per_pixel is off: its share of the budget at this exposure
    coma_tolerance_radiance: float | None = None
    # [ms] the planning thread's own CPU time (on a loaded machine, or beside the loop's
    # other threads, the wall time above also counts the waits for a core)
    planning_cpu_ms: float | None = None

    def decision(self, name: str) -> EffectDecision:
        for d in self.decisions:
            if d.name == name:
                return d
        raise KeyError(
            f"no decision named {name!r}; decided: {', '.join(d.name for d in self.decisions)}"
        )

    def is_on(self, name: str) -> bool:
        return self.decision(name).on

    @property
    def effects(self) -> Effects:
        """The resolved switches: every Effects field True or False."""
        on = {d.name: d.on for d in self.decisions if d.name in _EFFECT_FIELDS}
        return Effects(**on)

    def apply(self, scene: Scene) -> Scene:
        """``scene`` with its switches resolved by this plan."""
        return dataclasses.replace(scene, effects=self.effects)

    def camera_model(self, base: CameraModel) -> CameraModel:
        """``base`` with the PSF and the noise sub-terms that this plan skips removed (the
        shot and read noise follow the ``noise`` switch in the pipeline)."""
        changes: dict[str, Any] = {}
        if not self.is_on("psf"):
            changes.update(psf_sigma_px=0.0, psf_kernel=None)
        names = {d.name for d in self.decisions}
        if "noise.dark" in names and not self.is_on("noise.dark"):
            changes["dark_current_e_s"] = 0.0
        if "noise.hot_pixels" in names and not self.is_on("noise.hot_pixels"):
            changes["hot_pixel_fraction"] = 0.0
        return dataclasses.replace(base, **changes) if changes else base

    @property
    def skipped(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.decisions if not d.on and not d.forced)

    def to_record(self) -> dict[str, Any]:
        """Flat, JSON-ready telemetry: which effects ran and why."""
        return {
            "budget_dn": self.budget.dn,
            "budget_px": self.budget.px,
            "planning_ms": self.planning_ms,
            "planning_cpu_ms": self.planning_cpu_ms,
            "effects": {d.name: d.to_record() for d in self.decisions},
        }


def _within(bound: float | None, limit: float) -> bool:
    return bound is None or bound <= limit


def _decide(model: EffectModel, frame: FrameContext, switch: bool | None) -> EffectDecision:
    if switch is not None:
        state = "on" if switch else "off"
        return EffectDecision(
            model.name, bool(switch), True, None, None, None, f"forced {state} by the scene."
        )
    budget = frame.budget
    dn = float(model.bound_dn(frame))
    px = model.bound_px(frame)
    cost = float(model.cost_ms(frame))
    basis = model.basis(frame)
    skip = _within(dn, budget.dn) and _within(px, budget.px)
    px_text = "" if px is None else f" and {px:.3g} px"
    if skip:
        reason = (
            f"skipped: {basis}; it changes a pixel by at most {dn:.3g} DN{px_text}, within "
            f"the budget of {budget.dn:g} DN / {budget.px:g} px."
        )
    else:
        reason = (
            f"runs: {basis}; it can change a pixel by up to {dn:.3g} DN{px_text}, over the "
            f"budget of {budget.dn:g} DN / {budget.px:g} px."
        )
    return EffectDecision(model.name, not skip, False, dn, px, cost, reason)


def plan_effects(
    scene: Scene,
    camera_model: CameraModel,
    exposure_s: float,
    budget: ErrorBudget | None = None,
    *,
    models: Iterable[EffectModel] | None = None,
    **context: Any,
) -> EffectPlan:
    """Decide every effect of ``scene`` for one frame exposed for ``exposure_s``.

    ``context`` takes the optional :class:`EffectContext` fields: ``omega_CN_C_rad_s``
    (attitude rate during the exposure), ``display`` (the display in the loop),
    ``frame_interval_s`` and ``dust`` (dust-impact fluence), ``spacecraft``. One frame on
    its own; a loop plans with :class:`harness.effects.planner.EffectPlanner`, which keeps
    the expensive bounds between frames.
    """
    t0 = (time.perf_counter(), time.thread_time())
    ctx = EffectContext(scene, camera_model, exposure_s, budget or ErrorBudget(), **context)
    return decide_frame(FrameContext(ctx), models, t0)


def decide_frame(
    frame: FrameContext, models: Iterable[EffectModel] | None, t0: tuple[float, float]
) -> EffectPlan:
    """Every decision for ``frame`` (registry order unless ``models``); ``t0`` is when
    planning this frame began (perf_counter, thread_time), for the plan's ``planning_ms``
    and ``planning_cpu_ms``."""
    ctx = frame.inputs
    scene = ctx.scene
    decisions: list[EffectDecision] = []
    for model in registered_models() if models is None else tuple(models):
        head = model.name.split(".")[0]
        switch = getattr(scene.effects, head) if head in _EFFECT_FIELDS else None
        if "." in model.name and head in frame.decided and not frame.decided[head]:
            # A sub-term of an effect that is off is off with it.
            d = EffectDecision(model.name, False, False, 0.0, None, 0.0, f"off: {head} is off.")
        elif "." in model.name and switch is not None:
            d = _decide(model, frame, None)
        else:
            d = _decide(model, frame, switch)
        frame.decided[model.name] = d.on
        decisions.append(d)
    named = {d.name for d in decisions}
    for name in _EFFECT_FIELDS:
        if name not in named:
            switch = getattr(scene.effects, name)
            on = True if switch is None else bool(switch)
            why = "no model decides it, so it runs." if switch is None else "forced by the scene."
            decisions.append(EffectDecision(name, on, switch is not None, None, None, None, why))
    tol = COMA_GRID_SHARE * ctx.budget.dn / ctx.dn_per_radiance
    wall_ms = (time.perf_counter() - t0[0]) * 1e3
    cpu_ms = (time.thread_time() - t0[1]) * 1e3
    return EffectPlan(tuple(decisions), ctx.budget, wall_ms, tol, cpu_ms)
