"""Star identification: tracking with a prior attitude, and lost-in-space by geometric voting.

*Tracking*: measured bearings are rotated into N with the prior attitude and matched to the
nearest catalogue star inside a gate (``scipy.spatial.cKDTree`` on unit vectors; chord
distance 2 sin(θ/2)), each catalogue star used at most once.

*Lost in space*: the geometric voting algorithm of Kolomenkin, Pollak, Shimshoni & Lindenbaum
(2008, "Geometric voting algorithm for star trackers", IEEE Trans. AES 44(2)). Every catalogue
pair closer than the field diagonal is tabulated once by angular separation. For each pair of
measured stars, every catalogue pair whose separation agrees within ``ε`` votes for its two
stars as the identity of both measured stars; each measured star keeps its most-voted
catalogue stars as candidates. Among all (measured, candidate) assignments, the largest set
whose pairwise separations all agree within ε (a greedy maximum clique) is the
identification; it solves the attitude, and a tracking pass with that attitude identifies
the rest.

Assumptions and limitations: the catalogue and the measurements share an epoch (proper motion
and aberration applied by the caller, or absorbed by ``ε``); bearings are undistorted with
the camera's own OpenCV model, so the DPU knows its calibration; at least three catalogue
stars must be among the measured ones for lost-in-space to succeed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from renderer.scene import CameraIntrinsics

__all__ = ["StarCatalogue", "StarIdentifier", "bearings_C"]


@dataclass(frozen=True, slots=True)
class StarCatalogue:
    """The DPU's onboard catalogue: unit vectors in N (M, 3), ids (M,), magnitudes (M,)."""

    u_N: NDArray[np.float64]
    ids: NDArray[np.int64]
    mags: NDArray[np.float64]

    def __post_init__(self) -> None:
        u = np.asarray(self.u_N)
        if u.ndim != 2 or u.shape[1] != 3 or u.shape[0] != len(self.ids) or u.shape[0] == 0:
            raise ValueError(
                f"StarCatalogue expected u_N of shape (M, 3) and M ids; got u_N {u.shape} "
                f"and {len(self.ids)} ids"
            )
        if len(self.mags) != u.shape[0]:
            raise ValueError(
                f"StarCatalogue expected {u.shape[0]} magnitudes, got {len(self.mags)}"
            )
        norms = np.linalg.norm(u, axis=1)
        if np.max(np.abs(norms - 1.0)) > 1e-6:
            raise ValueError(
                f"StarCatalogue u_N rows must be unit vectors; worst norm {norms.max():.9g}"
            )


def bearings_C(
    x_px: NDArray[np.float64], y_px: NDArray[np.float64], cam: CameraIntrinsics
) -> NDArray[np.float64]:
    """Unit line-of-sight vectors (C frame) of distorted pixel positions (cv2.undistortPoints)."""
    pts = np.stack([x_px, y_px], axis=1).reshape(-1, 1, 2).astype(np.float64)
    if pts.shape[0] == 0:
        return np.zeros((0, 3))
    n = cv2.undistortPoints(pts, cam.K, np.asarray(cam.distortion, dtype=np.float64)).reshape(-1, 2)
    v = np.concatenate([n, np.ones((n.shape[0], 1))], axis=1)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _chord(angle_rad: float) -> float:
    return 2.0 * np.sin(0.5 * angle_rad)


def _angles(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0))


class StarIdentifier:
    """Holds the catalogue's k-d tree and pair table (built once; a few seconds for ~2·10⁴
    stars) and identifies measured bearings against them."""

    def __init__(
        self,
        catalogue: StarCatalogue,
        max_pair_angle_rad: float,
        eps_rad: float = 5e-5,
        max_lis_stars: int = 10,
        candidates_per_star: int = 40,
    ) -> None:
        self.catalogue = catalogue
        self.eps_rad = float(eps_rad)
        self.max_pair_angle_rad = float(max_pair_angle_rad)
        self.max_lis_stars = int(max_lis_stars)
        self.candidates_per_star = int(candidates_per_star)
        self._tree = cKDTree(catalogue.u_N)
        pairs = self._tree.query_pairs(_chord(max_pair_angle_rad), output_type="ndarray")
        ang = _angles(catalogue.u_N[pairs[:, 0]], catalogue.u_N[pairs[:, 1]])
        order = np.argsort(ang)
        self._pair_ang = ang[order]
        self._pair_i = pairs[order, 0].astype(np.int32)
        self._pair_j = pairs[order, 1].astype(np.int32)

    @property
    def n_pairs(self) -> int:
        return int(self._pair_ang.size)

    def track(
        self, b_C: NDArray[np.float64], dcm_CN: NDArray[np.float64], gate_rad: float
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Match bearings to catalogue stars near their prior directions.

        Returns (measured indices, catalogue indices); a catalogue star claimed by two
        measurements goes to the nearer one.
        """
        if b_C.shape[0] == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        v_N = b_C @ dcm_CN  # rows: dcm_CNᵀ b
        dist, idx = self._tree.query(v_N, k=1, distance_upper_bound=_chord(gate_rad))
        ok = np.isfinite(dist)
        meas = np.flatnonzero(ok)
        cat = idx[ok]
        order = np.argsort(dist[ok])
        _, first = np.unique(cat[order], return_index=True)
        keep = order[first]
        return meas[keep].astype(np.int64), cat[keep].astype(np.int64)

    def lost_in_space(
        self, b_C: NDArray[np.float64]
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Identify bearings with no prior (geometric voting). Empty arrays if it fails."""
        empty = np.zeros(0, np.int64), np.zeros(0, np.int64)
        n = min(b_C.shape[0], self.max_lis_stars)
        if n < 3:
            return empty
        b = b_C[:n]
        m = self.catalogue.u_N.shape[0]
        votes: list[list[NDArray[np.int32]]] = [[] for _ in range(n)]
        d = _angles(b[:, None, :], b[None, :, :])
        for p in range(n):
            for q in range(p + 1, n):
                if d[p, q] >= self.max_pair_angle_rad:
                    continue
                lo = np.searchsorted(self._pair_ang, d[p, q] - self.eps_rad)
                hi = np.searchsorted(self._pair_ang, d[p, q] + self.eps_rad)
                cand = np.concatenate([self._pair_i[lo:hi], self._pair_j[lo:hi]])
                votes[p].append(cand)
                votes[q].append(cand)
        # Each measured star keeps its most-voted candidates; the identification is the
        # largest set of (measured, catalogue) assignments whose separations all agree.
        node_meas: list[NDArray[np.int64]] = []
        node_cat: list[NDArray[np.int64]] = []
        for p in range(n):
            if votes[p]:
                counts = np.bincount(np.concatenate(votes[p]), minlength=m)
                top = np.argpartition(counts, -self.candidates_per_star)[
                    -self.candidates_per_star :
                ]
                top = top[counts[top] >= 2]
                node_meas.append(np.full(top.size, p, np.int64))
                node_cat.append(top.astype(np.int64))
        if not node_meas:
            return empty
        nm, nc = np.concatenate(node_meas), np.concatenate(node_cat)
        clique = _largest_consistent_set(nm, nc, d, self.catalogue.u_N, self.eps_rad)
        if clique.size < 3:
            return empty
        return nm[clique], nc[clique]


def _largest_consistent_set(
    meas: NDArray[np.int64],
    cat: NDArray[np.int64],
    d_meas: NDArray[np.float64],
    u_N: NDArray[np.float64],
    eps_rad: float,
    seeds: int = 12,
) -> NDArray[np.int64]:
    """Greedy maximum clique of the assignment-consistency graph (hand-written: the graph
    has a few hundred nodes and a greedy pass from the best-connected seeds finds the true
    clique, which is far denser than chance agreements)."""
    u = u_N[cat]
    d_cat = _angles(u[:, None, :], u[None, :, :])
    adj = np.abs(d_cat - d_meas[meas][:, meas]) < eps_rad
    adj &= (meas[:, None] != meas[None, :]) & (cat[:, None] != cat[None, :])
    degree = adj.sum(axis=1)
    best = np.zeros(0, np.int64)
    for seed in np.argsort(-degree)[:seeds]:
        if degree[seed] + 1 <= best.size:
            break
        clique = [int(seed)]
        for c in np.flatnonzero(adj[seed])[np.argsort(-degree[adj[seed]])]:
            if adj[c, clique].all():
                clique.append(int(c))
        if len(clique) > best.size:
            best = np.array(clique, np.int64)
    return best
