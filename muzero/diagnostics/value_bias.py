"""How well do the stored values predict what followed? The search's value and f's against z.

Every step of a record stores two values of its position, both from the side to move:

- `search`: the search's root mean (`GameRecord.root_values`);
- `network`: f's value of the root before the search (`GameRecord.network_values`).

Both are compared with the realised return z_t, the discounted sum of the rewards to the end of
the episode from the side to move (Monte Carlo, no bootstrap): their means, the bias
(mean of value - z), the RMSE and the correlation with z. Only terminated records are used, as a
record cut from an unfinished episode does not hold the rewards its returns depend on.
"""

from __future__ import annotations

import math

import numpy as np

from muzero.replay.records import GameRecord
from muzero.replay.targets import n_step_values, ply_discount


def value_bias(
    records: list[GameRecord], discount: float, two_player: bool = False
) -> dict[str, float | int]:
    """Mean, bias, RMSE and correlation (NaN for a constant) of both stored values against the
    realised returns of the terminated records that hold network values."""
    used = [r for r in records if r.terminated and r.network_values is not None and r.length]
    if not used:
        raise ValueError("no terminated records with network values")
    d = ply_discount(discount, two_player)
    returns = np.concatenate(
        [n_step_values(r.rewards, r.root_values, 0, d, terminated=True) for r in used]
    ).astype(np.float64)
    out: dict[str, float | int] = {"records": len(used), "steps": int(returns.size)}
    out["return_mean"] = float(returns.mean())
    for name, field in (("search", "root_values"), ("network", "network_values")):
        values = np.concatenate([getattr(r, field) for r in used]).astype(np.float64)
        error = values - returns
        out[f"{name}_mean"] = float(values.mean())
        out[f"{name}_bias"] = float(error.mean())
        out[f"{name}_rmse"] = float(np.sqrt(np.mean(error**2)))
        constant = values.std() == 0 or returns.std() == 0
        out[f"{name}_corr"] = (
            float("nan") if constant else float(np.corrcoef(values, returns)[0, 1])
        )
    return out


def format_value_bias(stats: dict[str, float | int | None]) -> list[str]:
    """The report's lines of text (a correlation that does not exist is NaN or None: "-")."""

    def corr(x: float | None) -> str:
        return "-" if x is None or math.isnan(x) else f"{x:.3f}"

    lines = [
        f"value bias: terminated records {stats['records']}, steps {stats['steps']}, "
        f"mean return {stats['return_mean']:.3f}"
    ]
    for name in ("search", "network"):
        lines.append(
            f"  {name:8s} mean {stats[f'{name}_mean']:.3f}  bias {stats[f'{name}_bias']:+.3f}  "
            f"rmse {stats[f'{name}_rmse']:.3f}  corr {corr(stats[f'{name}_corr'])}"
        )
    return lines
