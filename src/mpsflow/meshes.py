"""Triangle meshes in a case (docs/method.md §5, "Geometry from meshes"): a ``[[solid]]``, a
``[[fluid]]`` region or the ``[tank]`` given as an STL / OBJ / PLY surface.

Reading, placing (scale, rotation, translation), closing and measuring a mesh is trimesh's work;
the signed distance of lattice points to it is libigl's (an AABB tree in C++, the sign from the
surface's pseudonormals). Both are imported here only, when a case uses a mesh: the box and bend
cases, and the GPU machine, need neither.

The lattice needs the exact distance only near a surface (the wall and dummy layers, the half
spacing a fluid point keeps from a solid): :func:`grid_signed_distance` asks libigl for distances
within a band and gives every point farther away the sign of its connected far region (one exact
query per region), since a band wider than a spacing separates the inside's far points from the
outside's on the lattice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import CaseError

FORMATS = (".stl", ".obj", ".ply", ".off")


@dataclass
class Mesh:
    """A placed, closed triangle surface: vertices (V, 3) [m], faces (F, 3) and where it came from."""

    vertices: np.ndarray
    faces: np.ndarray
    key: str  # the case key that names it, e.g. "solid[0].mesh"
    source: Path  # the file it was read from

    @property
    def bounds(self) -> np.ndarray:
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def trimesh(self):
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)


def rotation_matrix(degrees) -> np.ndarray:
    """Rotation by ``degrees`` = (rx, ry, rz) about the fixed x, then y, then z axis."""
    rx, ry, rz = (math.radians(float(a)) for a in degrees)
    cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), math.cos(rz), math.sin(rz)
    mx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    my = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    mz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return mz @ my @ mx


def resolve(path: str, case_path) -> Path:
    p = Path(path)
    return p if p.is_absolute() else Path(case_path).parent / p


def load(entry: dict, section: str, case_path, open_top: bool = False) -> Mesh:
    """See :func:`_load`; numerical warnings of a degenerate mesh are not printed (its error is)."""
    import warnings

    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        return _load(entry, section, case_path, open_top)


def _load(entry: dict, section: str, case_path, open_top: bool = False) -> Mesh:
    """Read ``entry["mesh"]`` (relative to the case file), scale, rotate and translate it, and
    check it: readable, triangles, finite, closed (a tank with ``open_top`` may be open at its
    top: its holes there are closed with flat fans), with a volume. Raises :class:`CaseError`
    naming the file, the key and the fix."""
    import trimesh

    key = f"{section}.mesh"
    src = resolve(entry["mesh"], case_path)
    where = f"{case_path}: [{key}] {entry['mesh']!r}"
    if not src.is_file():
        raise CaseError(f"{where}: no such mesh file ({src}); give a path relative to the case file")
    if src.suffix.lower() not in FORMATS:
        raise CaseError(f"{where}: unknown mesh format {src.suffix!r}; use one of {', '.join(FORMATS)}")
    try:
        tm = trimesh.load_mesh(src, process=False)
    except Exception as e:  # any reader failure is the file's fault: one line, no traceback
        raise CaseError(f"{where}: cannot be read as a triangle mesh ({type(e).__name__}: {e}); "
                        "export it again as STL or OBJ") from None
    if not isinstance(tm, trimesh.Trimesh) or len(tm.faces) == 0:
        raise CaseError(f"{where}: holds no triangles; export the solid as one triangle surface")
    v = np.asarray(tm.vertices, dtype=np.float64)
    if not np.all(np.isfinite(v)):
        raise CaseError(f"{where}: has vertices that are NaN or infinite; repair the mesh in its CAD tool")
    scale = entry.get("scale", 1.0)
    v = v * scale @ rotation_matrix(entry.get("rotate", [0.0, 0.0, 0.0])).T + np.asarray(entry.get("translate", [0.0, 0.0, 0.0]))
    tm = trimesh.Trimesh(v, np.asarray(tm.faces, dtype=np.int64), process=True)  # merges duplicate STL vertices
    tm.remove_unreferenced_vertices()
    if not tm.is_watertight and open_top:
        top = tm.vertices[:, 2].max()
        edges = tm.edges_sorted[trimesh.grouping.group_rows(tm.edges_sorted, require_count=1)]
        height = np.ptp(tm.vertices[:, 2])
        if np.all(np.abs(tm.vertices[edges.ravel(), 2] - top) <= 1e-6 * max(height, 1e-12)):
            trimesh.repair.fill_holes(tm)
    if not tm.is_watertight:
        hint = ("it may be open only at its top (the rim, the highest z), with tank.open_top = true"
                if section == "tank" else "close it (every edge shared by two triangles) in its CAD tool")
        raise CaseError(f"{where}: the surface is not closed; {hint}")
    if not tm.is_winding_consistent:
        raise CaseError(f"{where}: its triangles are not consistently oriented; fix the normals in its CAD tool")
    if tm.volume < 0:
        tm.invert()
    if tm.volume <= 1e-12 * max(np.ptp(tm.vertices, axis=0).max(), 1e-12) ** 3:
        raise CaseError(f"{where}: encloses no volume (zero volume after scale = {scale:g}); check the file and its scale")
    return Mesh(np.ascontiguousarray(tm.vertices, dtype=np.float64), np.ascontiguousarray(tm.faces, dtype=np.int64),
                key=key, source=src)


def signed_distance(mesh: Mesh, points: np.ndarray, band: float | None = None) -> np.ndarray:
    """Signed distance [m] of ``points`` (N, 3) to the surface, negative inside (libigl). With
    ``band``, points farther than it get NaN."""
    import igl

    kw = {} if band is None else {"lower_bound": -band, "upper_bound": band}
    s = igl.signed_distance(np.ascontiguousarray(points, dtype=np.float64), mesh.vertices, mesh.faces,
                            sign_type=igl.SIGNED_DISTANCE_TYPE_PSEUDONORMAL, **kw)[0]
    return np.asarray(s, dtype=np.float64)


def grid_signed_distance(mesh: Mesh, origin, shape, l0: float, band: float) -> np.ndarray:
    """Signed distance of the lattice points origin + l0 i (i < shape; 2D cases: the plane z = 0)
    to the surface, negative inside: exact within ``band`` of it, -inf / +inf beyond (inside /
    outside). ``band`` must exceed l0 (see the module's docstring)."""
    from scipy import ndimage

    dim = len(shape)
    origin = np.asarray(origin, dtype=float)
    out = np.full(shape, np.inf)
    lo = np.floor((mesh.bounds[0][:dim] - band - origin) / l0).astype(int)
    hi = np.ceil((mesh.bounds[1][:dim] + band - origin) / l0).astype(int) + 1
    lo, hi = np.maximum(lo, 0), np.minimum(hi, shape)
    if np.any(hi <= lo):
        return out
    axes = [origin[a] + l0 * np.arange(lo[a], hi[a]) for a in range(dim)]
    grid = np.meshgrid(*axes, indexing="ij")
    sub = grid[0].shape
    pts = np.zeros((grid[0].size, 3))
    for a in range(dim):
        pts[:, a] = grid[a].ravel()
    s = signed_distance(mesh, pts, band).reshape(sub)
    far = np.isnan(s)
    if far.any():
        labels, count = ndimage.label(far)
        _, first = np.unique(labels.ravel(), return_index=True)
        first = first[1:] if labels.ravel()[first[0]] == 0 else first  # label 0 is the band
        sign = signed_distance(mesh, pts[first])
        s[far] = np.where(sign[labels[far] - 1] < 0, -np.inf, np.inf)
    out[tuple(slice(lo[a], hi[a]) for a in range(dim))] = s
    return out


def section_segments(mesh: Mesh, z: float = 0.0) -> np.ndarray:
    """(K, 2, 3) line segments where the surface crosses the plane at height ``z`` (trimesh)."""
    from trimesh.intersections import mesh_plane

    return np.asarray(mesh_plane(mesh.trimesh(), plane_normal=[0.0, 0.0, 1.0], plane_origin=[0.0, 0.0, z]))
