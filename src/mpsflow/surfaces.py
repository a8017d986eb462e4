"""The solid surfaces of a case, for ParaView and the figures (``RUN/geometry/``).

Each solid's surface at t = 0: the tank (a box without its lid when the top is open, or its
mesh without the faces at its rim), the ``[[obstacle]]`` boxes and the ``[[solid]]`` meshes. In
3D they are triangles; a 2D case gets their section by the plane z = 0, as line segments. Each
cell carries ``body``, the number of the solid (as the particles' ``body`` array), so moving
solids can be placed at a frame's time. The bend's channel is not written (its boxes overlap).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_BOX_FACES = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                       [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
_TOP_FACES = (2, 3)  # the two triangles of the box's z = max face


@dataclass
class Surfaces:
    """Points (P, 3), cells (C, 2) segments in 2D or (C, 3) triangles in 3D, and each cell's body."""

    points: np.ndarray
    cells: np.ndarray
    body: np.ndarray

    @property
    def kind(self) -> str:
        return "line" if self.cells.shape[1] == 2 else "triangle"

    def moved(self, displacement: np.ndarray) -> np.ndarray:
        """The points with each body's displacement (bodies, 3) applied (points shared by no two bodies)."""
        pts = self.points.copy()
        owner = np.zeros(len(pts), dtype=np.int64)
        owner[self.cells.ravel()] = np.repeat(self.body, self.cells.shape[1])
        return pts + displacement[owner]


def _box(lo, hi, dim: int, lid: bool):
    if dim == 3:
        (x0, y0, z0), (x1, y1, z1) = lo, hi
        corners = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                            [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], dtype=float)
        return corners, (_BOX_FACES if lid else np.delete(_BOX_FACES, _TOP_FACES, axis=0))
    # 2D: the rectangle's sides in the x-y plane (y up); without the lid, no top side
    quad = np.array([[lo[0], lo[1], 0.0], [hi[0], lo[1], 0.0], [hi[0], hi[1], 0.0], [lo[0], hi[1], 0.0]])
    segs = [[0, 1], [1, 2], [3, 0]] + ([[2, 3]] if lid else [])
    return quad, np.array(segs)


def _mesh(m, dim: int, drop_rim: bool):
    if dim == 2:
        from .meshes import section_segments

        seg = section_segments(m, 0.0).reshape(-1, 3)
        return seg, np.arange(len(seg)).reshape(-1, 2)
    faces = m.faces
    if drop_rim:
        top = m.vertices[:, 2].max()
        at_top = np.abs(m.vertices[faces, 2] - top).max(axis=1) <= 1e-9 * max(np.ptp(m.vertices[:, 2]), 1e-12)
        faces = faces[~at_top]
    return m.vertices, faces


def solid_surfaces(case) -> Surfaces | None:
    """The surfaces of the case's solids (None for the bend case, or when there are none)."""
    if case.bend.get("enabled"):
        return None
    dim = case.dim
    parts = []
    if "tank" in case.meshes:
        parts.append((0, *_mesh(case.meshes["tank"], dim, drop_rim=case.tank["open_top"])))
    else:
        parts.append((0, *_box(np.array(case.tank["inner_min"]), np.array(case.tank["inner_max"]), dim,
                               lid=not case.tank["open_top"])))
    for j, ob in enumerate(case.obstacle):
        parts.append((j + 1, *_box(np.array(ob["min"]), np.array(ob["max"]), dim, lid=True)))
    for k in range(len(case.data["solid"])):
        parts.append((len(case.obstacle) + 1 + k, *_mesh(case.meshes[f"solid[{k}]"], dim, drop_rim=False)))
    points, cells, body, base = [], [], [], 0
    for b, pts, conn in parts:
        if len(conn) == 0:
            continue
        points.append(pts)
        cells.append(conn + base)
        body.append(np.full(len(conn), b, dtype=np.int32))
        base += len(pts)
    if not cells:
        return None
    return Surfaces(np.vstack(points).astype(np.float64), np.vstack(cells).astype(np.int64), np.concatenate(body))


def write(path, surfaces: Surfaces, displacement: np.ndarray | None = None) -> None:
    """The surfaces as a VTU file (cell array ``body``), moved by ``displacement`` (bodies, 3)."""
    from .output import write_vtu

    pts = surfaces.points if displacement is None else surfaces.moved(displacement)
    write_vtu(path, pts, [(surfaces.kind, surfaces.cells)], cell_data={"body": [surfaces.body]})
