"""Neighbour search: a cell-linked list by counting sort, then one padded neighbour list.

At the positions r^n of a step, particles are binned into cubic cells of width w >= the
search radius r_s = re_max + skin, and every particle collects the indices of all particles
within r_s: the k-th neighbour of i is ``nbr[nbr_base[i] + k * stride]`` for k < ``nbr_count[i]``
(unsigned indices). The CPU stores compressed rows (stride 1: a count pass, a prefix sum, a fill
pass); the GPU a fixed-width column-major table (base i, stride N), coalesced across threads.
The skin covers the relative motion of two particles during the step, so that every operator of
the step, at r^n or at r*, finds all its neighbours within its own radius in this one list: the
cells are as wide as re_max + 2 courant_max l0 (the largest skin), and each step's list uses the
skin its speed needs, 2.5 |V|max dt + 0.05 l0 (at least 0.1 l0, ``Parameters.skin_for``), which
shortens the list by a third in a slow flow without changing any sum. The time step checks the
real displacement and rebuilds at r* (with the largest skin) if it ever exceeds the skin. A list
is kept for the following steps while every particle's displacement since the build, plus the
step's expected motion, stays within half the skin (``Simulation.build_neighbours``): in a slow
flow one search serves several steps.

The per-particle functions are ``register_jitable``: the CPU backend calls them from ``prange``
loops, the CUDA backend from ``cuda.jit`` kernels (one source, two devices).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from numba.extending import register_jitable

from .particles import DUMMY, FLUID, GHOST


@dataclass(frozen=True)
class CellGrid:
    """Cells of width ``width`` covering the domain box, starting at ``origin``."""

    origin: tuple  # 3 floats
    width: float
    shape: tuple  # (nx, ny, nz)

    @classmethod
    def cover(cls, lo, hi, width):
        shape = tuple(max(1, int(math.ceil((hi[a] - lo[a]) / width)) + 1) for a in range(3))
        return cls(origin=tuple(float(x) for x in lo), width=float(width), shape=shape)

    @property
    def ncells(self) -> int:
        return self.shape[0] * self.shape[1] * self.shape[2]


@register_jitable
def cell_of(x, y, z, ox, oy, oz, inv_w, nx, ny, nz):
    """Linear cell index of a point; points outside the grid go to the extra cell nx*ny*nz."""
    cx = int(math.floor((x - ox) * inv_w))
    cy = int(math.floor((y - oy) * inv_w))
    cz = int(math.floor((z - oz) * inv_w))
    if cx < 0 or cy < 0 or cz < 0 or cx >= nx or cy >= ny or cz >= nz:
        return nx * ny * nz
    return (cz * ny + cy) * nx + cx


@register_jitable
def particle_cell(i, pos, ptype, ox, oy, oz, inv_w, nx, ny, nz):
    """Cell of particle i; lost (GHOST) particles go to the extra cell and are never neighbours."""
    if ptype[i] == GHOST:
        return nx * ny * nz
    return cell_of(pos[0, i], pos[1, i], pos[2, i], ox, oy, oz, inv_w, nx, ny, nz)


@register_jitable
def scan_neighbours(i, pos, ptype, cell_start, sorted_idx, ox, oy, oz, inv_w, nx, ny, nz,
                    r2max, out, out_base, stride, capacity):
    """Count the neighbours of i and write the first ``capacity`` of them to
    ``out[out_base + k * stride]`` (nothing is written when out_base < 0).

    Neighbours are the particles j != i within sqrt(r2max), visited cell by cell in a fixed
    order: the 3 x 3 rows of cells around i's, each row's three cells as one contiguous range of
    the cell-sorted particles (9 loops instead of 27), less the rows and end cells that lie out
    of reach of i (the same list in the same order; docs/performance.md times both). Returns the
    full count (which may exceed capacity: the caller checks). Dummy and lost particles get no list: no stage sums
    over a dummy's neighbours (dummies only complete the sums of others, docs/method.md §5), which saves a
    quarter of the search in a typical tank.
    """
    count = 0
    if ptype[i] == GHOST or ptype[i] == DUMMY:
        return 0
    xi = pos[0, i]
    yi = pos[1, i]
    zi = pos[2, i]
    ux = (xi - ox) * inv_w
    uy = (yi - oy) * inv_w
    uz = (zi - oz) * inv_w
    cx = int(math.floor(ux))
    cy = int(math.floor(uy))
    cz = int(math.floor(uz))
    if max(cx - 1, 0) > min(cx + 1, nx - 1):  # outside the grid along x (a particle about to be taken out)
        return 0
    # Squared distances, in cell widths, from i to the faces of its cell: a row or an end cell
    # whose nearest point is beyond the radius holds no neighbour (a corner row ~40 % of the
    # time). The radius is padded by 1e-9 against rounding in the cell assignment.
    w2 = 1.0 / (inv_w * inv_w)
    lim = r2max * (1.0 + 1e-9) / w2
    fx = ux - cx
    fy = uy - cy
    fz = uz - cz
    left = fx * fx
    right = (1.0 - fx) * (1.0 - fx)
    for dz in range(-1, 2):
        iz = cz + dz
        if iz < 0 or iz >= nz:
            continue
        gz = 0.0 if dz == 0 else (fz * fz if dz < 0 else (1.0 - fz) * (1.0 - fz))
        for dy in range(-1, 2):
            iy = cy + dy
            if iy < 0 or iy >= ny:
                continue
            gyz = gz + (0.0 if dy == 0 else (fy * fy if dy < 0 else (1.0 - fy) * (1.0 - fy)))
            if gyz >= lim:
                continue
            x0 = max(cx - 1 if gyz + left < lim else cx, 0)
            x1 = min(cx + 1 if gyz + right < lim else cx, nx - 1)
            if x0 > x1:
                continue
            row = (iz * ny + iy) * nx  # cells x0..x1 of this row are contiguous in the sorted order
            for k in range(cell_start[row + x0], cell_start[row + x1 + 1]):
                j = sorted_idx[k]
                if j == i:
                    continue
                rx = pos[0, j] - xi
                ry = pos[1, j] - yi
                rz = pos[2, j] - zi
                if rx * rx + ry * ry + rz * rz < r2max:
                    if out_base >= 0 and count < capacity:
                        out[out_base + count * stride] = j
                    count += 1
    return count


@register_jitable
def inside_solid(x, y, z, solid, ox, oy, oz, inv_l0):
    """True when the lattice point nearest to (x, y, z) is solid beyond the wall layer."""
    i = int(math.floor((x - ox) * inv_l0 + 0.5))
    j = int(math.floor((y - oy) * inv_l0 + 0.5))
    k = int(math.floor((z - oz) * inv_l0 + 0.5))
    if i < 0 or j < 0 or k < 0 or i >= solid.shape[0] or j >= solid.shape[1] or k >= solid.shape[2]:
        return False
    return solid[i, j, k] != 0


@register_jitable
def escaped(x, y, z, lo0, lo1, lo2, hi0, hi1, hi2, solid, so0, so1, so2, inv_l0):
    """A position outside the domain box, not finite, or inside a solid beyond its wall layer."""
    if not (x >= lo0 and x <= hi0 and y >= lo1 and y <= hi1 and z >= lo2 and z <= hi2):
        return True
    return inside_solid(x, y, z, solid, so0, so1, so2, inv_l0)


@register_jitable
def take_out_if_escaped(i, pos, vel, ptype, lo0, lo1, lo2, hi0, hi1, hi2, solid, so0, so1, so2, inv_l0):
    """Fluid particle i that has escaped (see :func:`escaped`) becomes lost (GHOST, at rest).
    Returns 1 when i is lost (now or before), else 0."""
    if ptype[i] == FLUID and escaped(pos[0, i], pos[1, i], pos[2, i], lo0, lo1, lo2, hi0, hi1, hi2,
                                     solid, so0, so1, so2, inv_l0):
        ptype[i] = GHOST
        vel[0, i] = 0.0
        vel[1, i] = 0.0
        vel[2, i] = 0.0
    return 1 if ptype[i] == GHOST else 0
