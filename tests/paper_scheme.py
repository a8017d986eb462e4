"""The paper's scheme under the options a test puts on top (docs/method.md §7): ``load_case`` and
``validate`` as in :mod:`mpsflow.config`, with method.scheme = "paper" unless the test names a
scheme. The tests of the models' arithmetic were written against it; the default scheme
('loads') has its own tests (test_physics, test_froude_twin, test_pressure_models)."""

from __future__ import annotations

from mpsflow import config

PAPER = 'method.scheme="paper"'


def load_case(path, overrides=(), spacing=None):
    """:func:`mpsflow.config.load_case` under the paper's scheme (a scheme in ``overrides`` wins)."""
    return config.load_case(path, overrides=[PAPER, *overrides], spacing=spacing)


def validate(raw, **kw):
    """:func:`mpsflow.config.validate` of a case dict under the paper's scheme unless it names one."""
    if isinstance(raw, dict):
        raw.setdefault("method", {})
        if isinstance(raw["method"], dict):
            raw["method"].setdefault("scheme", "paper")
    return config.validate(raw, **kw)
