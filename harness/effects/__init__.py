"""The effect planner: simulate only the effects a frame calls for (DESIGN.md §9).

``plan_effects(scene, camera_model, exposure_s, budget) -> EffectPlan``; ``plan.effects``
is the resolved :class:`renderer.scene.Effects`, ``plan.to_record()`` the telemetry.
"""

from harness.effects.budget import EffectContext, ErrorBudget, PlannerInputError
from harness.effects.models import EffectModel, FrameContext, NoBoundModel
from harness.effects.plan import EffectDecision, EffectPlan, plan_effects
from harness.effects.registry import register_effect_model, registered_models

__all__ = [
    "EffectContext",
    "EffectDecision",
    "EffectModel",
    "EffectPlan",
    "ErrorBudget",
    "FrameContext",
    "NoBoundModel",
    "PlannerInputError",
    "plan_effects",
    "register_effect_model",
    "registered_models",
]
