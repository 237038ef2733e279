"""AlphaZero's model: the same tree search stepping a board game's true rules instead of g.

Each simulation's B expansions are played at once in a B-copy kernel of the game: the parents'
positions are restored (`VectorGame.set_state`), the actions are played by the game's own rules,
and the new positions are evaluated by h then f on their real observations. The positions of
every node live in one array [B, S+1, *state] beside the search's tree, as `NetworkSearch` keeps
hidden states.

The rules decide the reward (the mover's real outcome) and the end of the game. A node where the
game ended is terminal: its value is 0, and its edge continues with c = 0 (mctx's per-step
discount), so its parent's Q(s, a) is exactly the real reward. The search still counts each visit
to it as a simulation: it attaches a node below, which repeats the terminal position with reward
0 and c = 0 and on which neither the rules nor the network run. An action that is illegal in an
interior position (the search excludes illegal actions at the root only) ends the game as a loss
for the mover, pettingzoo's rule; f's prior on those actions is set to 0.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from games.base import VectorGame
from muzero.config import SearchConfig
from muzero.networks import MuZeroNetwork
from muzero.networks.inference import NetworkSearch
from muzero.search import RecurrentInference, RootInference, SearchResult

# The prior logit of an illegal action: finite, so that Gumbel's log prior stays a number.
ILLEGAL_LOGIT = -1e9
# The reward of a move the rules refuse: a loss for the mover, as pettingzoo scores it.
ILLEGAL_REWARD = -1.0


class RulesSearch(NetworkSearch):
    """Runs the configured tree search over a game's true rules, with h then f as the evaluator
    of every position, over B roots at once (AlphaZero); the interface of `NetworkSearch`."""

    def __init__(
        self,
        network: MuZeroNetwork,
        config: SearchConfig,
        discount: float,
        two_player: bool,
        rules: Callable[[int], VectorGame],
        device: str = "cpu",
    ):
        """`rules(B)` builds B copies of the game, in which the expansions are played."""
        super().__init__(network, config, discount, two_player, device)
        self.rules = rules
        self._game: VectorGame | None = None
        self._states: np.ndarray | None = None  # [B, S+1, *state] every node's position
        self._terminal: np.ndarray | None = None  # [B, S+1] bool, the game ended at the node

    def game(self, batch: int) -> VectorGame:
        """The B-copy game the expansions are played in, built once per batch size."""
        if self._game is None or self._game.num_envs != batch:
            self._game = self.rules(batch)
        return self._game

    @property
    def node_states(self) -> np.ndarray | None:
        """[B, S+1, *state]: each node's position in the last search (node id = simulation + 1)."""
        return self._states

    @property
    def node_terminal(self) -> np.ndarray | None:
        """[B, S+1] bool: whether the game had ended at each node of the last search."""
        return self._terminal

    @torch.inference_mode()
    def root_inference(self, observation: np.ndarray) -> tuple[RootInference, np.ndarray]:
        """h+f on observations [B, *obs_shape]: the root outputs and the positions [B, *state]
        the observations show."""
        root, _ = super().root_inference(observation)
        return root, self.game(len(observation)).state_from_observation(observation)

    @torch.inference_mode()
    def search_from_root(
        self,
        root: RootInference,
        hidden: np.ndarray,
        legal_mask: np.ndarray,
        rng: np.random.Generator,
        temperature: float | np.ndarray = 1.0,
        add_noise: bool = True,
        num_simulations: int | None = None,
    ) -> SearchResult:
        """Search from root outputs and the root positions `hidden` [B, *state] that
        `root_inference` gave."""
        config = self.search_config(num_simulations)
        states = np.asarray(hidden)
        shape = (len(states), config.num_simulations + 1, *states.shape[1:])
        if self._states is None or self._states.shape != shape:
            self._states = np.empty(shape, states.dtype)
            self._terminal = np.empty(shape[:2], bool)
        self._states[:, 0] = states
        self._terminal[:, 0] = False  # a root has a legal action (the search checks it)
        return self.tree_search(root, self._expand, legal_mask, config, rng, temperature, add_noise)

    def _expand(self, parent: np.ndarray, action: np.ndarray, new_node: int) -> RecurrentInference:
        # `root_inference` refreshed the folded copy for this search (once per move, not twice).
        assert self._states is not None and self._terminal is not None and self._folded
        rows = np.arange(len(parent))
        parent_state = self._states[rows, parent]
        game = self.game(len(parent))
        game.set_state(parent_state)
        legal = game.legal_mask()
        live = ~self._terminal[rows, parent]
        playable = live & legal[rows, action]
        # Rows that cannot play their action play any legal move, or none where the game is
        # over (a finished game ignores its action); their outcome is replaced below.
        reward, done = game.step(np.where(playable, action, legal.argmax(1)))
        child = game.get_state()
        child[~playable] = parent_state[~playable]
        self._states[:, new_node] = child
        terminal = ~playable | done
        self._terminal[:, new_node] = terminal
        reward = np.where(playable, reward, np.where(live, ILLEGAL_REWARD, 0.0))
        value = np.zeros(len(rows), np.float32)
        logits = np.zeros((len(rows), legal.shape[1]), np.float32)
        evaluate = np.flatnonzero(~terminal)
        if evaluate.size:
            observation = torch.as_tensor(game.observation()[evaluate], device=self.device)
            out = self._folded.network.initial_inference(observation)
            value[evaluate] = out.value.float().cpu().numpy()
            logits[evaluate] = np.where(
                game.legal_mask()[evaluate], out.policy_logits.float().cpu().numpy(), ILLEGAL_LOGIT
            )
        return RecurrentInference(
            reward=reward.astype(np.float32),
            value=value,
            prior_logits=logits,
            continuation=(~terminal).astype(np.float32),
        )
