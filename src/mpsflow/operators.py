"""MPS particle interaction models, per particle (docs/method.md §2–§4).

Each function computes one particle's value from flat arrays and its entries of the neighbour
list: the k-th neighbour of i is ``nbr[nbr_base[i] + k * stride]`` for k < ``nbr_count[i]``
(compressed rows on the CPU: stride 1; column-major ELL on the GPU: stride N, coalesced; see
:mod:`mpsflow.neighbours`). They are ``register_jitable``: the CPU
backend runs them in Numba ``prange`` loops, the CUDA backend in ``cuda.jit`` kernels. They use
only ``math`` and scalar arithmetic, so the same source compiles for both targets.
"""

from __future__ import annotations

import math
from collections import namedtuple

from numba.extending import register_jitable

from .models import code
from .particles import DUMMY, FLUID, GHOST, WALL

# The models' codes (mpsflow.models), compile-time constants of the kernels.
GRAD_SYMMETRIC = code("pressure_gradient", "symmetric")
GRAD_MINIMUM = code("pressure_gradient", "minimum")
GRAD_CORRECTED = code("pressure_gradient", "corrected")
GRAD_DIFFERENCE = code("pressure_gradient", "difference")
DIV_HS = code("divergence", "hs")
DIV_WALL_NORMAL = code("divergence", "wall_normal")
DIV_WALL_NORMAL_CORRECTED = code("divergence", "wall_normal_corrected")
SRC_ECS = code("source", "ecs")
SRC_MIXED_BULK = code("source", "mixed_bulk")
SRC_MIXED_BULK_SURFACE = code("source", "mixed_bulk_surface")
LAP_HL = code("laplacian", "hl")

INNER, SURFACE, EXCLUDED = 0, 1, 2
"""Boundary condition of a particle in the PPE: unknown, Dirichlet P = 0, not in the PPE."""

#: The parameters of a PPE row (:func:`ppe_equation`): one record, the same for the CPU loop and
#: the CUDA kernel (:meth:`mpsflow.timestep.Parameters.ppe_row` makes it). re: the divergence's
#: radius; re_lap, lap_coef, n0_lap: the Laplacian's (eq. 6 or 33); div_form, src_form, lap_form:
#: the models' codes; compress: eq. (51)'s term; insulate_dry_walls: eq. (54).
PpeRow = namedtuple("PpeRow", ["re", "d_over_n0", "n0", "gamma", "rho", "dt", "re_lap", "lap_coef", "n0_lap",
                               "div_form", "dim", "src_form", "lap_form", "compress", "insulate_dry_walls"])
#: The parameters of the velocity correction (:func:`new_velocity`; Parameters.correction): the
#: gradient's radius and ``form`` (its model's code), dt and rho of eq. (14), ds_dist of eq. (40)
#: (0: off) and alpha of eq. (41) (0: off).
Correction = namedtuple("Correction", ["re", "d_over_n0", "form", "n0", "dim", "dt", "rho", "ds_dist", "alpha"])


@register_jitable
def weight(r, re):
    """docs/method.md eq. (3): the modified kernel of Zhang & Wan, W = re / (0.85 r + 0.15 re) - 1."""
    if r >= re:
        return 0.0
    return re / (0.85 * r + 0.15 * re) - 1.0


@register_jitable
def probe_weight(pos, ptype, i, px, py, pz, radius):
    """Kernel weight (3) of particle i in a pressure probe at (px, py, pz) with the given radius:
    fluid and wall particles within it count, others 0 (the probe is their kernel-weighted mean
    pressure, docs/method.md eq. 42)."""
    if ptype[i] != FLUID and ptype[i] != WALL:
        return 0.0
    dx = pos[0, i] - px
    dy = pos[1, i] - py
    dz = pos[2, i] - pz
    d2 = dx * dx + dy * dy + dz * dz
    if d2 < radius * radius:
        return weight(math.sqrt(d2), radius)
    return 0.0


@register_jitable
def gauge_height(pos, ptype, ndens, i, gx, gy, radius, up, n_min):
    """Height pos[up, i] of particle i for a level gauge at horizontal (gx, gy) (gy unused in 2D):
    a fluid particle with n >= n_min within the gauge's horizontal radius; -inf otherwise
    (the gauge reads the highest, docs/method.md eq. 43)."""
    if ptype[i] != FLUID or ndens[i] < n_min:
        return -math.inf
    d2 = (pos[0, i] - gx) ** 2
    if up == 2:
        d2 += (pos[1, i] - gy) ** 2
    if d2 < radius * radius:
        return pos[up, i]
    return -math.inf


@register_jitable
def viscosity_gravity(i, pos, vel, ptype, nbr, nbr_base, nbr_count, stride, re_lap, lap_coef, nu, dt, gx, gy, gz):
    """docs/method.md eq. (11): V* = V + dt (nu <lap V> + g) for a fluid particle; walls stay at rest.

    ``lap_coef`` = 2D / (n0 λ) of the Laplacian (docs/method.md eq. 6); walls and dummies count as V = 0
    neighbours (no slip).
    """
    if ptype[i] != FLUID:
        return 0.0, 0.0, 0.0
    xi = pos[0, i]
    yi = pos[1, i]
    zi = pos[2, i]
    ui = vel[0, i]
    vi = vel[1, i]
    wi = vel[2, i]
    lx = 0.0
    ly = 0.0
    lz = 0.0
    base = nbr_base[i]
    for k in range(nbr_count[i]):
        j = nbr[base + k * stride]
        rx = pos[0, j] - xi
        ry = pos[1, j] - yi
        rz = pos[2, j] - zi
        r2 = rx * rx + ry * ry + rz * rz
        w = weight(math.sqrt(r2), re_lap)
        if w > 0.0 and r2 > 0.0:  # a coincident pair is skipped (docs/method.md §4, "Coincident particles")
            lx += (vel[0, j] - ui) * w
            ly += (vel[1, j] - vi) * w
            lz += (vel[2, j] - wi) * w
    c = nu * lap_coef
    return ui + dt * (c * lx + gx), vi + dt * (c * ly + gy), wi + dt * (c * lz + gz)


@register_jitable
def advance(i, pos, vel, ptype, dt):
    """docs/method.md eqs. (12), (15): r + dt V for a fluid particle; walls and dummies stay where they are."""
    if ptype[i] == FLUID:
        return pos[0, i] + dt * vel[0, i], pos[1, i] + dt * vel[1, i], pos[2, i] + dt * vel[2, i]
    return pos[0, i], pos[1, i], pos[2, i]


@register_jitable
def moved_wall(i, pos, body, shift, vwall):
    """docs/method.md eq. (24): a wall or dummy particle of body b = body[i] >= 0 moves by the
    step's shift of its body, r + d(t^{n+1}) - d(t^n), with the step's mean velocity of it.
    Returns (moves, x, y, z, u, v, w); fluid (body -1) does not move here."""
    b = body[i]
    if b < 0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    return (True, pos[0, i] + shift[b, 0], pos[1, i] + shift[b, 1], pos[2, i] + shift[b, 2],
            vwall[b, 0], vwall[b, 1], vwall[b, 2])


@register_jitable
def corrected_velocity(i, vel_star, ptype, gx, gy, gz, dt_over_rho):
    """docs/method.md eq. (14): V^{n+1} = V* - (dt/rho) <grad P^{n+1}> for fluid; walls at rest."""
    if ptype[i] == FLUID:
        return (vel_star[0, i] - dt_over_rho * gx, vel_star[1, i] - dt_over_rho * gy,
                vel_star[2, i] - dt_over_rho * gz)
    return 0.0, 0.0, 0.0


@register_jitable
def collision(i, pos, vel, ptype, nbr, nbr_base, nbr_count, stride, dist, restitution):
    """Collision model (MPS-Basic): fluid particles closer than ``dist`` that approach each other
    exchange momentum with a coefficient of restitution. Equal masses; walls do not move.
    Reads ``vel`` of all particles (Jacobi form, so the result does not depend on order).
    """
    ui = vel[0, i]
    vi = vel[1, i]
    wi = vel[2, i]
    if ptype[i] != FLUID:
        return ui, vi, wi
    xi = pos[0, i]
    yi = pos[1, i]
    zi = pos[2, i]
    du = 0.0
    dv = 0.0
    dw = 0.0
    d2 = dist * dist
    base = nbr_base[i]
    for k in range(nbr_count[i]):
        j = nbr[base + k * stride]
        if ptype[j] == GHOST:
            continue
        rx = pos[0, j] - xi
        ry = pos[1, j] - yi
        rz = pos[2, j] - zi
        r2 = rx * rx + ry * ry + rz * rz
        if r2 < d2 and r2 > 0.0:
            r = math.sqrt(r2)
            approach = ((ui - vel[0, j]) * rx + (vi - vel[1, j]) * ry + (wi - vel[2, j]) * rz) / r
            if approach > 0.0:
                f = 0.5 * (1.0 + restitution) * approach / r
                du -= f * rx
                dv -= f * ry
                dw -= f * rz
    return ui + du, vi + dv, wi + dw


@register_jitable
def number_density_and_asymmetry(i, pos, ptype, nbr, nbr_base, nbr_count, stride, re):
    """docs/method.md eq. (4) n_i = Σ W, and the un-normalised asymmetry vector of eq. (9) Σ (r_i - r_j)/r W.

    All particle types count; lost particles do not.
    """
    xi = pos[0, i]
    yi = pos[1, i]
    zi = pos[2, i]
    n = 0.0
    fx = 0.0
    fy = 0.0
    fz = 0.0
    base = nbr_base[i]
    for k in range(nbr_count[i]):
        j = nbr[base + k * stride]
        if ptype[j] == GHOST:
            continue
        rx = xi - pos[0, j]
        ry = yi - pos[1, j]
        rz = zi - pos[2, j]
        r = math.sqrt(rx * rx + ry * ry + rz * rz)
        w = weight(r, re)
        if w > 0.0:
            n += w
            if r == 0.0:  # a coincident pair counts in n but has no direction
                continue
            fx += rx / r * w
            fy += ry / r * w
            fz += rz / r * w
    return n, fx, fy, fz


@register_jitable
def boundary_condition(ptype_i, n, fx, fy, fz, n0, d_over_n0, low, high, alpha_f0):
    """docs/method.md eqs. (8)–(10): the improved free-surface test of Zhang & Wan.

    n <= low n0: surface; n >= high n0: inner; between, surface when |F| > alpha |F0|, with
    F = (D / n0) Σ (r_i - r_j)/r W. Dummies and lost particles are not in the PPE.
    """
    if ptype_i != FLUID and ptype_i != WALL:
        return EXCLUDED
    if n <= low * n0:
        return SURFACE
    if n >= high * n0:
        return INNER
    fmag = d_over_n0 * math.sqrt(fx * fx + fy * fy + fz * fz)
    if fmag > alpha_f0:
        return SURFACE
    return INNER


@register_jitable
def pressure_role(ptype_i, bc_i, solve_surface):
    """A particle's role in the PPE from its surface test. The paper's condition: a surface
    particle is Dirichlet, P = 0 on it. ``solve_surface`` (``method.free_surface = "mirror"``):
    a fluid surface particle is an unknown too, and P = 0 lies beyond it (:func:`ppe_equation`)."""
    if solve_surface and bc_i == SURFACE and ptype_i == FLUID:
        return INNER
    return bc_i


@register_jitable
def weight_slope(r, re):
    """-dW/dr of eq. (3): 0.85 re / (0.85 r + 0.15 re)², 0 beyond re (docs/method.md eq. 31)."""
    if r >= re:
        return 0.0
    s = 0.85 * r + 0.15 * re
    return 0.85 * re / (s * s)


@register_jitable
def laplacian_weight(r, re, dim):
    """docs/method.md eq. (33): the kernel of the higher-order Laplacian (Khayyer & Gotoh 2010),
    d²W/dr² + (D - 3) (1/r) dW/dr of eq. (3); 0 beyond re."""
    if r >= re:
        return 0.0
    s = 0.85 * r + 0.15 * re
    k = 2.0 * 0.7225 * re / (s * s * s)
    if dim == 2:
        k += 0.85 * re / (r * s * s)
    return k


@register_jitable
def corrective_matrix(i, pos, ptype, nbr, nbr_base, nbr_count, stride, re, n0, dim, walls_too, dummies_too=False):
    """docs/method.md eq. (27): C_i = [(1/n0) Σ_j W r_ij ⊗ r_ij / r²]⁻¹ over the fluid neighbours
    (and the wall neighbours, ``walls_too``, and the dummies, ``dummies_too``: eq. 44). Returns
    (ok, cxx, cxy, cxz, cyy, cyz, czz); ok is False where those neighbours do not span the space (an
    eigenvalue of C_i⁻¹ below a tenth of the full lattice's 1/D: a thin sheet, a lone particle)."""
    xi = pos[0, i]
    yi = pos[1, i]
    zi = pos[2, i]
    bxx = 0.0
    bxy = 0.0
    bxz = 0.0
    byy = 0.0
    byz = 0.0
    bzz = 0.0
    base = nbr_base[i]
    for k in range(nbr_count[i]):
        j = nbr[base + k * stride]
        t = ptype[j]
        if t != FLUID and not (walls_too and t == WALL) and not (dummies_too and t == DUMMY):
            continue
        rx = pos[0, j] - xi
        ry = pos[1, j] - yi
        rz = pos[2, j] - zi
        r2 = rx * rx + ry * ry + rz * rz
        w = weight(math.sqrt(r2), re)
        if w > 0.0 and r2 > 0.0:
            f = w / r2
            bxx += f * rx * rx
            bxy += f * rx * ry
            bxz += f * rx * rz
            byy += f * ry * ry
            byz += f * ry * rz
            bzz += f * rz * rz
    bxx /= n0
    bxy /= n0
    bxz /= n0
    byy /= n0
    byz /= n0
    bzz /= n0
    # the neighbours must span the space: the smallest eigenvalue of B at least a tenth of the
    # full lattice's 1/D (Sylvester's criterion on B - t I: a one-sided wall neighbourhood has 0.16 D⁻¹)
    t = 0.1 / dim
    if not (bxx - t > 0.0 and (bxx - t) * (byy - t) - bxy * bxy > 0.0):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if dim == 3 and not ((bxx - t) * ((byy - t) * (bzz - t) - byz * byz) - bxy * (bxy * (bzz - t) - byz * bxz)
                         + bxz * (bxy * byz - (byy - t) * bxz) > 0.0):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if dim == 2:
        det = bxx * byy - bxy * bxy
        return True, byy / det, -bxy / det, 0.0, bxx / det, 0.0, 0.0
    m00 = byy * bzz - byz * byz
    m01 = bxz * byz - bxy * bzz
    m02 = bxy * byz - bxz * byy
    det = bxx * m00 + bxy * m01 + bxz * m02
    return (True, m00 / det, m01 / det, m02 / det, (bxx * bzz - bxz * bxz) / det, (bxy * bxz - bxx * byz) / det,
            (bxx * byy - bxy * bxy) / det)


@register_jitable
def corrected_divergence(i, pos, vel, ptype, nbr, nbr_base, nbr_count, stride, re, n0, dim, all_neighbours,
                         normal, along_normal):
    """docs/method.md eqs. (26), (27): <div V>_i = (1/n0) Σ_j (V_j - V_i)·(C_i r_ij) W / r², over the
    fluid neighbours j: exact for a linear velocity field whatever the neighbourhood (a wall
    particle's one-sided one, the face column's half-empty one); ``all_neighbours``: eq. (44), the
    sum and C_i over every neighbour, the walls and dummies at their own velocity; with
    ``along_normal`` too, eq. (49): a wall or dummy neighbour's relative velocity along its normal
    (``normal``, :mod:`mpsflow.normals`; any array where ``along_normal`` is False). Returns (ok, div);
    where ok is False (:func:`corrective_matrix`) the caller keeps the paper's divergence."""
    ok, cxx, cxy, cxz, cyy, cyz, czz = corrective_matrix(i, pos, ptype, nbr, nbr_base, nbr_count, stride, re, n0,
                                                         dim, all_neighbours, all_neighbours)
    if not ok:
        return False, 0.0
    xi = pos[0, i]
    yi = pos[1, i]
    zi = pos[2, i]
    ui = vel[0, i]
    vi = vel[1, i]
    wi = vel[2, i]
    div = 0.0
    base = nbr_base[i]
    for k in range(nbr_count[i]):
        j = nbr[base + k * stride]
        if ptype[j] == GHOST or (ptype[j] != FLUID and not all_neighbours):
            continue
        rx = pos[0, j] - xi
        ry = pos[1, j] - yi
        rz = pos[2, j] - zi
        r2 = rx * rx + ry * ry + rz * rz
        w = weight(math.sqrt(r2), re)
        if w > 0.0 and r2 > 0.0:
            du = vel[0, j] - ui
            dv = vel[1, j] - vi
            dw = vel[2, j] - wi
            if along_normal and ptype[j] != FLUID:
                nx = normal[0, j]
                ny = normal[1, j]
                nz = normal[2, j]
                if nx * nx + ny * ny + nz * nz >= 0.5:
                    un = du * nx + dv * ny + dw * nz
                    du = un * nx
                    dv = un * ny
                    dw = un * nz
            div += (du * (cxx * rx + cxy * ry + cxz * rz) + dv * (cxy * rx + cyy * ry + cyz * rz)
                    + dw * (cxz * rx + cyz * ry + czz * rz)) * w / r2
    return True, div / n0


@register_jitable
def wall_normal_term(i, j, du, dv, dw, rx, ry, rz, ptype, normal, uv):
    """docs/method.md eq. (48): a fluid particle and a wall or dummy particle (or a wall particle and
    a fluid one) count their relative velocity (du, dv, dw) along the solid particle's normal n
    only, (ΔV·n)(r_ij·n); any other pair, or a solid particle without a normal, keeps ``uv`` = ΔV·r_ij
    of eq. (16)."""
    if ptype[i] == FLUID and (ptype[j] == WALL or ptype[j] == DUMMY):
        nx = normal[0, j]
        ny = normal[1, j]
        nz = normal[2, j]
    elif ptype[i] == WALL and ptype[j] == FLUID:
        nx = normal[0, i]
        ny = normal[1, i]
        nz = normal[2, i]
    else:
        return uv
    if nx * nx + ny * ny + nz * nz < 0.5:
        return uv
    return (du * nx + dv * ny + dw * nz) * (rx * nx + ry * ny + rz * nz)


@register_jitable
def ppe_equation(i, pos, vel, ptype, bc, surface, ndens, normal, p_old, nbr, nbr_base, nbr_count, stride, col, val,
                 m):
    """Row i of the PPE A P = b, A = -<lap>, in one pass over i's neighbours (``m``: a
    :data:`PpeRow`).

    Source (docs/method.md eq. 13, mixed): b_i = -(1 - γ) (ρ/Δt) <div V*>_i + γ (ρ/Δt²) (n*_i - n0) / n0,
    <div V>_i = (D/n0) Σ (V_j - V_i)·(r_j - r_i) / |r_j - r_i|² W(re) over all neighbours.
    The models are the registry's codes (:mod:`mpsflow.models`). ``div_form`` DIV_HS
    (``method.divergence = "hs"``): eq. (31), the time derivative of the number density (Khayyer &
    Gotoh 2009); DIV_WALL_NORMAL: eq. (48), (16) with a fluid–solid pair's relative velocity along
    the solid particle's normal (``normal``, :mod:`mpsflow.normals`; unused, and may be a (3, 1)
    placeholder, for the other forms); DIV_WALL_NORMAL_CORRECTED: (48) at the wall particles,
    eq. (49) at the fluid ((44) with a solid neighbour's relative velocity along its normal).
    ``src_form`` SRC_ECS: eq. (32), the error-compensating source (Khayyer & Gotoh 2011) instead of
    γ; SRC_MIXED_BULK: eq. (45), (13) with the density term only at fluid particles with no wall
    particle within re; SRC_MIXED_BULK_SURFACE: eq. (50), (45) with the density term kept where a
    free-surface particle is within re too. ``compress`` = 1/(c Δt)² > 0
    (``method.sound_speed``, eq. 51): A_ii += compress and b_i += compress P^n_i (``p_old``, the
    pressure of the step before; with ``method.bulk_viscosity`` eq. (52)'s remembered P~, and
    compress = 1/(Δt (c² Δt + ν_b))) on the rows of inner particles that are not surface unknowns.
    Matrix (docs/method.md eq. 6): A_ii = c Σ_j W_ij(re_lap) over fluid and wall neighbours, A_ij = -c W_ij
    for inner j (surface neighbours have P = 0 and drop out), c = 2D/(n0 λ), written at the
    addresses of i's neighbour entries; ``lap_form`` LAP_HL (``method.laplacian = "hl"``): the
    kernel of eq. (33) instead of W, c and n0_lap its lattice constants. Non-inner rows: b = 0
    and the identity (count 0, diagonal 1). Returns (b_i, off-diagonal count, A_ii).

    A surface particle that is an unknown (:func:`pressure_role`, ``method.free_surface =
    "mirror"``): its missing neighbourhood, n0(re_lap) - Σ_j W_ij(re_lap) over all neighbours
    (dummies count as present), is filled with mirror images at pressure -P_i, so that P = 0
    half-way to them, on the free surface: A_ii += 2 c (n0_lap - Σ W)⁺, and b_i = 0 (its
    number-density deficit is the surface, not compression).

    ``insulate_dry_walls`` (``method.dry_walls = "insulated"``, docs/method.md eq. 54): a wall
    particle's row leaves out its surface wall neighbours (dry wall, P = 0) instead of taking them as
    P = 0, so that the wall layer does not carry P = 0 from a dry part of a wall to a wet one (under
    and through a gate); the paper's rows (``False``) keep them."""
    (re, d_over_n0, n0, gamma, rho, dt, re_lap, lap_coef, n0_lap, div_form, dim, src_form, lap_form, compress,
     insulate_dry_walls) = m
    if bc[i] != INNER:
        return 0.0, 0, 1.0
    surf = surface[i] != 0
    xi = pos[0, i]
    yi = pos[1, i]
    zi = pos[2, i]
    ui = vel[0, i]
    vi = vel[1, i]
    wi = vel[2, i]
    div = 0.0
    rate = 0.0  # Σ (-dW/dr) (V_j - V_i)·r_ij / r: -(dn/dt), eq. (31)
    base = nbr_base[i]
    count = 0
    diag = 0.0
    present = 0.0  # Σ W(re_lap) over all neighbours (surface unknowns only)
    bulk_only = src_form == SRC_MIXED_BULK or src_form == SRC_MIXED_BULK_SURFACE  # eqs. (45), (50)
    beside_wall = False  # a wall neighbour within re (eqs. 45, 50)
    beside_surface = False  # a free-surface fluid neighbour within re (eq. 50)
    for k in range(nbr_count[i]):
        j = nbr[base + k * stride]
        if ptype[j] == GHOST:
            continue
        rx = pos[0, j] - xi
        ry = pos[1, j] - yi
        rz = pos[2, j] - zi
        r2 = rx * rx + ry * ry + rz * rz
        if r2 == 0.0:  # a coincident pair is left out of the row
            continue
        r = math.sqrt(r2)
        w = weight(r, re)
        if w > 0.0:
            uv = (vel[0, j] - ui) * rx + (vel[1, j] - vi) * ry + (vel[2, j] - wi) * rz
            if div_form == DIV_WALL_NORMAL or div_form == DIV_WALL_NORMAL_CORRECTED:
                uv = wall_normal_term(i, j, vel[0, j] - ui, vel[1, j] - vi, vel[2, j] - wi, rx, ry, rz, ptype,
                                      normal, uv)
            div += uv / r2 * w
            if bulk_only and ptype[j] == WALL:
                beside_wall = True
            if src_form == SRC_MIXED_BULK_SURFACE and ptype[j] == FLUID and surface[j] != 0:
                beside_surface = True
            if div_form == DIV_HS:
                rate += weight_slope(r, re) * uv / r
        if bc[j] == EXCLUDED and not surf:
            continue
        if insulate_dry_walls and bc[j] == SURFACE and ptype[j] == WALL and ptype[i] == WALL:
            continue  # eq. (54)
        if lap_form == LAP_HL:
            wl = laplacian_weight(r, re_lap, dim)
        else:
            wl = w if re_lap == re else weight(r, re_lap)
        present += wl
        if bc[j] == EXCLUDED:
            continue
        if wl > 0.0:
            a = lap_coef * wl
            diag += a
            if bc[j] == INNER:
                col[base + count * stride] = j
                val[base + count * stride] = -a
                count += 1
    div *= d_over_n0
    if div_form == DIV_WALL_NORMAL_CORRECTED and ptype[i] == FLUID:
        ok, dc = corrected_divergence(i, pos, vel, ptype, nbr, nbr_base, nbr_count, stride, re, n0, dim, True,
                                      normal, True)
        if ok:
            div = dc
    elif div_form == DIV_HS:
        div = rate / n0
    if src_form == SRC_ECS:
        dev = (ndens[i] - n0) / n0
        b = -rho / dt * (1.0 + abs(dev)) * div + rho / (dt * dt) * abs(dt * div) * dev
    else:
        if bulk_only and (ptype[i] == WALL or (beside_wall and not beside_surface)):
            g = 0.0  # eqs. (45), (50)
        else:
            g = gamma
        b = -(1.0 - gamma) * rho / dt * div + g * rho / (dt * dt) * (ndens[i] - n0) / n0
    if surf:
        b = 0.0
        if present < n0_lap:
            diag += 2.0 * lap_coef * (n0_lap - present)
    elif compress > 0.0:  # eq. (51)
        diag += compress
        b += compress * p_old[i]
    if diag == 0.0:  # no neighbour in the Laplacian; a wall that (54) has cut off its dry neighbours is P = 0
        return (0.0 if insulate_dry_walls else b), 0, 1.0
    return b, count, diag


@register_jitable
def row_times(i, row_base, row_len, stride, col, val, diag, x):
    """(A x)_i for the PPE matrix stored as its diagonal + off-diagonal entries at the addresses
    of the neighbour list (row_base[i] + k stride, k < row_len[i])."""
    s = diag[i] * x[i]
    base = row_base[i]
    for k in range(row_len[i]):
        a = base + k * stride
        s += val[a] * x[col[a]]
    return s


@register_jitable
def pressure_minimum(i, pos, pressure, ptype, nbr, nbr_base, nbr_count, stride, re):
    """The least pressure of i and its fluid and wall neighbours within re (Koshizuka & Oka's P_min)."""
    xi = pos[0, i]
    yi = pos[1, i]
    zi = pos[2, i]
    pmin = pressure[i]
    for k in range(nbr_count[i]):
        j = nbr[nbr_base[i] + k * stride]
        if ptype[j] == FLUID or ptype[j] == WALL:
            rx = pos[0, j] - xi
            ry = pos[1, j] - yi
            rz = pos[2, j] - zi
            if rx * rx + ry * ry + rz * rz < re * re and pressure[j] < pmin:
                pmin = pressure[j]
    return pmin


@register_jitable
def pressure_gradient(i, pos, pressure, ptype, nbr, nbr_base, nbr_count, stride, re, d_over_n0, form, n0, dim,
                      p_repulsion):
    """docs/method.md eq. (5): <grad P>_i = (D/n0) Σ (P_j + P_i) (r_j - r_i) / |r_j - r_i|² W.

    Dummy particles carry no pressure of their own: they enter with P_j = P_i (zero normal
    gradient), so that a complete neighbourhood cancels the P_i part as on the lattice.
    ``form`` (:mod:`mpsflow.models`) GRAD_MINIMUM: Koshizuka & Oka's (P_j - P_min); GRAD_CORRECTED
    (``method.pressure_gradient = "corrected"``): eq. (34), (P_j - P_i) with the corrective matrix
    over the fluid and wall neighbours (Khayyer & Gotoh 2011), exact for a linear pressure field;
    eq. (5) where they do not span the space; GRAD_DIFFERENCE: eq. (39), (P_j - P_i) without the
    matrix. ``p_repulsion``: the pressure of
    (5)'s P_i term, (P_j - P_i) + 2 P~_i (eq. 41); P_i itself for the paper's (5).
    """
    if ptype[i] != FLUID:
        return 0.0, 0.0, 0.0
    xi = pos[0, i]
    yi = pos[1, i]
    zi = pos[2, i]
    pi = pressure[i]
    base = nbr_base[i]
    if form == GRAD_CORRECTED:
        ok, cxx, cxy, cxz, cyy, cyz, czz = corrective_matrix(i, pos, ptype, nbr, nbr_base, nbr_count, stride, re,
                                                             n0, dim, True)
        if ok:
            sx = 0.0
            sy = 0.0
            sz = 0.0
            for k in range(nbr_count[i]):
                j = nbr[base + k * stride]
                if ptype[j] != FLUID and ptype[j] != WALL:
                    continue
                rx = pos[0, j] - xi
                ry = pos[1, j] - yi
                rz = pos[2, j] - zi
                r2 = rx * rx + ry * ry + rz * rz
                w = weight(math.sqrt(r2), re)
                if w > 0.0 and r2 > 0.0:
                    f = (pressure[j] - pi) / r2 * w
                    sx += f * rx
                    sy += f * ry
                    sz += f * rz
            return ((cxx * sx + cxy * sy + cxz * sz) / n0, (cxy * sx + cyy * sy + cyz * sz) / n0,
                    (cxz * sx + cyz * sy + czz * sz) / n0)
        form = GRAD_SYMMETRIC
    p_own = pi
    if form == GRAD_SYMMETRIC and p_repulsion != pi:  # eq. (41): (P_j - P_i) + 2 P~_i; dummies (P_j = P_i) 2 P~_i
        pi = 2.0 * p_repulsion - pi
    if form == GRAD_MINIMUM:  # Koshizuka & Oka: P_j - min P over the neighbourhood
        pi = -pressure_minimum(i, pos, pressure, ptype, nbr, nbr_base, nbr_count, stride, re)
    elif form == GRAD_DIFFERENCE:  # eq. (39): P_j - P_i
        pi = -pi
    gx = 0.0
    gy = 0.0
    gz = 0.0
    for k in range(nbr_count[i]):
        j = nbr[base + k * stride]
        t = ptype[j]
        if t == GHOST:
            continue
        rx = pos[0, j] - xi
        ry = pos[1, j] - yi
        rz = pos[2, j] - zi
        r2 = rx * rx + ry * ry + rz * rz
        w = weight(math.sqrt(r2), re)
        if w > 0.0 and r2 > 0.0:
            pj = (p_own if form == GRAD_SYMMETRIC else -pi) if t == DUMMY else pressure[j]
            f = (pj + pi) / r2 * w
            gx += f * rx
            gy += f * ry
            gz += f * rz
    return d_over_n0 * gx, d_over_n0 * gy, d_over_n0 * gz


@register_jitable
def dynamic_stabilisation(i, pos, ptype, nbr, nbr_base, nbr_count, stride, re, d_over_n0, dist, dt):
    """docs/method.md eq. (40): the velocity change of dynamic stabilisation (after Tsuruta, Khayyer
    & Gotoh 2013) for a fluid particle, -(D/n0) Σ_{r_ij < d} (d - r_ij)² / Δt (r_j - r_i) / r_ij² W
    over every neighbour closer than ``dist`` = d: the pressure ρ ((d - r_ij)/Δt)² that would part
    the pair to d in one step, as a pair term of the gradient (5); 0 for r_ij >= d. Returns (du, dv, dw)."""
    if ptype[i] != FLUID:
        return 0.0, 0.0, 0.0
    xi = pos[0, i]
    yi = pos[1, i]
    zi = pos[2, i]
    d2 = dist * dist
    sx = 0.0
    sy = 0.0
    sz = 0.0
    base = nbr_base[i]
    for k in range(nbr_count[i]):
        j = nbr[base + k * stride]
        if ptype[j] == GHOST:
            continue
        rx = pos[0, j] - xi
        ry = pos[1, j] - yi
        rz = pos[2, j] - zi
        r2 = rx * rx + ry * ry + rz * rz
        if r2 < d2 and r2 > 0.0:
            r = math.sqrt(r2)
            gap = dist - r
            f = gap * gap / r2 * weight(r, re)
            sx += f * rx
            sy += f * ry
            sz += f * rz
    c = -d_over_n0 / dt
    return c * sx, c * sy, c * sz


@register_jitable
def relax_memory(i, pressure, memory, w):
    """docs/method.md eq. (52): the remembered pressure P~_i of the bulk viscosity moves by
    w (P_i - P~_i), w = c^2 dt / (c^2 dt + nu_b); every particle (a surface or dummy one's P is 0)."""
    memory[i] += w * (pressure[i] - memory[i])


@register_jitable
def new_velocity(i, pos, vel_star, pressure, ptype, memory, nbr, nbr_base, nbr_count, stride, m):
    """docs/method.md eq. (14) with the gradient ``m.form`` (5), (34) or (39), plus the dynamic
    stabilisation (40) where ``m.ds_dist`` > 0: V^{n+1} of particle i (0 for walls); ``m``: a
    :data:`Correction`. ``m.alpha`` > 0 (method.repulsion_memory): (5)'s P_i term takes P~_i =
    alpha ``memory[i]`` + (1 - alpha) P_i, eq. (41), and ``memory[i]`` becomes P~_i (fluid
    particles; each i reads and writes its own)."""
    re, d_over_n0, form, n0, dim, dt, rho, ds_dist, alpha = m
    p_rep = pressure[i]
    if alpha > 0.0 and ptype[i] == FLUID:
        p_rep = alpha * memory[i] + (1.0 - alpha) * pressure[i]
        memory[i] = p_rep
    gx, gy, gz = pressure_gradient(i, pos, pressure, ptype, nbr, nbr_base, nbr_count, stride, re, d_over_n0, form,
                                   n0, dim, p_rep)
    u, v, w = corrected_velocity(i, vel_star, ptype, gx, gy, gz, dt / rho)
    if ds_dist > 0.0:
        du, dv, dw = dynamic_stabilisation(i, pos, ptype, nbr, nbr_base, nbr_count, stride, re, d_over_n0, ds_dist,
                                           dt)
        u += du
        v += dv
        w += dw
    return u, v, w


@register_jitable
def shifting_displacement(i, pos, vel, ptype, surface, nbr, nbr_base, nbr_count, stride, re, n0, coef, cap):
    """docs/method.md eqs. (37), (38): the Fickian particle shift of a fluid particle (Xu et al.
    2009, Lind et al. 2012), δr_i = -A l0 |V_i| Δt ∇C_i, ∇C_i = (1/n0) Σ_j (-dW/dr) r_ij / r over
    every neighbour (``coef`` = A l0 Δt): away from where the particles crowd. A free-surface
    particle shifts only along the surface (the component along ∇C_i removed); |δr| <= ``cap``.
    Returns (dx, dy, dz)."""
    if ptype[i] != FLUID:
        return 0.0, 0.0, 0.0
    speed = math.sqrt(vel[0, i] * vel[0, i] + vel[1, i] * vel[1, i] + vel[2, i] * vel[2, i])
    if speed == 0.0:
        return 0.0, 0.0, 0.0
    xi = pos[0, i]
    yi = pos[1, i]
    zi = pos[2, i]
    gx = 0.0
    gy = 0.0
    gz = 0.0
    base = nbr_base[i]
    for k in range(nbr_count[i]):
        j = nbr[base + k * stride]
        if ptype[j] == GHOST:
            continue
        rx = pos[0, j] - xi
        ry = pos[1, j] - yi
        rz = pos[2, j] - zi
        r = math.sqrt(rx * rx + ry * ry + rz * rz)
        if r > 0.0:
            f = weight_slope(r, re) / r
            gx += f * rx
            gy += f * ry
            gz += f * rz
    d = coef * speed / n0
    dx = -d * gx
    dy = -d * gy
    dz = -d * gz
    if surface[i] != 0:
        g2 = gx * gx + gy * gy + gz * gz
        if g2 > 0.0:
            a = (dx * gx + dy * gy + dz * gz) / g2
            dx -= a * gx
            dy -= a * gy
            dz -= a * gz
    m = math.sqrt(dx * dx + dy * dy + dz * dz)
    if m > cap:
        s = cap / m
        dx *= s
        dy *= s
        dz *= s
    return dx, dy, dz
