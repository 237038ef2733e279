"""The bridge from a torch MuZeroNetwork to the numpy search: batched root and recurrent calls.

The search addresses nodes by (root b, node id); this adapter keeps the hidden state of every
node in one preallocated tensor [B, S+1, *latent] so each simulation is one batched g+f call.
For a value-prefix network (FIDELITY E2) it also keeps each node's LSTM state, depth and prefix
beside them, and hands the tree each step's reward as the difference of consecutive prefixes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import torch

from muzero.config import SearchConfig
from muzero.networks import MuZeroNetwork
from muzero.networks.fusion import FoldedNetwork
from muzero.search import RecurrentInference, RootInference, SearchResult, search


@dataclass
class PrefixNodes:
    """A value-prefix network's per-node state in one search, node id = simulation + 1."""

    h: torch.Tensor  # [B, S+1, lstm_hidden_size] LSTM state after the step into the node
    c: torch.Tensor  # [B, S+1, lstm_hidden_size] (both zero at the root and at reset nodes)
    depth: torch.Tensor  # [B, S+1] int64 steps from the root
    # [B, S+1] the prefix a child's reward is measured from: the node's own, or 0 where the
    # LSTM was reset after it (the root, and every depth that is a multiple of the horizon)
    base: torch.Tensor

    @classmethod
    def empty(
        cls, batch: int, nodes: int, size: int, device: str, dtype: torch.dtype = torch.float32
    ) -> PrefixNodes:
        """Zeroed arrays for B roots of `nodes` nodes each; column 0 is the roots' state."""
        return cls(
            h=torch.zeros(batch, nodes, size, dtype=dtype, device=device),
            c=torch.zeros(batch, nodes, size, dtype=dtype, device=device),
            depth=torch.zeros(batch, nodes, dtype=torch.int64, device=device),
            base=torch.zeros(batch, nodes, dtype=dtype, device=device),
        )

    def clear_roots(self) -> None:
        """Zero column 0, the roots: depth 0, the reset state and prefix."""
        for array in (self.h, self.c, self.depth, self.base):
            array[:, 0] = 0


def prefix_step_reward(
    nodes: PrefixNodes,
    rows: torch.Tensor,
    parent: torch.Tensor,
    new_node: int,
    prefix: torch.Tensor,
    lstm_state: tuple[torch.Tensor, torch.Tensor],
    horizon: int,
) -> torch.Tensor:
    """Store the new nodes' prefixes [B] and LSTM states, stepped on from nodes `parent` [B];
    return the step rewards [B]: prefix(child) - prefix(parent), or prefix(child) where the
    parent was reset (EZ's tree). A child at a depth that is a multiple of `horizon` is reset."""
    depth = nodes.depth[rows, parent] + 1
    reward = prefix - nodes.base[rows, parent]
    keep = (depth % horizon != 0).to(prefix.dtype)
    nodes.depth[:, new_node] = depth
    nodes.base[:, new_node] = prefix * keep
    nodes.h[:, new_node] = lstm_state[0] * keep[:, None]
    nodes.c[:, new_node] = lstm_state[1] * keep[:, None]
    return reward


class NetworkSearch:
    """Runs the configured tree search with a network as the model, over B roots at once."""

    def __init__(
        self,
        network: MuZeroNetwork,
        config: SearchConfig,
        discount: float,
        two_player: bool,
        device: str = "cpu",
    ):
        self.network = network
        self.config = config
        self.discount = discount
        self.two_player = two_player
        self.device = device
        self._hidden: torch.Tensor | None = None
        self._prefix: PrefixNodes | None = None  # a value-prefix network's nodes, else None
        self._folded: FoldedNetwork | None = None

    def model(self) -> MuZeroNetwork:
        """The network the search calls: `network` in eval mode with its batch norms folded into
        its convs (the same function; 12% more connect four self-play moves/s), kept current."""
        if self._folded is None or self._folded.source is not self.network:
            self._folded = FoldedNetwork(self.network)
        return self._folded.refresh()

    def _recurrent(
        self, parent: np.ndarray, action: np.ndarray, new_node: int
    ) -> RecurrentInference:
        # `root_inference` refreshed the folded copy for this search (once per move, not twice).
        assert self._hidden is not None and self._folded is not None, "call root_inference first"
        rows = torch.arange(len(parent), device=self.device)
        parent_index = torch.as_tensor(parent, device=self.device)
        parent_hidden = self._hidden[rows, parent_index]
        action_index = torch.as_tensor(action, device=self.device)
        network = self._folded.network
        if self._prefix is None:
            out = network.recurrent_inference(parent_hidden, action_index)
            reward = out.reward
        else:
            nodes = self._prefix
            state = (nodes.h[rows, parent_index], nodes.c[rows, parent_index])
            out = network.recurrent_inference(parent_hidden, action_index, lstm_state=state)
            assert out.lstm_state is not None
            reward = prefix_step_reward(
                nodes, rows, parent_index, new_node, out.reward, out.lstm_state,
                network.value_prefix_horizon,
            )  # fmt: skip
        self._hidden[:, new_node] = out.hidden
        return RecurrentInference(
            reward=reward.float().cpu().numpy(),
            value=out.value.float().cpu().numpy(),
            prior_logits=out.policy_logits.float().cpu().numpy(),
            continuation=None
            if out.continuation is None
            else out.continuation.float().cpu().numpy(),
        )

    @torch.inference_mode()
    def root_inference(self, observation: np.ndarray) -> tuple[RootInference, torch.Tensor]:
        """h+f on observations [B, *obs_shape]: the root outputs and hidden states [B, *latent]."""
        out = self.model().initial_inference(torch.as_tensor(observation, device=self.device))
        root = RootInference(
            value=out.value.float().cpu().numpy(),
            prior_logits=out.policy_logits.float().cpu().numpy(),
        )
        return root, out.hidden

    @torch.inference_mode()
    def run(
        self,
        observation: np.ndarray,
        legal_mask: np.ndarray,
        rng: np.random.Generator,
        temperature: float | np.ndarray = 1.0,
        add_noise: bool = True,
        num_simulations: int | None = None,
    ) -> SearchResult:
        """Search from observations [B, *obs_shape] with legal actions [B, A]."""
        root, hidden = self.root_inference(observation)
        return self.search_from_root(
            root, hidden, legal_mask, rng, temperature, add_noise, num_simulations
        )

    @torch.inference_mode()
    def search_from_root(
        self,
        root: RootInference,
        hidden: torch.Tensor,
        legal_mask: np.ndarray,
        rng: np.random.Generator,
        temperature: float | np.ndarray = 1.0,
        add_noise: bool = True,
        num_simulations: int | None = None,
    ) -> SearchResult:
        """Search from root outputs and hidden states [B, *latent] that `root_inference` gave."""
        config = self.search_config(num_simulations)
        batch = hidden.shape[0]
        shape = (batch, config.num_simulations + 1, *hidden.shape[1:])
        if self._hidden is None or self._hidden.shape != shape:
            self._hidden = torch.empty(shape, dtype=hidden.dtype, device=self.device)
        self._hidden[:, 0] = hidden
        if getattr(self.network, "value_prefix_horizon", 0):
            size = self.network.config.lstm_hidden_size
            nodes = self._prefix
            if nodes is None or nodes.h.shape != (batch, shape[1], size):
                self._prefix = PrefixNodes.empty(batch, shape[1], size, self.device, hidden.dtype)
            else:
                nodes.clear_roots()  # every other node is written before it is read
        else:
            self._prefix = None
        return self.tree_search(
            root, self._recurrent, legal_mask, config, rng, temperature, add_noise
        )

    def search_config(self, num_simulations: int | None = None) -> SearchConfig:
        """The search settings, with `num_simulations` for this one search where given."""
        if num_simulations is None or num_simulations == self.config.num_simulations:
            return self.config
        return replace(self.config, num_simulations=num_simulations)

    def tree_search(
        self,
        root: RootInference,
        expand: Callable[[np.ndarray, np.ndarray, int], RecurrentInference],
        legal_mask: np.ndarray,
        config: SearchConfig,
        rng: np.random.Generator,
        temperature: float | np.ndarray,
        add_noise: bool,
    ) -> SearchResult:
        """The configured search from `root` over legal actions [B, A], `expand` (parent [B],
        action [B], new node) -> RecurrentInference answering each simulation's expansions."""
        return search(
            root,
            expand,
            np.asarray(legal_mask, bool),
            config,
            discount=self.discount,
            two_player=self.two_player,
            rng=rng,
            temperature=temperature,
            add_noise=add_noise,
        )
