"""The registry of pressure models (mpsflow.models): one definition per model, and what the rest of
the code takes from it."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from mpsflow import config, models
from mpsflow.config import CaseError

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"


def test_codes_are_unique_per_key_and_never_a_retired_one():
    for key in models.KEYS:
        codes = [m.code for m in models.MODELS if m.key == key]
        assert len(codes) == len(set(codes)), key
        assert not set(codes) & set(models.RETIRED.get(key, ())), key


def test_every_model_key_is_a_choice_key_of_the_schema_with_the_registry_s_choices():
    for key in models.KEYS:
        k = config.SCHEMA["method"][key]
        assert k.kind == "choice" and k.choices == models.choices(key)
    for s in models.STABILISERS:
        assert s.key in config.SCHEMA["method"]
        for other, _ in s.requires + s.excludes:
            assert other in config.SCHEMA["method"]
        for p in s.params:
            assert p in config.SCHEMA["method"]


def test_every_equation_a_model_cites_is_in_docs_method():
    text = (ROOT / "docs" / "method.md").read_text()
    cited = [e for m in models.MODELS for e in [m.equation] if e] + [s.equation for s in models.STABILISERS]
    for eq in cited:
        for number in re.findall(r"\d+", eq):
            assert f"({number})" in text, f"docs/method.md has no equation ({number})"


def test_every_scheme_runs_registered_models():
    for name, bundle in config.SCHEMES.items():
        for key, value in bundle.items():
            if key in models.KEYS:
                models.model(key, value)  # raises KeyError for a model the registry does not hold


@pytest.mark.parametrize("divergence", models.choices("divergence"))
def test_wall_normals_are_computed_exactly_when_a_model_needs_them(divergence):
    """The registry's needs decide; that the kernels then use them is test_scheme_bits's (a model
    that uses normals without declaring them changes its digest)."""
    from mpsflow.runner import make_simulation

    case = config.load_case(CASES / "hydrostatic_2d.toml",
                            overrides=['method.scheme="paper"', f'method.divergence="{divergence}"'])
    sim = make_simulation(case)
    assert (sim.particles.normal is not None) == (models.WALL_NORMALS in models.model("divergence", divergence).needs)


@pytest.mark.parametrize("overrides, key", [
    (["method.sound_speed=0.0", "method.bulk_viscosity=0.01"], "method.bulk_viscosity"),
    (["method.sound_speed=20.0", "method.bulk_viscosity=0.01", "method.repulsion_memory=0.5"], "method.bulk_viscosity"),
    (['method.initial_pressure="projected"', 'case.fluid_lattice="close_packed"'], "method.initial_pressure"),
])
def test_a_registered_exclusion_is_a_case_error_naming_the_key(overrides, key):
    with pytest.raises(CaseError, match=re.escape(f"[{key}]")):
        config.load_case(CASES / "hydrostatic_2d.toml", overrides=['method.scheme="paper"', *overrides])


def test_the_tiers_of_the_models_are_the_schema_s():
    for m in models.MODELS:
        by_choice = config.CHOICE_STATUS.get(f"method.{m.key}", {})
        assert by_choice.get(m.name, config.status_of(f"method.{m.key}")) == m.status, (m.key, m.name)
