"""Validates harness.sources: every trajectory and attitude source reachable from a scenario.

References: gnc.StraightLineFlyby (the closed form the shipped SPK was written from);
SPICE's own str2et with the shipped leap-seconds kernel against astropy.time for UTC → ET
(the two TDB models differ by tens of µs: SPICE's is the simplified one of its Time
Required Reading); gnc.AttitudeDynamics (torque-free rigid body) for the body rate of a
replayed AEM; the AEM file's own records for the replayed truth attitude.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from gnc import StraightLineFlyby
from gnc.dynamics import AttitudeDynamics
from harness.ccsds_aem import read_aem
from harness.metrics import table_arrays
from harness.orchestrator.loop import Orchestrator
from harness.orchestrator.telemetry import read_rows
from harness.scenario import load_scenario
from harness.sources import TRAJECTORY_SOURCES, trajectory_source
from harness.sources.attitude import AemReplay
from harness.spk import et_from_utc

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "campaigns" / "scenarios"
TRAJ = ROOT / "campaigns" / "trajectories"
MM_KM = 1e-6  # one millimetre [km]
# SPICE's ET in 2030 is ~9.5e8 s: a float64 ulp of 119 ns, 8 mm along a 70 km/s track.
ET_ULP_KM = 70.0 * np.spacing(9.5e8)
FLYBY = StraightLineFlyby(70.0, 1000.0, 0.0, (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
BRIEF = {"time.t_start_s": -20.0, "time.t_end_s": -19.5, "render.size_px": 64,
         "dpu.link": "inprocess", "dust.sampled": False}


def test_registry_names_every_source() -> None:
    """Validation Test Description: the trajectory registry holds the generated fly-by,
    CSV, OEM and SPK sources by name."""
    assert {"flyby", "csv", "oem", "spk"} <= set(TRAJECTORY_SOURCES)


def test_spk_scenario_against_straight_line_model() -> None:
    """Validation Test Description: the shipped SPK scenario (flyby_spk.yaml) gives loop
    states equal to the straight-line fly-by it was written from, to one ET ulp of motion
    (8 mm: SPICE's time argument is a float64 near 9.5e8 s) and that over the 1 s sampling
    step (8 mm/s), at the span's two ends (exactly reachable) and inside it."""
    sc = load_scenario(SCENARIOS / "flyby_spk.yaml")
    src = trajectory_source(sc, (1.0, 0.0, 0.0))
    for t_s in (sc.time.t_start_s, -0.37, 0.0, sc.time.t_end_s):
        r, v = src.state(round(t_s * 1e9))
        r_ref, v_ref = FLYBY.state(t_s)
        assert_allclose(r, r_ref, atol=ET_ULP_KM, rtol=0)
        assert_allclose(v, v_ref, atol=ET_ULP_KM / sc.trajectory.step_s, rtol=0)


@pytest.mark.parametrize("utc", ["2000-01-01T11:58:55.816", "2017-01-01T00:00:00",
                                 "2026-06-01T00:00:00", "2030-001T00:00:00"])
def test_et_through_spice_against_astropy(utc: str) -> None:
    """Validation Test Description: with the shipped leap-seconds kernel ET comes from
    SPICE's str2et; it agrees with astropy's TDB to 50 µs (the models' difference, −27 to
    +21 µs over 2000–2026) but is not the same number, so the kernel is really used; a
    day-of-year UTC is read by both."""
    a, s = et_from_utc(utc), et_from_utc(utc, TRAJ / "leapseconds.tls")
    assert abs(a - s) < 50e-6
    assert a != s


def test_aem_body_rate_against_rigid_body_dynamics() -> None:
    """Validation Test Description: a spin of 2°/s about the body z axis (a principal axis
    of the default inertia, so a torque-free spin stays uniform) from a tilted attitude
    gives the replay's body rate to 1e-9 rad/s, and a torque-free gnc.AttitudeDynamics
    started from the replay's q and ω reaches the attitude 1 s later to 1e-8 rad (the
    sign of ω is the dynamics' own convention)."""
    w_B = np.radians(2.0) * np.array([0.0, 0.0, 1.0])
    q0 = Rotation.from_euler("xyz", [10, 20, 30], degrees=True)

    def q_at(t_s: float) -> np.ndarray:
        if not 0.0 <= t_s <= 10.0:
            raise ValueError("outside")
        return (Rotation.from_rotvec(-w_B * t_s) * q0).as_quat()

    replay = AemReplay(q_at)
    assert_allclose(replay.omega_BN_B(3.0), w_B, atol=1e-9)
    assert_allclose(replay.omega_BN_B(10.0), w_B, atol=1e-9)  # one-sided at the end
    dyn = AttitudeDynamics()
    dyn.reset(0, q_at(2.0), replay.omega_BN_B(2.0))
    state = dyn.update(1_000_000_000)
    err = Rotation.from_quat(state.q_BN) * Rotation.from_quat(q_at(3.0)).inv()
    assert err.magnitude() < 1e-8


@pytest.mark.parametrize("name", ["flyby_spk", "flyby_aem"])
def test_shipped_source_scenarios_fly(tmp_path: Path, name: str) -> None:
    """Validation Test Description: the shipped SPK and AEM scenarios fly 0.5 s (64², the
    in-process DPU) to completion. SPK: the truth positions in telemetry.csv are the
    straight-line fly-by's to one ET ulp of motion (8 mm). AEM: the truth attitude of every
    tick is the AEM's (slerped) attitude at that time to 1e-9 rad, though the controller
    commands torques."""
    sc = load_scenario(SCENARIOS / f"{name}.yaml", overrides=BRIEF)
    summary = Orchestrator(sc, tmp_path).run()
    assert summary.complete, summary.error
    tm = table_arrays(read_rows(tmp_path / "telemetry.csv"))
    assert len(tm["t_s"]) == 5
    if name == "flyby_spk":
        r_ref, _ = FLYBY.state(tm["t_s"])
        r = np.stack([tm["r_BN_N_x_km"], tm["r_BN_N_y_km"], tm["r_BN_N_z_km"]], axis=1)
        assert_allclose(r, r_ref, atol=ET_ULP_KM, rtol=0)
    else:
        assert sc.attitude.file is not None
        table = read_aem(sc.resolve(sc.attitude.file)).as_attitude_table(sc.attitude.epoch_utc)
        q = np.stack([tm["q_BN_x"], tm["q_BN_y"], tm["q_BN_z"], tm["q_BN_w"]], axis=1)
        for t_s, qk in zip(tm["t_s"], q, strict=True):
            err = Rotation.from_quat(qk) * Rotation.from_quat(table.q_at(float(t_s))).inv()
            assert err.magnitude() < 1e-9
