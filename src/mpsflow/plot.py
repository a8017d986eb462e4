"""``mpsflow plot DIR``: figures of a finished (or running) run, rendered headless (matplotlib Agg).

Always: probe time series (``probes.png``) and a table of each probe's maximum
(``probe_maxima.csv``). For a tank case: snapshots of the fluid coloured by speed at four
times with the solids' outlines (``snapshot_tX.png``; 2D from the side, 3D from above with the
solids cut at mid-depth of the water at rest). For the bend case also: the centreline water-level profiles like the
paper's Fig. 4 (``centreline_profiles.png``), top-view snapshots coloured by speed at the profile
times (``snapshot_tX.png``, Fig. 3/6), and the free-surface speed around the bend at the last
profile time (``surface_velocity_tX.png`` + ``.csv``, Fig. 5).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .output import atomic_write, read_vtu


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path, made: list) -> None:
    """Lay out, write (90 dpi) and close a figure; note the file in ``made``."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    made.append(path)


def _frames(out: Path) -> list[tuple[float, Path]]:
    import xml.etree.ElementTree as ET

    root = ET.parse(out / "particles.pvd").getroot()
    return [(float(d.get("timestep")), out / d.get("file")) for d in root.findall("./Collection/DataSet")
            if d.get("part", "0") == "0"]  # part 1: the solids' surfaces


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    lines = [ln for ln in path.read_text().splitlines() if ln and not ln.startswith("#")]
    head = lines[0].split(",")
    return head, np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])


def probe_maxima(out: Path) -> dict[str, float]:
    head, rows = _read_csv(out / "probes.csv")
    return {name: float(np.nanmax(rows[:, k])) for k, name in enumerate(head) if k > 0}


def pressure_probe_names(case) -> set[str]:
    """Names of the case's pressure probes (the other probes.csv columns are level gauges)."""
    return {p["name"] for p in case.pressure_probe}


def probe_columns(head: list[str], case) -> tuple[list[int], list[int]]:
    """Columns of probes.csv that are pressure probes and level gauges, by the case's kind of
    each probe (``[[pressure_probe]]`` / ``[[level_gauge]]``), whatever its name."""
    kinds = pressure_probe_names(case)
    gauges = {g["name"] for g in case.level_gauge}
    return ([k for k, n in enumerate(head) if k > 0 and n in kinds],
            [k for k, n in enumerate(head) if k > 0 and n in gauges])


def plot_probes(out: Path, figdir: Path, case) -> list[Path]:
    plt = _plt()
    head, rows = _read_csv(out / "probes.csv")
    made = []
    pressure, levels = probe_columns(head, case)
    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    from .signals import moving_mean

    window = case.time["noise_window"]
    for k in pressure:
        line, = axs[0].plot(rows[:, 0], rows[:, k], lw=0.5, alpha=0.45, label=f"{head[k]}: p")
        axs[0].plot(rows[:, 0], moving_mean(rows[:, 0], rows[:, k], window), lw=1.3, color=line.get_color(),
                    label=f"{head[k]}: p̄")
    for k in levels:
        axs[1].plot(rows[:, 0], rows[:, k], lw=1.0, label=head[k])
    if pressure:
        axs[0].set_title(f"pressure p and its centred {window * 1e3:g} ms moving mean p̄ (docs/method.md eq. 35)",
                         fontsize=8)
    axs[0].set_ylabel("pressure [Pa]")
    axs[1].set_ylabel("water level [m]")
    axs[1].set_xlabel("t [s]")
    for ax in axs:
        if ax.lines:
            ax.legend(fontsize=6, ncol=5)
    _save(fig, figdir / "probes.png", made)
    maxima = probe_maxima(out)
    atomic_write(figdir / "probe_maxima.csv", "probe,maximum\n" + "".join(f"{k},{v:.6g}\n" for k, v in maxima.items()))
    made.append(figdir / "probe_maxima.csv")
    return made


def plot_bend(out: Path, figdir: Path, case) -> list[Path]:
    plt = _plt()
    made = []
    b = case.bend
    head, rows = _read_csv(out / "centreline_profiles.csv")
    x_turn = b["reservoir_length"] + b["reach1"] + b["channel_width"] / 2
    fig, ax = plt.subplots(figsize=(9, 3.8))
    for k in range(3, len(head)):
        ax.plot(rows[:, 0], rows[:, k], label=f"t = {head[k][3:]} s")
    ax.axvline(x_turn, color="k", lw=0.6, ls=":")
    ax.axvline(b["reservoir_length"], color="k", lw=0.6, ls=":")
    ax.text(x_turn, ax.get_ylim()[1] * 0.95, " bend", fontsize=8)
    ax.set_xlabel("distance along the centreline s [m] (= x on the first reach)")
    ax.set_ylabel("free-surface elevation z [m]")
    ax.set_title("centreline water level (paper Fig. 4: max near x = 6.7 m at 3 s; "
                 "two peaks at 5 s; high water 5.7-7.2 m at 7 s)", fontsize=8)
    ax.legend(fontsize=8)
    _save(fig, figdir / "centreline_profiles.png", made)
    frames = _frames(out)
    times = [t for t in b["profile_times"]]
    for tp in times:
        t, path = min(frames, key=lambda f: abs(f[0] - tp))
        if abs(t - tp) > 0.5:
            continue
        d = read_vtu(path)
        fl = d["type"] == 0
        P = d["Points"][fl]
        speed = np.sqrt((d["velocity"][fl] ** 2).sum(axis=1))
        fig, ax = plt.subplots(figsize=(8, 5))
        wall = d["type"] == 1
        ax.scatter(d["Points"][wall, 0], d["Points"][wall, 1], s=0.2, c="0.8")
        order = np.argsort(P[:, 2])
        sc = ax.scatter(P[order, 0], P[order, 1], s=1.0, c=speed[order], cmap="jet", vmin=0, vmax=max(3.0, speed.max()))
        fig.colorbar(sc, ax=ax, label="|V| [m/s]")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"t = {t:.2f} s: fluid from above, coloured by speed", fontsize=9)
        _save(fig, figdir / f"snapshot_t{tp:g}.png", made)
    # free-surface speed around the bend at the last profile time (Fig. 5)
    tp = times[-1] if times else frames[-1][0]
    t, path = min(frames, key=lambda f: abs(f[0] - tp))
    d = read_vtu(path)
    m = (d["type"] == 0) & (d["free_surface"] == 1)
    P = d["Points"][m]
    V = d["velocity"][m]
    near = P[:, 0] > b["reservoir_length"] + b["reach1"] - 1.5
    P, V = P[near], V[near]
    speed = np.sqrt((V ** 2).sum(axis=1))
    atomic_write(figdir / f"surface_velocity_t{tp:g}.csv", "x,y,z,u,v,w,speed\n" + "".join(
        f"{a:.4f},{b_:.4f},{c:.4f},{u:.4f},{v:.4f},{w:.4f},{s:.4f}\n" for (a, b_, c), (u, v, w), s in zip(P, V, speed)))
    made.append(figdir / f"surface_velocity_t{tp:g}.csv")
    fig, ax = plt.subplots(figsize=(6, 6))
    sc = ax.scatter(P[:, 0], P[:, 1], s=3, c=speed, cmap="jet")
    fig.colorbar(sc, ax=ax, label="|V| [m/s]")
    ax.set_aspect("equal")
    ax.set_title(f"free-surface speed around the bend, t = {t:.2f} s", fontsize=9)
    _save(fig, figdir / f"surface_velocity_t{tp:g}.png", made)
    return made


def solid_outlines(out: Path, z_cut: float | None = None, frame: int = 0) -> list[np.ndarray]:
    """Line segments (K, 2, 2) in the view plane of the solids' surfaces a run wrote (its
    ``geometry/solids.vtu``, or with moving walls ``solids_<frame>.vtu``, the walls at that output
    frame: 2D segments as written, 3D triangles cut at ``z_cut``)."""
    geo = out / "geometry" / "solids.vtu"
    if not geo.exists():
        geo = out / "geometry" / f"solids_{frame:05d}.vtu"
    if not geo.exists():
        return []
    import meshio

    mesh = meshio.read(geo, file_format="vtu")
    segs = []
    for block in mesh.cells:
        pts = np.asarray(mesh.points)
        if block.type == "line":
            segs.append(pts[np.asarray(block.data)][:, :, :2])
        elif block.type == "triangle" and z_cut is not None:
            from trimesh import Trimesh
            from trimesh.intersections import mesh_plane

            cut = mesh_plane(Trimesh(pts, np.asarray(block.data), process=False), [0.0, 0.0, 1.0], [0.0, 0.0, z_cut])
            segs.append(np.asarray(cut)[:, :, :2])
    return segs


def plot_snapshots(out: Path, figdir: Path, case) -> list[Path]:
    """The fluid at four output times (the first, the last and two between), coloured by speed,
    with the solids' outlines: 2D from the side, 3D from above."""
    from matplotlib.collections import LineCollection

    plt = _plt()
    frames = _frames(out)
    if not frames:
        return []
    picks = sorted({frames[round(k * (len(frames) - 1) / 3)] for k in range(4)})
    up = case.dim - 1
    d0 = read_vtu(picks[0][1])
    fl0 = d0["type"] == 0
    z_cut = None
    if case.dim == 3:
        z = d0["Points"][fl0, 2]
        z_cut = 0.5 * (z.min() + z.max()) if z.size else None
    made = []
    vmax = None
    for t, path in picks:
        outlines = solid_outlines(out, z_cut, frames.index((t, path)))  # moving walls where they are at t
        d = read_vtu(path)
        fl = d["type"] == 0
        speed = np.sqrt((d["velocity"][fl] ** 2).sum(axis=1))
        vmax = vmax or max(float(np.sqrt(2 * 9.81 * max(case.l0, np.ptp(d0["Points"][fl0, up]) if fl0.any() else 0))), 0.1)
        P = d["Points"][fl]
        fig, ax = plt.subplots(figsize=(8, 4.5))
        order = np.argsort(P[:, 2]) if case.dim == 3 else slice(None)
        size = 4.0 if case.dim == 2 else 1.5
        sc = ax.scatter(P[order, 0], P[order, 1], s=size, c=speed[order], cmap="jet", vmin=0, vmax=vmax, lw=0)
        for seg in outlines:
            ax.add_collection(LineCollection(seg, colors="k", linewidths=1.0))
        fig.colorbar(sc, ax=ax, label="|V| [m/s]")
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        view = "from the side" if case.dim == 2 else f"from above; solids cut at z = {z_cut:.3g} m" if z_cut is not None else "from above"
        ax.set_title(f"{case.case['name']}, t = {t:.3f} s: fluid coloured by speed, {view}", fontsize=9)
        _save(fig, figdir / f"snapshot_t{t:g}.png", made)
    return made


def plot_run(out, figdir=None) -> list[Path]:
    """Make every figure the run's outputs allow; returns the files written."""
    from .config import load_case

    from .config import CaseError

    out = Path(out)
    figdir = Path(figdir) if figdir else out / "figures"
    case = load_case(out / "case.toml")  # before anything is written: a folder that is no run fails here
    kinds = [(out / "probes.csv").exists(),
             case.bend.get("enabled") and (out / "centreline_profiles.csv").exists(),
             not case.bend.get("enabled") and (out / "particles.pvd").exists()]
    if not any(kinds):
        raise CaseError(f"{out}: nothing to plot (no probes.csv, centreline_profiles.csv or particles.pvd); run "
                        "the case with --steps or --end-time above 0 first")
    figdir.mkdir(parents=True, exist_ok=True)
    made = []
    if kinds[0]:
        made += plot_probes(out, figdir, case)
    if kinds[1]:
        made += plot_bend(out, figdir, case)
    elif kinds[2]:
        made += plot_snapshots(out, figdir, case)
    return made  # the run's own files (summary.json included) are left as the run wrote them


def plot_maxima_comparison(dirs, png: Path) -> str:
    """Each probe's maximum in several runs (e.g. the three reservoir depths, paper Fig. 7):
    a grouped bar figure and a Markdown table (returned)."""
    plt = _plt()
    from .config import load_case

    runs = []
    for d in dirs:
        d = Path(d)
        case = load_case(d / "case.toml")
        label = f"{case.bend['water_depth']:g} m" if case.bend.get("enabled") else case.case["name"]
        runs.append((label, probe_maxima(d)))
    names = [n for n in runs[0][1] if n in pressure_probe_names(load_case(Path(dirs[0]) / "case.toml"))]
    fig, ax = plt.subplots(figsize=(10, 3.8))
    width = 0.8 / len(runs)
    for k, (label, mx) in enumerate(runs):
        ax.bar(np.arange(len(names)) + k * width, [mx.get(n, np.nan) for n in names], width, label=label)
    ax.set_xticks(np.arange(len(names)) + 0.4 - width / 2, names)
    ax.set_ylabel("maximum pressure [Pa]")
    ax.legend(title="reservoir depth")
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)
    rows = ["| probe | " + " | ".join(lbl for lbl, _ in runs) + " |", "|---|" + "---|" * len(runs)]
    rows += [f"| {n} | " + " | ".join(f"{mx.get(n, float('nan')):.0f}" for _, mx in runs) + " |" for n in names]
    return "\n".join(rows)
