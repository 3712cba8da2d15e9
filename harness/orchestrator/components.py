"""The configure phase: every component of a run built from its scenario, in one place.

:func:`validate` refuses a scenario the loop cannot run before anything is started (the run's
status never says "running" for it); the builders make the scene, the per-camera units
(image chain, camera model, DPU pipeline configuration), the sampled dust and the scripted
kicks. Nothing here opens a process or a link: that is start-up (``Orchestrator.run``).

Assumptions and limitations: with one camera its random streams are the run seed's children
3 and 4 (as before several cameras existed); with several, each camera's streams are seeded
by its name, so adding a camera leaves the others' noise unchanged.
"""

from __future__ import annotations

import dataclasses
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from dpu_interfaces.sim.camera import CameraModel
from dpu_interfaces.sim.pipeline import PipelineConfig
from gnc import AngularImpulse, DustImpactParams, SpacecraftParams, scripted_kick
from gnc.dust import grain_bins
from gnc.sensors import LatencyLine
from gnc.timebase import NS_PER_MS, NS_PER_S
from harness.display.geometry_calibration import load_geometry
from harness.orchestrator.cameras import ResolvedCamera, onboard_catalogue_arrays
from harness.orchestrator.chain import ImageChain
from harness.orchestrator.dust_swarm import DustInLoop
from harness.orchestrator.marker_probe import FrameMarkerProbe
from harness.orchestrator.schedule import ConfigurationError
from harness.orchestrator.units import CameraUnit
from harness.scenario import Scenario
from harness.sources import TrajectorySource
from renderer.coma_model import default_bins
from renderer.nucleus import equivalent_radius_km
from renderer.scene import Scene
from renderer.scene_yaml import load_scene
from renderer.stars import StarCatalogue, load_catalogue

__all__ = [
    "AGILE",
    "build_units",
    "dust_in_loop",
    "kick_impulse",
    "rendered_catalogue",
    "scene_for_scenario",
    "validate",
]

# The default wheels (0.2 N m, 15 N m s) cannot hold a body-fixed camera on the nucleus at
# 70 km/s and 1000 km (that needs ≈ 1.4 N m and 31 N m s, gnc.control.tracking_authority_
# required); the agile preset is a CMG-class actuator that can.
AGILE = SpacecraftParams(wheel_torque_limit_N_m=2.0, wheel_momentum_limit_N_m_s=40.0)
_LIS_EPS_PX = 0.2  # [px] lost-in-space pair-angle tolerance in a camera's pixels
_LIS_EPS_MIN_RAD = 3e-5  # [rad] ≈ 6″: the floor that suits 35″ NAVCAM pixels
_NEVER_BACK_OFF = 1_000_000  # [frames] a star tracker keeps trying lost-in-space


def validate(sc: Scenario, cams: tuple[ResolvedCamera, ...]) -> None:
    """Refuse what the loop cannot run, naming the key (before the run's status is set)."""
    if sc.mode == "sil-free":
        for cam in cams:
            if cam.dpu.link == "inprocess":
                raise ConfigurationError(
                    f"mode sil-free needs a DPU on a link: camera {cam.name!r} has "
                    "dpu.link: inprocess (expected serial or can)"
                )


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


def kick_impulse(k: Any, params: SpacecraftParams) -> AngularImpulse:
    """A scripted kick of the scenario (an angular impulse, or a rate change) as an impulse."""
    t_ns = round(k.t_s * NS_PER_S)
    if k.dL_Nms is not None:
        return AngularImpulse(t_ns, tuple(float(c) for c in k.dL_Nms))
    return scripted_kick(
        t_ns, np.radians(np.asarray(k.delta_omega_deg_s, dtype=np.float64)), params
    )


def dust_in_loop(sc: Scenario, scene: Scene, rng: np.random.Generator) -> DustInLoop | None:
    """The sampled dust impacts of the scenario's coma (None: off, or no coma)."""
    coma = scene.comet.coma
    if not (sc.dust.sampled and coma.bins and coma.activity > 0):
        return None
    return DustInLoop(
        DustImpactParams(
            grain_bins(coma),
            beta=sc.dust.beta,
            R_nucleus_km=equivalent_radius_km(scene.comet.nucleus),
            R_max_km=coma.R_max_km,
        ),
        scene.sun.s_hat_N,
        rng,
    )


def _pipeline_config(
    sc: Scenario,
    cam: ResolvedCamera,
    seed: np.random.SeedSequence,
    npz: Path,
    epoch_jyear: float,
    v_obc_N_km_s: np.ndarray,
    marker: dict[str, Any] | None = None,
) -> PipelineConfig:
    """The DPU's configuration: onboard catalogue (written to ``npz``), intrinsics, camera,
    the frame marker's window (``marker``: harness.orchestrator.marker_probe)."""
    u_N, ids, mags = onboard_catalogue_arrays(
        cam.dpu.onboard, cam.dpu.onboard_mag_limit, epoch_jyear, sc.resolve, v_obc_N_km_s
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
        dpu["lis_eps_rad"] = max(_LIS_EPS_MIN_RAD, _LIS_EPS_PX * c.ifov_rad)
        # A star tracker is the attitude source: it keeps trying lost-in-space every frame
        # (the back-off is for navigation cameras under a bright coma, where it is futile).
        dpu["lis_backoff_after"] = _NEVER_BACK_OFF
    return PipelineConfig(
        str(npz), intr, camera, dpu, seed=int(seed.generate_state(1)[0]), marker=marker or {}
    )


def _marker_probe(cam: ResolvedCamera, out_dir: Path, multi: bool) -> FrameMarkerProbe | None:
    """The camera's frame-marker probe if its display stamps one (``display.frame_marker``)."""
    if not cam.display.frame_marker:
        return None
    c = cam.intrinsics
    table = out_dir / (f"marker_{cam.name}.csv" if multi else "marker.csv")
    return FrameMarkerProbe(c.height_px, c.width_px, 2**cam.display.bit_depth - 1, table,
                            linked=cam.dpu.link != "inprocess")


def build_units(
    sc: Scenario,
    cams: tuple[ResolvedCamera, ...],
    base_scene: Scene,
    catalogue: StarCatalogue | None,
    seeds: list[np.random.SeedSequence],
    traj: TrajectorySource,
    t0_ns: int,
    out_dir: Path,
) -> list[CameraUnit]:
    """One unit per camera: image chain, camera model, DPU configuration, latency line."""
    multi = bool(sc.cameras)
    # the OBC's velocity at the start (a fly-by's is constant to ≪ 1″ of aberration)
    v_obc = traj.state(t0_ns)[1] + np.asarray(sc.v_sun_km_s)
    units: list[CameraUnit] = []
    for cam in cams:
        if multi:
            # seeded by name: a camera's noise does not change when another is added
            own = np.random.SeedSequence([sc.seed, zlib.crc32(cam.name.encode())]).spawn(2)
            chain_seed, pipe_seed = own[0], own[1]
        else:
            chain_seed, pipe_seed = seeds[3], seeds[4]
        suffix = "" if not multi else f"_{cam.name}"
        npz = out_dir / f"onboard_catalogue{suffix}.npz"
        model = CameraModel(intrinsics=cam.intrinsics, **dataclasses.asdict(cam.camera))
        geo = cam.display.geometry_calibration
        marker = _marker_probe(cam, out_dir, multi)
        chain = ImageChain(
            cam.intrinsics, cam.display, sc.render.backend, chain_seed, catalogue,
            camera_model=model, geometry=None if geo is None else load_geometry(sc.resolve(geo)),
            marker=marker,
        )
        # (the GL renderer honours coma_per_pixel too: renderer.gl.coma_reduced)
        scene = dataclasses.replace(base_scene, camera=cam.intrinsics)
        units.append(
            CameraUnit(
                cam=cam,
                chain=chain,
                model=model,
                config=_pipeline_config(
                    sc, cam, pipe_seed, npz, base_scene.stars.epoch_jyear, v_obc,
                    {} if marker is None else marker.pipeline_marker(),
                ),
                scene=scene,
                latency=LatencyLine(round(cam.dpu.latency_ms * NS_PER_MS)),
                config_path=out_dir / f"pipeline{suffix}.json",
                log_dir=out_dir if not multi else out_dir / f"dpu_{cam.name}",
                exposure_s=cam.dpu.initial_exposure_s,
            )
        )
    return units
