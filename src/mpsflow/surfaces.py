"""The solid surfaces of a case, for ParaView and the figures (``RUN/geometry/``).

Each solid's surface at t = 0: the tank (a box without its lid when the top is open, or its
mesh without the faces at its rim), the ``[[obstacle]]`` boxes and the ``[[solid]]`` meshes. In
3D they are triangles; a 2D case gets their section by the plane z = 0, as line segments. Each
cell carries ``body``, the number of the solid (as the particles' ``body`` array), so moving
solids can be placed at a frame's time. The bend's channel is its open boxes' union (reservoir,
first reach with the bend square, second reach: manifold3d's boolean union through trimesh), with
its lids (the faces looking up) and an open outlet's end left out.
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


def _bend(bend: dict):
    """The bend's inside as one surface without lids (and without the end of an open outlet)."""
    import trimesh

    from .bend import bend_boxes

    boxes = bend_boxes(bend)
    m = trimesh.boolean.union([trimesh.creation.box(bounds=[lo, hi]) for lo, hi in boxes], engine="manifold")
    # manifold computes in float32: put every vertex back on the boxes' own coordinates
    v = np.array(m.vertices, dtype=float)
    for a in range(3):
        grid = np.unique(np.concatenate([[lo[a], hi[a]] for lo, hi in boxes]))
        k = np.clip(np.searchsorted(grid, v[:, a]), 1, len(grid) - 1)
        near = np.where(np.abs(grid[k - 1] - v[:, a]) <= np.abs(grid[k] - v[:, a]), grid[k - 1], grid[k])
        v[:, a] = np.where(np.abs(near - v[:, a]) <= 1e-5 * max(1.0, float(np.abs(grid).max())), near, v[:, a])
    faces = np.asarray(m.faces)
    keep = m.face_normals[:, 2] < 0.5  # a lid looks up (the inside's outward normal is +z)
    if bend["outlet"] == "open":  # the second reach's end: the face across the outlet
        lo, hi = boxes[-1]
        y_end = hi[1] if bend["turn"] == "left" else lo[1]
        keep &= ~(np.abs(v[faces, 1] - y_end).max(axis=1) <= 1e-9)
    return v, faces[keep]


def solid_surfaces(case) -> Surfaces | None:
    """The surfaces of the case's solids (None when there are none)."""
    dim = case.dim
    parts = []
    if case.bend.get("enabled"):
        parts.append((0, *_bend(case.bend)))
    elif "tank" in case.meshes:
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
