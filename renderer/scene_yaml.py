"""Scene files: YAML with two shorthands on top of :class:`renderer.scene.Scene`'s fields.

- ``pose.look_at_N_km: [x, y, z]`` (with optional ``pose.up_N``) instead of ``q_CN``;
- ``comet.coma.afrho_cm: 1000`` instead of ``bins``: the documented default bin set scaled
  so that the A(0°)fρ of the density's isotropic part is 1000 cm
  (:func:`renderer.coma_model.default_bins`; ``K1``/``K2`` may sit beside it). What an
  observer measures includes the K terms, 1 + K2(1 + cos²α)/4 times more (5–10 % with the
  default K2 = 0.2); to give that instead, write ``afrho_observed_cm`` and the phase angle
  of the measurement ``afrho_phase_deg`` (:func:`renderer.coma_model.isotropic_afrho_cm`).

A relative ``comet.nucleus.mesh`` path is resolved against the scene file's folder.

Everything else is the dataclasses' fields by name. An unknown key, a wrong type, a
negative radius or a non-unit quaternion is a :class:`ConfigError` naming file, line, key.
"""

from __future__ import annotations

import inspect
import math
from pathlib import Path
from typing import Any

from renderer.coma_model import default_bins, isotropic_afrho_cm
from renderer.config_yaml import ConfigError, LineMap, load_config, load_yaml_with_lines
from renderer.config_yaml import validate_with_lines as _validate
from renderer.nucleus import SHIPPED_MESHES
from renderer.scene import CameraPose, Scene

__all__ = ["load_scene", "scene_from_yaml_text", "expand_scene_shorthands"]


def expand_scene_shorthands(data: dict[str, Any], lines: LineMap, source: str) -> dict[str, Any]:
    """Replace the look-at and Afρ shorthands by the fields they stand for."""
    data = dict(data)
    pose = data.get("pose")
    if isinstance(pose, dict) and "look_at_N_km" in pose:
        pose = dict(pose)
        if "q_CN" in pose:
            raise ConfigError(
                source,
                [
                    (
                        lines.line_of(("pose", "look_at_N_km")),
                        "pose.look_at_N_km",
                        "give q_CN or look_at_N_km, not both",
                    )
                ],
            )
        target = pose.pop("look_at_N_km")
        up = pose.pop("up_N", (0.0, 0.0, 1.0))
        try:
            r = [float(c) for c in pose["r_CN_N_km"]]
            looked = CameraPose.looking_at(r, [float(c) for c in target], [float(c) for c in up])
        except (KeyError, TypeError, ValueError) as err:
            raise ConfigError(
                source,
                [
                    (
                        lines.line_of(("pose",)),
                        "pose",
                        f"look_at_N_km needs r_CN_N_km and 3-vectors: {err}",
                    )
                ],
            ) from err
        pose["q_CN"] = list(looked.q_CN)
        data["pose"] = pose
    comet = data.get("comet")
    coma = comet.get("coma") if isinstance(comet, dict) else None
    if isinstance(coma, dict) and ("afrho_cm" in coma or "afrho_observed_cm" in coma):
        data["comet"] = {**comet, "coma": _afrho_bins(coma, lines, source)}
    nucleus = comet.get("nucleus") if isinstance(comet, dict) else None
    mesh = nucleus.get("mesh") if isinstance(nucleus, dict) else None
    if isinstance(mesh, str) and mesh not in SHIPPED_MESHES and not Path(mesh).is_absolute():
        # A mesh path is relative to the scene file, not to wherever the tool was started.
        resolved = str((Path(source).parent / mesh).resolve())
        data["comet"] = {**data["comet"], "nucleus": {**nucleus, "mesh": resolved}}
    return data


def _number(value: Any, key: str, lines: LineMap, source: str, what: str) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value >= 0):
        path = ("comet", "coma", key)
        raise ConfigError(
            source, [(lines.line_of(path), f"comet.coma.{key}", f"expected {what}, got {value!r}")]
        )
    return float(value)


def _afrho_bins(coma: dict[str, Any], lines: LineMap, source: str) -> dict[str, Any]:
    """The coma block with its Afρ shorthand replaced by the default bins it stands for."""
    coma = dict(coma)
    given = [k for k in ("bins", "afrho_cm", "afrho_observed_cm") if k in coma]
    if len(given) > 1:
        key = given[1]
        raise ConfigError(source, [(lines.line_of(("comet", "coma", key)), f"comet.coma.{key}",
                                    f"give one of bins, afrho_cm, afrho_observed_cm; got {given}")])
    shape = {k: coma.pop(k) for k in ("K1", "K2") if k in coma}
    if "afrho_cm" in coma:
        afrho = _number(coma.pop("afrho_cm"), "afrho_cm", lines, source, "a number ≥ 0 cm")
        if "afrho_phase_deg" in coma:
            raise ConfigError(source, [(lines.line_of(("comet", "coma", "afrho_phase_deg")),
                                        "comet.coma.afrho_phase_deg",
                                        "afrho_phase_deg goes with afrho_observed_cm")])
    else:
        observed = _number(coma.pop("afrho_observed_cm"), "afrho_observed_cm", lines, source,
                           "a number ≥ 0 cm")
        if "afrho_phase_deg" not in coma:
            raise ConfigError(source, [(lines.line_of(("comet", "coma", "afrho_observed_cm")),
                                        "comet.coma.afrho_observed_cm",
                                        "afrho_observed_cm needs afrho_phase_deg, the phase "
                                        "angle it was measured at")])
        phase = _number(coma.pop("afrho_phase_deg"), "afrho_phase_deg", lines, source,
                        "a phase angle in [0, 180]°")
        if phase > 180:
            raise ConfigError(source, [(lines.line_of(("comet", "coma", "afrho_phase_deg")),
                                        "comet.coma.afrho_phase_deg",
                                        f"expected a phase angle in [0, 180]°, got {phase}")])
        k2 = shape.get("K2", inspect.signature(default_bins).parameters["K2"].default)
        afrho = isotropic_afrho_cm(observed, float(k2), phase)
    key = ("comet", "coma")
    try:
        coma["bins"] = list(default_bins(afrho, **shape))
    except (ValueError, TypeError) as err:
        raise ConfigError(source, [(lines.line_of(key), "comet.coma", str(err))]) from err
    return coma


def load_scene(path: str | Path) -> Scene:
    """Load and validate a scene file."""
    return load_config(path, Scene, preprocess=expand_scene_shorthands)


def scene_from_yaml_text(text: str, source: str = "<string>") -> Scene:
    """Load a scene from YAML text (for tests and for scenes embedded in scenarios)."""
    data, lines = load_yaml_with_lines(text, source)
    if not isinstance(data, dict):
        raise ConfigError(
            source, [(1, "", f"expected a mapping of keys, got {type(data).__name__}")]
        )
    return _validate(Scene, expand_scene_shorthands(data, lines, source), lines, source)
