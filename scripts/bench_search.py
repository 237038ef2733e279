"""Benchmark the batched search: simulations per second with a trivial deterministic model.

    .venv/bin/python scripts/bench_search.py [--vs-mctx] [--repeats 9] [--cpu N]

The model is a fixed random linear map on a 16-dim embedding (numpy), so the numbers measure the
search and its per-simulation overhead, not a network. Each configuration runs warm-up searches
(numba compilation, caches) and then `--repeats` timed ones; the table shows medians and the last
line of output is one JSON object, e.g. {"puct_b256_a9_sims_per_s": ...}. sims/s = B * S / seconds
of one search, root inference included. The "depth" column is the mean depth of the created nodes.

Everything runs on one core: our search is single-threaded, BLAS is limited to one thread, and with
`--vs-mctx` (jax and mctx installed) all our runs finish before jax starts, pinned to the core the
process is on. mctx gets the same model written in jax and the whole policy under `jax.jit`.
"""

from __future__ import annotations

import os

# One core: no BLAS or XLA thread pools beside the search (set before numpy or jax load).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from muzero.benchmarking import print_result  # noqa: E402
from muzero.config import SearchConfig  # noqa: E402
from muzero.search import RecurrentInference, RootInference, search  # noqa: E402

EMBEDDING = 16


class TrivialModel:
    """h' = tanh(h W + E[a]); (reward, value, logits) = (0.1 tanh, tanh, id) of h' W_out."""

    def __init__(self, batch: int, num_actions: int, num_simulations: int, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        scale = 1.0 / np.sqrt(EMBEDDING)
        self.w = (rng.standard_normal((EMBEDDING, EMBEDDING)) * scale).astype(np.float32)
        self.w_action = rng.standard_normal((num_actions, EMBEDDING)).astype(np.float32)
        self.w_out = (rng.standard_normal((EMBEDDING, num_actions + 2)) * scale).astype(np.float32)
        self.observation = rng.standard_normal((batch, EMBEDDING)).astype(np.float32)
        self.hidden = np.zeros((batch, num_simulations + 1, EMBEDDING), np.float32)
        self.rows = np.arange(batch)

    def _heads(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = h @ self.w_out
        return 0.1 * np.tanh(out[:, 0]), np.tanh(out[:, 1]), out[:, 2:]

    def root(self) -> RootInference:
        """Initial inference: the observation is the root's hidden state."""
        self.hidden[:, 0] = self.observation
        _, value, logits = self._heads(self.observation)
        return RootInference(value=value, prior_logits=logits)

    def __call__(self, parent: np.ndarray, action: np.ndarray, new_node: int) -> RecurrentInference:
        """Recurrent inference for one new node per root."""
        h = np.tanh(self.hidden[self.rows, parent] @ self.w + self.w_action[action])
        self.hidden[:, new_node] = h
        reward, value, logits = self._heads(h)
        return RecurrentInference(reward=reward, value=value, prior_logits=logits)


def time_runs(run: Callable[[], object], repeats: int, warmup: int = 2) -> float:
    """Median wall seconds of `run` over `repeats` calls after `warmup` untimed ones."""
    for _ in range(warmup):
        run()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def bench_ours(
    algorithm: str, batch: int, num_actions: int, num_simulations: int, repeats: int
) -> float:
    """Median seconds of one search (root inference included)."""
    model = TrivialModel(batch, num_actions, num_simulations)
    config = SearchConfig(algorithm=algorithm, num_simulations=num_simulations)
    legal = np.ones((batch, num_actions), bool)
    rng = np.random.default_rng(0)

    def run() -> object:
        return search(model.root(), model, legal, config, discount=0.997, two_player=False, rng=rng)

    return time_runs(run, repeats)


def tree_depth(algorithm: str, batch: int, num_actions: int, num_simulations: int) -> float:
    """Mean depth of the nodes a search creates (context for the timings; not timed)."""
    model = TrivialModel(batch, num_actions, num_simulations)
    depth = np.zeros((batch, num_simulations + 1), np.int64)

    def recurrent_fn(parent: np.ndarray, action: np.ndarray, new_node: int) -> RecurrentInference:
        depth[:, new_node] = depth[model.rows, parent] + 1
        return model(parent, action, new_node)

    config = SearchConfig(algorithm=algorithm, num_simulations=num_simulations)
    search(
        model.root(), recurrent_fn, np.ones((batch, num_actions), bool), config, discount=0.997,
        two_player=False, rng=np.random.default_rng(0),
    )  # fmt: skip
    return float(depth[:, 1:].mean())


def bench_mctx(
    algorithm: str, batch: int, num_actions: int, num_simulations: int, repeats: int
) -> float:
    """Median seconds of one jitted mctx policy call with the same model in jax."""
    import jax
    import jax.numpy as jnp
    import mctx

    model = TrivialModel(batch, num_actions, num_simulations)
    params = {k: jnp.asarray(v) for k, v in
              (("w", model.w), ("w_action", model.w_action), ("w_out", model.w_out))}  # fmt: skip
    observation = jnp.asarray(model.observation)

    def heads(p: dict, h: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        out = h @ p["w_out"]
        return 0.1 * jnp.tanh(out[:, 0]), jnp.tanh(out[:, 1]), out[:, 2:]

    def recurrent_fn(p: dict, key: jax.Array, action: jax.Array, h: jax.Array):
        del key
        h = jnp.tanh(h @ p["w"] + p["w_action"][action])
        reward, value, logits = heads(p, h)
        discount = jnp.full_like(reward, 0.997)
        out = mctx.RecurrentFnOutput(
            reward=reward, discount=discount, prior_logits=logits, value=value
        )
        return out, h

    def policy(p: dict, key: jax.Array, obs: jax.Array):
        _, value, logits = heads(p, obs)
        root = mctx.RootFnOutput(prior_logits=logits, value=value, embedding=obs)
        if algorithm == "puct":
            return mctx.muzero_policy(p, key, root, recurrent_fn, num_simulations)
        return mctx.gumbel_muzero_policy(p, key, root, recurrent_fn, num_simulations)

    jitted = jax.jit(policy)
    key = jax.random.PRNGKey(0)

    def run() -> object:
        return jax.block_until_ready(jitted(params, key, observation).action)

    return time_runs(run, repeats)


def current_cpu() -> int:
    """The CPU this process last ran on (field 39 of /proc/self/stat), or the first allowed one."""
    try:
        with open("/proc/self/stat") as f:
            return int(f.read().rsplit(")", 1)[1].split()[36])
    except (OSError, IndexError, ValueError):
        return min(os.sched_getaffinity(0))


def main(argv: list[str] | None = None) -> None:
    """Run every (algorithm, B, A) configuration and print the table and the JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--simulations", type=int, default=50)
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 16, 256])
    parser.add_argument("--num-actions", type=int, nargs="+", default=[9, 18])
    parser.add_argument("--algorithms", nargs="+", default=["puct", "gumbel"])
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--vs-mctx", action="store_true", help="also time mctx (needs jax, mctx)")
    parser.add_argument(
        "--cpu", type=int, default=None, help="pin every run to this CPU (default: see below)"
    )
    args = parser.parse_args(argv)
    if args.cpu is not None:
        os.sched_setaffinity(0, {args.cpu})

    have_mctx = False
    if args.vs_mctx:
        # Look without importing: jax's thread pools would otherwise share the core with our runs.
        missing = [m for m in ("jax", "mctx") if importlib.util.find_spec(m) is None]
        have_mctx = not missing
        if missing:
            print(f"--vs-mctx skipped: {', '.join(missing)} not installed (pip install jax mctx)")

    n = args.simulations
    configs = [
        (algorithm, batch, num_actions)
        for algorithm in args.algorithms
        for num_actions in args.num_actions
        for batch in args.batch_sizes
    ]
    ours: dict[tuple[str, int, int], float] = {}
    theirs: dict[tuple[str, int, int], float] = {}
    depths: dict[tuple[str, int, int], float] = {}
    for config in configs:  # all of ours first, then all of mctx's: no jax threads meanwhile
        ours[config] = bench_ours(*config, n, args.repeats)
        depths[config] = tree_depth(*config, n)
    if have_mctx:
        if args.cpu is None:
            # Ours is single-threaded already; jax is not, so pin it to one core, the one we are on.
            os.sched_setaffinity(0, {current_cpu()})
        for config in configs:
            theirs[config] = bench_mctx(*config, n, args.repeats)

    results: dict[str, float] = {}
    header = f"{'algorithm':<9} {'B':>4} {'A':>3} {'depth':>6} {'ms/search':>10} {'sims/s':>12}"
    if have_mctx:
        header += f" {'mctx ms':>9} {'mctx sims/s':>12} {'ours/mctx':>9}"
    print(f"{n} simulations per search; medians of {args.repeats} timed runs after 2 warm-ups")
    print(header)
    print("-" * len(header))
    for config in configs:
        algorithm, batch, num_actions = config
        seconds = ours[config]
        rate = batch * n / seconds
        key = f"{algorithm}_b{batch}_a{num_actions}_sims_per_s"
        results[key] = round(rate)
        line = f"{algorithm:<9} {batch:>4} {num_actions:>3} {depths[config]:>6.2f} "
        line += f"{seconds * 1e3:>10.3f} {rate:>12,.0f}"
        if have_mctx:
            their_rate = batch * n / theirs[config]
            ratio = rate / their_rate
            results[f"mctx_{key}"] = round(their_rate)
            results[f"ratio_{algorithm}_b{batch}_a{num_actions}_vs_mctx"] = round(ratio, 2)
            line += f" {theirs[config] * 1e3:>9.3f} {their_rate:>12,.0f} {ratio:>9.2f}"
        print(line)
    for algorithm in args.algorithms:
        ratio = results.get(f"ratio_{algorithm}_b256_a9_vs_mctx")
        if ratio is not None:
            results[f"ratio_{algorithm}_vs_mctx"] = ratio
    print_result(results)


if __name__ == "__main__":
    main()
