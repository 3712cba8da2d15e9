"""Effect models: for each switch of :class:`renderer.scene.Effects`, its cost and its bound.

A model answers, for one frame (an :class:`EffectContext`): what the effect costs to run
(``cost_ms``, a rough figure for this machine's reference pipeline, scaled by pixel count),
how much it can change any pixel of the expected camera image (``bound_dn``) and how far it
can move a centroid (``bound_px``; ``None`` for an additive layer, whose centroid change
follows from its DN through the DPU's centre of brightness and is measured, not claimed),
and a sentence on the physics behind the bound (``basis``). The planner skips an effect
whose bounds are within the budget. Renderer-side bounds are radiance [W m⁻² sr⁻¹ nm⁻¹];
:attr:`EffectContext.dn_per_radiance` converts them through the camera model.

The bounds (each an upper bound, module :mod:`harness.effects.scene_bounds` for the layers):

- stars: the brightest star's centred pixel peak;
- aberration: the stars move by |v|/c (≤ the exact relativistic shift); a Gaussian of σ
  moved by δ changes a pixel by ≤ peak·δ/(σ√e) < peak·δ/σ;
- nucleus_mesh: below 1 px of bounding diameter both renderers draw the flux-equivalent
  disc either way (bound 0; the reference below 1.5 px, GL below 1 px); above, the
  nucleus's peak pixel (mesh and disc share the flux and photocentre, not the pixels);
- shadow: the shadow cylinder's exact column per pixel ray (scene_bounds);
- jets: strength 0 changes nothing; otherwise (1 + strength)× the ambient coma's peak;
- psf: a normalised blur changes a pixel by at most the image's peak;
- smear: rotation by |ω|·t over the exposure moves the image by |ω| t f px, symmetric about
  mid-exposure, so a centroid by ≤ half of it; a pixel by ≤ peak·min(1, smear px);
- noise: its rms, √(read² + dark·t + shot at the peak)/gain; the dark-current and
  hot-pixel terms are means (biases), bounded by rate·t/gain;
- display_quantisation: half the largest drive step up to the image's peak;
- dust_impacts: expected impacts in the frame interval (λ = A ρ v with the whole shield
  area, gnc.dust) times the pointing change one impact of the bin's largest mass makes over
  the interval, |r × β m v| / I_min · Δt · f;
- tail: ``renderer.tail.tail_peak_radiance`` (twice a coarse map's peak; exactly 0 within
  3 join radii of the nucleus, where the renderer's layer is zero by construction);
- grains: the renderer draws only grains above one pixel's read noise σ (the camera
  model's, at this exposure, in radiance: ``budget.read_noise_radiance``). With Λ the
  expected number of such grains (``renderer.grains.expected_grains_in_frame``) the layer
  is empty with probability e^(−Λ): the bound is 0 when Λ ≤ ``p_exceed`` (1 % per frame),
  else the level
  that a grain exceeds with probability ``p_exceed`` (``grain_peak_radiance``); a bound
  that holds with probability ≥ 1 − p_exceed, not surely;
- any switch without a registered model: no bound, so it runs.

- coma_per_pixel: off, the coma comes from an adaptive grid refined until every cell's
  measured bilinear error is within ``COMA_GRID_SHARE`` of the DN budget
  (:mod:`renderer.coma_adaptive`); the bound is that tolerance. Jets' cone edges need every
  pixel (bound ∞ with jets on).

The display: bounds are on the expected camera image of what the display is asked to show
(an ideal display). The display's quantisation is its own decision; where it runs it
re-rounds the frame it is given, so a skipped effect of bound δ changes the displayed
frame's error against the unquantised all-on frame by at most δ (|Q(x + δ) − x| ≤ ½ step +
δ), although the two quantised frames differ by one step in the pixels that lie within δ of
a rounding edge (``benchmarks/effects.py`` counts them).

Assumptions and limitations: costs are estimates (the benchmark measures the real ones);
the planner decides effects in registry order, so a model may read decisions made before it
(aberration reads stars, coma_per_pixel reads jets).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from gnc.dust import DustImpactParams
from gnc.dynamics import SpacecraftParams
from harness.effects.context import FrameContext, half_step_radiance
from renderer.dust_density import BinLaw, edcm_density_km3
from renderer.radiometry import C_LIGHT_KM_S
from renderer.tail import _NEAR_RANGE_JOINS as TAIL_NEAR_JOINS  # noqa: PLC2701
from renderer.tail import TailConfig, join_radius_km

__all__ = [
    "COMA_GRID_SHARE",
    "ComaPerPixelModel",
    "EffectModel",
    "FrameContext",
    "GrainsModel",
    "NoBoundModel",
    "TailModel",
    "default_models",
]

# Reference-pipeline costs on the development machine [ms per 65 536 px] (256²), measured
# with benchmarks/effects.py: rough, for the record; the planner decides by the bounds.
_MS_PER_64K = {
    "stars": 20.0,
    "aberration": 1.0,
    "nucleus_mesh": 250.0,
    "shadow": 50.0,
    "jets": 0.0,
    "coma_per_pixel": 30.0,  # the per-pixel column integrals the grid saves (~90 %)
    "psf": 1.0,
    "smear_step": 0.5,
    "noise": 5.0,
    "display_quantisation": 3.0,
    "dust_impacts": 0.5,
    "noise.dark": 0.2,
    "noise.hot_pixels": 0.2,
    # Measured at 128² on the development machine (tests/… and docs/accuracy_and_cost.md
    # give the 1024² figures): a tail-map refresh (its 256² sky-plane grid, independent of
    # the image size; a cached map costs one resampling, ~ the smear step's cost) and the
    # grains' sampling + streaks per 64k px.
    "tail": 340.0,
    "grains": 5.0,
}
# Below this bounding diameter both renderers draw the flux-equivalent disc whatever the
# switch: renderer.nucleus.render_nucleus below 1.5 px, renderer.gl.frame below a projected
# radius of UNRESOLVED_RADIUS_PX = 0.5 px (1 px across; asin(r/D) ≥ r/D, so a nucleus under
# 1 px here is under GL's too). Between 1 and 1.5 px GL draws the mesh when it is on.
_UNRESOLVED_BELOW_PX = 1.0
# Share of the DN budget the adaptive coma grid may use: the rest stays for the other
# skipped effects (each is judged against the whole budget alone, but those skipped in the
# demo's frames are ≤ 1e-3 DN).
COMA_GRID_SHARE = 0.5


@dataclass(frozen=True, slots=True)
class EffectModel:
    """What the planner asks of every effect: its cost, its bounds and why.

    ``name`` is the Effects field or a sub-term such as ``noise.dark``. A subclass names
    itself in its class line (``class PsfModel(EffectModel, name="psf", per_pixel=True)``)
    and writes ``_dn`` (the pixel bound) and ``_basis`` (the sentence); ``_px`` (the centroid
    bound) only if the effect moves a centroid (None: an additive layer), and :meth:`idle`
    if the effect can do nothing in some frames: then both bounds are 0 and the basis is
    the reason. :meth:`cost_ms` is the name's ``_MS_PER_64K`` entry scaled by the pixel
    count (``per_pixel``) or flat.
    """

    name: ClassVar[str] = ""
    ms_per_64k: ClassVar[float] = math.nan
    per_pixel: ClassVar[bool] = False

    def __init_subclass__(cls, name: str | None = None, per_pixel: bool = False) -> None:
        super(EffectModel, cls).__init_subclass__()  # the slotted class, not the original
        if name is not None:
            cls.name = name
            cls.ms_per_64k = _MS_PER_64K.get(name, math.nan)
            cls.per_pixel = per_pixel

    def cost_ms(self, ctx: FrameContext) -> float:
        return self.ms_per_64k * (ctx.pixel_scale if self.per_pixel else 1.0)

    def idle(self, ctx: FrameContext) -> str | None:
        """Why the effect changes nothing in this frame, or None when it may."""
        return None

    def _idle(self, ctx: FrameContext) -> str | None:
        """:meth:`idle`, asked once per frame (the bounds and the basis all read it)."""
        return ctx.memo("idle:" + self.name, lambda: self.idle(ctx))

    def bound_dn(self, ctx: FrameContext) -> float:
        """Largest change [DN] the effect makes to any pixel of the expected image (once
        per frame: the basis quotes it)."""
        return ctx.memo("dn:" + self.name,
                        lambda: 0.0 if self._idle(ctx) else self._dn(ctx))

    def bound_px(self, ctx: FrameContext) -> float | None:
        """Largest centroid shift [px]; None for an additive layer (measured, not claimed)."""
        def px() -> float | None:
            value = self._px(ctx)
            return 0.0 if value is not None and self._idle(ctx) else value

        return ctx.memo("px:" + self.name, px)

    def basis(self, ctx: FrameContext) -> str:
        """The physics behind the bound, in a sentence."""
        return self._idle(ctx) or self._basis(ctx)

    def _dn(self, ctx: FrameContext) -> float:
        raise NotImplementedError(f"{type(self).__name__} has no bound_dn")

    def _px(self, ctx: FrameContext) -> float | None:
        return None

    def _basis(self, ctx: FrameContext) -> str:
        raise NotImplementedError(f"{type(self).__name__} has no basis")


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def _dark_dn(ctx: FrameContext, rate_e_s: float) -> float:
    """The mean signal [DN] of a dark rate [e⁻/s] over the exposure (a bias, not noise)."""
    return rate_e_s * ctx.exposure_s / ctx.camera_model.gain_e_per_dn


class StarsModel(EffectModel, name="stars"):
    def _dn(self, ctx: FrameContext) -> float:
        return ctx.star_peak_dn

    def _basis(self, ctx: FrameContext) -> str:
        stars = ctx.star_bound
        if stars.n_stars == 0:
            return "no catalogue star brighter than the limit is in the field"
        return (
            f"{stars.n_stars} stars in the field, the brightest (V {stars.brightest_vmag:.2f}) "
            f"peaks at {_fmt(ctx.star_peak_dn)} DN in {ctx.exposure_s:.3g} s"
        )


class AberrationModel(EffectModel, name="aberration"):
    def idle(self, ctx: FrameContext) -> str | None:
        if ctx.decided.get("stars", True):
            return None
        return "the stars are off, and aberration moves only stars"

    def _px(self, ctx: FrameContext) -> float:
        v = ctx.speed_km_s
        return v / C_LIGHT_KM_S / ctx.scene.camera.ifov_rad

    def _dn(self, ctx: FrameContext) -> float:
        return ctx.star_peak_dn * min(1.0, self._px(ctx) / ctx.scene.stars.psf_sigma_px)

    def _basis(self, ctx: FrameContext) -> str:
        v = ctx.speed_km_s
        return (
            f"v/c at {v:.3g} km/s moves the stars by up to {_fmt(self._px(ctx))} px "
            f"({math.degrees(ctx.scene.camera.ifov_rad) * 3600.0:.3g}″ pixels)"
        )


class NucleusMeshModel(EffectModel, name="nucleus_mesh"):
    def cost_ms(self, ctx: FrameContext) -> float:
        return _MS_PER_64K["nucleus_mesh"] if ctx.scene.comet.nucleus.shape == "mesh" else 5.0

    def idle(self, ctx: FrameContext) -> str | None:
        d_px = ctx.geometry.bounding_diameter_px
        if d_px >= _UNRESOLVED_BELOW_PX:
            return None
        return (
            f"the nucleus spans {d_px:.3g} px (< {_UNRESOLVED_BELOW_PX} "
            "px), which the renderer draws as its flux-equivalent disc either way"
        )

    def _dn(self, ctx: FrameContext) -> float:
        return ctx.nucleus_peak_dn

    def _px(self, ctx: FrameContext) -> float:
        return ctx.geometry.bounding_diameter_px / 2

    def _basis(self, ctx: FrameContext) -> str:
        return (
            f"the nucleus spans {ctx.geometry.bounding_diameter_px:.3g} px and peaks at up to "
            f"{_fmt(ctx.nucleus_peak_dn)} DN"
        )


class ShadowModel(EffectModel, name="shadow", per_pixel=True):
    def _dn(self, ctx: FrameContext) -> float:
        return ctx.shadow_peak_dn if ctx.scene.effects.is_on("coma") else 0.0

    def _basis(self, ctx: FrameContext) -> str:
        alpha = math.degrees(ctx.geometry.alpha_nucleus_rad)
        where = f"at {ctx.geometry.range_km:.3g} km and {alpha:.0f}° phase"
        if not ctx.shadow_exact:
            return (
                f"the shadow cylinder's column may remove {_fmt(self.bound_dn(ctx))} DN "
                f"from one of the last map's brightest pixels {where} (the frame's largest "
                "is at least that)"
            )
        return (
            f"the shadow cylinder's column removes at most {_fmt(self.bound_dn(ctx))} "
            f"DN from a pixel {where}"
        )


class JetsModel(EffectModel, name="jets"):
    def _strength(self, ctx: FrameContext) -> float:
        jets = ctx.scene.comet.jets
        return jets.strength if jets.sources else 0.0

    def idle(self, ctx: FrameContext) -> str | None:
        if self._strength(ctx) != 0:
            return None
        return "the jets' strength is 0 (or there are no sources), so they add no dust"

    def _dn(self, ctx: FrameContext) -> float:
        return (1.0 + self._strength(ctx)) * ctx.coma_peak_dn

    def _basis(self, ctx: FrameContext) -> str:
        s = self._strength(ctx)
        return f"jets of strength {s:.3g} raise the coma by up to {1 + s:.3g}×"


class ComaPerPixelModel(EffectModel, name="coma_per_pixel", per_pixel=True):
    def _needs_every_pixel(self, ctx: FrameContext) -> bool:
        jets = ctx.scene.comet.jets
        return bool(ctx.decided.get("jets", False) and jets.strength > 0 and jets.sources)

    def idle(self, ctx: FrameContext) -> str | None:
        if ctx.scene.effects.is_on("coma") and ctx.scene.comet.coma.bins:
            return None
        return "there is no coma to integrate"

    def _dn(self, ctx: FrameContext) -> float:
        if self._needs_every_pixel(ctx) or ctx.budget.dn == 0.0:
            return math.inf
        return COMA_GRID_SHARE * ctx.budget.dn

    def _basis(self, ctx: FrameContext) -> str:
        if self._needs_every_pixel(ctx):
            return "the jets' cone edges are not smooth on any grid, so every pixel is integrated"
        if ctx.budget.dn == 0.0:
            return "a zero budget leaves no room for interpolation"
        return (
            f"the coma is sampled on a grid refined until each cell's measured bilinear error "
            f"is ≤ {_fmt(COMA_GRID_SHARE * ctx.budget.dn)} DN ({COMA_GRID_SHARE:g} of the "
            "budget), every pixel near the nucleus, its shadow and the coma's limb"
        )


class PsfModel(EffectModel, name="psf", per_pixel=True):
    def idle(self, ctx: FrameContext) -> str | None:
        m = ctx.camera_model
        has_psf = m.psf_kernel is not None or m.psf_sigma_px > 0
        return None if has_psf else "the camera model has no PSF"

    def _dn(self, ctx: FrameContext) -> float:
        return ctx.image_peak_dn

    def _basis(self, ctx: FrameContext) -> str:
        return (
            f"a blur of σ {ctx.camera_model.psf_sigma_px:.3g} px can move up to the image's "
            f"peak of {_fmt(ctx.image_peak_dn)} DN"
        )


class SmearModel(EffectModel, name="smear"):
    def _smear_px(self, ctx: FrameContext) -> float:
        return ctx.rate_rad_s * ctx.exposure_s * ctx.scene.camera.fx_px

    def cost_ms(self, ctx: FrameContext) -> float:
        steps = min(max(math.ceil(self._smear_px(ctx) / 0.25), 1), 64)
        return _MS_PER_64K["smear_step"] * steps * ctx.pixel_scale

    def _dn(self, ctx: FrameContext) -> float:
        s = self._smear_px(ctx)
        # dpu_interfaces.sim.camera leaves the image untouched below 1e-3 px of smear.
        return 0.0 if s < 1e-3 else ctx.image_peak_dn * min(1.0, s)

    def _px(self, ctx: FrameContext) -> float:
        s = self._smear_px(ctx)
        return 0.0 if s < 1e-3 else s / 2

    def _basis(self, ctx: FrameContext) -> str:
        rate = ctx.rate_rad_s
        return (
            f"{math.degrees(rate):.3g}°/s over {ctx.exposure_s:.3g} s smears "
            f"{_fmt(self._smear_px(ctx))} px"
        )


class NoiseModel(EffectModel, name="noise", per_pixel=True):
    def _dn(self, ctx: FrameContext) -> float:
        m = ctx.camera_model
        shot_e = ctx.image_peak_dn * m.gain_e_per_dn
        var_e = m.read_noise_e**2 + m.dark_current_e_s * ctx.exposure_s + shot_e
        return math.sqrt(var_e) / m.gain_e_per_dn

    def _basis(self, ctx: FrameContext) -> str:
        m = ctx.camera_model
        return (
            f"read noise alone is {m.read_noise_e / m.gain_e_per_dn:.3g} DN rms; shot noise "
            f"at the peak brings it to {_fmt(self.bound_dn(ctx))} DN"
        )


class DarkCurrentModel(EffectModel, name="noise.dark", per_pixel=True):
    """The mean dark signal (a bias); its shot noise is part of ``noise``."""

    def _dn(self, ctx: FrameContext) -> float:
        return _dark_dn(ctx, ctx.camera_model.dark_current_e_s)

    def _basis(self, ctx: FrameContext) -> str:
        return f"{ctx.camera_model.dark_current_e_s:.3g} e⁻/s over {ctx.exposure_s:.3g} s"


class HotPixelModel(EffectModel, name="noise.hot_pixels", per_pixel=True):
    def _dn(self, ctx: FrameContext) -> float:
        m = ctx.camera_model
        return 0.0 if m.hot_pixel_fraction == 0 else _dark_dn(ctx, m.hot_pixel_dark_e_s)

    def _basis(self, ctx: FrameContext) -> str:
        m = ctx.camera_model
        share, rate = m.hot_pixel_fraction, m.hot_pixel_dark_e_s
        return f"hot pixels ({share:.2g} of them) collect {rate:.3g} e⁻/s"


class DisplayQuantisationModel(EffectModel, name="display_quantisation", per_pixel=True):
    """The display in the loop emits the scene radiance (scene gain 1) quantised to its
    drive levels; the bound is half the largest step up to the frame's peak."""

    def idle(self, ctx: FrameContext) -> str | None:
        if ctx.display is not None:
            return None
        return "no display is in this loop: the camera sees the rendered radiance"

    def _dn(self, ctx: FrameContext) -> float:
        assert ctx.display is not None  # idle otherwise
        peak_radiance = ctx.image_peak_dn / ctx.dn_per_radiance
        return half_step_radiance(ctx.display, peak_radiance) * ctx.dn_per_radiance

    def _basis(self, ctx: FrameContext) -> str:
        d = ctx.display
        assert d is not None  # idle otherwise
        return (
            f"a {d.bit_depth}-bit display (γ {d.gamma:.3g}, dither {d.dither}) steps by up to "
            f"{_fmt(2 * self.bound_dn(ctx))} DN"
        )


_DUST_CONSTANTS: dict[tuple[int, int], tuple[object, object, tuple]] = {}


def _dust_constants(
    dust: DustImpactParams, spacecraft: SpacecraftParams
) -> tuple[float, float, float, np.ndarray, BinLaw]:
    """What the dust bound takes from the loop's dust model and spacecraft alone (the
    shield's area [km²], its longest lever arm [m], the least principal inertia [kg m²],
    each bin's largest mass [kg], the bins' density law): the same every tick, so kept by
    identity."""
    key = (id(dust), id(spacecraft))
    hit = _DUST_CONSTANTS.get(key)
    if hit is not None and hit[0] is dust and hit[1] is spacecraft:
        return hit[2]
    area_km2 = sum(p.area_m2 for p in dust.panels) * 1e-6
    arm_m = max(float(np.linalg.norm(p.centre_B_m)) + math.hypot(
        p.half_width_u_m, p.half_width_v_m) for p in dust.panels)
    i_min = float(np.linalg.eigvalsh(spacecraft.inertia).min())
    m_max = np.array([b.mass_kg * 10 ** (b.mass_spread_dex / 2) for b in dust.bins])
    if len(_DUST_CONSTANTS) >= 8:
        _DUST_CONSTANTS.pop(next(iter(_DUST_CONSTANTS)))
    law = BinLaw.of(dust.bins)
    _DUST_CONSTANTS[key] = (dust, spacecraft, (area_km2, arm_m, i_min, m_max, law))
    return area_km2, arm_m, i_min, m_max, law


class DustImpactsModel(EffectModel, name="dust_impacts"):
    def idle(self, ctx: FrameContext) -> str | None:
        return "no dust model is in this loop" if ctx.dust is None else None

    def _expected(self, ctx: FrameContext) -> tuple[float, float]:
        """(expected impacts, expected pointing change [px]) over the frame interval
        (once per frame: the bounds and the basis all read it); from the frame's bound
        source, which may answer with lower bounds that already prove the effect on
        (EffectPlanner; ``ctx.dust_exact`` False then)."""
        return ctx.memo("dust_impacts",
                        lambda: ctx.source.dust_impacts(ctx, lambda: self._expected_now(ctx)))

    def _expected_now(self, ctx: FrameContext) -> tuple[float, float]:
        dust = ctx.dust
        if dust is None or not dust.bins:
            return 0.0, 0.0
        scene = ctx.scene
        speed = ctx.speed_km_s
        area_km2, arm_m, i_min, m_max, law = _dust_constants(dust, ctx.spacecraft)
        # gnc.dust.coma_density_km3 with its bins' law kept
        rho = edcm_density_km3(
            law, scene.pose.r_C, scene.sun.s_hat, dust.R_nucleus_km, dust.R_max_km
        )
        n_i = rho * area_km2 * speed * ctx.frame_interval_s
        d_omega = arm_m * dust.beta * m_max * speed * 1e3 / i_min  # [rad/s] per impact
        shift_px = d_omega * ctx.frame_interval_s * scene.camera.fx_px
        return float(np.sum(n_i)), float(np.sum(n_i * shift_px))

    def _dn(self, ctx: FrameContext) -> float:
        n, shift = self._expected(ctx)
        return 0.0 if n == 0 else ctx.image_peak_dn * min(1.0, shift)

    def _px(self, ctx: FrameContext) -> float:
        return self._expected(ctx)[1]

    def _basis(self, ctx: FrameContext) -> str:
        n, shift = self._expected(ctx)
        least = "" if ctx.dust_exact else "at least "
        return (
            f"{least}{n:.3g} impacts expected in {ctx.frame_interval_s:.3g} s, moving the "
            f"pointing by {least}{_fmt(shift)} px on average"
        )


@dataclass(frozen=True, slots=True)
class TailModel(EffectModel, name="tail"):
    """The Finson–Probstein tail layer (renderer.tail)."""

    config: TailConfig = TailConfig()

    def _dn(self, ctx: FrameContext) -> float:
        if not ctx.scene.effects.is_on("coma"):
            return 0.0
        rho_j = join_radius_km(ctx.scene.sun.r_h_au, self.config)
        if ctx.geometry.range_km < TAIL_NEAR_JOINS * rho_j:
            return 0.0  # exact: renderer.tail draws no layer this near (its peak's first case)
        if ctx.field_within_join_radius(self.config):
            return 0.0  # exact: the layer is zero wherever the field meets the plane
        return ctx.tail_peak_dn(self.config)

    def _basis(self, ctx: FrameContext) -> str:
        peak = self.bound_dn(ctx)
        if peak != 0.0:
            return f"the radiation-pressure tail reaches {_fmt(peak)} DN in this field"
        rho_j = join_radius_km(ctx.scene.sun.r_h_au, self.config)
        if ctx.geometry.range_km < TAIL_NEAR_JOINS * rho_j:
            return (
                f"at {ctx.geometry.range_km:.3g} km the camera is within 3 join radii of "
                "the nucleus, where the tail layer is zero (the coma is the solution there)"
            )
        if ctx.field_within_join_radius(self.config):
            return (
                f"the whole field lies within the join radius ({rho_j:.3g} km on the sky "
                "plane), where the tail layer is zero (the coma is the solution there)"
            )
        return "the tail layer's coarse map is zero throughout this field"


@dataclass(frozen=True, slots=True)
class GrainsModel(EffectModel, name="grains", per_pixel=True):
    """Individual resolved grains (renderer.grains)."""

    p_exceed: float = 0.01  # per-frame probability that the claimed bound fails

    def _dn(self, ctx: FrameContext) -> float:
        if not ctx.scene.comet.coma.bins or ctx.expected_grains(self.p_exceed) <= self.p_exceed:
            return 0.0
        return ctx.grain_peak_dn(self.p_exceed)

    def _basis(self, ctx: FrameContext) -> str:
        n = ctx.expected_grains(self.p_exceed)
        sigma_dn = ctx.read_noise_radiance * ctx.dn_per_radiance
        return (
            f"{n:.3g} grains above the pixel noise ({sigma_dn:.3g} DN) expected in this "
            f"frame (bound at {100 * (1 - self.p_exceed):g} % confidence)"
        )


@dataclass(frozen=True, slots=True)
class NoBoundModel(EffectModel):
    """An effect nobody has bounded yet: it cannot be shown negligible, so it runs."""

    name: str = ""  # type: ignore[misc]  # an instance field here: the effect it stands for

    def _dn(self, ctx: FrameContext) -> float:
        return math.inf

    def _px(self, ctx: FrameContext) -> float:
        return math.inf

    def _basis(self, ctx: FrameContext) -> str:
        return f"no bound model is registered for {self.name}, so it cannot be shown negligible"


def default_models() -> tuple[EffectModel, ...]:
    """The shipped models, in decision order (stars before aberration)."""
    return (
        DisplayQuantisationModel(),
        StarsModel(),
        AberrationModel(),
        NucleusMeshModel(),
        ShadowModel(),
        JetsModel(),
        ComaPerPixelModel(),
        PsfModel(),
        SmearModel(),
        NoiseModel(),
        DarkCurrentModel(),
        HotPixelModel(),
        DustImpactsModel(),
        TailModel(),
        GrainsModel(),
    )
