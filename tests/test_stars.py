"""Tests of renderer.stars: the Hipparcos parse and cache, apparent directions, pixels."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import astropy.units as u
import cv2
import numpy as np
import pytest
from astropy.coordinates import SkyCoord
from astropy.time import Time
from skyfield.constants import AU_KM, C_AUDAY, DAY_S
from skyfield.relativity import add_aberration

from renderer import stars
from renderer.radiometry import C_LIGHT_KM_S, vmag_to_irradiance_W_m2_nm
from renderer.scene import CameraPose, Effects, Scene, StarField
from renderer.stars import (
    CatalogueError,
    StarCatalogue,
    aberrate,
    apparent_directions_N,
    hipparcos,
    hp_to_v,
    load_hipparcos,
    parse_hip2,
    project_stars,
)

ARCSEC = math.pi / (180.0 * 3600.0)  # [rad]
MAS = ARCSEC / 1000.0
PX_TOL = 0.01  # [px] the star-position budget

# V of bright stars from the Bright Star Catalogue, 5th revised ed. (Hoffleit & Warren 1991),
# used to fit renderer.stars._HP_MINUS_V_COEFFS (HIP: V).
_HP_FIT_STARS = {
    65474: 0.98, 49669: 1.35, 102098: 1.25, 97649: 0.77, 37279: 0.38, 24608: 0.08,
    37826: 1.14, 69673: -0.04, 21421: 0.85, 24436: 0.12, 113368: 1.16, 25336: 1.64,
    26311: 1.70, 54061: 1.79, 62956: 1.77, 15863: 1.79, 9884: 2.00, 72607: 2.08,
    79672: 5.50, 104214: 5.21, 36850: 1.58, 3419: 2.04, 746: 2.27, 677: 2.06,
    7588: 0.46, 68702: 0.61, 60718: 0.77,
}  # fmt: skip


@pytest.fixture(scope="module")
def catalogue() -> StarCatalogue:
    return hipparcos()


def _hms(h: float, m: float, s: float) -> float:
    return math.radians(15.0 * (h + m / 60.0 + s / 3600.0))


def _dms(sign: int, d: float, m: float, s: float) -> float:
    return sign * math.radians(d + m / 60.0 + s / 3600.0)


# --------------------------------------------------------------------------- parse


@pytest.mark.parametrize(
    ("hip", "ra_rad", "dec_rad", "vmag", "vmag_tol"),
    [
        # SIMBAD ICRS J2000 (epoch 2000) positions; BSC5 V. Sirius and Vega: see docstring.
        (32349, _hms(6, 45, 8.91728), _dms(-1, 16, 42, 58.0171), -1.46, 0.40),
        (91262, _hms(18, 36, 56.33635), _dms(+1, 38, 47, 1.2802), 0.03, 0.10),
        (11767, _hms(2, 31, 49.09456), _dms(+1, 89, 15, 50.7923), 2.02, 0.10),
    ],
    ids=["Sirius", "Vega", "Polaris"],
)
def test_known_stars_against_simbad_and_bsc(
    catalogue: StarCatalogue, hip: int, ra_rad: float, dec_rad: float, vmag: float, vmag_tol: float
) -> None:
    """Validation Test Description: Sirius, Vega and Polaris as parsed from hip2.dat and
    moved to J2000.0 lie within 2 mas of their SIMBAD ICRS J2000 positions (themselves from
    the same Hipparcos solution, moved rigorously with radial velocity), and their V from
    Hp and B−V is within 0.1 mag of the Bright Star Catalogue V. Sirius is allowed 0.4 mag:
    its Hipparcos Hp (−1.09) is 0.37 mag fainter than its V would imply (the photometry of
    the very brightest stars), a known limitation stated in renderer.stars."""
    i = catalogue.index_of(hip)
    u_N = stars.space_motion_directions_N(catalogue.subset(np.array([i])), 2000.0)[0]
    cd = math.cos(dec_rad)
    ref = np.array([cd * math.cos(ra_rad), cd * math.sin(ra_rad), math.sin(dec_rad)])
    sep_rad = math.atan2(np.linalg.norm(np.cross(u_N, ref)), float(u_N @ ref))
    assert sep_rad < 2 * MAS
    assert abs(catalogue.vmag[i] - vmag) < vmag_tol


def test_brightest_stars_in_v_order(catalogue: StarCatalogue) -> None:
    """Validation Test Description: the two brightest catalogue stars in V are Sirius then
    Canopus (HIP 30438), as in every V catalogue (BSC5: −1.46, −0.72)."""
    order = np.argsort(catalogue.vmag)
    assert list(catalogue.hip_id[order[:2]]) == [32349, 30438]


def test_vmag_against_bright_star_catalogue(catalogue: StarCatalogue) -> None:
    """Validation Test Description: V from Hp and B−V against the Bright Star Catalogue V of
    the 27 fit stars: rms ≤ 0.025 mag and every star within 0.09 mag (the accuracy stated
    in renderer.stars.hp_to_v)."""
    rows = [catalogue.index_of(h) for h in _HP_FIT_STARS]
    resid = catalogue.vmag[rows] - np.array(list(_HP_FIT_STARS.values()))
    assert math.sqrt(float(np.mean(resid**2))) <= 0.025
    assert float(np.max(np.abs(resid))) <= 0.09


def test_catalogue_completeness(catalogue: StarCatalogue) -> None:
    """Validation Test Description: the parse keeps all 117 955 records of I/311 (its ReadMe's
    record count), with RA in [0, 2π), Dec in [−π/2, π/2], HIP numbers 1…120 404."""
    assert len(catalogue) == 117_955
    assert np.all((catalogue.ra_rad >= 0) & (catalogue.ra_rad < 2 * math.pi))
    assert np.all(np.abs(catalogue.dec_rad) <= math.pi / 2)
    assert catalogue.hip_id.min() == 1 and catalogue.hip_id.max() == 120_404
    assert np.all(np.isfinite(catalogue.vmag))


def _excerpt(tmp_path: Path, n: int = 300) -> Path:
    lines = stars._default_source().read_bytes().split(b"\n")[:n]
    path = tmp_path / "hip2_excerpt.dat"
    path.write_bytes(b"\n".join(lines) + b"\n")
    return path


def test_blank_fields_dropped_or_defaulted(tmp_path: Path) -> None:
    """Validation Test Description: a record with a blank RA is dropped; one with a blank
    B−V keeps a finite V equal to hp_to_v at the solar colour 0.65; one with a blank
    proper motion reads it as 0 (the documented handling of bad rows)."""
    src = _excerpt(tmp_path, 5)
    lines = src.read_bytes().split(b"\n")
    rec = [bytearray(ln) for ln in lines[:5]]
    rec[1][15:28] = b" " * 13  # RArad of record 2
    rec[2][152:158] = b" " * 6  # B-V of record 3
    rec[3][51:59] = b" " * 8  # pmRA of record 4
    src.write_bytes(b"\n".join(bytes(r) for r in rec) + b"\n")
    cat = parse_hip2(src)
    assert list(cat.hip_id) == [1, 3, 4, 5]
    assert np.isnan(cat.b_v_mag[1]) and cat.vmag[1] == pytest.approx(hp_to_v(cat.hp_mag[1], 0.65))
    assert cat.pm_ra_cosdec_mas_yr[2] == 0.0


def test_unreadable_number_drops_only_its_star(tmp_path: Path) -> None:
    """Validation Test Description: garbage in one record's Hp drops that record alone."""
    src = _excerpt(tmp_path, 4)
    rec = [bytearray(ln) for ln in src.read_bytes().split(b"\n")[:4]]
    rec[2][129:136] = b"garbage"
    src.write_bytes(b"\n".join(bytes(r) for r in rec) + b"\n")
    assert list(parse_hip2(src).hip_id) == [1, 2, 4]


def test_wrong_record_length_is_named(tmp_path: Path) -> None:
    """Validation Test Description: a record of the wrong length raises CatalogueError naming
    the line and its length."""
    src = _excerpt(tmp_path, 3)
    lines = src.read_bytes().split(b"\n")
    lines[1] = lines[1][:200]
    src.write_bytes(b"\n".join(lines))
    with pytest.raises(CatalogueError, match=r"line 2 has 200 bytes"):
        parse_hip2(src)


def test_missing_newline_is_named(tmp_path: Path) -> None:
    """Validation Test Description: records of the right total size but a byte where the
    newline belongs raise CatalogueError with the byte offset."""
    src = _excerpt(tmp_path, 3)
    raw = bytearray(src.read_bytes())
    raw[276] = ord("X")  # the total length stays a whole number of records
    src.write_bytes(bytes(raw))
    with pytest.raises(CatalogueError, match=r"newline at byte offset 276"):
        parse_hip2(src)


def test_empty_file_is_refused(tmp_path: Path) -> None:
    """Validation Test Description: an empty catalogue file is a CatalogueError saying so."""
    src = tmp_path / "empty.dat"
    src.write_bytes(b"")
    with pytest.raises(CatalogueError, match="it is empty"):
        parse_hip2(src)


# --------------------------------------------------------------------------- cache


def _assert_same(a: StarCatalogue, b: StarCatalogue) -> None:
    for name in stars._array_fields():
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert getattr(a, name).dtype == getattr(b, name).dtype


def test_cache_reused_and_identical(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Validation Test Description: the second load reads the cache (the parser is not
    called again) and returns arrays identical, bit for bit and dtype, to the parse."""
    src = _excerpt(tmp_path)
    first = load_hipparcos(src, tmp_path / "cache")
    assert (tmp_path / "cache" / "hip2.npz").is_file()

    def refuse(path: object) -> StarCatalogue:
        raise AssertionError("the cache should have been used")

    monkeypatch.setattr(stars, "parse_hip2", refuse)
    _assert_same(first, load_hipparcos(src, tmp_path / "cache"))


@pytest.mark.parametrize("damage", ["flip-bytes", "truncate", "garbage", "tampered-array"])
def test_corrupted_cache_rebuilt(tmp_path: Path, damage: str) -> None:
    """Validation Test Description: a cache damaged four ways (flipped bytes, truncated,
    not a zip, a valid zip whose V array was altered behind its SHA-256) is detected,
    re-parsed from the source, rewritten, and gives the same arrays as a fresh parse."""
    src = _excerpt(tmp_path)
    cache = tmp_path / "cache"
    reference = parse_hip2(src)
    load_hipparcos(src, cache)
    path = cache / "hip2.npz"
    raw = bytearray(path.read_bytes())
    if damage == "flip-bytes":
        mid = len(raw) // 2
        raw[mid : mid + 64] = bytes(255 - b for b in raw[mid : mid + 64])
        path.write_bytes(bytes(raw))
    elif damage == "truncate":
        path.write_bytes(bytes(raw[: len(raw) // 3]))
    elif damage == "garbage":
        path.write_bytes(b"not a zip file")
    else:
        with np.load(path) as npz:
            content = {k: npz[k] for k in npz.files}
        content["vmag"] = content["vmag"] + 1.0
        np.savez(path, **content)
    _assert_same(reference, load_hipparcos(src, cache))
    assert stars._read_cache(path, stars._source_key(src)) is not None  # rewritten, valid


def test_stale_cache_rebuilt(tmp_path: Path) -> None:
    """Validation Test Description: after the source changes (fewer records), the cache made
    from the old source is not used: the load returns the new source's stars."""
    src = _excerpt(tmp_path, 300)
    cache = tmp_path / "cache"
    assert len(load_hipparcos(src, cache)) == 300
    lines = src.read_bytes().split(b"\n")[:100]
    src.write_bytes(b"\n".join(lines) + b"\n")
    assert len(load_hipparcos(src, cache)) == 100


def test_cache_dir_from_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Validation Test Description: COMET_HIL_CACHE wins; else $XDG_CACHE_HOME/comet-hil;
    else ~/.cache/comet-hil (the XDG base-directory default)."""
    monkeypatch.setenv("COMET_HIL_CACHE", str(tmp_path / "explicit"))
    assert stars.cache_dir() == tmp_path / "explicit"
    monkeypatch.delenv("COMET_HIL_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert stars.cache_dir() == tmp_path / "xdg" / "comet-hil"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert stars.cache_dir() == tmp_path / "home" / ".cache" / "comet-hil"


def test_unwritable_cache_still_loads(tmp_path: Path) -> None:
    """Validation Test Description: a cache path that cannot be created (a file stands where
    the directory should be) does not stop the load: the parse is returned."""
    src = _excerpt(tmp_path, 10)
    blocker = tmp_path / "blocker"
    blocker.write_text("a file, not a directory")
    _assert_same(parse_hip2(src), load_hipparcos(src, blocker / "cache"))


# --------------------------------------------------------------------------- astrometry


def _astropy_space_motion(cat: StarCatalogue, epoch_jyear: float) -> np.ndarray:
    """Directions at the epoch from astropy's apply_space_motion (ERFA starpm), zero radial
    velocity. Each star is put at the distance where its proper motion is 10 km/s: ERFA
    caps speeds at 0.1 c, and its light-time term (absent in our model, ∝ speed) is then
    below 0.02 mas for Barnard's star over 70 years."""
    n = len(cat)
    pm_arcsec_yr = np.hypot(cat.pm_ra_cosdec_mas_yr, cat.pm_dec_mas_yr) / 1000.0
    distance_pc = 10.0 / (4.740_47 * np.maximum(pm_arcsec_yr, 1e-3))
    coord = SkyCoord(
        ra=cat.ra_rad * u.rad,
        dec=cat.dec_rad * u.rad,
        distance=distance_pc * u.pc,
        pm_ra_cosdec=cat.pm_ra_cosdec_mas_yr * u.mas / u.yr,
        pm_dec=cat.pm_dec_mas_yr * u.mas / u.yr,
        radial_velocity=np.zeros(n) * u.km / u.s,
        frame="icrs",
        obstime=Time(cat.epoch_jyear, format="jyear", scale="tt"),
    )
    with warnings.catch_warnings():
        # ERFA flags "dubious year" for any epoch past its leap-second table: irrelevant to TT.
        warnings.filterwarnings("ignore", message=".*dubious year.*")
        moved = coord.apply_space_motion(new_obstime=Time(epoch_jyear, format="jyear", scale="tt"))
    xyz = moved.cartesian.xyz.to_value(u.pc).T
    return xyz / np.linalg.norm(xyz, axis=1, keepdims=True)


def _skyfield_aberration(u_N: np.ndarray, v_km_s: np.ndarray) -> np.ndarray:
    """Aberrated directions from skyfield.relativity.add_aberration (NOVAS's formula)."""
    distance_au = 1e9
    position = (u_N * distance_au).T.copy()
    velocity_au_d = (np.asarray(v_km_s) * DAY_S / AU_KM)[:, None]
    add_aberration(position, velocity_au_d, distance_au / C_AUDAY)
    out = position.T
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def test_proper_motion_against_astropy(catalogue: StarCatalogue) -> None:
    """Validation Test Description: directions at J2061.5 of the 500 fastest-moving stars
    (Barnard's star included) agree with astropy's apply_space_motion within 0.1 mas."""
    pm = np.hypot(catalogue.pm_ra_cosdec_mas_yr, catalogue.pm_dec_mas_yr)
    fast = catalogue.subset(np.argsort(-pm)[:500])
    mine = stars.space_motion_directions_N(fast, 2061.5)
    err_rad = np.linalg.norm(mine - _astropy_space_motion(fast, 2061.5), axis=1)
    assert float(err_rad.max()) < 0.1 * MAS


def test_aberration_against_skyfield(catalogue: StarCatalogue) -> None:
    """Validation Test Description: aberrated directions of 2000 stars for a 70 km/s observer
    agree with skyfield.relativity.add_aberration within 0.01 mas."""
    u_N = stars.space_motion_directions_N(catalogue.subset(np.arange(0, 118_000, 59)), 2029.0)
    v = np.array([30.0, -55.0, 31.0]) * 70.0 / math.sqrt(30**2 + 55**2 + 31**2)
    err = np.linalg.norm(aberrate(u_N, v) - _skyfield_aberration(u_N, v), axis=1)
    assert float(err.max()) < 0.01 * MAS


@pytest.mark.parametrize("theta_deg", [0.0, 10.0, 45.0, 90.0, 135.0, 179.0])
def test_aberration_magnitude_against_textbook(theta_deg: float) -> None:
    """Validation Test Description: the displacement towards the apex for a star θ from it
    equals θ − θ', cos θ' = (cos θ + β)/(1 + β cos θ) (special relativity; Explanatory
    Supplement 3rd ed. §7.2.3) within 1e-12 rad, and the first-order β sin θ within β²."""
    beta = 70.0 / C_LIGHT_KM_S
    th = math.radians(theta_deg)
    star = np.array([math.sin(th), 0.0, math.cos(th)])
    moved = aberrate(star[None, :], np.array([0.0, 0.0, 70.0]))[0]
    shift = th - math.atan2(moved[0], moved[2])
    exact = th - math.acos((math.cos(th) + beta) / (1 + beta * math.cos(th)))
    assert shift == pytest.approx(exact, abs=1e-12)
    assert abs(shift - beta * math.sin(th)) <= beta * beta
    assert moved[1] == 0.0 and np.linalg.norm(moved) == pytest.approx(1.0, abs=1e-15)


def test_aberration_refuses_light_speed() -> None:
    """Validation Test Description: an observer at ≥ c is refused with the speed named."""
    with pytest.raises(ValueError, match=r"speed below c, got \|v\| = 350000 km/s"):
        aberrate(np.array([[0.0, 0.0, 1.0]]), np.array([3.5e5, 0.0, 0.0]))


def _scene(boresight_N: np.ndarray, v_km_s: tuple[float, float, float], epoch: float) -> Scene:
    b = boresight_N / np.linalg.norm(boresight_N)
    pose = CameraPose.looking_at(tuple(-1e5 * b), up_N=(0.3, 0.4, 0.866), v_CN_N_km_s=v_km_s)
    return Scene(pose=pose, stars=StarField(mag_limit=8.0, epoch_jyear=epoch))


_POINTINGS = [
    # (boresight in N, camera velocity [km/s], epoch): Orion's belt, the pole, the Galactic
    # centre, Sirius, and an arbitrary direction; 70 km/s along, across and against them.
    (np.array([0.08, 0.99, -0.02]), (0.0, 70.0, 0.0), 2029.0),
    (np.array([0.01, 0.02, 1.0]), (70.0, 0.0, 0.0), 2031.5),
    (np.array([-0.055, -0.873, -0.484]), (-40.4, 40.4, -40.4), 2029.0),
    (np.array([-0.187, 0.939, -0.287]), (0.0, 0.0, -70.0), 2061.5),
    (np.array([0.6, -0.3, 0.742]), (-42.0, 21.0, -51.94), 2029.0),
]


@pytest.mark.parametrize(("boresight", "v", "epoch"), _POINTINGS)
def test_star_pixels_against_astropy_skyfield_opencv(
    catalogue: StarCatalogue, boresight: np.ndarray, v: tuple[float, float, float], epoch: float
) -> None:
    """Validation Test Description: star pixel positions of project_stars against an
    independent chain — proper motion by astropy's apply_space_motion, aberration by
    skyfield's add_aberration, projection by cv2.projectPoints with the scene's K and
    dcm_CN — agree within 0.01 px, and both select the same stars in the field."""
    scene = _scene(boresight, v, epoch)
    got = project_stars(scene, catalogue)
    assert len(got) >= 5

    bright = catalogue.brighter_than(8.0)
    u_N = _skyfield_aberration(_astropy_space_motion(bright, epoch), np.asarray(v))
    dcm = scene.pose.dcm_CN
    front = (u_N @ dcm.T)[:, 2] > 0
    rvec, _ = cv2.Rodrigues(dcm)
    px, _ = cv2.projectPoints(u_N[front], rvec, np.zeros(3), scene.camera.K, np.zeros(5))
    px = px.reshape(-1, 2)
    margin = 4 * scene.stars.psf_sigma_px
    w, h = scene.camera.width_px, scene.camera.height_px
    inside = (px[:, 0] >= -0.5 - margin) & (px[:, 0] <= w - 0.5 + margin)
    inside &= (px[:, 1] >= -0.5 - margin) & (px[:, 1] <= h - 0.5 + margin)
    ref_ids = bright.hip_id[front][inside]
    ref_px = px[inside]

    assert sorted(got.hip_id) == sorted(ref_ids)
    order = np.argsort(ref_ids)
    ref_sorted = ref_px[order]
    mine = np.column_stack([got.x_px, got.y_px])[np.argsort(got.hip_id)]
    np.testing.assert_allclose(mine, ref_sorted, rtol=0, atol=PX_TOL)


def test_aberration_moves_stars_by_v_over_c(catalogue: StarCatalogue) -> None:
    """Validation Test Description: with a 70 km/s velocity perpendicular to the boresight,
    every star in the field shifts by (v/c)·f_px ≈ 2.74 px (within 1 %) towards the apex
    relative to the aberration-off render (Effects.aberration = False)."""
    scene = _scene(np.array([1.0, 0.0, 0.0]), (0.0, 70.0, 0.0), 2029.0)
    off = Scene(pose=scene.pose, stars=scene.stars, effects=Effects(aberration=False))
    on_px, off_px = project_stars(scene, catalogue), project_stars(off, catalogue)
    common, i_on, i_off = np.intersect1d(on_px.hip_id, off_px.hip_id, return_indices=True)
    assert common.size >= 5
    shift = np.hypot(on_px.x_px[i_on] - off_px.x_px[i_off], on_px.y_px[i_on] - off_px.y_px[i_off])
    expected = 70.0 / C_LIGHT_KM_S * scene.camera.fx_px
    np.testing.assert_allclose(shift, expected, rtol=0.01)


def test_projected_brightness_and_limits(catalogue: StarCatalogue) -> None:
    """Validation Test Description: every projected star is no fainter than the magnitude
    limit, its irradiance equals radiometry.vmag_to_irradiance_W_m2_nm of its V (exactly),
    its u_C is a unit vector in front of the camera and it projects to its pixel by the
    pinhole equations (1e-9 px)."""
    scene = _scene(np.array([0.08, 0.99, -0.02]), (0.0, 0.0, 0.0), 2029.0)
    got = project_stars(scene, catalogue)
    assert np.all(got.vmag <= scene.stars.mag_limit)
    np.testing.assert_array_equal(got.irradiance_W_m2_nm, vmag_to_irradiance_W_m2_nm(got.vmag))
    np.testing.assert_allclose(np.linalg.norm(got.u_C, axis=1), 1.0, atol=1e-15)
    assert np.all(got.u_C[:, 2] > 0)
    K = scene.camera.K
    x_ref = K[0, 0] * got.u_C[:, 0] / got.u_C[:, 2] + K[0, 2]
    np.testing.assert_allclose(got.x_px, x_ref, rtol=0, atol=1e-9)


def test_apparent_directions_zero_velocity_is_proper_motion_only(catalogue: StarCatalogue) -> None:
    """Validation Test Description: apparent_directions_N with v = 0 equals the proper-motion
    directions exactly (aberration switched off by a zero velocity)."""
    sub = catalogue.subset(np.arange(100))
    np.testing.assert_array_equal(
        apparent_directions_N(sub, 2029.0), stars.space_motion_directions_N(sub, 2029.0)
    )
