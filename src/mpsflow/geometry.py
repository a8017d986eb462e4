"""Geometry: fluid, wall and dummy particles on the lattice of a case (docs/method.md §5).

Every particle sits on one lattice, x = inner_min + (i + 1/2) l0 with integer i. A boolean grid
marks the open space (the tank's inside minus obstacles); solid lattice points get their layer
depth from the open space by a Chebyshev distance (a 3×3(×3) dilation per layer, so corners are
filled): depth 1..wall_layers are wall particles, the next dummy_layers are dummy particles,
deeper solid points are dropped. Fluid particles are the open points inside a fluid block, or,
with ``case.fluid_lattice = "close_packed"``, the open points of a hexagonal / FCC fill of each
block (:mod:`mpsflow.lattice`). The top of the tank is open (``tank.open_top``): the grid ends at
its rim.

Meshes (docs/method.md §5, "Geometry from meshes"; :mod:`mpsflow.meshes`): a tank mesh's inside
is open, a ``[[solid]]``'s inside is not; a solid point's layer is counted from its signed
distance d to the mesh surface, depth = ceil(d / l0 + 1/2) (docs/method.md eq. 28: slanted and curved walls get
complete layers; for a box's faces this is the count the dilation gives), among the points the
dilation reaches; a point in several solids takes its deepest count. The layers are centred on
the surface (a point less than l0 / 2 outside it is in the first layer), so no fluid point lies
closer than l0 / 2 to a solid. A ``[[fluid]]`` mesh fills its open inside points. A solid with a
motion of its own (docs/method.md §6) is not cut out of the open space: it gets its own layers at
the open points, and the fixed walls under and beside it stay complete. With a close-packed fluid
a fixed solid mesh's layers are points of the fluid's own lattice instead (so the fill is complete
beside a slanted or curved wall), clear of the square lattice's walls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bend import bend_boxes
from .config import Case
from .errors import CaseError
from .lattice import close_packed_fill
from .particles import DUMMY, FLUID, WALL, ParticleSet

CLEARANCE = 0.7  # close-packed fluid points keep at least this many l0 from wall and dummy particles


# Memory of a run per particle (all arrays, neighbour list and PPE matrix, float64): an upper bound,
# with a margin over docs/performance.md's "Memory per particle".
BYTES_PER_PARTICLE = {2: 700, 3: 1500}


def _memory_bytes() -> int:
    """Physical memory of this machine (bytes); a large default where it cannot be read."""
    import os

    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 64 * 2**30


@dataclass(frozen=True)
class Domain:
    """Where fluid may be: inside the box ``lo``..``hi`` and not inside a solid beyond its wall
    layer. ``solid`` marks the lattice points (origin ``solid_origin``, spacing l0, shape (nx, ny, nz))
    that are dummy particles or solid interior; a fluid particle whose nearest lattice point is one
    of them has penetrated a wall and is taken out of the computation."""

    lo: np.ndarray  # (3,)
    hi: np.ndarray  # (3,)
    solid: np.ndarray = None  # (nx, ny, nz) uint8
    solid_origin: np.ndarray = None  # (3,)
    l0: float = 0.0


@dataclass
class Lattice:
    origin: np.ndarray  # (dim,) position of lattice index 0 (a point centre)
    shape: tuple
    l0: float

    def centres(self, axis: int) -> np.ndarray:
        return self.origin[axis] + self.l0 * np.arange(self.shape[axis])


def _inside(lat: Lattice, lo, hi) -> np.ndarray:
    """Boolean grid: lattice points whose centre lies strictly inside the box [lo, hi]."""
    dim = len(lat.shape)
    eps = 1e-6 * lat.l0
    masks = [(lat.centres(a) > lo[a] + eps) & (lat.centres(a) < hi[a] - eps) for a in range(dim)]
    out = masks[0]
    for a in range(1, dim):
        out = np.expand_dims(out, -1) & masks[a].reshape((1,) * a + (-1,))
    return out


def _dilate(mask: np.ndarray) -> np.ndarray:
    """One step of dilation with the full 3×3(×3) neighbourhood (Chebyshev distance 1)."""
    out = mask.copy()
    for axis in range(mask.ndim):
        grown = out.copy()
        lo = [slice(None)] * mask.ndim
        hi = [slice(None)] * mask.ndim
        lo[axis], hi[axis] = slice(1, None), slice(None, -1)
        grown[tuple(lo)] |= out[tuple(hi)]
        grown[tuple(hi)] |= out[tuple(lo)]
        out = grown
    return out


def classify_solid(open_mask: np.ndarray, wall_layers: int, dummy_layers: int) -> np.ndarray:
    """Layer depth of every point: 0 open or too deep, k >= 1 the k-th solid layer."""
    depth = np.zeros(open_mask.shape, dtype=np.int8)
    reached = open_mask.copy()
    for k in range(1, wall_layers + dummy_layers + 1):
        grown = _dilate(reached)
        depth[grown & ~reached] = k
        reached = grown
    return depth


def build_particles(case: Case) -> tuple[ParticleSet, Domain]:
    """Particles of a case: an open-top tank (``[tank]``) or the dam-break bend (``[bend]``),
    with obstacles and fluid blocks."""
    return build_bend(case) if case.bend.get("enabled") else build_tank(case)


def build_tank(case: Case) -> tuple[ParticleSet, Domain]:
    """A tank (inner box or mesh; open-top unless ``tank.open_top = false``), obstacles, solids
    and fluid."""
    from .config import box_of

    lo, hi = (np.array(v, dtype=float) for v in box_of(case.data, case.dim, case.meshes, "tank"))
    boxes = [] if "tank" in case.meshes else [(lo, hi)]
    return _build(case, boxes, lo, hi, anchor=lo, splash=hi[case.dim - 1] - lo[case.dim - 1])


def build_bend(case: Case) -> tuple[ParticleSet, Domain]:
    """The dam-break channel with a 90° bend; the reservoir holds water_depth of water at rest."""
    b = case.bend
    boxes = bend_boxes(b)
    lo = np.min([bx[0] for bx in boxes], axis=0)
    hi = np.max([bx[1] for bx in boxes], axis=0)
    open_end = None if b["outlet"] != "open" else ("y+" if b["turn"] == "left" else "y-")
    return _build(case, boxes, lo, hi, anchor=np.zeros(3), splash=b["reservoir_height"], open_end=open_end)


def _close_packed_fluid(lat: Lattice, blocks, open_mask: np.ndarray, solid_particle: np.ndarray,
                        solid_side=None) -> np.ndarray:
    """(dim, N) close-packed fluid points of the blocks (``case.fluid_lattice``): one
    :func:`lattice.close_packed_fill` of the blocks' bounding box (so that blocks that meet share
    one lattice), keeping the points inside a block whose nearest square-lattice point is open and
    that lie at least ``CLEARANCE`` l0 from every wall and dummy particle (``solid_particle``
    marks their lattice points) and, with ``solid_side`` ((points, their nearest lattice points)
    -> bool), not on a fixed mesh solid's side of its surface plus l0 / 2 (its particles are on
    this lattice, :func:`_close_packed_mesh_walls`)."""
    dim = len(lat.shape)
    shape = np.array(lat.shape)[:, None]
    lo, hi = _blocks_box(blocks, dim)
    pts = close_packed_fill(dim, lat.l0, lo, hi)
    ok = np.zeros(pts.shape[1], dtype=bool)
    for b in blocks:
        ok |= np.all((pts > np.array(b["min"])[:dim, None]) & (pts < np.array(b["max"])[:dim, None]), axis=0)
    near = np.rint((pts - lat.origin[:, None]) / lat.l0).astype(np.int64)
    ok &= np.all((near >= 0) & (near < shape), axis=0)
    ok[ok] = open_mask[tuple(near[:, ok])]
    ok &= ~_too_close(lat, pts, near, ok, solid_particle)
    if solid_side is not None:
        ok[ok] = ~solid_side(pts[:, ok], near[:, ok])
    return pts[:, ok]


def _blocks_box(blocks, dim: int):
    return (np.min([np.array(b["min"])[:dim] for b in blocks], axis=0),
            np.max([np.array(b["max"])[:dim] for b in blocks], axis=0))


def _too_close(lat: Lattice, pts: np.ndarray, near: np.ndarray, ok: np.ndarray, solid_particle: np.ndarray):
    """Which of the points ``ok`` lie closer than ``CLEARANCE`` l0 to a marked lattice point."""
    dim = len(lat.shape)
    shape = np.array(lat.shape)[:, None]
    close = np.zeros_like(ok)
    for off in np.ndindex(*([3] * dim)):
        idx = near + (np.array(off) - 1)[:, None]
        inside = ok & np.all((idx >= 0) & (idx < shape), axis=0)
        gap = pts[:, inside] - (lat.origin[:, None] + lat.l0 * idx[:, inside])
        close[inside] |= solid_particle[tuple(idx[:, inside])] & ((gap ** 2).sum(axis=0) < (CLEARANCE * lat.l0) ** 2)
    return close


def _mesh_into(case: Case, names, pts: np.ndarray, band):
    """Distance of ``pts`` (dim, N) into the solid side of the meshes ``names`` plus l0 / 2 (the
    deepest of them; -inf beyond ``band``) and the index in ``names`` of that mesh."""
    from .meshes import signed_distance

    p3 = np.zeros((pts.shape[1], 3))
    p3[:, :pts.shape[0]] = pts.T
    into = np.full((len(names), pts.shape[1]), -np.inf)
    for k, name in enumerate(names):
        s = signed_distance(case.meshes[name], p3, band)
        into[k] = np.where(np.isnan(s), -np.inf, -s + 0.5 * case.l0)
    return into.max(axis=0), into.argmax(axis=0)


def _solid_side(case: Case, names, pts: np.ndarray, deep: np.ndarray) -> np.ndarray:
    """Which of ``pts`` lie on the solid side of the meshes ``names`` plus l0 / 2; ``deep``
    marks the points whose nearest lattice point is inside a mesh (the exact distance, the others
    within a band of 2 l0: a point outside it is farther than l0 / 2 from the surface's solid
    side, since its lattice point, 0.71 l0 away at most, is not)."""
    out = np.zeros(pts.shape[1], dtype=bool)
    for sel, band in ((deep, None), (~deep, 2.0 * case.l0)):
        if sel.any():
            out[sel] = _mesh_into(case, names, pts[:, sel], band)[0] > MESH_TOL * case.l0
    return out


def _close_packed_mesh_walls(case: Case, lat: Lattice, blocks, names, bodies, region: np.ndarray,
                             solid_particle: np.ndarray):
    """The wall and dummy particles of the fixed mesh solids ``names`` (bodies ``bodies``) on the
    close-packed fluid lattice (docs/method.md §5, "Geometry from meshes"): the points of
    :func:`lattice.close_packed_fill` continued over the grid, in layer (28) 1 .. wall + dummy
    layers, whose nearest square-lattice point is in ``region`` (the tank's open inside) and that
    keep ``CLEARANCE`` l0 from the square lattice's wall and dummy particles (``solid_particle``:
    the tank's and the box obstacles'). Returns (pos (dim, N), ptype, body)."""
    dim, l0 = len(lat.shape), lat.l0
    wl, dl = case.walls["wall_layers"], case.walls["dummy_layers"]
    lo, hi = _blocks_box(blocks, dim)
    glo = lat.origin - 0.5 * l0
    pts = close_packed_fill(dim, l0, lo, hi, extent=(glo, glo + l0 * np.array(lat.shape)))
    near = np.rint((pts - lat.origin[:, None]) / l0).astype(np.int64)
    ok = np.all((near >= 0) & (near < np.array(lat.shape)[:, None]), axis=0)
    ok[ok] = region[tuple(near[:, ok])]
    into, which = _mesh_into(case, names, pts[:, ok], (wl + dl + 1) * l0)
    layer = np.where(into > MESH_TOL * l0, np.ceil(np.maximum(into, 0.0) / l0 - MESH_TOL), 0)
    keep = (layer >= 1) & (layer <= wl + dl)
    ok[ok] = keep
    layer, which = layer[keep], which[keep]
    close = _too_close(lat, pts, near, ok, solid_particle)
    far = ~close[ok]
    ptype = np.where(layer[far] <= wl, WALL, DUMMY).astype(np.uint8)
    return pts[:, ok][:, far], ptype, np.asarray(bodies, dtype=np.int32)[which[far]]


MESH_TOL = 1e-4  # in l0: a lattice point this close to a mesh surface counts as on it (STL stores float32: 6e-8 relative)


def _mesh_distances(case: Case, lat: Lattice, layers: int):
    """Signed distances of the lattice points to the case's meshes ({"tank" | "solid[k]" |
    "fluid[i]": grid}, :func:`meshes.grid_signed_distance`), which points each solid mesh (and the
    tank mesh's outside) makes solid, and the layer count each point gets from them (0 where
    none; docs/method.md §5): a point at distance d into the solid side, d > -l0 / 2, is solid,
    in layer ceil(d / l0 + 1/2). The layers are centred on the surface, so the lattice stays
    complete across a slanted or curved wall and no fluid point lies closer than l0 / 2 to it;
    a box whose faces lie halfway between lattice points gets the box's own particles."""
    shape, l0 = lat.shape, lat.l0
    depth = np.zeros(shape, dtype=np.int8)
    if not case.meshes:
        return depth, {}, {}, {}
    from .meshes import grid_signed_distance

    band = (layers + 1) * l0
    sdf = {name: grid_signed_distance(m, lat.origin, shape, l0, band) for name, m in case.meshes.items()}
    solid, own = {}, {}
    for name, s in sdf.items():
        if name.startswith("fluid"):
            continue
        into = (s if name == "tank" else -s) + 0.5 * l0  # distance into the solid side, plus l0 / 2
        solid[name] = into > MESH_TOL * l0
        count = np.where(solid[name], np.minimum(np.ceil(np.where(solid[name], into, 0.0) / l0 - MESH_TOL), 127),
                         0).astype(np.int8)
        if name.startswith("solid") and case.data["solid"][int(name[6:-1])].get("motion", "none") != "none":
            own[name] = count  # a moving solid's own layers, not merged with the fixed walls'
        else:
            depth = np.maximum(depth, count)
    return depth, solid, sdf, own


def _mesh_fluid(case: Case, i: int, inside: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """The lattice points a [[fluid]] mesh fills; an error when it holds none, or none outside
    the solids."""
    key, name = f"fluid[{i}].mesh", case.fluid[i]["mesh"]
    if not inside.any():
        raise CaseError(f"{case.path}: [{key}] {name!r} holds no lattice point at spacing {case.l0:g} m; "
                        "make it larger than l0 (check its scale) or refine case.spacing")
    if not (inside & allowed).any():
        raise CaseError(f"{case.path}: [{key}] {name!r} lies inside a solid or the tank's walls (no point of it "
                        "is open); move it into the open part of the tank")
    return inside


def _build(case: Case, boxes, lo, hi, anchor, splash: float, open_end=None) -> tuple[ParticleSet, Domain]:
    """Particles on the lattice x = anchor + (i + 1/2) l0 from the open boxes, obstacles and fluid
    blocks. The grid spans the boxes plus wall and dummy layers on every side but the top (open)
    and, for an open outlet ('y+' or 'y-'), its end."""
    dim, l0 = case.dim, case.l0
    lo, hi, anchor = (np.asarray(v, dtype=float)[:dim] for v in (lo, hi, anchor))
    layers = case.walls["wall_layers"] + case.walls["dummy_layers"]
    imin = np.floor((lo - anchor) / l0 + 1e-9).astype(int) - layers
    imax = np.ceil((hi - anchor) / l0 - 1e-9).astype(int) + layers  # exclusive
    open_top = case.bend.get("enabled") or case.tank["open_top"]
    if open_top:  # the grid ends with the last lattice row below the rim (no layers, no lid above it)
        imax[dim - 1] = int(np.ceil((hi[dim - 1] - anchor[dim - 1]) / l0 - 0.5 - 1e-9))
    else:
        splash = 0.0
    if open_end == "y+":
        imax[1] -= layers
    elif open_end == "y-":
        imin[1] += layers
    shape = tuple(int(v) for v in imax - imin)
    origin = anchor + (imin + 0.5) * l0
    lat = Lattice(origin=origin, shape=shape, l0=l0)
    npts = int(np.prod(shape))
    ram = _memory_bytes()
    if npts > 400_000_000 or npts * 12 > 0.5 * ram:
        raise CaseError(f"{case.path}: [case.spacing] l0 = {l0:g} m gives a lattice of {npts:,} points; "
                        "that is beyond this machine's memory, use a coarser spacing")
    wl, dl = case.walls["wall_layers"], case.walls["dummy_layers"]
    open_mask = np.zeros(shape, dtype=bool)
    for blo, bhi in boxes:
        open_mask |= _inside(lat, blo[:dim], bhi[:dim])
    mesh_depth, mesh_solid, sdf, moving_depth = _mesh_distances(case, lat, layers)
    if "tank" in mesh_solid:
        open_mask |= ~mesh_solid["tank"]
    # the solid each point belongs to (docs/method.md §6): 0 the tank, k + 1 obstacle k. A fixed
    # obstacle is cut out of the open space; a moving one is not (the tank's walls under and beside
    # it stay complete for when it has moved away) and gets its own layers inside its box.
    body = np.zeros(shape, dtype=np.int32)
    moving = np.zeros(shape, dtype=np.int8)  # 0, or the layer depth of a moving obstacle's point
    for j, ob in enumerate(case.obstacle):
        box = _inside(lat, np.array(ob["min"]), np.array(ob["max"]))
        body[box] = j + 1
        if ob["motion"] == "none":
            open_mask &= ~box
        else:
            own = classify_solid(~box, wl, dl)
            moving[box] = own[box]
    open_before = open_mask.copy()  # the open space before the fixed mesh solids are cut out of it
    for k in range(len(case.data["solid"])):
        inside = mesh_solid[f"solid[{k}]"]
        if f"solid[{k}]" not in moving_depth:  # a fixed solid is cut out of the open space
            open_mask &= ~inside
            body[inside] = len(case.obstacle) + 1 + k
    depth = classify_solid(open_mask, wl, dl)
    reached = depth >= 1
    depth[reached] = np.maximum(depth[reached], mesh_depth[reached])
    depth[moving > 0] = moving[moving > 0]
    for name, own in moving_depth.items():  # a moving solid: its own layers (eq. 28) at the open points (the
        # fixed walls under and beside it stay complete for when it has moved away)
        mine = (own >= 1) & (depth == 0) & open_mask
        depth[mine] = own[mine]
        body[mine] = len(case.obstacle) + 1 + int(name[6:-1])
    open_fluid = open_mask & ~(body > 0)  # no fluid inside an obstacle's box, moving or not
    fluid = np.zeros_like(open_mask)
    blocks = [b for b in case.fluid if b["mesh"] is None]
    if case.bend.get("enabled"):
        b = case.bend
        blocks.append({"min": [0.0, 0.0, 0.0], "max": [b["reservoir_length"], b["reservoir_width"], b["water_depth"]]})
    close_packed = case.data["case"]["fluid_lattice"] == "close_packed"
    solid_particle = (depth >= 1) & (depth <= wl + dl)
    # with a close-packed fluid, a fixed mesh solid's wall and dummy particles are on the fluid's
    # lattice, not the square one (docs/method.md §5): no holes where the fill meets a slanted wall
    fixed = [f"solid[{k}]" for k in range(len(case.data["solid"])) if f"solid[{k}]" not in moving_depth]
    cut = np.zeros_like(open_mask)
    mesh_walls = (np.zeros((dim, 0)), np.zeros(0, np.uint8), np.zeros(0, np.int32))
    if close_packed and fixed:
        for name in fixed:
            cut |= mesh_solid[name] & open_before
        solid_particle &= ~cut
        mesh_walls = _close_packed_mesh_walls(case, lat, blocks, fixed,
                                              [len(case.obstacle) + 1 + int(n[6:-1]) for n in fixed],
                                              open_before, solid_particle)
    extra = np.zeros((dim, 0))
    if close_packed:
        side = (lambda q, near: _solid_side(case, fixed, q, cut[tuple(near)])) if fixed else None
        extra = _close_packed_fluid(lat, blocks, open_fluid | cut, solid_particle, side)
    if not close_packed:
        for blk in blocks:
            fluid |= _inside(lat, np.array(blk["min"]), np.array(blk["max"]))
        for i, blk in enumerate(case.fluid):
            if blk["mesh"] is not None:
                fluid |= _mesh_fluid(case, i, sdf[f"fluid[{i}]"] < -MESH_TOL * l0, open_fluid)
        fluid &= open_fluid
    if not fluid.any() and extra.shape[1] == 0:
        raise CaseError(f"{case.path}: [fluid] the fluid blocks contain no particle at spacing {l0:g} m; "
                        "make them larger than l0 or refine case.spacing")
    ptype = np.full(open_mask.shape, 255, dtype=np.uint8)
    ptype[fluid] = FLUID
    ptype[(depth >= 1) & (depth <= wl)] = WALL
    ptype[(depth > wl) & (depth <= wl + dl)] = DUMMY
    ptype[cut] = 255  # on the close-packed lattice instead (mesh_walls)
    keep = ptype != 255
    n_particles = int(np.count_nonzero(keep)) + extra.shape[1] + mesh_walls[0].shape[1]
    need = n_particles * BYTES_PER_PARTICLE[dim]
    if need > 0.7 * ram:
        raise CaseError(f"{case.path}: [case.spacing] l0 = {l0:g} m gives {n_particles:,} particles, about "
                        f"{need / 2**30:.1f} GiB; this machine has {ram / 2**30:.1f} GiB: use a coarser spacing")
    idx = np.nonzero(keep)
    nsq, nmw = len(idx[0]), mesh_walls[0].shape[1]
    pos = np.zeros((3, nsq + nmw + extra.shape[1]))
    for a in range(dim):
        pos[a, :nsq] = lat.origin[a] + l0 * idx[a]
    pos[:dim, nsq:nsq + nmw] = mesh_walls[0]
    pos[:dim, nsq + nmw:] = extra
    types = np.concatenate([ptype[keep], mesh_walls[1], np.full(extra.shape[1], FLUID, np.uint8)])
    bodies = np.concatenate([np.where(ptype[keep] == FLUID, -1, body[keep]), mesh_walls[2],
                             np.full(extra.shape[1], -1)])
    particles = ParticleSet.from_points(pos, types, body=bodies)
    dlo = np.zeros(3)
    dhi = np.zeros(3)
    dlo[:dim] = lat.origin - l0
    dhi[:dim] = lat.origin + l0 * (np.array(shape) - 1) + l0
    dhi[dim - 1] += splash  # room for splashes above the rim
    if case.tank.get("enabled") and case.tank["motion"] != "none":  # the domain holds the tank's whole travel
        from .motion import from_section

        _, d = from_section(case.tank, "tank", case.path, dim).samples(case.time["end_time"])
        dlo += np.minimum(d.min(axis=1), 0.0)
        dhi += np.maximum(d.max(axis=1), 0.0)
    if dim == 2:
        dlo[2], dhi[2] = -l0, l0
    solid = (~open_mask) & ((depth == 0) | (depth > wl))
    solid3 = solid.reshape(solid.shape + (1,) * (3 - dim)).astype(np.uint8)
    sorigin = np.zeros(3)
    sorigin[:dim] = lat.origin
    return particles, Domain(lo=dlo, hi=dhi, solid=np.ascontiguousarray(solid3), solid_origin=sorigin, l0=l0)
