"""Run configuration: a dataclass schema, TOML loading, `--set` overrides and validation.

Every section is a frozen dataclass; a whole run is one `RunConfig`. Errors name the key, the file
and what is allowed, so a misspelt key never falls back to a silent default.
"""

from __future__ import annotations

import dataclasses
import difflib
import sys
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised only on Python 3.10
    import tomli as tomllib


class ConfigError(ValueError):
    """A configuration file or override is invalid; the message names the key and the source."""


def _range(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> dict:
    return {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open}


@dataclass(frozen=True)
class GameConfig:
    """Which environment to play and how its returns are discounted."""

    name: str = "tictactoe"  # a board game, or a gymnasium id: CartPole-v1, MinAtar/..., ALE/...
    discount: float = field(default=1.0, metadata=_range(0.0, 1.0, lo_open=True))
    max_moves: int = field(default=0, metadata=_range(0))  # 0: the game's own limit
    # History in the network input: the last S frames plus the S actions that led to them, as
    # planes (Atari: 32, FIDELITY 1.5). 1: the observation alone. Stacks are built, never stored.
    stack_frames: int = field(default=1, metadata=_range(1))
    # Gymnasium games only. Sticky actions: per frame, repeat the previous action with this
    # probability (Machado et al. 2018; MinAtar's own for MinAtar, whose paper uses 0.1).
    sticky_action_prob: float = field(default=0.0, metadata=_range(0.0, 1.0))
    # ALE only: action repeat (paper 4), the max over the last two frames, the frame size and
    # colour (paper 96x96 RGB), life loss as a terminal in training (EfficientZero; not the
    # paper), and 1..eval_noop_max no-ops at the start of evaluation episodes (paper 30).
    frame_skip: int = field(default=4, metadata=_range(1))
    max_pool: bool = True
    frame_size: int = field(default=96, metadata=_range(8))
    grayscale: bool = False
    life_loss_terminal: bool = False
    eval_noop_max: int = field(default=0, metadata=_range(0))


@dataclass(frozen=True)
class NetworkConfig:
    """Backbone and heads of the representation, dynamics and prediction functions."""

    # mlp: vectors; resnet: boards at full resolution; conv: one 3x3 conv of `channels` planes
    # then MLPs on a latent vector (MinAtar's DQN torso, for 10x10 grids on a CPU); atari: the
    # paper's downsampling of 96x96 frames to 6x6 (FIDELITY 1.6) before the residual tower.
    backbone: Literal["auto", "mlp", "resnet", "conv", "atari"] = "auto"
    hidden_size: int = field(default=64, metadata=_range(1))  # MLP width and latent size
    num_layers: int = field(default=2, metadata=_range(1))  # MLP depth per function
    channels: int = field(default=32, metadata=_range(1))  # residual tower planes
    num_blocks: int = field(default=2, metadata=_range(0))  # residual blocks per tower
    head_channels: int = field(default=4, metadata=_range(1))  # planes in the prediction heads
    # How g sees the action on a residual tower (FIDELITY 1.7): "board", the game's own planes
    # (a 1 where the stone goes, as the paper's Go; connect four: its column); "onehot", one
    # plane per action tiled over the board (the paper's Atari); "auto", "board" where the game
    # has such planes. MLP backbones always concatenate the one-hot vector.
    action_encoding: Literal["auto", "board", "onehot"] = "auto"
    # The last layer of g on MLP backbones: "shared", one layer for every action (the action
    # enters only as an input); "per_action", one layer per action that the action selects, as
    # the action selects DQN's output, so that each action's next state has its own weights.
    dynamics_output: Literal["shared", "per_action"] = "shared"
    # atari backbone: planes of the first stride-2 stage (paper 128; later stages use
    # `channels`, paper 256) and residual blocks at 1/2, 1/4 and 1/8 resolution (paper 2, 3, 3).
    downsample_channels: int = field(default=128, metadata=_range(1))
    downsample_blocks: tuple[int, int, int] = (2, 3, 3)
    value_head: Literal["scalar", "categorical"] = "scalar"
    reward_head: Literal["scalar", "categorical"] = "scalar"
    support_size: int = field(default=300, metadata=_range(1))  # bins -support..support
    # Spacing of the bins in h-space (the paper: 1); bins cover |h(x)| <= support_size * step.
    support_step: float = field(default=1.0, metadata=_range(0.0, lo_open=True))
    transform_epsilon: float = field(default=0.001, metadata=_range(0.0))
    # EfficientZero's SimSiam projector (FIDELITY E1; EZ: 1024 and 512); 0 builds none. Needed
    # by training.consistency_loss_weight > 0.
    projection_size: int = field(default=0, metadata=_range(0))  # projector width and output
    predictor_hidden_size: int = field(default=0, metadata=_range(0))  # 0: projection_size / 2
    # A head on g's next state that predicts whether the step ended the episode (a learned
    # discount, as mctx's recurrent_fn returns one): the search scales each child's value by
    # 1 - P(end), and the learner trains it on every unrolled step (training.termination_*).
    termination_head: bool = False
    # EfficientZero's value prefix (FIDELITY E2): an LSTM over g's states predicts the reward
    # summed from the root (or the last reset) to each step instead of each step's reward; its
    # state is reset every `lstm_horizon_len` steps (EZ: hidden size 512, horizon 5).
    value_prefix: bool = False
    lstm_hidden_size: int = field(default=512, metadata=_range(1))
    lstm_horizon_len: int = field(default=5, metadata=_range(1))


@dataclass(frozen=True)
class SearchConfig:
    """Tree search at every move: PUCT (MuZero) or Gumbel MuZero."""

    algorithm: Literal["puct", "gumbel"] = "puct"
    # What the search steps its nodes with: "learned", MuZero's g; "rules", the game's own rules
    # with h then f evaluating each real position (AlphaZero; board kernels only, and
    # training.num_unroll_steps = 0, since no dynamics is trained).
    model: Literal["learned", "rules"] = "learned"
    num_simulations: int = field(default=25, metadata=_range(1))
    pb_c_init: float = field(default=1.25, metadata=_range(0.0))
    pb_c_base: float = field(default=19652.0, metadata=_range(0.0, lo_open=True))
    root_dirichlet_alpha: float = field(default=0.3, metadata=_range(0.0, lo_open=True))
    root_exploration_fraction: float = field(default=0.25, metadata=_range(0.0, 1.0))
    # Known value bounds seed the min-max normalisation (board games: -1, 1); equal means none.
    known_bounds_min: float = 0.0
    known_bounds_max: float = 0.0
    # The value term of an unvisited child in pUCT: "minimum" is pc2's 0 after normalisation (the
    # tree minimum); "parent" is the parent's mean value, as EfficientZero and LightZero do.
    unvisited_value: Literal["minimum", "parent"] = "minimum"
    # Gumbel MuZero (Danihelka et al. 2022); defaults follow mctx.
    max_num_considered_actions: int = field(default=16, metadata=_range(1))
    gumbel_scale: float = field(default=1.0, metadata=_range(0.0))
    maxvisit_init: float = field(default=50.0, metadata=_range(0.0))
    value_scale: float = field(default=0.1, metadata=_range(0.0))
    rescale_values: bool = True
    # The smallest Q range that min-max rescaling divides by. mctx's 1e-8 stretches any spread
    # of Q, however small (the noise of a model that has seen few rewards), to sigma steps of 5
    # logits, which the policy then learns; EfficientZero's min-max floors its range at 0.01.
    rescale_epsilon: float = field(default=1e-8, metadata=_range(0.0, lo_open=True))

    @property
    def known_bounds(self) -> tuple[float, float] | None:
        """The (min, max) value bounds, or None when none are configured."""
        if self.known_bounds_max > self.known_bounds_min:
            return (self.known_bounds_min, self.known_bounds_max)
        return None


@dataclass(frozen=True)
class SelfPlayConfig:
    """Actors: how many games run in lockstep and how moves are chosen."""

    num_actors: int = field(default=0, metadata=_range(0))  # 0: sized to the machine
    games_per_actor: int = field(default=64, metadata=_range(1))  # B games in lockstep
    # Where each actor's network searches: "auto" is "cuda" where the actor sees a GPU (on Ray:
    # where `ray.selfplay_num_gpus` assigned it one), else "cpu".
    device: Literal["cpu", "cuda", "auto"] = "cpu"
    # Acting temperature: T=1 for the first `temperature_moves` moves, then greedy (board games).
    temperature_moves: int = field(default=30, metadata=_range(0))
    # Piecewise schedule over training steps for single-agent games: (step, T) pairs.
    temperature_schedule: tuple[tuple[float, float], ...] = ()
    add_noise: bool = True
    # Chance that a self-play move is a uniformly random legal one instead of the search's: games
    # then reach positions after blunders, which greedy self-play stops visiting (the search's
    # statistics are still recorded as the policy target, and n-step value targets stop at a
    # random move that differs from the search's: replay.targets.n_step_values).
    random_move_probability: float = field(default=0.0, metadata=_range(0.0, 1.0))
    # Store each policy target mixed with the uniform distribution over the legal actions with
    # this weight (label smoothing): a floor of weight / |legal| under every legal action. The
    # prior learns the floor, so the search keeps trying an action that its sharpened targets
    # (Gumbel's sigma stretches any Q spread to ~5 logits) would otherwise starve. 0: off.
    policy_target_smoothing: float = field(default=0.0, metadata=_range(0.0, 1.0))
    checkpoint_poll_seconds: float = field(default=1.0, metadata=_range(0.0))
    games_per_segment: int = field(default=2000, metadata=_range(1))
    # What each game adds to the store for viewing only (the learner reads /arrays): the
    # Foxglove /step channel ("light": scalars per step, "full": also legal actions and policy,
    # "none") and /image pictures ("auto": image-like observations only, MinAtar and Atari).
    step_records: Literal["light", "full", "none"] = "light"
    images: Literal["auto", "on", "off"] = "auto"
    # Send an unfinished episode in sequences of this many steps (Atari paper: 200, FIDELITY
    # 4.12), so the learner sees data before a 27k-step episode ends; 0: whole episodes only.
    sequence_length: int = field(default=0, metadata=_range(0))


@dataclass(frozen=True)
class ReplayConfig:
    """Replay buffer: capacity, sampling and value targets."""

    # How much is held before the oldest records are evicted, counted in `capacity_unit`:
    # "frames", one per stored step (context and lookahead steps of a sequence count too);
    # "records", whole records (a game, or a sequence cut from an episode), the paper's unit
    # (FIDELITY 4.12: the most recent 1M games, or 125k sequences).
    capacity: int = field(default=100_000, metadata=_range(1))
    capacity_unit: Literal["frames", "records"] = "frames"
    td_steps: int = field(default=0, metadata=_range(0))  # 0: Monte Carlo (to the game's end)
    # EfficientZero's off-policy correction (FIDELITY E3): "age" shortens a sampled position's
    # n-step horizon with its age, l = clip(td_steps - (positions added since it) // age_tau, 1,
    # td_steps), at sample time; "fixed" keeps n = td_steps. age_tau counts collected positions
    # (EZ: 0.3 x its 100k training steps = 30k transitions).
    td_steps_schedule: Literal["fixed", "age"] = "fixed"
    age_tau: int = field(default=30_000, metadata=_range(1))
    prioritized: bool = False
    priority_alpha: float = field(default=1.0, metadata=_range(0.0))
    priority_beta: float = field(default=1.0, metadata=_range(0.0))
    # Anneal beta linearly from priority_beta at step 0 to priority_beta_final at this training
    # step, then hold it (Schaul et al. 2016 anneal to 1 over training; EfficientZero 0.4 -> 1).
    # 0: beta stays at priority_beta, as the MuZero paper's alpha = beta = 1 (FIDELITY 4.13).
    priority_beta_anneal_steps: int = field(default=0, metadata=_range(0))
    priority_beta_final: float = field(default=1.0, metadata=_range(0.0))
    # What a position's priority is (FIDELITY 4.13, 9.7). Both start at |nu - z| when a record
    # is added, nu the stored search value. "search" keeps it (the paper's p_i: nu and z are
    # both stored, so it never changes); "learner" replaces it after every training step on
    # the sampled positions with |v0 - z|, the network's own error (muzero-general, EZ).
    priority_source: Literal["search", "learner"] = "learner"
    # Uniform replay: "position" draws stored positions uniformly; "game" draws a record
    # uniformly, then a position in it (the pseudocode's sample_game, sample_position), so
    # a short game's positions are drawn as often in total as a long game's. Prioritized replay
    # draws positions by priority and needs "position".
    sampling: Literal["position", "game"] = "position"
    # What an n-step value target bootstraps from at t + n: "search", the stored search value
    # at the root (the MuZero pseudocode), or "network", f's value there before the search, from
    # the network that played the move (Gumbel MuZero bootstraps from a value network: FIDELITY
    # G9). Records without network values (older files) fall back to the search value.
    # "target": the learner's target network theta^- at sample time, as MuZero Reanalyse
    # (FIDELITY 5.2): a fresh value however old the record (training.target_update_interval).
    # "reanalyse": as "target", but a sample chosen for reanalyse closes its windows with the
    # root value of a fresh search at the bootstrap position (needs reanalyse_fraction > 0).
    value_bootstrap: Literal["search", "network", "target", "reanalyse"] = "search"
    # MuZero Reanalyse's policy half (FIDELITY 5.1): the share of each batch's samples whose
    # K + 1 unroll positions the learner searches again, in one batched search with
    # `reanalyse_network`, their policy targets becoming the fresh search's. 0: off (the paper's
    # MuZero); the Reanalyse paper: 0.8.
    reanalyse_fraction: float = field(default=0.0, metadata=_range(0.0, 1.0))
    # Which network the reanalyse search runs: the learner's target network theta^-
    # (training.target_update_interval) or its current weights.
    reanalyse_network: Literal["target", "current"] = "target"
    # With `muzero train --offline STORE`: the share of each batch drawn from that fixed dataset,
    # the rest from fresh self-play (MuZero Unplugged's one knob from online to offline RL). 1:
    # offline only, no actor starts; below 1: a mixed run, self-play beside the dataset.
    offline_fraction: float = field(default=1.0, metadata=_range(0.0, 1.0))
    # Apply a random symmetry of the board (as the game declares them) to each sample: AlphaGo
    # Zero's augmentation, not in the MuZero paper. Games without symmetries ignore it.
    augment_symmetries: bool = False
    # Which absorbing states past the end of a terminated game get value and reward losses
    # (FIDELITY 4.8). "first": only the state the game's last real action leads to, as the
    # pseudocode, whose truncated action list unrolls no further. "all": every unrolled step
    # past the end, reached by uniform random actions (muzero-general), which also teaches the
    # search what lies past a terminal node. But for an action self-play seldom plays, these
    # random steps are nearly all of g's examples, so its Q sinks to the absorbing 0 and the
    # search stops trying it (Asterix's waiting moves: docs/design.md).
    absorbing_targets: Literal["first", "all"] = "all"


@dataclass(frozen=True)
class TrainingConfig:
    """Learner: unroll, losses, optimizer and checkpoints."""

    num_unroll_steps: int = field(default=5, metadata=_range(0))
    batch_size: int = field(default=256, metadata=_range(1))
    training_steps: int = field(default=10_000, metadata=_range(0))
    # "adam" adds weight_decay * theta to the gradient (L2, as SGD does), which Adam's
    # normalisation turns into a pull of about lr per step on weakly used weights; "adamw"
    # decays weights directly by lr * weight_decay per step and spares biases and norm gains.
    optimizer: Literal["sgd", "adam", "adamw"] = "adam"
    learning_rate: float = field(default=3e-3, metadata=_range(0.0, lo_open=True))
    lr_decay_rate: float = field(default=1.0, metadata=_range(0.0, 1.0, lo_open=True))
    lr_decay_steps: int = field(default=100_000, metadata=_range(1))
    # "exponential": learning_rate * lr_decay_rate^(step / lr_decay_steps) (the MuZero
    # pseudocode); "cosine": learning_rate * (1 + cos(pi * step / training_steps)) / 2, down to 0
    # at the last step (MuZero Unplugged). Both after the linear warm-up.
    lr_schedule: Literal["exponential", "cosine"] = "exponential"
    lr_warmup_steps: int = field(default=0, metadata=_range(0))
    momentum: float = field(default=0.9, metadata=_range(0.0, 1.0))
    weight_decay: float = field(default=1e-4, metadata=_range(0.0))
    max_grad_norm: float = field(default=0.0, metadata=_range(0.0))  # 0: no clipping
    value_loss_weight: float = field(default=1.0, metadata=_range(0.0))
    reward_loss_weight: float = field(default=1.0, metadata=_range(0.0))
    policy_loss_weight: float = field(default=1.0, metadata=_range(0.0))
    # s_k, the weight of each recurrent step's losses (k = 1..K); 0: 1 / recurrent_loss_divisor.
    recurrent_loss_scale: float = field(default=0.0, metadata=_range(0.0))
    # What s_k divides by (FIDELITY 4.6): "unroll_steps", K (the paper's text); "actions", the
    # recorded actions in the sample's window, min(K, T - t) (pc1's 1/len(actions)), fewer
    # than K within K steps of a game's end, so that the steps trained there weigh 1 in total.
    recurrent_loss_divisor: Literal["unroll_steps", "actions"] = "unroll_steps"
    # The termination head's binary cross-entropy (network.termination_head): its weight, and
    # the weight of a step that ended the episode against one that did not. A death is one step
    # in a hundred; a pos_weight w trains the logit as if deaths were w times as common, and the
    # learner adds log w to the logit inside the loss, so the head still reads out P(end).
    termination_loss_weight: float = field(default=1.0, metadata=_range(0.0))
    termination_pos_weight: float = field(default=1.0, metadata=_range(0.0, lo_open=True))
    # EfficientZero's temporal consistency (FIDELITY E1; EZ 2): negative cosine similarity
    # between g's unrolled states and h of the real observations, through network's projector.
    # 0 (the MuZero paper) skips it.
    consistency_loss_weight: float = field(default=0.0, metadata=_range(0.0))
    # Polyak averaging for evaluation: the learner also keeps an exponential moving average of
    # the weights (muzero.training.averaging), saved in each checkpoint, and evaluation plays
    # with it;
    # self-play keeps the live weights. A decay d averages over about 1 / (1 - d) steps. 0: off.
    ema_decay: float = field(default=0.0, metadata=_range(0.0, 1.0, hi_open=True))
    # Learner steps between copies of the network into the target network theta^- that closes
    # value targets under replay.value_bootstrap = "target" or "reanalyse", and that the
    # reanalyse search runs under replay.reanalyse_network = "target" (EfficientZero: 200; 1: the
    # current network). Unused otherwise.
    target_update_interval: int = field(default=200, metadata=_range(1))
    checkpoint_interval: int = field(default=100, metadata=_range(1))
    # Training steps per stored position (a sequence's context and lookahead, shared with its
    # neighbours, count too: docs/design.md); 0 lets both sides run free.
    train_ratio: float = field(default=0.0, metadata=_range(0.0))
    min_replay_positions: int = field(default=1000, metadata=_range(0))
    log_interval_seconds: float = field(default=5.0, metadata=_range(0.0))
    # Where the learner trains (and evaluates, on the local backend): "auto" is "cuda" where the
    # learner sees a GPU (on Ray: where `ray.learner_num_gpus` assigned it one), else "cpu".
    device: Literal["cpu", "cuda", "auto"] = "cpu"


@dataclass(frozen=True)
class EvaluationConfig:
    """Periodic evaluation during training with greedy search: two-player games against an
    opponent in both seats; single-agent games by their mean return over episodes."""

    opponent: str = "random"  # random, perfect (tictactoe), alphabeta:DEPTH, mcts:SIMS
    games: int = field(default=0, metadata=_range(0))  # per seat, or episodes; 0: no evaluation
    interval_steps: int = field(default=1000, metadata=_range(1))
    num_simulations: int = field(default=0, metadata=_range(0))  # 0: the search config's
    # Single-agent games: in-training episodes are cut (truncated) after this many moves;
    # 0: game.max_moves. A weak policy that neither scores nor dies otherwise plays every
    # episode to the game's cap while the learner waits (MinAtar: 10,000 moves each).
    max_moves: int = field(default=0, metadata=_range(0))


@dataclass(frozen=True)
class RayConfig:
    """The Ray backend (`muzero train --backend ray`): each role's resources and its faults."""

    # Logical resources Ray reserves for each role; GPUs in fractions below 1 share a GPU
    # (0.25: four actors on one). A role given GPUs sees only those, which "auto" devices pick.
    learner_num_cpus: float = field(default=1.0, metadata=_range(0.0))
    learner_num_gpus: float = field(default=0.0, metadata=_range(0.0))
    selfplay_num_cpus: float = field(default=1.0, metadata=_range(0.0))
    selfplay_num_gpus: float = field(default=0.0, metadata=_range(0.0))
    # The evaluation actor plays every evaluation.interval_steps only: by default it takes no
    # CPU from the actors' count.
    evaluation_num_cpus: float = field(default=0.0, metadata=_range(0.0))
    evaluation_num_gpus: float = field(default=0.0, metadata=_range(0.0))
    # Restarts Ray grants each self-play actor that dies (a crash, a lost node); -1: no limit.
    max_restarts: int = field(default=-1, metadata=_range(-1))
    # Batches of finished records an actor may have sent that the writer has not acknowledged
    # yet; the writer holds its acknowledgements while the learner lags the training ratio, so
    # this bounds the records in flight (docs/distributed.md).
    calls_in_flight: int = field(default=2, metadata=_range(1))


@dataclass(frozen=True)
class RunConfig:
    """A whole run: one section per stage of the pipeline."""

    name: str = "run"
    seed: int = 0
    device: str = "cpu"
    game: GameConfig = GameConfig()
    network: NetworkConfig = NetworkConfig()
    search: SearchConfig = SearchConfig()
    selfplay: SelfPlayConfig = SelfPlayConfig()
    replay: ReplayConfig = ReplayConfig()
    training: TrainingConfig = TrainingConfig()
    evaluation: EvaluationConfig = EvaluationConfig()
    ray: RayConfig = RayConfig()


# --------------------------------------------------------------------------------------------------
# Building dataclasses from plain dictionaries, with errors that say where.


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in typing.get_args(tp))
    if origin is tuple:
        return "an array"
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, key: str, source: str) -> Any:
    """Check `value` against the annotation `tp`; convert it (int -> float, list -> tuple)."""
    origin = typing.get_origin(tp)
    bad = ConfigError(f"{source}: {key} = {value!r} is not valid; expected {_type_name(tp)}")
    if origin is Literal:
        if value not in typing.get_args(tp):
            raise bad
        return value
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(tp):
            if arg is type(None) and value is None:
                return None
            try:
                return _coerce(value, arg, key, source)
            except ConfigError:
                continue
        raise bad
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise bad
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{key}[{i}]", source) for i, v in enumerate(value))
        if len(value) != len(args):
            raise bad
        return tuple(
            _coerce(v, a, f"{key}[{i}]", source)
            for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if tp is bool:
        if not isinstance(value, bool):
            raise bad
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise bad
        return value
    raise bad  # pragma: no cover - schema uses only the types above


def _check_range(value: Any, meta: typing.Mapping, key: str, source: str) -> None:
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is None and hi is None:
        return
    too_low = lo is not None and (value <= lo if meta.get("lo_open") else value < lo)
    too_high = hi is not None and (value >= hi if meta.get("hi_open") else value > hi)
    if too_low or too_high:
        left = "(" if meta.get("lo_open") else "["
        right = ")" if meta.get("hi_open") else "]"
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        raise ConfigError(
            f"{source}: {key} = {value!r} is out of range; allowed {left}{lo_s}, {hi_s}{right}"
        )


def _build(cls: type, data: typing.Mapping, prefix: str, source: str) -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        full = f"{prefix}{key}"
        if key not in fields:
            close = difflib.get_close_matches(key, list(fields), n=1)
            hint = f"; did you mean '{prefix}{close[0]}'?" if close else ""
            valid = ", ".join(sorted(fields))
            raise ConfigError(f"{source}: unknown key '{full}'{hint} (valid keys: {valid})")
        tp = hints[key]
        if dataclasses.is_dataclass(tp):
            if not isinstance(value, typing.Mapping):
                raise ConfigError(f"{source}: '{full}' must be a table of keys, got {value!r}")
            kwargs[key] = _build(tp, value, f"{full}.", source)
        else:
            converted = _coerce(value, tp, full, source)
            _check_range(converted, fields[key].metadata, full, source)
            kwargs[key] = converted
    return cls(**kwargs)


def _parse_override(text: str) -> tuple[list[str], Any]:
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected KEY=VALUE, e.g. search.num_simulations=50")
    key, raw = text.split("=", 1)
    key = key.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare word is a string: game.name=connect_four
    return key.split("."), value


def _merge(base: dict, path: list[str], value: Any) -> None:
    node = base
    for part in path[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"--set: '{part}' is a value, not a section")
        node = child
    node[path[-1]] = value


def _check_combinations(config: RunConfig, source: str) -> None:
    """Checks that tie keys together, within a section or across sections."""
    if config.training.consistency_loss_weight > 0 and config.network.projection_size == 0:
        raise ConfigError(
            f"{source}: 'training.consistency_loss_weight' > 0 needs a projector: set "
            "'network.projection_size' (EfficientZero: 1024)"
        )
    if config.replay.td_steps_schedule == "age" and config.replay.td_steps == 0:
        raise ConfigError(
            f"{source}: 'replay.td_steps_schedule' = \"age\" shortens an n-step horizon: set "
            "'replay.td_steps' >= 1 (EfficientZero: 5), or the schedule to \"fixed\""
        )
    if config.replay.value_bootstrap == "reanalyse" and config.replay.reanalyse_fraction == 0:
        raise ConfigError(
            f"{source}: 'replay.value_bootstrap' = \"reanalyse\" closes value targets with fresh "
            "searches: set 'replay.reanalyse_fraction' > 0, or 'replay.value_bootstrap' = "
            '"target"'
        )
    if config.replay.prioritized and config.replay.sampling != "position":
        raise ConfigError(
            f"{source}: 'replay.sampling' = {config.replay.sampling!r} is uniform replay's "
            "choice; prioritized replay draws positions by priority: set "
            "'replay.sampling' = \"position\" or 'replay.prioritized' = false"
        )
    if config.search.model == "rules":
        _check_rules_model(config, source)


def _check_rules_model(config: RunConfig, source: str) -> None:
    """search.model = "rules": a game with a rules kernel, and nothing that needs the learned g."""
    from games.registry import BOARD_GAMES, lookup

    game = lookup(config.game.name)
    if game is not None and not game.rules_model:
        served = ", ".join(n for n, s in BOARD_GAMES.items() if s.rules_model)
        raise ConfigError(
            f"{source}: 'search.model' = \"rules\" plays a game's own rules, and "
            f"{config.game.name!r} has no rules model (the games with one: {served}); set "
            "'search.model' = \"learned\""
        )
    if config.training.num_unroll_steps != 0:
        raise ConfigError(
            f"{source}: 'search.model' = \"rules\" trains no dynamics: set "
            "'training.num_unroll_steps' = 0 (the learner then trains the value and policy at "
            "k = 0 only)"
        )
    if config.replay.reanalyse_fraction > 0:
        raise ConfigError(
            f"{source}: 'replay.reanalyse_fraction' > 0 reanalyses with the learned model: set it "
            "to 0 under 'search.model' = \"rules\""
        )
    if config.game.stack_frames != 1:
        raise ConfigError(
            f"{source}: 'search.model' = \"rules\" shows f each position's own observation: set "
            "'game.stack_frames' = 1"
        )


def from_dict(data: typing.Mapping, source: str = "<dict>", complete: bool = True) -> RunConfig:
    """Build and validate a RunConfig from nested dictionaries (as TOML gives them); `complete`
    False skips the checks that tie keys together (overrides still to come may settle them)."""
    config = _build(RunConfig, data, "", source)
    if complete:
        _check_combinations(config, source)
    return config


def load_config(path: str | Path | None = None, overrides: typing.Sequence[str] = ()) -> RunConfig:
    """Load a TOML config file (or defaults when `path` is None) and apply `KEY=VALUE` overrides."""
    data: dict = {}
    source = "<defaults>"
    if path is not None:
        path = Path(path)
        source = str(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise ConfigError(f"{source}: no such config file") from None
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{source}: not valid TOML: {e}") from None
        data.setdefault("name", path.stem)
    # Report the file's own errors against the file alone.
    base = from_dict(data, source, complete=not overrides)
    if not overrides:
        return base
    for text in overrides:
        keys, value = _parse_override(text)
        _merge(data, keys, value)
    return from_dict(data, f"{source} with --set {' '.join(overrides)}")


def to_dict(config: Any) -> dict:
    """The config as nested plain dictionaries (tuples become lists), ready for TOML or JSON."""

    def convert(v: Any) -> Any:
        if isinstance(v, tuple):
            return [convert(x) for x in v]
        if isinstance(v, dict):
            return {k: convert(x) for k, x in v.items()}
        return v

    return convert(dataclasses.asdict(config))


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return (
            repr(v)
            if v == v and abs(v) != float("inf")
            else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
        )
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


def to_toml(config: RunConfig) -> str:
    """Serialise a RunConfig to TOML text that `load_config` reads back to an equal config."""
    data = to_dict(config)
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for section, values in data.items():
        if isinstance(values, dict):
            lines.append(f"\n[{section}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in values.items()]
    return "\n".join(lines) + "\n"
