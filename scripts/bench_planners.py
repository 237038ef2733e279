"""The sampling planners under MPC on Pendulum-v1 with the true model: return against budget.

    .venv/bin/python scripts/bench_planners.py [--episodes 10] [--horizon 20]
        [--budgets 100,200,400,800,1600,3200,6400,12800] [--planners cem,mppi,...]

For random shooting, CEM, MPPI and CMA-ES, each budget (model steps per decision) becomes one
setting of the planner at horizon H (below). `--episodes` Pendulum-v1 episodes (seeds 0, 1, ...,
200 steps each) run in lockstep under MPC, planning over the closed-form model
(`muzero/planning/pendulum.py`, checked against gymnasium's step in tests/planning/test_models.py)
and acting in the gymnasium environments. Each row: the evaluations per decision the planner
spent (CMA-ES may stop early), the mean return, and the wall time. `evaluations_to_-200` is the
smallest budget whose mean return reaches -200; null where none does.

Budget -> settings: random shooting N = budget / H; CEM 3 iterations of N = budget / (3 H) with
K = max(2, N / 8) elites; MPPI 1 iteration of N = budget / H (lambda 1, sigma 0.5 of the
half-width); CMA-ES a population of 10 for budget / (10 H) generations. A budget below a planner's
smallest setting is skipped.

Then throughput on one core, each beside a plain matmul measured in the same run:
- the closed-form model's batched state steps per second at M states per call, and the
  arithmetic rate that makes (PENDULUM_FLOPS per step), beside numpy's [M, 64] @ [64, 64] rate;
- a learned model (an untrained MuZero MLP network, the default width, through
  `muzero.planning.LearnedModel`): its state steps per second beside the same matmuls that its
  g and reward head do (one [M, n_in] @ [n_in, n_out] per linear layer) timed bare in torch; the
  goal is at least half the bare rate.

The last line of output is one JSON object.
"""

from __future__ import annotations

import os

# One core: no BLAS or OpenMP thread pools beside the planners (set before numpy loads).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from muzero.benchmarking import print_result  # noqa: E402
from muzero.config import NetworkConfig  # noqa: E402
from muzero.networks import MuZeroNetwork  # noqa: E402
from muzero.planning import (  # noqa: E402
    MPC,
    CEMSettings,
    CMAESSettings,
    LearnedModel,
    MPPISettings,
    ShootingSettings,
    run_episodes,
)
from muzero.planning.pendulum import pendulum_model, pendulum_states  # noqa: E402
from muzero.runtime import configure_torch  # noqa: E402

TARGET = -200.0
# Elementwise operations of one closed-form step (`pendulum_step`): the clip of u (2), the cost
# (11, the angle's normalisation included), the acceleration (4, sin counted as one), the
# speed's update and clip (4) and the angle's update (2).
PENDULUM_FLOPS = 23


def settings_for(planner: str, budget: int, horizon: int):
    """The planner's settings that spend at most `budget` model steps per decision, or None."""
    if planner == "random_shooting":
        n = budget // horizon
        return ShootingSettings(horizon=horizon, num_samples=n) if n >= 1 else None
    if planner == "cem":
        n = budget // (3 * horizon)
        if n < 4:
            return None
        return CEMSettings(horizon=horizon, num_samples=n, num_elites=max(2, n // 8), iterations=3)
    if planner == "mppi":
        n = budget // horizon
        return MPPISettings(horizon=horizon, num_samples=n) if n >= 2 else None
    generations = budget // (10 * horizon)
    if generations < 1:
        return None
    return CMAESSettings(horizon=horizon, num_samples=10, iterations=generations)


def planner_curve(planner: str, budgets: list[int], horizon: int, episodes: int) -> dict:
    """Mean return of `episodes` MPC episodes at each budget, and the first budget at -200."""
    model = pendulum_model()
    envs = [gymnasium.make("Pendulum-v1") for _ in range(episodes)]
    rows = []
    for budget in budgets:
        settings = settings_for(planner, budget, horizon)
        if settings is None:
            continue
        controller = MPC(model, planner, settings, np.random.default_rng(0))
        start = time.perf_counter()
        result = run_episodes(controller, envs, pendulum_states, seeds=range(episodes))
        seconds = time.perf_counter() - start
        decisions = int(result.lengths.max())
        row = {
            "budget": budget,
            "evaluations_per_decision": round(result.evaluations / (decisions * episodes), 1),
            "mean_return": round(float(result.returns.mean()), 1),
            "seconds": round(seconds, 2),
        }
        rows.append(row)
        print(
            f"{planner:>16} {budget:>6} {row['evaluations_per_decision']:>9} "
            f"{row['mean_return']:>8} {row['seconds']:>7}",
            file=sys.stderr,
        )
    reached = [r["budget"] for r in rows if r["mean_return"] >= TARGET]
    return {"curve": rows, "evaluations_to_-200": reached[0] if reached else None}


def best_rate(fn, repeats: int = 7) -> float:
    """The fastest of `repeats` timed calls of fn (after one warm-up), in calls per second."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1.0 / min(times)


def true_model_throughput(m: int) -> dict:
    """The closed-form model's state steps/s at M states per call beside numpy's matmul rate."""
    model = pendulum_model()
    rng = np.random.default_rng(0)
    states = np.column_stack([rng.uniform(-np.pi, np.pi, m), rng.uniform(-8, 8, m)])
    actions = rng.uniform(-2, 2, (m, 1))
    steps = m * best_rate(lambda: model.step(states, actions))
    a, w = rng.standard_normal((m, 64)), rng.standard_normal((64, 64))
    matmul_flops = 2 * m * 64 * 64 * best_rate(lambda: a @ w)
    return {
        "states_per_call": m,
        "steps_per_s": round(steps),
        "gflops": round(steps * PENDULUM_FLOPS / 1e9, 3),
        "matmul_gflops": round(matmul_flops / 1e9, 2),
        "fraction_of_matmul": round(steps * PENDULUM_FLOPS / matmul_flops, 4),
    }


def learned_model_throughput(m: int, num_actions: int = 5) -> dict:
    """An untrained MLP network's state steps/s through LearnedModel beside g's bare matmuls."""
    torch.manual_seed(0)
    network = MuZeroNetwork((3,), num_actions, NetworkConfig(backbone="mlp"))
    model = LearnedModel(network)
    hidden = model.encode(np.random.default_rng(0).standard_normal((m, 3)))
    actions = np.random.default_rng(1).integers(0, num_actions, m)
    steps = m * best_rate(lambda: model.step(hidden, actions))
    layers = [
        layer
        for net in (network.dyn_net, network.reward_net)
        for layer in net.modules()
        if isinstance(layer, torch.nn.Linear)
    ]
    inputs = [torch.randn(m, layer.in_features) for layer in layers]
    weights = [layer.weight.detach().t().contiguous() for layer in layers]

    def bare() -> None:
        with torch.inference_mode():
            for x, w in zip(inputs, weights, strict=True):
                torch.mm(x, w)

    bare_steps = m * best_rate(bare)
    return {
        "states_per_call": m,
        "hidden_size": network.config.hidden_size,
        "steps_per_s": round(steps),
        "bare_matmul_steps_per_s": round(bare_steps),
        "fraction_of_matmul": round(steps / bare_steps, 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--horizon", type=int, default=20)
    parser.add_argument("--budgets", default="100,200,400,800,1600,3200,6400,12800")
    parser.add_argument("--planners", default="random_shooting,cem,mppi,cmaes")
    parser.add_argument("--states", type=int, default=10_000, help="M for the throughput")
    args = parser.parse_args()
    configure_torch(1)
    budgets = [int(b) for b in args.budgets.split(",")]
    print(
        f"{'planner':>16} {'budget':>6} {'evals':>9} {'return':>8} {'seconds':>7}", file=sys.stderr
    )
    planners = {
        name: planner_curve(name, budgets, args.horizon, args.episodes)
        for name in args.planners.split(",")
    }
    print_result(
        {
            "benchmark": "planners_pendulum_true_model",
            "episodes": args.episodes,
            "horizon": args.horizon,
            "target": TARGET,
            "planners": planners,
            "true_model_throughput": true_model_throughput(args.states),
            "learned_model_throughput": learned_model_throughput(args.states),
        }
    )


if __name__ == "__main__":
    main()
