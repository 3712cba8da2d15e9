"""Tests of harness.spk: an SPK written with spiceypy read back against the fly-by model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gnc.trajectory import StraightLineFlyby
from harness.spk import et_from_utc, read_spk, write_spk
from harness.trajectory_csv import Trajectory, TrajectoryFileError

MM_KM = 1e-6  # one millimetre [km]
EPOCH = "2030-01-01T00:00:00"
PROBE, COMET_67P = -1000, 1000012  # a spacecraft id; NAIF's id of 67P/Churyumov-Gerasimenko


@pytest.fixture
def flyby_spk(tmp_path: Path) -> tuple[Path, StraightLineFlyby]:
    flyby = StraightLineFlyby(70.0, 1000.0, 0.0, (0.6, 0.8, 0.0), (0.0, 0.0, 1.0))
    t = np.arange(-150.0, 20.0 + 1e-9, 10.0)
    r, v = flyby.state(t)
    path = write_spk(tmp_path / "flyby.bsp", Trajectory(t, r, v), PROBE, COMET_67P, EPOCH)
    return path, flyby


def test_et_of_j2000_against_its_definition() -> None:
    """Validation Test Description: ET is TDB seconds past J2000 = 2000-01-01T12:00:00 TT
    = 11:58:55.816 UTC (TT−UTC = 64.184 s then); TDB−TT there is below 2 ms (Fairhead &
    Bretagnon amplitude 1.66 ms), so ET of that UTC instant is 0 within 2 ms."""
    assert et_from_utc("2000-01-01T11:58:55.816") == pytest.approx(0.0, abs=2e-3)


def test_flyby_spk_against_straight_line_model(flyby_spk: tuple[Path, StraightLineFlyby]) -> None:
    """Validation Test Description: a 70 km/s, 1000 km straight-line fly-by sampled every
    10 s is written as an SPK type-13 segment (spiceypy spkw13) and sampled back every
    0.37 s with spkezr; positions equal gnc.StraightLineFlyby within 1 mm and velocities
    within 1 mm/s (Hermite interpolation is exact for linear motion)."""
    path, flyby = flyby_spk
    traj = read_spk(
        [path], PROBE, COMET_67P, "2029-12-31T23:57:30.01", "2030-01-01T00:00:19.99", 0.37,
        epoch_utc=EPOCH,
    )
    assert traj.t_s.size == 460
    r, v = flyby.state(traj.t_s)
    assert_allclose(traj.r_BN_N_km, r, atol=MM_KM, rtol=0)
    assert_allclose(traj.v_BN_N_km_s, v, atol=MM_KM, rtol=0)
    r_mid, _ = traj.state_at(0.123)
    assert_allclose(r_mid, flyby.state(0.123)[0], atol=MM_KM, rtol=0)


def test_missing_coverage_names_kernel_and_body(flyby_spk: tuple[Path, StraightLineFlyby]) -> None:
    """Validation Test Description: asking for a body the kernel lacks, or for times outside
    its coverage, raises TrajectoryFileError naming the kernel, the bodies and SPICE's
    SPKINSUFFDATA; the kernel is unloaded afterwards (a second read still works)."""
    path, _ = flyby_spk
    with pytest.raises(TrajectoryFileError, match=r"flyby\.bsp: SPICE cannot give -1001 wrt"):
        read_spk([path], -1001, COMET_67P, EPOCH, "2030-01-01T00:00:10", 1.0)
    with pytest.raises(TrajectoryFileError, match="SPKINSUFFDATA"):
        read_spk([path], PROBE, COMET_67P, EPOCH, "2030-01-01T00:01:00", 1.0)
    traj = read_spk([path], PROBE, COMET_67P, EPOCH, "2030-01-01T00:00:10", 1.0)
    assert traj.t_s.size == 11
    with pytest.raises(TrajectoryFileError, match="no such SPICE kernel"):
        read_spk([path.with_name("none.bsp")], PROBE, COMET_67P, EPOCH, EPOCH, 1.0)
