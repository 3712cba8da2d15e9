"""The closed loop (DESIGN.md §2): truth → render → display → camera + DPU → filter →
guidance → control → dynamics with dust kicks, for one camera or several.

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

Several cameras (harness.orchestrator.cameras): each camera has its own image chain,
display, DPU session (in-process, or its own sim-DPU process on its own pty/CAN link),
latency line and telemetry table ``cameras/<name>.csv`` keyed by its own frame ids. The
loop ticks at the greatest common divisor of the camera periods; a camera exposes on the
ticks that fall on its period. The navigation cameras (``navcam``, ``wide``) feed the fused
filter (gnc.filter.FusedNavFilter, horizon = the longest latency); the star trackers feed
the attitude estimator (gnc.filter.AttitudeEstimator, propagated with a gyro), which is the
attitude a LOS is referred to when its own DPU has no star solution. Guidance points the
boresight of the first healthy navigation camera (NAVCAMs before wide-angle ones) at the
nucleus; when it fails the next one takes over. Failures (scripted, or a sampled dust grain
inside a camera's aperture) and the reacquisitions after them go to ``events.jsonl``.
``telemetry.csv`` keeps one row per tick with the first camera's frame columns (NaN on ticks
where it does not expose).

Assumptions and limitations: without star trackers, the attitude a LOS is referred to is the
DPU's own star solution when valid, else the truth with the star tracker's noise (as for one
camera); the smear drawn into a frame uses the exposure of the previous frame's telemetry
(the DPU decides the next exposure after processing).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
import zlib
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
    PDController,
    PointingGuidance,
    PointingModeManager,
    SpacecraftParams,
    los_measurement_from_centroid,
    scripted_kick,
)
from gnc.attitude import AttitudeMekf
from gnc.centroid_error import IN_LOOP, CentroidErrorModel
from gnc.control import tracking_error
from gnc.filter import (
    AttitudeEstimator,
    AttitudeMeasurement,
    FusedNavFilter,
    LosMeasurement,
    nees,
)
from gnc.frames import quat_from_dcm
from gnc.guidance import pointing_reference
from gnc.sensors import Gyro, GyroParams, LatencyLine, quest_covariance
from harness.effects import ErrorBudget, plan_effects
from harness.orchestrator.cameras import (
    ResolvedCamera,
    aperture_hit,
    base_tick_ns,
    failure_at,
    onboard_catalogue_arrays,
    resolve_cameras,
    star_tracker_sigma_rad,
)
from harness.orchestrator.chain import ImageChain
from harness.orchestrator.dpu_session import InProcessDpu, LinkedDpu, open_dpu_session
from harness.orchestrator.dust_swarm import DustInLoop
from harness.orchestrator.telemetry import RowWriter
from harness.scenario import Scenario
from harness.sources import trajectory_source
from renderer.coma_model import default_bins
from renderer.nucleus import equivalent_radius_km
from renderer.scene import CameraIntrinsics, CameraPose, Effects, Scene
from renderer.scene_yaml import load_scene
from renderer.stars import StarCatalogue, load_catalogue

__all__ = ["AGILE", "Orchestrator", "RunSummary", "rendered_catalogue", "scene_for_scenario"]

_NS = 1_000_000_000
# The default wheels (0.2 N m, 15 N m s) cannot hold a body-fixed camera on the nucleus at
# 70 km/s and 1000 km (that needs ≈ 1.4 N m and 31 N m s, gnc.control.tracking_authority_
# required); the agile preset is a CMG-class actuator that can.
AGILE = SpacecraftParams(wheel_torque_limit_N_m=2.0, wheel_momentum_limit_N_m_s=40.0)
_ROI_HALF_PX = 24
_ROI_EVERY = 10
_LIS_EPS_PX = 0.2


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
    stars = scene.stars
    if sc.stars.mag_limit is not None:
        stars = dataclasses.replace(stars, mag_limit=sc.stars.mag_limit)
    return dataclasses.replace(scene, camera=cam, comet=comet, effects=effects, stars=stars)


def rendered_catalogue(sc: Scenario) -> StarCatalogue | None:
    """The catalogue the scenario renders (None: the scene's own)."""
    s = sc.stars
    if s.catalogue is None:
        return None
    return load_catalogue(
        s.catalogue, None if s.path is None else sc.resolve(s.path), None, s.epoch_jyear
    )


@dataclass
class _Pending:
    """Truth kept per shown frame until its telemetry arrives (free-running mode)."""

    truth: dict[int, dict[str, Any]] = field(default_factory=dict)
    exposed: dict[int, int] = field(default_factory=dict)


@dataclass
class _Unit:
    """One camera's live state in the loop."""

    cam: ResolvedCamera
    chain: ImageChain
    model: CameraModel
    config: PipelineConfig
    scene: Scene  # the base scene with this camera's intrinsics
    latency: LatencyLine[Any]
    config_path: Path
    log_dir: Path
    exposure_s: float = 0.01
    frame: int = 0
    dpu: InProcessDpu | LinkedDpu | None = None
    writer: RowWriter | None = None
    pending: _Pending = field(default_factory=_Pending)
    hit_ns: int | None = None
    was_down: bool = False
    await_reacquisition: bool = False
    no_report: int = 0
    frames_shown: int = 0

    @property
    def name(self) -> str:
        return self.cam.name

    def down(self, t_ns: int) -> str | None:
        """``camera`` or ``link`` while failed (scripted or hit by a grain), else None."""
        what = failure_at(self.cam.failures, t_ns / _NS)
        if self.hit_ns is not None and t_ns >= self.hit_ns:
            return "camera"
        return what


@dataclass
class _Shot:
    """One camera frame of one tick."""

    row: dict[str, Any]
    out: Any | None  # ChainOutput (None: camera down)
    tm: Telemetry | None
    cob: tuple[float, float, float, float]
    x_true: float
    y_true: float
    render_ms: float = 0.0
    display_ms: float = 0.0
    dpu_ms: float = 0.0


def _backend_effects(effects: Effects, backend: str) -> Effects:
    """The scene's switches as this backend can honour them: the GL renderer integrates the
    coma in a fragment shader per pixel, so an undecided ``coma_per_pixel`` is on there (the
    telemetry then says what ran)."""
    if backend == "gl" and effects.coma_per_pixel is None:
        return dataclasses.replace(effects, coma_per_pixel=True)
    return effects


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
        if nav_errors not in ("gauss_markov", "white"):
            raise ValueError(f"nav_errors must be 'gauss_markov' or 'white', got {nav_errors!r}")
        self.nav_errors = nav_errors
        self._configured = False

    # ------------------------------------------------------------------ configure
    def configure(self) -> None:
        """Build every component and make every connection (one place)."""
        sc = self.sc
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / "rois").mkdir(exist_ok=True)
        self.multi = bool(sc.cameras)
        self.base_scene = scene_for_scenario(sc)
        self.cams = resolve_cameras(sc, self.base_scene.camera)
        seeds = np.random.SeedSequence(sc.seed).spawn(6)
        self.rng_attitude = np.random.default_rng(seeds[0])
        self.rng_dust = np.random.default_rng(seeds[1])
        self.rng_nav = np.random.default_rng(seeds[2])
        self.catalogue = rendered_catalogue(sc)
        self.camera = self.cams[0].intrinsics
        self.dcm_CB = self.cams[0].dcm_CB
        self.traj = trajectory_source(sc, self.base_scene.sun.s_hat_N)
        self.dt_ns = base_tick_ns([c.period_ns for c in self.cams])
        self.t0_ns = round(sc.time.t_start_s * _NS)
        self.n_ticks = int((round(sc.time.t_end_s * _NS) - self.t0_ns) // self.dt_ns)
        if self.n_ticks < 1:
            raise ValueError(
                f"time.t_end_s must be at least one frame after t_start_s; got {sc.time}"
            )
        self.params = AGILE if sc.gnc.spacecraft == "agile" else SpacecraftParams()
        self.dyn = AttitudeDynamics(
            self.params,
            IntegratorSettings("rk", rk_max_step_s=min(0.025, self.dt_ns / _NS / 2))
            if sc.gnc.integrator == "rk"
            else IntegratorSettings("cvodes", rtol=1e-8, atol=1e-10),
        )
        horizon = max(round(c.dpu.latency_ms * 1e6) for c in self.cams if c.navigates)
        self.nav = FusedNavFilter(horizon_ns=horizon)
        self.guide = self._guide_index(self.t0_ns, None, [])
        self.guidance = PointingGuidance(self.cams[self.guide].dcm_CB)
        dt_s = self.dt_ns / _NS
        self.ctrl = (
            PDController(self.params)
            if sc.gnc.controller == "pd"
            else MPCController(self.params, dt_s=dt_s)
        )
        self.modes = PointingModeManager()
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
        self.has_star_trackers = any(c.role == "star_tracker" for c in self.cams)
        # --- navigation error models (gnc issue #21) ---
        self.cob_model: CentroidErrorModel | None = None
        self.att: AttitudeEstimator | AttitudeMekf | None = None
        if self.nav_errors == "gauss_markov":
            self.cob_model = IN_LOOP
            self.att = AttitudeMekf(GyroParams()) if self.has_star_trackers else None
        elif self.has_star_trackers:
            self.att = AttitudeEstimator()
        trackers = [c.period_ns for c in self.cams if c.role == "star_tracker"]
        self.att_tau_s = min(trackers) / _NS if trackers else 0.0
        self.nav_last: NavEstimate | None = None
        self.gyro = Gyro(GyroParams(), np.random.default_rng(seeds[5]))
        self.units: list[_Unit] = []
        for cam in self.cams:
            if self.multi:
                # seeded by name: a camera's noise does not change when another is added
                own = np.random.SeedSequence([sc.seed, zlib.crc32(cam.name.encode())]).spawn(2)
                chain_seed, pipe_seed = own[0], own[1]
            else:
                chain_seed, pipe_seed = seeds[3], seeds[4]
            suffix = "" if not self.multi else f"_{cam.name}"
            npz = self.out_dir / f"onboard_catalogue{suffix}.npz"
            log_dir = self.out_dir if not self.multi else self.out_dir / f"dpu_{cam.name}"
            model = CameraModel(intrinsics=cam.intrinsics, **dataclasses.asdict(cam.camera))
            self.units.append(
                _Unit(
                    cam=cam,
                    chain=ImageChain(
                        cam.intrinsics,
                        cam.display,
                        sc.render.backend,
                        chain_seed,
                        self.catalogue,
                        camera_model=model,
                    ),
                    model=model,
                    config=self._pipeline_config(cam, pipe_seed, npz),
                    scene=dataclasses.replace(
                        self.base_scene, camera=cam.intrinsics,
                        effects=_backend_effects(self.base_scene.effects, sc.render.backend),
                    ),
                    latency=LatencyLine(round(cam.dpu.latency_ms * 1e6)),
                    config_path=self.out_dir / f"pipeline{suffix}.json",
                    log_dir=log_dir,
                    exposure_s=cam.dpu.initial_exposure_s,
                )
            )
        self.chain = self.units[0].chain
        self.camera_model = self.units[0].model
        self.pipeline_config = self.units[0].config
        self.latency = self.units[0].latency
        self.budget = ErrorBudget(dn=sc.effects_budget_dn, px=sc.effects_budget_px)
        self.events: list[dict[str, Any]] = []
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

    def _pipeline_config(
        self, cam: ResolvedCamera, seed: np.random.SeedSequence, npz: Path
    ) -> PipelineConfig:
        sc = self.sc
        u_N, ids, mags = onboard_catalogue_arrays(
            cam.dpu.onboard,
            cam.dpu.onboard_mag_limit,
            self.base_scene.stars.epoch_jyear,
            sc.resolve,
            # the OBC's velocity at the start (a fly-by's is constant to ≪ 1″ of aberration)
            self.traj.state(self.t0_ns)[1] + np.asarray(sc.v_sun_km_s),
        )
        np.savez(npz, u_N=u_N, ids=ids, mags=mags)
        c = cam.intrinsics
        intr = {
            "width_px": c.width_px,
            "height_px": c.height_px,
            "focal_length_mm": c.focal_length_mm,
            "pixel_pitch_um": c.pixel_pitch_um,
            "f_number": c.f_number,
            "distortion": list(c.distortion),
            "adc_bits": c.adc_bits,
        }
        if c.cx_px is not None or c.cy_px is not None:
            intr["cx_px"], intr["cy_px"] = c.principal_point_px
        camera = dict(dataclasses.asdict(cam.camera))
        dpu = {
            "gain_e_per_dn": cam.camera.gain_e_per_dn,
            "psf_sigma_px": max(cam.camera.psf_sigma_px, 0.5),
            "initial_exposure_s": cam.dpu.initial_exposure_s,
            "nso_peak_fraction": cam.dpu.nso_peak_fraction,
            # the pair-angle tolerance of lost-in-space voting must cover the centroid error
            # of the camera's pixels (6″ suits 35″ NAVCAM pixels, not a 211″ star tracker's)
        }
        if cam.role == "star_tracker":
            dpu["lis_eps_rad"] = max(3e-5, _LIS_EPS_PX * c.ifov_rad)
            # A star tracker is the attitude source: it keeps trying lost-in-space every frame
            # (the back-off is for navigation cameras under a bright coma, where it is futile).
            dpu["lis_backoff_after"] = 1_000_000
        return PipelineConfig(str(npz), intr, camera, dpu, seed=int(seed.generate_state(1)[0]))

    # ------------------------------------------------------------------ helpers
    def _scene_at(
        self,
        t_ns: int,
        r: NDArray[np.float64],
        v: NDArray[np.float64],
        q_BN: Any,
        unit: _Unit | None = None,
    ) -> Scene:
        u = self.units[0] if unit is None else unit
        dcm_CN = u.cam.dcm_CB @ Rotation.from_quat(q_BN).as_matrix()
        v_obs = v + np.asarray(self.sc.v_sun_km_s)
        pose = CameraPose(
            r_CN_N_km=tuple(float(c) for c in r),
            q_CN=tuple(float(c) for c in Rotation.from_matrix(dcm_CN).as_quat(canonical=True)),
            v_CN_N_km_s=tuple(float(c) for c in v_obs),
        )
        scene = dataclasses.replace(u.scene, pose=pose)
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

    @staticmethod
    def _pixel_of(cam: CameraIntrinsics, u_C: NDArray[np.float64]) -> tuple[float, float]:
        if u_C[2] <= 1e-9:
            return math.nan, math.nan
        K = cam.K
        return float(K[0, 0] * u_C[0] / u_C[2] + K[0, 2]), float(
            K[1, 1] * u_C[1] / u_C[2] + K[1, 2]
        )

    @staticmethod
    def _angles_of(cam: CameraIntrinsics, x: float, y: float) -> tuple[float, float]:
        K = cam.K
        return math.atan((x - K[0, 2]) / K[0, 0]), math.atan((y - K[1, 2]) / K[1, 1])

    def _pixel(self, u_C: NDArray[np.float64]) -> tuple[float, float]:
        return self._pixel_of(self.camera, u_C)

    def _angles(self, x: float, y: float) -> tuple[float, float]:
        return self._angles_of(self.camera, x, y)

    def _q_est_BN(self, q_BN: Any) -> NDArray[np.float64]:
        sigma = self.sc.gnc.attitude_knowledge_sigma_rad
        noise = Rotation.from_rotvec(sigma * self.rng_attitude.normal(size=3))
        return (noise * Rotation.from_quat(q_BN)).as_quat()

    def _guide_index(self, t_ns: int, current: int | None, units: list[_Unit]) -> int:
        """The first healthy navigation camera, NAVCAMs before wide-angle ones."""
        order = [i for i, c in enumerate(self.cams) if c.role == "navcam"] + [
            i for i, c in enumerate(self.cams) if c.role == "wide"
        ]
        for i in order:
            if not units or units[i].down(t_ns) is None:
                return i
        return order[0] if current is None else current

    def _event(self, t_ns: int, event: str, camera: str, **detail: Any) -> None:
        rec = {"t_s": t_ns / _NS, "event": event, "camera": camera, **detail}
        self.events.append(rec)
        with open(self.out_dir / "events.jsonl", "a") as fh:
            fh.write(json.dumps(rec) + "\n")

    # ------------------------------------------------------------------ run
    def run(self) -> RunSummary:
        if not self._configured:
            self.configure()
        sc = self.sc
        out = self.out_dir
        _write_status(out, "running", 0)
        (out / "events.jsonl").write_text("")
        t_wall0 = time.perf_counter()
        writer = RowWriter(out / "telemetry.csv")
        timing = RowWriter(out / "timing.csv")
        frames = 0
        error: str | None = None
        deadline_misses = 0
        gl = None
        if self.multi:
            (out / "cameras").mkdir(exist_ok=True)
        try:
            mode = "free" if sc.mode == "sil-free" else "lockstep"
            if sc.render.backend == "gl" and len(self.units) > 1:
                from renderer.gl.frame import GLRenderer

                gl = GLRenderer()
                for u in self.units:
                    u.chain.use_renderer(gl)
            for u in self.units:
                if mode == "free" and u.cam.dpu.link == "inprocess":
                    raise ValueError(
                        "mode sil-free needs a DPU on a link (dpu.link: serial or can)"
                    )
                u.log_dir.mkdir(exist_ok=True)
                u.writer = RowWriter(out / "cameras" / f"{u.name}.csv") if self.multi else None
                u.dpu = open_dpu_session(
                    u.cam.dpu.link,
                    u.config,
                    u.config_path,
                    (u.cam.intrinsics.height_px, u.cam.intrinsics.width_px),
                    u.cam.dpu.response_timeout_s,
                    mode=mode,
                    rate_hz=u.cam.rate_hz,
                    log_dir=u.log_dir,
                )
            frames, deadline_misses = self._ticks(writer, timing, t_wall0)
        except (DpuLostError, OSError, ValueError, RuntimeError) as err:
            error = f"{type(err).__name__}: {err}"
        finally:
            writer.close()
            timing.close()
            packets_lost, stale = 0, 0
            for u in self.units:
                if u.writer is not None:
                    u.writer.close()
                if u.dpu is not None:
                    packets_lost += _packets_lost(u.dpu)
                    stale += u.dpu.stale_responses
                    u.dpu.close()
                u.chain.close()
            if gl is not None:
                gl.release()
        complete = error is None and frames == self.n_ticks
        wall = time.perf_counter() - t_wall0
        self._write_cameras_summary()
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
        return RunSummary(
            out,
            frames,
            complete,
            error,
            wall,
            packets_lost,
            stale,
            deadline_misses,
            tuple(self.events),
        )

    def _write_cameras_summary(self) -> None:
        counts = self.nav.counts
        data = {
            "tick_s": self.dt_ns / _NS,
            "guide_camera": self.cams[self.guide].name,
            "cameras": [
                {
                    "name": u.name,
                    "role": u.cam.role,
                    "rate_hz": u.cam.rate_hz,
                    "fov_deg": math.degrees(u.cam.intrinsics.fov_x_rad),
                    "size_px": u.cam.intrinsics.width_px,
                    "dcm_CB": u.cam.dcm_CB.tolist(),
                    "link": u.cam.dpu.link,
                    "latency_ms": u.cam.dpu.latency_ms,
                    "frames": u.frame,
                    "frames_shown": u.frames_shown,
                    "no_report": u.no_report,
                    "accepted": counts[u.name].accepted if u.name in counts else 0,
                    "rejected": counts[u.name].rejected if u.name in counts else 0,
                    "stale": counts[u.name].stale if u.name in counts else 0,
                    "attitude_updates": 0
                    if self.att is None
                    else self.att.n_updates.get(u.name, 0),
                    "attitude_rejected": 0
                    if self.att is None
                    else self.att.n_rejected.get(u.name, 0),
                }
                for u in self.units
            ],
        }
        (self.out_dir / "cameras.json").write_text(json.dumps(data, indent=2))

    def _expose(
        self,
        u: _Unit,
        k: int,
        t_ns: int,
        r: NDArray[np.float64],
        v: NDArray[np.float64],
        state: Any,
        effects_log: Any,
    ) -> _Shot:
        """One frame of one camera: failure state, render, display, DPU, measurement."""
        sc = self.sc
        cam = u.cam
        fid = u.frame
        u.frame += 1
        down = u.down(t_ns)
        if down and not u.was_down:
            why = "dust_hit" if (u.hit_ns is not None and t_ns >= u.hit_ns) else "scripted"
            self._event(t_ns, "failed", u.name, what=down, cause=why, frame_id=fid)
        elif not down and u.was_down:
            self._event(t_ns, "recovered", u.name, frame_id=fid)
            u.await_reacquisition = True
            if isinstance(u.dpu, InProcessDpu):
                u.dpu.pipeline.reset()  # back from a power cycle: lost-in-space again
        u.was_down = down is not None
        dcm_BN = Rotation.from_quat(state.q_BN).as_matrix()
        dcm_CN = cam.dcm_CB @ dcm_BN
        u_C_true = dcm_CN @ (-r / np.linalg.norm(r))
        x_true, y_true = self._pixel_of(cam.intrinsics, u_C_true)
        w, h = cam.intrinsics.width_px, cam.intrinsics.height_px
        in_fov = bool(
            np.isfinite(x_true) and -0.5 <= x_true <= w - 0.5 and -0.5 <= y_true <= h - 0.5
        )
        nan = math.nan
        cob = (nan, nan, nan, nan)
        shot = _Shot({}, None, None, cob, x_true, y_true)
        los_err = nan
        att_err = nan
        bright = (nan, nan)
        if down != "camera":
            scene = self._scene_at(t_ns, r, v, state.q_BN, u)
            omega_C = cam.dcm_CB @ np.asarray(state.omega_BN_B)
            plan = plan_effects(
                scene,
                u.model,
                u.exposure_s,
                self.budget,
                omega_CN_C_rad_s=tuple(float(c) for c in omega_C),
                display=u.chain.display,
                frame_interval_s=cam.period_ns / _NS,
                dust=None if self.dust is None else self.dust.params,
                spacecraft=self.params,
            )
            scene = plan.apply(scene)
            out = u.chain.frame(
                scene,
                omega_C,
                u.exposure_s,
                smear=plan.is_on("smear"),
                quantise=plan.is_on("display_quantisation"),
                coma_tolerance=plan.coma_tolerance_radiance,
            )
            u.frames_shown += 1
            shot.out, shot.render_ms, shot.display_ms = out, out.render_ms, out.display_ms
            rec = {"frame_id": fid, "camera": u.name, "tick": k, **plan.to_record()}
            effects_log.write(json.dumps(rec) + "\n")
            effects_log.flush()
            by, bx = np.unravel_index(int(np.argmax(out.radiance)), out.radiance.shape)
            bright = (float(bx), float(by))
            truth = {"x_true_px": x_true, "y_true_px": y_true, "q_BN": state.q_BN}
            t_d0 = time.perf_counter()
            assert u.dpu is not None
            tm: Telemetry | None
            if sc.mode == "sil-free":
                assert isinstance(u.dpu, LinkedDpu)
                u.dpu.show(fid, out.shown, t_ns)
                u.pending.truth[fid] = truth
                arrived = u.dpu.poll(0.0)
                tm = arrived[-1] if arrived else None
                for a in arrived:
                    u.pending.exposed[a.frame_id] = u.pending.exposed.get(a.frame_id, 0) + 1
            else:
                tm = u.dpu.exchange(fid, out.shown, t_ns)
            shot.dpu_ms = 1e3 * (time.perf_counter() - t_d0)
            if down == "link":
                tm = None  # processed, but the telemetry never reaches the harness
            seen = (
                truth
                if (tm is None or sc.mode != "sil-free")
                else u.pending.truth.get(tm.frame_id, truth)
            )
            shot.tm = tm
            if tm is None:
                u.no_report += 1
            else:
                u.exposure_s = tm.exposure_time_us * 1e-6
                t_meas = (
                    tm.t_mid_ns
                    if sc.mode != "sil-free"
                    else (self.t0_ns + tm.frame_id * cam.period_ns)
                )
                if tm.q_valid:
                    dcm_CN_true = cam.dcm_CB @ Rotation.from_quat(seen["q_BN"]).as_matrix()
                    dq = Rotation.from_matrix(dcm_CN_true) * Rotation.from_quat(tm.q_CN).inv()
                    att_err = float(dq.magnitude())
                if cam.role == "star_tracker":
                    if tm.q_valid:
                        dcm_BN_m = cam.dcm_CB.T @ Rotation.from_quat(tm.q_CN).as_matrix()
                        sigma = star_tracker_sigma_rad(
                            cam.dpu.star_centroid_sigma_px,
                            cam.intrinsics.width_px,
                            cam.intrinsics.fov_x_rad,
                            len(tm.stars),
                        )
                        u.latency.push(
                            t_meas,
                            AttitudeMeasurement(
                                t_meas,
                                tuple(float(c) for c in Rotation.from_matrix(dcm_BN_m).as_quat()),
                                sigma,
                                u.name,
                                cov_B=self._quest_cov_B(cam, tm),
                            ),
                        )
                elif tm.nsos:
                    nso = tm.nsos[0]
                    if tm.q_valid and self.att is None:
                        q_CN_meas = np.asarray(tm.q_CN)
                    else:
                        # with star trackers the LOS is referred to their fused attitude: a
                        # navigation camera's own star solution in the coma is the weaker one
                        q_BN_est = self._attitude_at(t_meas, seen["q_BN"])
                        dcm_est = cam.dcm_CB @ Rotation.from_quat(q_BN_est).as_matrix()
                        q_CN_meas = Rotation.from_matrix(dcm_est).as_quat()
                    meas = los_measurement_from_centroid(
                        t_meas,
                        nso.x_px,
                        nso.y_px,
                        cam.intrinsics.K,
                        q_CN_meas,
                        cam.dpu.centroid_sigma_px,
                    )
                    meas = dataclasses.replace(
                        meas,
                        source=u.name,
                        # the star trackers' attitude error is shared by every camera
                        common_sigma_rad=0.0 if self.att is None else self.att.sigma_rad,
                        **self._los_error_fields(cam, t_meas),
                    )
                    u.latency.push(t_meas, meas)
                    cob = (nso.x_px, nso.y_px, nso.flux_dn, nso.snr)
                    u_true_N = -r / np.linalg.norm(r)
                    los_err = float(
                        math.acos(float(np.clip(np.dot(meas.u_N, u_true_N), -1.0, 1.0)))
                    )
                else:
                    u.latency.push(
                        t_meas, LosMeasurement(t_meas, (0.0, 0.0, 1.0), 1.0, False, u.name)
                    )
            seen_x, seen_y = seen["x_true_px"], seen["y_true_px"]
        else:
            u.no_report += 1
            seen_x, seen_y = x_true, y_true
        shot.cob = cob
        alpha_c, beta_c = nan, nan
        if not math.isnan(cob[0]):
            a_m, b_m = self._angles_of(cam.intrinsics, cob[0], cob[1])
            a_t, b_t = self._angles_of(cam.intrinsics, seen_x, seen_y)
            alpha_c, beta_c = a_m - a_t, b_m - b_t
        a_b, b_b = self._angles_of(cam.intrinsics, *bright)
        a_t0, b_t0 = self._angles_of(cam.intrinsics, x_true, y_true)
        tm = shot.tm
        out = shot.out
        shot.row = {
            "frame_id": fid,
            "tick": k,
            "t_s": t_ns / _NS,
            "role": cam.role,
            "failed": down or "",
            "range_km": float(np.linalg.norm(r)),
            "boresight_error_rad": math.acos(float(np.clip(u_C_true[2], -1.0, 1.0))),
            "in_fov": in_fov,
            "x_true_px": x_true,
            "y_true_px": y_true,
            **_telemetry_cells(tm, u.exposure_s, out),
            "cob_x_px": cob[0],
            "cob_y_px": cob[1],
            "cob_flux_dn": cob[2],
            "cob_snr": cob[3],
            "cob_alpha_rad": alpha_c,
            "cob_beta_rad": beta_c,
            "bright_x_px": bright[0],
            "bright_y_px": bright[1],
            "bright_alpha_rad": a_b - a_t0,
            "bright_beta_rad": b_b - b_t0,
            "los_err_rad": los_err,
            "dpu_att_err_rad": att_err,
        }
        return shot

    # --- navigation error models (gnc issue #21) ---
    def _quest_cov_B(self, cam: ResolvedCamera, tm: Telemetry) -> tuple[float, ...] | None:
        """The tracker's QUEST covariance from its locked stars, in B (None: too few)."""
        if self.nav_errors != "gauss_markov" or len(tm.stars) < 2:
            return None
        K = cam.intrinsics.K
        b = np.array([[(s.x_px - K[0, 2]) / K[0, 0], (s.y_px - K[1, 2]) / K[1, 1], 1.0]
                      for s in tm.stars])
        P_C = quest_covariance(b, cam.dpu.star_centroid_sigma_px / float(K[0, 0]))
        return tuple(float(c) for c in (cam.dcm_CB.T @ P_C @ cam.dcm_CB).ravel())

    def _los_error_fields(self, cam: ResolvedCamera, t_meas: int) -> dict[str, Any]:
        """A LOS's error model: the CoB bias (gnc.centroid_error at the estimated geometry)
        and the covariance of the attitude it is referred to, persistent for the trackers'
        update period (the MEKF's), or white (no star tracker)."""
        if self.cob_model is None or self.nav_last is None:
            return {}
        est = self.nav_last
        fields: dict[str, Any] = self.cob_model.los_fields(
            est.r_BN_N_km, est.v_BN_N_km_s, self.base_scene.sun.s_hat_N,
            self.base_scene.comet.coma.activity,
            equivalent_radius_km(self.base_scene.comet.nucleus), cam.intrinsics.ifov_rad,
        )
        if isinstance(self.att, AttitudeMekf):
            try:
                cov = self.att.cov_N_at(t_meas)
            except KeyError:
                cov = self.att.cov_N_at(None)
            fields["common_cov_N"] = tuple(float(c) for c in cov.ravel())
            fields["common_tau_s"] = self.att_tau_s
        else:
            sig = self.sc.gnc.attitude_knowledge_sigma_rad
            fields["common_cov_N"] = tuple(float(c) for c in (sig**2 * np.eye(3)).ravel())
        return fields

    def _attitude_at(self, t_ns: int, q_BN_true: Any) -> NDArray[np.float64]:
        """The body attitude a LOS without its own star solution is referred to."""
        if self.att is None:
            return self._q_est_BN(q_BN_true)
        try:
            return self.att.q_BN_at(t_ns)
        except KeyError:
            return self.att.q_BN_at(None)

    def _ticks(self, writer: RowWriter, timing: RowWriter, t_wall0: float) -> tuple[int, int]:
        sc = self.sc
        dt_ns, t0 = self.dt_ns, self.t0_ns
        dt_s = dt_ns / _NS
        units = self.units
        r0, v0 = self.traj.state(t0)
        self.guide = self._guide_index(t0, None, units)
        self.guidance.dcm_CB = self.cams[self.guide].dcm_CB
        dcm_RN, w_RN_N, _ = pointing_reference(r0, v0, self.guidance.dcm_CB)
        state = self.dyn.reset(t0, quat_from_dcm(dcm_RN), dcm_RN @ w_RN_N)
        if sc.gnc.perfect_navigation:
            P0 = np.diag([1e-12] * 6)
            self.nav_last = self.nav.reset(t0, r0, v0, P0)
        else:
            P0 = np.diag([sc.gnc.nav_sigma_r_km**2] * 3 + [sc.gnc.nav_sigma_v_km_s**2] * 3)
            x0 = np.concatenate([r0, v0]) + self.rng_nav.multivariate_normal(np.zeros(6), P0)
            self.nav_last = self.nav.reset(t0, x0[:3], x0[3:], P0)
        self.modes.reset(t0)
        status = self.modes.update(t0, True)
        if self.dust is not None:
            self.dust.reset(t0, r0, v0, state.q_BN)
        if self.att is not None:
            self.att.reset(
                t0, self._q_est_BN(state.q_BN), sc.gnc.attitude_knowledge_sigma_rad
            )
            self.gyro.reset(t0)
        err_prev = 0.0
        realtime = sc.mode in ("hil-realtime", "sil-free")
        misses = 0
        bar = _progress(self.n_ticks) if self.progress else None
        effects_log = open(self.out_dir / "effects.jsonl", "w")  # noqa: SIM115 - for the run
        awaiting: list[tuple[str, int]] = []  # (failed camera, failure time): who navigates on
        est: NavEstimate
        nan = math.nan
        u0 = units[0]
        for k in range(self.n_ticks):
            t_ns = t0 + k * dt_ns
            if realtime:
                wait = t_wall0 + k * dt_s - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
            tick_wall0 = time.perf_counter()
            r, v = self.traj.state(t_ns)
            n_events = len(self.events)
            shots: dict[str, _Shot] = {}
            for u in units:
                if (t_ns - t0) % u.cam.period_ns == 0:
                    shot = self._expose(u, k, t_ns, r, v, state, effects_log)
                    shots[u.name] = shot
                    if u.writer is not None:
                        u.writer.write(shot.row)
            for e in self.events[n_events:]:
                if e["event"] == "failed":
                    awaiting.append((e["camera"], t_ns))
            t_g0 = time.perf_counter()
            ready_los: list[LosMeasurement] = []
            ready_att: list[AttitudeMeasurement] = []
            for u in units:
                for m in u.latency.pop_ready(t_ns):
                    (ready_att if isinstance(m, AttitudeMeasurement) else ready_los).append(m)
            if self.att is not None:
                self.att.update(t_ns, ready_att)
            valid_los = [m for m in ready_los if m.valid]
            meas_valid: bool | None = None if not ready_los else bool(valid_los)
            self._note_reacquisitions(t_ns, valid_los, awaiting)
            est = self.nav.update(t_ns, ready_los)
            self.nav_last = est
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
            guide = self._guide_index(t_ns, self.guide, units)
            if guide != self.guide:
                self._event(
                    t_ns, "guide_switch", self.cams[guide].name, previous=self.cams[self.guide].name
                )
                self.guide = guide
                self.guidance.dcm_CB = self.cams[guide].dcm_CB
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
            for spec, kk in zip(sc.dust.kicks, self.kicks, strict=True):
                if spec.point_B_m is not None and t_ns < kk.t_ns <= t_ns + dt_ns:
                    self._check_aperture_hits(kk.t_ns, spec.point_B_m, spec.mass_kg)
            swarm_dL = np.zeros(3)
            if self.dust is not None:
                new, swarm = self.dust.update(t_ns + dt_ns, r1, v1, state.q_BN)
                n_impacts = len(new)
                for imp in new:
                    impulses.append(imp.as_impulse())
                    dL += np.asarray(imp.dL_B_N_m_s)
                    self._check_aperture_hits(int(imp.t_ns), imp.point_B_m, imp.mass_kg)
                if swarm is not None:
                    impulses.append(swarm)
                    swarm_dL = np.asarray(swarm.dL_B_N_m_s)
            row_state = state
            att_err = nan
            if self.att is not None:
                dq = (
                    Rotation.from_quat(self.att.q_BN_at(None))
                    * Rotation.from_quat(row_state.q_BN).inv()
                )
                att_err = float(dq.magnitude())
            state = self.dyn.update(t_ns + dt_ns, cmd, impulses=impulses)
            if self.att is not None:
                w_mean = 0.5 * (np.asarray(row_state.omega_BN_B) + np.asarray(state.omega_BN_B))
                g = self.gyro.update(t_ns + dt_ns, w_mean)
                self.att.propagate(t_ns + dt_ns, g.omega_B_rad_s)
            gnc_ms = 1e3 * (time.perf_counter() - t_g0)
            dcm_BN = Rotation.from_quat(row_state.q_BN).as_matrix()
            u_N_true = -r / np.linalg.norm(r)
            u_C_prim = u0.cam.dcm_CB @ dcm_BN @ u_N_true
            u_C_guide = self.cams[self.guide].dcm_CB @ dcm_BN @ u_N_true
            x_true, y_true = self._pixel_of(u0.cam.intrinsics, u_C_prim)
            s0 = shots.get(u0.name)
            tm = None if s0 is None else s0.tm
            out = None if s0 is None else s0.out
            p = s0.row if s0 is not None else {}
            P = est.cov
            r_est = np.asarray(est.r_BN_N_km)
            r_err = r_est - r
            los_err = math.acos(
                float(np.clip(np.dot(-r_est / np.linalg.norm(r_est), u_N_true), -1.0, 1.0))
            )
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
                "boresight_error_rad": math.acos(float(np.clip(u_C_guide[2], -1.0, 1.0))),
                "x_true_px": x_true,
                "y_true_px": y_true,
                **_telemetry_cells(tm, u0.exposure_s, out),
                "cob_x_px": p.get("cob_x_px", nan),
                "cob_y_px": p.get("cob_y_px", nan),
                "cob_flux_dn": p.get("cob_flux_dn", nan),
                "cob_snr": p.get("cob_snr", nan),
                "cob_alpha_rad": p.get("cob_alpha_rad", nan),
                "cob_beta_rad": p.get("cob_beta_rad", nan),
                "bright_x_px": p.get("bright_x_px", nan),
                "bright_y_px": p.get("bright_y_px", nan),
                "bright_alpha_rad": p.get("bright_alpha_rad", nan),
                "bright_beta_rad": p.get("bright_beta_rad", nan),
                "meas_delivered": bool(ready_los),
                "meas_valid": bool(meas_valid),
                "nav_err_km": float(np.linalg.norm(r_err)),
                "nav_err_x_km": float(r_err[0]),
                "nav_err_y_km": float(r_err[1]),
                "nav_err_z_km": float(r_err[2]),
                "nav_sigma_x_km": math.sqrt(P[0, 0]),
                "nav_sigma_y_km": math.sqrt(P[1, 1]),
                "nav_sigma_z_km": math.sqrt(P[2, 2]),
                "nav_min_eig": float(np.linalg.eigvalsh(P).min()),
                "nav_nees": float(nees(est.x, P, np.concatenate([r, v]))),
                "nav_accepted": est.n_accepted,
                "nav_rejected": est.n_rejected,
                "mode": status.mode.value,
                "tracking_error_rad": err_prev,
                "impacts": n_impacts,
                "dL_x_Nms": float(dL[0]),
                "dL_y_Nms": float(dL[1]),
                "dL_z_Nms": float(dL[2]),
                "swarm_dL_Nms": float(np.linalg.norm(swarm_dL)),
                "cam_fired": s0 is not None,
                "cam_frame_id": -1 if s0 is None else int(s0.row["frame_id"]),
                "guide_camera": self.cams[self.guide].name,
                "n_los_delivered": len(ready_los),
                "n_los_valid": len(valid_los),
                "n_cameras_up": sum(1 for u in units if u.down(t_ns) is None),
                "los_err_rad": los_err,
                "att_err_rad": att_err,
            }
            writer.write(row)
            tick_ms = 1e3 * (time.perf_counter() - tick_wall0)
            missed = realtime and (time.perf_counter() - t_wall0) > (k + 1) * dt_s
            misses += int(missed)
            timing.write(
                {
                    "frame_id": k,
                    "render_ms": sum(s.render_ms for s in shots.values()),
                    "display_ms": sum(s.display_ms for s in shots.values()),
                    "dpu_ms": sum(s.dpu_ms for s in shots.values()),
                    "gnc_ms": gnc_ms,
                    "tick_ms": tick_ms,
                    "deadline_missed": missed,
                    "camera_frames": len(shots),
                }
            )
            if s0 is not None and s0.out is not None and s0.row["frame_id"] % _ROI_EVERY == 0:
                self._save_roi(s0.row["frame_id"], s0.out.shown, s0.x_true, s0.y_true, s0.cob)
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        effects_log.close()
        if sc.mode == "sil-free":
            free = {
                u.name: {
                    "frames_shown": u.frames_shown,
                    "frames_exposed": len(u.pending.exposed),
                    "frames_dropped": u.frames_shown - len(u.pending.exposed),
                    "frames_repeated": sum(1 for c in u.pending.exposed.values() if c > 1),
                }
                for u in units
            }
            data = free[u0.name] if not self.multi else free
            (self.out_dir / "free_running.json").write_text(json.dumps(data, indent=2))
        return self.n_ticks, misses

    def _check_aperture_hits(self, t_ns: int, point_B_m: Any, mass_kg: float | None) -> None:
        for u in self.units:
            if u.hit_ns is None and aperture_hit(point_B_m, u.cam.aperture):
                u.hit_ns = int(t_ns)
                self._event(
                    int(t_ns),
                    "dust_hit",
                    u.name,
                    mass_kg=mass_kg,
                    point_B_m=[float(c) for c in point_B_m],
                )

    def _note_reacquisitions(
        self, t_ns: int, valid: list[LosMeasurement], awaiting: list[tuple[str, int]]
    ) -> None:
        """Events: navigation carried on by another camera after a failure; a recovered
        camera's first valid LOS."""
        for m in valid:
            for item in list(awaiting):
                failed, t_fail = item
                if m.source != failed and m.t_ns >= t_fail:
                    self._event(
                        t_ns,
                        "navigation_on",
                        m.source,
                        after_failure_of=failed,
                        delay_s=(t_ns - t_fail) / _NS,
                    )
                    awaiting.remove(item)
            for u in self.units:
                if u.await_reacquisition and m.source == u.name:
                    u.await_reacquisition = False
                    self._event(t_ns, "reacquired", u.name)

    def _save_roi(
        self, k: int, shown: NDArray[np.float32], x: float, y: float, cob: tuple[float, ...]
    ) -> None:
        h, w = shown.shape
        if not (math.isfinite(x) and math.isfinite(y)):
            return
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



def _telemetry_cells(tm: Telemetry | None, exposure_s: float, out: Any) -> dict[str, Any]:
    """The DPU-report and display columns shared by the loop and per-camera tables."""
    nan = math.nan
    return {
        "telemetry": tm is not None,
        "tm_frame_id": -1 if tm is None else tm.frame_id,
        "lock_state": "" if tm is None else tm.lock_state.name,
        "q_dpu_valid": bool(tm is not None and tm.q_valid),
        "n_stars": 0 if tm is None else len(tm.stars),
        "exposure_s": exposure_s,
        "display_gain": nan if out is None else out.display_gain,
        "display_clipped_fraction": nan if out is None else out.clipped_fraction,
    }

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
