"""Network pieces shared by the wings: plain MLPs, a residual conv block, graph propagation and the one
action-masking rule.

Masking (thesis 3.1.1, 4.5.2; docs/architecture.md): ``masked = logits +
clamp(log(mask), min=MASK_LOGIT)``. A masked action's logit sits
``finfo(float32).min`` below every legal one, so its softmax probability is
exactly 0 while logits, log-probabilities and entropies stay finite (no
``-inf``, no NaN from ``0 * -inf``).
"""

from __future__ import annotations

import torch
from torch import nn

#: The logit offset of a masked action: the smallest float32.
MASK_LOGIT = torch.finfo(torch.float32).min


def mlp(sizes: list[int]) -> nn.Sequential:
    """Linear + ReLU layers of the given widths (``sizes[0]`` inputs, one ReLU after every layer)."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers += [nn.Linear(sizes[i], sizes[i + 1]), nn.ReLU()]
    return nn.Sequential(*layers)


class ResidualBlock(nn.Module):
    """``x + conv1(relu(conv0(relu(x))))`` with 3x3 convolutions that keep the channels (IMPALA-style)."""

    def __init__(self, channels: int):
        super().__init__()
        self.conv0 = nn.Conv2d(channels, channels, 3, padding=1)
        self.conv1 = nn.Conv2d(channels, channels, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.conv1(torch.relu(self.conv0(torch.relu(x))))


def mask_logits(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``logits + log(mask)`` with ``log 0`` clamped to :data:`MASK_LOGIT` (zero probability, no NaN).

    For a 0/1 mask that is ``logits`` where the mask is 1 and ``logits + MASK_LOGIT`` where it is 0,
    computed so (no ``log`` over the whole ``[B, A]`` mask: it was a measurable part of the
    warehouse learner's time); the gradient with respect to ``logits`` is 1 everywhere either way.
    """
    return torch.where(mask > 0, logits, logits + MASK_LOGIT)


def graph_propagate(x: torch.Tensor, edge_index: torch.Tensor) -> torch.Tensor:
    """One GCN propagation ``D^-1/2 (A + I) D^-1/2 x`` over the nodes axis of ``x [..., N, D]``.

    ``edge_index [2, E]`` (int64, row 0 sources, row 1 targets, no self loops; list both directions for
    an undirected graph) is an input, not a parameter: the same weights run on a graph of any size.
    ``deg_i = 1 + in-degree(i)``, the normalisation of ``torch_geometric``'s ``gcn_norm`` with self loops.
    Only tensor operations (no Python loop over nodes or edges), so ``torch.jit.trace`` keeps N and E
    dynamic.
    """
    src, dst = edge_index[0], edge_index[1]
    deg = torch.ones_like(x[..., 0]).index_add(-1, dst, torch.ones_like(x[..., src, 0]))  # [..., N]
    norm = deg.rsqrt()
    weight = (norm[..., src] * norm[..., dst]).unsqueeze(-1)  # [..., E, 1]
    out = x * (norm * norm).unsqueeze(-1)  # the self loop
    return out.index_add(-2, dst, x[..., src, :] * weight)
