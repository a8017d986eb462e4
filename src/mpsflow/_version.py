"""The package's version (one place: pyproject.toml's is checked against it in the tests)."""

__version__ = "0.1.0"
