"""Validation: measurements of runs against references (``analysis``), the suite of checks
(``suite``, one module per check in ``checks/``) and its report (``report``). ``mpsflow validate``
is the command (``mpsflow.validate``)."""

from .analysis import *  # noqa: F401,F403  (the measurement helpers, as ``mpsflow.validation.X``)
