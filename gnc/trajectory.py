"""Relative trajectory of the spacecraft with respect to the nucleus.

Two sources: a generated straight-line fly-by, ``r_BN_N(t) = b·b̂ + v_rel·(t − t_CA)·v̂``,
and tabulated states (OEM, CSV, SPICE samples) interpolated with cubic Hermite polynomials
on positions and velocities (the CCSDS OEM recommends Hermite/Lagrange; Hermite uses the
velocities the file carries, so it is exact for cubic motion and fourth order otherwise).

Assumptions and limitations: the nucleus's gravity is neglected. For 67P (GM ≈ 6.7e-10
km³ s⁻²) at 1000 km and 10 km/s the deflection 2GM/(b v²) is ~1e-14 rad, so the hyperbola
is a straight line to far below any sensor's resolution; a hyperbolic generator would add
code and no accuracy. The Sun direction is fixed over the fly-by (it moves by < 0.01° in
a day at 1 au).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicHermiteSpline

__all__ = [
    "StraightLineFlyby",
    "hermite_interpolate",
    "los_rate_rad_s",
    "peak_los_rate_rad_s",
    "TrajectoryError",
]

_ORTHO_TOL = 1e-9


class TrajectoryError(ValueError):
    """A fly-by definition or a state table that cannot describe a trajectory."""


def _unit(name: str, v: ArrayLike) -> NDArray[np.float64]:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or abs(float(np.linalg.norm(a)) - 1.0) > 1e-6:
        raise TrajectoryError(f"{name} must be a unit 3-vector, got {v!r}")
    return a / np.linalg.norm(a)


@dataclass(frozen=True, slots=True)
class StraightLineFlyby:
    """A constant-velocity fly-by of the nucleus.

    ``v_hat_N``: direction of the spacecraft's velocity relative to the nucleus; ``b_hat_N``:
    direction nucleus → spacecraft at closest approach (perpendicular to ``v_hat_N``);
    ``s_hat_N``: nucleus → Sun. ``B`` and ``V`` (the Sun direction's components along b̂ and
    v̂) are what the dust fluence depends on.
    """

    v_rel_km_s: float  # [km/s]
    miss_km: float  # [km] closest-approach distance
    t_ca_s: float = 0.0  # [s] time of closest approach from the scenario epoch
    v_hat_N: tuple[float, float, float] = (1.0, 0.0, 0.0)
    b_hat_N: tuple[float, float, float] = (0.0, 1.0, 0.0)
    s_hat_N: tuple[float, float, float] = (0.0, 0.0, 1.0)
    _v: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _b: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (self.v_rel_km_s > 0 and math.isfinite(self.v_rel_km_s)):
            raise TrajectoryError(f"v_rel_km_s must be positive, got {self.v_rel_km_s}")
        if not (self.miss_km > 0 and math.isfinite(self.miss_km)):
            raise TrajectoryError(f"miss_km must be positive, got {self.miss_km}")
        v = _unit("v_hat_N", self.v_hat_N)
        b = _unit("b_hat_N", self.b_hat_N)
        _unit("s_hat_N", self.s_hat_N)
        if abs(float(v @ b)) > _ORTHO_TOL:
            raise TrajectoryError(
                f"b_hat_N must be perpendicular to v_hat_N; their dot product is {v @ b:.3g}"
            )
        object.__setattr__(self, "_v", v)
        object.__setattr__(self, "_b", b)

    @classmethod
    def from_sun_geometry(
        cls,
        v_rel_km_s: float,
        miss_km: float,
        t_ca_s: float,
        sun_B: float,
        sun_V: float,
        v_hat_N: ArrayLike = (1.0, 0.0, 0.0),
        b_hat_N: ArrayLike = (0.0, 1.0, 0.0),
    ) -> StraightLineFlyby:
        """A fly-by whose Sun direction has components ``sun_B`` along b̂ and ``sun_V`` along
        v̂ (the rest along b̂ × v̂, positive)."""
        rest = 1.0 - sun_B * sun_B - sun_V * sun_V
        if rest < -1e-12:
            raise TrajectoryError(
                f"sun_B² + sun_V² must be ≤ 1, got {sun_B}² + {sun_V}² = {1 - rest:.6g}"
            )
        v = np.asarray(v_hat_N, dtype=np.float64)
        b = np.asarray(b_hat_N, dtype=np.float64)
        s = sun_B * b + sun_V * v + math.sqrt(max(rest, 0.0)) * np.cross(b, v)
        s /= np.linalg.norm(s)
        return cls(
            v_rel_km_s,
            miss_km,
            t_ca_s,
            tuple(float(c) for c in v),
            tuple(float(c) for c in b),
            tuple(float(c) for c in s),
        )

    @property
    def sun_B(self) -> float:
        return float(np.dot(self.s_hat_N, self._b))

    @property
    def sun_V(self) -> float:
        return float(np.dot(self.s_hat_N, self._v))

    @property
    def s_hat(self) -> NDArray[np.float64]:
        return np.asarray(self.s_hat_N, dtype=np.float64)

    def state(self, t_s: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``r_BN_N`` [km] and ``v_BN_N`` [km/s] at ``t_s``; shapes (3,) or (N, 3)."""
        t = np.asarray(t_s, dtype=np.float64)
        s = self.v_rel_km_s * (t - self.t_ca_s)
        r = self.miss_km * self._b + s[..., None] * self._v
        v = np.broadcast_to(self.v_rel_km_s * self._v, r.shape).copy()
        return r, v

    def state_at_ns(self, t_ns: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`state` at an integer-nanosecond loop time."""
        return self.state(t_ns * 1e-9)


def hermite_interpolate(
    t_s: ArrayLike, t_tab_s: ArrayLike, r_tab_km: ArrayLike, v_tab_km_s: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Positions and velocities at ``t_s`` from a state table, by cubic Hermite interpolation.

    Each coordinate is the piecewise cubic matching position and velocity at both ends of
    its interval (scipy's ``CubicHermiteSpline``); the velocity is its derivative, so r and
    v stay consistent. ``t_tab_s`` (M,) strictly increasing; ``r_tab_km``, ``v_tab_km_s``
    (M, 3). Times outside the table are refused, not extrapolated.
    """
    t_tab = np.asarray(t_tab_s, dtype=np.float64)
    r_tab = np.asarray(r_tab_km, dtype=np.float64)
    v_tab = np.asarray(v_tab_km_s, dtype=np.float64)
    if t_tab.ndim != 1 or t_tab.size < 2:
        raise TrajectoryError(f"t_tab_s must hold at least 2 epochs, got shape {t_tab.shape}")
    if r_tab.shape != (t_tab.size, 3) or v_tab.shape != (t_tab.size, 3):
        raise TrajectoryError(
            f"r_tab_km and v_tab_km_s must have shape ({t_tab.size}, 3); got "
            f"{r_tab.shape} and {v_tab.shape}"
        )
    steps = np.diff(t_tab)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise TrajectoryError(
            f"t_tab_s must increase strictly; entry {k + 1} ({t_tab[k + 1]!r} s) follows "
            f"{t_tab[k]!r} s"
        )
    t = np.asarray(t_s, dtype=np.float64)
    if np.any(t < t_tab[0]) or np.any(t > t_tab[-1]):
        bad = t[(t < t_tab[0]) | (t > t_tab[-1])].ravel()[0]
        raise TrajectoryError(
            f"time {bad!r} s is outside the table [{t_tab[0]!r}, {t_tab[-1]!r}] s"
        )
    spline = CubicHermiteSpline(t_tab, r_tab, v_tab, axis=0, extrapolate=False)
    return spline(t), spline.derivative()(t)


def los_rate_rad_s(r_BN_N: ArrayLike, v_BN_N: ArrayLike) -> NDArray[np.float64]:
    """Line-of-sight angular rate |r × v| / |r|² [rad/s]; (3,) or (N, 3) inputs."""
    r = np.asarray(r_BN_N, dtype=np.float64)
    v = np.asarray(v_BN_N, dtype=np.float64)
    return np.linalg.norm(np.cross(r, v), axis=-1) / np.sum(r * r, axis=-1)


def peak_los_rate_rad_s(v_rel_km_s: float, miss_km: float) -> float:
    """Peak line-of-sight rate of a straight-line fly-by, v/b [rad/s] (at closest approach)."""
    return v_rel_km_s / miss_km
