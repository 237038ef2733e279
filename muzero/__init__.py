"""MuZero: planning with a learned model (Schrittwieser et al., 2020), fast on one machine."""

__version__ = "0.1.0"
