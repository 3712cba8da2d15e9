"""Ablation proof of the effect planner (harness.effects): every effect the planner skips,
forced on in the same frame, changes the expected camera image (through an ideal display:
what the bounds are on, harness.effects.models) by no more than the bound the planner
claimed, across the fly-by (far, mid, close, inside the coma).

Frames are the four example scenes (campaigns/scenes) on a 128² grid with NAVCAM's field,
plus variants that make the planner skip the effects it keeps in the plain scenes (a slow
camera for aberration, a short exposure for stars, no rate for smear). The reference for
"forced on" is the same pipeline (harness.effects.frame_pipeline) with that one switch True.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from dpu_interfaces.sim.camera import CameraModel
from harness.effects import ErrorBudget, plan_effects
from harness.effects.frame_pipeline import centroid_shift_px, display_for_exposure, run_frame
from renderer.scene import Effects, Scene
from renderer.scene_yaml import load_scene

SCENES = Path(__file__).parent.parent / "campaigns" / "scenes"
SIZE = 128
BUDGET = ErrorBudget()
UNDECIDED = Effects(**{f.name: None for f in dataclasses.fields(Effects)} | {"coma": True,
                                                                             "nucleus": True})
# Effects the pipeline renders or simulates.
ABLATABLE = ("stars", "aberration", "nucleus_mesh", "shadow", "jets", "coma_per_pixel",
             "psf", "smear", "display_quantisation", "noise.dark", "noise.hot_pixels",
             "tail", "grains")


def _scene(name: str, **pose_changes: object) -> Scene:
    s = load_scene(SCENES / f"{name}.yaml")
    pose = dataclasses.replace(s.pose, **pose_changes) if pose_changes else s.pose
    return dataclasses.replace(s, pose=pose, camera=s.camera.with_size(SIZE, SIZE),
                               effects=UNDECIDED)


CASES = [
    # (id, scene, exposure [s], rate during the exposure [rad/s], 8-bit display in the loop)
    ("far", _scene("far"), 0.05, (0.0, 2e-4, 0.0), True),
    ("mid", _scene("mid"), 0.01, (0.0, 2e-4, 0.0), True),
    ("close", _scene("close"), 2e-3, (0.0, 0.0, 0.0), True),
    ("inside", _scene("inside"), 2e-3, (0.0, 0.0, 0.0), True),
    ("far-slow", _scene("far", v_CN_N_km_s=(1e-3, 0.0, 0.0)), 0.05, (0.0, 0.0, 0.0), False),
    ("mid-short", _scene("mid"), 1e-5, (0.0, 0.0, 0.0), False),
    ("inside-short", _scene("inside"), 1e-5, (0.0, 0.0, 0.0), False),
]


def _switch_on(effects: Effects, plan_name: str) -> Effects:
    if plan_name.startswith("noise."):
        return effects
    return dataclasses.replace(effects, **{plan_name: True})


def _camera_with(model: CameraModel, plan_camera: CameraModel, name: str) -> CameraModel:
    """The planned camera model with the one sub-term ``name`` put back."""
    if name == "psf":
        return dataclasses.replace(plan_camera, psf_sigma_px=model.psf_sigma_px)
    if name == "noise.dark":
        return dataclasses.replace(plan_camera, dark_current_e_s=model.dark_current_e_s)
    if name == "noise.hot_pixels":
        return dataclasses.replace(plan_camera, hot_pixel_fraction=model.hot_pixel_fraction)
    return plan_camera


@pytest.mark.parametrize("case", CASES, ids=lambda c: c[0])
def test_skipped_effects_stay_within_their_claimed_bound(case) -> None:
    """Validation Test Description: for one frame, every effect the planner skipped is
    forced back on (alone) and the pipeline rerun; max |ΔDN| of the expected image must be
    ≤ the planner's bound_dn (+1e-9 DN of float round-off) and the CoB shift ≤ bound_px (or
    ≤ the budget for an additive layer). Reference: the same pipeline with the effect on."""
    _, scene, exposure_s, omega, with_display = case
    model = CameraModel(intrinsics=scene.camera)
    display = display_for_exposure(model, exposure_s) if with_display else None
    plan = plan_effects(scene, model, exposure_s, BUDGET, omega_CN_C_rad_s=omega,
                        display=display)
    planned_cam = plan.camera_model(model)
    tol = plan.coma_tolerance_radiance
    base = run_frame(plan.apply(scene), planned_cam, exposure_s, plan.effects, omega, display,
                     coma_tolerance=tol, ideal=True)
    assert np.all(np.isfinite(base.expected_dn))
    skipped = [n for n in plan.skipped if n in ABLATABLE]
    assert skipped, f"the planner skipped nothing in {case[0]}: {plan.to_record()}"
    for name in skipped:
        d = plan.decision(name)
        fx = _switch_on(plan.effects, name)
        forced = run_frame(
            dataclasses.replace(scene, effects=fx), _camera_with(model, planned_cam, name),
            exposure_s, fx, omega, display, coma_tolerance=tol, ideal=True,
        )
        # the display's own ablation is seen through it; every other effect's through an
        # ideal display (the quantising one re-rounds both frames alike)
        a, b = ((forced.expected_dn, base.expected_dn) if name == "display_quantisation"
                else (forced.ideal_dn, base.ideal_dn))
        diff = float(np.max(np.abs(a - b)))
        assert diff <= d.bound_dn + 1e-9, f"{name}: |ΔDN| {diff} > claimed {d.bound_dn}"
        assert diff <= BUDGET.dn + 1e-9
        shift = centroid_shift_px(forced.expected_dn, base.expected_dn)
        if math.isfinite(shift):
            limit = BUDGET.px if d.bound_px is None else d.bound_px
            assert shift <= limit + 1e-9, f"{name}: ΔCoB {shift} px > {limit}"


def test_every_ablatable_effect_is_skipped_somewhere() -> None:
    """Validation Test Description: across the cases above, the planner skips each effect
    of ABLATABLE that it can skip at least once, so the ablation test above covers it;
    psf runs everywhere (its bound is the image peak, ≫ 0.1 DN with the comet in view),
    display_quantisation wherever a display is in the loop (half a drive step ≫ 0.1 DN)."""
    seen: set[str] = set()
    for _, scene, exposure_s, omega, with_display in CASES:
        model = CameraModel(intrinsics=scene.camera)
        display = display_for_exposure(model, exposure_s) if with_display else None
        plan = plan_effects(scene, model, exposure_s, BUDGET, omega_CN_C_rad_s=omega,
                            display=display)
        seen |= set(plan.skipped)
        assert plan.is_on("psf")
        assert plan.is_on("display_quantisation") == with_display
    expected = set(ABLATABLE) - {"psf"}
    assert expected <= seen, f"never skipped: {sorted(expected - seen)}"
