"""`muzero diagnose RUN_DIR`: the model probes of a run, as a readable report or one JSON object.

Reports (all that apply by default, or those named with `--report`):

- `value-bias`: the stored search value and f's value against the realised returns, over the
  terminated records of the run's last `--segments` replay segment files;
- `q-spread`: how far apart the model's one-step Q of the actions lie on `--positions`
  positions drawn from the same records;
- `fatal-actions`: single-agent MinAtar games only: `--episodes` episodes played with the
  checkpoint, and whether its one-step Q ranks the moves that end the episode below the others.

The model is the run's latest checkpoint unless `--checkpoint` names another, with its averaged
weights where the run kept them (`--live-weights`: the ones self-play used). A report that does
not apply (a board game has no fatal-action report; a run without finished segment files has no
records) is skipped with a note; a run directory without a checkpoint is an error.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from muzero.replay.records import GameRecord

REPORTS = ("value-bias", "q-spread", "fatal-actions")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The `muzero diagnose` arguments."""
    parser.add_argument("run_dir", help="a run directory (its checkpoints/ and replay/)")
    parser.add_argument(
        "--checkpoint", default=None, help="a checkpoint file (default: the run's latest)"
    )
    parser.add_argument(
        "--report",
        action="append",
        choices=REPORTS,
        default=None,
        help="only this report (repeatable; default: every report that applies)",
    )
    parser.add_argument(
        "--segments",
        type=int,
        default=3,
        help="read the last N finished replay segment files (default 3)",
    )
    parser.add_argument(
        "--positions", type=int, default=2000, help="q-spread: positions drawn (default 2000)"
    )
    parser.add_argument(
        "--episodes", type=int, default=3, help="fatal-actions: episodes played (default 3)"
    )
    parser.add_argument(
        "--act",
        choices=("raw", "q", "search"),
        default="raw",
        help="fatal-actions: act greedily on f's policy (raw), on the one-step Q, or by search",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--live-weights",
        action="store_true",
        help="probe the live weights, not the averaged ones (training.ema_decay)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


class DiagnoseError(ValueError):
    """A run or an option the command cannot use as given."""


def last_segments(run_dir: Path, segments: int) -> list[Path]:
    """The run's last `segments` finished replay segment files, oldest first (by write time)."""
    paths = sorted((run_dir / "replay").glob("*.mcap"), key=lambda p: (p.stat().st_mtime, p.name))
    return paths[-segments:] if segments > 0 else []


def read_records(paths: list[Path]) -> tuple[list[GameRecord], list[str]]:
    """(the game records, the problems met) of segment files `paths`."""
    from muzero.replay.store import read_games

    records, problems = [], []
    for path in paths:
        result = read_games(path)
        records += result.games
        problems += result.problems
    return records, problems


def _clean(value: Any) -> Any:
    """`value` with NaN floats as None (JSON has no NaN), through dicts and lists."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return value


def diagnose_run(args: argparse.Namespace) -> dict[str, Any]:
    """Load the checkpoint and records and run the asked reports; the result as a dict with
    `reports` (name -> figures) and `skipped` (name -> why)."""
    # Imported here, not at the top: building the parser must not pay for importing torch.
    import numpy as np

    from muzero.checkpoint import CheckpointError, latest_checkpoint
    from muzero.diagnostics.fatal_actions import can_step_copies, fatal_actions
    from muzero.diagnostics.one_step import one_step_q
    from muzero.diagnostics.q_spread import per_action, q_spread, sample_positions
    from muzero.diagnostics.value_bias import value_bias
    from muzero.evaluation.agent import load_agent
    from muzero.runtime import configure_torch

    run_dir = Path(args.run_dir)
    if not run_dir.is_dir():
        raise DiagnoseError(f"{run_dir}: no such run directory")
    checkpoint = args.checkpoint
    if checkpoint is None:
        checkpoint = latest_checkpoint(run_dir / "checkpoints")
        if checkpoint is None:
            raise DiagnoseError(
                f"{run_dir}: no checkpoint in {run_dir / 'checkpoints'} "
                "(name one with --checkpoint)"
            )
    for name in ("segments", "positions", "episodes"):
        if getattr(args, name) < 1:
            raise DiagnoseError(f"--{name} must be at least 1, got {getattr(args, name)}")
    configure_torch()
    try:
        agent = load_agent(checkpoint, seed=args.seed, averaged=not args.live_weights)
    except CheckpointError as e:
        raise DiagnoseError(str(e)) from None
    wanted = args.report or list(REPORTS)
    paths = last_segments(run_dir, args.segments)
    records, problems = read_records(paths)
    other = next((r for r in records if r.game and r.game != agent.game), None)
    if other is not None:
        raise DiagnoseError(
            f"{run_dir}: its replay holds {other.game} games, but {Path(agent.path).name} is a "
            f"{agent.game} checkpoint"
        )
    out: dict[str, Any] = {
        "run_dir": str(run_dir),
        "checkpoint": agent.path,
        "step": agent.step,
        "game": agent.game,
        "averaged": agent.averaged,
        "segments": len(paths),
        "records": len(records),
        "reports": {},
        "skipped": {},
        "warnings": problems,
    }
    reports, skipped = out["reports"], out["skipped"]
    no_records = f"no game records in the last {args.segments} finished segment files of replay/"
    if "value-bias" in wanted:
        try:
            if not records:
                raise ValueError(no_records)
            reports["value-bias"] = value_bias(
                records, agent.config.game.discount, agent.two_player
            )
        except ValueError as e:
            skipped["value-bias"] = str(e)
    if "q-spread" in wanted:
        try:
            if not records:
                raise ValueError(no_records)
            rng = np.random.default_rng(args.seed)
            stack = agent.config.game.stack_frames
            observation, target, legal = sample_positions(records, args.positions, rng, stack)
            discount = agent.config.game.discount
            logits, q = one_step_q(agent.network, observation, discount, agent.two_player)
            reports["q-spread"] = {
                **q_spread(q, logits, target, legal),
                **per_action(q, target, legal),
            }
        except ValueError as e:
            skipped["q-spread"] = str(e)
    if "fatal-actions" in wanted:
        if not can_step_copies(agent.game):
            skipped["fatal-actions"] = f"{agent.game}: only MinAtar games can be stepped in copies"
        else:
            reports["fatal-actions"] = fatal_actions(agent, args.episodes, args.act, args.seed)
    return _clean(out)


def format_report(result: dict[str, Any]) -> str:
    """The readable report of `diagnose_run`'s result."""
    from muzero.diagnostics.fatal_actions import format_fatal_actions
    from muzero.diagnostics.q_spread import format_q_spread
    from muzero.diagnostics.value_bias import format_value_bias

    weights = ", averaged weights" if result["averaged"] else ""
    lines = [
        f"{result['run_dir']}: {result['game']}, {Path(result['checkpoint']).name} "
        f"(step {result['step']}{weights})",
        f"  game records {result['records']} from the last {result['segments']} segment files",
    ]
    lines += [f"warning: {problem}" for problem in result["warnings"]]
    formats = {
        "value-bias": format_value_bias,
        "q-spread": format_q_spread,
        "fatal-actions": format_fatal_actions,
    }
    for name in REPORTS:
        if name in result["reports"]:
            lines += formats[name](result["reports"][name])
        elif name in result["skipped"]:
            lines.append(f"{name}: skipped ({result['skipped'][name]})")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run `muzero diagnose`: print the report (or one JSON object with --json); 0 when a report
    ran, 2 with a one-line error otherwise."""
    try:
        result = diagnose_run(args)
    except DiagnoseError as e:
        print(f"muzero: error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(result) if args.json else format_report(result))
    if not result["reports"]:
        reasons = "; ".join(f"{k}: {v}" for k, v in result["skipped"].items())
        print(f"muzero: error: no report could run ({reasons})", file=sys.stderr)
        return 2
    return 0
