"""Accuracy against time of the attitude integrators (casadi CVODES tolerances, RK4 steps).

Case: torque-free tumble of the default spacecraft (I = diag(500, 450, 400) kg m²,
ω₀ = (0.05, 0.1, −0.03) rad/s, wheel momentum (1, −2, 0.5) N m s) over 1000 s in one call.
Reference: scipy DOP853 at rtol 1e-13 on Euler's equations with DCM kinematics (independent
of casadi and of the quaternion form). Error: principal angle between the final attitudes.
Writes benchmarks/results/integrator_accuracy.json and .png.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import matplotlib

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo root: tests._rigid_body
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from gnc.dynamics import AttitudeDynamics, IntegratorSettings, SpacecraftParams  # noqa: E402
from tests._rigid_body import H0, Q0, W0, reference_tumble  # noqa: E402

T_END_S = 1000.0
OUT = Path(__file__).resolve().parent / "results"


def reference_dcm(params: SpacecraftParams) -> np.ndarray:
    return reference_tumble(params, T_END_S)[1]


def time_call(dyn: AttitudeDynamics, x0: np.ndarray, repeats: int) -> tuple[np.ndarray, float]:
    zeros = np.zeros(3)
    x = dyn.propagate(x0, zeros, zeros, T_END_S)  # builds and warms the integrator
    t0 = time.perf_counter()
    for _ in range(repeats):
        x = dyn.propagate(x0, zeros, zeros, T_END_S)
    return x, (time.perf_counter() - t0) / repeats * 1e3


def main() -> None:
    params = SpacecraftParams()
    c_ref = reference_dcm(params)
    x0 = np.concatenate([Q0, W0, H0])
    settings: list[tuple[str, IntegratorSettings]] = []
    for rtol in (1e-4, 1e-6, 1e-8, 1e-10, 1e-12):
        s = IntegratorSettings("cvodes", rtol, rtol * 1e-2)
        settings.append((f"cvodes rtol={rtol:.0e}", s))
    for steps in (100, 300, 1000, 3000, 10000):
        s = IntegratorSettings("rk", rk_max_step_s=T_END_S / steps)
        settings.append((f"rk4 steps={steps}", s))
    rows = []
    for name, s in settings:
        dyn = AttitudeDynamics(params, s)
        x, ms = time_call(dyn, x0, repeats=5)
        err = Rotation.from_matrix(Rotation.from_quat(x[:4]).as_matrix() @ c_ref.T).magnitude()
        rows.append({
            "setting": name,
            "method": s.method,
            "rtol": s.rtol if s.method == "cvodes" else None,
            "atol": s.atol if s.method == "cvodes" else None,
            "rk_steps": round(T_END_S / s.rk_max_step_s) if s.method == "rk" else None,
            "attitude_error_rad": float(err),
            "ms_per_call": float(ms),
            "span_s": T_END_S,
        })
    print(f"{'setting':<24}{'error [rad]':>14}{'ms/call':>10}")
    for r in rows:
        print(f"{r['setting']:<24}{r['attitude_error_rad']:>14.3e}{r['ms_per_call']:>10.2f}")
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "integrator_accuracy.json").write_text(json.dumps(rows, indent=2) + "\n")
    fig, ax = plt.subplots(figsize=(6, 4))
    for method, marker in (("cvodes", "o-"), ("rk", "s-")):
        sel = [r for r in rows if r["method"] == method]
        ax.loglog([r["ms_per_call"] for r in sel],
                  [max(r["attitude_error_rad"], 1e-16) for r in sel], marker, label=method)
        for r in sel:
            ax.annotate(r["setting"].split()[1], (r["ms_per_call"], max(r["attitude_error_rad"],
                        1e-16)), fontsize=7)
    ax.set_xlabel("time per 1000 s call [ms]")
    ax.set_ylabel("attitude error after 1000 s [rad]")
    ax.set_title("Attitude integrator accuracy vs time (vs DOP853 rtol 1e-13)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(OUT / "integrator_accuracy.png", dpi=120)


if __name__ == "__main__":
    main()
