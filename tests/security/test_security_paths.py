"""Confined file access: every path a client names resolves inside the server's roots, and
no response carries a file's content or a resolved absolute path."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest
from security_fixtures import AUTH, SECRET_LINE, YAML, campaign, make_settings, service


def _refused(r, key: str) -> str:  # noqa: ANN001
    assert r.status_code == 422, r.text
    assert any(p["key"].startswith(key) for p in r.json()["detail"]), r.json()
    assert "root:x" not in r.text and "secret-content" not in r.text
    return r.text


@pytest.mark.parametrize("scenario", ["/etc/passwd", "../outside/secret.yaml",
                                      "../../../../../../etc/passwd"])
def test_scenario_outside_the_roots_is_refused(tmp_path: Path, scenario: str) -> None:
    """Validation Test Description: ``scenario:`` as an absolute path, a ``../`` traversal
    to a planted file, and a deep traversal to /etc/passwd → 422 naming the key
    ``scenario`` before any run starts; the response carries none of the file's text
    (old code: 202, and the run's error listed every line of the file)."""
    with service(tmp_path) as client:
        text = _refused(client.post("/campaigns", content=campaign(scenario=scenario),
                                    headers=YAML), "scenario")
        assert "outside the server's file roots" in text
        assert client.get("/campaigns", headers=AUTH).json()["count"] == 0


def test_symlink_out_of_the_roots_is_refused(tmp_path: Path) -> None:
    """Validation Test Description: a symlink inside campaigns_dir that points at a file
    outside it is followed and refused (422, key ``scenario``), as is a symlinked folder."""
    settings = make_settings(tmp_path)
    (settings.campaigns_dir / "link.yaml").symlink_to(tmp_path / "outside" / "secret.yaml")
    (settings.campaigns_dir / "dir").symlink_to(tmp_path / "outside")
    with service(tmp_path) as client:
        for name in ("link.yaml", "dir/secret.yaml"):
            _refused(client.post("/campaigns", content=campaign(scenario=name), headers=YAML),
                     "scenario")


@pytest.mark.parametrize(
    "grid, key",
    [
        ("{scene: [/etc/passwd]}", "vary.grid.scene"),
        ("{trajectory.file: [/etc/shadow]}", "vary.grid.trajectory.file"),
        ("{stars.path: [../outside/secret.yaml]}", "vary.grid.stars.path"),
        ("{source_dir: [/etc]}", "vary.grid.source_dir"),
        ("{trajectory: [{kind: csv, file: /etc/passwd}]}", "vary.grid.trajectory"),
    ],
)
def test_override_paths_outside_the_roots_are_refused(tmp_path: Path, grid: str, key: str
                                                      ) -> None:
    """Validation Test Description: overrides that name a file (``scene``,
    ``trajectory.file``, ``stars.path``, a mapping holding ``file``) outside the roots, and
    any ``source_dir`` override, → 422 naming the override's key (old code: 202)."""
    with service(tmp_path) as client:
        _refused(client.post("/campaigns", content=campaign(grid=grid), headers=YAML), key)


def test_paths_inside_scenario_and_scene_files_are_confined(tmp_path: Path) -> None:
    """Validation Test Description: a scenario inside the roots whose ``trajectory.file``
    points outside → 422 naming the scenario file, its line and the key; a scene file it
    names whose ``comet.nucleus.mesh`` points outside → 422 likewise."""
    settings = make_settings(tmp_path)
    (settings.campaigns_dir / "traj.yaml").write_text(
        "scene: scene.yaml\ntrajectory:\n  kind: csv\n  file: /etc/passwd\n")
    (settings.campaigns_dir / "mesh.yaml").write_text("scene: scene.yaml\n")
    (settings.campaigns_dir / "scene.yaml").write_text(
        "comet:\n  nucleus:\n    mesh: ../outside/secret.yaml\n")
    with service(tmp_path) as client:
        text = _refused(client.post("/campaigns", content=campaign(scenario="traj.yaml"),
                                    headers=YAML), "scenario")
        assert "traj.yaml:4: trajectory.file" in text
        text = _refused(client.post("/campaigns", content=campaign(scenario="mesh.yaml"),
                                    headers=YAML), "scenario")
        assert "scene.yaml:3: comet.nucleus.mesh" in text


def test_baseline_outside_the_roots_is_refused(tmp_path: Path) -> None:
    """Validation Test Description: ``baseline.path`` naming a JSON file outside the roots
    → 422 naming ``baseline.path`` (old code: accepted, and the campaign error quoted the
    file's JSON)."""
    extra = f"baseline: {{path: {tmp_path / 'outside' / 'secret.json'}}}\n"
    with service(tmp_path) as client:
        _refused(client.post("/campaigns", content=campaign(extra=extra), headers=YAML),
                 "baseline.path")


def test_a_bad_baseline_inside_the_roots_is_reported_without_its_content(tmp_path: Path
                                                                        ) -> None:
    """Validation Test Description: a baseline inside the roots that is not a mapping of
    numbers fails the campaign with an error naming the file but none of its content."""
    settings = make_settings(tmp_path)
    (settings.campaigns_dir / "base.json").write_text(json.dumps({"k": SECRET_LINE}))
    extra = "thresholds: [{metric: peak_i_over_f, le: 1.0}]\nbaseline: {path: base.json}\n"
    with service(tmp_path) as client:
        r = client.post("/campaigns", content=campaign(seeds=1, extra=extra), headers=YAML)
        assert r.status_code == 202, r.text
        cid = r.json()["id"]
        deadline = time.monotonic() + 60
        while (body := client.get(f"/campaigns/{cid}", headers=AUTH).json())["status"] not in (
                "completed", "failed") and time.monotonic() < deadline:
            time.sleep(0.1)
        assert body["status"] == "failed" and "base.json" in body["error"]
        assert "secret-content" not in json.dumps(body)


def test_missing_scenario_does_not_reveal_the_resolved_path(tmp_path: Path) -> None:
    """Validation Test Description: a scenario that does not exist → 422 quoting the path
    as written, never the server's absolute folder (old code: the resolved absolute path)."""
    with service(tmp_path) as client:
        r = client.post("/campaigns", content=campaign(scenario="nope.yaml"), headers=YAML)
        assert r.status_code == 422 and "'nope.yaml'" in r.text
        assert str(tmp_path) not in r.text and os.sep + "campaigns" not in r.text


def test_allowed_paths_setting_admits_a_folder(tmp_path: Path) -> None:
    """Validation Test Description: positive control — the same outside folder is accepted
    once it is listed in the ``allowed_paths`` setting (202)."""
    outside = tmp_path / "outside"
    make_settings(tmp_path)  # plants the folders
    (outside / "toy.yaml").write_text((tmp_path / "campaigns" / "toy_scenario.yaml").read_text())
    with service(tmp_path, allowed_paths=(outside,)) as client:
        r = client.post("/campaigns", content=campaign(scenario=str(outside / "toy.yaml")),
                        headers=YAML)
        assert r.status_code == 202, r.text
