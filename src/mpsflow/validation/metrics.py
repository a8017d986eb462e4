"""What a check reports: one measured number with its tolerance and verdict (:func:`metric`), the
paper's readings of the bend, and a figure helper the checks share."""

from __future__ import annotations

import math

#: The paper's readings of the bend case (docs/bend/README.md), listed beside the measured values.
PAPER_BEND = {
    3.0: "the front passes the bend; the highest level near x = 6.7 m (blocking by the bend)",
    5.0: "two peaks, up- and downstream of the bend; backflow at the channel end and at the bend",
    7.0: "a high-water zone over x = 5.7-7.2 m; two developed low-speed regions",
}


def plain_log_ticks(ax, ticks) -> None:
    """Label a log-scaled x axis at ``ticks`` with plain numbers (no 10^k, no minor labels)."""
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    ax.set_xticks(ticks)
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())


def metric(name, value, unit="", tolerance=None, compare="<=", reference=""):
    """One measured number, with its tolerance and verdict (``passed`` None: reported only)."""
    value = float(value)
    passed = None
    if tolerance is not None:
        ok = {"<=": value <= tolerance, ">=": value >= tolerance, ">": value > tolerance, "<": value < tolerance}[compare]
        passed = bool(math.isfinite(value) and ok)
    return {"name": name, "value": value, "unit": unit, "tolerance": tolerance, "compare": compare,
            "passed": passed, "reference": reference}
