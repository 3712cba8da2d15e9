"""The closed loop (DESIGN.md §2): truth → render → display → camera + DPU → filter →
guidance → control → dynamics with dust kicks, one camera frame per tick.

The lifecycle is explicit, as in Basilisk: :meth:`Orchestrator.configure` builds every
component and makes every connection in one place, :meth:`Orchestrator.run` initialises
them at the start time, executes the ticks up to the stop time and finalises the run
folder. Modes:

- ``sil-lockstep``: each frame triggers one exposure and the loop waits for its telemetry
  (deterministic: same scenario and seed ⇒ bit-identical telemetry.csv);
- ``sil-free``: the simulated DPU exposes the latest displayed frame on its own clock at the
  camera rate; the loop runs paced to the wall clock and takes whatever telemetry arrived,
  matched to the truth by frame id, counting dropped and repeated frames;
The effect planner (harness.effects) decides each frame which renderer- and harness-side
effects the frame calls for (stars, aberration, mesh or disc, shadow, jets, smear, display
quantisation) within the scenario's error budget; its decisions and reasons go to
``effects.jsonl``, one line per frame. Camera-side effects (PSF, noise terms) are the
scenario's: they run inside the DPU's process.

- ``hil-realtime``: wall-clock paced to the display refresh, triggered exposures; render,
  display and DPU latencies are logged per frame and a frame that misses its deadline is
  counted, not hidden.

Assumptions and limitations: the attitude estimate the filter refers the centroid to is the
DPU's own star solution when valid, else the truth with the star tracker's noise (no gyro
fusion filter); the smear drawn into a frame uses the exposure of the previous frame's
telemetry (the DPU decides the next exposure after processing).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from dpu_interfaces.links.supervision import DpuLostError
from dpu_interfaces.protocol import Telemetry
from dpu_interfaces.sim.camera import CameraModel
from dpu_interfaces.sim.pipeline import PipelineConfig
from gnc import (
    AngularImpulse,
    AttitudeDynamics,
    DustImpactParams,
    GrainBin,
    IntegratorSettings,
    MPCController,
    NavEstimate,
    NavFilter,
    PDController,
    PointingGuidance,
    PointingModeManager,
    SpacecraftParams,
    StraightLineFlyby,
    los_measurement_from_centroid,
    scripted_kick,
)
from gnc.control import tracking_error
from gnc.filter import LosMeasurement
from gnc.frames import quat_from_dcm
from gnc.guidance import pointing_reference
from gnc.sensors import LatencyLine
from harness.effects import ErrorBudget, plan_effects
from harness.orchestrator.chain import ImageChain
from harness.orchestrator.dpu_session import InProcessDpu, LinkedDpu, open_dpu_session
from harness.orchestrator.dust_swarm import DustInLoop
from harness.orchestrator.telemetry import RowWriter
from harness.scenario import Scenario
from harness.trajectory_csv import read_trajectory_csv
from renderer.coma_model import default_bins
from renderer.nucleus import equivalent_radius_km
from renderer.scene import CameraPose, Scene
from renderer.scene_yaml import load_scene

__all__ = ["AGILE", "Orchestrator", "RunSummary", "scene_for_scenario"]

_NS = 1_000_000_000
# The default wheels (0.2 N m, 15 N m s) cannot hold a body-fixed camera on the nucleus at
# 70 km/s and 1000 km (that needs ≈ 1.4 N m and 31 N m s, gnc.control.tracking_authority_
# required); the agile preset is a CMG-class actuator that can.
AGILE = SpacecraftParams(wheel_torque_limit_N_m=2.0, wheel_momentum_limit_N_m_s=40.0)
_ROI_HALF_PX = 24
_ROI_EVERY = 10


@dataclass(frozen=True, slots=True)
class RunSummary:
    out_dir: Path
    frames: int
    complete: bool
    error: str | None
    wall_s: float
    packets_lost: int
    stale_responses: int
    deadline_misses: int


def scene_for_scenario(sc: Scenario) -> Scene:
    """The scenario's scene: its scene file, resized, with the scenario's comet overrides."""
    scene = load_scene(sc.resolve(sc.scene))
    cam = (
        scene.camera
        if sc.render.size_px is None
        else scene.camera.with_size(sc.render.size_px, sc.render.size_px)
    )
    comet = scene.comet
    o = sc.comet
    if o.nucleus is not None:
        comet = dataclasses.replace(comet, nucleus=o.nucleus)
    coma = comet.coma
    if o.afrho_cm is not None:
        coma = dataclasses.replace(coma, bins=default_bins(o.afrho_cm))
    if o.activity is not None:
        coma = dataclasses.replace(coma, activity=o.activity)
    jets = comet.jets
    if o.jets.strength is not None:
        jets = dataclasses.replace(jets, strength=o.jets.strength)
    if o.jets.sources is not None:
        jets = dataclasses.replace(jets, sources=o.jets.sources)
    effects = scene.effects
    if jets.strength > 0 and effects.jets is False:
        effects = dataclasses.replace(effects, jets=True)  # a swept jet strength means jets on
    comet = dataclasses.replace(comet, coma=coma, jets=jets)
    return dataclasses.replace(scene, camera=cam, comet=comet, effects=effects)


class _Trajectory:
    """Truth relative state r, v at integer-ns loop time, from the scenario's source."""

    def __init__(self, sc: Scenario, s_hat_N: tuple[float, float, float]) -> None:
        t = sc.trajectory
        self.flyby: StraightLineFlyby | None = None
        if t.kind == "flyby":
            self.flyby = StraightLineFlyby(
                t.v_rel_km_s, t.miss_km, t.t_ca_s, t.v_hat_N, t.b_hat_N, s_hat_N
            )
        elif t.kind == "csv":
            if t.file is None:
                raise ValueError("trajectory.kind 'csv' needs trajectory.file")
            self.table = read_trajectory_csv(sc.resolve(t.file))
        else:
            if t.file is None:
                raise ValueError("trajectory.kind 'oem' needs trajectory.file")
            from harness.ccsds_oem import read_oem

            self.table = read_oem(sc.resolve(t.file)).as_trajectory()

    def state(self, t_ns: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        if self.flyby is not None:
            return self.flyby.state_at_ns(t_ns)
        return self.table.state_at(t_ns / _NS)


@dataclass
class _Pending:
    """Truth kept per shown frame until its telemetry arrives (free-running mode)."""

    truth: dict[int, dict[str, Any]] = field(default_factory=dict)
    exposed: dict[int, int] = field(default_factory=dict)


class Orchestrator:
    """One closed-loop run of a scenario into ``out_dir``."""

    def __init__(self, scenario: Scenario, out_dir: Path, progress: bool = False) -> None:
        self.sc = scenario
        self.out_dir = Path(out_dir)
        self.progress = progress
        self._configured = False

    # ------------------------------------------------------------------ configure
    def configure(self) -> None:
        """Build every component and make every connection (one place)."""
        sc = self.sc
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / "rois").mkdir(exist_ok=True)
        seeds = np.random.SeedSequence(sc.seed).spawn(6)
        self.rng_attitude = np.random.default_rng(seeds[0])
        self.rng_dust = np.random.default_rng(seeds[1])
        self.rng_nav = np.random.default_rng(seeds[2])
        self.base_scene = scene_for_scenario(sc)
        self.camera = self.base_scene.camera
        self.dcm_CB = np.eye(3)
        self.traj = _Trajectory(sc, self.base_scene.sun.s_hat_N)
        self.dt_ns = round(_NS / sc.time.camera_rate_hz)
        self.t0_ns = round(sc.time.t_start_s * _NS)
        self.n_ticks = int((round(sc.time.t_end_s * _NS) - self.t0_ns) // self.dt_ns)
        if self.n_ticks < 1:
            raise ValueError(
                f"time.t_end_s must be at least one frame after t_start_s; got {sc.time}"
            )
        self.chain = ImageChain(self.camera, sc.display, sc.render.backend, seed=seeds[3])
        self.params = AGILE if sc.gnc.spacecraft == "agile" else SpacecraftParams()
        self.dyn = AttitudeDynamics(
            self.params,
            IntegratorSettings("rk", rk_max_step_s=min(0.025, self.dt_ns / _NS / 2))
            if sc.gnc.integrator == "rk"
            else IntegratorSettings("cvodes", rtol=1e-8, atol=1e-10),
        )
        self.nav = NavFilter()
        self.guidance = PointingGuidance(self.dcm_CB)
        dt_s = self.dt_ns / _NS
        self.ctrl = (
            PDController(self.params)
            if sc.gnc.controller == "pd"
            else MPCController(self.params, dt_s=dt_s)
        )
        self.modes = PointingModeManager()
        self.latency = LatencyLine[LosMeasurement](round(sc.dpu.latency_ms * 1e6))
        self.kicks = tuple(self._kick(k) for k in sc.dust.kicks)
        self.dust: DustInLoop | None = None
        coma = self.base_scene.comet.coma
        if sc.dust.sampled and coma.bins and coma.activity > 0:
            grains = tuple(
                GrainBin(
                    C_km_inv=b.C_km_inv * coma.activity,
                    K1=b.K1,
                    K2=b.K2,
                    mass_kg=b.mass_kg,
                    radius_um=b.radius_um,
                )
                for b in coma.bins
            )
            self.dust = DustInLoop(
                DustImpactParams(
                    grains,
                    beta=sc.dust.beta,
                    R_nucleus_km=equivalent_radius_km(self.base_scene.comet.nucleus),
                    R_max_km=coma.R_max_km,
                ),
                self.base_scene.sun.s_hat_N,
                self.rng_dust,
            )
        self.pipeline_config = self._pipeline_config(seeds[4])
        self.camera_model = CameraModel(intrinsics=self.camera, **dataclasses.asdict(sc.camera))
        self.budget = ErrorBudget(dn=sc.effects_budget_dn, px=sc.effects_budget_px)
        (self.out_dir / "scenario.json").write_text(
            json.dumps(_jsonable(dataclasses.asdict(sc)), indent=2)
        )
        self._configured = True

    def _kick(self, k: Any) -> AngularImpulse:
        t_ns = round(k.t_s * _NS)
        if k.dL_Nms is not None:
            return AngularImpulse(t_ns, tuple(float(c) for c in k.dL_Nms))
        return scripted_kick(
            t_ns, np.radians(np.asarray(k.delta_omega_deg_s, dtype=np.float64)), self.params
        )

    def _pipeline_config(self, seed: np.random.SeedSequence) -> PipelineConfig:
        from renderer.stars import hipparcos, space_motion_directions_N

        sc, scene = self.sc, self.base_scene
        cat = hipparcos().brighter_than(sc.dpu.onboard_mag_limit)
        u_N = space_motion_directions_N(cat, scene.stars.epoch_jyear)
        npz = self.out_dir / "onboard_catalogue.npz"
        np.savez(npz, u_N=u_N, ids=cat.hip_id.astype(np.int64), mags=cat.vmag)
        cam = self.camera
        intr = {
            "width_px": cam.width_px,
            "height_px": cam.height_px,
            "focal_length_mm": cam.focal_length_mm,
            "pixel_pitch_um": cam.pixel_pitch_um,
            "f_number": cam.f_number,
            "distortion": list(cam.distortion),
            "adc_bits": cam.adc_bits,
        }
        camera = {k: v for k, v in dataclasses.asdict(sc.camera).items()}
        dpu = {
            "gain_e_per_dn": sc.camera.gain_e_per_dn,
            "psf_sigma_px": max(sc.camera.psf_sigma_px, 0.5),
            "initial_exposure_s": sc.dpu.initial_exposure_s,
            "nso_peak_fraction": sc.dpu.nso_peak_fraction,
        }
        return PipelineConfig(str(npz), intr, camera, dpu, seed=int(seed.generate_state(1)[0]))

    # ------------------------------------------------------------------ helpers
    def _scene_at(
        self, t_ns: int, r: NDArray[np.float64], v: NDArray[np.float64], q_BN: Any
    ) -> Scene:
        dcm_CN = self.dcm_CB @ Rotation.from_quat(q_BN).as_matrix()
        v_obs = v + np.asarray(self.sc.v_sun_km_s)
        pose = CameraPose(
            r_CN_N_km=tuple(float(c) for c in r),
            q_CN=tuple(float(c) for c in Rotation.from_matrix(dcm_CN).as_quat(canonical=True)),
            v_CN_N_km_s=tuple(float(c) for c in v_obs),
        )
        scene = dataclasses.replace(self.base_scene, pose=pose)
        period_h = self.sc.comet.rotation_period_h
        if period_h is not None:
            theta = 2 * math.pi * (t_ns / _NS) / (period_h * 3600.0)
            spin = Rotation.from_rotvec(
                theta
                * np.asarray(self.sc.comet.spin_axis_N)
                / np.linalg.norm(self.sc.comet.spin_axis_N)
            )
            nuc = scene.comet.nucleus
            dcm_PN = Rotation.from_quat(nuc.q_PN).as_matrix() @ spin.as_matrix().T
            q_PN = tuple(float(c) for c in Rotation.from_matrix(dcm_PN).as_quat(canonical=True))
            scene = dataclasses.replace(
                scene,
                comet=dataclasses.replace(scene.comet, nucleus=dataclasses.replace(nuc, q_PN=q_PN)),
            )
        return scene

    def _pixel(self, u_C: NDArray[np.float64]) -> tuple[float, float]:
        K = self.camera.K
        return float(K[0, 0] * u_C[0] / u_C[2] + K[0, 2]), float(
            K[1, 1] * u_C[1] / u_C[2] + K[1, 2]
        )

    def _angles(self, x: float, y: float) -> tuple[float, float]:
        K = self.camera.K
        return math.atan((x - K[0, 2]) / K[0, 0]), math.atan((y - K[1, 2]) / K[1, 1])

    def _q_est_BN(self, q_BN: Any) -> NDArray[np.float64]:
        sigma = self.sc.gnc.attitude_knowledge_sigma_rad
        noise = Rotation.from_rotvec(sigma * self.rng_attitude.normal(size=3))
        return (noise * Rotation.from_quat(q_BN)).as_quat()

    # ------------------------------------------------------------------ run
    def run(self) -> RunSummary:
        if not self._configured:
            self.configure()
        sc = self.sc
        out = self.out_dir
        _write_status(out, "running", 0)
        t_wall0 = time.perf_counter()
        writer = RowWriter(out / "telemetry.csv")
        timing = RowWriter(out / "timing.csv")
        dpu: InProcessDpu | LinkedDpu | None = None
        frames = 0
        error: str | None = None
        deadline_misses = 0
        try:
            mode = "free" if sc.mode == "sil-free" else "lockstep"
            if mode == "free" and sc.dpu.link == "inprocess":
                raise ValueError("mode sil-free needs a DPU on a link (dpu.link: serial or can)")
            dpu = open_dpu_session(
                sc.dpu.link,
                self.pipeline_config,
                out / "pipeline.json",
                (self.camera.height_px, self.camera.width_px),
                sc.dpu.response_timeout_s,
                mode=mode,
                rate_hz=sc.time.camera_rate_hz,
                log_dir=out,
            )
            frames, deadline_misses = self._ticks(dpu, writer, timing, t_wall0)
        except (DpuLostError, OSError, ValueError, RuntimeError) as err:
            error = f"{type(err).__name__}: {err}"
        finally:
            writer.close()
            timing.close()
            if dpu is not None:
                packets_lost = _packets_lost(dpu)
                stale = dpu.stale_responses
                dpu.close()
            else:
                packets_lost, stale = 0, 0
            self.chain.close()
        complete = error is None and frames == self.n_ticks
        wall = time.perf_counter() - t_wall0
        _write_status(
            out,
            "complete" if complete else "incomplete",
            frames,
            error=error,
            extra={
                "packets_lost": packets_lost,
                "stale_responses": stale,
                "deadline_misses": deadline_misses,
                "wall_s": wall,
            },
        )
        return RunSummary(out, frames, complete, error, wall, packets_lost, stale, deadline_misses)

    def _ticks(
        self, dpu: InProcessDpu | LinkedDpu, writer: RowWriter, timing: RowWriter, t_wall0: float
    ) -> tuple[int, int]:
        sc = self.sc
        dt_ns, t0 = self.dt_ns, self.t0_ns
        dt_s = dt_ns / _NS
        r0, v0 = self.traj.state(t0)
        dcm_RN, w_RN_N, _ = pointing_reference(r0, v0, self.dcm_CB)
        state = self.dyn.reset(t0, quat_from_dcm(dcm_RN), dcm_RN @ w_RN_N)
        if sc.gnc.perfect_navigation:
            P0 = np.diag([1e-12] * 6)
            self.nav.reset(t0, r0, v0, P0)
        else:
            P0 = np.diag([sc.gnc.nav_sigma_r_km**2] * 3 + [sc.gnc.nav_sigma_v_km_s**2] * 3)
            x0 = np.concatenate([r0, v0]) + self.rng_nav.multivariate_normal(np.zeros(6), P0)
            self.nav.reset(t0, x0[:3], x0[3:], P0)
        self.modes.reset(t0)
        status = self.modes.update(t0, True)
        if self.dust is not None:
            self.dust.reset(t0, r0, v0, state.q_BN)
        exposure_s = sc.dpu.initial_exposure_s
        err_prev = 0.0
        realtime = sc.mode in ("hil-realtime", "sil-free")
        misses = 0
        pending = _Pending()
        bar = _progress(self.n_ticks) if self.progress else None
        effects_log = open(self.out_dir / "effects.jsonl", "w")  # noqa: SIM115 - for the run
        est: NavEstimate
        for k in range(self.n_ticks):
            t_ns = t0 + k * dt_ns
            if realtime:
                wait = t_wall0 + k * dt_s - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
            tick_wall0 = time.perf_counter()
            r, v = self.traj.state(t_ns)
            scene = self._scene_at(t_ns, r, v, state.q_BN)
            dcm_CN = scene.pose.dcm_CN
            omega_C = self.dcm_CB @ np.asarray(state.omega_BN_B)
            plan = plan_effects(
                scene,
                self.camera_model,
                exposure_s,
                self.budget,
                omega_CN_C_rad_s=tuple(float(c) for c in omega_C),
                display=self.chain.display,
                frame_interval_s=dt_s,
                dust=None if self.dust is None else self.dust.params,
                spacecraft=self.params,
            )
            scene = plan.apply(scene)
            out = self.chain.frame(
                scene,
                omega_C,
                exposure_s,
                smear=plan.is_on("smear"),
                quantise=plan.is_on("display_quantisation"),
            )
            effects_log.write(json.dumps({"frame_id": k, **plan.to_record()}) + "\n")
            effects_log.flush()
            u_C_true = dcm_CN @ (-r / np.linalg.norm(r))
            x_true, y_true = self._pixel(u_C_true)
            by, bx = np.unravel_index(int(np.argmax(out.radiance)), out.radiance.shape)
            truth = {
                "x_true_px": x_true,
                "y_true_px": y_true,
                "q_BN": state.q_BN,
                "bright_x_px": float(bx),
                "bright_y_px": float(by),
            }
            t_d0 = time.perf_counter()
            tm: Telemetry | None
            if sc.mode == "sil-free":
                assert isinstance(dpu, LinkedDpu)
                dpu.show(k, out.shown, t_ns)
                pending.truth[k] = truth
                arrived = dpu.poll(0.0)
                tm = arrived[-1] if arrived else None
                for a in arrived:
                    pending.exposed[a.frame_id] = pending.exposed.get(a.frame_id, 0) + 1
            else:
                tm = dpu.exchange(k, out.shown, t_ns)
            dpu_ms = 1e3 * (time.perf_counter() - t_d0)
            t_g0 = time.perf_counter()
            seen = (
                truth
                if (tm is None or sc.mode != "sil-free")
                else pending.truth.get(tm.frame_id, truth)
            )
            meas_valid: bool | None = None
            cob = (math.nan, math.nan, math.nan, math.nan)
            if tm is not None:
                exposure_s = tm.exposure_time_us * 1e-6
                t_meas = tm.t_mid_ns if sc.mode != "sil-free" else t0 + tm.frame_id * dt_ns
                if tm.nsos:
                    nso = tm.nsos[0]
                    q_BN_seen = seen["q_BN"]
                    if tm.q_valid:
                        q_CN_meas = np.asarray(tm.q_CN)
                    else:
                        dcm_est = (
                            self.dcm_CB @ Rotation.from_quat(self._q_est_BN(q_BN_seen)).as_matrix()
                        )
                        q_CN_meas = Rotation.from_matrix(dcm_est).as_quat()
                    self.latency.push(
                        t_meas,
                        los_measurement_from_centroid(
                            t_meas,
                            nso.x_px,
                            nso.y_px,
                            self.camera.K,
                            q_CN_meas,
                            sc.dpu.centroid_sigma_px,
                        ),
                    )
                    cob = (nso.x_px, nso.y_px, nso.flux_dn, nso.snr)
                else:
                    self.latency.push(t_meas, LosMeasurement(t_meas, (0.0, 0.0, 1.0), 1.0, False))
            ready = self.latency.pop_ready(t_ns)
            meas = ready[-1] if ready else None
            if meas is not None:
                meas_valid = meas.valid
            est = self.nav.update(t_ns, meas if (meas is not None and meas.valid) else None)
            if sc.gnc.perfect_navigation:
                est = NavEstimate(
                    t_ns,
                    tuple(r.tolist()),
                    tuple(v.tolist()),
                    tuple(map(tuple, np.diag([1e-12] * 6))),
                    0,
                    0,
                    0,
                    0.0,
                )
            status = self.modes.update(t_ns, meas_valid, err_prev)
            ref = self.guidance.update(t_ns, est, t_ns + dt_ns, status.offset_C_rad)
            phi, _, _ = tracking_error(state, ref)
            err_prev = float(np.linalg.norm(phi))
            cmd = self.ctrl.update(t_ns, state, ref, dt_s)
            r1, v1 = self.traj.state(t_ns + dt_ns)
            impulses = [kk for kk in self.kicks if t_ns < kk.t_ns <= t_ns + dt_ns]
            n_impacts, dL = 0, np.zeros(3)
            for kk in impulses:
                dL += np.asarray(kk.dL_B_N_m_s)
            swarm_dL = np.zeros(3)
            if self.dust is not None:
                new, swarm = self.dust.update(t_ns + dt_ns, r1, v1, state.q_BN)
                n_impacts = len(new)
                for imp in new:
                    impulses.append(imp.as_impulse())
                    dL += np.asarray(imp.dL_B_N_m_s)
                if swarm is not None:
                    impulses.append(swarm)
                    swarm_dL = np.asarray(swarm.dL_B_N_m_s)
            row_state = state
            state = self.dyn.update(t_ns + dt_ns, cmd, impulses=impulses)
            gnc_ms = 1e3 * (time.perf_counter() - t_g0)
            alpha_c, beta_c = (math.nan, math.nan)
            if not math.isnan(cob[0]):
                a_m, b_m = self._angles(cob[0], cob[1])
                a_t, b_t = self._angles(seen["x_true_px"], seen["y_true_px"])
                alpha_c, beta_c = a_m - a_t, b_m - b_t
            a_b, b_b = self._angles(truth["bright_x_px"], truth["bright_y_px"])
            a_t0, b_t0 = self._angles(x_true, y_true)
            P = est.cov
            r_err = np.asarray(est.r_BN_N_km) - r
            row = {
                "frame_id": k,
                "t_s": t_ns / _NS,
                "range_km": float(np.linalg.norm(r)),
                "r_x_km": float(r[0]),
                "r_y_km": float(r[1]),
                "r_z_km": float(r[2]),
                "q_x": row_state.q_BN[0],
                "q_y": row_state.q_BN[1],
                "q_z": row_state.q_BN[2],
                "q_w": row_state.q_BN[3],
                "omega_x_rad_s": row_state.omega_BN_B[0],
                "omega_y_rad_s": row_state.omega_BN_B[1],
                "omega_z_rad_s": row_state.omega_BN_B[2],
                "h_x_Nms": row_state.h_B[0],
                "h_y_Nms": row_state.h_B[1],
                "h_z_Nms": row_state.h_B[2],
                "boresight_error_rad": math.acos(float(np.clip(u_C_true[2], -1.0, 1.0))),
                "x_true_px": x_true,
                "y_true_px": y_true,
                "telemetry": tm is not None,
                "tm_frame_id": -1 if tm is None else tm.frame_id,
                "lock_state": "" if tm is None else tm.lock_state.name,
                "q_dpu_valid": bool(tm is not None and tm.q_valid),
                "n_stars": 0 if tm is None else len(tm.stars),
                "exposure_s": exposure_s,
                "display_gain": out.display_gain,
                "display_clipped_fraction": out.clipped_fraction,
                "cob_x_px": cob[0],
                "cob_y_px": cob[1],
                "cob_flux_dn": cob[2],
                "cob_snr": cob[3],
                "cob_alpha_rad": alpha_c,
                "cob_beta_rad": beta_c,
                "bright_x_px": truth["bright_x_px"],
                "bright_y_px": truth["bright_y_px"],
                "bright_alpha_rad": a_b - a_t0,
                "bright_beta_rad": b_b - b_t0,
                "meas_delivered": meas is not None,
                "meas_valid": bool(meas_valid),
                "nav_err_km": float(np.linalg.norm(r_err)),
                "nav_err_x_km": float(r_err[0]),
                "nav_err_y_km": float(r_err[1]),
                "nav_err_z_km": float(r_err[2]),
                "nav_sigma_x_km": math.sqrt(P[0, 0]),
                "nav_sigma_y_km": math.sqrt(P[1, 1]),
                "nav_sigma_z_km": math.sqrt(P[2, 2]),
                "nav_min_eig": float(np.linalg.eigvalsh(P).min()),
                "nav_accepted": est.n_accepted,
                "nav_rejected": est.n_rejected,
                "mode": status.mode.value,
                "tracking_error_rad": err_prev,
                "impacts": n_impacts,
                "dL_x_Nms": float(dL[0]),
                "dL_y_Nms": float(dL[1]),
                "dL_z_Nms": float(dL[2]),
                "swarm_dL_Nms": float(np.linalg.norm(swarm_dL)),
            }
            writer.write(row)
            tick_ms = 1e3 * (time.perf_counter() - tick_wall0)
            missed = realtime and (time.perf_counter() - t_wall0) > (k + 1) * dt_s
            misses += int(missed)
            timing.write(
                {
                    "frame_id": k,
                    "render_ms": out.render_ms,
                    "display_ms": out.display_ms,
                    "dpu_ms": dpu_ms,
                    "gnc_ms": gnc_ms,
                    "tick_ms": tick_ms,
                    "deadline_missed": missed,
                }
            )
            if k % _ROI_EVERY == 0:
                self._save_roi(k, out.shown, x_true, y_true, cob)
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        effects_log.close()
        if sc.mode == "sil-free":
            (self.out_dir / "free_running.json").write_text(
                json.dumps(
                    {
                        "frames_shown": self.n_ticks,
                        "frames_exposed": len(pending.exposed),
                        "frames_dropped": self.n_ticks - len(pending.exposed),
                        "frames_repeated": sum(1 for c in pending.exposed.values() if c > 1),
                    },
                    indent=2,
                )
            )
        return self.n_ticks, misses

    def _save_roi(
        self, k: int, shown: NDArray[np.float32], x: float, y: float, cob: tuple[float, ...]
    ) -> None:
        h, w = shown.shape
        cx, cy = int(round(x)), int(round(y))
        r = _ROI_HALF_PX
        crop = np.zeros((2 * r, 2 * r), np.float32)
        y0, y1, x0, x1 = max(0, cy - r), min(h, cy + r), max(0, cx - r), min(w, cx + r)
        if y1 > y0 and x1 > x0:
            crop[y0 - (cy - r) : y1 - (cy - r), x0 - (cx - r) : x1 - (cx - r)] = shown[y0:y1, x0:x1]
        np.savez(
            self.out_dir / "rois" / f"roi_{k:06d}.npz",
            crop=crop,
            origin=np.array([cx - r, cy - r]),
            cob=np.array(cob[:2]),
            truth=np.array([x, y]),
        )


def _packets_lost(dpu: InProcessDpu | LinkedDpu) -> int:
    if isinstance(dpu, LinkedDpu):
        s = dpu.link_stats
        return int(s.dropped + s.corrupt)
    return 0


def _progress(total: int):  # noqa: ANN202 - tqdm's type
    from tqdm import tqdm

    return tqdm(total=total, unit="frame", desc="closed loop", dynamic_ncols=True)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


def _write_status(
    out: Path,
    state: str,
    frames: int,
    error: str | None = None,
    extra: dict[str, Any] | None = None,
) -> None:
    data = {"state": state, "frames": frames, "error": error, **(extra or {})}
    tmp = out / "status.json.tmp"
    tmp.write_text(json.dumps(data, indent=2))
    tmp.replace(out / "status.json")
