"""Output: ParaView time series (PVD + VTU), probe CSV, the JSON summary. Never half-written.

Every file is written to a temporary name in its folder and renamed into place, so a reader (or
a crash) never sees a partial file. VTU files use inline base64 binary arrays, which ParaView and
the ``vtk`` package read; no VTK library is needed to write them.
"""

from __future__ import annotations

import base64
import json
import os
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


_VTK_TYPES = {np.float32: "Float32", np.float64: "Float64", np.int32: "Int32", np.int64: "Int64",
              np.uint8: "UInt8", np.uint32: "UInt32"}


def _data_array(name: str, arr: np.ndarray, ncomp: int = 1) -> str:
    arr = np.ascontiguousarray(arr)
    raw = arr.tobytes()
    header = np.array([len(raw)], dtype=np.uint64).tobytes()
    payload = base64.b64encode(header + raw).decode("ascii")
    vtype = _VTK_TYPES[arr.dtype.type]
    return (f'<DataArray type="{vtype}" Name="{name}" NumberOfComponents="{ncomp}" format="binary">'
            f"{payload}</DataArray>\n")


def vtu_bytes(p: ParticleSet) -> bytes:
    """A VTK UnstructuredGrid of the particles as vertex cells, with the point arrays
    ``id``, ``velocity``, ``pressure``, ``number_density``, ``type``, ``free_surface``, ``body``
    (the solid a wall or dummy particle belongs to: 0 the tank, k + 1 obstacle k; fluid -1)."""
    n = p.n
    pts = np.ascontiguousarray(p.pos.T, dtype=np.float64)
    vel = np.ascontiguousarray(p.vel.T, dtype=np.float32)
    parts = [
        '<?xml version="1.0"?>\n',
        '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n',
        f'<UnstructuredGrid><Piece NumberOfPoints="{n}" NumberOfCells="{n}">\n',
        "<PointData Scalars=\"pressure\" Vectors=\"velocity\">\n",
        _data_array("id", p.id.astype(np.int64)),
        _data_array("velocity", vel, 3),
        _data_array("pressure", p.pressure.astype(np.float32)),
        _data_array("number_density", p.number_density.astype(np.float32)),
        _data_array("type", p.ptype.astype(np.uint8)),
        _data_array("free_surface", p.free_surface.astype(np.uint8)),
        _data_array("body", p.body.astype(np.int32)),
        "</PointData>\n<Points>\n",
        _data_array("Points", pts, 3),
        "</Points>\n<Cells>\n",
        _data_array("connectivity", np.arange(n, dtype=np.int64)),
        _data_array("offsets", np.arange(1, n + 1, dtype=np.int64)),
        _data_array("types", np.ones(n, dtype=np.uint8)),
        "</Cells>\n</Piece></UnstructuredGrid>\n</VTKFile>\n",
    ]
    return "".join(parts).encode("ascii")


def read_vtu(path) -> dict:
    """Read back the arrays of a VTU written by :func:`vtu_bytes` (for tests and tools)."""
    import re

    text = Path(path).read_text()
    out = {}
    for m in re.finditer(r'<DataArray type="(\w+)" Name="(\w+)" NumberOfComponents="(\d)" format="binary">([^<]*)</DataArray>', text):
        vtype, name, ncomp, payload = m.group(1), m.group(2), int(m.group(3)), m.group(4)
        raw = base64.b64decode(payload)[8:]
        dtype = {v: k for k, v in _VTK_TYPES.items()}[vtype]
        arr = np.frombuffer(raw, dtype=dtype)
        out[name] = arr.reshape(-1, ncomp) if ncomp > 1 else arr
    return out


class RunWriter:
    """Writes a run's folder: ``particles.pvd`` + ``vtk/*.vtu``, ``probes.csv``, ``summary.json``."""

    def __init__(self, out: Path):
        self.out = Path(out)
        (self.out / "vtk").mkdir(parents=True, exist_ok=True)
        self.frames: list[tuple[float, str]] = []
        self.probe_rows: list[list[float]] = []
        self.probe_names: list[str] = []

    def write_particles(self, p: ParticleSet, t: float) -> None:
        name = f"vtk/particles_{len(self.frames):05d}.vtu"
        atomic_write(self.out / name, vtu_bytes(p))
        self.frames.append((t, name))
        self.write_pvd()

    def write_pvd(self) -> None:
        rows = "".join(f'<DataSet timestep="{t:.9g}" group="" part="0" file="{f}"/>\n' for t, f in self.frames)
        text = ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="1.0" byte_order="LittleEndian">\n'
                f"<Collection>\n{rows}</Collection>\n</VTKFile>\n")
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
