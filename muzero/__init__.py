"""MuZero: planning with a learned model (Schrittwieser et al., 2020), fast on one machine."""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"
__all__ = ["Agent", "load_agent"]


def __getattr__(name: str) -> Any:
    # Lazy, so that `import muzero` (and the CLI's start) does not pay for importing torch.
    if name in __all__:
        from muzero.evaluation import agent

        return getattr(agent, name)
    raise AttributeError(f"module 'muzero' has no attribute {name!r}")
