"""Scenario files: one closed-loop run, validated, with errors naming file, line and key.

A scenario names a scene file (comet, Sun, stars, camera intrinsics, effects — the pose is
replaced every frame by the truth), the relative trajectory, the time span and camera
rate, the loop mode, the renderer, display, camera, DPU link, GNC settings, dust impacts
and the seed. Paths inside a scenario are relative to the scenario file. Scenario-level
``comet`` keys override the scene's comet, so campaigns can sweep ``comet.activity`` or
``comet.jets.strength`` without a scene per case.

Several cameras: ``cameras:`` lists them (:class:`CameraSpec`), each with a name, a role
(``navcam`` and ``wide`` measure the nucleus line of sight, ``star_tracker`` the attitude),
optics (the scene camera, its field of view changed, or full intrinsics), a mounting
(``dcm_CB`` or a boresight in B and a roll), a rate, a display, a DPU with its link,
latency, noise and onboard catalogue, an aperture on the shield (a dust grain that hits it
disables the camera) and scripted failures. Without ``cameras:`` the scenario is the single
NAVCAM of the top-level ``time.camera_rate_hz``, ``display``, ``camera`` and ``dpu`` keys;
a camera that leaves one of these out inherits the top-level one.

Star catalogues: ``stars:`` selects the rendered catalogue (Hipparcos by default, Gaia DR3,
or a user CSV) and its magnitude limit; each DPU's ``dpu.onboard`` selects its own, which
may differ (another catalogue, a stale epoch, a frame rotation) as on a spacecraft.

Assumptions and limitations: the trajectory is relative to the nucleus (its heliocentric
motion enters only through ``sun`` and the aberration velocity ``v_sun_km_s``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, ConfigDict, Field, field_validator, model_validator
from pydantic.dataclasses import dataclass

from harness.campaigns.overrides import OverrideError, apply_overrides
from renderer.config_yaml import ConfigError, LineMap, load_yaml_with_lines, validate_with_lines
from renderer.scene import (
    CameraIntrinsics,
    Count,
    JetSource,
    Nucleus,
    Real,
    check_image_side,
)

__all__ = [
    "Aperture",
    "AttitudeSettings",
    "CameraFailure",
    "CameraSettings",
    "CameraSpec",
    "CatalogueSettings",
    "CollimatorSettings",
    "CometOverrides",
    "DisplaySettings",
    "DpuSettings",
    "DustSettings",
    "GncSettings",
    "JetOverrides",
    "Kick",
    "OnboardCatalogue",
    "RenderSettings",
    "Scenario",
    "TimeSettings",
    "TrajectorySettings",
    "load_scenario",
    "scenario_from_dict",
]

# Numbers are finite and booleans are not numbers (renderer.scene.Real): a NaN or an .inf
# would otherwise fail seconds into the run without a file, line or key.
_CONFIG = ConfigDict(extra="forbid", allow_inf_nan=False)
Vec3 = tuple[Real, Real, Real]


def _utc(v: str | None) -> str | None:
    """A UTC epoch the readers accept (calendar or day-of-year ISO-8601), checked at load."""
    if v is not None:
        from harness.ccsds_kvn import utc_to_tt

        utc_to_tt(v)
    return v


UtcEpoch = Annotated[str | None, AfterValidator(_utc)]


@dataclass(frozen=True, slots=True, config=_CONFIG)
class TrajectorySettings:
    """The truth trajectory, by source name (:mod:`harness.sources.trajectory`).

    ``flyby`` generates a straight-line fly-by; ``csv`` and ``oem`` (CCSDS OEM, KVN or
    NDM/XML) read ``file``; ``spk`` samples the SPICE kernel ``file`` for ``target`` wrt
    ``observer`` (NAIF names or ids) every ``step_s`` and interpolates (cubic Hermite),
    with UTC → ET through SPICE when ``lsk`` (a leap-seconds kernel) is given.
    ``epoch_utc``: the UTC of loop time 0 (needed by ``spk``; an OEM defaults to its first
    epoch). Paths are relative to the scenario file.
    """

    kind: Literal["flyby", "csv", "oem", "spk"] = "flyby"
    v_rel_km_s: Real = Field(default=70.0, gt=0)
    miss_km: Real = Field(default=1000.0, gt=0)
    t_ca_s: Real = 0.0
    v_hat_N: Vec3 = (1.0, 0.0, 0.0)  # direction of the relative velocity
    b_hat_N: Vec3 = (0.0, 1.0, 0.0)  # direction nucleus → closest-approach point
    file: str | None = None
    epoch_utc: UtcEpoch = None
    lsk: str | None = None  # SPK: leap-seconds kernel (SPICE's own UTC → ET)
    target: Count | str | None = None  # SPK: the spacecraft (NAIF id or name)
    observer: Count | str | None = None  # SPK: the comet (NAIF id or name)
    frame: str = "J2000"  # SPK: SPICE frame with the N frame's (EME2000) axes
    step_s: Real = Field(default=1.0, gt=0)  # SPK: sampling step [s]

    @model_validator(mode="after")
    def _needs(self) -> TrajectorySettings:
        if self.kind != "flyby" and self.file is None:
            raise ValueError(f"trajectory kind {self.kind!r} needs a file")
        if self.kind == "spk":
            missing = [k for k in ("epoch_utc", "target", "observer") if getattr(self, k) is None]
            if missing:
                raise ValueError(f"trajectory kind 'spk' needs {', '.join(missing)}")
        for name in ("v_hat_N", "b_hat_N"):
            if math.hypot(*getattr(self, name)) == 0.0:
                raise ValueError(f"{name} must be a non-zero direction, got (0, 0, 0)")
        return self


@dataclass(frozen=True, slots=True, config=_CONFIG)
class AttitudeSettings:
    """Where the truth attitude comes from (:mod:`harness.sources.attitude`):
    ``closed-loop`` (the dynamics driven by the controller and the dust) or ``aem`` (a
    CCSDS AEM ``file`` replayed: the spacecraft flies the file's attitude whatever the
    controller commands; dust impulses are not applied). ``epoch_utc``: the UTC of loop
    time 0 (default: the AEM's first epoch)."""

    kind: Literal["closed-loop", "aem"] = "closed-loop"
    file: str | None = None
    epoch_utc: UtcEpoch = None

    @model_validator(mode="after")
    def _needs(self) -> AttitudeSettings:
        if self.kind == "aem" and self.file is None:
            raise ValueError("attitude kind 'aem' needs a file")
        return self


@dataclass(frozen=True, slots=True, config=_CONFIG)
class TimeSettings:
    t_start_s: Real = -142.5
    t_end_s: Real = 14.3
    camera_rate_hz: Real = Field(default=10.0, gt=0, le=1000)

    @model_validator(mode="after")
    def _order(self) -> TimeSettings:
        if not self.t_end_s > self.t_start_s:
            raise ValueError(
                f"t_end_s must be after t_start_s; got {self.t_start_s} … {self.t_end_s} s"
            )
        return self


@dataclass(frozen=True, slots=True, config=_CONFIG)
class RenderSettings:
    backend: Literal["gl", "reference"] = "gl"
    size_px: Count | None = Field(default=512, gt=7)  # N×N at the scene camera's FOV; None: native

    @field_validator("size_px")
    @classmethod
    def _bounded(cls, n: int | None) -> int | None:
        return check_image_side("size_px", n)


@dataclass(frozen=True, slots=True, config=_CONFIG)
class CollimatorSettings:
    """SIL: the stimulator's injected geometry (harness.display.geometry); identity default.
    ``distortion`` is OpenCV's (k1, k2, p1, p2, k3); ``rotation_arcsec`` a rotation vector
    of the display/collimator frame from the camera frame; ``offset_px`` and ``scale`` the
    panel's decentre and magnification."""

    distortion: tuple[Real, Real, Real, Real, Real] = (0.0, 0.0, 0.0, 0.0, 0.0)
    rotation_arcsec: tuple[
        Annotated[Real, Field(ge=-3600, le=3600)],
        Annotated[Real, Field(ge=-3600, le=3600)],
        Annotated[Real, Field(ge=-3600, le=3600)],
    ] = (0.0, 0.0, 0.0)
    offset_px: tuple[
        Annotated[Real, Field(ge=-100, le=100)], Annotated[Real, Field(ge=-100, le=100)]
    ] = (0.0, 0.0)
    scale: Real = Field(default=1.0, gt=0.5, lt=2.0)


@dataclass(frozen=True, slots=True, config=_CONFIG)
class DisplaySettings:
    """The stimulator's OLED (harness.display.DisplayModel) and how frames are scaled onto it.

    ``auto_gain``: each frame is scaled so its peak sits at ``headroom`` of the panel's
    maximum (the bench's brightness control); the camera sees the displayed light divided by
    the same gain, so the scene's radiometry is kept up to the display's quantisation.
    ``frame_marker``: the frame id coded in a corner patch of every displayed frame and read
    back from the camera's image (harness.display.frame_marker; the DPU ignores the patch):
    display-to-exposure latency in ``marker.csv``. ``sink``: ``window`` also shows every
    frame full-screen on X monitor 0 (the HDMI path, harness.display.window_sink) and the
    camera sees the screen's read-back.
    """

    bit_depth: Literal[8, 10, 12] = 10
    dither: Literal["none", "temporal", "spatial"] = "temporal"
    gamma: Real = Field(default=2.2, gt=0)
    max_radiance: Real = Field(default=1.0, gt=0)
    black_radiance: Real = Field(default=1e-7, ge=0)
    auto_gain: bool = True
    headroom: Real = Field(default=0.9, gt=0, le=1)
    collimator: CollimatorSettings = CollimatorSettings()  # SIL: injected geometric errors
    geometry_calibration: str | None = None  # calibrate-display file: pre-warp every frame
    frame_marker: bool = False
    sink: Literal["virtual", "window"] = "virtual"


@dataclass(frozen=True, slots=True, config=_CONFIG)
class CameraSettings:
    """Overrides of dpu_interfaces.sim.camera.CameraModel's scalar fields."""

    read_noise_e: Real = Field(default=10.0, ge=0)
    dark_current_e_s: Real = Field(default=5.0, ge=0)
    full_well_e: Real = Field(default=1.0e5, gt=0)
    gain_e_per_dn: Real = Field(default=25.0, gt=0)
    psf_sigma_px: Real = Field(default=0.8, ge=0)
    hot_pixel_fraction: Real = Field(default=1e-4, ge=0, le=1)
    qe: Real = Field(default=0.6, gt=0, le=1)
    transmission: Real = Field(default=0.8, gt=0, le=1)
    band_nm: Real = Field(default=100.0, gt=0)


@dataclass(frozen=True, slots=True, config=_CONFIG)
class CatalogueSettings:
    """A star catalogue: ``hipparcos``, ``gaia`` (Gaia DR3, G ≤ 10) or ``csv`` (``path``,
    columns id, ra_deg, dec_deg, mag [, pm_ra_cosdec_mas_yr, pm_dec_mas_yr], at
    ``epoch_jyear``), cut at ``mag_limit`` (None: the scene's star field limit). No
    ``catalogue``: the scene's own (Hipparcos unless its star field names another)."""

    catalogue: Literal["hipparcos", "gaia", "csv"] | None = None
    path: str | None = None  # relative to the scenario file
    epoch_jyear: Real = 2000.0  # epoch of a CSV catalogue's positions
    mag_limit: Real | None = None

    @model_validator(mode="after")
    def _path(self) -> CatalogueSettings:
        if self.catalogue == "csv" and self.path is None:
            raise ValueError("catalogue 'csv' needs a path")
        return self


@dataclass(frozen=True, slots=True, config=_CONFIG)
class OnboardCatalogue:
    """The DPU's onboard catalogue, which may differ from the rendered one (a campaign
    parameter): another catalogue or magnitude limit (None: ``dpu.onboard_mag_limit``),
    positions propagated to ``propagate_to_jyear`` instead of the scene epoch (a stale
    upload), or rotated by ``rotation_arcsec`` (a rotation vector: a frame error).
    ``aberration``: the DPU corrects stellar aberration with the velocity the on-board
    computer gives it, as a real star tracker does (False leaves up to v/c = 48″ at 70 km/s
    in its attitude)."""

    catalogue: Literal["hipparcos", "gaia", "csv"] = "hipparcos"
    path: str | None = None
    epoch_jyear: Real = 2000.0
    mag_limit: Real | None = None
    propagate_to_jyear: Real | None = None
    rotation_arcsec: Vec3 = (0.0, 0.0, 0.0)
    aberration: bool = True


@dataclass(frozen=True, slots=True, config=_CONFIG)
class DpuSettings:
    """The DPU and its link: ``inprocess`` (no link: fastest), ``serial`` (a pty pair to a
    ``comet-hil sim-dpu`` process) or ``can`` (python-can's serial interface over a pty)."""

    link: Literal["inprocess", "serial", "can"] = "serial"
    onboard_mag_limit: Real = 7.5
    onboard: OnboardCatalogue = OnboardCatalogue()
    latency_ms: Real = Field(default=50.0, ge=0)
    centroid_sigma_px: Real = Field(default=2.0, gt=0)  # CoB bias included
    # -- links (#16): DPU start-up and link time-outs. None = derived from the frame rate
    # (dpu_session.default_response_timeout_s / default_watchdog_timeout_s).
    response_timeout_s: Real | None = Field(default=None, gt=0)  # per frame: late, not lost
    watchdog_timeout_s: Real | None = Field(default=None, gt=0)  # silence: the DPU is lost
    startup_timeout_s: Real = Field(default=120.0, gt=0)  # until every DPU reports ready
    # -- end links (#16)
    # -- codec (#20): the wire format by registry name (built in: ccsds, pus; a lab's own by
    # entry point, group comet_hil.codecs), checked here so a bad name fails at load.
    codec: str = "ccsds"

    @field_validator("codec")
    @classmethod
    def _codec(cls, v: str) -> str:
        from dpu_interfaces.codecs import codec_names

        names = codec_names()
        if v not in names:
            raise ValueError(f"dpu.codec {v!r} is not a registered codec; expected one of "
                             f"{', '.join(names)}")
        return v
    # -- end codec (#20)
    initial_exposure_s: Real = Field(default=0.01, gt=0)
    nso_peak_fraction: Real = Field(default=0.25, ge=0, lt=1)  # CoB threshold vs the peak
    star_centroid_sigma_px: Real = Field(default=0.1, gt=0)  # weights star-tracker solutions


@dataclass(frozen=True, slots=True, config=_CONFIG)
class GncSettings:
    controller: Literal["pd", "mpc"] = "pd"
    spacecraft: Literal["default", "agile"] = "agile"
    perfect_navigation: bool = False
    nav_sigma_r_km: Real = Field(default=20.0, gt=0)
    nav_sigma_v_km_s: Real = Field(default=0.005, gt=0)
    integrator: Literal["rk", "cvodes"] = "rk"
    attitude_knowledge_sigma_rad: Real = Field(default=2e-5, ge=0)


@dataclass(frozen=True, slots=True, config=_CONFIG)
class Kick:
    """A scripted dust kick at ``t_s``: a step in body rate ``delta_omega_deg_s`` or an
    angular impulse ``dL_Nms`` (body frame), exactly one of them. ``point_B_m``: where the
    grain struck (body frame, m); a camera whose aperture disc holds it is lost."""

    t_s: Real
    delta_omega_deg_s: Vec3 | None = None
    dL_Nms: Vec3 | None = None
    point_B_m: Vec3 | None = None
    mass_kg: Real | None = None

    @model_validator(mode="after")
    def _one_of(self) -> Kick:
        if (self.delta_omega_deg_s is None) == (self.dL_Nms is None):
            raise ValueError("a kick needs exactly one of delta_omega_deg_s and dL_Nms")
        return self


@dataclass(frozen=True, slots=True, config=_CONFIG)
class DustSettings:
    sampled: bool = True
    beta: Real = Field(default=1.0, ge=1)  # momentum enhancement
    kicks: tuple[Kick, ...] = ()


@dataclass(frozen=True, slots=True, config=_CONFIG)
class JetOverrides:
    strength: Real | None = Field(default=None, ge=0)
    sources: tuple[JetSource, ...] | None = None


@dataclass(frozen=True, slots=True, config=_CONFIG)
class CometOverrides:
    """Scenario-level changes to the scene's comet."""

    activity: Real | None = Field(default=None, ge=0)
    afrho_cm: Real | None = Field(default=None, ge=0)
    jets: JetOverrides = JetOverrides()
    nucleus: Nucleus | None = None
    rotation_period_h: Real | None = Field(default=None, gt=0)
    spin_axis_N: Vec3 = (0.0, 0.0, 1.0)


@dataclass(frozen=True, slots=True, config=_CONFIG)
class Aperture:
    """Where a camera's entrance aperture sits on the dust shield: a disc of ``radius_m``
    around ``centre_B_m`` (body frame, from the centre of mass, on the shield geometry)."""

    centre_B_m: Vec3
    radius_m: Real = Field(gt=0)


@dataclass(frozen=True, slots=True, config=_CONFIG)
class CameraFailure:
    """A scripted failure from ``t_s`` (until ``until_s``, or for good): ``camera`` (no
    exposure, the DPU re-acquires from scratch when it returns) or ``link`` (the frame is
    shown and processed, its telemetry lost)."""

    t_s: Real
    what: Literal["camera", "link"] = "camera"
    until_s: Real | None = None

    @model_validator(mode="after")
    def _order(self) -> CameraFailure:
        if self.until_s is not None and self.until_s <= self.t_s:
            raise ValueError(f"until_s must be after t_s; got {self.t_s} … {self.until_s}")
        return self


@dataclass(frozen=True, slots=True, config=_CONFIG)
class CameraSpec:
    """One camera on the spacecraft, in its own stimulator with its own display and DPU.

    Optics: ``intrinsics`` (full), else the scene camera with its field of view set to
    ``fov_deg`` (focal length changed), rendered at ``size_px`` (None: ``render.size_px``).
    Mounting: ``dcm_CB`` (rows: the C axes in B), else ``boresight_B`` and ``roll_deg``
    (C's x axis is B's x axis, or its y axis when the boresight is near x, made
    perpendicular to the boresight and turned by the roll about it; +z_B with roll 0 is the
    identity). ``rate_hz``, ``display``, ``camera`` and ``dpu`` default to the top-level keys.
    """

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_-]+$")
    role: Literal["navcam", "wide", "star_tracker"] = "navcam"
    intrinsics: CameraIntrinsics | None = None
    fov_deg: Real | None = Field(default=None, gt=0, lt=120)
    size_px: Count | None = Field(default=None, gt=7)
    dcm_CB: tuple[Vec3, Vec3, Vec3] | None = None
    boresight_B: Vec3 = (0.0, 0.0, 1.0)
    roll_deg: Real = 0.0
    rate_hz: Real | None = Field(default=None, gt=0, le=1000)
    display: DisplaySettings | None = None
    camera: CameraSettings | None = None
    dpu: DpuSettings | None = None
    aperture: Aperture | None = None
    failures: tuple[CameraFailure, ...] = ()

    @field_validator("size_px")
    @classmethod
    def _bounded(cls, n: int | None) -> int | None:
        return check_image_side("size_px", n)


@dataclass(frozen=True, slots=True, config=_CONFIG)
class Scenario:
    scene: str  # path of the scene file, relative to the scenario file
    name: str = "scenario"
    seed: Count = Field(default=0, ge=0)
    mode: Literal["sil-lockstep", "sil-free", "hil-realtime"] = "sil-lockstep"
    trajectory: TrajectorySettings = TrajectorySettings()
    attitude: AttitudeSettings = AttitudeSettings()
    time: TimeSettings = TimeSettings()
    render: RenderSettings = RenderSettings()
    display: DisplaySettings = DisplaySettings()
    camera: CameraSettings = CameraSettings()
    dpu: DpuSettings = DpuSettings()
    gnc: GncSettings = GncSettings()
    dust: DustSettings = DustSettings()
    comet: CometOverrides = CometOverrides()
    cameras: tuple[CameraSpec, ...] = ()  # empty: the single NAVCAM of the top-level keys
    stars: CatalogueSettings = CatalogueSettings()  # the rendered catalogue
    v_sun_km_s: Vec3 = (0.0, 0.0, 0.0)  # nucleus velocity wrt the barycentre, for aberration
    effects_budget_dn: Real = Field(default=0.1, gt=0)  # the effect planner's image budget
    effects_budget_px: Real = Field(default=0.01, gt=0)  # … and centroid budget
    source_dir: str = "."  # set by the loader: where relative paths start

    @field_validator("source_dir")
    @classmethod
    def _dir(cls, v: str) -> str:
        return str(v)

    @model_validator(mode="after")
    def _cameras(self) -> Scenario:
        names = [c.name for c in self.cameras]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"camera names must be unique; repeated: {dup}")
        if self.cameras and not any(c.role != "star_tracker" for c in self.cameras):
            raise ValueError(
                "expected at least one navigation camera (role navcam or wide) to point with, "
                f"got only star trackers: {names}"
            )
        return self

    def camera_specs(self) -> tuple[CameraSpec, ...]:
        """The cameras of the run: ``cameras``, or the one NAVCAM of the top-level keys."""
        return self.cameras if self.cameras else (CameraSpec(name="navcam", role="navcam"),)

    def resolve(self, path: str) -> Path:
        p = Path(path)
        return p if p.is_absolute() else (Path(self.source_dir) / p).resolve()


def scenario_from_dict(
    data: dict[str, Any], source: str = "<scenario>", lines: LineMap | None = None
) -> Scenario:
    """Validate a scenario mapping; relative paths start at ``source``'s folder."""
    if not isinstance(data, dict):
        raise ConfigError(
            source, [(1, "", f"expected a mapping of keys, got {type(data).__name__}")]
        )
    d = dict(data)
    d.setdefault("source_dir", str(Path(source).resolve().parent))
    line_map = lines or LineMap({(): 1})
    sc = validate_with_lines(Scenario, d, line_map, source)
    _check_files(sc, line_map, source)
    return sc


def _referenced_files(sc: Scenario) -> list[tuple[tuple[str | int, ...], str]]:
    """(key path, path as written) of every file the scenario names."""
    out: list[tuple[tuple[str | int, ...], str]] = [(("scene",), sc.scene)]
    for key in ("file", "lsk"):
        if getattr(sc.trajectory, key) is not None:
            out.append((("trajectory", key), getattr(sc.trajectory, key)))
    if sc.attitude.file is not None:
        out.append((("attitude", "file"), sc.attitude.file))
    if sc.stars.path is not None:
        out.append((("stars", "path"), sc.stars.path))
    if sc.dpu.onboard.path is not None:
        out.append((("dpu", "onboard", "path"), sc.dpu.onboard.path))
    if sc.display.geometry_calibration is not None:
        out.append((("display", "geometry_calibration"), sc.display.geometry_calibration))
    for i, cam in enumerate(sc.cameras):
        if cam.display is not None and cam.display.geometry_calibration is not None:
            out.append(
                (("cameras", i, "display", "geometry_calibration"),
                 cam.display.geometry_calibration)
            )
        if cam.dpu is not None and cam.dpu.onboard.path is not None:
            out.append((("cameras", i, "dpu", "onboard", "path"), cam.dpu.onboard.path))
    return out


def _check_files(sc: Scenario, lines: LineMap, source: str) -> None:
    """Every file the scenario names exists (relative to the scenario), found at load and
    reported at the line that names it — not seconds into the run."""
    problems = []
    for key, path in _referenced_files(sc):
        resolved = sc.resolve(path)
        dotted = ".".join(f"[{k}]" if isinstance(k, int) else str(k) for k in key)
        dotted = dotted.replace(".[", "[")
        if not resolved.is_file():
            problems.append((lines.line_of(key), dotted, f"no such file: {resolved}"))
        elif key[-1] == "geometry_calibration":  # the pre-warp's file must parse, too
            from harness.display.geometry_calibration import load_geometry

            try:
                load_geometry(resolved)
            except ValueError as err:
                problems.append((lines.line_of(key), dotted, str(err)))
    if problems:
        raise ConfigError(source, problems)


def load_scenario(path: str | Path, overrides: dict[str, Any] | None = None) -> Scenario:
    """Read and validate a scenario file, with optional dotted-key overrides."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as err:
        raise ConfigError(str(p), [(None, "", f"cannot read the file: {err.strerror}")]) from err
    data, lines = load_yaml_with_lines(text, str(p))
    if overrides:
        try:
            data = apply_overrides(data, overrides)
        except OverrideError as err:
            raise ConfigError(str(p), [(None, "", str(err))]) from err
    return scenario_from_dict(data, str(p), lines)
