"""The bridge from a torch MuZeroNetwork to the numpy search: batched root and recurrent calls.

The search addresses nodes by (root b, node id); this adapter keeps the hidden state of every
node in one preallocated tensor [B, S+1, *latent] so each simulation is one batched g+f call.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from muzero.config import SearchConfig
from muzero.networks import MuZeroNetwork
from muzero.networks.fusion import FoldedNetwork
from muzero.search import RecurrentInference, RootInference, SearchResult, search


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
        parent_hidden = self._hidden[rows, torch.as_tensor(parent, device=self.device)]
        out = self._folded.network.recurrent_inference(
            parent_hidden, torch.as_tensor(action, device=self.device)
        )
        self._hidden[:, new_node] = out.hidden
        return RecurrentInference(
            reward=out.reward.float().cpu().numpy(),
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
        config = self.config
        if num_simulations is not None and num_simulations != config.num_simulations:
            config = replace(config, num_simulations=num_simulations)
        batch = hidden.shape[0]
        shape = (batch, config.num_simulations + 1, *hidden.shape[1:])
        if self._hidden is None or self._hidden.shape != shape:
            self._hidden = torch.empty(shape, dtype=hidden.dtype, device=self.device)
        self._hidden[:, 0] = hidden
        return search(
            root,
            self._recurrent,
            np.asarray(legal_mask, bool),
            config,
            discount=self.discount,
            two_player=self.two_player,
            rng=rng,
            temperature=temperature,
            add_noise=add_noise,
        )
