"""Scale-free physics (docs/method.md eq. 55): a Froude-scaled copy of a case gives the same
dimensionless answer. ``cases/dambreak_2d.toml`` (a = 0.15 m) and its copy 64 times larger: every
length × 64, dt and times × 8, viscosity × 512 (Froude and Reynolds numbers kept; each factor a
power of two, so every scaled input is exact in binary floating point)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpsflow.config import load_case
from mpsflow.runner import run_case

from conftest import CASES

L, T = 64.0, 8.0  # the copy's length and time factors (T = sqrt(L))
A = 0.15  # the column's width a [m]
SPACING = 0.01  # a/15: coarse, the arithmetic is what is compared
END = 0.4  # [s]: past the end-wall impact (the front reaches x = 4a near t = 0.3 s)


def _keys(scale: float, scheme: str) -> list[str]:
    s, t = scale, math.sqrt(scale)
    return [f'method.scheme="{scheme}"', f"case.spacing={SPACING * s!r}", f"tank.inner_max=[{0.6 * s!r}, {0.45 * s!r}]",
            f"fluid.0.max=[{0.15 * s!r}, {0.30 * s!r}]", f"time.dt={0.0002 * 2 * t!r}",
            f"time.end_time={END * t!r}", f"time.output_interval={END * t!r}", f"time.probe_interval={0.0004 * t!r}",
            f"physics.viscosity={1.0e-6 * s * t!r}", f"level_gauge.0.position=[{0.0025 * s!r}]",
            f"pressure_probe.0.position=[{0.6 * s!r}, {0.02 * s!r}]"]


def _dimensionless(tmp_path, scale: float, scheme: str):
    """(t sqrt(g/a), p / (rho g a) at the end wall, h / a at the back wall) of the run at ``scale``."""
    case = load_case(CASES / "dambreak_2d.toml", overrides=_keys(scale, scheme))
    out = tmp_path / f"{scheme}_{scale:g}"
    run_case(case, out, progress=False, log=lambda *a: None)
    data = np.genfromtxt(out / "probes.csv", delimiter=",", names=True)
    a, g, rho = A * scale, 9.81, case.physics["density"]
    return (data["time"] * math.sqrt(g / a), data["p_right_wall"] / (rho * g * a), data["h_back_wall"] / a,
            case.method)


@pytest.mark.parametrize("scheme", ["loads", "paper"])
def test_a_froude_scaled_copy_gives_the_same_dimensionless_answer(tmp_path, scheme):
    """The end-wall pressure p/(rho g a) and the back-wall level h/a against t sqrt(g/a) agree
    within 1 % RMS of their range (the target) under the default scheme and the paper's; the
    default's sound speed and bulk viscosity follow the scale (c × 8, nu_b × 512). Break-checked:
    with the lab-scale sound speed and bulk viscosity of the old bundle (c = 20 m/s, nu_b = 0.3 m²/s
    at both scales) the pressure differs by about a sixth of its range."""
    t1, p1, h1, m1 = _dimensionless(tmp_path, 1.0, scheme)
    t2, p2, h2, m2 = _dimensionless(tmp_path, L, scheme)
    assert np.allclose(t1, t2, rtol=1e-9)
    assert m2["sound_speed"] == pytest.approx(T * m1["sound_speed"], rel=1e-12)
    assert m2["bulk_viscosity"] == pytest.approx(L * T * m1["bulk_viscosity"], rel=1e-12)
    for name, x, y in (("p/(rho g a)", p1, p2), ("h/a", h1, h2)):
        rms = float(np.sqrt(np.mean((x - y) ** 2)) / (x.max() - x.min()))
        print(f"{scheme}: {name} RMS difference {rms:.2e} of its range")
        assert rms <= 0.01, f"{name}: {rms:.3g} of its range"
    assert p1.max() > 0.5  # the impact is inside the compared window
