"""Validates the loop's effect planner (harness.effects.planner) and its cheap bounds.

Each cheap bound is checked against the expensive computation it stands in for (the
per-pixel shadow column, the view-pyramid grain integral, the projected star field), and the
planner over a run of ticks against a fresh plan of every frame: it may run more (a looser
bound), never skip what the fresh plan runs.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dpu_interfaces.sim.camera import CameraModel
from harness.effects import EffectPlanner, ErrorBudget, plan_effects
from harness.effects.budget import read_noise_radiance
from harness.effects.frame_pipeline import display_for_exposure, saturation_radiance
from harness.effects.scene_bounds import (
    StarTable,
    brightest_star,
    brightest_star_in_cone,
    coma_peak_radiance,
    expected_grains_upper_bound,
    field_geometry,
    nucleus_peak_radiance,
    shadow_radiance_bound,
)
from renderer.grains import expected_grains_in_frame
from renderer.scene import CameraPose, Effects, Scene
from renderer.scene_yaml import load_scene

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
PLANNED = Effects(**{f.name: None for f in dataclasses.fields(Effects)} | {"coma": True,
                                                                            "nucleus": True})


def _template(size: int) -> Scene:
    scene = load_scene(ROOT / "campaigns/scenes/close.yaml")
    return dataclasses.replace(scene, camera=scene.camera.with_size(size, size))


def _flyby_frame(template: Scene, t_s: float) -> tuple[Scene, np.ndarray, np.ndarray]:
    """The demo fly-by's camera at t (70 km/s, 1000 km miss), on the nucleus."""
    r = np.array([70.0 * t_s, 1000.0, 0.0])
    v = np.array([70.0, 0.0, 0.0])
    pose = CameraPose.looking_at(r, (0.0, 0.0, 0.0), v_CN_N_km_s=tuple(v))
    return dataclasses.replace(template, pose=pose, effects=PLANNED), r, v


def _exposure(scene: Scene, model: CameraModel) -> float:
    geom = field_geometry(scene)
    peak = coma_peak_radiance(scene, geom) + nucleus_peak_radiance(scene, geom)
    return float(np.clip(0.7 * saturation_radiance(model, 1.0) / peak, 1e-4, 0.5))


def _random_poses(n: int, seed: int) -> list[CameraPose]:
    """Cameras from 10 km to 10⁵ km looking near the nucleus or along its shadow axis."""
    rng = np.random.default_rng(seed)
    s_hat = np.array([-0.5, 0.8660254037844386, 0.0])
    poses = []
    for _ in range(n):
        r = rng.normal(size=3)
        r *= 10 ** rng.uniform(1, 5) / np.linalg.norm(r)
        rng_r = float(np.linalg.norm(r))
        target = -s_hat * rng.uniform(0, 3) * rng_r + rng.normal(size=3) * 0.01 * rng_r
        poses.append(CameraPose.looking_at(tuple(r), tuple(target),
                                           v_CN_N_km_s=tuple(rng.normal(size=3) * 40)))
    return poses


def test_shadow_preselection_against_every_pixel() -> None:
    """Validation Test Description: the shadow bound with its row-wise preselection of the
    near-axis pixels equals, bit for bit, the bound that tests every pixel, on 80 random
    cameras (10 km – 10⁵ km, many looking along the shadow axis)."""
    template = _template(96)
    crossing = 0
    for pose in _random_poses(80, seed=1):
        scene = dataclasses.replace(template, pose=pose)
        fast = shadow_radiance_bound(scene)
        full = shadow_radiance_bound(scene, preselect=False)
        np.testing.assert_array_equal(fast, full)
        crossing += bool(np.any(full > 0))
    assert crossing >= 40  # the cases do exercise the cylinder


def test_grains_upper_bound_against_the_pyramid_integral() -> None:
    """Validation Test Description: the closed-form bound of the expected resolved grains
    is ≥ the view-pyramid quadrature (renderer.grains.expected_grains_in_frame) over the
    demo fly-by (10⁴ km to closest approach) and on random cameras; and along the fly-by
    it stays under the grains model's 1 % threshold on the demo's 512² grid, so the planner
    needs no integral there."""
    demo = _template(512)
    scenes = [_flyby_frame(demo, t)[0] for t in np.linspace(-150, 20, 12)]
    scenes += [dataclasses.replace(_template(128), pose=p) for p in _random_poses(20, seed=2)]
    for n, scene in enumerate(scenes):
        model = CameraModel(intrinsics=scene.camera)
        t_exp = _exposure(scene, model)
        sigma = read_noise_radiance(model, t_exp)
        upper = expected_grains_upper_bound(scene, t_exp, sigma, field_geometry(scene))
        exact = expected_grains_in_frame(scene, t_exp, sigma)
        assert upper >= exact, (n, upper, exact)
        if n < 12:
            assert upper <= 0.01


def test_star_cone_bound_against_the_projected_field() -> None:
    """Validation Test Description: the brightest star in the field's circumscribed cone
    (one pass over the star table) is at least as bright as the brightest star that
    renderer.stars.project_stars puts in the field, and counts at least as many, on 40
    random attitudes with velocities up to ~70 km/s (aberration)."""
    template = _template(256)
    table = StarTable.of(template.stars)
    for pose in _random_poses(40, seed=3):
        scene = dataclasses.replace(template, pose=pose)
        stars, peak = brightest_star(scene)
        bound = brightest_star_in_cone(scene, table)
        assert bound.peak_radiance >= peak
        assert bound.n_stars >= len(stars)


@pytest.mark.parametrize("t0", [-142.5, -3.0])
def test_planner_never_skips_what_a_fresh_plan_runs(t0: float) -> None:
    """Validation Test Description: over 25 ticks of 0.1 s of the demo fly-by (at 10⁴ km
    and through closest approach, where the camera turns at ~4°/s) every effect the
    EffectPlanner skips is skipped by a fresh plan_effects of the same frame too, with a
    claimed bound ≥ the fresh one (the planner's bounds only loosen); the shadow's
    per-pixel bound is recomputed on every tick that skips it (a skip needs this frame's
    bound) and on at most half of the ticks that run it."""
    template = _template(128)
    planner = EffectPlanner(ErrorBudget())
    ticks, skipped = 25, 0
    for k in range(ticks):
        scene, r, v = _flyby_frame(template, t0 + 0.1 * k)
        model = CameraModel(intrinsics=scene.camera)
        t_exp = _exposure(scene, model)
        omega_N = np.cross(r, v) / float(r @ r)
        ctx = {"omega_CN_C_rad_s": tuple(scene.pose.dcm_CN @ omega_N),
               "display": display_for_exposure(model, t_exp)}
        fresh = plan_effects(scene, model, t_exp, ErrorBudget(), **ctx)
        kept = planner.plan(scene, model, t_exp, **ctx)
        assert set(kept.skipped) <= set(fresh.skipped), (k, kept.skipped, fresh.skipped)
        for name in kept.skipped:
            a, b = kept.decision(name), fresh.decision(name)
            assert (a.bound_dn or 0.0) >= (b.bound_dn or 0.0) * (1 - 1e-12), name
        skipped += "shadow" in kept.skipped
    assert planner.recomputed["shadow"] <= skipped + max(1, (ticks - skipped) // 2)


def test_a_kept_shadow_bound_never_skips_the_shadow() -> None:
    """Validation Test Description: a shadow bound kept from an earlier tick is reused only
    while it keeps the shadow on; when a shorter exposure would bring it under the budget
    the planner recomputes it for this frame, and its decision is the fresh plan's."""
    scene, _, _ = _flyby_frame(_template(128), -60.0)
    model = CameraModel(intrinsics=scene.camera)
    t_exp = _exposure(scene, model)
    planner = EffectPlanner(ErrorBudget())
    first = planner.plan(scene, model, t_exp)
    assert first.is_on("shadow")
    bound = first.decision("shadow").bound_dn
    assert bound is not None and bound > 0.1
    short = t_exp * 0.05 / bound  # the same bound now 0.05 DN: under the 0.1 DN budget
    n = planner.recomputed["shadow"]
    second = planner.plan(scene, model, short)
    assert planner.recomputed["shadow"] == n + 1
    fresh = plan_effects(scene, model, short, ErrorBudget())
    assert second.is_on("shadow") == fresh.is_on("shadow")
    assert math.isclose(second.decision("shadow").bound_dn or 0.0,
                        fresh.decision("shadow").bound_dn or 0.0, rel_tol=1e-12)


def test_kept_star_cone_against_the_whole_table() -> None:
    """Validation Test Description: along a camera sweeping 30° in 0.25° steps (the
    planner keeps a cone of the star table 5° wider than the field's and re-cuts it as the
    field leaves it), the planner's star bound equals the whole table's cone bound
    exactly, and is ≥ the projected field's brightest star."""
    from harness.effects.budget import EffectContext

    template = _template(256)
    table = StarTable.of(template.stars)
    planner = EffectPlanner(ErrorBudget())
    for a in np.radians(np.arange(0.0, 30.0, 0.25)):
        pose = CameraPose.looking_at((0.0, 1000.0, 0.0), (800.0 * np.sin(a), 0.0, 300.0),
                                     v_CN_N_km_s=(70.0, 0.0, 0.0))
        scene = dataclasses.replace(template, pose=pose, effects=PLANNED)
        model = CameraModel(intrinsics=scene.camera)
        plan = planner.plan(scene, model, 0.01)
        dpr = EffectContext(scene, model, 0.01).dn_per_radiance
        whole = brightest_star_in_cone(scene, table).peak_radiance * dpr
        assert plan.decision("stars").bound_dn == whole
        assert whole >= brightest_star(scene)[1] * dpr
