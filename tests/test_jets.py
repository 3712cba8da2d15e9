"""Validates renderer.jets (ray ∩ cone) and the jets in renderer.coma against mpmath.

The reference integrates strength · 1[p·â ≥ |p| cos θ] / |p|² along the ray in 40-digit
mpmath, with the cone's wall crossings found independently of the closed form: sign
changes of h(s) = p(s)·â − |p(s)| cos θ on a dense scan (log-spaced about the closest
approach and about any point the test names), refined by bisection. Cases: oblique rays
through a cone, rays along the jet axis towards and away from the nucleus (also against
the textbook ∫ ds/(D ∓ s)² = 1/R − 1/D, 1/D), a camera inside the cone, rays grazing the
cone wall 1e-6 inside and outside, a rotated nucleus with several jets, and random rays.
"""

from __future__ import annotations

import dataclasses

import mpmath as mp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from renderer.coma import coma_i_over_f
from renderer.coma_model import bin_weights, default_coma
from renderer.jets import cone_intervals, jet_axes_N, jet_column_i0
from renderer.phase import phase_function
from renderer.ray_segments import coma_segments, ray_geometry
from renderer.scene import Coma, DustBin, Jets, JetSource, Sun

mp.mp.dps = 40
R_KM = 2.0
REL = 1e-9


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def jet_column_mp(o, d, axis, cos_half: float, R: float, extra_marks=()) -> float:
    """∫ 1[inside the one-sided cone] / |p|² ds from the camera to the sphere R (or ∞)."""
    o_m = [mp.mpf(float(c)) for c in o]
    d_m = [mp.mpf(float(c)) for c in d]
    # Unit in 40 digits: a float64 unit vector is off by ~1e-17, which over s ~ 10⁵ km
    # moves |p|² by ~1e-7 km², visible next to b² at the 1e-8 level.
    nd = mp.sqrt(sum(x * x for x in d_m))
    d_m = [x / nd for x in d_m]
    a_m = [mp.mpf(float(c)) for c in axis]
    na = mp.sqrt(sum(x * x for x in a_m))
    a_m = [x / na for x in a_m]
    c = mp.mpf(cos_half)

    def p(s):
        return [o_m[i] + s * d_m[i] for i in range(3)]

    def h(s):
        q = p(s)
        return sum(q[i] * a_m[i] for i in range(3)) - c * mp.sqrt(sum(x * x for x in q))

    t0 = sum(o_m[i] * d_m[i] for i in range(3))
    oo = sum(x * x for x in o_m)
    s_ca = -t0
    b = mp.sqrt(max(oo - t0 * t0, mp.mpf(0)))
    disc = t0 * t0 - (oo - mp.mpf(R) ** 2)
    s_end = mp.inf
    if disc > 0 and -t0 - mp.sqrt(disc) > 0:
        s_end = -t0 - mp.sqrt(disc)
    far = max(abs(t0), b, mp.mpf(1)) * mp.mpf("1e8")
    end = s_end if s_end != mp.inf else far
    marks = {mp.mpf(0), end}
    for centre in (s_ca, *[mp.mpf(float(m)) for m in extra_marks]):
        for k in np.linspace(-9, 9, 400):
            for sign in (-1, 1):
                marks.add(centre + sign * max(b, mp.mpf(1)) * mp.mpf(10) ** mp.mpf(k))
    grid = sorted(m for m in marks if 0 <= m <= end)
    cuts = [grid[0]]
    for lo, hi in zip(grid[:-1], grid[1:], strict=True):
        if (h(lo) >= 0) != (h(hi) >= 0):
            cuts.append(mp.findroot(h, (lo, hi), solver="bisect"))
    cuts.append(grid[-1])

    def f(s):
        return 1 / sum(x * x for x in p(s))

    total = mp.mpf(0)
    for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
        if hi > lo and h((lo + hi) / 2) >= 0:
            pts = [lo] + sorted(m for m in grid if lo < m < hi)[::20] + [hi]
            total += mp.quad(f, pts)
    if s_end == mp.inf and h(far * 2) >= 0:
        total += mp.quad(f, [far, mp.inf])
    return float(total)


def closed_form(o, d, axis, cos_half: float, R: float = R_KM) -> float:
    o = np.asarray(o, dtype=np.float64)
    d = _unit(d).reshape(1, 3)
    g = ray_geometry(o, d, np.array([1.0, 0.0, 0.0]))
    x_a, x_z = coma_segments(g, R)
    return float(jet_column_i0(o, d, x_a, x_z, np.reshape(axis, (1, 3)), np.array([cos_half]))[0])


AXIS = _unit([0.3, -0.5, 0.8])
COS = float(np.cos(np.radians(15.0)))


def _perp(a: np.ndarray) -> np.ndarray:
    return _unit(np.cross(a, [1.0, 0.0, 0.0]))


def oblique_rays() -> list[tuple[str, np.ndarray, np.ndarray]]:
    e = _perp(AXIS)
    cases = []
    for dist in (1e5, 1e3, 30.0):
        o = dist * _unit(e + 0.2 * AXIS)
        target = 40.0 * AXIS  # through the cone, 40 km out along its axis
        cases.append((f"oblique from {dist:g} km", o, _unit(target - o)))
    o = 50.0 * AXIS + 5.0 * e  # inside the cone (tan 15° · 50 = 13.4 > 5)
    cases.append(("from inside the cone, across", o, _unit(-e + 0.1 * AXIS)))
    cases.append(("from inside the cone, inwards", o, _unit(-AXIS + 0.05 * e)))
    return cases


@pytest.mark.parametrize("case", oblique_rays(), ids=lambda c: c[0])
def test_jet_column_against_mpmath(case) -> None:
    """Validation Test Description: the closed-form jet column (ray ∩ cone intervals cut
    to the coma segments, I0 of each) equals a 40-digit mpmath quadrature of the cone
    indicator / r² with independently found wall crossings, to 1e-9 relative, for oblique
    rays from 10⁵, 10³ and 30 km and rays starting inside the cone."""
    _, o, d = case
    ref = jet_column_mp(o, d, AXIS, COS, R_KM)
    got = closed_form(o, d, AXIS, COS)
    assert ref > 0
    assert abs(got - ref) <= REL * ref


@pytest.mark.parametrize("dist", [1e5, 1e3, 10.0])
def test_ray_along_the_axis(dist: float) -> None:
    """Validation Test Description: a camera on the jet axis at distance D looking at the
    nucleus sees the jet over the whole ray, ∫₀^{D−R} ds/(D − s)² = 1/R − 1/D; looking
    away from it, ∫₀^∞ ds/(D + s)² = 1/D (textbook closed forms), to 1e-12 relative; and
    a ray parallel to the axis 0.1 km off it matches mpmath to 1e-9."""
    o = dist * AXIS
    assert closed_form(o, -AXIS, AXIS, COS) == pytest.approx(1 / R_KM - 1 / dist, rel=1e-12)
    assert closed_form(o, AXIS, AXIS, COS) == pytest.approx(1 / dist, rel=1e-12)
    off = o + 0.1 * _perp(AXIS)
    ref = jet_column_mp(off, -AXIS, AXIS, COS, R_KM)
    assert abs(closed_form(off, -AXIS, AXIS, COS) - ref) <= REL * ref


@pytest.mark.parametrize("eps", [1e-6, -1e-6, 0.0])
def test_ray_grazing_the_cone_wall(eps: float) -> None:
    """Validation Test Description: a ray tangent to the cone wall along a generator at
    30 km, moved 1e-6 (relative) into the cone, out of it, or left tangent: finite, and
    equal to mpmath (scan refined about the tangent point) to 1e-9 of the column of the
    same ray over one nucleus-distance (so the sliver's absolute error is bounded); zero
    outside."""
    e = _perp(AXIS)
    sin = np.sqrt(1 - COS * COS)
    gen = _unit(COS * AXIS + sin * e)  # a generator of the cone
    wall_n = _unit(-sin * AXIS + COS * e)  # outward normal of the wall along it
    tangent = _unit(np.cross(gen, wall_n))  # in the tangent plane, across the generator
    touch = 30.0 * gen
    o = touch - 1e3 * tangent - eps * 30.0 * wall_n
    got = closed_form(o, tangent, AXIS, COS)
    assert np.isfinite(got)
    ref = jet_column_mp(o, tangent, AXIS, COS, R_KM, extra_marks=(1e3,))
    assert abs(got - ref) <= REL * (1 / 30.0)
    if eps < 0:
        assert got == 0.0
    if eps > 0:
        assert got > 0.0


def test_cone_intervals_degenerate_rays() -> None:
    """Validation Test Description: degenerate rays by hand geometry: a ray through the
    apex inside the cone's angle is inside for x ≥ 0 only (forward nappe), outside the
    angle nowhere; a ray parallel to the wall (A = 0) has one finite end, from the
    linear root x = −C/(2B)."""
    c = COS
    lo1, hi1, lo2, hi2 = cone_intervals(np.array([0.0, 0.0]), np.array([0.0, 0.0]),
                                        np.array([1.0, 0.5]), c)
    assert (lo1[0], hi1[0]) == (0.0, np.inf) and not hi2[0] > lo2[0]
    assert not hi1[1] > lo1[1] and not hi2[1] > lo2[1]
    # Parallel to the wall: β = c; offset b with α = b·sinθ·… chosen so the ray enters.
    b, alpha = 1.0, 0.5
    lo1, hi1, lo2, hi2 = cone_intervals(np.array([b]), np.array([alpha]), np.array([c]), c)
    x_lin = -((alpha - c * b) * (alpha + c * b)) / (2 * alpha * c)
    ends = [v for v in (lo1[0], hi1[0], lo2[0], hi2[0]) if np.isfinite(v)]
    assert ends and min(abs(v - x_lin) for v in ends) <= 1e-12 * abs(x_lin)


def test_rotated_nucleus_several_jets_in_coma_i_over_f() -> None:
    """Validation Test Description: coma_i_over_f with two jets on a rotated nucleus
    (q_PN) minus the jet-free I/F equals Φ(α) · strength · W0 · Σ_jets mpmath column
    (axes from lat/lon turned to N with scipy Rotation, independently of jet_axes_N), to
    1e-9 relative, for a multi-bin coma with K1, K2 ≠ 0 (the jet term has no K factor)."""
    q_PN = Rotation.from_euler("zyx", [40.0, -20.0, 65.0], degrees=True).as_quat()
    dcm_PN = Rotation.from_quat(q_PN).as_matrix()
    sources = (JetSource(lat_deg=35.0, lon_deg=20.0, half_angle_deg=20.0),
               JetSource(lat_deg=-50.0, lon_deg=200.0, half_angle_deg=10.0))
    jets = Jets(strength=10.0, sources=sources)
    coma = default_coma()
    sun = Sun(s_hat_N=(0.6, 0.8, 0.0))
    axes = []
    for s in sources:
        lat, lon = np.radians(s.lat_deg), np.radians(s.lon_deg)
        a_P = [np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)]
        axes.append(Rotation.from_quat(q_PN).inv().apply(a_P))
    np.testing.assert_allclose(jet_axes_N(jets, dcm_PN)[0], axes, atol=1e-15)
    o = np.array([400.0, -150.0, 90.0])
    d = np.stack([_unit(30.0 * axes[0] - o), _unit(25.0 * axes[1] - o), _unit(-o)])
    with_jets = coma_i_over_f(coma, sun, o, d, R_KM, jets=jets, dcm_PN=dcm_PN)
    without = coma_i_over_f(coma, sun, o, d, R_KM)
    w0 = bin_weights(coma)[0]
    phi = phase_function(coma.phase, np.arccos(-(d @ sun.s_hat)))
    for i in range(3):
        col = sum(jet_column_mp(o, d[i], a, np.cos(np.radians(s.half_angle_deg)), R_KM)
                  for a, s in zip(axes, sources, strict=True))
        ref = phi[i] * 10.0 * w0 * col
        assert abs((with_jets[i] - without[i]) - ref) <= REL * max(ref, 1e-30) + 1e-15 * without[i]
    assert with_jets[0] > without[0] and with_jets[1] > without[1]


def test_random_rays_against_mpmath() -> None:
    """Validation Test Description: 8 random rays (seeded) from 50–5000 km aimed within
    100 km of the nucleus, a 25° cone: closed form equals mpmath to 1e-9 relative (or
    1e-12 km⁻¹ absolute where the ray misses the cone); at least 3 of them cross it."""
    rng = np.random.default_rng(7)
    axis = _unit(rng.normal(size=3))
    c = float(np.cos(np.radians(25.0)))
    hits = 0
    for _ in range(8):
        o = _unit(rng.normal(size=3)) * 10 ** rng.uniform(np.log10(50), np.log10(5000))
        d = _unit(rng.normal(scale=100.0, size=3) - o)
        ref = jet_column_mp(o, d, axis, c, R_KM)
        got = closed_form(o, d, axis, c)
        assert abs(got - ref) <= max(REL * ref, 1e-12)
        hits += ref > 0
    assert hits >= 3


def test_strength_zero_or_no_switch_leaves_the_coma() -> None:
    """Validation Test Description: strength 0 (or jets=None) gives exactly the jet-free
    I/F (bitwise), and an inactive coma stays zero with jets on."""
    coma = Coma(bins=(DustBin(radius_um=10.0, C_km_inv=1e9, K1=0.5, K2=0.2),))
    sun = Sun()
    o = np.array([100.0, 5.0, 1.0])
    d = np.stack([_unit(-o), _unit([-1.0, 0.0, 0.0])])
    base = coma_i_over_f(coma, sun, o, d, R_KM)
    zero = coma_i_over_f(coma, sun, o, d, R_KM, jets=Jets(strength=0.0), dcm_PN=np.eye(3))
    np.testing.assert_array_equal(base, zero)
    idle = dataclasses.replace(coma, activity=0.0)
    assert np.all(coma_i_over_f(idle, sun, o, d, R_KM, jets=Jets(strength=5.0)) == 0)
