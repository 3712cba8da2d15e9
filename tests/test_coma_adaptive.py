"""renderer.coma_adaptive: the coma layer from an adaptive grid of exact integrals.

Validates, against the per-pixel closed form (renderer.coma.coma_radiance along every
pixel ray, the reference renderer's own coma layer): the grid's coma is within the
tolerance it was given over the demo fly-by (10⁴ km → closest approach → out, NAVCAM
field at the demo's 512²), the four example scenes, with the shadow on and off, with the
camera outside a bounded coma (its limb in the field) and on a grid that is not a multiple
of the step; the exact zone (nucleus, shadow strip) is evaluated per pixel; with jets on
the renderer integrates every pixel (the cones' edges are not smooth).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from harness.trajectory_csv import read_trajectory_csv
from renderer.coma_adaptive import coma_radiance_adaptive
from renderer.reference import render
from renderer.scene import CameraPose, Jets, Scene
from renderer.scene_yaml import load_scene

ROOT = Path(__file__).parent.parent
SCENES = ROOT / "campaigns" / "scenes"


def _exact(scene: Scene) -> np.ndarray:
    fx = dataclasses.replace(scene.effects, coma_per_pixel=True, stars=False, nucleus=True)
    return render(dataclasses.replace(scene, effects=fx)).coma


def _grid(scene: Scene, tol: float | None) -> np.ndarray:
    fx = dataclasses.replace(scene.effects, coma_per_pixel=False, stars=False, nucleus=True)
    return render(dataclasses.replace(scene, effects=fx), coma_tolerance=tol).coma


def _flyby_scene(row: int, size: int) -> Scene:
    traj = read_trajectory_csv(ROOT / "campaigns/trajectories/demo_flyby_70kms.csv")
    base = load_scene(SCENES / "close.yaml")
    r, v = traj.r_BN_N_km[row], traj.v_BN_N_km_s[row]
    pose = CameraPose.looking_at(r, (0.0, 0.0, 0.0), v_CN_N_km_s=tuple(v))
    return dataclasses.replace(base, pose=pose, camera=base.camera.with_size(size, size),
                               effects=dataclasses.replace(base.effects, shadow=True))


@pytest.mark.parametrize("row", [0, 80, 150, 170])  # 10⁴ km, 5000 km, 1000 km, out
def test_demo_flyby_within_tolerance(row) -> None:
    scene = _flyby_scene(row, 512)
    exact = _exact(scene)
    tol = 2e-4 * float(exact.max())  # ≈ 0.01 DN at the benchmark's exposure
    got = _grid(scene, tol)
    assert np.all(np.isfinite(got))
    assert float(np.max(np.abs(got - exact))) <= tol


@pytest.mark.parametrize("name", ["far", "mid", "close", "inside"])
@pytest.mark.parametrize("shadow", [False, True])
def test_example_scenes_within_tolerance(name, shadow) -> None:
    s = load_scene(SCENES / f"{name}.yaml")
    scene = dataclasses.replace(s, camera=s.camera.with_size(200, 157),
                                effects=dataclasses.replace(s.effects, shadow=shadow))
    exact = _exact(scene)
    tol = 1e-4 * float(exact.max())
    got = _grid(scene, tol)
    assert float(np.max(np.abs(got - exact))) <= tol
    # the default tolerance is relative to the top grid's largest sample
    default = _grid(scene, None)
    assert float(np.max(np.abs(default - exact))) <= 1e-4 * float(exact.max())


def test_outer_limb_of_a_bounded_coma() -> None:
    """Camera 3000 km out, coma bounded at 2000 km: the √ edge of the chords crosses the
    field (the limb at asin(2/3) ≈ 41.8°, in a 90° field)."""
    s = load_scene(SCENES / "mid.yaml")
    pose = CameraPose.looking_at((3000.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    coma = dataclasses.replace(s.comet.coma, R_max_km=2000.0)
    cam = dataclasses.replace(s.camera.with_size(160, 160), focal_length_mm=0.5 * 160 *
                              s.camera.pixel_pitch_um * 1e-3)
    scene = dataclasses.replace(s, pose=pose, camera=cam,
                                comet=dataclasses.replace(s.comet, coma=coma))
    exact = _exact(scene)
    limb_px = np.count_nonzero((exact > 0) & (exact < 0.05 * exact.max()))
    assert limb_px > 0  # the limb is in the field
    tol = 1e-4 * float(exact.max())
    assert float(np.max(np.abs(_grid(scene, tol) - exact))) <= tol


def test_exact_zone_is_per_pixel_and_shrinks_the_work() -> None:
    scene = _flyby_scene(150, 256)  # closest approach: the nucleus spans ~25 px
    exact = _exact(scene)
    fx = dataclasses.replace(scene.effects, coma_per_pixel=False, stars=False)
    res = render(dataclasses.replace(scene, effects=fx))
    s_stop = res.nucleus.depth_km.reshape(-1)
    refined = coma_radiance_adaptive(scene, s_stop, True, 1e-4 * float(exact.max()))
    nucleus = np.isfinite(res.nucleus.depth_km)
    assert np.array_equal(refined.image[nucleus], exact[nucleus])
    assert refined.exact_fraction < 0.5
    assert refined.n_evaluated < 0.5 * exact.size


def test_jets_on_integrates_every_pixel() -> None:
    s = load_scene(SCENES / "close.yaml")
    comet = dataclasses.replace(s.comet, jets=Jets(strength=10.0))
    scene = dataclasses.replace(s, camera=s.camera.with_size(96, 96), comet=comet,
                                effects=dataclasses.replace(s.effects, jets=True))
    assert np.array_equal(_grid(scene, 1e-3), _exact(scene))
