"""Accuracy of the simulated DPU: star centroids, attitude / lost-in-space, comet CoB, shutter.

Prints tables and writes ``benchmarks/results/dpu_accuracy.json`` (keys
``star_centroid_rms_px_snr50``, ``star_centroid_rms_px_snr10``,
``attitude_cross_boresight_arcsec``, ``attitude_about_boresight_arcsec``,
``lost_in_space_solved`` (of 20), ``cob_error``, ``false_stars_per_frame_grains``,
``lis_success_grains``, ``effect_cost_ms_1024``, plus the details) and
``benchmarks/results/shutter_response.png`` (the auto-shutter over a fly-by).

- Centroids: grids of pixel-integrated Gaussian stars (σ 0.8 px, random sub-pixel phase),
  shot + 10 e⁻ read noise, SNR = F / sqrt(F + 4πσ²σ_read²); RMS of the radial error.
- Attitude: 20 uniformly random pointings of a NAVCAM (5° × 5°, 1024²) over the Hipparcos
  sky rendered to Hp 8.0; the DPU's onboard catalogue is Hp ≤ 7.5 (23 270 stars, 1.2 M
  pairs); each frame is solved lost-in-space from a reset DPU. "Solved" = a valid attitude
  within 60″ of the truth in under 1 s of processing on this machine. Errors are RMS over
  the solved frames, in the camera frame (cross-boresight = |(θx, θy)|, about = |θz|).
- CoB: needs the reference renderer ``renderer.reference.render(scene)``. The coma is one
  10 µm bin with a sunward asymmetry K1 = 0.7, C chosen for Afρ ≈ 100 cm at activity 1;
  the Sun is perpendicular to the line of sight so the asymmetry lies in the image. If the
  renderer is not importable, ``cob_error`` says so and nothing is faked.

- Grains: 20 random pointings at 1000 km and 300 km from an active comet (Afρ 10⁴ cm,
  bins 1 µm … 10 cm) at 70 km/s, 0.2 s exposures; with and without resolved grains sampled
  from the coma model (renderer.grains). False stars = star detections farther than 2 px
  from every rendered star; LIS success as above. Also the cost [ms/frame, 1024²] of the
  tail layer (map refresh, and sampling a cached map) and of the grains layer.

Why the CoB is biased sunward: the DPU's CoB is the intensity-weighted mean over the pixels
above its threshold. A coma brighter on the sunward side (1 + K1 cos θ) pulls that mean
towards the Sun by ~k·R/4 for a 1/ρ coma cut at radius R (k the image-plane asymmetry), so
the bias grows with activity (more coma above threshold) and, in pixels, as the range
shrinks — while the brightest pixel stays on the nucleus once it is resolved.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dpu_interfaces.sim.camera import CameraModel, SimulatedCamera  # noqa: E402
from dpu_interfaces.sim.dpu import make_processor  # noqa: E402
from dpu_interfaces.sim.nso import detect_nsos  # noqa: E402
from dpu_interfaces.sim.shutter import AutoShutter  # noqa: E402
from dpu_interfaces.sim.stars_detect import detect_stars  # noqa: E402
from renderer.scene import NAVCAM, CameraIntrinsics  # noqa: E402
from tests._dpu_starfield import (  # noqa: E402
    add_noise,
    load_hipparcos,
    random_quaternions,
    render_psfs,
    render_star_field,
)

RESULTS = ROOT / "benchmarks" / "results"
ARCSEC = math.pi / 180 / 3600
SIGMA_PSF, READ_E = 0.8, 10.0
CATALOGUE_MAG_LIMIT = 7.5


def centroid_rms_px(snr: float, seed: int, frames: int = 4) -> tuple[float, float]:
    b = 4 * math.pi * SIGMA_PSF**2 * READ_E**2
    flux = 0.5 * (snr**2 + math.sqrt(snr**4 + 4 * snr**2 * b))
    rng = np.random.default_rng(seed)
    errs, found, total = [], 0, 0
    for _ in range(frames):
        g = np.arange(12, 500, 20, dtype=np.float64)
        x, y = (a.ravel() for a in np.meshgrid(g, g))
        x = x + rng.uniform(-0.5, 0.5, x.size)
        y = y + rng.uniform(-0.5, 0.5, y.size)
        img = add_noise(render_psfs((512, 512), x, y, np.full(x.size, flux), SIGMA_PSF), rng)
        det = detect_stars(img, SIGMA_PSF, k_sigma=4.0, gain_e_per_dn=1.0, max_stars=1000)
        d = np.hypot(det.x_px[:, None] - x[None], det.y_px[:, None] - y[None])
        j = np.argmin(d, axis=1)
        dmin = d[np.arange(j.size), j]
        errs.append(dmin[dmin < 2.0])
        found += int(np.unique(j[dmin < 2.0]).size)
        total += x.size
    e = np.concatenate(errs)
    return float(np.sqrt(np.mean(e**2))), found / total


def attitude_benchmark() -> dict:
    t0 = time.perf_counter()
    dpu = make_processor(*load_hipparcos(CATALOGUE_MAG_LIMIT), gain_e_per_dn=1.0, bias_dn=100.0)
    build_s = time.perf_counter() - t0
    rng = np.random.default_rng(20)
    rows = []
    for k, q in enumerate(random_quaternions(20, seed=7)):
        img, xy, _ = render_star_field(q, NAVCAM, rng)
        dpu.reset()
        t = time.perf_counter()
        rep = dpu.process(k, img, 0)
        dt = time.perf_counter() - t
        cross = about = float("nan")
        if rep.q_valid:
            rv = (Rotation.from_quat(rep.q_CN) * Rotation.from_quat(q).inv()).as_rotvec()
            cross, about = math.hypot(rv[0], rv[1]) / ARCSEC, abs(rv[2]) / ARCSEC
        ok = rep.q_valid and math.hypot(cross, about) < 60 and dt < 1.0
        rows.append((k, len(xy), len(rep.stars), dt, cross, about, ok))
    print(f"\nLost-in-space at 20 random pointings (catalogue Hp <= {CATALOGUE_MAG_LIMIT})")
    print(f"{'#':>3} {'in FOV':>6} {'locked':>6} {'time s':>7} {'cross ″':>8} {'about ″':>8}  ok")
    for k, n, m, dt, c, a, ok in rows:
        print(f"{k:3d} {n:6d} {m:6d} {dt:7.3f} {c:8.2f} {a:8.2f}  {ok}")
    good = [r for r in rows if r[6]]
    cross = [r[4] for r in good]
    about = [r[5] for r in good]
    return {
        "attitude_cross_boresight_arcsec": float(np.sqrt(np.mean(np.square(cross)))),
        "attitude_about_boresight_arcsec": float(np.sqrt(np.mean(np.square(about)))),
        "attitude_cross_boresight_max_arcsec": float(np.max(cross)),
        "attitude_about_boresight_max_arcsec": float(np.max(about)),
        "lost_in_space_solved": len(good),
        "lost_in_space_max_time_s": float(max(r[3] for r in rows)),
        "catalogue_mag_limit": CATALOGUE_MAG_LIMIT,
        "catalogue_build_s": build_s,
    }


def _coma_scene(range_km: float, activity: float, camera: CameraIntrinsics):
    from renderer.scene import CameraPose, Coma, Comet, DustBin, Effects, Nucleus, Scene, Sun

    # Afρ = 2π·A·σ·C for a 1/ρ coma (DESIGN.md §4, A = 4p): C for Afρ = 100 cm, p = 0.04.
    sigma_km2 = math.pi * (10e-9) ** 2
    c_km_inv = 1e-3 / (2 * math.pi * 4 * 0.04 * sigma_km2)
    coma = Coma(bins=(DustBin(radius_um=10.0, C_km_inv=c_km_inv, K1=0.7),), activity=activity)
    pose = CameraPose.looking_at((0.0, -range_km, 0.0))
    return Scene(
        pose=pose,
        camera=camera,
        sun=Sun(s_hat_N=(1.0, 0.0, 0.0)),
        comet=Comet(nucleus=Nucleus(radius_km=2.0), coma=coma),
        effects=Effects(stars=False, noise=False),
        name=f"cob_{range_km:g}km_D{activity * 100:g}",
    )


def cob_benchmark() -> dict:
    try:
        from renderer import reference
    except ImportError as err:
        msg = f"not run: renderer.reference is not importable ({err})"
        print(f"\nCoB vs nucleus centre: {msg}")
        return {"status": "not run", "reason": msg}
    camera = NAVCAM.with_size(512, 512)
    model = CameraModel(intrinsics=camera, psf_sigma_px=0.8 * 512 / 1024)
    rows = []
    for range_km in (1e5, 1e4, 1e3):
        for activity in (0.0, 0.5, 1.0, 1.5):
            scene = _coma_scene(range_km, activity, camera)
            out = reference.render(scene)
            radiance = np.asarray(getattr(out, "radiance", out), dtype=np.float64)
            cam = SimulatedCamera(model, seed=1)
            peak = float(radiance.max()) * model.electrons_per_radiance_s
            t_exp = min(0.5 * model.full_well_e / max(peak, 1e-30), 1.0)
            frame = cam.expose(radiance, t_exp)
            nsos, bright = detect_nsos(frame.image_dn, gain_e_per_dn=model.gain_e_per_dn)
            cx, cy = camera.principal_point_px  # the nucleus is on the boresight
            s_C = scene.pose.dcm_CN @ scene.sun.s_hat
            s_img = s_C[:2] / np.linalg.norm(s_C[:2])
            ifov_as = camera.ifov_rad / ARCSEC
            if nsos:
                d = np.array([nsos[0].x_px - cx, nsos[0].y_px - cy])
                err_px, sun_px = float(np.hypot(*d)), float(d @ s_img)
            else:
                err_px = sun_px = float("nan")
            b = np.array([bright.x_px - cx, bright.y_px - cy])
            rows.append(
                {
                    "range_km": range_km,
                    "activity_pct": activity * 100,
                    "cob_error_px": err_px,
                    "cob_error_arcsec": err_px * ifov_as,
                    "cob_sunward_px": sun_px,
                    "brightest_error_px": float(np.hypot(*b)),
                    "exposure_s": t_exp,
                }
            )
    print("\nCoB vs true nucleus centre (512² NAVCAM-equivalent, Sun ⟂ line of sight)")
    head = ("range km", "act %", "CoB px", "CoB ″", "sunward px", "bright px")
    print("{:>9} {:>6} {:>8} {:>8} {:>10} {:>9}".format(*head))
    for r in rows:
        print(
            f"{r['range_km']:9.0f} {r['activity_pct']:6.0f} {r['cob_error_px']:8.3f} "
            f"{r['cob_error_arcsec']:8.2f} {r['cob_sunward_px']:10.3f} "
            f"{r['brightest_error_px']:9.2f}"
        )
    return {"status": "ok", "image_px": 512, "rows": rows}


def shutter_benchmark() -> dict:
    """Auto-shutter over a straight fly-by (10⁵ → 10³ km at 70 km/s, 1 Hz, 1/r² flux)."""
    intr = CameraIntrinsics(width_px=32, height_px=32)
    model = CameraModel(intrinsics=intr, psf_sigma_px=1.0, hot_pixel_fraction=0.0)
    cam, law = SimulatedCamera(model, seed=9), AutoShutter()
    scene = np.zeros((32, 32))
    scene[16, 15] = 1.0
    full = model.adc_max_dn - model.bias_dn
    L0 = 0.5 * full / (0.5 * 0.15 * model.electrons_per_radiance_s / model.gain_e_per_dn)
    times = np.arange(-math.sqrt(1e10 - 1e6) / 70.0, 0.0, 1.0)
    t_s, exp, peaks, sat, bright = 1.0, [], [], [], []
    for time_s in times:
        r_km = math.hypot(1e3, 70.0 * time_s)
        b = (1e5 / r_km) ** 2
        frame = cam.expose(scene * L0 * b, t_s)
        _, bp = detect_nsos(frame.image_dn)
        peak = (bp.value_dn - model.bias_dn) / full
        exp.append(t_s)
        peaks.append(peak)
        sat.append(frame.saturated_px > 0)
        bright.append(b)
        t_s = law.next_exposure_s(t_s, peak)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    ax[0].semilogy(times, bright, label="nucleus brightness (rel.)")
    ax[0].semilogy(times, np.array(exp) / exp[0], label="exposure (rel.)")
    ax[0].legend()
    ax[0].set_ylabel("relative")
    ax[1].plot(times, peaks, ".", ms=2)
    ax[1].axhline(law.target_fraction, color="k", lw=0.5)
    ax[1].set_ylabel("peak / full scale")
    ax[1].set_xlabel("time to closest approach [s]")
    fig.suptitle("Auto-shutter over a 10⁵ → 10³ km fly-by (70 km/s)")
    fig.tight_layout()
    fig.savefig(RESULTS / "shutter_response.png", dpi=120)
    plt.close(fig)
    print(
        f"\nAuto-shutter: {int(np.sum(sat))} saturated frames of {len(sat)}; exposure "
        f"{exp[0]:.3g} s → {exp[-1]:.3g} s; peak after start-up "
        f"{min(peaks[5:]):.2f}..{max(peaks[5:]):.2f} of full scale"
    )
    return {
        "saturated_frames": int(np.sum(sat)),
        "frames": len(sat),
        "exposure_first_s": exp[0],
        "exposure_last_s": exp[-1],
        "peak_fraction_min_after_startup": float(min(peaks[5:])),
        "peak_fraction_max_after_startup": float(max(peaks[5:])),
    }


def grains_benchmark() -> dict:
    """False stars per frame and lost-in-space success with and without grains."""
    sys.path.insert(0, str(ROOT / "tests"))
    from _dpu_grainfield import grain_star_field

    dpu = make_processor(*load_hipparcos(CATALOGUE_MAG_LIMIT), gain_e_per_dn=1.0, bias_dn=100.0)
    false_stars: dict[str, dict[str, float]] = {}
    lis: dict[str, dict[str, float]] = {}
    print("\nGrain contamination (20 pointings, 0.2 s, Afρ 1e4 cm, 70 km/s)")
    print(f"{'range km':>9} {'grains':>7} {'grains/frame':>12} {'false stars/frame':>18} "
          f"{'LIS ok':>7}")
    for range_km in (1000.0, 300.0):
        key = f"{range_km:g}km"
        false_stars[key], lis[key] = {}, {}
        for with_grains in (False, True):
            rng = np.random.default_rng(31)
            n_false, ok, n_grains, per_frame = 0, 0, 0, []
            quats = random_quaternions(20, seed=17)
            for k, q in enumerate(quats):
                img, xy, _, n = grain_star_field(q, range_km, rng, grains=with_grains)
                n_grains += n
                det = detect_stars(img, SIGMA_PSF, 5.0, 1.0)
                if len(det):
                    d = np.hypot(det.x_px[:, None] - xy[None, :, 0],
                                 det.y_px[:, None] - xy[None, :, 1])
                    per_frame.append(int(np.sum(d.min(axis=1) > 2.0)))
                    n_false += per_frame[-1]
                dpu.reset()
                rep = dpu.process(k, img, 0)
                if rep.q_valid:
                    rv = (Rotation.from_quat(rep.q_CN) * Rotation.from_quat(q).inv()).as_rotvec()
                    ok += bool(np.linalg.norm(rv) / ARCSEC < 60)
            label = "with" if with_grains else "without"
            false_stars[key][label] = n_false / len(quats)
            false_stars[key][f"{label}_median"] = float(np.median(per_frame or [0]))
            false_stars[key][f"{label}_max"] = float(max(per_frame or [0]))
            lis[key][label] = ok / len(quats)
            print(f"{range_km:9.0f} {label:>7} {n_grains / len(quats):12.2f} "
                  f"{n_false / len(quats):18.2f} {ok:4d}/{len(quats)}")
    return {"false_stars_per_frame_grains": false_stars, "lis_success_grains": lis}


def effect_cost_benchmark() -> dict:
    """ms/frame at 1024² of the tail layer (refresh, cached) and the grains layer."""
    from renderer.grains import GrainConfig, grain_streaks, render_grains, sample_grains
    from renderer.scene import CameraPose, Coma, Comet, Scene, Sun
    from renderer.tail import TailConfig, tail_map, tail_radiance
    from tests._dpu_grainfield import GRAIN_BINS

    def best_ms(fn, n: int = 3) -> float:
        times = []
        for _ in range(n):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
        return 1e3 * min(times)

    far = Scene(pose=CameraPose.looking_at((0.0, -1e5, 0.0)), sun=Sun(s_hat_N=(1.0, 0, 0)),
                comet=Comet(coma=Coma(bins=GRAIN_BINS)))
    cfg = TailConfig()
    tmap = tail_map(far, cfg)
    near = Scene(pose=CameraPose.looking_at((0.0, -300.0, 0.0), (0.0, -300.0, 1.0),
                                            v_CN_N_km_s=(70.0, 0.0, 0.0)),
                 sun=Sun(s_hat_N=(1.0, 0, 0)), comet=Comet(coma=Coma(bins=GRAIN_BINS)))
    gcfg = GrainConfig(exposure_s=0.01, noise_radiance=3e-7)

    def grains_frame() -> None:
        img = np.zeros((1024, 1024))
        g = sample_grains(near, gcfg, np.random.default_rng(0))
        render_grains(near, grain_streaks(near, g, gcfg), img)

    out = {
        "tail_map_refresh_ms": best_ms(lambda: tail_map(far, cfg), 2),
        "tail_cached_frame_ms": best_ms(lambda: tail_radiance(far, tmap)),
        "grains_frame_ms": best_ms(grains_frame),
        "tail_grid_px": cfg.grid_px,
        "grains_scene": "300 km, 70 km/s, Afρ 1e4 cm, bins to 10 cm, 10 ms exposure",
    }
    print("\nEffect cost at 1024² (reference numpy, this machine)")
    for k, v in out.items():
        print(f"  {k}: {v if isinstance(v, str) else f'{v:.1f}'}")
    return {"effect_cost_ms_1024": out}


def main() -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    r50, f50 = centroid_rms_px(50.0, 1)
    r10, f10 = centroid_rms_px(10.0, 2)
    print("Star centroid RMS (radial), pixel-integrated Gaussian σ 0.8 px")
    print(
        f"  SNR 50: {r50:.4f} px (detected {f50:.1%});  SNR 10: {r10:.4f} px (detected {f10:.1%})"
    )
    result = {"star_centroid_rms_px_snr50": r50, "star_centroid_rms_px_snr10": r10}
    result.update(attitude_benchmark())
    result["cob_error"] = cob_benchmark()
    result["shutter"] = shutter_benchmark()
    result.update(grains_benchmark())
    result.update(effect_cost_benchmark())
    (RESULTS / "dpu_accuracy.json").write_text(json.dumps(result, indent=1))
    print(f"\nwrote {RESULTS / 'dpu_accuracy.json'}")


if __name__ == "__main__":
    main()
