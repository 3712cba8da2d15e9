"""The hard rays of DESIGN.md §4 for the coma's line-of-sight integral, shared by the
stability suite's float64 and float32 checks: camera at 10⁵ km and 10 km, limb ± 1 m,
b → 0 with the nucleus removed, camera inside R_max, Sun in front of and behind the camera,
K1/K2 at the ends of their range.

Each case: (name, camera position o [km], unit ray d, Sun direction ŝ, K1, K2, R_max [km] or
None); the nucleus radius is :data:`R`.
"""

from __future__ import annotations

import numpy as np

R = 2.0  # nucleus radius [km]


def _unit(v: tuple[float, ...]) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    return a / np.linalg.norm(a)


def _ray_towards_offset(o: np.ndarray, offset_km: float, axis: np.ndarray) -> np.ndarray:
    """Unit ray from o aimed at a point ``offset_km`` from the nucleus centre along ``axis``."""
    return _unit(tuple(offset_km * axis - o))


def hard_cases() -> list[
    tuple[str, np.ndarray, np.ndarray, np.ndarray, float, float, float | None]
]:
    y = np.array([0.0, 1.0, 0.0])
    o_far = np.array([1e5, 0.0, 0.0])
    o_near = np.array([6.0, 8.0, 0.0])  # 10 km from the centre
    sun_side = _unit((0.3, 0.9, 0.3))
    cases = [
        (
            "far, b = 1000 km",
            o_far,
            _ray_towards_offset(o_far, 1000.0, y),
            sun_side,
            0.5,
            0.2,
            None,
        ),
        (
            "far, limb + 1 m",
            o_far,
            _ray_towards_offset(o_far, R + 1e-3, y),
            sun_side,
            0.5,
            0.2,
            None,
        ),
        (
            "far, limb − 1 m",
            o_far,
            _ray_towards_offset(o_far, R - 1e-3, y),
            sun_side,
            0.5,
            0.2,
            None,
        ),
        ("far, b → 0 hits", o_far, _ray_towards_offset(o_far, 1e-9, y), sun_side, 0.5, 0.2, None),
        ("far, centre", o_far, _unit((-1.0, 0.0, 0.0)), sun_side, 0.5, 0.2, None),
        ("10 km, at nucleus", o_near, _unit(tuple(-o_near)), sun_side, 0.5, 0.2, None),
        ("10 km, away", o_near, _unit(tuple(o_near)), sun_side, 0.5, 0.2, None),
        ("10 km, sideways", o_near, _unit((0.8, -0.6, 0.0)), sun_side, 0.5, 0.2, None),
        (
            "10 km, limb + 1 m",
            o_near,
            _ray_towards_offset(o_near, R + 1e-3, _unit((0.8, -0.6, 0.0))),
            sun_side,
            0.5,
            0.2,
            None,
        ),
        (
            "inside R_max",
            np.array([500.0, 0.0, 0.0]),
            _unit((-1.0, 0.3, 0.1)),
            sun_side,
            0.5,
            0.2,
            1000.0,
        ),
        (
            "inside R_max, outwards",
            np.array([500.0, 0.0, 0.0]),
            _unit((1.0, 0.3, 0.1)),
            sun_side,
            0.5,
            0.2,
            1000.0,
        ),
        (
            "outside R_max",
            np.array([3000.0, 0.0, 0.0]),
            _ray_towards_offset(np.array([3000.0, 0, 0]), 50.0, y),
            sun_side,
            0.5,
            0.2,
            1000.0,
        ),
    ]
    o_sun = np.array([0.0, -1e3, 50.0])
    cases += [
        ("Sun in front", o_sun, _unit((0.0, 1.0, 0.0)), _unit((0.0, 1.0, 0.0)), 0.5, 0.2, None),
        ("Sun behind", o_sun, _unit((0.0, 1.0, 0.0)), _unit((0.0, -1.0, 0.0)), 0.5, 0.2, None),
    ]
    o_mid = np.array([3e3, 1e3, -500.0])
    d_mid = _ray_towards_offset(o_mid, 40.0, _unit((0.0, 1.0, 1.0)))
    for K1, K2 in [(-1.0, 0.0), (1.0, 0.0), (-2.0, 1.0), (2.0, 1.0), (0.0, -1.0), (0.0, 1.0)]:
        cases.append((f"K1={K1}, K2={K2}", o_mid, d_mid, sun_side, K1, K2, None))
    return cases
