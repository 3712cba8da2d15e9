"""Writes the demo fly-by as the other trajectory and attitude sources the scenarios name.

- campaigns/trajectories/demo_flyby_70kms.bsp: the demo's straight-line fly-by (70 km/s
  along +x, 1000 km miss along +y, closest approach at t = 0 = 2030-01-01T00:00:00 UTC)
  as a SPICE SPK type-13 segment of the spacecraft (NAIF id −1000) wrt 67P (1000012),
  states every second from t = −150 s to +20 s (harness.spk.write_spk).
- campaigns/trajectories/leapseconds.tls: a leap-seconds kernel from ERFA's table
  (harness.spk.write_lsk), so that UTC → ET goes through SPICE's own str2et.
- campaigns/trajectories/demo_nucleus_pointing.aem: a CCSDS AEM v2 of the attitude that
  points the NAVCAM's boresight (+z_B, the single-NAVCAM mounting) at the nucleus with +y
  along r × v (gnc.guidance.pointing_reference), every 0.1 s over the same span.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from gnc import StraightLineFlyby
from gnc.guidance import pointing_reference
from harness.spk import write_lsk, write_spk
from harness.trajectory_csv import Trajectory

OUT = Path(__file__).parent.parent / "campaigns" / "trajectories"
EPOCH = "2030-01-01T00:00:00"
PROBE, COMET_67P = -1000, 1000012
FLYBY = StraightLineFlyby(70.0, 1000.0, 0.0, (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))


def _utc(t_s: float) -> str:
    """UTC of ``t_s`` after the epoch (2030-01-01: no leap second inside ±1 day)."""
    day = 0 if t_s >= 0 else -1
    sec = t_s - 86400.0 * day
    hh, rest = divmod(sec, 3600.0)
    mm, ss = divmod(rest, 60.0)
    date = "2030-01-01" if day == 0 else "2029-12-31"
    return f"{date}T{int(hh):02d}:{int(mm):02d}:{ss:06.3f}"


def write_aem(path: Path, t_s: np.ndarray) -> None:
    r, v = FLYBY.state(t_s)
    lines = [
        "CCSDS_AEM_VERS = 2.0",
        "CREATION_DATE = 2026-12-17T00:00:00",
        "ORIGINATOR = COMET-HIL",
        "MESSAGE_ID = DEMO-POINTING-1",
        "META_START",
        "COMMENT Nucleus pointing of the demo fly-by; builders/build_demo_sources.py",
        "OBJECT_NAME = PROBE",
        "OBJECT_ID = 2029-001A",
        "CENTER_NAME = 67P/CHURYUMOV-GERASIMENKO",
        "REF_FRAME_A = EME2000",
        "REF_FRAME_B = SC_BODY_1",
        "TIME_SYSTEM = UTC",
        f"START_TIME = {_utc(t_s[0])}",
        f"STOP_TIME = {_utc(t_s[-1])}",
        "ATTITUDE_TYPE = QUATERNION",
        "META_STOP",
        "DATA_START",
    ]
    for k, tk in enumerate(t_s):
        dcm_BN, _, _ = pointing_reference(r[k], v[k])  # r, v: (n, 3)
        q_BN = Rotation.from_matrix(dcm_BN).as_quat(canonical=True)
        q_a2b = q_BN * np.array([-1.0, -1.0, -1.0, 1.0])  # annex F2: the conjugate (A = N)
        lines.append(_utc(tk) + " " + " ".join(f"{c:.15f}" for c in q_a2b))
    lines.append("DATA_STOP")
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    t = np.arange(-150.0, 20.0 + 0.5, 1.0)
    r, v = FLYBY.state(t)
    traj = Trajectory(t, np.asarray(r), np.asarray(v))
    lsk = write_lsk(OUT / "leapseconds.tls")
    print(lsk)
    print(write_spk(OUT / "demo_flyby_70kms.bsp", traj, PROBE, COMET_67P, EPOCH, lsk=lsk))
    aem = OUT / "demo_nucleus_pointing.aem"
    write_aem(aem, np.round(np.arange(-150.0, 20.0 + 0.05, 0.1), 3))
    print(aem)


if __name__ == "__main__":
    main()
