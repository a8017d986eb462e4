"""Case files: the TOML schema, its defaults (in one place: ``SCHEMA``), validation and overrides.

A case file is a TOML document with the sections of :data:`SCHEMA` and :data:`TABLE_SCHEMA`. Every
key has a type, a default (or is required) and a check; unknown keys, wrong types and impossible
values raise :class:`CaseError`, whose message names the file, the key and the fix. Nothing is
written before a case validates.

    schema.py   the keys, their defaults, checks and tiers; the schemes
    load.py     the TOML file, --set and --spacing, coercion, derived defaults
    checks.py   the checks across keys (models, geometry, moving walls)
    case.py     the validated Case and the queries on its data
"""

from ..errors import CaseError
from .case import Case, _toml_value, box_of, dumps_toml, fluid_top, tank_floor
from .load import (apply_override, load_case, load_raw, parse_value, run_intervals, sound_speed_and_bulk_viscosity,
                   validate)
from .schema import (CHOICE_STATUS, DEFAULT_SCHEME, REQUIRED, REQUIRED_TABLES, SCHEMA, SCHEMES, SOUND, STATUS,
                     TABLE_SCHEMA, Key, describe_schema, status_of)

__all__ = ["CaseError", "Case", "box_of", "dumps_toml", "fluid_top", "tank_floor", "apply_override", "load_case",
           "load_raw", "parse_value", "run_intervals", "sound_speed_and_bulk_viscosity", "validate", "CHOICE_STATUS",
           "DEFAULT_SCHEME", "REQUIRED", "REQUIRED_TABLES", "SCHEMA", "SCHEMES", "SOUND", "STATUS", "TABLE_SCHEMA",
           "Key", "describe_schema", "status_of", "_toml_value"]
