"""Tests of harness.ccsds_aem against CCSDS 504.0 annex examples and annex F2's matrix."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from harness.ccsds_aem import q_BN_from_ccsds, read_aem
from harness.ccsds_oem import CcsdsFileError

DATA = Path(__file__).parent / "data" / "ccsds"
G4_FIRST = [0.56748, 0.03146, 0.45689, 0.68427]  # figure G-4, first record (Q1 Q2 Q3 QC)


def _m_ba(q1: float, q2: float, q3: float, qc: float) -> np.ndarray:
    """504.0-B-2 annex F2.1's frame transformation M_BA, typed from the annex."""
    return np.array(
        [
            [q1**2 - q2**2 - q3**2 + qc**2, 2 * (q1 * q2 + q3 * qc), 2 * (q1 * q3 - q2 * qc)],
            [2 * (q1 * q2 - q3 * qc), -(q1**2) + q2**2 - q3**2 + qc**2, 2 * (q2 * q3 + q1 * qc)],
            [2 * (q1 * q3 + q2 * qc), 2 * (q2 * q3 - q1 * qc), -(q1**2) - q2**2 + q3**2 + qc**2],
        ]
    )


def _aem(version: str, meta: str, records: list[str]) -> str:
    return (
        f"CCSDS_AEM_VERS = {version}\nCREATION_DATE = 2024-01-01T00:00:00\nORIGINATOR = X\n"
        "META_START\nOBJECT_NAME = PROBE\nOBJECT_ID = 2029-001A\n"
        f"{meta}TIME_SYSTEM = UTC\nSTART_TIME = 2030-01-01T00:00:00\n"
        "STOP_TIME = 2030-01-01T00:00:10\nATTITUDE_TYPE = QUATERNION\nMETA_STOP\n"
        "DATA_START\n" + "".join(records) + "DATA_STOP\n"
    )


def test_annex_f2_example() -> None:
    """Validation Test Description: annex F2.2: B is A turned +90° about Z, quaternion
    A→B = (0, 0, 0.7071, 0.7071), X_A = [1, 0, 0] has X_B = [0, -1, 0]. With A = N,
    dcm_BN of our q_BN maps [1, 0, 0] to [0, -1, 0] to 1e-12 and equals the annex M_BA."""
    s = math.sqrt(0.5)
    q_BN = q_BN_from_ccsds([0.0, 0.0, s, s], inertial_is_a=True)
    dcm_BN = Rotation.from_quat(q_BN).as_matrix()
    assert_allclose(dcm_BN @ [1.0, 0.0, 0.0], [0.0, -1.0, 0.0], atol=1e-12)
    assert_allclose(dcm_BN, _m_ba(0.0, 0.0, s, s), atol=1e-12)


def test_convention_against_annex_matrix_random() -> None:
    """Validation Test Description: for 200 random unit quaternions, dcm_BN of q_BN equals
    the annex F2.1 matrix M_BA typed out by hand when A = N, and its transpose when
    B = N, to 1e-12."""
    rng = np.random.default_rng(7)
    for q in Rotation.random(200, random_state=rng).as_quat():
        m = _m_ba(*q)
        assert_allclose(Rotation.from_quat(q_BN_from_ccsds(q, True)).as_matrix(), m, atol=1e-12)
        assert_allclose(
            Rotation.from_quat(q_BN_from_ccsds(q, False)).as_matrix(), m.T, atol=1e-12
        )


def test_g4_example_v2() -> None:
    """Validation Test Description: figure G-4 (504.0-B-2, records elided in the annex
    removed) gives its printed values: two segments, first quaternion as printed, the
    second segment's comment; its five-decimal quaternions pass the precision-based
    unit-norm tolerance; the table's first q_BN is the annex quaternion conjugated
    (EME2000 → SC_BODY_1) to 1e-12."""
    aem = read_aem(DATA / "aem_v2_g4.aem")
    s1, s2 = aem.segments
    assert aem.version == "2.0" and aem.header["MESSAGE_ID"] == "A7015Z3"
    assert s1.ref_frames == ("EME2000", "SC_BODY_1")
    assert_allclose(s1.q_A2B[0], G4_FIRST)
    assert_allclose(s2.q_A2B[-1], [-0.25485, 0.58745, -0.36845, 0.67394])
    assert s2.comments == ("This block begins after trajectory correction maneuver TCM-3.",)
    table = aem.as_attitude_table()
    assert_allclose(table.q_BN[0], [-0.56748, -0.03146, -0.45689, 0.68427], atol=1e-12)


def test_v1_example_equals_v2_example() -> None:
    """Validation Test Description: the v1 example (504.0-B-1 figure, QUATERNION_TYPE =
    LAST, ATTITUDE_DIR = A2B, as in Orekit's AEMExample02) and G-4's first segment carry
    the same records, so they give the same q_BN to 1e-15."""
    v1 = read_aem(DATA / "aem_v1_example.aem").as_attitude_table()
    v2 = read_aem(DATA / "aem_v2_g4.aem")
    assert_allclose(v1.q_BN, q_BN_from_ccsds(v2.segments[0].q_A2B, True), atol=1e-15)


def test_v1_first_and_b2a_against_independent_construction(tmp_path: Path) -> None:
    """Validation Test Description: one attitude (a rotation built with scipy from Euler
    angles) written four ways in v1 — scalar FIRST or LAST, direction A2B or B2A (the
    inverse rotation), and with A/B swapped — reads back as the same q_BN (dcm_BN equal
    to 1e-12)."""
    rot = Rotation.from_euler("zyx", [30.0, -20.0, 75.0], degrees=True)  # dcm_BN = rot.as_matrix()
    q_ab = rot.inv().as_quat()  # the CCSDS A→B quaternion with A = N (annex F2: M_BA = R(q)^T)
    cases = []
    for order in ("FIRST", "LAST"):
        for direction, q in (("A2B", q_ab), ("B2A", np.r_[-q_ab[:3], q_ab[3]])):
            comps = q if order == "LAST" else np.r_[q[3], q[:3]]
            frames = "REF_FRAME_A = EME2000\nREF_FRAME_B = SC_BODY_1\n"
            cases.append((frames, order, direction, comps))
    swapped = rot.as_quat()  # A = body, B = N: the A→B quaternion is the inverse rotation
    cases.append(("REF_FRAME_A = SC_BODY_1\nREF_FRAME_B = ICRF\n", "LAST", "A2B", swapped))
    for k, (frames, order, direction, comps) in enumerate(cases):
        meta = f"{frames}ATTITUDE_DIR = {direction}\nQUATERNION_TYPE = {order}\n"
        rec = " ".join(f"{c:.12f}" for c in comps)
        text = _aem("1.0", meta, [f"2030-01-01T00:00:00 {rec}\n", f"2030-01-01T00:00:10 {rec}\n"])
        (tmp_path / f"{k}.aem").write_text(text)
        q_BN = read_aem(tmp_path / f"{k}.aem").as_attitude_table().q_at(5.0)
        assert_allclose(Rotation.from_quat(q_BN).as_matrix(), rot.as_matrix(), atol=1e-12)


def test_slerp_against_constant_rate_rotation(tmp_path: Path) -> None:
    """Validation Test Description: a body spinning at 1°/s about N's Z, one record per
    10 s (quaternions to 12 decimals); q_at(t) between records gives the closed-form angle
    t·1°/s to 1e-9 rad (slerp is exact for constant-rate rotation about a fixed axis)."""
    records = []
    for k in range(3):
        q_ab = Rotation.from_euler("z", 10.0 * k, degrees=True).as_quat()  # B = N turned +θ
        rec = " ".join(f"{c:.12f}" for c in q_ab)
        records.append(f"2030-01-01T00:00:{10 * k:02d} {rec}\n")
    text = _aem("2.0", "REF_FRAME_A = EME2000\nREF_FRAME_B = SC_BODY_1\n", records)
    text = text.replace("00:00:10\nATTITUDE", "00:00:20\nATTITUDE")
    (tmp_path / "s.aem").write_text(text)
    table = read_aem(tmp_path / "s.aem").as_attitude_table()
    for t in (3.0, 12.5, 19.0):
        dcm_BN = Rotation.from_quat(table.q_at(t)).as_matrix()
        # dcm_BN maps N components to B: B is N turned by +θ about Z, so X_N → (cos θ, −sin θ).
        angle = math.atan2(-dcm_BN[1, 0], dcm_BN[0, 0])
        assert angle == pytest.approx(math.radians(t), abs=1e-9)


def test_nonunit_quaternion_names_the_line() -> None:
    """Validation Test Description: a quaternion written to 7 decimals with norm 0.90017
    is refused naming the file and line 18 and the tolerance (1e-6, the floor)."""
    with pytest.raises(
        CcsdsFileError, match=r"bad_nonunit_quaternion\.aem:18: the quaternion .* norm 0\.9001"
    ):
        read_aem(DATA / "bad_nonunit_quaternion.aem")


def test_unit_tolerance_follows_written_precision(tmp_path: Path) -> None:
    """Validation Test Description: a quaternion written to 9 decimals but off unit norm by
    ~2e-6 is refused (tolerance 1e-6, not the 2e-5 five-decimal quaternions get)."""
    q = np.array([0.5, 0.5, 0.5, 0.5]) * (1 + 2e-6)
    rec = " ".join(f"{c:.9f}" for c in q)
    text = _aem("2.0", "REF_FRAME_A = EME2000\nREF_FRAME_B = SC_BODY_1\n",
                [f"2030-01-01T00:00:00 {rec}\n", f"2030-01-01T00:00:10 {rec}\n"])
    (tmp_path / "p.aem").write_text(text)
    with pytest.raises(CcsdsFileError, match=r"p\.aem:15: .* unit to within 1e-06"):
        read_aem(tmp_path / "p.aem")


@pytest.mark.parametrize(
    ("meta", "records", "pattern"),
    [
        ("REF_FRAME_A = EME2000\nREF_FRAME_B = SC_BODY_1\nQUATERNION_TYPE = LAST\n",
         ["2030-01-01T00:00:00 0 0 0 1\n"], r":9: 'QUATERNION_TYPE = LAST' is not an AEM 2.0"),
        ("REF_FRAME_B = SC_BODY_1\n", ["2030-01-01T00:00:00 0 0 0 1\n"],
         r":12: the metadata block opened at line 4 ends without .* REF_FRAME_A"),
        ("REF_FRAME_A = EME2000\nREF_FRAME_B = SC_BODY_1\n",
         ["2030-01-01T00:00:05 0 0 0 1\n", "2030-01-01T00:00:05 0 0 0 1\n"],
         r":16: epochs must increase and not repeat"),
        ("REF_FRAME_A = EME2000\nREF_FRAME_B = SC_BODY_1\n", ["2030-01-01T00:00:00 0 0 1\n"],
         r":15: an QUATERNION record holds an epoch and 4 numbers"),
    ],
)
def test_other_breaches_name_the_line(
    tmp_path: Path, meta: str, records: list[str], pattern: str
) -> None:
    """Validation Test Description: v1 keywords in a v2 file, a missing mandatory keyword,
    a repeated epoch and a short record each raise a CcsdsFileError naming the line."""
    (tmp_path / "b.aem").write_text(_aem("2.0", meta, records))
    with pytest.raises(CcsdsFileError, match=pattern):
        read_aem(tmp_path / "b.aem")
