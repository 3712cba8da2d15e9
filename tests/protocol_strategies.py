"""Hypothesis strategies and a seeded numpy generator of valid DPU protocol messages.

Shared by the protocol and link tests; not collected by pytest (no ``test_`` prefix).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from dpu_interfaces.protocol import messages as m

u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFF_FFFF)
i64 = st.integers(-(2**63), 2**63 - 1)
f32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
f32_pos = st.floats(min_value=0.0, width=32, allow_nan=False, allow_infinity=False)

stars = st.builds(m.LockedStar, catalogue_id=u32, x_px=f32, y_px=f32, flux_dn=f32_pos)
nsos = st.builds(m.Nso, x_px=f32, y_px=f32, flux_dn=f32_pos, size_px=f32_pos, snr=f32_pos)


@st.composite
def quaternions(draw: st.DrawFn) -> tuple[tuple[float, float, float, float], bool]:
    """A unit quaternion flagged valid, or any finite 4-vector flagged invalid."""
    valid = draw(st.booleans())
    comp = st.floats(-1.0, 1.0, allow_nan=False)
    q = [draw(comp) for _ in range(4)]
    norm = math.sqrt(sum(c * c for c in q))
    if valid:
        if norm < 1e-3:
            q, norm = [0.0, 0.0, 0.0, 1.0], 1.0
        q = [c / norm for c in q]
    return (q[0], q[1], q[2], q[3]), valid


@st.composite
def telemetry(draw: st.DrawFn) -> m.Telemetry:
    q, valid = draw(quaternions())
    return m.Telemetry(
        frame_id=draw(u32),
        t_mid_ns=draw(i64),
        exposure_time_us=draw(u32),
        gain_e_per_dn=draw(f32_pos),
        mode=draw(st.sampled_from(m.DpuMode)),
        lock_state=draw(st.sampled_from(m.LockState)),
        q_CN=q,
        q_valid=valid,
        stars=tuple(draw(st.lists(stars, max_size=m.MAX_LOCKED_STARS))),
        nsos=tuple(draw(st.lists(nsos, max_size=m.MAX_NSOS))),
    )


messages = st.one_of(
    telemetry(),
    st.builds(m.Pong, token=u32, t_ping_ns=i64, t_dpu_ns=i64),
    st.builds(m.SetMode, mode=st.sampled_from(m.DpuMode)),
    st.builds(
        m.SetExposureMode,
        mode=st.sampled_from(m.ExposureMode),
        exposure_time_us=u32,
        gain_e_per_dn=f32_pos,
    ),
    st.builds(
        m.SetRoi,
        x0_px=u16,
        y0_px=u16,
        width_px=st.integers(1, 0xFFFF),
        height_px=st.integers(1, 0xFFFF),
    ),
    st.builds(m.TriggerExposure, frame_id=u32, t_mid_ns=i64),
    st.builds(m.Ping, token=u32, t_sent_ns=i64),
    st.builds(m.TimeSync, t_now_ns=i64),
)


# The health messages too: every type a codec must carry (m.MESSAGE_TYPES).
every_message = st.one_of(
    messages,
    st.builds(m.DpuStatus, boot_id=u32, state=st.sampled_from(m.DpuState),
              frames_processed=u32, commands_rejected=u32),
    st.builds(m.CommandError, rejected_seq_count=st.integers(0, 2**14 - 1),
              rejected_type=st.integers(0, 255), code=st.sampled_from(m.ErrorCode)),
)


def random_message(rng: np.random.Generator, frame_id: int) -> m.Message:
    """A valid message drawn with numpy (fast, for the fuzz and corruption tests)."""
    kind = int(rng.integers(0, 5))
    if kind == 0:
        return m.Ping(token=frame_id, t_sent_ns=int(rng.integers(0, 2**62)))
    if kind == 1:
        return m.TriggerExposure(frame_id=frame_id, t_mid_ns=int(rng.integers(0, 2**62)))
    if kind == 2:
        return m.Pong(token=frame_id, t_ping_ns=int(rng.integers(0, 2**62)), t_dpu_ns=0)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    n_s, n_n = int(rng.integers(0, 12)), int(rng.integers(0, 3))
    xy = rng.uniform(0.0, 1024.0, size=(n_s + n_n, 2)).astype(np.float32)
    return m.Telemetry(
        frame_id=frame_id,
        t_mid_ns=int(rng.integers(0, 2**62)),
        exposure_time_us=int(rng.integers(0, 10**6)),
        gain_e_per_dn=2.0,
        mode=m.DpuMode.TRACK,
        lock_state=m.LockState.FULL_LOCK,
        q_CN=tuple(float(c) for c in q),
        q_valid=True,
        stars=tuple(
            m.LockedStar(int(rng.integers(1, 120000)), float(x), float(y), 100.0)
            for x, y in xy[:n_s]
        ),
        nsos=tuple(m.Nso(float(x), float(y), 1e4, 3.0, 50.0) for x, y in xy[n_s:]),
    )
