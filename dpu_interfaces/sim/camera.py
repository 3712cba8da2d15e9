"""The simulated navigation camera: ideal radiance image in, quantised DN frame out.

Stages, in the order light meets them (DESIGN.md §5):

1. **Motion smear**: during the exposure the camera turns at ``omega_CN_C``; a fixed
   direction's C components obey dv/dt = −ω × v, so the scene at time τ from mid-exposure
   is the mid-exposure image warped by the homography K·R(−ωτ)·K⁻¹ (Hartley & Zisserman
   2004, §8.4.2 — a pure rotation). The exposure is the mean of sub-exposure warps
   (``cv2.warpPerspective``), with sub-steps ≤ 0.25 px of smear apart.
2. **Distortion**: Brown–Conrady, OpenCV's model. Each real (distorted) pixel samples the
   ideal image where ``cv2.undistortPoints`` puts it (``cv2.remap``, bilinear). Radiance is
   resampled, not flux: a pixel's étendue does not depend on where it looks.
3. **PSF**: a Gaussian of σ ``psf_sigma_px`` (``cv2.GaussianBlur``) or a measured kernel
   (``cv2.filter2D``); σ = 0 when the renderer already splatted PSFs.
4. **Radiometry** (DESIGN.md §4): electrons = L·Δλ·(π/4)(p/N)²·τ·QE·t / (hc/λ).
5. **Sensor**: Poisson shot noise on signal + dark current (+ hot pixels, a fixed seeded
   map), full-well clip, Gaussian read noise, gain, bias, ADC of ``adc_bits``; ROI readout.
   Where the mean is at least ``normal_shot_noise_min_e`` electrons (and far below the full
   well), shot and read noise are drawn together from the Cornish–Fisher (skew-corrected)
   normal with the first three cumulants of Poisson(λ) + N(0, σ_r²) (Abramowitz & Stegun
   26.2.49; see :func:`shot_and_read_noise_e`): numpy's Poisson draw costs ~50 ns a
   pixel, 60 % of the camera's time at 1024². The bound, computed by quadrature against the
   exact distribution (tests/test_camera.py): for the default sensor (σ_r 10 e⁻,
   25 e⁻/DN), the total-variation distance between the approximate and the exact DN
   distribution of a pixel is below 1·10⁻⁴ at every λ ≥ 10 e⁻ (6·10⁻⁵ at worst; a plain
   normal N(λ, λ + σ_r²) would be off by up to 3.4·10⁻³, its skewness missing); for a
   noiseless 1 e⁻/DN sensor it is below 3·10⁻³ at λ ≥ 10 e⁻. The mean is exact, the
   variance is λ + σ_r² + 2c² (c = λ/6s² ≤ 1/6, so ≤ 1/18 e⁻² too much), the third cumulant
   λ + 8c³. The electrons and DN are float32 for ADCs of ≤ 16 bits: DN rounding thresholds
   move by ≤ 5·10⁻⁴ DN. Set the threshold to ``inf`` for exact Poisson draws everywhere.
   The exact pixels draw Poisson(λ) by inversion of its CDF (:func:`poisson_quantile`)
   and their read noise as σ_r·z.
   **Common random numbers**: every pixel's noise is a function of its own mean and its own
   two deviates, a standard normal z and a uniform u, drawn per frame as two full-readout
   arrays whose size does not depend on the image. So two scenes that differ in a few
   pixels (the same star field from two catalogues, a camera added to a run) get the same
   noise everywhere else, and the noise of a pixel changes smoothly with its mean. (numpy's
   Poisson sampler consumes a data-dependent number of uniforms: one changed pixel or
   exposure used to shift the stream for every later pixel and frame, so two renderings
   of one pointing were compared under independent noise.)
   The next frame's deviates are drawn on a background thread as soon as a frame is read
   out (numpy's generator releases the GIL), so that their ~15 ms at 1024² overlap the
   DPU's work; while the readout shape stays the same these are the same draws in the same
   order as ``prefetch_noise=False`` (in line), bit for bit; a readout of another shape (a
   new ROI) spends the prefetched ones, so the stream then differs from the in-line one but
   stays seeded and deterministic.

Assumptions and limitations: a global shutter (no rolling-shutter skew); the smear is the
rotation's only (translation parallax of the nucleus during one exposure is neglected —
< 0.01 px at 1000 km and 70 km/s for 1 ms); no pixel-response non-uniformity, no blooming
beyond clipping at the full well; the distortion map is fixed per camera. The renderer
draws nothing outside the field, so the edge pixels' smear, distortion and PSF borrow the
nearest rendered pixel (border replication) rather than darkening towards the edge.
"""

from __future__ import annotations

import math
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy import special
from scipy.spatial.transform import Rotation

from dpu_interfaces.sim.roi import Roi
from renderer.radiometry import photon_energy_J
from renderer.scene import NAVCAM, CameraIntrinsics

__all__ = [
    "CameraFrame",
    "CameraInputError",
    "CameraModel",
    "SimulatedCamera",
    "poisson_quantile",
    "shot_and_read_noise_e",
]

_MAX_SMEAR_STEPS = 64
_FULL_WELL_MARGIN_SIGMA = 8.0  # the normal path keeps P(Poisson ≥ full well) below 1e-15
_FULL_WELL_SURE_SIGMA = 40.0  # means this far above the full well fill it (P > 1 − 1e-300)
# one worker for every camera's prefetch; its thread starts on the first submit
_NOISE_POOL = ThreadPoolExecutor(1, thread_name_prefix="camera-noise")
# poisson_quantile sums the pmf upward below this mean (≤ ~40 terms) and inverts the
# regularised incomplete gamma function (scipy.special.pdtrik, ~µs a pixel) above it.
_SUMMED_QUANTILE_MAX_MEAN = 16.0
_QUANTILE_CHUNK = 1 << 15  # pixels per pass of the summation: the arrays stay in cache
_QUANTILE_MAX_TERMS = 100  # P(X ≥ 100 | λ < 16) < 1e-45: only round-off could reach it


def shot_and_read_noise_e(
    mean_e: NDArray[np.floating], read_noise_e: float, z: NDArray[np.floating]
) -> NDArray[np.floating]:
    """Electrons of Poisson(``mean_e``) shot noise plus N(0, σ_r²) read noise from standard
    normal deviates ``z``: the Cornish–Fisher expansion to the skewness term,
    ``λ + s·z + (γ s / 6)(z² − 1)`` with s² = λ + σ_r² and γ s = λ / s² (A&S 26.2.49), which
    has the sum's mean, variance (+ 2(λ/6s²)² ≤ 1/18 e⁻²) and third cumulant λ."""
    lam = np.asarray(mean_e)
    s2 = lam + np.asarray(read_noise_e * read_noise_e, dtype=lam.dtype)
    # c = γs/6 = λ/(6s²) (a zero-variance pixel, λ = σ_r = 0, has no skew term: the floor
    # avoids 0/0); evaluated as λ + z(s + cz) − c, in place, to spare passes over the frame.
    c = lam / np.maximum(s2, 1e-30)
    c *= 1.0 / 6.0
    np.sqrt(s2, out=s2)
    e = c * z
    e += s2
    e *= z
    e += lam
    e -= c
    return e


def poisson_quantile(mean: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Poisson(``mean``) draws by inversion: the smallest k with F(k; λ) > u, for uniform
    deviates ``u`` in [0, 1) (one per draw, so a draw depends on its own deviate only, and
    grows monotonically with λ and u).

    Below a mean of 16 the pmf is summed upward, e^{−λ}·λʲ/j!, in cache-sized chunks that
    drop the finished draws once seven eighths are done (faster than numpy's own Poisson
    sampler for λ < 10); above it k = ⌈pdtrik(u, λ)⌉ (scipy.special, the inverse of the
    regularised incomplete gamma function), corrected down by one where F(k − 1) ≥ u, as
    scipy.stats.poisson.ppf does.

    >>> poisson_quantile(np.array([0.0, 2.0, 2.0, 50.0]), np.array([0.9, 0.1, 0.99, 0.5]))
    array([ 0.,  0.,  6., 50.])
    """
    lam = np.asarray(mean, dtype=np.float64)
    q = np.asarray(u, dtype=np.float64)
    out = np.zeros(lam.shape, np.float64)
    small = lam < _SUMMED_QUANTILE_MAX_MEAN
    if small.all():
        _summed_quantile(lam, q, out)
    else:
        i = np.flatnonzero(small)
        if i.size:
            part = np.zeros(i.size)
            _summed_quantile(lam[i], q[i], part)
            out[i] = part
        j = np.flatnonzero(~small)
        mu, qj = lam[j], np.clip(q[j], 1e-300, None)
        k = np.ceil(special.pdtrik(qj, mu))
        below = np.maximum(k - 1.0, 0.0)
        out[j] = np.where(special.pdtr(below, mu) >= qj, below, k)
    return out


def _summed_quantile(
    lam: NDArray[np.float64], u: NDArray[np.float64], out: NDArray[np.float64]
) -> None:
    """``out`` += the inverted draws of :func:`poisson_quantile` for means below 16."""
    for s in range(0, lam.size, _QUANTILE_CHUNK):
        lo, uu = lam[s : s + _QUANTILE_CHUNK], u[s : s + _QUANTILE_CHUNK]
        k = out[s : s + _QUANTILE_CHUNK]
        p = np.exp(-lo)  # P(X = j), here j = 0
        F = p.copy()  # P(X ≤ j)
        pos: NDArray[np.intp] | None = None  # the chunk's unfinished draws, once compacted
        for j in range(1, _QUANTILE_MAX_TERMS + 1):
            more = uu >= F  # X > j − 1
            n_more = int(np.count_nonzero(more))
            if n_more == 0:
                break
            if 8 * n_more < more.size:  # few left: carry on with those only
                sel = np.flatnonzero(more)
                pos = sel if pos is None else pos[sel]
                lo, uu, p, F = lo[sel], uu[sel], p[sel], F[sel]
                k[pos] += 1.0
            elif pos is None:
                k += more
            else:
                k[pos] += more
            p *= lo
            p *= 1.0 / j
            F += p


_Deviates = tuple[NDArray[np.floating], NDArray[np.float64]]


class CameraInputError(ValueError):
    """A radiance frame, exposure or ROI the camera cannot take."""


@dataclass(frozen=True, slots=True)
class CameraModel:
    """Optical and sensor parameters; defaults: Rosetta NAVCAM-like, 12-bit."""

    intrinsics: CameraIntrinsics = NAVCAM
    band_nm: float = 100.0  # [nm] Δλ
    wavelength_nm: float = 550.0  # [nm] band centre
    transmission: float = 0.8  # τ, optics
    qe: float = 0.6  # quantum efficiency
    psf_sigma_px: float = 0.8  # [px] Gaussian PSF; 0 = none
    psf_kernel: NDArray[np.float64] | None = field(default=None, compare=False)  # measured PSF
    read_noise_e: float = 10.0  # [e⁻ rms]
    dark_current_e_s: float = 5.0  # [e⁻/s/px]
    full_well_e: float = 1.0e5  # [e⁻]
    gain_e_per_dn: float = 25.0  # [e⁻/DN]
    bias_dn: float = 50.0  # [DN]
    hot_pixel_fraction: float = 1e-4
    hot_pixel_dark_e_s: float = 2.0e4  # [e⁻/s] dark current of a hot pixel
    normal_shot_noise_min_e: float = 10.0  # [e⁻] exact Poisson below (see the module doc)

    @property
    def adc_max_dn(self) -> int:
        return 2**self.intrinsics.adc_bits - 1

    @property
    def electrons_per_radiance_s(self) -> float:
        """Electrons per (W m⁻² sr⁻¹ nm⁻¹) per second of exposure, per pixel."""
        cam = self.intrinsics
        pitch_m = cam.pixel_pitch_um * 1e-6
        etendue = math.pi / 4.0 * (pitch_m / cam.f_number) ** 2  # [m² sr]
        return (
            etendue
            * self.band_nm
            * self.transmission
            * self.qe
            / photon_energy_J(self.wavelength_nm)
        )


@dataclass(frozen=True, slots=True)
class CameraFrame:
    """One read-out frame: ``image_dn`` holds the ROI's pixels (full sensor if no ROI)."""

    image_dn: NDArray[np.unsignedinteger]  # uint16 for ADCs of ≤ 16 bits, else uint32
    exposure_s: float  # [s]
    gain_e_per_dn: float  # [e⁻/DN]
    t_mid_ns: int  # [ns] exposure mid-time, loop clock
    roi: Roi
    saturated_px: int  # pixels at the ADC maximum or the full well


class SimulatedCamera:
    """A seeded camera: the same seed and inputs give bit-identical frames."""

    def __init__(
        self,
        model: CameraModel = CameraModel(),
        seed: int | np.random.Generator = 0,
        prefetch_noise: bool = True,
    ) -> None:
        self.model = model
        self.prefetch_noise = prefetch_noise
        # The next frame's (normal, uniform) deviates: a Future while being drawn, the
        # arrays once unpickled.
        self._next_z: Future[_Deviates] | _Deviates | None = None
        root = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        fixed, self._rng = root.spawn(2)
        cam = model.intrinsics
        shape = (cam.height_px, cam.width_px)
        self._hot_e_s = np.where(
            fixed.random(shape) < model.hot_pixel_fraction, model.hot_pixel_dark_e_s, 0.0
        )
        self._dark_e_s = (model.dark_current_e_s + self._hot_e_s).astype(np.float32)
        self._dist_maps = self._distortion_maps(cam) if any(cam.distortion) else None

    @staticmethod
    def _distortion_maps(cam: CameraIntrinsics) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        u, v = np.meshgrid(
            np.arange(cam.width_px, dtype=np.float64), np.arange(cam.height_px, dtype=np.float64)
        )
        pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        ideal = cv2.undistortPoints(pts, cam.K, np.asarray(cam.distortion), P=cam.K).reshape(
            cam.height_px, cam.width_px, 2
        )
        return ideal[..., 0].astype(np.float32), ideal[..., 1].astype(np.float32)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        if isinstance(self._next_z, Future):
            state["_next_z"] = self._next_z.result()  # keep the stream: the draw is made
        return state

    def _draw_deviates(self, shape: tuple[int, ...], dtype: type) -> _Deviates:
        # Always both arrays, in this order: the stream does not depend on the image.
        return self._rng.standard_normal(shape, dtype=dtype), self._rng.random(shape)

    def _deviates(self, shape: tuple[int, ...], dtype: type) -> _Deviates:
        """This frame's standard normal (``dtype``) and uniform (float64) deviates: the
        prefetched ones, or drawn now (also when the prefetched ones have another shape,
        e.g. a new ROI; they are then spent)."""
        pending, self._next_z = self._next_z, None
        if pending is not None:
            z, u = pending.result() if isinstance(pending, Future) else pending
            if z.shape == shape and z.dtype == dtype:
                return z, u
        return self._draw_deviates(shape, dtype)

    def _prefetch(self, shape: tuple[int, ...], dtype: type) -> None:
        # Submitted after this frame's draw, collected before the next frame's: the
        # generator is never used by two threads at once.
        if self.prefetch_noise:
            self._next_z = _NOISE_POOL.submit(self._draw_deviates, shape, dtype)

    @property
    def hot_pixel_mask(self) -> NDArray[np.bool_]:
        return self._hot_e_s > 0

    def _check_radiance(self, radiance: NDArray[np.floating]) -> NDArray[np.float32]:
        cam = self.model.intrinsics
        arr = np.asarray(radiance)
        if arr.shape != (cam.height_px, cam.width_px) or arr.dtype.kind != "f":
            raise CameraInputError(
                f"the camera expected a float radiance image of shape ({cam.height_px}, "
                f"{cam.width_px}) [W m⁻² sr⁻¹ nm⁻¹]; got shape {arr.shape}, dtype {arr.dtype}"
            )
        lo, hi = (float(arr.min()), float(arr.max())) if arr.size else (0.0, 0.0)
        # Two reductions find a NaN (it propagates), an infinity or a negative pixel; the
        # full census is taken only to word the error.
        if not (math.isfinite(lo) and math.isfinite(hi) and lo >= 0.0):
            finite = np.isfinite(arr)
            lowest = float(arr[finite].min()) if finite.any() else float("nan")
            raise CameraInputError(
                f"the camera expected finite, non-negative radiance; got min {lowest:.3g}, "
                f"{int(np.count_nonzero(~finite))} non-finite pixels"
            )
        return np.asarray(arr, dtype=np.float32)

    def optical_image(
        self,
        radiance: NDArray[np.floating],
        exposure_s: float,
        omega_CN_C_rad_s: NDArray[np.float64],
    ) -> NDArray[np.float32]:
        """Focal-plane radiance after smear, distortion and PSF [W m⁻² sr⁻¹ nm⁻¹]."""
        img = self._check_radiance(radiance)
        img = self.smear(img, exposure_s, np.asarray(omega_CN_C_rad_s, dtype=np.float64))
        if self._dist_maps is not None:
            img = cv2.remap(
                img, *self._dist_maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
            )
        m = self.model
        if m.psf_kernel is not None:
            k = np.asarray(m.psf_kernel, dtype=np.float32)
            img = cv2.filter2D(img, -1, k / k.sum(), borderType=cv2.BORDER_REPLICATE)
        elif m.psf_sigma_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), m.psf_sigma_px, borderType=cv2.BORDER_REPLICATE)
        return img

    def smear(
        self, img: NDArray[np.float32], exposure_s: float, omega: NDArray[np.float64]
    ) -> NDArray[np.float32]:
        cam = self.model.intrinsics
        smear_px = float(np.linalg.norm(omega)) * exposure_s * cam.fx_px
        n = min(max(math.ceil(smear_px / 0.25), 1), _MAX_SMEAR_STEPS)
        if smear_px < 1e-3:
            return img
        K, Kinv = cam.K, np.linalg.inv(cam.K)
        src = np.ascontiguousarray(img, dtype=np.float32)
        acc: NDArray[np.float32] | None = None
        buf = np.empty_like(src)
        for tau in (np.arange(n) + 0.5) / n * exposure_s - 0.5 * exposure_s:
            # dst(x) = src(M x): a pixel at τ sees the mid-exposure direction R(+ωτ)·K⁻¹x.
            M = K @ Rotation.from_rotvec(omega * tau).as_matrix() @ Kinv
            out = buf if acc is not None else np.empty_like(src)
            cv2.warpPerspective(
                src,
                M,
                (cam.width_px, cam.height_px),
                dst=out,
                flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                borderMode=cv2.BORDER_REPLICATE,
            )
            if acc is None:
                acc = out  # 0 + x = x: the first warp is the sum so far, bit for bit
            else:
                acc += out
        assert acc is not None
        acc /= n
        return acc

    def expose(
        self,
        radiance: NDArray[np.floating],
        exposure_s: float,
        t_mid_ns: int = 0,
        omega_CN_C_rad_s: NDArray[np.float64] | tuple[float, float, float] = (0.0, 0.0, 0.0),
        roi: Roi | None = None,
    ) -> CameraFrame:
        """Expose the ideal (pinhole) radiance image for ``exposure_s`` and read it out."""
        m, cam = self.model, self.model.intrinsics
        if not (math.isfinite(exposure_s) and exposure_s > 0):
            raise CameraInputError(
                f"the camera expected a positive exposure [s]; got {exposure_s!r}"
            )
        roi = (roi or Roi(0, 0, cam.width_px, cam.height_px)).check_inside(
            cam.width_px, cam.height_px
        )
        optical = roi.crop(self.optical_image(radiance, exposure_s, np.asarray(omega_CN_C_rad_s)))
        # float32 holds every code of an ADC of ≤ 16 bits exactly (24-bit mantissa) and the
        # electrons to 6e-8 relative, far below their shot noise; wider ADCs get float64.
        ft = np.float32 if cam.adc_bits <= 16 else np.float64
        e, well_px = self._electrons(
            optical.astype(ft, copy=False), roi.crop(self._dark_e_s), exposure_s
        )
        dn = np.rint(e * ft(1.0 / m.gain_e_per_dn) + ft(m.bias_dn))
        dn = np.clip(dn, 0, m.adc_max_dn, out=dn)
        dtype = np.uint16 if cam.adc_bits <= 16 else np.uint32
        full = dn >= m.adc_max_dn
        saturated = int(np.count_nonzero(full)) + int(np.count_nonzero(~full.reshape(-1)[well_px]))
        return CameraFrame(
            dn.astype(dtype), float(exposure_s), m.gain_e_per_dn, int(t_mid_ns), roi, saturated
        )

    def _electrons(
        self, optical: NDArray[np.floating], dark_e_s: NDArray[np.float32], exposure_s: float
    ) -> tuple[NDArray[np.floating], NDArray[np.intp]]:
        """Read-out electrons (shot, dark, full well, read noise; ``optical``'s dtype) and
        the flat indices of the pixels that reached the full well."""
        m = self.model
        ft = optical.dtype.type
        mean_e = optical * ft(m.electrons_per_radiance_s * exposure_s)
        mean_e += dark_e_s * ft(exposure_s)
        z, u = self._deviates(mean_e.shape, ft)
        self._prefetch(mean_e.shape, ft)
        e = shot_and_read_noise_e(mean_e, m.read_noise_e, z)
        fw_limit = m.full_well_e - _FULL_WELL_MARGIN_SIGMA * math.sqrt(m.full_well_e)
        flat = mean_e.reshape(-1)
        exact = np.flatnonzero((flat < m.normal_shot_noise_min_e) | (flat > fw_limit))
        if exact.size == 0:
            return e, exact
        # A pixel's z went into the normal path or, here, into its read noise; never both.
        lam, u_exact = flat[exact].astype(np.float64), u.reshape(-1)[exact]
        # 40σ above the full well P(Poisson < full well) < 1e-300: full, without a draw
        # (the inversion costs ~0.1 ms a pixel at 10⁸ e⁻).
        overflow = lam > m.full_well_e + _FULL_WELL_SURE_SIGMA * math.sqrt(m.full_well_e)
        if overflow.any():
            n = np.full(lam.shape, m.full_well_e)
            draw = np.flatnonzero(~overflow)
            n[draw] = poisson_quantile(lam[draw], u_exact[draw])
        else:
            n = poisson_quantile(lam, u_exact)
        well_px = exact[n >= m.full_well_e]
        n = np.minimum(n, m.full_well_e)
        n += m.read_noise_e * z.reshape(-1)[exact].astype(np.float64)
        e.reshape(-1)[exact] = n
        return e, well_px
