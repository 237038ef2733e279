"""How well do the stored bootstrap values predict what followed? Search value against f's value.

Reads the finished (terminated) records of a run's replay store, the last `--segments` segment
files, and compares the two values every step stores (`replay.value_bootstrap`) with the
realised discounted return to the end of the episode, from the side to move:

- `search`: the search's root mean (`GameRecord.root_values`);
- `network`: f's value of the root before the search (`GameRecord.network_values`; records
  written before it existed are skipped).

For each: the mean, the bias (mean of value - return), the RMSE and the correlation with the
return. Only terminated records are used, because a record cut from an unfinished episode does
not hold the steps its returns depend on.

Usage: python scripts/value_bias.py RUN_DIR [--segments 3] [--discount 0.99]
The last line of output is one JSON object.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from benchlib import print_result, read_last_segments

from muzero.replay.records import GameRecord
from muzero.replay.viewer import realised_returns


def value_bias(records: list[GameRecord], discount: float) -> dict[str, float | int]:
    """Mean, bias, RMSE and correlation of both stored values against the realised returns."""
    used = [r for r in records if r.terminated and r.network_values is not None and r.length]
    if not used:
        raise ValueError("no terminated records with network values")
    returns = np.concatenate([realised_returns(r, discount) for r in used]).astype(np.float64)
    out: dict[str, float | int] = {"records": len(used), "steps": int(returns.size)}
    out["return_mean"] = float(returns.mean())
    for name, field in (("search", "root_values"), ("network", "network_values")):
        values = np.concatenate([getattr(r, field) for r in used]).astype(np.float64)
        error = values - returns
        out[f"{name}_mean"] = float(values.mean())
        out[f"{name}_bias"] = float(error.mean())
        out[f"{name}_rmse"] = float(np.sqrt(np.mean(error**2)))
        constant = values.std() == 0 or returns.std() == 0
        corr = float("nan") if constant else float(np.corrcoef(values, returns)[0, 1])
        out[f"{name}_corr"] = corr
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--segments", type=int, default=3, help="the last N segment files")
    parser.add_argument("--discount", type=float, default=0.99)
    args = parser.parse_args()
    records, num_files = read_last_segments(args.run_dir, args.segments)
    stats = value_bias(records, args.discount)
    for name in ("search", "network"):
        print(
            f"{name:8s} mean {stats[f'{name}_mean']:.3f}  bias {stats[f'{name}_bias']:+.3f}  "
            f"rmse {stats[f'{name}_rmse']:.3f}  corr {stats[f'{name}_corr']:.3f}"
        )
    print(f"return   mean {stats['return_mean']:.3f} over {stats['steps']} steps")
    # JSON has no NaN: a correlation that does not exist is null.
    clean = {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in stats.items()}
    print_result({"run_dir": args.run_dir, "segments": num_files, **clean})


if __name__ == "__main__":
    main()
