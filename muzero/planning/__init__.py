"""Planning with a model by sampling: random shooting, CEM, MPPI and CMA-ES, under MPC.

Every planner is `plan_x(model, states [B, ...], settings, rng, warm_start=None,
legal_mask=None) -> Plan` over a `Model` (a batched `step` and an optional `value`);
docs/planning.md gives each one's formula and when to pick it. `PLANNERS` names them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from muzero.planning.cem import CEMSettings, plan_cem
from muzero.planning.cmaes import CMAESSettings, plan_cmaes
from muzero.planning.models import GymnasiumModel, LearnedModel, SimulatorModel
from muzero.planning.mpc import MPC, Episodes, run_episodes
from muzero.planning.mppi import MPPISettings, plan_mppi
from muzero.planning.protocol import (
    BoxSpace,
    DiscreteSpace,
    Model,
    Plan,
    PlanningError,
    sequence_returns,
)
from muzero.planning.shooting import ShootingSettings, plan_random_shooting


@dataclass(frozen=True)
class Planner:
    """A planner's name, plan function and settings dataclass, and if it serves discrete actions."""

    name: str
    plan: Callable[..., Plan]
    settings: type
    discrete: bool


PLANNERS: dict[str, Planner] = {
    p.name: p
    for p in (
        Planner("random_shooting", plan_random_shooting, ShootingSettings, discrete=True),
        Planner("cem", plan_cem, CEMSettings, discrete=True),
        Planner("mppi", plan_mppi, MPPISettings, discrete=False),
        Planner("cmaes", plan_cmaes, CMAESSettings, discrete=False),
    )
}


def get_planner(name: str) -> Planner:
    """The planner called `name`; an unknown name raises PlanningError listing the known ones."""
    try:
        return PLANNERS[name]
    except KeyError:
        raise PlanningError(f"unknown planner {name!r}; known: {', '.join(PLANNERS)}") from None


__all__ = [
    "MPC",
    "PLANNERS",
    "BoxSpace",
    "CEMSettings",
    "CMAESSettings",
    "DiscreteSpace",
    "Episodes",
    "GymnasiumModel",
    "LearnedModel",
    "MPPISettings",
    "Model",
    "Plan",
    "Planner",
    "PlanningError",
    "ShootingSettings",
    "SimulatorModel",
    "get_planner",
    "plan_cem",
    "plan_cmaes",
    "plan_mppi",
    "plan_random_shooting",
    "run_episodes",
    "sequence_returns",
]
