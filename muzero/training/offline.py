"""Offline training (MuZero Unplugged, FIDELITY 5.4): the fixed dataset of `muzero train
--offline STORE`, checked, linked into the run directory, and the learner that samples it.

A STORE is a run directory (its replay/), a directory of segments or one segment file. Every
file is read once and checked against the configured game; a damaged, foreign or empty file is
named in one warning and left out. The files kept are linked (symbolic links to the sources) into
the run directory, so that the run names where its data came from and `--resume` reads the same
files: under `replay.offline_fraction = 1` into replay/, which is then the whole store of the
run, and below 1 into offline/, beside the replay/ that self-play fills. `offline.json` lists the
stores and the links.

A mixed run's batches take round-to-random f * B samples from the dataset and the rest from the
fresh buffer (`MixedBuffer`), so each batch holds floor(f * B) or ceil(f * B) dataset samples
and the share over many batches is f.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import games
from muzero.config import ConfigError, RunConfig
from muzero.replay.buffer import Batch, ReplayBuffer
from muzero.replay.records import GameRecord
from muzero.replay.store import SEGMENT_SUFFIX, TMP_SUFFIX, load_directory, read_games
from muzero.training.rundir import RunPaths
from muzero.training.trainer import Trainer, make_buffer

MANIFEST = "offline.json"
LINK_PREFIX = "dataset-"


@dataclass
class Dataset:
    """The fixed dataset of an offline run: its files, and their games while not yet loaded."""

    stores: list[str]  # the STORE arguments as given
    files: list[dict]  # per file kept: {"name": link name, "source": path, "games", "positions"}
    mixed: bool  # self-play beside the dataset (replay.offline_fraction < 1)
    records: list[GameRecord] = field(default_factory=list, repr=False)
    warnings: list[str] = field(default_factory=list)

    @property
    def directory(self) -> str:
        """The run directory's folder that holds the links: replay/ alone, offline/ when mixed."""
        return "offline" if self.mixed else "replay"

    @property
    def num_games(self) -> int:
        """Games in the dataset's files."""
        return sum(f["games"] for f in self.files)

    @property
    def num_positions(self) -> int:
        """Positions (steps) in the dataset's files."""
        return sum(f["positions"] for f in self.files)


def _segment_stem(name: str) -> str:
    for suffix in (TMP_SUFFIX, SEGMENT_SUFFIX):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return name


def store_files(store: str | os.PathLike[str]) -> tuple[list[Path], list[str]]:
    """The segment files of one STORE (a run directory, a folder of segments, a file) and the
    problem that left it empty, if any."""
    path = Path(store)
    if not path.exists():
        return [], [f"{path}: no such file or directory"]
    if not path.is_dir():
        return [path], []
    folder = path / "replay" if (path / "replay").is_dir() else path
    names = sorted(
        n for n in os.listdir(folder) if n.endswith(SEGMENT_SUFFIX) or n.endswith(TMP_SUFFIX)
    )
    if not names:
        return [], [f"{folder}: no replay segments (*.mcap) in this directory"]
    return [folder / n for n in names], []


def _file_problem(
    path: Path, result_games: list[GameRecord], config: RunConfig, probe: games.VectorGame
) -> str:
    """Why the games of one file cannot train the configured game ('' when they can)."""
    wanted = config.game.name
    others = sorted({g.game for g in result_games if g.game and g.game != wanted})
    if others:
        return f"{path}: holds games of {', '.join(others)}, not {wanted}; skipped"
    for game in result_games:
        shape, dtype = tuple(game.observations.shape[1:]), game.observations.dtype
        if shape != tuple(probe.frame_shape) or game.num_actions != probe.num_actions:
            return (
                f"{path}: observations of shape {list(shape)} and {game.num_actions} actions; "
                f"{wanted} has {list(probe.frame_shape)} and {probe.num_actions}; skipped"
            )
        if dtype != np.dtype(probe.frame_dtype):
            return f"{path}: observations of dtype {dtype}, not {probe.frame_dtype}; skipped"
    return ""


def read_dataset(
    stores: Sequence[str | os.PathLike[str]], config: RunConfig, probe: games.VectorGame
) -> Dataset:
    """Read and check every file of `stores` for `config`'s game; ConfigError naming the paths
    and what is wrong with each when no file holds a usable game."""
    mixed = config.replay.offline_fraction < 1
    dataset = Dataset([os.fspath(s) for s in stores], [], mixed)
    problems: list[str] = []
    seen_files: set[str] = set()
    seen_games: set[str] = set()
    for store in stores:
        files, missing = store_files(store)
        problems += missing
        for path in files:
            real = os.path.realpath(path)
            if real in seen_files:
                continue  # given twice, e.g. as a run directory and as one of its files
            seen_files.add(real)
            result = read_games(path)
            if not result.games:
                reason = (
                    result.problems[0] if result.problems else f"{path}: holds no complete game"
                )
                problems.append(f"{reason}; skipped")
                continue
            problem = _file_problem(path, result.games, config, probe)
            if problem:
                problems.append(problem)
                continue
            # A truncated file keeps the games before the cut; the store's line says how many.
            dataset.warnings += result.problems
            fresh = [g for g in result.games if g.game_id not in seen_games]
            if len(fresh) < len(result.games):
                dataset.warnings.append(
                    f"{path}: {len(result.games) - len(fresh)} game(s) already read from another "
                    "file skipped"
                )
            if not fresh:
                continue
            seen_games.update(g.game_id for g in fresh)
            dataset.records += fresh
            name = f"{LINK_PREFIX}{len(dataset.files):04d}-{_segment_stem(path.name)}"
            dataset.files.append(
                {
                    "name": name + SEGMENT_SUFFIX,
                    "source": real,
                    "games": len(fresh),
                    "positions": sum(g.length for g in fresh),
                }
            )
    if not dataset.files:
        raise ConfigError(
            f"no usable offline data in {', '.join(dataset.stores)}: " + " | ".join(problems)
        )
    dataset.warnings = problems + dataset.warnings
    return dataset


def link_dataset(dataset: Dataset, paths: RunPaths) -> None:
    """Link the dataset's files into the run directory and write `offline.json`."""
    folder = paths.root / dataset.directory
    folder.mkdir(parents=True, exist_ok=True)
    for entry in dataset.files:
        try:
            os.symlink(entry["source"], folder / entry["name"])
        except OSError as e:
            raise ConfigError(f"{folder / entry['name']}: cannot link the dataset: {e}") from e
    manifest = {"stores": dataset.stores, "directory": dataset.directory, "files": dataset.files}
    (paths.root / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")


def _follow_rename(link: Path) -> None:
    """Point a link at its source's finished name where a `.mcap.tmp` source has since been
    renamed to `.mcap` by its writer."""
    target = os.readlink(link)
    if os.path.exists(link) or not target.endswith(TMP_SUFFIX):
        return
    finished = target[: -len(TMP_SUFFIX)] + SEGMENT_SUFFIX
    if os.path.exists(finished):
        fresh = link.with_name(link.name + ".new")
        os.symlink(finished, fresh)
        os.replace(fresh, link)


def open_dataset(paths: RunPaths, config: RunConfig) -> Dataset | None:
    """The dataset of an existing offline run, its games not yet read; None for an online run.

    ConfigError where the run's mode would change (replay.offline_fraction of 1 against below 1)
    or none of its links leads to a file any longer."""
    manifest_path = paths.root / MANIFEST
    if not manifest_path.exists():
        return None
    manifest = json.loads(manifest_path.read_text())
    dataset = Dataset(manifest["stores"], manifest["files"], manifest["directory"] == "offline")
    if dataset.mixed != (config.replay.offline_fraction < 1):
        started = "beside self-play" if dataset.mixed else "offline only"
        raise ConfigError(
            f"{paths.root}: this run trains {started}, and replay.offline_fraction = "
            f"{config.replay.offline_fraction:g} would change that; keep it "
            f"{'below 1' if dataset.mixed else 'at 1'}, or start a new run"
        )
    folder = paths.root / dataset.directory
    present = []
    for entry in dataset.files:
        link = folder / entry["name"]
        if link.is_symlink():
            _follow_rename(link)
        if link.exists():
            present.append(entry)
        else:
            dataset.warnings.append(f"{link}: its source {entry['source']} is gone; left out")
    if not present:
        raise ConfigError(f"{paths.root}: no file of its offline dataset is left in {folder}")
    dataset.files = present
    return dataset


def dataset_buffer(config: RunConfig, probe: games.VectorGame) -> ReplayBuffer:
    """An empty buffer for a dataset: the run's replay settings, but holding every record."""
    replay = dataclasses.replace(config.replay, capacity=sys.maxsize, capacity_unit="records")
    return make_buffer(dataclasses.replace(config, replay=replay), probe)


def offline_count(batch_size: int, fraction: float, rng: np.random.Generator) -> int:
    """How many of a batch's samples come from the dataset: f * B rounded down or up at random,
    up with probability its fractional part, so that its mean is exactly f * B."""
    share = batch_size * fraction
    low = math.floor(share)
    return int(low + (rng.random() < share - low))


def concatenate_batches(parts: Sequence[Batch]) -> Batch:
    """One batch of the rows of `parts` in order; `reanalyse_index` rows shift with them."""
    if len(parts) == 1:
        return parts[0]
    values = {}
    for f in dataclasses.fields(Batch):
        arrays = [getattr(p, f.name) for p in parts]
        if any(a is None for a in arrays):
            values[f.name] = None
            continue
        if f.name == "reanalyse_index":
            starts = np.cumsum([0] + [len(p.index) for p in parts[:-1]])
            arrays = [a + s for a, s in zip(arrays, starts, strict=True)]
        values[f.name] = np.concatenate(arrays)
    return Batch(**values)


class MixedBuffer:
    """A fixed dataset beside the fresh self-play buffer. Records added go to the fresh buffer;
    each batch takes `offline_count` samples from the dataset and the rest from the fresh one.

    Sizes and counts (`len`, `positions_added`) are the fresh buffer's, which the training ratio
    and the minimum before training count. Batch indices of fresh samples are offset by the
    dataset's positions, so that `update_priorities` finds each position's buffer.
    """

    def __init__(self, dataset: ReplayBuffer, fresh: ReplayBuffer, fraction: float):
        """Sample `fraction` of every batch from `dataset`, the rest from `fresh`."""
        self.dataset = dataset
        self.fresh = fresh
        self.fraction = fraction

    @property
    def config(self):
        """The fresh buffer's replay config (the run's)."""
        return self.fresh.config

    def __len__(self) -> int:
        return len(self.fresh)

    @property
    def positions_added(self) -> int:
        """Positions self-play has added."""
        return self.fresh.positions_added

    @property
    def num_games(self) -> int:
        """Fresh records held."""
        return self.fresh.num_games

    def add(self, game: GameRecord) -> None:
        """Add a fresh record."""
        self.fresh.add(game)

    def sample(
        self, batch_size: int, num_unroll_steps: int, rng: np.random.Generator, **options
    ) -> Batch:
        """A batch whose first `offline_count` rows come from the dataset, the rest fresh;
        `options` as `ReplayBuffer.sample` takes them, for both parts."""
        count = offline_count(batch_size, self.fraction, rng)
        parts = []
        if count:
            parts.append(self.dataset.sample(count, num_unroll_steps, rng, **options))
        if batch_size - count:
            part = self.fresh.sample(batch_size - count, num_unroll_steps, rng, **options)
            parts.append(dataclasses.replace(part, index=part.index + len(self.dataset)))
        return concatenate_batches(parts)

    def update_priorities(self, index: np.ndarray, priority: np.ndarray) -> None:
        """Refresh the priorities of `index` [B] in whichever buffer holds each position."""
        offset = len(self.dataset)
        old = index < offset
        self.dataset.update_priorities(index[old], priority[old])
        self.fresh.update_priorities(index[~old] - offset, priority[~old])

    def resident_bytes(self) -> int:
        """Bytes of both buffers' arrays."""
        return self.dataset.resident_bytes() + self.fresh.resident_bytes()


class OfflineTrainer(Trainer):
    """The Trainer of an offline run: the dataset is held whole, never evicted; alone it is the
    buffer, in a mixed run it stands beside the fresh buffer in a `MixedBuffer`."""

    def __init__(self, config: RunConfig, paths: RunPaths, resume: bool, dataset: Dataset):
        """Build the learner, load the dataset (and, on resume, the checkpoint and the run's
        own replay/)."""
        super().__init__(config, paths, resume=False)
        self.dataset = dataset
        held = dataset_buffer(config, self.probe)
        if dataset.mixed:
            self.buffer = MixedBuffer(held, self.buffer, config.replay.offline_fraction)
        else:
            self.buffer = held
        if resume:
            # An offline-only run's replay/ holds the dataset's links: this loads the dataset.
            self._restore()
        if dataset.mixed or not resume:
            records = dataset.records
            if resume:
                records, warnings = load_directory(paths.root / dataset.directory)
                dataset.warnings += warnings
            for record in records:
                held.add(record)
            if not dataset.mixed:
                self.games_seen = len(records)
        dataset.records = []  # the buffer holds them now
        self.progress.last_games = self.games_seen  # no games/s for the dataset's arrival
        if len(held) == 0:
            raise ConfigError(f"{paths.root}: its offline dataset holds no game")

    def can_train(self) -> bool:
        """Offline only: until the last step. Mixed: as an online run, on the fresh data."""
        if self.dataset.mixed:
            return super().can_train()
        return self.learner.step < self.config.training.training_steps
