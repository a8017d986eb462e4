"""mpsflow: a fast, validated MPS (Moving Particle Semi-implicit) solver for free-surface flow."""

__version__ = "0.1.0"
