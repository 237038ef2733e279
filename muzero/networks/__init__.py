"""Networks: representation h, dynamics g, prediction f, and the value/reward support."""

from muzero.networks.heads import ScalarHead
from muzero.networks.network import MuZeroNetwork, NetworkOutput, scale_hidden_state

__all__ = ["MuZeroNetwork", "NetworkOutput", "ScalarHead", "scale_hidden_state"]
