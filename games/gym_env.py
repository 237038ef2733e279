"""Single-agent gymnasium environments with discrete actions behind the `VectorGame` protocol.

B environments are stepped in a plain loop in lockstep (num_players = 1, `to_play` all 0). A
gymnasium `SyncVectorEnv` would autoreset a finished env, against the protocol's "frozen until
`reset(mask)`"; a loop costs nothing next to the env's own step.

Families, chosen by id:

- classic control (`CartPole-v1`, `Acrobot-v1`, ...): [D] float32 observations; the registered
  time limit (500 steps for both) is applied here and reported by `truncated()`, so value
  targets bootstrap through it instead of treating it as a terminal state.
- MinAtar (`MinAtar/Breakout-v0` ... five games; v0 is MinAtar's full action set of 6, v1 the
  minimal set): bool [C, 10, 10] observations. Sticky actions are MinAtar's own (per frame).
  MinAtar registers no time limit; `max_moves` (default 100k) cuts an episode as a truncation.
- ALE Atari (`ALE/Breakout-v5`, any ROM ale-py ships): the paper's preprocessing (FIDELITY 1.5,
  1.9, 3.10, 9.9), done here on a frame-skip-1 base env so every part is explicit:
  action repeat `frame_skip` (4), rewards summed over the repeats, the max over the last two raw
  frames (the DQN practice; an open point in the paper, `max_pool`), a resize to
  `frame_size` x `frame_size` RGB uint8 [3, H, W] (96; `grayscale` gives [1, H, W]), the full
  action set of 18, a cap of 27,000 agent steps (108k frames) as a truncation, and optional
  sticky actions (per frame: with probability p the previous action is repeated, Machado et al.
  2018), life loss as a terminal (training only, EfficientZero's choice; the emulator then
  continues rather than resets) and 1..`noop_max` no-op starts (the paper's evaluation uses 30).

Every observation is one frame; histories of frames and actions are stacked for the network by
`muzero.networks.stacking`, never stored.
"""

from __future__ import annotations

import copy
import warnings
from typing import Any

import numpy as np

from games.base import GameDefaults, check_actions, reset_mask, unknown_name_error

CLASSIC_CONTROL = ("CartPole-v1", "CartPole-v0", "Acrobot-v1", "MountainCar-v0")
MINATAR_GAMES = ("Asterix", "Breakout", "Freeway", "Seaquest", "SpaceInvaders")
MINATAR_IDS = tuple(f"MinAtar/{g}-v{v}" for g in MINATAR_GAMES for v in (0, 1))
ATARI_MAX_MOVES = 27_000  # agent steps: 108k frames at action repeat 4 (FIDELITY 1.9)
MINATAR_MAX_MOVES = 100_000


def family(env_id: str) -> str:
    """'classic', 'minatar' or 'atari' for a known id; raises ValueError listing known ids."""
    if env_id in CLASSIC_CONTROL:
        return "classic"
    if env_id in MINATAR_IDS:
        return "minatar"
    if env_id.startswith("ALE/"):
        if env_id not in atari_ids():
            raise unknown_name_error("ALE game", env_id, atari_ids())
        return "atari"
    raise unknown_name_error(
        "game", env_id, (*CLASSIC_CONTROL, *MINATAR_IDS, "ALE/<Game>-v5 (any ale-py ROM)")
    )


def is_gym_id(name: str) -> bool:
    """Whether `name` names a gymnasium env this module adapts (by its form, not validated)."""
    return name in CLASSIC_CONTROL or name.startswith(("MinAtar/", "ALE/"))


def atari_ids() -> list[str]:
    """Every `ALE/*-v5` id registered by ale-py."""
    import gymnasium

    try:
        import ale_py
    except ImportError as e:  # pragma: no cover - ale-py is a dependency
        raise ImportError("ALE Atari games need ale-py: pip install ale-py") from e
    gymnasium.register_envs(ale_py)
    return sorted(k for k in gymnasium.registry if k.startswith("ALE/") and k.endswith("-v5"))


def _resize(frame: np.ndarray, size: int, grayscale: bool) -> np.ndarray:
    """[H, W, 3] uint8 -> [3 or 1, size, size] uint8 (area interpolation)."""
    import cv2

    if grayscale:
        frame = cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY)[..., None]
    out = cv2.resize(frame, (size, size), interpolation=cv2.INTER_AREA)
    if out.ndim == 2:
        out = out[..., None]
    return np.ascontiguousarray(out.transpose(2, 0, 1))


def make_minatar_env(env_id: str, sticky_action_prob: float) -> Any:
    """One unwrapped MinAtar game (`MinAtar/<Game>-v0|v1`), MinAtar's per-frame sticky actions."""
    import gymnasium
    from minatar.gym import register_envs

    if env_id not in gymnasium.registry:
        register_envs()
    with warnings.catch_warnings():  # v0 (the full action set) is called "out of date"
        warnings.simplefilter("ignore")
        return gymnasium.make(env_id, sticky_action_prob=sticky_action_prob).unwrapped


def _freeway_hit(before: Any, after: Any, game_action: int, reward: float) -> bool:
    """Whether one step of MinAtar Freeway from `before` to `after` (its game objects) with
    `game_action` ended in a car sending the chicken back to the bottom (row 9)."""
    # Where the move alone puts the chicken: a hit is a return to row 9 from anywhere else.
    moved = before.pos
    if before.move_timer == 0:
        move = before.action_map[game_action]
        moved = max(0, moved - 1) if move == "u" else min(9, moved + 1) if move == "d" else moved
    return reward == 0 and moved != 9 and after.pos == 9


class EnvSlot:
    """One environment with action repeat, sticky actions, no-op starts and life loss.

    `env` is any gymnasium-like env (reset(seed) -> (obs, info), step(a) -> 5-tuple); `process`
    turns its raw observation (the max of the last two frames when `max_pool`) into the frame.
    """

    def __init__(
        self,
        env: Any,
        process: Any,
        rng: np.random.Generator,
        frame_skip: int = 1,
        sticky_action_prob: float = 0.0,
        max_pool: bool = False,
        noop_max: int = 0,
        life_loss_terminal: bool = False,
    ):
        self.env = env
        self.process = process
        self.rng = rng
        self.frame_skip = frame_skip
        self.sticky = sticky_action_prob
        self.max_pool = max_pool
        self.noop_max = noop_max
        self.life_loss_terminal = life_loss_terminal
        self.previous_action = 0
        self.lives = 0
        self.frame: np.ndarray | None = None
        self.continuing = False  # True after a life-loss "terminal": the next reset continues

    def reset(self, seed: int | None) -> np.ndarray:
        """Start an episode (or, after a life loss, continue the same game); return its frame."""
        if self.continuing:
            self.continuing = False
            return self.frame
        raw, info = self.env.reset(seed=seed)
        self.previous_action = 0
        self.lives = int(info.get("lives", 0))
        if self.noop_max > 0:
            for _ in range(int(self.rng.integers(1, self.noop_max + 1))):
                raw, _, terminated, truncated, info = self.env.step(0)
                if terminated or truncated:
                    raw, info = self.env.reset()
        self.lives = int(info.get("lives", self.lives))
        self.frame = self.process(raw)
        return self.frame

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool]:
        """Repeat `action` frame_skip times: (frame, summed reward, terminal, env-truncated)."""
        self.continuing = False
        total = 0.0
        last = previous = None
        terminated = truncated = False
        info: dict = {}
        for _ in range(self.frame_skip):
            act = action
            if self.sticky > 0 and self.rng.random() < self.sticky:
                act = self.previous_action
            self.previous_action = act
            raw, reward, terminated, truncated, info = self.env.step(act)
            total += float(reward)
            previous, last = last, raw
            if terminated or truncated:
                break
        if self.max_pool and previous is not None:
            last = np.maximum(previous, last)
        self.frame = self.process(last)
        lives = int(info.get("lives", self.lives))
        life_lost = lives < self.lives
        self.lives = lives
        if self.life_loss_terminal and life_lost and not (terminated or truncated):
            terminated = self.continuing = True  # the emulator keeps going on the next reset
        return self.frame, total, bool(terminated), bool(truncated)


class GymnasiumGame(GameDefaults):
    """B single-agent gymnasium envs in lockstep; `step` returns (reward [B], done [B])."""

    num_players = 1

    def __init__(
        self,
        env_id: str,
        num_envs: int,
        seed: int = 0,
        *,
        max_moves: int = 0,
        frame_skip: int = 4,
        sticky_action_prob: float = 0.0,
        noop_max: int = 0,
        life_loss_terminal: bool = False,
        frame_size: int = 96,
        grayscale: bool = False,
        max_pool: bool = True,
        env_factory: Any = None,
    ):
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        self.name = env_id
        self.family = "fake" if env_factory is not None else family(env_id)
        self.num_envs = num_envs
        self.seed = seed
        self._rng = np.random.default_rng(seed)
        slots_rng = [np.random.default_rng([seed, i]) for i in range(num_envs)]
        envs = [self._make_env(env_id, sticky_action_prob, env_factory) for _ in range(num_envs)]
        process, repeat, pool, own_limit = self._family_options(envs[0], frame_size, grayscale)
        self.slots = [
            EnvSlot(
                env,
                process,
                rng,
                frame_skip=frame_skip if repeat else 1,
                sticky_action_prob=sticky_action_prob if self.family != "minatar" else 0.0,
                max_pool=max_pool and pool,
                noop_max=noop_max,
                life_loss_terminal=life_loss_terminal,
            )
            for env, rng in zip(envs, slots_rng, strict=True)
        ]
        self.frames_per_step = frame_skip if repeat else 1
        self.num_actions = int(envs[0].action_space.n)
        self.max_moves = min(max_moves, own_limit) if max_moves > 0 else own_limit
        first = self.slots[0].reset(seed)
        self.observation_shape = tuple(first.shape)
        self.observation_dtype = first.dtype
        self._obs = np.zeros((num_envs, *first.shape), first.dtype)
        self._moves = np.zeros(num_envs, np.int64)
        self._over = np.ones(num_envs, bool)
        self._truncated = np.zeros(num_envs, bool)
        self._return = np.zeros(num_envs, np.float64)
        self.reset(seed=seed)

    def _make_env(self, env_id: str, sticky: float, factory: Any) -> Any:
        if factory is not None:
            return factory()
        import gymnasium

        if self.family == "minatar":
            return make_minatar_env(env_id, sticky)
        if self.family == "atari":
            import ale_py

            gymnasium.register_envs(ale_py)
            # Frame skip, sticky actions and the time limit are ours (EnvSlot), so ALE's are off.
            return gymnasium.make(
                env_id,
                frameskip=1,
                repeat_action_probability=0.0,
                full_action_space=True,
                max_episode_steps=None,
            ).unwrapped
        env = gymnasium.make(env_id)
        self._spec_limit = env.spec.max_episode_steps
        return env.unwrapped  # our own time limit reports truncation

    def _family_options(self, env: Any, size: int, gray: bool) -> tuple[Any, bool, bool, int]:
        """(frame processing, action repeat?, max-pool?, own step limit) for the env family."""
        if self.family == "classic":
            return (lambda o: np.asarray(o, np.float32)), False, False, self._spec_limit or 10_000
        if self.family == "minatar":
            process = lambda o: np.ascontiguousarray(np.moveaxis(o, -1, 0), dtype=bool)  # noqa: E731
            return process, False, False, MINATAR_MAX_MOVES
        if self.family == "atari":
            return (lambda o: _resize(o, size, gray)), True, True, ATARI_MAX_MOVES
        limit = getattr(env, "max_moves", 1000)
        return (lambda o: np.asarray(o)), True, True, limit

    def reset(self, mask: np.ndarray | None = None, seed: int | None = None) -> None:
        """Start new episodes in the games where `mask` [B] is True (all when None)."""
        m = reset_mask(mask, self.num_envs)
        for i in np.flatnonzero(m):
            s = None if seed is None else int(seed) + int(i)
            if not self.slots[i].continuing:
                self._moves[i] = 0  # the step cap counts the whole game across lives
            self._obs[i] = self.slots[i].reset(s)
        self._over[m] = False
        self._truncated[m] = False
        self._return[m] = 0.0

    def observation(self) -> np.ndarray:
        """Return [B, *observation_shape] frames (the last frame of finished games)."""
        return self._obs.copy()

    def legal_mask(self) -> np.ndarray:
        """Return [B, A] bool: every action is legal in a live game, none in a finished one."""
        return np.repeat(~self._over[:, None], self.num_actions, axis=1)

    def to_play(self) -> np.ndarray:
        """Return [B] int8 zeros (one player)."""
        return np.zeros(self.num_envs, np.int8)

    def is_over(self) -> np.ndarray:
        """Return [B] bool: True where the episode ended and waits for a reset."""
        return self._over.copy()

    def truncated(self) -> np.ndarray:
        """Return [B] bool: True where the episode was cut by a time limit, not terminated."""
        return self._truncated.copy()

    def episode_return(self) -> np.ndarray:
        """Return [B] float64: the undiscounted return of each episode so far."""
        return self._return.copy()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Play `actions` [B]; return (reward [B] float32, done [B] bool)."""
        actions = check_actions(actions, self.num_envs)
        reward = np.zeros(self.num_envs, np.float32)
        done = np.zeros(self.num_envs, bool)
        live = np.flatnonzero(~self._over)
        bad = (actions[live] < 0) | (actions[live] >= self.num_actions)
        if bad.any():
            raise ValueError(f"actions out of range [0, {self.num_actions}) in {self.name}")
        for i in live:
            frame, r, terminated, truncated = self.slots[i].step(int(actions[i]))
            self._obs[i] = frame
            self._moves[i] += 1
            truncated = truncated or (not terminated and self._moves[i] >= self.max_moves)
            reward[i] = r
            done[i] = terminated or truncated
            self._truncated[i] = truncated and not terminated
        self._return[live] += reward[live]
        self._over |= done
        return reward, done

    def render(self, index: int) -> str:
        """Return a one-line summary of game `index` (step, return, status)."""
        status = "over" if self._over[index] else "live"
        return (
            f"{self.name} #{index}: step {self._moves[index]}, return "
            f"{self._return[index]:g}, {status}"
        )

    def action_outcomes(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """(reward [A], fatal [A] bool) of each action played once from game `index`'s state.

        MinAtar only: each action steps a copy of the game, without sticky actions, and the copy
        draws the random number MinAtar's sticky-action check draws first, so its spawns are the
        ones the real step would make. Fatal means the episode ends; in Freeway, whose episodes
        end only at the time limit, it means a car hits the chicken and sends it back.
        """
        if self.family != "minatar":
            raise ValueError(f"{self.name}: only MinAtar games can be stepped in copies")
        base = self.slots[index].env
        game = base.game.env
        freeway = base.game.env_name == "freeway"
        reward = np.zeros(len(base.action_set), np.float64)
        fatal = np.zeros(len(base.action_set), bool)
        for a, game_action in enumerate(base.action_set):
            twin = copy.deepcopy(game)
            if game.random is base.game.random:
                twin.random.rand()
            reward[a], fatal[a] = twin.act(game_action)
            if freeway:
                fatal[a] |= _freeway_hit(game, twin, game_action, reward[a])
        return reward, fatal
