"""One module per check of ``mpsflow validate``; the registry is ``validation.suite.CHECKS``."""
