"""Tests of harness.effects.scene_bounds.shadow_radiance_bound pixel by pixel.

Reference: the reference renderer's coma (renderer.coma.coma_radiance) with and without
the nucleus shadow; their difference is the radiance the shadow removes from each pixel.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from harness.effects.scene_bounds import shadow_radiance_bound
from harness.trajectory_csv import read_trajectory_csv
from renderer.coma import coma_radiance
from renderer.nucleus import equivalent_radius_km
from renderer.reference import camera_rays_N
from renderer.scene import CameraPose
from renderer.scene_yaml import load_scene

SCENES = Path(__file__).parent.parent / "campaigns" / "scenes"
TRAJECTORY = SCENES.parent / "trajectories" / "demo_flyby_70kms.csv"


def _demo_far_frame(size: int):
    """The demo fly-by's first frame (10⁴ km, 55° phase) as benchmarks/effects.py builds it."""
    s = load_scene(SCENES / "close.yaml")
    traj = read_trajectory_csv(TRAJECTORY)
    pose = CameraPose.looking_at(traj.r_BN_N_km[0], (0.0, 0.0, 0.0))
    return dataclasses.replace(s, pose=pose, camera=s.camera.with_size(size, size))


def _example(name: str, size: int):
    s = load_scene(SCENES / f"{name}.yaml")
    return dataclasses.replace(s, camera=s.camera.with_size(size, size))


# close at 512²: the shadow band is ~20 px wide there, so a cull even 5 % too tight loses
# pixels; inside: the camera sits in the shadow cylinder itself.
@pytest.mark.parametrize(
    "scene",
    [_example("close", 512), _example("inside", 128), _demo_far_frame(512)],
    ids=["close-512", "inside-128", "demo-far-512"],
)
def test_shadow_bound_covers_every_shadowed_pixel(scene):
    """Validation Test Description: in every pixel the coma radiance the shadow removes
    (renderer, shadow off − on, rays not stopped at the nucleus) is ≤ the bound (+1e-12 of
    the image's peak removal for float round-off), and every pixel the shadow darkens by
    more than 1e-9 of that peak has a non-zero bound, so the bound's restriction to rays
    passing within R of the shadow axis drops no shadowed pixel."""
    d_N = camera_rays_N(scene)
    R = equivalent_radius_km(scene.comet.nucleus)
    args = (scene.comet.coma, scene.sun, scene.pose.r_C, d_N, R)
    removed = coma_radiance(*args, shadow=False) - coma_radiance(*args, shadow=True)
    removed = removed.reshape(scene.camera.height_px, scene.camera.width_px)
    bound = shadow_radiance_bound(scene)
    peak = float(removed.max())
    assert peak > 0.0  # the shadow is in view: the test exercises it
    assert np.all(removed <= bound + 1e-12 * peak)
    assert np.all(bound[removed > 1e-9 * peak] > 0.0)
