"""Validates the orchestrator's stages one at a time (harness.orchestrator.schedule, truth,
records, components.validate, loop.Orchestrator.tick).

References: the schedule contract (a camera of period T exposes at t0 + n·T exactly, on a
tick of gcd(T_i)); Euler's equations for a body at rest given an angular impulse
(Δω = I⁻¹ΔL, Wertz 1978 §16.1: the gyroscopic term ω×Iω is second order in the small
rate); the configure-then-run lifecycle (a scenario the loop cannot run is refused before
its status says "running"); the column names of DESIGN.md §3 (frames and units).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _close_scenario import close_scenario

from gnc import AngularImpulse, AttitudeDynamics, IntegratorSettings, SpacecraftParams
from gnc.dynamics import WheelTorqueCmd
from gnc.timebase import NS_PER_S
from harness.orchestrator.loop import Orchestrator
from harness.orchestrator.records import TickRecord
from harness.orchestrator.schedule import CameraSchedule, ConfigurationError
from harness.orchestrator.telemetry import read_rows
from harness.orchestrator.truth import TruthStage
from harness.sources import attitude_source, trajectory_source


def _scenario(tmp: Path, **extra: Any) -> Any:
    return close_scenario(tmp, -19.7, **extra)


def test_schedule_exposes_each_camera_on_its_own_period() -> None:
    """Validation Test Description: a 10 Hz and a 4 Hz camera over 1 s from t0 = −5 s tick
    at 20 Hz (gcd 50 ms); the first exposes on every second tick, the second on every fifth,
    each at t0 + n·T exactly (integer ns)."""
    t0 = -5 * NS_PER_S
    s = CameraSchedule.between(t0, t0 + NS_PER_S, (100_000_000, 250_000_000))
    assert (s.dt_ns, s.n_ticks) == (50_000_000, 20)
    for cam, period in enumerate((100_000_000, 250_000_000)):
        ticks = [k for k in range(s.n_ticks) if cam in s.due(k)]
        assert [s.t_ns(k) for k in ticks] == [t0 + n * period for n in range(len(ticks))]
        assert len(ticks) == NS_PER_S // period


def test_window_shorter_than_a_tick_is_a_configuration_error() -> None:
    """Validation Test Description: a run window of 40 ms at 10 Hz holds no tick: refused
    with an error that names the keys and both times."""
    with pytest.raises(ConfigurationError, match=r"time\.t_end_s .* t_start_s = 0\.0"):
        CameraSchedule.between(0, 40_000_000, (100_000_000,))


def test_free_running_in_process_dpu_refused_before_running(tmp_path: Path) -> None:
    """Validation Test Description: mode sil-free with an in-process DPU cannot run (it has
    no clock of its own): ``run`` raises a ConfigurationError naming the camera and the key,
    ``status.json`` says "invalid" with that error — never "running" — and no telemetry
    table is started."""
    sc = _scenario(tmp_path, mode="sil-free")
    out = tmp_path / "run"
    with pytest.raises(ConfigurationError, match="camera 'navcam' has dpu.link: inprocess"):
        Orchestrator(sc, out).run()
    status = json.loads((out / "status.json").read_text())
    assert status["state"] == "invalid" and "sil-free" in status["error"]
    assert not (out / "telemetry.csv").exists()


def test_truth_stage_kick_against_impulse_over_inertia(tmp_path: Path) -> None:
    """Validation Test Description: the truth stage alone, a body at rest with no wheel
    torque and a 0.01 N m s kick about x inside the tick: the step reports that impulse and
    its impact point, and the body rate after it is I⁻¹ΔL to 1e-9 relative (Euler's
    equations; the gyroscopic term is ~|ω|²·I·dt ≈ 1e-12 of it here)."""
    sc = _scenario(tmp_path)
    params = SpacecraftParams()
    dyn = AttitudeDynamics(params, IntegratorSettings("rk", rk_max_step_s=0.025))
    dL = (0.01, 0.0, 0.0)
    kick = AngularImpulse(20_000_000, dL)

    class _Spec:
        point_B_m = (-1.0, 0.3, 0.2)
        mass_kg = 1e-6

    hits: list[tuple[int, Any, float | None]] = []
    truth = TruthStage(
        trajectory_source(sc, (1.0, 0.0, 0.0)), dyn, [kick], [_Spec()], None,
        lambda t, p, m: hits.append((t, p, m)), attitude_source(sc),
    )
    state = truth.reset(0, (0.0, 0.0, 0.0, 1.0), np.zeros(3))
    step = truth.advance(truth.at(0, state), 50_000_000, WheelTorqueCmd())
    np.testing.assert_array_equal(step.dL_B_N_m_s, dL)
    assert hits == [(20_000_000, _Spec.point_B_m, 1e-6)] and step.n_impacts == 0
    want = np.linalg.solve(np.asarray(params.inertia_kg_m2), dL)
    np.testing.assert_allclose(step.state.omega_BN_B, want, rtol=1e-9, atol=1e-15)
    assert step.state.t_ns == 50_000_000


@pytest.mark.gl
def test_tick_is_callable_and_returns_frame_named_records(tmp_path: Path) -> None:
    """Validation Test Description: after ``start`` the loop runs one tick per ``tick(k)``
    call: tick 0 and 1 of a 10 Hz single-camera run return TickRecords whose tick index,
    time (t0 + k·dt) and camera frame id are k, whose rows carry the frame-named columns
    (q_BN_x … q_BN_w, omega_BN_B_x_rad_s, r_BN_N_x_km) with the record's values, and
    ``finish`` leaves exactly those two rows in telemetry.csv (an incomplete run)."""
    orch = Orchestrator(_scenario(tmp_path), tmp_path / "run")
    orch.start()
    recs = [orch.tick(0), orch.tick(1)]
    summary = orch.finish(2)
    assert not summary.complete and summary.frames == 2 and summary.error is None
    for k, rec in enumerate(recs):
        assert isinstance(rec, TickRecord) and isinstance(rec.dpu.tm_frame_id, int)
        assert (rec.tick, rec.frame_id, rec.dpu.tm_frame_id) == (k, k, k)
        assert rec.t_s == (orch.t0_ns + k * orch.dt_ns) / NS_PER_S
        row = rec.row()
        assert [row[f"q_BN_{a}"] for a in "xyzw"] == list(rec.q_BN)
        assert row["omega_BN_B_y_rad_s"] == rec.omega_BN_B_rad_s[1]
        assert row["r_BN_N_z_km"] == rec.r_BN_N_km[2]
    cols = read_rows(tmp_path / "run" / "telemetry.csv")
    assert cols["tick"] == ["0", "1"] and cols["frame_id"] == ["0", "1"]


def test_plan_stage_pose_and_nucleus_spin_against_rotation_about_the_axis(tmp_path: Path) -> None:
    """Validation Test Description: the plan stage's scene alone (plan.scene_at), a nucleus
    of 12 h period spinning about z_N, 3 h after the epoch: the nucleus attitude has turned
    by exactly a quarter turn about z_N from its catalogue attitude (to 1e-12 rad), the
    camera sits at the truth position, and the aberration velocity is v_BN_N + v_N☉."""
    from scipy.spatial.transform import Rotation

    from gnc.dynamics import AttitudeState
    from harness.orchestrator.components import scene_for_scenario
    from harness.orchestrator.plan import scene_at
    from harness.orchestrator.truth import TruthAt

    sc = _scenario(tmp_path, comet={"rotation_period_h": 12.0, "spin_axis_N": [0.0, 0.0, 2.0]})
    base = scene_for_scenario(sc)
    state = AttitudeState(0, (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    r, v = np.array([-500.0, 1000.0, 0.0]), np.array([70.0, 0.0, 0.0])
    now = TruthAt(3 * 3600 * NS_PER_S, r, v, state)
    scene = scene_at(sc, base, np.eye(3), now)
    turn = Rotation.from_quat(scene.comet.nucleus.q_PN).inv() * Rotation.from_quat(
        base.comet.nucleus.q_PN
    )
    np.testing.assert_allclose(turn.as_rotvec(), [0.0, 0.0, np.pi / 2], atol=1e-12)
    np.testing.assert_array_equal(scene.pose.r_CN_N_km, r)
    np.testing.assert_allclose(scene.pose.v_CN_N_km_s, v + np.asarray(sc.v_sun_km_s))


def test_nav_errors_keyword_builds_the_error_models_or_white(tmp_path: Path) -> None:
    """Validation Test Description: ``Orchestrator(..., nav_errors=...)`` (gnc issue #21):
    an unknown treatment is refused naming the keyword; "gauss_markov" gives the GNC stage a
    LOS error model whose fields at the reset estimate are the centroid model's (white σ, CoB
    bias σ > 0, its τ = range/speed) and, without star trackers, the attitude knowledge
    covariance σ_k²·I; "white" gives none (a LOS keeps its white errors)."""
    sc = _scenario(tmp_path)
    with pytest.raises(ValueError, match="nav_errors must be"):
        Orchestrator(sc, tmp_path / "bad", nav_errors="pink")
    fields, ests = {}, {}
    for mode in ("gauss_markov", "white"):
        orch = Orchestrator(sc, tmp_path / mode, nav_errors=mode)
        orch.configure()
        assert orch.gnc.att is None  # one navigation camera, no star tracker
        t0 = orch.t0_ns
        r0, v0 = orch.truth.position(t0)
        orch.gnc.reset(t0, r0, v0, (0.0, 0.0, 0.0, 1.0), np.random.default_rng(1))
        fields[mode] = orch.gnc.los_error_fields(orch.cams[0], t0)
        ests[mode] = orch.gnc.nav_last
    assert fields["white"] == {}
    gm = fields["gauss_markov"]
    assert gm["sigma_rad"] > 0 and gm["bias_sigma_rad"] > 0
    est = ests["gauss_markov"]
    assert est is not None
    rho = float(np.linalg.norm(est.r_BN_N_km))
    np.testing.assert_allclose(
        gm["bias_tau_s"], rho / float(np.linalg.norm(est.v_BN_N_km_s)), rtol=1e-12
    )
    sig = sc.gnc.attitude_knowledge_sigma_rad
    np.testing.assert_array_equal(np.reshape(gm["common_cov_N"], (3, 3)), sig**2 * np.eye(3))


@pytest.mark.gl
def test_plan_stage_plans_every_frame_through_the_runs_one_effect_planner(
    tmp_path: Path,
) -> None:
    """Validation Test Description: the plan stage decides each frame with the run's one
    :class:`harness.effects.EffectPlanner` (built at configure, kept across ticks): after
    three ticks of a 10 Hz camera it has planned exactly the three frames in
    ``effects.jsonl`` (one record per frame, ticks 0–2), and its star table was built at
    most once (kept, not rebuilt each tick as a from-scratch plan does)."""
    orch = Orchestrator(_scenario(tmp_path), tmp_path / "run")
    orch.start()
    for k in range(3):
        orch.tick(k)
    orch.finish(3)
    assert orch.expose.plan.planner is orch.planner
    recs = [json.loads(ln) for ln in (tmp_path / "run" / "effects.jsonl").read_text().splitlines()]
    assert [r["tick"] for r in recs if "tick" in r] == [0, 1, 2]
    assert orch.planner.ticks == 3
    assert orch.planner.recomputed["stars"] <= 1


def test_a_late_dpu_frame_is_counted_per_camera_in_telemetry_status_and_summary(
    tmp_path: Path,
) -> None:
    """Validation Test Description: a DPU session that misses the response time-out on
    frame 1 (the LinkedDpu contract: ``late_frames`` + 1 and ``exchange`` returns None) is
    counted by the expose stage on its camera: the tick records' ``dpu_late_frames`` are
    0, 1, 1 (a running count) and so is telemetry.csv's column; frame 1 has no report; the
    run summary and status.json say ``late_frames`` 1. The reference is the session's own
    count: the loop adds no late frame of its own and loses none."""
    orch = Orchestrator(_scenario(tmp_path), tmp_path / "run")
    orch.start()
    dpu = orch.units[0].dpu
    assert dpu is not None
    real_exchange = dpu.exchange

    def late_on_frame_1(frame_id: int, shown: Any, t_mid_ns: int) -> Any:
        tm = real_exchange(frame_id, shown, t_mid_ns)
        if frame_id != 1:
            return tm
        dpu.late_frames += 1
        return None

    dpu.exchange = late_on_frame_1  # type: ignore[method-assign]
    recs = [orch.tick(k) for k in range(3)]
    summary = orch.finish(3)
    assert [r.dpu_late_frames for r in recs] == [0, 1, 1]
    assert recs[1].dpu.tm_frame_id == -1 and recs[2].dpu.tm_frame_id == 2
    assert orch.units[0].late_frames == 1 and summary.late_frames == 1
    status = json.loads((tmp_path / "run" / "status.json").read_text())
    assert status["late_frames"] == 1
    assert read_rows(tmp_path / "run" / "telemetry.csv")["dpu_late_frames"] == ["0", "1", "1"]
