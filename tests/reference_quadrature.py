"""Independent reference for line-of-sight integrals: scipy.integrate.quad, split finely.

The integrands peak sharply (width b around the closest approach) over ranges of up to
10⁵ km, which defeats a single adaptive call; splitting at x = 0 and ±b·10ᵏ gives quad
pieces on which each integrand is smooth and of one scale.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from scipy.integrate import quad


def quad_split(f: Callable[[float], float], x_a: float, x_b: float, scale: float) -> float:
    """∫ f over [x_a, x_b] (x_b may be inf) by quad on pieces split at 0 and ±scale·10ᵏ."""
    finite_end = x_b if math.isfinite(x_b) else max(abs(x_a), scale) * 1e12
    marks = {0.0}
    m = scale * 1e-6
    while m < max(abs(x_a), abs(finite_end)):
        marks.update((m, -m))
        m *= 10.0
    pts = sorted(p for p in marks if x_a < p < finite_end)
    edges = [x_a, *pts, finite_end]
    total = 0.0
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        total += quad(f, lo, hi, epsabs=0.0, epsrel=1e-13, limit=200)[0]
    if not math.isfinite(x_b):
        # The tail beyond 10¹² scales, mapped to u = 1/x so quad sees a smooth finite range.
        total += quad(
            lambda u: f(1.0 / u) / (u * u), 0.0, 1.0 / finite_end, epsabs=0.0, epsrel=1e-13
        )[0]
    return total
