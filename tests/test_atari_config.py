"""configs/atari_paper.toml is the paper's Atari set-up: every key is the paper's value
(FIDELITY), a deviation or choice written down in docs/fidelity.md, or one that nothing in this
set-up reads (left to its default, out of the file)."""

import dataclasses
import re
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from muzero.config import load_config
from muzero.networks import MuZeroNetwork
from muzero.replay.buffer import ReplayBuffer
from muzero.training.selfplay import SelfPlayActor

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).parent.parent
PAPER = ROOT / "configs" / "atari_paper.toml"
FIDELITY_DOC = ROOT / "docs" / "fidelity.md"

# (config key, the paper's value, FIDELITY item)
FIDELITY = [
    ("game.discount", 0.997, "4.2"),
    ("game.max_moves", 27_000, "1.9"),
    ("game.stack_frames", 32, "1.5"),
    ("game.frame_skip", 4, "3.10"),
    ("game.frame_size", 96, "1.5"),
    ("game.grayscale", False, "1.5"),
    ("game.eval_noop_max", 30, "9.9"),
    ("network.backbone", "atari", "1.6"),
    ("network.downsample_channels", 128, "1.6"),
    ("network.downsample_blocks", (2, 3, 3), "1.6"),
    ("network.channels", 256, "1.3"),
    ("network.num_blocks", 16, "1.3"),
    ("network.action_encoding", "onehot", "1.7"),
    ("network.value_head", "categorical", "2.3"),
    ("network.reward_head", "categorical", "2.3"),
    ("network.support_size", 300, "2.3"),
    ("network.support_step", 1.0, "2.3"),
    ("network.transform_epsilon", 0.001, "2.1"),
    ("network.projection_size", 0, "E1"),  # MuZero has no projector
    ("network.termination_head", False, "1.10"),
    ("search.algorithm", "puct", "3.1"),
    ("search.num_simulations", 50, "3.10"),
    ("search.pb_c_init", 1.25, "3.1"),
    ("search.pb_c_base", 19652.0, "3.1"),
    ("search.root_dirichlet_alpha", 0.25, "3.9"),
    ("search.root_exploration_fraction", 0.25, "3.9"),
    ("search.known_bounds_min", 0.0, "3.4"),  # no bounds: min-max over the tree
    ("search.known_bounds_max", 0.0, "3.4"),
    ("search.unvisited_value", "minimum", "3.5"),
    ("selfplay.num_actors", 350, "4.14"),
    ("selfplay.temperature_schedule", ((0, 1.0), (500_000, 0.5), (750_000, 0.25)), "3.13"),
    ("selfplay.add_noise", True, "3.9"),
    ("selfplay.random_move_probability", 0.0, "4.2"),
    ("selfplay.policy_target_smoothing", 0.0, "3.12"),
    ("selfplay.sequence_length", 200, "4.12"),
    ("replay.capacity", 125_000, "4.12"),
    ("replay.capacity_unit", "records", "4.12"),
    ("replay.td_steps", 10, "4.2"),
    ("replay.value_bootstrap", "search", "4.2"),
    ("replay.prioritized", True, "4.13"),
    ("replay.priority_alpha", 1.0, "4.13"),
    ("replay.priority_beta", 1.0, "4.13"),
    ("replay.priority_beta_anneal_steps", 0, "4.13"),
    ("replay.priority_source", "search", "4.13"),
    ("replay.sampling", "position", "4.13"),
    ("replay.absorbing_targets", "first", "4.8"),
    ("training.num_unroll_steps", 5, "4.1"),
    ("training.batch_size", 1024, "4.9"),
    ("training.training_steps", 1_000_000, "4.10"),
    ("training.optimizer", "sgd", "4.10"),
    ("training.momentum", 0.9, "4.10"),
    ("training.learning_rate", 0.05, "4.10"),
    ("training.lr_decay_rate", 0.1, "4.10"),
    ("training.lr_decay_steps", 350_000, "4.10"),
    ("training.lr_warmup_steps", 0, "4.10"),
    ("training.max_grad_norm", 0.0, "4.10"),
    ("training.weight_decay", 1e-4, "4.5"),
    ("training.value_loss_weight", 1.0, "4.4"),
    ("training.reward_loss_weight", 1.0, "4.4"),
    ("training.policy_loss_weight", 1.0, "4.4"),
    ("training.recurrent_loss_scale", 0.0, "4.6"),
    ("training.consistency_loss_weight", 0.0, "E1"),
    ("training.checkpoint_interval", 1000, "4.10"),
    ("training.train_ratio", 0.0, "4.14"),
]

# (config key, value, FIDELITY item): where the paper is silent or the project differs; the
# item's Deviation or Decision in docs/fidelity.md names the key.
DEVIATIONS = [
    ("seed", 0, "9.11"),
    ("game.name", "ALE/Breakout-v5", "9.11"),
    ("game.sticky_action_prob", 0.0, "9.9"),
    ("game.max_pool", True, "9.9"),
    ("game.life_loss_terminal", False, "9.9"),
    ("network.head_channels", 2, "1.4"),
    ("network.hidden_size", 256, "1.4"),
    ("selfplay.games_per_actor", 64, "4.14"),
    ("selfplay.checkpoint_poll_seconds", 1.0, "9.11"),
    ("selfplay.games_per_segment", 2000, "9.11"),
    ("selfplay.step_records", "light", "9.11"),
    ("selfplay.images", "auto", "9.11"),
    ("training.recurrent_loss_divisor", "actions", "4.6"),
    ("training.ema_decay", 0.0, "9.11"),
    ("training.min_replay_positions", 1000, "9.11"),
    ("training.log_interval_seconds", 5.0, "9.11"),
    ("evaluation.games", 0, "9.11"),
]

# Where the run's processes go: the paper's TPUs, here the machine's.
MACHINE = {
    "device": "the machine's (--set device=cuda)",
    "selfplay.device": "the machine's",
    "training.device": "the machine's",
    "ray.*": "the Ray backend's resources (muzero train --backend ray)",
}

GUMBEL_KEYS = (
    "max_num_considered_actions", "gumbel_scale", "maxvisit_init", "value_scale",
    "rescale_values", "rescale_epsilon",
)  # fmt: skip

# The successors' switches and the modes beside MuZero, each off at its default in both paper
# configs.
SUCCESSOR_DEFAULTS = {
    "network.value_prefix": "EfficientZero's value prefix (E2); MuZero predicts step rewards",
    "network.lstm_hidden_size": "the value prefix's LSTM, and there is none",
    "network.lstm_horizon_len": "the value prefix's LSTM, and there is none",
    "search.model": "the default, MuZero's learned g; 'rules' is the AlphaZero mode",
    "replay.reanalyse_fraction": "Reanalyse is off in the paper's MuZero (0)",
    "replay.reanalyse_network": "Reanalyse is off in the paper's MuZero",
    "replay.offline_fraction": "offline training only (muzero train --offline)",
    "replay.td_steps_schedule": "the default, MuZero's fixed n (EfficientZero's E3 ages it)",
    "replay.age_tau": "the off-policy correction's, which is off",
    "training.lr_schedule": "the default, the pseudocode's exponential decay",
}

# Keys the file leaves to their defaults: where the run's processes go (the machine's, set with
# --set), and what nothing in this set-up reads. "section.*" stands for a whole section.
LEFT_OUT = {
    **MACHINE,
    "name": "the file's stem names the run",
    "network.num_layers": "MLP backbones only",
    "network.dynamics_output": "MLP backbones only (a residual g takes 'shared')",
    "network.predictor_hidden_size": "the projector's, and there is none",
    **{f"search.{key}": "Gumbel MuZero only" for key in GUMBEL_KEYS},
    **SUCCESSOR_DEFAULTS,
    "selfplay.temperature_moves": "board games only: a temperature schedule is set",
    "replay.priority_beta_final": "beta is not annealed",
    "replay.augment_symmetries": "Atari declares no symmetries",
    "training.termination_loss_weight": "no termination head",
    "training.termination_pos_weight": "no termination head",
    "training.target_update_interval": "no target network (replay.value_bootstrap = 'search')",
    "evaluation.opponent": "in-training evaluation is off (evaluation.games = 0)",
    "evaluation.interval_steps": "in-training evaluation is off",
    "evaluation.num_simulations": "in-training evaluation is off",
    "evaluation.max_moves": "in-training evaluation is off",
}


def flat_values(config: object, prefix: str = "") -> dict[str, object]:
    """Every key of a config as 'section.key' -> its value."""
    out: dict[str, object] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            out.update(flat_values(value, f"{prefix}{f.name}."))
        else:
            out[prefix + f.name] = value
    return out


def file_keys(path: Path) -> set[str]:
    """The keys a TOML file sets, as 'section.key'."""
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    return {
        f"{section}.{key}" if isinstance(values, dict) else section
        for section, values in data.items()
        for key in (values if isinstance(values, dict) else [None])
    }


def deviation_text(item: str) -> str:
    """The Deviation and Decision paragraphs under heading `item` of docs/fidelity.md."""
    doc = FIDELITY_DOC.read_text(encoding="utf-8")
    heading = re.search(rf"^#{{2,6}} +{re.escape(item)}\.? .*$", doc, re.MULTILINE)
    assert heading, f"docs/fidelity.md has no heading {item}"
    section = re.split(r"^#", doc[heading.end() :], maxsplit=1, flags=re.MULTILINE)[0]
    paragraphs = re.findall(
        r"^\*\*(?:Deviation|Decision):\*\*(.*?)(?=^\*\*\w+:\*\*|\Z)", section, re.S | re.M
    )
    return "\n".join(paragraphs)


def check_every_key(path: Path, paper: list, deviations: list, left_out: dict) -> None:
    """Each schema key is checked or left out, once; the file sets exactly the checked ones."""
    values = flat_values(load_config(path))
    sections = [k[:-2] for k in left_out if k.endswith(".*")]
    assert all(any(v.startswith(f"{s}.") for v in values) for s in sections), "no such section"
    whole = [v for v in values if v.split(".")[0] in sections]
    listed = [k for k, _, _ in paper] + [k for k, _, _ in deviations]
    listed += [k for k in left_out if not k.endswith(".*")] + whole
    doubles = sorted({k for k in listed if listed.count(k) > 1})
    assert not doubles, f"keys listed twice: {doubles}"
    unchecked = sorted(set(values) - set(listed))
    assert not unchecked, f"keys neither checked, nor a deviation, nor left out: {unchecked}"
    assert sorted(set(listed) - set(values)) == [], "listed keys that do not exist"
    set_keys = file_keys(path)
    checked = {k for k, _, _ in paper} | {k for k, _, _ in deviations}
    assert sorted(checked - set_keys) == [], f"{path.name} leaves checked keys to defaults"
    assert sorted(set_keys - checked) == [], f"{path.name} sets keys nothing here reads"


def check_value(path: Path, key: str, value: object, source: str) -> None:
    """The loaded config has `value` at `key`."""
    got = flat_values(load_config(path))[key]
    assert got == value and type(got) is type(value), f"{key} = {got!r}, {source} {value!r}"


@pytest.mark.parametrize("key, value, item", FIDELITY, ids=[f"{k}({i})" for k, _, i in FIDELITY])
def test_atari_paper_config_matches_fidelity(key, value, item):
    check_value(PAPER, key, value, f"FIDELITY {item} says")


@pytest.mark.parametrize(
    "key, value, item", DEVIATIONS, ids=[f"{k}({i})" for k, _, i in DEVIATIONS]
)
def test_atari_paper_deviations_are_written_down(key, value, item):
    check_value(PAPER, key, value, "the documented deviation is")
    assert re.search(rf"`{re.escape(key)}\b", deviation_text(item)), (
        f"docs/fidelity.md {item} has no Deviation or Decision that names `{key}`"
    )


def test_atari_paper_config_checks_every_key():
    check_every_key(PAPER, FIDELITY, DEVIATIONS, LEFT_OUT)


class ScriptedGame:
    """One Atari-like game whose episodes last `length` moves: the actor's view of a game."""

    name = "scripted"
    num_envs = 1
    num_actions = 18
    observation_shape = frame_shape = (1,)
    observation_dtype = frame_dtype = np.dtype(np.uint8)

    def __init__(self, length: int):
        self.length, self.max_moves, self.move = length, 10**6, 0

    def reset(self, seed=None, mask=None):
        self.move = 0

    def observation(self):
        return np.full((1, 1), self.move % 256, np.uint8)

    frame = observation

    def legal_mask(self):
        return np.ones((1, self.num_actions), bool)

    def to_play(self):
        return np.zeros(1, np.int8)

    def step(self, action):
        self.move += 1
        return np.zeros(1, np.float32), np.array([self.move >= self.length])

    def truncated(self):
        return np.zeros(1, bool)


class UniformSearch:
    """A search stand-in: action 0, a uniform policy, zero values."""

    def run(self, observation, legal, rng, temperature=None, add_noise=True):
        n = len(observation)
        return SimpleNamespace(
            action=np.zeros(n, np.int64),
            root_value=np.zeros(n, np.float32),
            network_value=np.zeros(n, np.float32),
            policy_target=np.full((n, 18), 1 / 18, np.float32),
        )


def test_replay_holds_the_papers_125k_sequences_of_200():
    """The actor's records of the paper config, into a replay of the paper's (scaled to 3
    records): each holds 32 context frames and td_steps + K = 15 lookahead frames beside its
    200 sampleable steps, and the capacity counts records, so 125k of them hold 25M
    sampleable positions (counted in frames, 25M would hold 101,214 such sequences)."""
    config = load_config(PAPER)
    actor = SelfPlayActor(ScriptedGame(1000), UniformSearch(), config, np.random.default_rng(0))
    records = actor.play_games(1)
    while not records[-1].terminated:
        records += actor.play_games(1)
    shapes = [(r.length, r.context, r.lookahead) for r in records]
    # The first record has no history before it; the last ends with the episode.
    assert shapes == [(247, 0, 15), (247, 32, 15), (247, 32, 15), (247, 32, 15), (200, 32, 0)]
    replay = dataclasses.replace(config.replay, capacity=3)
    buffer = ReplayBuffer(replay, (1,), np.uint8, 18, config.game.discount, False, None, 32)
    for record in records:
        buffer.add(record)
    assert (buffer.num_games, len(buffer), buffer.sampleable_positions) == (3, 694, 568)
    sequence = config.selfplay.sequence_length
    assert all(r.length - r.context - r.lookahead == sequence for r in records[1:-1])
    assert config.replay.capacity * sequence == 25_000_000
    assert 25_000_000 // records[1].length == 101_214


def test_atari_network_downsamples_to_6x6():
    """The paper's representation on 96x96 inputs (FIDELITY 1.6), at a tiny width."""
    config = load_config(
        PAPER, ["network.channels=8", "network.downsample_channels=4", "network.num_blocks=1"]
    ).network
    net = MuZeroNetwork((128, 96, 96), 18, config).eval()
    out = net.initial_inference(torch.zeros(2, 128, 96, 96, dtype=torch.uint8))
    assert out.hidden.shape == (2, 8, 6, 6)
    assert out.value_logits.shape == (2, 601) and out.policy_logits.shape == (2, 18)
    step = net.recurrent_inference(out.hidden, torch.tensor([0, 17]))
    assert step.hidden.shape == (2, 8, 6, 6) and step.reward_logits.shape == (2, 601)
    down = net.repr_net[0].net
    sizes = []
    x = torch.zeros(1, 128, 96, 96)
    for layer in down:
        x = layer(x)
        sizes.append(x.shape[-1])
    assert sorted(set(sizes), reverse=True) == [48, 24, 12, 6]
