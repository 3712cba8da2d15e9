"""The registry of effect models: the planner asks each registered model, in order.

Another module plugs in with :func:`register_effect_model`, which replaces the model of the
same name in place (keeping its position in the decision order), e.g. a ``GrainsModel``
with another ``p_exceed``.

Assumptions and limitations: one process-wide registry; registration is not thread-safe
(register at import time, before planning starts).
"""

from __future__ import annotations

from harness.effects.models import EffectModel, default_models

__all__ = ["register_effect_model", "registered_models", "reset_registry"]

_MODELS: list[EffectModel] = list(default_models())


def registered_models() -> tuple[EffectModel, ...]:
    return tuple(_MODELS)


def register_effect_model(model: EffectModel) -> None:
    """Add ``model`` (or replace the one of the same ``name``)."""
    for attr in ("name", "cost_ms", "bound_dn", "bound_px", "basis"):
        if not hasattr(model, attr):
            raise TypeError(
                f"an effect model needs name, cost_ms, bound_dn, bound_px and basis; "
                f"{type(model).__name__} has no {attr!r}"
            )
    for i, existing in enumerate(_MODELS):
        if existing.name == model.name:
            _MODELS[i] = model
            return
    _MODELS.append(model)


def reset_registry() -> None:
    """Back to the shipped models (for tests)."""
    _MODELS[:] = default_models()
