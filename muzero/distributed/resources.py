"""What each role of a Ray run asks of the cluster, and how many self-play actors fit in it.

Ray counts logical resources: a role's `num_cpus` and `num_gpus` reserve a share of a node, and
a role given GPUs sees only those (Ray sets CUDA_VISIBLE_DEVICES), which a device setting of
"auto" then picks. Nothing here imports Ray.
"""

from __future__ import annotations

import math
from typing import Literal

from muzero.config import ConfigError, RunConfig

Role = Literal["learner", "selfplay", "evaluation"]


def role_resources(config: RunConfig, role: Role) -> dict[str, float]:
    """`num_cpus` and `num_gpus` of one role, checked as Ray takes them (GPUs above 1: whole)."""
    cpus = getattr(config.ray, f"{role}_num_cpus")
    gpus = getattr(config.ray, f"{role}_num_gpus")
    if gpus > 1 and gpus != int(gpus):
        raise ConfigError(
            f"ray.{role}_num_gpus = {gpus}: Ray shares a GPU in fractions below 1 only; "
            "above 1, give a whole number"
        )
    return {"num_cpus": cpus, "num_gpus": gpus}


def num_selfplay_actors(config: RunConfig, cluster: dict[str, float]) -> int:
    """`selfplay.num_actors`, or with 0 as many actors as fit beside the learner and evaluation.

    `cluster` is the cluster's total resources as `ray.cluster_resources()` gives them
    ({"CPU": 16.0, "GPU": 1.0, ...}); at least one actor runs.
    """
    if config.selfplay.num_actors > 0:
        return config.selfplay.num_actors
    roles = ["learner"] + (["evaluation"] if config.evaluation.games > 0 else [])
    fits = []
    for key, resource in (("num_cpus", "CPU"), ("num_gpus", "GPU")):
        each = role_resources(config, "selfplay")[key]
        if each > 0:
            free = cluster.get(resource, 0.0) - sum(role_resources(config, r)[key] for r in roles)
            fits.append(math.floor(free / each + 1e-9))
    if not fits:  # actors that ask for nothing: one per CPU beside the learner, as locally
        fits.append(int(cluster.get("CPU", 2.0)) - 1)
    return max(1, min(fits))
