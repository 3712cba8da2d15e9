"""The plan stage: the scene one camera sees at a tick, and the effects that frame calls for.

Inputs: the camera unit, the truth position, velocity and attitude at the tick. Output: a
:class:`FramePlan` — the scene with the planner's switches applied (the run's
:class:`harness.effects.EffectPlanner`, which keeps its expensive bounds across ticks), the
plan itself (smear, display quantisation, coma tolerance) and the body rate in C. Each
decision goes to ``effects.jsonl``, one line per camera frame.

Geometry: the camera's attitude is ``dcm_CN = dcm_CB · dcm_BN``; the observer's velocity for
stellar aberration is the spacecraft's relative to the Sun (v_BN_N + v_N☉); a rotating
nucleus turns about ``comet.spin_axis_N`` by θ = 2π t / P from its catalogue attitude.

Assumptions and limitations: the nucleus spin is uniform about a fixed axis (no precession).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from typing import TextIO

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from gnc import DustImpactParams, SpacecraftParams
from gnc.timebase import NS_PER_S
from harness.effects import EffectPlanner
from harness.effects.plan import EffectPlan
from harness.orchestrator.truth import TruthAt
from harness.orchestrator.units import CameraUnit
from harness.scenario import Scenario
from renderer.scene import CameraPose, Scene

__all__ = ["FramePlan", "PlanStage", "scene_at"]

_S_PER_H = 3600.0


def scene_at(sc: Scenario, base: Scene, dcm_CB: NDArray[np.float64], now: TruthAt) -> Scene:
    """``base`` posed for a camera mounted by ``dcm_CB`` at the truth ``now``, with the
    nucleus turned to its attitude at that time."""
    dcm_CN = dcm_CB @ Rotation.from_quat(now.state.q_BN).as_matrix()
    v_obs = now.v + np.asarray(sc.v_sun_km_s)
    pose = CameraPose(
        r_CN_N_km=tuple(float(c) for c in now.r),
        q_CN=tuple(float(c) for c in Rotation.from_matrix(dcm_CN).as_quat(canonical=True)),
        v_CN_N_km_s=tuple(float(c) for c in v_obs),
    )
    scene = dataclasses.replace(base, pose=pose)
    period_h = sc.comet.rotation_period_h
    if period_h is not None:
        theta = 2 * math.pi * (now.t_ns / NS_PER_S) / (period_h * _S_PER_H)
        spin = Rotation.from_rotvec(
            theta * np.asarray(sc.comet.spin_axis_N) / np.linalg.norm(sc.comet.spin_axis_N)
        )
        nuc = scene.comet.nucleus
        dcm_PN = Rotation.from_quat(nuc.q_PN).as_matrix() @ spin.as_matrix().T
        q_PN = tuple(float(c) for c in Rotation.from_matrix(dcm_PN).as_quat(canonical=True))
        scene = dataclasses.replace(
            scene,
            comet=dataclasses.replace(scene.comet, nucleus=dataclasses.replace(nuc, q_PN=q_PN)),
        )
    return scene


@dataclass(frozen=True, slots=True)
class FramePlan:
    """What one camera frame renders."""

    scene: Scene  # posed, with the planner's switches applied
    plan: EffectPlan
    omega_CN_C: NDArray[np.float64]  # [rad/s] body rate in C (for smear)


@dataclass
class PlanStage:
    """Scene posing and effect planning, with the decision log."""

    sc: Scenario
    planner: EffectPlanner  # the run's one planner: it keeps its bounds across ticks
    dust: DustImpactParams | None  # the sampled dust (its fluence is an effect's bound)
    spacecraft: SpacecraftParams
    log: TextIO  # effects.jsonl

    def frame(self, u: CameraUnit, k: int, fid: int, now: TruthAt) -> FramePlan:
        """The plan of camera ``u``'s frame ``fid`` on tick ``k`` (logged)."""
        cam = u.cam
        scene = scene_at(self.sc, u.scene, cam.dcm_CB, now)
        omega_C = cam.dcm_CB @ np.asarray(now.state.omega_BN_B)
        plan = self.planner.plan(
            scene,
            u.model,
            u.exposure_s,
            omega_CN_C_rad_s=tuple(float(c) for c in omega_C),
            display=u.chain.display,
            frame_interval_s=cam.period_ns / NS_PER_S,
            dust=self.dust,
            spacecraft=self.spacecraft,
        )
        rec = {"frame_id": fid, "camera": u.name, "tick": k, **plan.to_record()}
        self.log.write(json.dumps(rec) + "\n")
        self.log.flush()
        return FramePlan(plan.apply(scene), plan, omega_C)
