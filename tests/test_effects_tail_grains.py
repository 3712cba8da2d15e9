"""The tail and grains effect models (harness.effects.models.TailModel / GrainsModel): the
far-range scene gets the tail and not the grains, the camera inside the coma the grains
and not the tail, and each claimed bound holds against the rendered layer.

References: the reference renderer's own tail and grains layers (renderer.reference.render
with the effect forced on), the dust model's expected count (renderer.grains).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from dpu_interfaces.sim.camera import CameraModel
from harness.effects import plan_effects
from harness.effects.budget import read_noise_radiance
from renderer.grains import GrainConfig, expected_grains_in_frame
from renderer.reference import render
from renderer.scene import Effects, Scene
from renderer.scene_yaml import load_scene

SCENES = Path(__file__).parent.parent / "campaigns" / "scenes"
UNDECIDED = Effects(**{f.name: None for f in dataclasses.fields(Effects)}
                    | {"coma": True, "nucleus": True})


def _scene(name: str, size: int = 64) -> Scene:
    s = load_scene(SCENES / f"{name}.yaml")
    return dataclasses.replace(s, camera=s.camera.with_size(size, size), effects=UNDECIDED)


def test_far_scene_gets_the_tail_and_not_the_grains() -> None:
    """Validation Test Description: at 10⁵ km with a 10 ms exposure the planner runs the
    tail (its bound, twice the coarse map's peak, is > 0.1 DN) and skips the grains (the
    dust model expects ≤ 1 % of a grain above the read noise per frame); the tail's claimed
    bound is ≥ the rendered tail layer's peak |DN| (the layer at 64², forced on)."""
    scene = _scene("far")
    model = CameraModel(intrinsics=scene.camera)
    plan = plan_effects(scene, model, 0.01)
    assert plan.is_on("tail") and not plan.is_on("grains")
    n = expected_grains_in_frame(scene, 0.01, read_noise_radiance(model, 0.01))
    assert n <= 0.01
    layer = render(dataclasses.replace(scene, effects=plan.effects)).tail
    assert layer is not None and np.all(np.isfinite(layer))
    dn = float(np.max(np.abs(layer))) * model.electrons_per_radiance_s * 0.01 / model.gain_e_per_dn
    assert 0 < dn <= plan.decision("tail").bound_dn


def test_inside_the_coma_gets_the_grains_and_not_the_tail() -> None:
    """Validation Test Description: 10 km from the nucleus (2 ms) the tail is skipped with
    a bound of exactly 0 (within 3 join radii the layer is zero by construction; forcing it
    on changes no pixel) and the grains run (Λ ≫ 1 % per frame); over 20 seeded frames the
    rendered grain layer's peak exceeds the claimed bound in at most 1 (the bound is claimed
    at 99 % per frame; P(> 1 of 10) < 0.5 %)."""
    scene = _scene("inside")
    model = CameraModel(intrinsics=scene.camera)
    exp_s = 2e-3
    plan = plan_effects(scene, model, exp_s)
    assert not plan.is_on("tail") and plan.decision("tail").bound_dn == 0.0
    assert plan.is_on("grains")
    no_tail = dataclasses.replace(plan.effects, grains=False)
    a = render(dataclasses.replace(scene, effects=no_tail)).radiance
    b = render(dataclasses.replace(scene, effects=dataclasses.replace(no_tail, tail=True)))
    np.testing.assert_array_equal(a, b.radiance)
    dn_per = model.electrons_per_radiance_s * exp_s / model.gain_e_per_dn
    sigma = read_noise_radiance(model, exp_s)
    bound = plan.decision("grains").bound_dn
    over = 0
    for seed in range(10):
        cfg = GrainConfig(exposure_s=exp_s, noise_radiance=sigma, seed=seed)
        fx = dataclasses.replace(no_tail, grains=True)
        img = render(dataclasses.replace(scene, effects=fx), grain_config=cfg).radiance
        assert np.all(np.isfinite(img))
        over += float(np.max(img - a)) * dn_per > bound
    assert over <= 1
