"""Tests of harness.ccsds_oem against the CCSDS 502.0 annex examples and closed forms."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from oem import OrbitEphemerisMessage

from harness.ccsds_oem import CcsdsFileError, read_oem
from harness.scenario import Scenario, TrajectorySettings
from harness.sources import trajectory_source

DATA = Path(__file__).parent / "data" / "ccsds"
MM_KM = 1e-6  # one millimetre [km]
EXAMPLES = [
    "oem_v3_g11.oem",
    "oem_v3_g12_accelerations.oem",
    "oem_v3_g13_covariance.oem",
    "oem_v2_covariance.oem",
]


def _circular_oem(
    path: Path,
    method: str | None,
    degree: int | None,
    step_s: float = 60.0,
    n: int = 21,
    time_system: str = "UTC",
) -> tuple[float, float]:
    """Write an OEM of a circular orbit r = R(cos ωt, sin ωt, 0); returns (R_km, ω_rad_s)."""
    radius, omega = 1000.0, 2 * math.pi / 6000.0
    t = step_s * np.arange(n)
    interp = (
        f"INTERPOLATION = {method}\nINTERPOLATION_DEGREE = {degree}\n" if method else ""
    )
    stop = f"2030-01-01T00:{int(t[-1]) // 60:02d}:{int(t[-1]) % 60:02d}"
    lines = [
        "CCSDS_OEM_VERS = 2.0",
        "CREATION_DATE = 2024-01-01T00:00:00",
        "ORIGINATOR = COMET-HIL",
        "META_START",
        "OBJECT_NAME = PROBE",
        "OBJECT_ID = 2029-001A",
        "CENTER_NAME = 67P/CHURYUMOV-GERASIMENKO",
        "REF_FRAME = EME2000",
        f"TIME_SYSTEM = {time_system}",
        "START_TIME = 2030-01-01T00:00:00",
        f"STOP_TIME = {stop}",
        interp + "META_STOP",
    ]
    for tk in t:
        c, s = math.cos(omega * tk), math.sin(omega * tk)
        epoch = f"2030-01-01T00:{int(tk) // 60:02d}:{int(tk) % 60:02d}"
        lines.append(
            f"{epoch} {radius * c!r} {radius * s!r} 0.0 "
            f"{-radius * omega * s!r} {radius * omega * c!r} 0.0"
        )
    path.write_text("\n".join(lines) + "\n")
    return radius, omega


@pytest.mark.parametrize("name", EXAMPLES)
def test_annex_examples_against_the_oem_package(name: str, tmp_path: Path) -> None:
    """Validation Test Description: each annex example (502.0-B-3 G-11..G-13, and the
    502.0-B-2 data as in the ``oem`` package's samples) parses; every state and covariance
    matrix equals what the independent ``oem`` package (B. Sease) reads, to 1e-12
    relative. ``oem`` 0.4.5 refuses the v3 header keyword MESSAGE_ID, so that line is
    dropped from its copy only."""
    ours = read_oem(DATA / name, max_step_ratio=None)
    text = (DATA / name).read_text().splitlines(keepends=True)
    (tmp_path / name).write_text("".join(x for x in text if not x.startswith("MESSAGE_ID")))
    ref = OrbitEphemerisMessage.open(str(tmp_path / name))
    assert len(ours.segments) == len(list(ref))
    for seg, rseg in zip(ours.segments, ref, strict=True):
        states = list(rseg)
        assert len(states) == len(seg.epochs)
        assert_allclose(seg.r_km, [s.position for s in states], rtol=1e-12)
        assert_allclose(seg.v_km_s, [s.velocity for s in states], rtol=1e-12)
        covs = list(rseg.covariances)
        assert len(covs) == len(seg.covariances)
        for c, rc in zip(seg.covariances, covs, strict=True):
            assert_allclose(c.matrix, rc.matrix, rtol=1e-12)


def test_g11_values_printed_in_the_annex() -> None:
    """Validation Test Description: figure G-11 (two segments around TCM-3) gives the
    values printed in it: metadata, the first and last record of each segment, the
    useable spans in seconds (10 min after the first record; 38 min 55.233 s for the second
    segment) to 1 µs, and a discontinuity between the segments."""
    oem = read_oem(DATA / "oem_v3_g11.oem", max_step_ratio=None)
    assert oem.version == "3.0" and oem.header["ORIGINATOR"] == "NASA/JPL"
    s1, s2 = oem.segments
    assert (s1.center_name, s1.ref_frame, s1.time_system) == ("MARS BARYCENTER", "EME2000", "UTC")
    assert (s1.interpolation, s1.interpolation_degree) == ("HERMITE", 7)
    assert_allclose(s1.r_km[0], [2789.619, -280.045, -1746.755])
    assert_allclose(s1.v_km_s[-1], [-3.28827, -3.66735, 1.63861])
    assert_allclose(s2.r_km[0], [-2432.166, -63.042, 1742.754])
    assert s2.comments == ("This block begins after trajectory correction maneuver TCM-3.",)
    tr = oem.as_trajectory(center="MARS BARYCENTER")
    assert tr.pieces[0].t0_s == pytest.approx(600.0, abs=1e-6)
    t2 = float((s2.time[0] - s1.time[0]).to_value("s"))
    assert tr.pieces[1].t0_s - t2 == pytest.approx(38 * 60 + 55.233, abs=1e-6)
    assert tr.pieces[0].t1_s <= tr.pieces[1].t0_s


def test_g12_accelerations_and_g13_header() -> None:
    """Validation Test Description: G-12's optional accelerations are kept (values as
    printed); G-13's v3 MESSAGE_ID header and two covariance matrices (symmetric, [1,1] and
    [6,6] as printed) are kept."""
    g12 = read_oem(DATA / "oem_v3_g12_accelerations.oem", max_step_ratio=None)
    assert_allclose(g12.segments[0].a_km_s2[0], [0.008, 0.001, -0.159])
    g13 = read_oem(DATA / "oem_v3_g13_covariance.oem", max_step_ratio=None)
    assert g13.header["MESSAGE_ID"] == "OEM 201113719185"
    c0, c1 = g13.segments[0].covariances
    assert c0.frame == "EME2000" and c1.epoch == "2019-12-29T21:00:00"
    assert_allclose(c0.matrix, c0.matrix.T)
    assert c0.matrix[0, 0] == 3.3313494e-04 and c1.matrix[5, 5] == 6.2244443e-10
    assert c0.matrix[0, 5] == -3.0413460e-07


def test_annex_examples_elide_records_so_the_gap_rule_flags_them() -> None:
    """Validation Test Description: the annex examples omit records (10 days after three
    1-minute steps); with the default gap rule that is a gap without a new metadata block
    and is refused naming the record after the gap (G-11 line 22)."""
    with pytest.raises(CcsdsFileError, match=r"oem_v3_g11\.oem:22: a gap of 897960 s"):
        read_oem(DATA / "oem_v3_g11.oem")


def test_too_few_records_for_the_recommended_interpolation() -> None:
    """Validation Test Description: the 502.0-B-2 sample has 3 records but recommends
    Hermite degree 7 (4 nodes); it parses, and interpolating it is refused naming the
    segment's META_START line (7), per 5.2.4.7."""
    oem = read_oem(DATA / "oem_v2_covariance.oem")
    assert len(oem.segments[0].epochs) == 3
    with pytest.raises(CcsdsFileError, match=r"oem_v2_covariance\.oem:7: .* needs at least 4"):
        oem.as_trajectory(center="MARS BARYCENTER")


@pytest.mark.parametrize(
    ("method", "degree", "tol_km"),
    [("HERMITE", 7, MM_KM), ("LAGRANGE", 7, MM_KM), ("HERMITE", 3, 2e-3), (None, None, 2e-3)],
)
def test_interpolation_against_circular_orbit(
    tmp_path: Path, method: str | None, degree: int | None, tol_km: float
) -> None:
    """Validation Test Description: a circular orbit (R = 1000 km, period 6000 s) sampled
    every 60 s; positions and velocities interpolated at the mid-points match the closed
    form R(cos ωt, sin ωt, 0) to 1 mm for degree-7 Hermite and Lagrange, and to the cubic
    Hermite error bound (R (ωh)⁴/384 ≈ 1.2 m, tolerance 2 m) for degree 3 / no keyword."""
    radius, omega = _circular_oem(tmp_path / "c.oem", method, degree)
    tr = read_oem(tmp_path / "c.oem").as_trajectory()
    for tm in 60.0 * np.arange(20) + 30.0:
        r, v = tr.state_at(tm)
        c, s = math.cos(omega * tm), math.sin(omega * tm)
        assert_allclose(r, [radius * c, radius * s, 0.0], atol=tol_km)
        assert_allclose(v, [-radius * omega * s, radius * omega * c, 0.0], atol=tol_km / 30)


def test_linear_interpolation_is_the_chord(tmp_path: Path) -> None:
    """Validation Test Description: INTERPOLATION = LINEAR puts the mid-point on the
    chord: its distance from the centre is R cos(ωh/2) (closed form), to 1e-9 km."""
    radius, omega = _circular_oem(tmp_path / "c.oem", "LINEAR", 1)
    r, _ = read_oem(tmp_path / "c.oem").as_trajectory().state_at(90.0)
    assert float(np.linalg.norm(r)) == pytest.approx(radius * math.cos(omega * 30.0), abs=1e-9)


def test_segments_are_not_interpolated_across(tmp_path: Path) -> None:
    """Validation Test Description: two segments of straight-line motion with a velocity
    change (an impulsive manoeuvre) at the shared endpoint t = 180 s; just before and after,
    states equal the closed forms of each arc to 1 mm (interpolating across the boundary
    would be off by ~km), and the boundary itself takes the later segment."""
    head = (
        "CCSDS_OEM_VERS = 3.0\nCREATION_DATE = 2024-01-01T00:00:00\nORIGINATOR = X\n"
    )
    meta = (
        "META_START\nOBJECT_NAME = P\nOBJECT_ID = 1\nCENTER_NAME = 67P\nREF_FRAME = ICRF\n"
        "TIME_SYSTEM = TDB\nSTART_TIME = {a}\nSTOP_TIME = {b}\nINTERPOLATION = HERMITE\n"
        "INTERPOLATION_DEGREE = 5\nMETA_STOP\n"
    )
    body = [head, meta.format(a="2030-01-01T00:00:00", b="2030-01-01T00:03:00")]
    for k in range(4):
        body.append(f"2030-01-01T00:0{k}:00 {-10000 + 50.0 * 60 * k} 1000 0 50 0 0\n")
    body.append(meta.format(a="2030-01-01T00:03:00", b="2030-01-01T00:06:00"))
    for k in range(3, 7):
        body.append(f"2030-01-01T00:0{k}:00 {-1000 + 60.0 * 60 * (k - 3)} 1000 0 60 0 0\n")
    (tmp_path / "m.oem").write_text("".join(body))
    tr = read_oem(tmp_path / "m.oem").as_trajectory()
    r, v = tr.state_at(179.0)
    assert_allclose(r, [-10000 + 50.0 * 179, 1000, 0], atol=MM_KM)
    assert_allclose(v, [50, 0, 0], atol=MM_KM)
    r, v = tr.state_at(181.0)
    assert_allclose(r, [-1000 + 60.0, 1000, 0], atol=MM_KM)
    _, v = tr.state_at(180.0)
    assert_allclose(v, [60, 0, 0], atol=MM_KM)
    with pytest.raises(ValueError, match="outside every useable segment"):
        tr.state_at(360.5)


def test_time_systems_against_tt_minus_utc(tmp_path: Path) -> None:
    """Validation Test Description: the same orbit tagged in TT, GPS and UTC; with the
    scenario epoch 2030-01-01T00:00:00 UTC, the first record (00:00:00 on its own scale)
    is −(TT−UTC) = −(32.184 s + 37 leap seconds) = −69.184 s for TT (IERS Bulletin C: no
    leap second since 2017), −(TAI−UTC−19 s) = −18 s for GPS, and 0 for UTC, to 1 µs;
    day-of-year epochs (2030-001T…) equal calendar ones."""
    for ts, expect in (("UTC", 0.0), ("TT", -69.184), ("GPS", -18.0)):
        _circular_oem(tmp_path / "t.oem", None, None, time_system=ts)
        tr = read_oem(tmp_path / "t.oem").as_trajectory(epoch="2030-01-01T00:00:00")
        assert tr.t_s[0] == pytest.approx(expect, abs=1e-6)
    text = (tmp_path / "t.oem").read_text().replace("2030-01-01T", "2030-001T")
    (tmp_path / "d.oem").write_text(text)
    tr = read_oem(tmp_path / "d.oem").as_trajectory(epoch="2030-01-01T00:00:00")
    assert tr.t_s[0] == pytest.approx(-18.0, abs=1e-6)


@pytest.mark.parametrize(
    ("name", "pattern"),
    [
        (
            "bad_missing_time_system.oem",
            r"bad_missing_time_system\.oem:11: the metadata block opened at line 4 ends "
            r"without the mandatory keyword TIME_SYSTEM",
        ),
        (
            "bad_nonmonotonic_epochs.oem",
            r"bad_nonmonotonic_epochs\.oem:15: epochs must increase within a segment; "
            r"2030-01-01T00:01:00 does not follow 2030-01-01T00:02:00 \(line 14\)",
        ),
        (
            "bad_gap_without_metadata.oem",
            r"bad_gap_without_metadata\.oem:17: a gap of 3540 s after line 16, .* without a "
            r"new metadata block",
        ),
        (
            "bad_data_after_covariance.oem",
            r"bad_data_after_covariance\.oem:24: ephemeris lines after a covariance block "
            r"need a new META_START",
        ),
    ],
)
def test_bad_input_names_the_line(name: str, pattern: str) -> None:
    """Validation Test Description: each malformed OEM (missing mandatory keyword,
    non-monotonic epochs, a gap without a new metadata block, data after a covariance
    block) is refused with a sentence naming the file, the offending line and the keyword
    or epochs (line numbers counted in the files under tests/data/ccsds/)."""
    with pytest.raises(CcsdsFileError, match=pattern):
        read_oem(DATA / name)


@pytest.mark.parametrize(
    ("edit", "pattern"),
    [
        (("REF_FRAME = EME2000", "REF_FRAME = EME2000\nFOO = 1"), r":9: FOO is not an OEM"),
        (("META_STOP", "INTERPOLATION = SPLINE\nMETA_STOP"), r":12: INTERPOLATION must be"),
        (("META_STOP", "INTERPOLATION = LAGRANGE\nMETA_STOP"),
         r":13: .*\(line 12\) without INTERPOLATION_DEGREE"),
        (("CCSDS_OEM_VERS = 2.0", "CCSDS_OEM_VERS = 4.0"), r":1: CCSDS_OEM_VERS must be"),
        (("ORIGINATOR = COMET-HIL\n", ""), r":3: the header ends without .* ORIGINATOR"),
        (("0.0 70.0 0.0 0.0\n2030-01-01T00:01", "0.0 70.0 0.0\n2030-01-01T00:01"),
         r":13: an ephemeris line holds an epoch and 6 or 9 numbers"),
        (("2030-01-01T00:03:00 0.0", "2030-01-01T00:04:00 0.0"),
         r":16: epoch 2030-01-01T00:04:00 lies outside"),
        (("TIME_SYSTEM = UTC", "TIME_SYSTEM = MET"), r":9: TIME_SYSTEM must be one of"),
        # strict checks the old reader let through
        (("CCSDS_OEM_VERS = 2.0", "COMMENT before the version\nCCSDS_OEM_VERS = 2.0"),
         r":1: an OEM must begin with 'CCSDS_OEM_VERS = x.y', got 'COMMENT"),
        (("TIME_SYSTEM = UTC", "TIME_SYSTEM = utc"),
         r":9: TIME_SYSTEM must be one of .* got 'utc' \(prescribed values are upper case\)"),
        (("META_STOP", "INTERPOLATION = hermite\nINTERPOLATION_DEGREE = 3\nMETA_STOP"),
         r":12: INTERPOLATION must be one of .* \(prescribed values are upper case\)"),
        (("REF_FRAME = EME2000", "REF_FRAME = eme2000"), r":8: REF_FRAME 'eme2000' must be upper"),
        (("00:03:00 0.0 1000.0 0.0 70.0 0.0 0.0",
          "00:03:00 0.0 1000.0 0.0 70.0 0.0 0.0\nCOVARIANCE_START\n"
          "EPOCH = not-a-time\n1.0\n0 1\n0 0 1\n0 0 0 1\n0 0 0 0 1\n0 0 0 0 0 1\n"
          "COVARIANCE_STOP"),
         r":18: epoch 'not-a-time' is not a CCSDS time"),
        (("00:03:00 0.0 1000.0 0.0 70.0 0.0 0.0",
          "00:03:00 0.0 1000.0 0.0 70.0 0.0 0.0\nCOVARIANCE_START\n"
          "EPOCH = 2030-01-01T00:03:00\n1.0\n0 1\n0 0 -1\n0 0 0 1\n0 0 0 0 1\n"
          "0 0 0 0 0 1\nCOVARIANCE_STOP"),
         r":21: covariance row 3 ends with a negative variance -1.0"),
    ],
)
def test_other_breaches_name_the_line(
    tmp_path: Path, edit: tuple[str, str], pattern: str
) -> None:
    """Validation Test Description: an unknown keyword, an unknown interpolation method,
    INTERPOLATION without its degree, an unknown version, a missing header keyword, a short
    data line, an epoch outside [START_TIME, STOP_TIME] and an unsupported time system each
    raise a CcsdsFileError naming the line; so do (refused since issue #18) a COMMENT before
    the version line, lower-case prescribed values (TIME_SYSTEM, INTERPOLATION,
    REF_FRAME), a covariance EPOCH that is not a time and a negative variance."""
    good = (DATA / "bad_nonmonotonic_epochs.oem").read_text()
    good = good.replace("00:02:00 -4200", "00:0X").replace("00:01:00 -8400", "00:02:00 -4200")
    good = good.replace("00:0X", "00:01:00 -8400")
    read_oem_text = tmp_path / "g.oem"
    read_oem_text.write_text(good)
    read_oem(read_oem_text)  # the unedited file is valid
    read_oem_text.write_text(good.replace(*edit, 1))
    with pytest.raises(CcsdsFileError, match=pattern):
        read_oem(read_oem_text)


def test_as_trajectory_refuses_non_nucleus_centres_and_rotating_frames(tmp_path: Path) -> None:
    """Validation Test Description: the MGS example is Mars-centred: refused by default
    (the harness reads states as nucleus-relative), accepted with center=; an ITRF frame
    is refused (not ICRF/EME2000 axes); both errors name the META_START line."""
    oem = read_oem(DATA / "oem_v3_g11.oem", max_step_ratio=None)
    with pytest.raises(CcsdsFileError, match=r"oem_v3_g11\.oem:4: CENTER_NAME 'MARS BARYCENTER'"):
        oem.as_trajectory()
    oem.as_trajectory(center="mars_barycenter")
    _circular_oem(tmp_path / "c.oem", None, None)
    text = (tmp_path / "c.oem").read_text().replace("EME2000", "ITRF2000")
    (tmp_path / "c.oem").write_text(text)
    with pytest.raises(CcsdsFileError, match=r"c\.oem:4: REF_FRAME must have ICRF"):
        read_oem(tmp_path / "c.oem").as_trajectory()


def test_scenario_with_a_bad_oem_names_the_oem_line() -> None:
    """Validation Test Description: a scenario whose trajectory is a bad OEM fails when the
    loop builds its trajectory (harness.sources.trajectory_source) with a ValueError
    naming the OEM's file and line (bad_nonmonotonic_epochs.oem:15)."""
    sc = Scenario(
        scene="scene.yaml",
        trajectory=TrajectorySettings(
            kind="oem", file=str(DATA / "bad_nonmonotonic_epochs.oem")
        ),
    )
    with pytest.raises(ValueError, match=r"bad_nonmonotonic_epochs\.oem:15: epochs must"):
        trajectory_source(sc, (0.0, 0.0, 1.0))


def test_scenario_with_a_good_oem_gives_nucleus_relative_states(tmp_path: Path) -> None:
    """Validation Test Description: a scenario pointing at a valid comet-centred OEM gives
    the loop states equal to the closed-form circular orbit at t = 90 s to 1 mm."""
    radius, omega = _circular_oem(tmp_path / "c.oem", "HERMITE", 7)
    settings = TrajectorySettings(kind="oem", file=str(tmp_path / "c.oem"))
    sc = Scenario(scene="scene.yaml", trajectory=settings)
    r, _ = trajectory_source(sc, (0.0, 0.0, 1.0)).state(90_000_000_000)
    expect = [radius * math.cos(omega * 90), radius * math.sin(omega * 90), 0]
    assert_allclose(r, expect, atol=MM_KM)


@pytest.mark.parametrize("time_system", ["UTC", "TDB"])
def test_span_ends_are_reachable(tmp_path: Path, time_system: str) -> None:
    """Validation Test Description: a 1 200 s OEM's useable span is [0, 1200] s exactly
    in its own time system (it ended at 1199.9999999999957 s in UTC and 1199.9999996 s in
    TDB, counted as TT seconds), so the loop's integer-ns clock samples the last epoch and
    gets the file's last state to 1 mm; a time past the end is refused with the exact
    span, not one rounded to 6 digits."""
    radius, omega = _circular_oem(tmp_path / "c.oem", "HERMITE", 7, time_system=time_system)
    traj = read_oem(tmp_path / "c.oem").as_trajectory()
    assert (traj.pieces[0].t0_s, traj.pieces[0].t1_s) == (0.0, 1200.0)
    settings = TrajectorySettings(kind="oem", file=str(tmp_path / "c.oem"))
    src = trajectory_source(Scenario(scene="scene.yaml", trajectory=settings), (0.0, 0.0, 1.0))
    r, _ = src.state(1_200_000_000_000)
    assert_allclose(r, [radius * math.cos(omega * 1200), radius * math.sin(omega * 1200), 0],
                    atol=MM_KM)
    past = r"t = 1200\.000000001 s is outside .* \(\[0\.0, 1200\.0\] s\)"
    with pytest.raises(ValueError, match=past):
        src.state(1_200_000_000_001)


@pytest.mark.parametrize("name", EXAMPLES)
def test_ndm_xml_against_kvn(name: str, tmp_path: Path) -> None:
    """Validation Test Description: each annex example written as NDM/XML by the
    independent ``oem`` package (B. Sease) reads to the same epochs, states and
    covariances as the KVN original, bit for bit (the old reader refused XML with "must
    begin with 'CCSDS_OEM_VERS'")."""
    text = (DATA / name).read_text().splitlines(keepends=True)
    kvn = tmp_path / name
    kvn.write_text("".join(x for x in text if not x.startswith("MESSAGE_ID")))
    xml = tmp_path / (name + ".xml")
    OrbitEphemerisMessage.open(str(kvn)).save_as(str(xml), file_format="xml")
    a, b = read_oem(kvn, max_step_ratio=None), read_oem(xml, max_step_ratio=None)
    assert len(a.segments) == len(b.segments)
    for sa, sb in zip(a.segments, b.segments, strict=True):
        assert np.all((sa.time - sb.time).to_value("s") == 0.0)
        assert np.array_equal(sa.r_km, sb.r_km) and np.array_equal(sa.v_km_s, sb.v_km_s)
        assert np.array_equal(sa.a_km_s2, sb.a_km_s2, equal_nan=True)
        assert len(sa.covariances) == len(sb.covariances)
        for ca, cb in zip(sa.covariances, sb.covariances, strict=True):
            assert np.array_equal(ca.matrix, cb.matrix)


def test_ndm_xml_errors_name_the_xml_line(tmp_path: Path) -> None:
    """Validation Test Description: a breach in an XML OEM (lower-case TIME_SYSTEM, a
    missing state component, broken XML) is reported at the XML line of the element."""
    kvn = DATA / "oem_v2_covariance.oem"
    xml = tmp_path / "c.xml"
    OrbitEphemerisMessage.open(str(kvn)).save_as(str(xml), file_format="xml")
    good = xml.read_text()
    lines = good.splitlines()
    ts_line = 1 + next(i for i, ln in enumerate(lines) if "<TIME_SYSTEM>" in ln)
    xml.write_text(good.replace("<TIME_SYSTEM>UTC<", "<TIME_SYSTEM>utc<", 1))
    with pytest.raises(CcsdsFileError, match=rf"c\.xml:{ts_line}: TIME_SYSTEM must be"):
        read_oem(xml, max_step_ratio=None)
    sv_line = 1 + next(i for i, ln in enumerate(lines) if "<stateVector>" in ln)
    z_dot = next(ln for ln in lines if "<Z_DOT>" in ln)
    xml.write_text(good.replace(z_dot + "\n", "", 1))
    with pytest.raises(CcsdsFileError, match=rf"c\.xml:{sv_line}: a <stateVector> holds"):
        read_oem(xml, max_step_ratio=None)
    xml.write_text(good.replace("</header>", "</heder>", 1))
    with pytest.raises(CcsdsFileError, match=r"c\.xml:\d+: not well-formed XML"):
        read_oem(xml, max_step_ratio=None)
