"""The effect planner: simulate only the effects a frame calls for (DESIGN.md §9).

``plan_effects(scene, camera_model, exposure_s, budget) -> EffectPlan`` for one frame;
``EffectPlanner(budget).plan(scene, camera_model, exposure_s)`` for a loop's frames (the
expensive bounds kept between them); ``plan.effects`` is the resolved
:class:`renderer.scene.Effects`, ``plan.to_record()`` the telemetry.
"""

from harness.effects.budget import EffectContext, ErrorBudget, PlannerInputError
from harness.effects.context import BoundSource, FrameContext
from harness.effects.models import EffectModel, NoBoundModel
from harness.effects.plan import EffectDecision, EffectPlan, plan_effects
from harness.effects.planner import EffectPlanner
from harness.effects.registry import register_effect_model, registered_models

__all__ = [
    "BoundSource",
    "EffectContext",
    "EffectDecision",
    "EffectModel",
    "EffectPlan",
    "EffectPlanner",
    "ErrorBudget",
    "FrameContext",
    "NoBoundModel",
    "PlannerInputError",
    "plan_effects",
    "register_effect_model",
    "registered_models",
]
