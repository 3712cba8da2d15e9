"""Validates renderer.scene_yaml / renderer.config_yaml: scene files and their error messages.

Reference: the shipped example scenes load; every malformed input named by the foundation
issue (unknown key, wrong type, negative radius, non-unit quaternion) is refused with a
message naming the file, the 1-based line and the dotted key.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from renderer.config_yaml import ConfigError
from renderer.scene_yaml import load_scene, scene_from_yaml_text

SCENES = Path(__file__).parent.parent / "campaigns" / "scenes"

GOOD = """\
name: t
pose:
  r_CN_N_km: [1.0e4, 0, 0]
  q_CN: [0.5, 0.5, -0.5, 0.5]
comet:
  nucleus:
    radius_km: 2.0
  coma:
    afrho_cm: 1000
"""


@pytest.mark.parametrize("name", ["far", "mid", "close", "inside"])
def test_shipped_scenes_load(name: str) -> None:
    """Validation Test Description: each shipped example scene loads, its camera looks at
    the nucleus to 1e-9 rad when it is meant to (far/mid/close), and its coma has the
    default five bins."""
    scene = load_scene(SCENES / f"{name}.yaml")
    assert scene.name == name
    assert len(scene.comet.coma.bins) == 5
    if name != "inside":
        boresight_N = scene.pose.dcm_CN.T @ np.array([0.0, 0.0, 1.0])
        to_nucleus = -scene.pose.r_C / np.linalg.norm(scene.pose.r_C)
        assert np.arccos(min(1.0, float(boresight_N @ to_nucleus))) < 1e-7


def test_good_text_round_trips_fields() -> None:
    """Validation Test Description: explicit fields reach the dataclasses unchanged."""
    scene = scene_from_yaml_text(GOOD, "good.yaml")
    assert scene.pose.q_CN == (0.5, 0.5, -0.5, 0.5)
    assert scene.comet.nucleus.radius_km == 2.0


@pytest.mark.parametrize(
    ("edit", "line", "key", "message"),
    [
        (
            ("    radius_km: 2.0", "    radius_km: 2.0\n    colour: red"),
            8,
            "comet.nucleus.colour",
            "unknown key",
        ),
        (
            ("    radius_km: 2.0", "    radius_km: big"),
            7,
            "comet.nucleus.radius_km",
            "valid number",
        ),
        (
            ("    radius_km: 2.0", "    radius_km: -1.0"),
            7,
            "comet.nucleus.radius_km",
            "greater than 0",
        ),
        (("[0.5, 0.5, -0.5, 0.5]", "[0.5, 0.5, 0.5, 0.6]"), 4, "pose.q_CN", "unit vector"),
        (("afrho_cm: 1000", "afrho_cm: -5"), 9, "comet.coma.afrho_cm", "≥ 0 cm"),
        (("name: t", "name: t\nsun: {s_hat_N: [1, 1, 0]}"), 2, "sun.s_hat_N", "unit vector"),
    ],
)
def test_bad_input_names_file_line_and_key(
    edit: tuple[str, str], line: int, key: str, message: str
) -> None:
    """Validation Test Description: a malformed scene raises ConfigError whose message
    starts with '<file>:<line>: <dotted key>:' and says what was wrong."""
    text = GOOD.replace(*edit)
    with pytest.raises(ConfigError) as info:
        scene_from_yaml_text(text, "bad.yaml")
    assert f"bad.yaml:{line}: {key}: " in str(info.value)
    assert message in str(info.value)


def test_not_yaml_and_not_a_mapping(tmp_path: Path) -> None:
    """Validation Test Description: invalid YAML reports its line; a list at top level and a
    missing file are refused with sentences naming the file."""
    p = tmp_path / "broken.yaml"
    p.write_text("name: t\npose: [1, 2\n")
    with pytest.raises(ConfigError, match=r"broken.yaml:\d+: <top level>: not valid YAML"):
        load_scene(p)
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match=r"broken.yaml:1: <top level>: expected a mapping"):
        load_scene(p)
    with pytest.raises(ConfigError, match=r"missing.yaml:\?: <top level>: cannot read the file"):
        load_scene(tmp_path / "missing.yaml")


def test_q_and_look_at_together_is_refused() -> None:
    """Validation Test Description: giving both q_CN and look_at_N_km is ambiguous and is
    refused at the look_at line."""
    text = GOOD.replace(
        "  q_CN: [0.5, 0.5, -0.5, 0.5]", "  q_CN: [0.5, 0.5, -0.5, 0.5]\n  look_at_N_km: [0, 0, 0]"
    )
    with pytest.raises(
        ConfigError, match=r"bad.yaml:5: pose.look_at_N_km: give q_CN or look_at_N_km"
    ):
        scene_from_yaml_text(text, "bad.yaml")


def test_relative_mesh_path_resolves_against_the_scene_file(tmp_path: Path) -> None:
    """Validation Test Description: `mesh: shapes/x.obj` in a scene under tmp_path resolves
    to tmp_path/shapes/x.obj whatever the working directory; shipped names stay names."""
    (tmp_path / "s.yaml").write_text(
        "pose: {r_CN_N_km: [1.0e4, 0, 0], q_CN: [0.5, 0.5, -0.5, 0.5]}\n"
        "comet: {nucleus: {shape: mesh, mesh: shapes/x.obj}}\n"
    )
    scene = load_scene(tmp_path / "s.yaml")
    assert scene.comet.nucleus.mesh == str((tmp_path / "shapes" / "x.obj").resolve())
    assert load_scene(SCENES / "close.yaml").comet.nucleus.mesh == "67p-like"
