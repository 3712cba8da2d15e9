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
from gnc.dust import DustImpactParams, grain_bins
from harness.effects import EffectPlanner, ErrorBudget, plan_effects
from harness.effects.budget import EffectContext, read_noise_radiance
from harness.effects.context import BoundSource, FrameContext
from harness.effects.frame_pipeline import display_for_exposure, saturation_radiance
from harness.effects.plan import EffectPlan, decide_frame
from harness.effects.scene_bounds import (
    StarBound,
    StarTable,
    brightest_star,
    brightest_star_in_cone,
    coma_peak_radiance,
    expected_grains_upper_bound,
    field_geometry,
    footprint_reach_bound_km,
    nucleus_peak_radiance,
    shadow_radiance_at,
    shadow_radiance_bound,
)
from renderer.grains import expected_grains_in_frame
from renderer.nucleus import equivalent_radius_km
from renderer.scene import CameraPose, Effects, Scene
from renderer.scene_yaml import load_scene
from renderer.tail import _footprint_half_width_km, _plane_basis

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
    """Validation Test Description: the shadow's witness pixels (kept from an earlier
    tick's full map) answer only while they prove it on; when a shorter exposure brings the
    bound under the budget the planner computes the full map for this frame, and its
    decision and bound are the fresh plan's."""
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


def test_witness_pixels_against_the_shadow_map() -> None:
    """Validation Test Description: the shadow bound evaluated ray by ray at chosen pixels
    (shadow_radiance_at, the EffectPlanner's witnesses) equals the full per-pixel map
    (shadow_radiance_bound) at those pixels to ≤ 1e-10 relative (the planner's slack on it
    is 1e-9), and is exactly 0 where the map is, on 160 random cameras from 10 km to
    10⁵ km (many looking along the shadow axis) at two grid sizes."""
    worst, crossing = 0.0, 0
    for size, seed in ((96, 1), (128, 5)):
        template = _template(size)
        rng = np.random.default_rng(seed)
        for pose in _random_poses(80, seed=seed):
            scene = dataclasses.replace(template, pose=pose)
            full = shadow_radiance_bound(scene).ravel()
            pixels = np.concatenate([np.flatnonzero(full > 0),
                                     rng.integers(0, full.size, 40)])
            got = shadow_radiance_at(scene, pixels)
            ref = full[pixels]
            np.testing.assert_array_equal(got[ref == 0], 0.0)
            lit = ref > 0
            if np.any(lit):
                crossing += 1
                worst = max(worst, float(np.max(np.abs(got[lit] / ref[lit] - 1.0))))
    assert crossing >= 80
    assert worst <= 1e-10, worst


def test_footprint_reach_bound_against_the_tail_corners() -> None:
    """Validation Test Description: the closed-form reach D·tan(φ_corner + φ_off) that lets
    the planner skip the tail's corner test is ≥ renderer.tail's exact corner reach on
    its sky plane (so it only says "inside the join radius" where the exact test does), on
    80 random cameras, and within 1 % of it for a camera pointed at the nucleus."""
    template = _template(128)
    for pose in _random_poses(80, seed=4):
        scene = dataclasses.replace(template, pose=pose)
        n, _, _ = _plane_basis(scene)
        exact = _footprint_half_width_km(scene, n, float(np.linalg.norm(scene.pose.r_C)))
        assert footprint_reach_bound_km(scene) >= exact * (1 - 1e-12)
    scene, _, _ = _flyby_frame(_template(512), -142.5)
    n, _, _ = _plane_basis(scene)
    exact = _footprint_half_width_km(scene, n, float(np.linalg.norm(scene.pose.r_C)))
    assert footprint_reach_bound_km(scene) <= 1.01 * exact


class _FromScratch(BoundSource):
    """The EffectPlanner's bounds with no memory: the star cone over the whole table (the
    kept cone equals it, test above) and the full shadow map, every frame."""

    def __init__(self, table: StarTable) -> None:
        self.table = table

    def stars(self, frame: FrameContext) -> StarBound:
        return brightest_star_in_cone(frame.scene, self.table)


def _loop_context(scene: Scene, r: np.ndarray, v: np.ndarray, t_exp: float) -> dict:
    """What the closed loop passes the planner (PlanStage.frame): rate, display, frame
    interval, the sampled dust of the scene's coma."""
    model = CameraModel(intrinsics=scene.camera)
    coma = scene.comet.coma
    dust = DustImpactParams(grain_bins(coma), R_nucleus_km=equivalent_radius_km(
        scene.comet.nucleus), R_max_km=coma.R_max_km)
    omega_N = np.cross(r, v) / float(r @ r)
    return {"omega_CN_C_rad_s": tuple(scene.pose.dcm_CN @ omega_N),
            "display": display_for_exposure(model, t_exp), "frame_interval_s": 0.1,
            "dust": dust}


def _assert_same_plan(kept: EffectPlan, fresh: EffectPlan, k: int) -> None:
    """Every decision equal; every bound equal, but a running shadow's or dust effect's,
    which may be a lower bound (≤ the exact one, > the budget)."""
    for a in kept.decisions:
        b = fresh.decision(a.name)
        assert a.on == b.on, (k, a.name, a.reason, b.reason)
        if a.name in ("shadow", "dust_impacts") and a.on and not a.forced:
            assert a.bound_dn is not None and b.bound_dn is not None
            assert kept.budget.dn < a.bound_dn <= b.bound_dn * (1 + 1e-9), (k, a, b)
            assert (a.bound_px or 0.0) <= (b.bound_px or 0.0) * (1 + 1e-9), (k, a, b)
        else:
            assert a.bound_dn == b.bound_dn and a.bound_px == b.bound_px, (k, a, b)


def _fresh_plan(template: Scene, source: BoundSource, scene: Scene, t_exp: float,
                ctx: dict) -> EffectPlan:
    model = CameraModel(intrinsics=scene.camera)
    inputs = EffectContext(scene, model, t_exp, ErrorBudget(), **ctx)
    return decide_frame(FrameContext(inputs, source), None, (0.0, 0.0))


def test_kept_decisions_equal_from_scratch_where_the_shadow_crosses() -> None:
    """Validation Test Description: over 150 ticks of 0.1 s of the demo fly-by on a 128²
    grid (t = −72 … −57 s: the nucleus grows from sub-pixel, its shadow comes onto pixel
    centres and goes over the 0.1 DN budget), with the loop's dust, display and rate, the
    EffectPlanner's decision for every effect equals the from-scratch plan of the same
    bounds on every tick, and so does every bound but a running shadow's (its witness
    pixels' largest: ≤ the map's, > the budget). The shadow is skipped on some ticks and
    runs on others, and the witness pixels answer for most running ticks."""
    template = _template(128)
    source = _FromScratch(StarTable.of(template.stars))
    planner = EffectPlanner(ErrorBudget())
    states: dict[str, set[bool]] = {"shadow": set()}
    ticks, skipped = 150, 0
    for k in range(ticks):
        scene, r, v = _flyby_frame(template, -72.0 + 0.1 * k)
        model = CameraModel(intrinsics=scene.camera)
        t_exp = _exposure(scene, model)
        ctx = _loop_context(scene, r, v, t_exp)
        kept = planner.plan(scene, model, t_exp, **ctx)
        _assert_same_plan(kept, _fresh_plan(template, source, scene, t_exp, ctx), k)
        for name in states:
            states[name].add(kept.is_on(name))
        skipped += not kept.is_on("shadow")
    assert states == {"shadow": {False, True}}
    n = planner.recomputed
    running = ticks - skipped
    assert n["shadow_witnessed"] >= 0.8 * running, (n, skipped)
    assert n["dust_kept"] >= 0.8 * ticks, n  # the dust effect runs throughout


def test_kept_bounds_re_evaluated_as_they_fall_through_the_budget() -> None:
    """Validation Test Description: at 10⁴ km on the demo's 512² grid, with the exposure
    falling 10 % a tick (so the shadow's and the dust impacts' bounds, ∝ exposure, fall
    through the 0.1 DN budget), the EffectPlanner runs each on exactly the ticks the
    from-scratch plan does: it switches it off on the first tick its kept lower bound
    (witness pixels, the kept dust expectation) no longer proves it over the budget and
    the exact bound is under it, never later."""
    template = _template(512)
    source = _FromScratch(StarTable.of(template.stars))
    planner = EffectPlanner(ErrorBudget())
    scene, r, v = _flyby_frame(template, -142.5)
    model = CameraModel(intrinsics=scene.camera)
    t0 = _exposure(scene, model)
    on: dict[str, list[bool]] = {"shadow": [], "dust_impacts": []}
    for k in range(90):
        t_exp = t0 * 0.9**k
        ctx = _loop_context(scene, r, v, t_exp)
        kept = planner.plan(scene, model, t_exp, **ctx)
        _assert_same_plan(kept, _fresh_plan(template, source, scene, t_exp, ctx), k)
        for name, states in on.items():
            states.append(kept.is_on(name))
    for states in on.values():
        assert states[0] and not states[-1]
        first_off = states.index(False)
        assert not any(states[first_off:])
    assert planner.recomputed["dust_kept"] >= 5  # kept on the ticks before it crosses


def test_mesh_skipped_only_where_both_renderers_draw_the_disc() -> None:
    """Validation Test Description: the planner calls the mesh idle (bound 0) only below
    the bounding diameter under which both renderers draw the flux-equivalent disc whatever
    the switch (renderer.nucleus: 1.5 px; renderer.gl.frame: a projected radius of
    UNRESOLVED_RADIUS_PX); a nucleus of 1.2 px, which GL draws as a mesh, keeps its mesh."""
    from harness.effects import models
    from renderer.gl.frame import UNRESOLVED_RADIUS_PX

    assert models._UNRESOLVED_BELOW_PX <= min(1.5, 2.0 * UNRESOLVED_RADIUS_PX)
    template = _template(128)
    probe, _, _ = _flyby_frame(template, -100.0)
    d = field_geometry(probe).bounding_diameter_px
    t = -100.0 * d / 1.2  # the range that makes it 1.2 px (d ∝ 1 / range far out)
    scene, _, _ = _flyby_frame(template, t)
    assert 1.1 < field_geometry(scene).bounding_diameter_px < 1.3
    model = CameraModel(intrinsics=scene.camera)
    plan = plan_effects(scene, model, _exposure(scene, model), ErrorBudget())
    assert plan.is_on("nucleus_mesh"), plan.decision("nucleus_mesh").reason


def test_field_phase_maximum_at_the_extreme_phase_angles() -> None:
    """Validation Test Description: field_geometry takes Φ's largest over the field's
    samples at their least and largest phase angle, which holds because Φ has one
    minimum: the shipped Halley–Marcus table falls strictly to 53° and rises strictly
    after, and Henyey–Greenstein is monotonic in α; on 200 random cameras (both phase
    functions) the result equals the maximum over every sample exactly."""
    from harness.effects.scene_bounds import _border_rays_C, _inside, _project
    from renderer.phase import halley_marcus_table, phase_function
    from renderer.scene import PhaseFunctionSpec

    deg, phi = halley_marcus_table()
    i = int(np.argmin(phi))
    assert deg[i] == 53.0 and np.all(np.diff(phi[:i + 1]) < 0) and np.all(np.diff(phi[i:]) > 0)
    template = _template(128)
    for spec in (template.comet.coma.phase, PhaseFunctionSpec(kind="henyey-greenstein", g=0.6)):
        coma = dataclasses.replace(template.comet.coma, phase=spec)
        base = dataclasses.replace(template, comet=dataclasses.replace(template.comet, coma=coma))
        for pose in _random_poses(100, seed=11):
            scene = dataclasses.replace(base, pose=pose)
            dcm = scene.pose.dcm_CN
            s_C = dcm @ scene.sun.s_hat
            samples = [_border_rays_C(scene)] + [
                e[None, :] for e in (s_C, -s_C) if _inside(scene, _project(scene, e))]
            d_N = np.concatenate(samples) @ dcm
            alpha = np.arccos(np.clip(-(d_N @ scene.sun.s_hat), -1.0, 1.0))
            every = float(np.max(phase_function(spec, alpha)))
            assert field_geometry(scene).phase_max == every
