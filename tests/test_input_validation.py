"""Validates that scenario and scene files are checked at load, with file, line and key.

Each case is an input that the old loaders accepted and that failed later (an
OverflowError or a 75 GiB allocation seconds into the run, a 0-frame run, a silent
1 km fly-by, a second ``time:`` block that reset the first) or never (a NaN quaternion
that passed the unit-norm check, an infinite heliocentric distance that rendered).
Reference: the error message must name the file, the line of the offending key and the
dotted key; the tests assert all three.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from harness.scenario import load_scenario
from renderer.config_yaml import ConfigError
from renderer.scene_yaml import load_scene

SCENES = Path(__file__).resolve().parents[1] / "campaigns" / "scenes"

BASE = """\
name: t
scene: scene.yaml
trajectory:
  kind: flyby
  miss_km: 1000.0
  v_hat_N: [1.0, 0.0, 0.0]
time:
  t_start_s: -1.0
  t_end_s: 1.0
render:
  size_px: 64
"""


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    shutil.copy(SCENES / "far.yaml", tmp_path / "scene.yaml")
    return tmp_path


def _load(folder: Path, text: str) -> str:
    p = folder / "s.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_scenario(p)
    return str(err.value)


def test_base_scenario_loads(folder: Path) -> None:
    """Validation Test Description: the template the other cases edit is valid."""
    (folder / "s.yaml").write_text(BASE)
    assert load_scenario(folder / "s.yaml").render.size_px == 64


@pytest.mark.parametrize(
    "old, new, line, key",
    [
        ("t_end_s: 1.0", "t_end_s: .inf", 9, "time.t_end_s"),
        ("t_start_s: -1.0", "t_start_s: .nan", 8, "time.t_start_s"),
        ("v_hat_N: [1.0, 0.0, 0.0]", "v_hat_N: [.nan, 0, 0]", 6, "trajectory.v_hat_N[0]"),
        ("miss_km: 1000.0", "miss_km: true", 5, "trajectory.miss_km"),
        ("size_px: 64", "size_px: 100000", 11, "render.size_px"),
        ("t_end_s: 1.0", "t_end_s: -2.0", 7, "time"),
        ("v_hat_N: [1.0, 0.0, 0.0]", "v_hat_N: [0, 0, 0]", 3, "trajectory"),
    ],
    ids=["inf", "nan", "nan-vector", "bool", "size", "order", "zero-vector"],
)
def test_scenario_value_refused_at_its_line(
    folder: Path, old: str, new: str, line: int, key: str
) -> None:
    """Validation Test Description: a non-finite number, a boolean where a number belongs,
    an image side over the maximum, an empty span or a zero direction is refused at load,
    naming the file, the line and the key."""
    msg = _load(folder, BASE.replace(old, new))
    assert f"s.yaml:{line}: {key}:" in msg


def test_duplicate_key_refused(folder: Path) -> None:
    """Validation Test Description: a second ``time:`` block is an error at its line that
    points at the first (PyYAML alone keeps the last: t_end_s went back to its default)."""
    msg = _load(folder, BASE + "time:\n  camera_rate_hz: 5.0\n")
    assert "s.yaml:12: time: duplicate key (first given at line 7)" in msg


def test_missing_files_found_at_load(folder: Path) -> None:
    """Validation Test Description: a missing scene or trajectory file is found at load
    (not 8–11 s into the run) and the error points at the scenario line naming it."""
    text = BASE.replace("scene: scene.yaml", "scene: nowhere.yaml").replace(
        "kind: flyby", "kind: csv\n  file: traj.csv"
    )
    msg = _load(folder, text)
    assert "s.yaml:2: scene: no such file" in msg
    assert "s.yaml:5: trajectory.file: no such file" in msg


def test_size_limit_is_configurable(folder: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Validation Test Description: the image-side maximum comes from
    $COMET_HIL_MAX_IMAGE_PX (default 8192), so a lab can raise or lower it."""
    monkeypatch.setenv("COMET_HIL_MAX_IMAGE_PX", "32")
    msg = _load(folder, BASE)
    assert "s.yaml:11: render.size_px:" in msg and "maximum image side of 32 px" in msg


@pytest.mark.parametrize(
    "old, new, key",
    [
        ("r_h_au: 1.0", "r_h_au: .inf", "sun.r_h_au"),
        ("r_h_au: 1.0", "r_h_au: true", "sun.r_h_au"),
    ],
)
def test_scene_value_refused(tmp_path: Path, old: str, new: str, key: str) -> None:
    """Validation Test Description: an infinite or boolean heliocentric distance in a
    scene file is refused at load at its line (the old loader rendered ``.inf``)."""
    text = (SCENES / "far.yaml").read_text()
    assert old in text
    p = tmp_path / "far.yaml"
    p.write_text(text.replace(old, new))
    line = 1 + text.splitlines().index(next(ln for ln in text.splitlines() if old in ln))
    with pytest.raises(ConfigError) as err:
        load_scene(p)
    assert f"far.yaml:{line}: {key}:" in str(err.value)


def test_nan_quaternion_refused(tmp_path: Path) -> None:
    """Validation Test Description: a q_CN of NaNs fails (the old unit-norm check
    ``abs(norm − 1) > tol`` is False for NaN, so it passed)."""
    from renderer.scene import CameraPose

    with pytest.raises(ValueError, match="q_CN"):
        CameraPose(r_CN_N_km=(1.0, 0.0, 0.0), q_CN=(float("nan"),) * 4)
    p = tmp_path / "q.yaml"
    p.write_text("pose:\n  r_CN_N_km: [1.0e4, 0, 0]\n  q_CN: [.nan, .nan, .nan, .nan]\n")
    with pytest.raises(ConfigError, match=r"q.yaml:3: pose.q_CN"):
        load_scene(p)


def test_scene_camera_size_refused_before_allocation(tmp_path: Path) -> None:
    """Validation Test Description: a scene camera of 10⁵ px on a side is refused when
    the scene is validated (before any frame is allocated), at its line."""
    p = tmp_path / "big.yaml"
    p.write_text(
        "pose:\n  r_CN_N_km: [1.0e4, 0, 0]\ncamera:\n  width_px: 100000\n  height_px: 64\n"
    )
    with pytest.raises(ConfigError, match=r"big.yaml:4: camera.width_px: .*maximum image side"):
        load_scene(p)


def test_render_size_refused_before_loading(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Validation Test Description: ``comet-hil render --size 100000`` exits with status 2
    and a usage error naming the limit, before any scene is loaded (it used to fail after
    3–8 s with "Unable to allocate 74.5 GiB")."""
    from harness.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["render", str(tmp_path / "absent.yaml"), "--out", str(tmp_path / "x.npy"),
              "--size", "100000"])
    assert exc.value.code == 2
    assert "--size = 100000 px exceeds the maximum image side of 8192 px" in (
        capsys.readouterr().err
    )
