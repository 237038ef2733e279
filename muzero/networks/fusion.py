"""Batch norm folded into the conv before it: the same eval-mode function with fewer ops.

In eval mode a batch norm is a per-channel affine map y = gamma (x - mu) / sqrt(var + eps) + beta,
so after a conv with kernel W and bias b it equals one conv with kernel W * s and bias
(b - mu) * s + beta, where s = gamma / sqrt(var + eps). Self-play spends most of its time in the
network's small convs, and each folded batch norm is one op and one module call fewer.
"""

from __future__ import annotations

import copy

import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval, fuse_conv_bn_weights

from muzero.networks.network import MuZeroNetwork, ResidualBlock


def conv_batch_norm_pairs(network: nn.Module) -> list[tuple[str, str]]:
    """Names of the (Conv2d, BatchNorm2d) pairs in which the norm is applied to the conv's output:
    adjacent children of an nn.Sequential, and the two pairs of each residual block."""
    pairs = []
    for name, module in network.named_modules():
        prefix = f"{name}." if name else ""
        if isinstance(module, ResidualBlock):
            pairs += [(f"{prefix}conv1", f"{prefix}bn1"), (f"{prefix}conv2", f"{prefix}bn2")]
        elif isinstance(module, nn.Sequential):
            for i in range(len(module) - 1):
                if isinstance(module[i], nn.Conv2d) and isinstance(module[i + 1], nn.BatchNorm2d):
                    pairs.append((f"{prefix}{i}", f"{prefix}{i + 1}"))
    return pairs


def _replace(root: nn.Module, name: str, module: nn.Module) -> None:
    parent, _, child = name.rpartition(".")
    setattr(root.get_submodule(parent) if parent else root, child, module)


class FoldedNetwork:
    """An eval-mode copy of a network with its batch norms folded into its convs, which follows
    the source's weights: `refresh()` recomputes them in place (0.8 ms for connect four's net,
    against 20 ms for a fresh copy and about 210 ms for one lockstep move of 128 games)."""

    def __init__(self, source: MuZeroNetwork):
        self.source = source
        # Outside inference mode, so that the copy is made of ordinary tensors wherever it is used.
        with torch.inference_mode(False), torch.no_grad():
            self.network: MuZeroNetwork = copy.deepcopy(source).eval().requires_grad_(False)
            pairs = conv_batch_norm_pairs(self.network)
            for conv_name, norm_name in pairs:
                conv = self.network.get_submodule(conv_name)
                norm = self.network.get_submodule(norm_name)
                _replace(self.network, conv_name, fuse_conv_bn_eval(conv, norm))
                _replace(self.network, norm_name, nn.Identity())
        self._fused = [
            (source.get_submodule(c), source.get_submodule(n), self.network.get_submodule(c))
            for c, n in pairs
        ]
        fused_names = {f"{c}.{p}" for c, _ in pairs for p in ("weight", "bias")}
        source_tensors = {**dict(source.named_parameters()), **dict(source.named_buffers())}
        self._copies = [
            (source_tensors[name], tensor)
            for name, tensor in [*self.network.named_parameters(), *self.network.named_buffers()]
            if name not in fused_names
        ]

    def refresh(self) -> MuZeroNetwork:
        """Bring the folded copy up to the source's current weights and batch statistics."""
        with torch.no_grad():
            for source, target in self._copies:
                target.copy_(source)
            for conv, norm, fused in self._fused:
                weight, bias = fuse_conv_bn_weights(
                    conv.weight,
                    conv.bias,
                    norm.running_mean,
                    norm.running_var,
                    norm.eps,
                    norm.weight,
                    norm.bias,
                )
                fused.weight.copy_(weight)
                fused.bias.copy_(bias)
        return self.network
