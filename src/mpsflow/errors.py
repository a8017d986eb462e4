"""The error a user's input raises: a case file, an override or an option that is not valid."""


class CaseError(ValueError):
    """A case file (or an override, or an option) is invalid. The message names file, key and reason."""
