"""Particle storage (struct of arrays) and the reference values of the initial lattice.

Arrays are flat and per quantity: ``pos`` and ``vel`` are (3, N) so that each component is
contiguous (2D cases carry z = 0); scalars are (N,). No per-particle Python objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FLUID, WALL, DUMMY, GHOST = 0, 1, 2, 3
"""Particle types. GHOST: a particle that left the domain; it is out of the computation."""

TYPE_NAMES = {FLUID: "fluid", WALL: "wall", DUMMY: "dummy", GHOST: "lost"}


def kernel_weight(r: float, re: float) -> float:
    """SPEC eq. (3): W(r) = re / (0.85 r + 0.15 re) - 1 for r < re (scalar, Python)."""
    return re / (0.85 * r + 0.15 * re) - 1.0 if r < re else 0.0


@dataclass
class ParticleSet:
    """All particles of a run. ``id`` is the index at creation, stable across reordering."""

    pos: np.ndarray  # (3, N) float
    vel: np.ndarray  # (3, N) float
    pressure: np.ndarray  # (N,)
    number_density: np.ndarray  # (N,)
    ptype: np.ndarray  # (N,) uint8
    free_surface: np.ndarray  # (N,) uint8: 1 = Dirichlet P = 0
    id: np.ndarray  # (N,) int64

    @classmethod
    def from_points(cls, pos: np.ndarray, ptype: np.ndarray, dtype=np.float64) -> "ParticleSet":
        n = pos.shape[1]
        return cls(
            pos=np.ascontiguousarray(pos, dtype=dtype),
            vel=np.zeros((3, n), dtype=dtype),
            pressure=np.zeros(n, dtype=dtype),
            number_density=np.zeros(n, dtype=dtype),
            ptype=np.ascontiguousarray(ptype, dtype=np.uint8),
            free_surface=np.zeros(n, dtype=np.uint8),
            id=np.arange(n, dtype=np.int64),
        )

    @property
    def n(self) -> int:
        return self.ptype.shape[0]

    def counts(self) -> dict:
        c = np.bincount(self.ptype, minlength=4)
        return {"fluid": int(c[FLUID]), "wall": int(c[WALL]), "dummy": int(c[DUMMY]),
                "lost": int(c[GHOST]), "total": int(self.n)}

    def permute(self, order: np.ndarray) -> None:
        """Reorder every array by ``order`` (a permutation), in place of the old arrays."""
        self.pos = np.ascontiguousarray(self.pos[:, order])
        self.vel = np.ascontiguousarray(self.vel[:, order])
        for name in ("pressure", "number_density", "ptype", "free_surface", "id"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[order]))


@dataclass(frozen=True)
class LatticeConstants:
    """n0 and λ of an interior particle of the initial lattice, and |F0| of a flat-top particle."""

    n0: float  # number density at re_number_density (SPEC eq. 4)
    n0_lap: float  # number density at re_laplacian
    lam: float  # λ at re_laplacian (SPEC eq. 7), in m²
    f0: float  # |F| of a particle on the flat top of a block (SPEC eq. 9)


def lattice_constants(dim: int, l0: float, re_n: float, re_lap: float) -> LatticeConstants:
    """Sum the kernel over a perfect square/cubic lattice of spacing l0 around the origin."""
    reach = int(math.ceil(max(re_n, re_lap) / l0)) + 1
    rng = np.arange(-reach, reach + 1)
    grids = np.meshgrid(*([rng] * dim), indexing="ij")
    offs = np.stack([g.ravel() for g in grids], axis=1).astype(np.float64) * l0
    r = np.sqrt((offs**2).sum(axis=1))
    keep = r > 0
    offs, r = offs[keep], r[keep]

    def w(re):
        return np.where(r < re, re / (0.85 * r + 0.15 * re) - 1.0, 0.0)

    wn, wl = w(re_n), w(re_lap)
    n0, n0_lap = float(wn.sum()), float(wl.sum())
    lam = float((wl * r**2).sum() / wl.sum())
    # Flat top: neighbours at or below the particle along the up axis (the last one).
    below = offs[:, dim - 1] <= 0
    fvec = ((-offs[below]) / r[below, None] * wn[below, None]).sum(axis=0) * dim / n0
    return LatticeConstants(n0=n0, n0_lap=n0_lap, lam=lam, f0=float(np.sqrt((fvec**2).sum())))
