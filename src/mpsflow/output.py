"""Output: ParaView time series (PVD + VTU), probe CSV, the JSON summary. Never half-written.

Every file is written to a temporary name in its folder and renamed into place, so a reader (or
a crash) never sees a partial file. VTU files are written by meshio as compressed binary
(zlib, at level ZLIB_LEVEL), which ParaView and VTK's own reader read; meshio is imported only
when a file is written or read.
"""

from __future__ import annotations

import json
import os
import zlib
from pathlib import Path

import numpy as np

from .particles import ParticleSet


def atomic_write(path: Path, data: bytes | str) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(tmp, mode) as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


#: zlib's level for the VTU files. meshio's writer has no level argument and compresses at zlib's
#: default (6); level 1 writes a frame about 2.7 times faster for about 1 % more bytes
#: (benchmarks/vtu_writer.py). Any level is read by the same zlib inflate.
ZLIB_LEVEL = 1


class _Zlib:
    """zlib with compress at ZLIB_LEVEL, for meshio's VTU module (the one name it compresses with)."""

    def __getattr__(self, name):
        return getattr(zlib, name)

    @staticmethod
    def compress(data, level=None):
        return zlib.compress(data, ZLIB_LEVEL if level is None else level)


def _meshio():
    """meshio, its VTU writer compressing at ZLIB_LEVEL (where its module has the name it uses)."""
    import meshio

    vtu = getattr(getattr(meshio, "vtu", None), "_vtu", None)
    if vtu is not None and getattr(vtu, "zlib", None) is zlib:
        vtu.zlib = _Zlib()
    return meshio


def write_vtu(path: Path, points, cells: list, point_data: dict | None = None, cell_data: dict | None = None) -> None:
    """A VTK UnstructuredGrid file through meshio, binary and zlib-compressed (level ZLIB_LEVEL),
    written to a temporary name and renamed into place. ``cells``: meshio's [(type, connectivity)] blocks."""
    meshio = _meshio()

    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    mesh = meshio.Mesh(np.ascontiguousarray(points, dtype=np.float64), cells, point_data=point_data or {},
                       cell_data=cell_data or {})
    meshio.write(tmp, mesh, file_format="vtu", binary=True, compression="zlib")
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)


def particle_frame(p: ParticleSet) -> tuple[np.ndarray, dict]:
    """A copy of what a particle file holds (points (n, 3) and the point arrays), so the run can
    go on while it is written."""
    data = {
        "id": p.id.astype(np.int64),
        "velocity": np.array(p.vel.T, dtype=np.float32, order="C"),
        "pressure": p.pressure.astype(np.float32),
        "number_density": p.number_density.astype(np.float32),
        "type": p.ptype.astype(np.uint8),
        "free_surface": p.free_surface.astype(np.uint8),
        "body": p.body.astype(np.int32),
    }
    return np.array(p.pos.T, dtype=np.float64, order="C"), data


def write_frame_vtu(path: Path, frame: tuple[np.ndarray, dict]) -> None:
    points, data = frame
    write_vtu(path, points, [("vertex", np.arange(len(points), dtype=np.int64).reshape(-1, 1))], point_data=data)


def write_particles_vtu(path: Path, p: ParticleSet) -> None:
    """The particles as VTK vertex cells with the point arrays ``id``, ``velocity``, ``pressure``,
    ``number_density``, ``type``, ``free_surface``, ``body`` (the solid a wall or dummy particle
    belongs to: 0 the tank, then the obstacles and the solids; fluid -1)."""
    write_frame_vtu(path, particle_frame(p))


def write_surfaces(path: Path, surfaces, displacement: np.ndarray | None = None) -> None:
    """The solids' surfaces (:class:`mpsflow.surfaces.Surfaces`) as a VTU file (cell array
    ``body``), moved by ``displacement`` (bodies, 3)."""
    pts = surfaces.points if displacement is None else surfaces.moved(displacement)
    write_vtu(path, pts, [(surfaces.kind, surfaces.cells)], cell_data={"body": [surfaces.body]})


def read_vtu(path) -> dict:
    """The point arrays of a VTU file (meshio), with its points as ``Points`` (n, 3)."""
    import meshio

    mesh = meshio.read(path, file_format="vtu")
    out = {k: np.asarray(v) for k, v in mesh.point_data.items()}
    out["Points"] = np.asarray(mesh.points)
    return out


class RunWriter:
    """Writes a run's folder: ``particles.pvd`` + ``vtk/*.vtu``, ``probes.csv``, ``summary.json``,
    and the solids' surfaces (``geometry/solids.vtu``, one file per frame when walls move; part 1
    of every time step in the PVD, so ParaView shows the water and the walls together).

    With ``background`` a frame is copied and written by a second thread while the run goes on
    (zlib, most of the writing time, releases the GIL); at most one frame is in flight, and
    :meth:`flush` (before a checkpoint, at the end) waits for it and raises what it raised. The
    PVD names a frame only once its file is complete."""

    def __init__(self, out: Path, surfaces=None, motions=None, background: bool = False):
        self.out = Path(out)
        self._pool = None
        if background:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mpsflow-frames")
        self._pending = None
        (self.out / "vtk").mkdir(parents=True, exist_ok=True)
        self.frames: list[tuple[float, str]] = []
        self.probe_rows: list[list[float]] = []
        self.probe_names: list[str] = []
        self._surfaces = surfaces  # surfaces.Surfaces, None, or a callable that makes them when a frame is written
        self.motions = motions if motions is not None and motions.moving else None  # motion.WallMotions

    @property
    def surfaces(self):
        """The solids' surfaces (made on first use: the mesh libraries load only when a frame is written)."""
        if callable(self._surfaces):
            self._surfaces = self._surfaces()
        return self._surfaces

    def geometry_file(self, frame: int) -> str:
        return "geometry/solids.vtu" if self.motions is None else f"geometry/solids_{frame:05d}.vtu"

    def write_particles(self, p: ParticleSet, t: float) -> None:
        frame = particle_frame(p)
        self.flush()
        if self._pool is None:
            self._write(frame, t)
        else:
            self.surfaces  # made here, not in the writing thread
            self._pending = self._pool.submit(self._write, frame, t)

    def flush(self) -> None:
        """Wait for the frame being written (re-raising its error)."""
        if self._pending is not None:
            job, self._pending = self._pending, None
            job.result()

    def close(self) -> None:
        try:
            self.flush()
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=True)
                self._pool = None

    def _write(self, frame, t: float) -> None:
        name = f"vtk/particles_{len(self.frames):05d}.vtu"
        write_frame_vtu(self.out / name, frame)
        if self.surfaces is not None:
            geo = self.out / self.geometry_file(len(self.frames))
            if self.motions is not None or not geo.exists():
                geo.parent.mkdir(exist_ok=True)
                write_surfaces(geo, self.surfaces, None if self.motions is None else self.motions.displacement(t))
        self.frames.append((t, name))
        self.write_pvd()

    def write_pvd(self) -> None:
        rows = []
        for k, (t, f) in enumerate(self.frames):
            rows.append(f'<DataSet timestep="{t:.9g}" group="" part="0" file="{f}"/>\n')
            if self.surfaces is not None:
                rows.append(f'<DataSet timestep="{t:.9g}" group="" part="1" file="{self.geometry_file(k)}"/>\n')
        text = ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="1.0" byte_order="LittleEndian">\n'
                f"<Collection>\n{''.join(rows)}</Collection>\n</VTKFile>\n")
        atomic_write(self.out / "particles.pvd", text)

    def add_probe_row(self, t: float, values) -> None:
        self.probe_rows.append([t, *values])

    def write_probes(self) -> None:
        if not self.probe_names:
            return
        lines = [",".join(["time"] + self.probe_names)]
        lines += [",".join(f"{v:.9g}" for v in row) for row in self.probe_rows]
        atomic_write(self.out / "probes.csv", "\n".join(lines) + "\n")

    def write_summary(self, summary: dict) -> None:
        atomic_write(self.out / "summary.json", json.dumps(summary, indent=2) + "\n")
