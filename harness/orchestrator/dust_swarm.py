"""Dust impacts in the loop: large grains sampled one by one, the swarm of small ones averaged.

A 1 µm–10 µm grain bin hits a 2.7 m² shield thousands of times per 0.1 s near closest
approach, each impact changing the angular momentum by < 1e-6 N m s. Sampling each one is
all cost and no information: by the central limit theorem their sum over a tick is its mean
to within 1/√N. Bins whose grains are below ``sample_above_kg`` therefore contribute their
expected angular impulse per tick (rate × dt × ΔL at the area-weighted panel centre, with
gnc.dust's rate and impulse formulas); heavier bins are sampled as Poisson arrivals by
:class:`gnc.DustImpactGenerator`, which is where the kicks that matter come from.

Assumptions and limitations: the swarm's fluctuation about its mean (≈ √N·m·v·lever) is
dropped; it is below 1e-5 N m s per tick for the default bins at 70 km/s.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gnc import AngularImpulse, DustImpact, DustImpactGenerator, DustImpactParams
from gnc.dust import angular_impulse_N_m_s, effective_area_m2, impact_rate_per_s
from gnc.frames import dcm_from_quat
from gnc.timebase import NS_PER_S

__all__ = ["DustInLoop"]


@dataclass
class DustInLoop:
    params: DustImpactParams
    s_hat_N: tuple[float, float, float]
    rng: np.random.Generator
    sample_above_kg: float = 5e-10  # ≈ a 50 µm grain of 1000 kg m⁻³

    def __post_init__(self) -> None:
        big = tuple(b for b in self.params.bins if b.mass_kg >= self.sample_above_kg)
        small = tuple(b for b in self.params.bins if b.mass_kg < self.sample_above_kg)
        self.sampled = (
            DustImpactGenerator(dataclasses.replace(self.params, bins=big), self.s_hat_N, self.rng)
            if big
            else None
        )
        self.swarm = dataclasses.replace(self.params, bins=small) if small else None
        self._t_ns = 0

    def reset(self, t_ns: int, r: ArrayLike, v: ArrayLike, q_BN: ArrayLike) -> None:
        self._t_ns = int(t_ns)
        if self.sampled is not None:
            self.sampled.reset(t_ns, r, v, q_BN)

    def _swarm_impulse(
        self, swarm: DustImpactParams, r: ArrayLike, v: ArrayLike, q_BN: ArrayLike, dt_s: float
    ) -> NDArray[np.float64]:
        """The swarm's expected angular impulse over ``dt_s`` at the area-weighted centre."""
        dcm_BN = dcm_from_quat(q_BN)
        rates = impact_rate_per_s(swarm, r, v, dcm_BN, self.s_hat_N)
        v_B = dcm_BN @ np.asarray(v, dtype=np.float64)
        area = effective_area_m2(swarm.panels, v_B / np.linalg.norm(v_B))
        if area.sum() <= 0:
            return np.zeros(3)
        centre = (area[:, None] * np.array([p.centre_B_m for p in swarm.panels])).sum(
            0
        ) / area.sum()
        masses = np.array([b.mean_mass_kg for b in swarm.bins])
        per_impact = angular_impulse_N_m_s(
            np.broadcast_to(centre, (len(masses), 3)), v_B, masses, swarm.beta
        )
        return (rates[:, None] * dt_s * per_impact).sum(0)

    def update(
        self, t_ns: int, r: ArrayLike, v: ArrayLike, q_BN: ArrayLike
    ) -> tuple[tuple[DustImpact, ...], AngularImpulse | None]:
        """Sampled impacts in (t_prev, t_ns] and the swarm's mean impulse at mid-interval."""
        impacts = self.sampled.update(t_ns, r, v, q_BN) if self.sampled is not None else ()
        swarm = None
        if self.swarm is not None and t_ns > self._t_ns:
            dL = self._swarm_impulse(self.swarm, r, v, q_BN, (t_ns - self._t_ns) / NS_PER_S)
            swarm = AngularImpulse((self._t_ns + t_ns) // 2, tuple(float(c) for c in dL))
        self._t_ns = int(t_ns)
        return impacts, swarm
