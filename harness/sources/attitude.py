"""The scenario's truth attitude, by source name: the closed loop or a replayed AEM.

:data:`ATTITUDE_SOURCES` maps ``attitude.kind`` to a builder. ``closed-loop`` leaves the
attitude to the dynamics (controller torques and dust impulses). ``aem`` replays a CCSDS
AEM: after each dynamics step the loop asks :meth:`AttitudeSource.apply`, which sets the
truth to the file's q_BN at that time, with the body rate of the slerp between its
records; the wheel momentum is kept. It is how a flight-dynamics attitude profile (or a
recorded one) is flown open-loop through the cameras and DPUs.

Assumptions and limitations: in a replay the controller's commands and the dust's kicks
do not move the truth (they are still computed and logged); the body rate is that of
the slerp, constant between records.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from gnc.dynamics import AttitudeDynamics, AttitudeState
from gnc.timebase import NS_PER_S
from harness.scenario import Scenario

__all__ = ["ATTITUDE_SOURCES", "AttitudeSource", "AemReplay", "attitude_source"]


_RATE_STEP_S = 1e-3  # [s] the body rate's central difference (exact for a slerp's arcs)


class AttitudeSource(Protocol):
    """Turns the dynamics' state at a time into the truth state of the run."""

    def apply(self, dyn: AttitudeDynamics, state: AttitudeState) -> AttitudeState: ...


class _ClosedLoop:
    def apply(self, dyn: AttitudeDynamics, state: AttitudeState) -> AttitudeState:
        return state


class AemReplay:
    """q_BN(t) from an AEM's attitude table; the dynamics are reset onto it each step."""

    def __init__(self, q_at: Callable[[float], NDArray[np.float64]]) -> None:
        self.q_at = q_at

    def omega_BN_B(self, t_s: float) -> NDArray[np.float64]:
        """Body rate [rad/s, B]: for a frame turning at ω_B, the components of a fixed vector
        go as R(t + h) R(t)ᵀ = exp(−[ω_B×] h), so ω_B = −rotvec(R(t + h) R(t − h)ᵀ) / 2h."""
        try:
            a, b = self.q_at(t_s - _RATE_STEP_S), self.q_at(t_s + _RATE_STEP_S)
            h2 = 2 * _RATE_STEP_S
        except ValueError:  # at a span end: a one-sided difference
            try:
                a, b, h2 = self.q_at(t_s), self.q_at(t_s + _RATE_STEP_S), _RATE_STEP_S
            except ValueError:
                a, b, h2 = self.q_at(t_s - _RATE_STEP_S), self.q_at(t_s), _RATE_STEP_S
        turn = Rotation.from_quat(b) * Rotation.from_quat(a).inv()
        return -turn.as_rotvec() / h2

    def apply(self, dyn: AttitudeDynamics, state: AttitudeState) -> AttitudeState:
        t_s = state.t_ns / NS_PER_S
        impulse_sum = dyn.impulse_sum_N  # reset() clears it; the run's dust record keeps it
        out = dyn.reset(state.t_ns, self.q_at(t_s), self.omega_BN_B(t_s), state.h_B)
        dyn.impulse_sum_N = impulse_sum
        return out


Builder = Callable[[Scenario], AttitudeSource]


def _aem(sc: Scenario) -> AttitudeSource:
    from harness.ccsds_aem import read_aem

    assert sc.attitude.file is not None
    table = read_aem(sc.resolve(sc.attitude.file)).as_attitude_table(sc.attitude.epoch_utc)
    return AemReplay(table.q_at)


ATTITUDE_SOURCES: dict[str, Builder] = {"closed-loop": lambda sc: _ClosedLoop(), "aem": _aem}


def attitude_source(sc: Scenario) -> AttitudeSource:
    """The source the scenario's ``attitude`` block names."""
    return ATTITUDE_SOURCES[sc.attitude.kind](sc)
