"""The scene model: what the camera sees at one instant, as frozen, validated value types.

Every stage of the pipeline (reference renderer, GL renderer, display, simulated camera)
takes a :class:`Scene`. The types are pydantic dataclasses: frozen, slotted, checked in
their constructor (an unknown field, a negative radius or a non-unit quaternion is refused
there), so a scene that exists is a scene that is physically well-formed.

Conventions (DESIGN.md §3):

- Units: km, s, rad; radiance W m⁻² sr⁻¹ nm⁻¹. Names carry units where ambiguous.
- Frames: N comet-centred inertial (ICRF axes, nucleus at the origin), C camera
  (+z boresight, +x right, +y down: OpenCV's), P nucleus body-fixed.
- ``q_CN`` is a Hamilton quaternion, scalar last ``[x, y, z, w]`` (scipy's order). Its
  matrix ``dcm_CN = Rotation.from_quat(q_CN).as_matrix()`` maps N-frame components to
  C-frame components: ``v_C = dcm_CN @ v_N``.
- Pixels: OpenCV's convention, pixel centres at integer coordinates, so the principal
  point of a centred optical axis is ``((w - 1) / 2, (h - 1) / 2)``.

Assumptions and limitations: one camera per scene (a multi-camera run renders one scene
per camera); the Sun is a point at infinity; the coma is optically thin.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import (
    AfterValidator,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic.dataclasses import dataclass
from scipy.spatial.transform import Rotation

from renderer.dust_density import min_angular_factor  # re-exported: the bins' check

__all__ = [
    "CameraIntrinsics",
    "CameraPose",
    "Comet",
    "Coma",
    "DustBin",
    "Effects",
    "JetSource",
    "Jets",
    "Nucleus",
    "PhaseFunctionSpec",
    "Scene",
    "StarField",
    "Sun",
    "NAVCAM",
    "Count",
    "Real",
    "check_image_side",
    "max_image_px",
]

# Every number is finite (NaN or ±inf in a file is an error at load, not a traceback later).
_CONFIG = ConfigDict(extra="forbid", arbitrary_types_allowed=False, allow_inf_nan=False)
_UNIT_TOL = 1e-6
_MAX_IMAGE_ENV = "COMET_HIL_MAX_IMAGE_PX"
_MAX_IMAGE_DEFAULT = 8192


def _not_bool(v: Any) -> Any:
    """YAML's ``true`` is not the number 1: pydantic's lax mode would take it as one."""
    if isinstance(v, bool | np.bool_):
        raise ValueError(f"expected a number, got the boolean {bool(v)!r}")
    return v


# A float or an int that refuses booleans (lax otherwise: numpy scalars, ints for floats).
Real = Annotated[float, BeforeValidator(_not_bool)]
Count = Annotated[int, BeforeValidator(_not_bool)]
Vec3 = tuple[Real, Real, Real]
Quat = tuple[Real, Real, Real, Real]


def max_image_px() -> int:
    """The largest image side accepted [px]: ``$COMET_HIL_MAX_IMAGE_PX``, default 8192.

    Checked when a camera (or a scenario's ``size_px``) is validated, before any image is
    allocated: 10⁵ px on a side would ask for 75 GiB per float64 frame.
    """
    raw = os.environ.get(_MAX_IMAGE_ENV)
    if raw is None:
        return _MAX_IMAGE_DEFAULT
    try:
        value = int(raw)
    except ValueError as err:
        raise ValueError(f"${_MAX_IMAGE_ENV} must be an integer, got {raw!r}") from err
    if value < 8:
        raise ValueError(f"${_MAX_IMAGE_ENV} must be ≥ 8, got {value}")
    return value


def check_image_side(name: str, n: int | None) -> int | None:
    """``n`` if it is at most :func:`max_image_px`; the error says how to raise the limit."""
    limit = max_image_px()
    if n is not None and n > limit:
        raise ValueError(
            f"{name} = {n} px exceeds the maximum image side of {limit} px "
            f"(a {n}×{n} float64 frame is {n * n * 8 / 2**30:.3g} GiB; set ${_MAX_IMAGE_ENV} "
            "to allow more)"
        )
    return n


def _check_unit(name: str, v: tuple[float, ...]) -> tuple[float, ...]:
    norm = math.sqrt(sum(c * c for c in v))
    if not abs(norm - 1.0) <= _UNIT_TOL:  # NaN fails this comparison too
        raise ValueError(
            f"{name} must be a unit vector (|{name}| = 1 ± {_UNIT_TOL}), got norm {norm:.9g}"
        )
    return v


def _unit_field(v: tuple[float, ...], info: ValidationInfo) -> tuple[float, ...]:
    return _check_unit(str(info.field_name), v)


# A direction or an attitude quaternion: refused unless unit to _UNIT_TOL (named in the error).
UnitVec3 = Annotated[Vec3, AfterValidator(_unit_field)]
UnitQuat = Annotated[Quat, AfterValidator(_unit_field)]


@dataclass(frozen=True, slots=True, config=_CONFIG)
class CameraIntrinsics:
    """Pinhole camera with Brown–Conrady distortion (OpenCV's model).

    Default: Rosetta NAVCAM — 1024 × 1024, 5° × 5° field, f = 152.5 mm, 13 µm pixels,
    f/2.2, 12-bit. ``distortion`` is OpenCV's ``(k1, k2, p1, p2, k3)``.
    """

    width_px: Count = Field(default=1024, gt=0)
    height_px: Count = Field(default=1024, gt=0)
    focal_length_mm: Real = Field(default=152.5, gt=0)
    pixel_pitch_um: Real = Field(default=13.0, gt=0)
    f_number: Real = Field(default=2.2, gt=0)
    cx_px: Real | None = None  # [px] principal point; None = image centre
    cy_px: Real | None = None  # [px]
    distortion: tuple[Real, Real, Real, Real, Real] = (0.0, 0.0, 0.0, 0.0, 0.0)
    adc_bits: Count = Field(default=12, ge=1, le=32)

    @field_validator("width_px", "height_px")
    @classmethod
    def _bounded_side(cls, n: int, info: Any) -> int:
        check_image_side(info.field_name, n)
        return n

    @property
    def fx_px(self) -> float:
        """Focal length in pixels."""
        return self.focal_length_mm * 1e3 / self.pixel_pitch_um

    @property
    def fy_px(self) -> float:
        return self.fx_px

    @property
    def principal_point_px(self) -> tuple[float, float]:
        cx = (self.width_px - 1) / 2 if self.cx_px is None else self.cx_px
        cy = (self.height_px - 1) / 2 if self.cy_px is None else self.cy_px
        return cx, cy

    @property
    def K(self) -> NDArray[np.float64]:
        """The 3×3 camera matrix, as ``cv2.projectPoints`` takes it."""
        cx, cy = self.principal_point_px
        return np.array([[self.fx_px, 0.0, cx], [0.0, self.fy_px, cy], [0.0, 0.0, 1.0]])

    @property
    def ifov_rad(self) -> float:
        """Angular size of one pixel at the boresight [rad]."""
        return self.pixel_pitch_um / (self.focal_length_mm * 1e3)

    @property
    def fov_x_rad(self) -> float:
        return 2.0 * math.atan(self.width_px / 2 * self.ifov_rad)

    @property
    def aperture_area_m2(self) -> float:
        d_m = self.focal_length_mm * 1e-3 / self.f_number
        return math.pi * d_m * d_m / 4.0

    def with_size(self, width_px: int, height_px: int) -> CameraIntrinsics:
        """The same field of view sampled on another pixel grid (for benchmarks)."""
        scale = self.width_px / width_px
        return dataclasses.replace(
            self,
            width_px=width_px,
            height_px=height_px,
            pixel_pitch_um=self.pixel_pitch_um * scale,
            cx_px=None,
            cy_px=None,
        )

    def ray_directions_C(self) -> NDArray[np.float64]:
        """Unit ray directions through every pixel centre, camera frame, shape (h, w, 3).

        Distortion is not applied: the renderer renders the ideal pinhole image and the
        simulated camera distorts it (DESIGN.md §5).
        """
        return _ray_directions_C(self)


@functools.lru_cache(maxsize=6)
def _ray_directions_C(cam: CameraIntrinsics) -> NDArray[np.float64]:
    """The pixel rays of one camera: static, so computed once per intrinsics (read-only;
    ~10 ms at 512², several uses per frame; 25 MB at 1024², hence few kept)."""
    return grid_rays_C(cam, cam.height_px, cam.width_px)


def grid_rays_C(cam: CameraIntrinsics, ny: int, nx: int) -> NDArray[np.float64]:
    """Unit camera-frame rays through pixel centres 0 … nx−1, 0 … ny−1 (which may run past
    the image), shape (ny, nx, 3), read-only."""
    cx, cy = cam.principal_point_px
    u = (np.arange(nx, dtype=np.float64) - cx) / cam.fx_px
    v = (np.arange(ny, dtype=np.float64) - cy) / cam.fy_px
    x, y = np.meshgrid(u, v)
    d = np.stack([x, y, np.ones_like(x)], axis=-1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    d.setflags(write=False)
    return d


NAVCAM = CameraIntrinsics()


@functools.lru_cache(maxsize=64)
def _dcm_from_quat(q: tuple[float, ...]) -> NDArray[np.float64]:
    # A frame asks a pose for its DCM a dozen times (renderer, planner bounds): once is enough.
    dcm = Rotation.from_quat(q).as_matrix()
    dcm.setflags(write=False)
    return dcm


@dataclass(frozen=True, slots=True, config=_CONFIG)
class CameraPose:
    """Where the camera is and where it looks.

    ``r_CN_N_km``: camera position relative to the nucleus, N components [km].
    ``q_CN``: attitude, scalar last, maps N components to C components.
    ``v_CN_N_km_s``: camera velocity relative to the solar-system barycentre's rest frame
    [km/s], used for stellar aberration (the nucleus's heliocentric motion included if the
    caller wants it).
    """

    r_CN_N_km: Vec3
    q_CN: UnitQuat = (0.0, 0.0, 0.0, 1.0)
    v_CN_N_km_s: Vec3 = (0.0, 0.0, 0.0)

    @property
    def dcm_CN(self) -> NDArray[np.float64]:
        """The attitude as a DCM (read-only: one per quaternion, shared)."""
        return _dcm_from_quat(tuple(self.q_CN))

    @property
    def r_C(self) -> NDArray[np.float64]:
        """Camera position as an array [km], N components."""
        return np.asarray(self.r_CN_N_km, dtype=np.float64)

    @staticmethod
    def looking_at(
        r_CN_N_km: Vec3 | NDArray[np.float64],
        target_N_km: Vec3 | NDArray[np.float64] = (0.0, 0.0, 0.0),
        up_N: Vec3 | NDArray[np.float64] = (0.0, 0.0, 1.0),
        v_CN_N_km_s: Vec3 = (0.0, 0.0, 0.0),
    ) -> CameraPose:
        """A pose whose boresight (+z_C) points at ``target`` with ``-y_C`` towards ``up``."""
        r = np.asarray(r_CN_N_km, dtype=np.float64)
        z = np.asarray(target_N_km, dtype=np.float64) - r
        z /= np.linalg.norm(z)
        up = np.asarray(up_N, dtype=np.float64)
        if abs(float(np.dot(up, z))) > 0.999:
            up = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = np.cross(z, up)
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        dcm_CN = np.stack([x, y, z])  # rows: C axes in N components
        q = Rotation.from_matrix(dcm_CN).as_quat(canonical=True)
        return CameraPose(
            r_CN_N_km=tuple(float(c) for c in r),
            q_CN=tuple(float(c) for c in q),
            v_CN_N_km_s=tuple(float(c) for c in v_CN_N_km_s),
        )


@dataclass(frozen=True, slots=True, config=_CONFIG)
class Sun:
    """Sun direction (unit vector nucleus → Sun, N frame) and heliocentric distance [au]."""

    s_hat_N: UnitVec3 = (1.0, 0.0, 0.0)
    r_h_au: Real = Field(default=1.0, gt=0)

    @property
    def s_hat(self) -> NDArray[np.float64]:
        return np.asarray(self.s_hat_N, dtype=np.float64)


@dataclass(frozen=True, slots=True, config=_CONFIG)
class DustBin:
    """One grain-size bin of the dust coma (DESIGN.md §4).

    Number density ``ρ(p) = C / |p|² · (1 + K1 cosθ + K2 cos²θ)`` with ``cosθ = p̂·ŝ``;
    ``C_km_inv`` in grains km⁻¹ (so ρ is in grains km⁻³ with |p| in km). The angular
    factor must stay non-negative for every θ (checked).
    """

    radius_um: Real = Field(gt=0)
    C_km_inv: Real = Field(ge=0)
    K1: Real = 0.0
    K2: Real = 0.0
    albedo: Real = Field(default=0.04, ge=0, le=1)  # geometric albedo p
    bulk_density_kg_m3: Real = Field(default=1000.0, gt=0)

    @model_validator(mode="after")
    def _density_non_negative(self) -> DustBin:
        if min_angular_factor(self.K1, self.K2) < -1e-12:
            raise ValueError(
                f"1 + K1 cosθ + K2 cos²θ must be ≥ 0 for all θ; K1={self.K1}, K2={self.K2} "
                f"gives {min_angular_factor(self.K1, self.K2):.3g}"
            )
        return self

    @property
    def cross_section_km2(self) -> float:
        r_km = self.radius_um * 1e-9
        return math.pi * r_km * r_km

    @property
    def mass_kg(self) -> float:
        r_m = self.radius_um * 1e-6
        return 4.0 / 3.0 * math.pi * r_m**3 * self.bulk_density_kg_m3


@dataclass(frozen=True, slots=True, config=_CONFIG)
class PhaseFunctionSpec:
    """Dust phase function: the Halley–Marcus table or Henyey–Greenstein with asymmetry g."""

    kind: Literal["halley-marcus", "henyey-greenstein"] = "halley-marcus"
    g: Real = Field(default=0.0, gt=-1, lt=1)


@dataclass(frozen=True, slots=True, config=_CONFIG)
class Coma:
    """The dust coma: size bins, activity scale, outer radius, phase function.

    ``activity`` multiplies every ``C_i`` (the seed paper's D0/D50/D100/D150 are 0, 0.5,
    1, 1.5). ``R_max_km`` bounds the coma (None: unbounded). The nucleus shadow on the coma
    is the ``shadow`` effect switch.
    """

    bins: tuple[DustBin, ...] = ()
    activity: Real = Field(default=1.0, ge=0)
    R_max_km: Real | None = Field(default=None, gt=0)
    phase: PhaseFunctionSpec = PhaseFunctionSpec()


@dataclass(frozen=True, slots=True, config=_CONFIG)
class Nucleus:
    """The nucleus: sphere, tri-axial ellipsoid or triangle mesh, and its photometry.

    ``radius_km`` is the sphere's radius and is ignored by the other shapes. The coma
    density is defined outside the volume-equivalent sphere
    (:func:`renderer.nucleus.equivalent_radius_km`, the inner boundary of every ray
    integral) and each ray ends at the first surface hit. ``mesh`` names a file (OBJ/PLY)
    or a shipped shape
    ("67p-like"). ``q_PN`` orients the body frame P (scalar last, N → P).
    Photometry: ``albedo`` is the geometric albedo; ``phase_coeff_mag_deg`` the linear
    phase coefficient of the disc-integrated brightness; Lunar–Lambert weight ``L``.
    """

    shape: Literal["sphere", "ellipsoid", "mesh"] = "sphere"
    radius_km: Real | None = Field(default=2.0, gt=0)
    semi_axes_km: Vec3 | None = None
    mesh: str | None = None
    q_PN: UnitQuat = (0.0, 0.0, 0.0, 1.0)
    albedo: Real = Field(default=0.05, ge=0, le=1)
    shading: Literal["lommel-seeliger", "lunar-lambert"] = "lommel-seeliger"
    lunar_lambert_L: Real = Field(default=0.5, ge=0, le=1)
    phase_coeff_mag_deg: Real = Field(default=0.04, ge=0)

    @field_validator("semi_axes_km")
    @classmethod
    def _positive_axes(cls, ax: Vec3 | None) -> Vec3 | None:
        if ax is not None and min(ax) <= 0:
            raise ValueError(f"semi_axes_km must be positive, got {ax}")
        return ax

    @model_validator(mode="after")
    def _shape_has_its_parameters(self) -> Nucleus:
        if self.shape == "ellipsoid" and self.semi_axes_km is None:
            raise ValueError("an ellipsoid nucleus needs semi_axes_km")
        if self.shape == "mesh" and self.mesh is None:
            raise ValueError("a mesh nucleus needs mesh (a file path or '67p-like')")
        if self.shape == "sphere" and self.radius_km is None:
            raise ValueError("a sphere nucleus needs radius_km")
        return self

    @property
    def dcm_PN(self) -> NDArray[np.float64]:
        return Rotation.from_quat(self.q_PN).as_matrix()

    @property
    def rays_end_at_surface(self) -> bool:
        """Where coma rays end, one definition for every backend: at the first surface hit
        for an ellipsoid or a mesh — whether the nucleus's light (``effects.nucleus``) is
        on or not, its body is there — and at the inner sphere for a sphere (which is its
        surface). A body that ends the rays also hides the stars behind it."""
        return self.shape != "sphere"


@dataclass(frozen=True, slots=True, config=_CONFIG)
class JetSource:
    """One jet: a cone of enhanced dust density from a surface source.

    The source sits at planetocentric ``lat_deg``/``lon_deg`` in the nucleus body frame P
    (so it rotates with the nucleus through ``Nucleus.q_PN``); the cone's apex is the
    nucleus centre, its axis the source direction, its half-angle ``half_angle_deg``.
    """

    lat_deg: Real = Field(default=30.0, ge=-90, le=90)
    lon_deg: Real = 0.0
    half_angle_deg: Real = Field(default=15.0, gt=0, lt=90)

    @property
    def axis_P(self) -> NDArray[np.float64]:
        lat, lon = math.radians(self.lat_deg), math.radians(self.lon_deg)
        c = math.cos(lat)
        return np.array([c * math.cos(lon), c * math.sin(lon), math.sin(lat)])


@dataclass(frozen=True, slots=True, config=_CONFIG)
class Jets:
    """Jets of the comet: inside each cone the density of every bin is ``1 + strength``
    times the ambient coma's isotropic part (the seed paper's J10 is strength 10; 0 = off).
    """

    strength: Real = Field(default=0.0, ge=0)
    sources: tuple[JetSource, ...] = (JetSource(),)


@dataclass(frozen=True, slots=True, config=_CONFIG)
class Comet:
    nucleus: Nucleus = Nucleus()
    coma: Coma = Coma()
    jets: Jets = Jets()


@dataclass(frozen=True, slots=True, config=_CONFIG)
class StarField:
    """Background stars: catalogue, magnitude limit, epoch and PSF.

    ``epoch_jyear`` is the scene epoch as a Julian year (TDB ≈ TT; the difference is
    irrelevant for proper motion). ``psf_sigma_px`` is the Gaussian PSF's σ.
    """

    catalogue: Literal["hipparcos"] = "hipparcos"
    mag_limit: Real = 8.0
    epoch_jyear: Real = 2029.0
    psf_sigma_px: Real = Field(default=0.8, gt=0)
    wavelength_nm: Real = Field(default=550.0, gt=0)


@dataclass(frozen=True, slots=True, config=_CONFIG)
class Effects:
    """Effect switches: ``True`` forces an effect on, ``False`` off, ``None`` lets the
    effect planner decide from the scene (DESIGN.md §9)."""

    coma: bool | None = True
    # False: the coma on an adaptive grid, interpolated within a tolerance (coma_adaptive)
    coma_per_pixel: bool | None = None
    nucleus: bool | None = True
    stars: bool | None = None
    aberration: bool | None = None
    nucleus_mesh: bool | None = None  # False: flux-equivalent disc
    shadow: bool | None = False
    jets: bool | None = False
    psf: bool | None = None
    smear: bool | None = None
    noise: bool | None = None
    display_quantisation: bool | None = None
    dust_impacts: bool | None = None
    tail: bool | None = False  # Finson–Probstein dust tail (far range)
    grains: bool | None = False  # individual resolved grains (close range)

    def is_on(self, name: str, default: bool = True) -> bool:
        """The switch as a bool, with ``default`` standing in for the planner's choice."""
        value = getattr(self, name)
        return default if value is None else bool(value)


@dataclass(frozen=True, slots=True, config=_CONFIG)
class Scene:
    """Everything the renderer needs for one frame."""

    pose: CameraPose
    camera: CameraIntrinsics = NAVCAM
    sun: Sun = Sun()
    comet: Comet = Comet()
    stars: StarField = StarField()
    effects: Effects = Effects()
    name: str = "scene"
