"""The truth stage: where the spacecraft is (trajectory source) and how its attitude moves over
a tick (rigid-body dynamics with the wheel command, scripted kicks and sampled dust impacts).

Inputs: the tick time, the truth attitude at it and the wheel command of the GNC stage.
Output: a :class:`TruthStep` — the attitude at t + dt and the impulses applied over
(t, t + dt] — and, through ``on_hit``, every impact point (a kick's or a grain's) so that the
loop can tell whether it struck a camera's aperture.

Assumptions and limitations: the trajectory is the truth relative state, not integrated
here; kicks and impacts are instantaneous angular impulses at their own times inside the
tick (gnc.dynamics splits the step there).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnc import AngularImpulse, AttitudeDynamics
from gnc.dynamics import AttitudeState, WheelTorqueCmd
from harness.orchestrator.dust_swarm import DustInLoop
from harness.sources import AttitudeSource, TrajectorySource

__all__ = ["TruthAt", "TruthStage", "TruthStep"]

#: (t_ns, point_B_m, mass_kg) of an impact whose point is known
HitCallback = Callable[[int, Any, "float | None"], None]


@dataclass(frozen=True, slots=True)
class TruthAt:
    """The truth at a tick: what the exposure, GNC and record stages are given."""

    t_ns: int  # [ns] from the scenario epoch
    r: NDArray[np.float64]  # [km] r_BN_N, the spacecraft relative to the nucleus
    v: NDArray[np.float64]  # [km/s] v_BN_N
    state: AttitudeState  # truth attitude, rate and wheel momentum


@dataclass(frozen=True, slots=True)
class TruthStep:
    """The truth over one tick (t, t + dt]."""

    state: AttitudeState  # the truth attitude at t + dt
    n_impacts: int  # sampled dust impacts
    dL_B_N_m_s: NDArray[np.float64]  # [N m s] sum of the kicks' and impacts' impulses
    swarm_dL_B_N_m_s: NDArray[np.float64]  # [N m s] the small-grain swarm's mean impulse


@dataclass
class TruthStage:
    """Trajectory, attitude dynamics and dust impacts."""

    traj: TrajectorySource
    dyn: AttitudeDynamics
    kicks: Sequence[AngularImpulse]
    kick_specs: Sequence[Any]  # the scenario's kicks (impact points, masses), as ``kicks``
    dust: DustInLoop | None
    on_hit: HitCallback
    attitude: AttitudeSource  # closed loop (identity) or a replayed AEM

    def position(self, t_ns: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """[km, km/s] truth r_BN_N and v_BN_N at ``t_ns``."""
        return self.traj.state(t_ns)

    def at(self, t_ns: int, state: AttitudeState) -> TruthAt:
        """The truth at ``t_ns`` with the attitude ``state`` integrated to it."""
        r, v = self.traj.state(t_ns)
        return TruthAt(t_ns, r, v, state)

    def reset(
        self, t0_ns: int, q_BN: Any, omega_BN_B: NDArray[np.float64]
    ) -> AttitudeState:
        """The attitude and the dust generator at the start."""
        state = self.attitude.apply(self.dyn, self.dyn.reset(t0_ns, q_BN, omega_BN_B))
        if self.dust is not None:
            r0, v0 = self.traj.state(t0_ns)
            self.dust.reset(t0_ns, r0, v0, state.q_BN)
        return state

    def advance(self, now: TruthAt, dt_ns: int, cmd: WheelTorqueCmd) -> TruthStep:
        """Integrate the attitude from ``now`` over ``dt_ns`` under ``cmd``, kicks and dust."""
        t_ns, state = now.t_ns, now.state
        t1 = t_ns + dt_ns
        r1, v1 = self.traj.state(t1)
        impulses = [kk for kk in self.kicks if t_ns < kk.t_ns <= t1]
        n_impacts, dL = 0, np.zeros(3)
        for kk in impulses:
            dL += np.asarray(kk.dL_B_N_m_s)
        for spec, kk in zip(self.kick_specs, self.kicks, strict=True):
            if spec.point_B_m is not None and t_ns < kk.t_ns <= t1:
                self.on_hit(kk.t_ns, spec.point_B_m, spec.mass_kg)
        swarm_dL = np.zeros(3)
        if self.dust is not None:
            new, swarm = self.dust.update(t1, r1, v1, state.q_BN)
            n_impacts = len(new)
            for imp in new:
                impulses.append(imp.as_impulse())
                dL += np.asarray(imp.dL_B_N_m_s)
                self.on_hit(int(imp.t_ns), imp.point_B_m, imp.mass_kg)
            if swarm is not None:
                impulses.append(swarm)
                swarm_dL = np.asarray(swarm.dL_B_N_m_s)
        state_next = self.attitude.apply(self.dyn, self.dyn.update(t1, cmd, impulses=impulses))
        return TruthStep(state_next, n_impacts, dL, swarm_dL)
