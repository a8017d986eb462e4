"""Reference data shipped with mpsflow (copied with their source lines from shared/data)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).parent


def load(name: str) -> dict[str, np.ndarray]:
    """Columns of ``name``.csv by header name (numeric columns as float arrays, others as str)."""
    lines = [ln for ln in (HERE / f"{name}.csv").read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    header = lines[0].split(",")
    rows = [ln.split(",") for ln in lines[1:]]
    out = {}
    for k, col in enumerate(header):
        vals = [r[k] if k < len(r) else "" for r in rows]
        try:
            out[col] = np.array([float(v) if v != "" else np.nan for v in vals])
        except ValueError:
            out[col] = np.array(vals)
    return out


def source_lines(name: str) -> list[str]:
    return [ln for ln in (HERE / f"{name}.csv").read_text().splitlines() if ln.startswith("#")]
