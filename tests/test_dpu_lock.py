"""Tests of the lock state machine."""

from dpu_interfaces.sim.lock import LockMachine, LockState


def test_lock_transitions_against_specification() -> None:
    """Validation Test Description: the machine must follow the documented table exactly:
    ACQUIRE stays on failure, any success → TRACK, TRACK coasts max_coast_frames failures,
    the next failure → LOST, LOST stays until a success."""
    m = LockMachine(max_coast_frames=2)
    assert m.state is LockState.ACQUIRE and not m.use_prior
    m = m.step(False)
    assert m.state is LockState.ACQUIRE
    m = m.step(True)
    assert m.state is LockState.TRACK and m.use_prior
    m = m.step(False).step(False)
    assert m.state is LockState.TRACK and m.failures == 2
    m = m.step(False)
    assert m.state is LockState.LOST and not m.use_prior
    m = m.step(False)
    assert m.state is LockState.LOST
    assert m.step(True).state is LockState.TRACK
