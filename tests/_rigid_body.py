"""The torque-free tumble the attitude integrators are checked against (test and benchmark).

Case: the spacecraft ``params`` with wheel momentum ``H0``, starting at attitude ``Q0``
(scalar last, q_BN) and rate ``W0``. Reference: scipy's DOP853 at rtol 1e-13 on Euler's
equations with the DCM kinematics Ċ = −[ω×]C, independent of casadi and of the quaternion
form (tests/test_gnc_dynamics.py, benchmarks/integrator_accuracy.py).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from gnc.dynamics import SpacecraftParams
from gnc.frames import skew

W0 = np.array([0.05, 0.1, -0.03])  # [rad/s] a tumble near the intermediate axis
H0 = np.array([1.0, -2.0, 0.5])  # [N m s]
Q0 = Rotation.from_euler("xyz", [10, -20, 30], degrees=True).as_quat()


def reference_tumble(params: SpacecraftParams, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    """(ω_B [rad/s], DCM C_BN) at ``t_end`` [s] of the tumble from (Q0, W0) with wheels H0."""
    inertia = params.inertia

    def f(_t: float, y: np.ndarray) -> np.ndarray:
        w = y[:3]
        c = y[3:].reshape(3, 3)
        w_dot = np.linalg.solve(inertia, -np.cross(w, inertia @ w + H0))
        return np.concatenate([w_dot, (-skew(w) @ c).ravel()])

    y0 = np.concatenate([W0, Rotation.from_quat(Q0).as_matrix().ravel()])
    sol = solve_ivp(f, (0, t_end), y0, method="DOP853", rtol=1e-13, atol=1e-14)
    return sol.y[:3, -1], sol.y[3:, -1].reshape(3, 3)
