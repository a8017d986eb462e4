"""Prescribed wall motion (docs/method.md §6, eqs. 21–24): solids that translate with a given
displacement d(t) — a gate lifted out of the water, a sloshing tank, a piston wave maker.

A solid ("body") is the tank (body 0), an ``[[obstacle]]`` (body k + 1 for obstacle k) or a
``[[solid]]`` mesh (after the obstacles). Each particle carries its body (``ParticleSet.body``; fluid: -1). A body moves by a translation d(t)
with d(0) = 0 (the case's geometry is the position at t = 0): ``linear`` (a constant velocity
between a start and a stop time), ``harmonic`` (A axis (sin(2π t / T + φ) − sin φ)) or ``table``
(time → displacement from a CSV file, interpolated linearly, held beyond its ends). An obstacle or
solid without a motion of its own moves with the tank. Over a step t^n → t^{n+1} every wall and dummy
particle of a body moves by d(t^{n+1}) − d(t^n) and carries the step's mean velocity
(d(t^{n+1}) − d(t^n)) / Δt, which enters viscosity, the PPE's divergence and collisions like any
neighbour's velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import CaseError

KINDS = ("none", "linear", "harmonic", "table")


@dataclass(frozen=True)
class Motion:
    """One body's prescribed translation d(t) [m] (3 components; 2D cases have d_z = 0)."""

    kind: str
    velocity: np.ndarray = None  # linear [m/s]
    start: float = 0.0  # linear [s]
    stop: float = math.inf  # linear [s]
    amplitude: float = 0.0  # harmonic [m]
    period: float = 1.0  # harmonic [s]
    axis: np.ndarray = None  # harmonic, unit vector
    phase: float = 0.0  # harmonic [rad]
    table_t: np.ndarray = None  # table [s], increasing
    table_d: np.ndarray = None  # table (3, k) [m]

    def displacement(self, t: float) -> np.ndarray:
        """d(t), eqs. (21)–(23)."""
        if self.kind == "linear":
            return self.velocity * (min(max(t, self.start), self.stop) - self.start)
        if self.kind == "harmonic":
            w = 2.0 * math.pi / self.period
            return self.amplitude * self.axis * (math.sin(w * t + self.phase) - math.sin(self.phase))
        if self.kind == "table":
            return np.array([np.interp(t, self.table_t, self.table_d[a]) for a in range(3)])
        return np.zeros(3)

    def samples(self, t_end: float) -> tuple[np.ndarray, np.ndarray]:
        """(t, d(t)) at enough times in [0, t_end] to bound d's range and its speed: (k,), (3, k)."""
        ts = list(np.linspace(0.0, t_end, 2049))
        if self.kind == "linear":
            ts += [min(self.start, t_end), min(self.stop, t_end)]
        elif self.kind == "table":
            ts += [t for t in self.table_t if 0.0 <= t <= t_end]
        elif self.kind == "harmonic":  # the extremes sin = ±1
            w = 2.0 * math.pi / self.period
            k0 = math.floor((-self.phase) / math.pi - 0.5)
            while True:
                t = ((k0 + 0.5) * math.pi - self.phase) / w
                k0 += 1
                if t > t_end:
                    break
                if t >= 0.0:
                    ts.append(t)
                if len(ts) > 200_000:
                    break
        ts = np.unique(np.clip(ts, 0.0, t_end))
        return ts, np.stack([self.displacement(t) for t in ts], axis=1)


def _need(path, key, section, name, kind):
    if section.get(name) is None:
        raise CaseError(f"{path}: [{key}.{name}] is required for motion = \"{kind}\"")
    return section[name]


def read_table(path, key: str, file: Path, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """A motion table: CSV rows ``t, dx, dy`` (2D) or ``t, dx, dy, dz`` (3D); lines starting with
    ``#`` and one header line are skipped. Errors name the case file, the key and the table."""
    where = f"{path}: [{key}.table]"
    if not file.is_file():
        raise CaseError(f"{where} no such file {file}; give the path relative to the case file")
    try:
        lines = file.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise CaseError(f"{where} cannot read {file} ({e.__class__.__name__}); give a UTF-8 CSV file") from None
    rows = []
    for n, line in enumerate(lines, start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = [x.strip() for x in s.split(",")]
        try:
            vals = [float(x) for x in parts]
        except ValueError:
            if not rows:  # a header line
                continue
            raise CaseError(f"{where} {file} line {n}: not a number in {s!r}; every row is t, dx, dy"
                            + (", dz" if dim == 3 else "")) from None
        if len(vals) != dim + 1:
            raise CaseError(f"{where} {file} line {n}: {len(vals)} columns, need {dim + 1} (t, dx, dy"
                            + (", dz" if dim == 3 else "") + f") for a {dim}D case")
        if not all(math.isfinite(v) for v in vals):
            raise CaseError(f"{where} {file} line {n}: non-finite value; give finite numbers")
        rows.append(vals)
    if len(rows) < 2:
        raise CaseError(f"{where} {file} has {len(rows)} data rows; give at least two (t, displacement)")
    a = np.array(rows)
    if np.any(np.diff(a[:, 0]) <= 0):
        bad = int(np.argmax(np.diff(a[:, 0]) <= 0)) + 2
        raise CaseError(f"{where} {file}: time is not increasing at data row {bad}; sort the rows by time")
    d = np.zeros((3, a.shape[0]))
    d[:dim] = a[:, 1:].T
    return a[:, 0].copy(), d


def from_section(section: dict, key: str, path, dim: int) -> Motion | None:
    """The motion a ``[tank]``, ``[[obstacle]]`` or ``[[solid]]`` table describes (None for ``motion = "none"``);
    :class:`CaseError` naming the key for an incomplete or impossible one."""
    kind = section.get("motion", "none")
    if kind == "none":
        return None

    def vec3(v):
        out = np.zeros(3)
        out[:dim] = v
        return out

    if kind == "linear":
        v = vec3(_need(path, key, section, "velocity", kind))
        start = section.get("start_time", 0.0)
        stop = section.get("stop_time")
        stop = math.inf if stop is None else stop
        if stop <= start:
            raise CaseError(f"{path}: [{key}.stop_time] must be after {key}.start_time ({start:g} s), got {stop:g}")
        return Motion(kind, velocity=v, start=start, stop=stop)
    if kind == "harmonic":
        amp = _need(path, key, section, "amplitude", kind)
        period = _need(path, key, section, "period", kind)
        if period <= 0:
            raise CaseError(f"{path}: [{key}.period] must be > 0 s for a harmonic motion, got {period!r}")
        axis = vec3(_need(path, key, section, "axis", kind))
        norm = float(np.sqrt((axis ** 2).sum()))
        if norm == 0.0:
            raise CaseError(f"{path}: [{key}.axis] must not be the zero vector; give the direction of the motion")
        return Motion(kind, amplitude=float(amp), period=float(period), axis=axis / norm,
                      phase=float(section.get("phase", 0.0)))
    # table
    name = _need(path, key, section, "table", kind)
    file = Path(name)
    if not file.is_absolute():
        file = Path(path).parent / file
    t, d = read_table(path, key, file, dim)
    m = Motion(kind, table_t=t, table_d=d)
    d0 = m.displacement(0.0)
    if np.abs(d0).max() > 1e-12:
        raise CaseError(f"{path}: [{key}.table] {file}: the displacement at t = 0 is "
                        f"{tuple(round(float(x), 9) for x in d0[:dim])} m; it must be 0 (the case's geometry is "
                        "the position at t = 0): subtract the first row's displacement")
    return m


def table_files(data: dict) -> list[tuple[str, int | None]]:
    """The motion tables a case uses: (section, obstacle index or None for the tank)."""
    out = []
    if data["tank"].get("enabled") and data["tank"].get("motion") == "table":
        out.append(("tank", None))
    out += [("obstacle", j) for j, ob in enumerate(data["obstacle"]) if ob.get("motion") == "table"]
    out += [("solid", k) for k, sol in enumerate(data.get("solid", [])) if sol.get("motion") == "table"]
    return out


class WallMotions:
    """The motions of a case's bodies: body 0 the tank, body k + 1 obstacle k, then the [[solid]]
    meshes; each its own motion, or the tank's when it has none."""

    def __init__(self, case):
        dim, path = case.dim, case.path
        tank = from_section(case.tank, "tank", path, dim) if case.tank.get("enabled") else None
        self.motions = [tank] + [from_section(ob, f"obstacle[{j}]", path, dim) or tank
                                 for j, ob in enumerate(case.obstacle)]
        self.motions += [from_section(sol, f"solid[{k}]", path, dim) or tank
                         for k, sol in enumerate(case.data.get("solid", []))]
        self.moving = any(m is not None for m in self.motions)
        self.dt = case.time["dt"]

    @property
    def count(self) -> int:
        return len(self.motions)

    def displacement(self, t: float) -> np.ndarray:
        """(bodies, 3): every body's d(t)."""
        return np.array([np.zeros(3) if m is None else m.displacement(t) for m in self.motions])

    def step(self, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
        """(shift, velocity), each (bodies, 3): the step's d(t1) − d(t0) and its mean velocity (eq. 24)."""
        shift = self.displacement(t1) - self.displacement(t0)
        return shift, shift / (t1 - t0)

    def max_speed(self, t0: float, t1: float) -> float:
        return float(np.sqrt((self.step(t0, t1)[1] ** 2).sum(axis=1)).max())
