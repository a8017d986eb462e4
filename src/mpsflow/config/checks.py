"""The checks across keys once a case is filled in: radii, intervals and the Courant limit, the
models' and stabilisers' exclusions (:func:`mpsflow.models.conflicts`), the geometry (the fluid,
obstacles, solids and probes inside the tank), and the moving walls."""

from __future__ import annotations

import math

from .. import models
from .case import Case, _err, box_of, fluid_top
from .schema import _ratio_radius


def check_consistency(case: Case):
    """Raise :class:`mpsflow.errors.CaseError` for the first key that does not fit the others."""
    d, p, dim, l0 = case.data, case.path, case.dim, case.l0
    why = _ratio_radius(d["method"]["re_laplacian"])
    if why:
        raise _err(p, "method.re_laplacian", f"{why}, got {d['method']['re_laplacian']!r}")
    if d["method"]["speed_limit"] <= 0:
        raise _err(p, "method.speed_limit", f"must be > 0, got {d['method']['speed_limit']!r}")
    if d["method"]["surface_low"] >= d["method"]["surface_high"]:
        raise _err(p, "method.surface_low", "must be below method.surface_high")
    for k in ("output_interval", "probe_interval", "checkpoint_interval"):
        if d["time"][k] <= 0:
            raise _err(p, f"time.{k}", f"must be > 0, got {d['time'][k]!r}")
    if d["time"]["dt"] > d["time"]["end_time"]:
        raise _err(p, "time.dt", "is larger than time.end_time")
    for dotted, why in models.conflicts(d):
        raise _err(p, dotted, why)
    g = d["physics"]["gravity"]
    if len(g) != dim:
        raise _err(p, "physics.gravity", f"must have {dim} components")
    if d["tank"].get("enabled"):
        lo, hi = box_of(d, dim, case.meshes, "tank")
        for a in range(dim):
            if hi[a] - lo[a] < 2 * l0:
                raise _err(p, "tank.inner_max", f"the tank must be at least 2 l0 wide along axis {a}")
    else:
        from ..bend import bend_boxes

        b = d["bend"]
        if b["channel_width"] < 2 * l0:
            raise _err(p, "bend.channel_width", f"must be at least 2 l0 = {2 * l0:g} m")
        if b["water_depth"] > b["reservoir_height"]:
            raise _err(p, "bend.water_depth", "is above the reservoir's rim (bend.reservoir_height)")
        if b["channel_bottom"] + b["channel_wall_height"] > b["reservoir_height"] + 1e-9:
            raise _err(p, "bend.channel_wall_height", "channel walls may not rise above the reservoir rim")
        if not (b["channel_width"] / 2 <= b["channel_offset"] <= b["reservoir_width"] - b["channel_width"] / 2):
            raise _err(p, "bend.channel_offset", "the channel must leave the reservoir through its side wall")
        boxes = bend_boxes(b)
        lo = [min(bx[0][a] for bx in boxes) for a in range(3)]
        hi = [max(bx[1][a] for bx in boxes) for a in range(3)]
    gmag = math.sqrt(sum(x * x for x in g))
    for i, blk in enumerate(d["fluid"]):
        if blk["mesh"] is not None:
            flo, fhi = box_of(d, dim, case.meshes, f"fluid[{i}]")
            for a in range(dim):
                if flo[a] < lo[a] - 0.5 * l0 or fhi[a] > hi[a] + 0.5 * l0:
                    raise _err(p, f"fluid[{i}].mesh", f"{blk['mesh']!r} reaches outside the tank's inside along "
                               f"axis {a} ({flo[a]:.4g} .. {fhi[a]:.4g} m, the tank {lo[a]:.4g} .. {hi[a]:.4g} m); "
                               "check its scale and translate")
            continue
        for a in range(dim):
            if blk["max"][a] <= blk["min"][a]:
                raise _err(p, f"fluid[{i}].max", f"must exceed fluid[{i}].min along axis {a}")
            if blk["min"][a] < lo[a] - 1e-9 * l0 or blk["max"][a] > hi[a] + 1e-9 * l0:
                raise _err(p, f"fluid[{i}]", "lies (partly) outside the tank's inside; move it inside tank.inner_min..inner_max")
        for j, ob in enumerate(d["obstacle"]):
            if all(blk["min"][a] < ob["max"][a] - 0.5 * l0 and ob["min"][a] + 0.5 * l0 < blk["max"][a] for a in range(dim)):
                raise _err(p, f"fluid[{i}]", f"overlaps obstacle[{j}]; fluid may not fill a solid")
    for j, ob in enumerate(d["obstacle"]):
        for a in range(dim):
            if ob["max"][a] <= ob["min"][a]:
                raise _err(p, f"obstacle[{j}].max", f"must exceed obstacle[{j}].min along axis {a}")
    for k, sol in enumerate(d["solid"]):
        bounds = case.meshes[f"solid[{k}]"].bounds
        slo, shi = bounds[0][:dim], bounds[1][:dim]
        if any(shi[a] <= lo[a] or slo[a] >= hi[a] for a in range(dim)):
            fmt = lambda v: "[" + ", ".join(f"{x:.4g}" for x in v) + "]"  # noqa: E731
            raise _err(p, f"solid[{k}].mesh", f"{sol['mesh']!r} lies outside the tank's inside ({fmt(slo)} .. {fmt(shi)} m, "
                       f"the tank {fmt(lo)} .. {fmt(hi)} m); check its scale and translate")
    _check_motions(case, lo, hi)
    # Courant check: a free fall from the highest fluid to the floor must stay near courant_max.
    height = fluid_top(d, dim, case.meshes)
    vmax = math.sqrt(2.0 * gmag * height) if gmag > 0 else 0.0
    dt, cmax = d["time"]["dt"], d["method"]["courant_max"]
    if vmax * dt / l0 > 5.0 * cmax:
        dt_ok = cmax * l0 / max(vmax, 1e-30)
        raise _err(p, "time.dt", f"dt = {dt:g} s is far above the Courant limit (|V| up to {vmax:.3g} m/s needs dt <= {dt_ok:.3g} s for Courant {cmax})")
    for i, pr in enumerate(d["pressure_probe"]):
        pos = pr["position"]
        for a in range(dim):
            margin = (d["walls"]["wall_layers"] + d["walls"]["dummy_layers"]) * l0
            if pos[a] < lo[a] - margin or pos[a] > hi[a] + margin:
                raise _err(p, f"pressure_probe[{i}].position", "lies outside the domain (tank and its walls)")
    for i, gg in enumerate(d["level_gauge"]):
        pos = gg["position"]
        for a in range(min(len(pos), dim - 1)):
            if pos[a] < lo[a] or pos[a] > hi[a]:
                raise _err(p, f"level_gauge[{i}].position", "lies outside the tank's inside")
    names = [x["name"] for x in d["pressure_probe"]] + [x["name"] for x in d["level_gauge"]]
    if len(set(names)) != len(names):
        raise _err(p, "pressure_probe.name", "probe and gauge names must be unique")


def _check_motions(case: Case, lo, hi) -> None:
    """Moving walls (docs/method.md §6): every motion complete and readable (:mod:`mpsflow.motion`);
    a moving obstacle stays inside the tank's inside (upward: below the domain's top, the rim plus
    the room for splashes) over [0, time.end_time], relative to the tank when the tank moves too;
    no wall moves more than method.courant_max l0 in a step."""
    import numpy as np

    from .. import motion as mo

    d, p, dim, l0 = case.data, case.path, case.dim, case.l0
    if not any(sec.get("motion", "none") != "none" for sec in [d["tank"]] + d["obstacle"] + d["solid"]):
        return
    bodies = mo.WallMotions(case)
    t_end, dt, up = d["time"]["end_time"], d["time"]["dt"], dim - 1
    splash = (hi[up] - lo[up]) if d["tank"].get("enabled") else d["bend"]["reservoir_height"]
    times = {k: (None if m is None else m.samples(t_end)) for k, m in enumerate(bodies.motions)}
    samples = {k: (None if v is None else v[1]) for k, v in times.items()}
    tank = samples[0]
    n_ob = len(d["obstacle"])
    # (key, what, its lower and upper corner at t = 0, body): the obstacles and solids that move on their own
    own = [(f"obstacle[{j}]", "obstacle", np.array(ob["min"], float), np.array(ob["max"], float), j + 1)
           for j, ob in enumerate(d["obstacle"]) if ob["motion"] != "none"]
    own += [(f"solid[{k}]", "solid", case.meshes[f"solid[{k}]"].bounds[0][:dim], case.meshes[f"solid[{k}]"].bounds[1][:dim],
             n_ob + 1 + k) for k, sol in enumerate(d["solid"]) if sol.get("motion", "none") != "none"]
    for key, what, bmin, bmax, b in own:
        rel = samples[b] if tank is None else (
            np.stack([bodies.motions[b].displacement(t) - bodies.motions[0].displacement(t) for t in
                      np.union1d(times[0][0], times[b][0])], axis=1))
        start = f"{key}.min" if what == "obstacle" else f"{key}.mesh"
        for a in range(dim):
            top = hi[a] + (splash if a == up else 0.0)
            if bmin[a] < lo[a] - 1e-9 * l0 or bmax[a] > hi[a] + 1e-9 * l0:
                raise _err(p, start, f"a moving {what} must start inside the tank's inside "
                           f"(tank.inner_min..inner_max, here {bmin[a]:.4g} .. {bmax[a]:.4g} m along axis {a}); move it inside")
            if bmin[a] + rel[a].min() < lo[a] - 1e-9 * l0 or bmax[a] + rel[a].max() > top + 1e-9 * l0:
                raise _err(p, f"{key}.motion", f"moves the {what} through the tank's walls or out of the "
                           f"domain along axis {a} before time.end_time ({bmin[a] + rel[a].min():.4g} .. "
                           f"{bmax[a] + rel[a].max():.4g} m, allowed {lo[a]:.4g} .. {top:.4g} m); "
                           "reduce its travel or stop it earlier (stop_time)")
    own_bodies = {b: key for key, _, _, _, b in own}
    for k, m in enumerate(bodies.motions):
        if times[k] is None:
            continue
        ts, s = times[k]
        speed = float((np.sqrt((np.diff(s, axis=1) ** 2).sum(axis=0)) / np.diff(ts)).max()) if ts.size > 1 else 0.0
        key = "tank" if k == 0 else own_bodies.get(k)
        if speed * dt > d["method"]["courant_max"] * l0 * 1.0001 and key is not None:
            raise _err(p, "time.dt", f"{key} moves up to {speed * dt / l0:.3g} l0 per step, above method.courant_max "
                       f"= {d['method']['courant_max']:g}; use time.dt <= {d['method']['courant_max'] * l0 / speed:.3g} s")
