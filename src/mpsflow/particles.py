"""Particle storage (struct of arrays); the particle types.

Arrays are flat and per quantity: ``pos`` and ``vel`` are (3, N) so that each component is
contiguous (2D cases carry z = 0); scalars are (N,). No per-particle Python objects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FLUID, WALL, DUMMY, GHOST = 0, 1, 2, 3
"""Particle types. GHOST: a particle that left the domain; it is out of the computation."""

TYPE_NAMES = {FLUID: "fluid", WALL: "wall", DUMMY: "dummy", GHOST: "lost"}


def kernel_weight(r: float, re: float) -> float:
    """docs/method.md eq. (3): W(r) = re / (0.85 r + 0.15 re) - 1 for r < re (scalar, Python)."""
    return re / (0.85 * r + 0.15 * re) - 1.0 if r < re else 0.0


@dataclass
class ParticleSet:
    """All particles of a run. ``id`` is the index at creation, stable across reordering."""

    pos: np.ndarray  # (3, N) float
    vel: np.ndarray  # (3, N) float
    pressure: np.ndarray  # (N,)
    number_density: np.ndarray  # (N,)
    ptype: np.ndarray  # (N,) uint8
    free_surface: np.ndarray  # (N,) uint8: 1 = flagged by the free-surface test (docs/method.md §3)
    id: np.ndarray  # (N,) int64
    body: np.ndarray = None  # (N,) int32: the solid a wall or dummy particle belongs to (0 the tank, k + 1
    # obstacle k; docs/method.md §6); -1 for fluid. Default: fluid -1, every other particle 0.
    pressure_memory: np.ndarray = None  # (N,) P~ of docs/method.md eq. (41) (method.repulsion_memory);
    # default: the pressure
    normal: np.ndarray = None  # (3, N) unit normals of the wall and dummy particles (docs/method.md eqs. 46,
    # 47; mpsflow.normals), only where method.divergence = "wall_normal" uses them; derived, not checkpointed

    def __post_init__(self):
        if self.body is None:
            self.body = np.where((self.ptype == FLUID) | (self.ptype == GHOST), -1, 0).astype(np.int32)
        if self.pressure_memory is None:
            self.pressure_memory = self.pressure.copy()

    @classmethod
    def from_points(cls, pos: np.ndarray, ptype: np.ndarray, dtype=np.float64, body=None) -> "ParticleSet":
        n = pos.shape[1]
        return cls(
            pos=np.ascontiguousarray(pos, dtype=dtype),
            vel=np.zeros((3, n), dtype=dtype),
            pressure=np.zeros(n, dtype=dtype),
            number_density=np.zeros(n, dtype=dtype),
            ptype=np.ascontiguousarray(ptype, dtype=np.uint8),
            free_surface=np.zeros(n, dtype=np.uint8),
            id=np.arange(n, dtype=np.int64),
            body=None if body is None else np.ascontiguousarray(body, dtype=np.int32),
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
        for name in ("pressure", "number_density", "ptype", "free_surface", "id", "body", "pressure_memory"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[order]))
        if self.normal is not None:
            self.normal = np.ascontiguousarray(self.normal[:, order])


_PLACEHOLDER = np.zeros((3, 1))


def normal_or_placeholder(particles: ParticleSet) -> np.ndarray:
    """The particles' wall normals (docs/method.md eqs. 46, 47), or a (3, 1) array of zeros where
    the run does not use them (the PPE kernel's argument must be an array either way)."""
    return _PLACEHOLDER if particles.normal is None else particles.normal
