"""The closed loop (DESIGN.md §2) as a sequence of stages; :meth:`Orchestrator.tick` is::

    now = truth.at(schedule.t_ns(k), state)                  # truth.py: r_BN_N, v_BN_N, q_BN
    shots = {u: expose.expose(u, k, now)                     # expose.py: plan.py, chain.py
             for u in schedule.due(k)}                       #   (render → display), DPU,
                                                             #   measure.py
    g = gnc.update(now, dt)                                  # gnc_stage.py: filter, guidance,
                                                             #   control → wheel torque
    step = truth.advance(now, dt, g.cmd)                     # dynamics + kicks + dust
    gnc.propagate(now.t_ns + dt, now.state, step.state)      # attitude estimator on the gyro
    rec = tick_record(k, now, ..., shots[first], g, step)    # record.py → records.TickRecord
    state = step.state; record.tick(rec, timing, shot)       # telemetry.csv, timing.csv

The lifecycle is explicit, as in Basilisk: :meth:`Orchestrator.configure` validates the
scenario and builds every component (harness.orchestrator.components) before anything runs;
:meth:`Orchestrator.run` starts up (DPU sessions), initialises the stages at the start time,
runs the ticks the schedule (harness.orchestrator.schedule) holds and finalises the run
folder. Modes:

- ``sil-lockstep``: each frame triggers one exposure and the loop waits for its telemetry
  (deterministic: same scenario and seed ⇒ bit-identical telemetry.csv);
- ``sil-free``: the simulated DPU exposes the latest displayed frame on its own clock at the
  camera rate; the loop runs paced to the wall clock and takes whatever telemetry arrived,
  matched to the truth by frame id, counting dropped and repeated frames;
- ``hil-realtime``: wall-clock paced to the display refresh, triggered exposures; render,
  display and DPU latencies are logged per frame and a frame that misses its deadline is
  counted, not hidden. A tick that began too late to end inside its slot (the tick before
  overran) is dropped, as a bench's display keeps the previous frame: the truth and
  the GNC step over it, nothing is rendered, shown or exposed, and the loop realigns to
  the schedule (harness.orchestrator.schedule.Pacer); the dropped frames are counted
  (``timing.csv`` ``dropped_frames``, a ``frame_dropped`` event each, ``status.json``) and
  their ticks count as missed.

The effect planner (harness.effects) decides each frame which renderer- and harness-side
effects it calls for within the scenario's error budget; its decisions go to
``effects.jsonl``. Camera-side effects (PSF, noise terms) run inside the DPU's process.

Several cameras: each has its own image chain, display, DPU session, latency line and
table ``cameras/<name>.csv`` keyed by its own frame ids; the loop ticks at the greatest
common divisor of their periods. The navigation cameras feed the fused filter; the star
trackers feed the attitude estimator, which is the attitude a LOS is referred to when its
own DPU has no star solution. Guidance follows the first healthy navigation camera.
Failures and reacquisitions go to ``events.jsonl``. Whether each camera ever had the target
in its field, detectable and locked on goes to ``target.json``
(harness.orchestrator.visibility); a navigation camera that never did makes an event and a
run warning (``RunSummary.warnings``, ``status.json``).

Assumptions and limitations: the smear drawn into a frame uses the exposure of the previous
frame's telemetry (the DPU decides the next exposure after processing).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dpu_interfaces.links.supervision import DpuLostError
from dpu_interfaces.sim.heap import keep_freed_memory
from gnc import (
    AttitudeDynamics,
    IntegratorSettings,
    MPCController,
    PDController,
    PointingGuidance,
    SpacecraftParams,
)
from gnc.dynamics import AttitudeState
from gnc.filter import FusedNavFilter
from gnc.frames import quat_from_dcm
from gnc.guidance import pointing_reference
from gnc.sensors import Gyro, GyroParams
from gnc.timebase import NS_PER_MS, NS_PER_S
from harness.effects import EffectPlanner, ErrorBudget
from harness.orchestrator import run_files
from harness.orchestrator.cameras import aperture_hit, resolve_cameras
from harness.orchestrator.components import (
    AGILE,
    build_units,
    dust_in_loop,
    kick_impulse,
    rendered_catalogue,
    scene_for_scenario,
    validate,
)
from harness.orchestrator.dpu_session import open_dpu_session
from harness.orchestrator.events import EventLog
from harness.orchestrator.expose import ExposeStage, Shot
from harness.orchestrator.gnc_stage import GncStage, pointing_modes
from harness.orchestrator.nav_errors import NAV_ERRORS, attitude_estimator, los_error_model
from harness.orchestrator.plan import PlanStage
from harness.orchestrator.record import RecordStage, tick_record
from harness.orchestrator.records import TickRecord, TimingRecord
from harness.orchestrator.schedule import CameraSchedule, ConfigurationError, Pacer
from harness.orchestrator.startup import start_dpus
from harness.orchestrator.telemetry import RowWriter
from harness.orchestrator.truth import TruthStage
from harness.orchestrator.visibility import TargetVisibility
from harness.scenario import Scenario
from harness.sources import attitude_source, trajectory_source

__all__ = [
    "AGILE",
    "ConfigurationError",
    "Orchestrator",
    "RunSummary",
    "rendered_catalogue",
    "scene_for_scenario",
]

_log = logging.getLogger(__name__)
_RK_MAX_STEP_S = 0.025  # [s] the fixed-step integrator's largest step (≤ half a tick)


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
    events: tuple[dict[str, Any], ...] = ()
    warnings: tuple[str, ...] = ()  # e.g. the target never in a navigation camera's field
    late_frames: int = 0  # frames the DPU answered after the response time-out
    dropped_frames: int = 0  # hil-realtime: frames dropped as their tick began too late


class Orchestrator:
    """One closed-loop run of a scenario into ``out_dir``."""

    def __init__(
        self, scenario: Scenario, out_dir: Path, progress: bool = False,
        nav_errors: str = "gauss_markov",
    ) -> None:
        self.sc = scenario
        self.out_dir = Path(out_dir)
        self.progress = progress
        # navigation: "gauss_markov" (MEKF attitude, CoB-bias and attitude-error states, gnc
        # issue #21) or "white" (the earlier reset-to-tracker attitude, white LOS errors)
        if nav_errors not in NAV_ERRORS:
            raise ValueError(f"nav_errors must be 'gauss_markov' or 'white', got {nav_errors!r}")
        self.nav_errors = nav_errors
        self._configured = False

    # ------------------------------------------------------------------ configure
    def configure(self) -> None:
        """Validate the scenario and build every component (one place); raises
        :class:`ConfigurationError` for a scenario the loop cannot run."""
        sc = self.sc
        self.base_scene = scene_for_scenario(sc)
        self.cams = resolve_cameras(sc, self.base_scene.camera)
        validate(sc, self.cams)
        self.schedule = CameraSchedule.between(
            round(sc.time.t_start_s * NS_PER_S),
            round(sc.time.t_end_s * NS_PER_S),
            [c.period_ns for c in self.cams],
        )
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / "rois").mkdir(exist_ok=True)
        self.multi = bool(sc.cameras)
        seeds = np.random.SeedSequence(sc.seed).spawn(6)
        self.rng_nav = np.random.default_rng(seeds[2])
        traj = trajectory_source(sc, self.base_scene.sun.s_hat_N)
        self.params = AGILE if sc.gnc.spacecraft == "agile" else SpacecraftParams()
        self.units = build_units(
            sc, self.cams, self.base_scene, rendered_catalogue(sc), seeds, traj, self.t0_ns,
            self.out_dir,
        )
        self.event_log = EventLog(self.out_dir / "events.jsonl")
        dust = dust_in_loop(sc, self.base_scene, np.random.default_rng(seeds[1]))
        self.truth = TruthStage(
            traj,
            self._dynamics(),
            [kick_impulse(k, self.params) for k in sc.dust.kicks],
            sc.dust.kicks,
            dust,
            self._on_hit,
            attitude_source(sc),
        )
        self.gnc = self._gnc_stage(np.random.default_rng(seeds[0]), np.random.default_rng(seeds[5]))
        self.budget = ErrorBudget(dn=sc.effects_budget_dn, px=sc.effects_budget_px)
        self.planner = EffectPlanner(self.budget)  # keeps the expensive bounds across ticks
        self._dust_params = None if dust is None else dust.params
        run_files.write_scenario(self.out_dir, sc)
        self._configured = True

    def _dynamics(self) -> AttitudeDynamics:
        if self.sc.gnc.integrator == "rk":
            step = min(_RK_MAX_STEP_S, self.schedule.dt_s / 2)
            return AttitudeDynamics(self.params, IntegratorSettings("rk", rk_max_step_s=step))
        return AttitudeDynamics(self.params, IntegratorSettings("cvodes", rtol=1e-8, atol=1e-10))

    def _gnc_stage(
        self, rng_attitude: np.random.Generator, rng_gyro: np.random.Generator
    ) -> GncStage:
        sc = self.sc
        horizon = max(round(c.dpu.latency_ms * NS_PER_MS) for c in self.cams if c.navigates)
        ctrl = (
            PDController(self.params)
            if sc.gnc.controller == "pd"
            else MPCController(self.params, dt_s=self.schedule.dt_s)
        )
        return GncStage(
            sc,
            self.units,
            FusedNavFilter(horizon_ns=horizon),
            PointingGuidance(np.eye(3)),
            ctrl,
            pointing_modes(self.units),
            # --- navigation error models (gnc issue #21) ---
            attitude_estimator(self.nav_errors, self.cams),
            Gyro(GyroParams(), rng_gyro),
            rng_attitude,
            self.event_log,
            los_error_model(self.nav_errors, sc, self.cams, self.base_scene),
        )

    # ------------------------------------------------------------------ accessors
    @property
    def t0_ns(self) -> int:
        return self.schedule.t0_ns

    @property
    def dt_ns(self) -> int:
        return self.schedule.dt_ns

    @property
    def n_ticks(self) -> int:
        return self.schedule.n_ticks

    @property
    def events(self) -> list[dict[str, Any]]:
        return self.event_log.records

    def _on_hit(self, t_ns: int, point_B_m: Any, mass_kg: float | None) -> None:
        """An impact at ``point_B_m``: a camera whose aperture it falls in is lost."""
        for u in self.units:
            if u.hit_ns is None and aperture_hit(point_B_m, u.cam.aperture):
                u.hit_ns = int(t_ns)
                self.event_log.add(
                    int(t_ns), "dust_hit", u.name,
                    mass_kg=mass_kg, point_B_m=[float(c) for c in point_B_m],
                )

    # ------------------------------------------------------------------ start-up
    def _begin(self) -> None:
        """Configure (if not yet: a scenario that cannot be built — a
        :class:`ConfigurationError`, a scene or trajectory file that does not read — leaves
        ``status.json`` "invalid" with the error and is raised), then mark the run as
        running and open its tables."""
        if not self._configured:
            try:
                self.configure()
            except (ValueError, OSError) as err:
                self.out_dir.mkdir(parents=True, exist_ok=True)
                error = f"{type(err).__name__}: {err}"
                run_files.write_status(self.out_dir, "invalid", 0, error=error)
                raise
        out = self.out_dir
        run_files.write_status(out, "running", 0)
        self.event_log.start()
        self._t_wall0 = time.perf_counter()
        realtime = self.sc.mode in ("hil-realtime", "sil-free")
        self.pacer = Pacer(
            realtime, self.schedule.dt_s, self._t_wall0, drop_late=self.sc.mode == "hil-realtime"
        )
        self.misses = 0
        self.dropped = 0  # camera frames dropped (their tick began after its slot)
        self._gl: Any = None
        if self.multi:
            (out / "cameras").mkdir(exist_ok=True)
        self.record = RecordStage(out)
        self.visibility = TargetVisibility()
        self._effects_log = open(out / "effects.jsonl", "w")  # noqa: SIM115 - for the run

    def _start_up(self) -> None:
        """Share one GL renderer between the cameras, open every DPU session (start-up),
        then initialise the stages at t0."""
        sc = self.sc
        if sc.render.backend == "gl" and len(self.units) > 1:
            from renderer.gl.frame import GLRenderer

            self._gl = GLRenderer()
            for u in self.units:
                u.chain.use_renderer(self._gl)
        mode = "free" if sc.mode == "sil-free" else "lockstep"
        for u in self.units:
            u.log_dir.mkdir(exist_ok=True)
            u.writer = RowWriter(self.out_dir / "cameras" / f"{u.name}.csv") if self.multi else None
            u.dpu = open_dpu_session(
                u.cam.dpu.link,
                u.config,
                u.config_path,
                (u.cam.intrinsics.height_px, u.cam.intrinsics.width_px),
                u.cam.dpu.response_timeout_s,
                mode=mode,
                rate_hz=u.cam.rate_hz,
                log_dir=u.log_dir,
                watchdog_timeout_s=u.cam.dpu.watchdog_timeout_s,
                name=u.name,
                events_path=self.event_log.path,  # link events (a CAN bus-off) join the run's
                codec=u.cam.dpu.codec,  # dpu.codec (#20)
            )
        # Every DPU started in parallel and ready (DpuStatus READY) before tick 0, so that
        # a slow start (a fresh, busy machine) is not taken for a lost DPU on frame 0.
        start_dpus([(u.name, u.dpu) for u in self.units],
                   max(u.cam.dpu.startup_timeout_s for u in self.units), self.progress)
        if self.pacer.realtime:  # shaders compiled, meshes uploaded before the wall clock runs
            for u in self.units:
                u.chain.warm_up(u.scene, u.exposure_s)
        plan = PlanStage(sc, self.planner, self._dust_params, self.params, self._effects_log)
        self.expose = ExposeStage(
            plan, self.event_log, sc.mode == "sil-free", self.t0_ns, self.gnc.att,
            self.gnc.attitude_at, self.gnc.los_error_fields, self.nav_errors == "gauss_markov",
        )
        self._initialise()

    def start(self) -> None:
        """Everything before tick 0: configure, status "running", start-up, initialise.
        Then :meth:`tick` runs one tick and :meth:`finish` closes the run."""
        self._begin()
        self._start_up()

    def _initialise(self) -> None:
        """Truth attitude on the guidance reference at t0; filter, modes, estimator reset."""
        t0 = self.t0_ns
        r0, v0 = self.truth.position(t0)
        self.gnc.select_guide(t0)
        dcm_RN, w_RN_N, _ = pointing_reference(r0, v0, self.gnc.guidance.dcm_CB)
        self.state: AttitudeState = self.truth.reset(t0, quat_from_dcm(dcm_RN), dcm_RN @ w_RN_N)
        self.gnc.reset(t0, r0, v0, self.state.q_BN, self.rng_nav)

    # ------------------------------------------------------------------ the tick
    def tick(self, k: int, drop: bool = False) -> TickRecord:
        """Tick ``k``: truth → per-camera exposure → GNC → truth step → record.

        ``drop``: the tick began after its slot (hil-realtime, the :class:`Pacer`): the
        frames due are dropped (an event each, no frame id spent), the rest of the tick runs."""
        tick_wall0 = time.perf_counter()
        dt_ns = self.schedule.dt_ns
        now = self.truth.at(self.schedule.t_ns(k), self.state)
        n_events = len(self.event_log)
        shots: dict[str, Shot] = {}
        due = self.schedule.due(k)
        dropped = len(due) if drop else 0
        if dropped:
            late_ms = 1e3 * (self.pacer.now() - self.pacer.t_wall0 - k * self.pacer.dt_s)
            for i in due:
                self.event_log.add(
                    now.t_ns, "frame_dropped", self.units[i].name, tick=k, late_ms=late_ms
                )
            self.dropped += dropped
            due = ()
        for i in due:
            u = self.units[i]
            exposure_s = u.exposure_s  # the frame's (the report sets the next one's)
            shots[u.name] = self.expose.expose(u, k, now)
            self.visibility.note(u, shots[u.name], exposure_s)
            self.record.shot(u, shots[u.name])
        self.gnc.note_failures(now.t_ns, self.event_log.since(n_events))
        t_g0 = time.perf_counter()
        g = self.gnc.update(now, dt_ns)
        step = self.truth.advance(now, dt_ns, g.cmd)
        self.gnc.propagate(now.t_ns + dt_ns, now.state, step.state)
        gnc_ms = 1e3 * (time.perf_counter() - t_g0)
        s0 = shots.get(self.units[0].name)
        rec = tick_record(
            k, now, self.units[0], self.units[self.gnc.guide], s0, g, step,
            sum(1 for u in self.units if u.down(now.t_ns) is None),
            run_files.late_frames(self.units),
        )
        self.state = step.state
        missed = self.pacer.missed(k) or dropped > 0
        self.misses += int(missed)
        timing = TimingRecord(
            tick=k,
            render_ms=sum(s.render_ms for s in shots.values()),
            display_ms=sum(s.display_ms for s in shots.values()),
            dpu_ms=sum(s.dpu_ms for s in shots.values()),
            gnc_ms=gnc_ms,
            tick_ms=1e3 * (time.perf_counter() - tick_wall0),
            deadline_missed=missed,
            camera_frames=len(shots),
            dropped_frames=dropped,
        )
        self.record.tick(rec, timing, s0)
        return rec

    # ------------------------------------------------------------------ run
    def run(self) -> RunSummary:
        """Configure (if not yet), start up, run every tick, finalise the run folder.

        A scenario the loop cannot run raises :class:`ConfigurationError` before the status
        says "running" (``status.json`` then says "invalid" with the error); a failure once
        running (a lost DPU, a link error) ends the run "incomplete" with the error."""
        keep_freed_memory()  # frame-sized temporaries from a warm heap (dpu_interfaces.sim.heap)
        self._begin()
        frames, error = 0, None
        try:
            self._start_up()
            frames = self._run_ticks()
        except (DpuLostError, OSError, ValueError, RuntimeError) as err:
            error = f"{type(err).__name__}: {err}"
        except BaseException:
            self._shut_down()
            raise
        return self.finish(frames, error)

    def _run_ticks(self) -> int:
        """Every tick; the number of ticks run."""
        bar = _progress(self.n_ticks) if self.progress else None
        self.pacer.t_wall0 = self.pacer.now()  # tick 0's slot: start-up is not charged to it
        for k in range(self.n_ticks):
            on_time = self.pacer.begin(k, kind=self.schedule.due(k))
            self.tick(k, drop=not on_time)
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        if self.sc.mode == "sil-free":
            run_files.write_free_running(self.out_dir, self.units, self.multi)
        return self.n_ticks

    def finish(self, frames: int, error: str | None = None) -> RunSummary:
        """Close everything; write ``cameras.json`` and the final ``status.json``."""
        packets_lost, stale = self._shut_down()
        complete = error is None and frames == self.n_ticks
        wall = time.perf_counter() - self._t_wall0
        late = run_files.late_frames(self.units)
        run_files.write_cameras_summary(
            self.out_dir, self.schedule.dt_s, self.units[self.gnc.guide].name, self.units,
            self.gnc.nav, self.gnc.att,
        )
        warnings = self.visibility.finish(
            self.out_dir, self.event_log, self.schedule.t_ns(max(frames - 1, 0))
        )
        for w in warnings:
            _log.warning("warning: %s", w)
        extra = {
            "warnings": warnings,
            "packets_lost": packets_lost,
            "stale_responses": stale,
            "late_frames": late,
            "deadline_misses": self.misses,
            "dropped_frames": self.dropped,
            "wall_s": wall,
        }
        state = "complete" if complete else "incomplete"
        run_files.write_status(self.out_dir, state, frames, error=error, extra=extra)
        return RunSummary(
            self.out_dir, frames, complete, error, wall, packets_lost, stale, self.misses,
            tuple(self.events), tuple(warnings), late_frames=late, dropped_frames=self.dropped,
        )

    def _shut_down(self) -> tuple[int, int]:
        """Close every table, session, chain and the shared renderer (once); (packets lost,
        stale responses)."""
        self.record.close()
        self._effects_log.close()
        lost, stale = 0, 0
        for u in self.units:
            if u.writer is not None:
                u.writer.close()
            if u.dpu is not None:
                lost += run_files.packets_lost(u.dpu)
                stale += u.dpu.stale_responses
                u.dpu.close()
            u.chain.close()
        if self._gl is not None:
            self._gl.release()
            self._gl = None
        return lost, stale


def _progress(total: int):  # noqa: ANN202 - tqdm's type
    from tqdm import tqdm

    return tqdm(total=total, unit="frame", desc="closed loop", dynamic_ncols=True)
