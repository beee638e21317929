"""The policy-value network f_theta(s) = (pi, v) of thesis 3.1.2 and its RLModule.

:class:`PolicyValueNet` is a plain ``nn.Module`` with a flat signature,
``forward(observations, action_mask) -> (logits, value)``, so it can be
scripted or traced on its own (``coopmarl export``):

* trunk: an IMPALA-style ResNet (the authors' code): per stage a 3x3 conv,
  a 3x3 max-pool with stride 2, then ``blocks_per_stage`` residual blocks
  ``x + conv(relu(conv(relu(x))))``; then ReLU, flatten, FC ``hidden`` + ReLU;
* policy head: linear -> ``A`` logits, masked with
  :func:`rllib_ext.layers.mask_logits` (an illegal action's softmax
  probability is exactly 0);
* value head: linear -> tanh, v in [-1, 1] (the Ranked-Reward scale of z).

Shapes: ``observations [B, N + 1, C', D']`` (the bin plane and one plane per
item, :meth:`envs.binpack.BinPackCore.observation`), ``action_mask [B, A]``
(0/1), ``logits [B, A]``, ``value [B]``.

:class:`PolicyValueModule` wraps it for RLlib: it reads ``batch["obs"]`` and
``batch["action_mask"]`` and returns ``action_dist_inputs`` (masked logits) and
``vf_preds``. The EnvRunners and the Learner hold the same module; there is no
learner-only part: the value head is part of the actor (the search calls it at
every leaf), so ``coopmarl export`` writes the whole network.

The network's sizes reach the module as its ``model_config``
(:func:`section_model_config` writes it from the algorithm section,
:func:`network_options` reads it back with the section's defaults).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.torch import TorchRLModule
from torch import nn

from rllib_ext.binpack import policy
from rllib_ext.binpack.config import AlphaZeroSection
from rllib_ext.layers import ResidualBlock, mask_logits

MASK_KEY = "action_mask"

#: The section whose field defaults are the network's defaults (one set of defaults).
_DEFAULTS = AlphaZeroSection()


class PolicyValueNet(nn.Module):
    """IMPALA-style ResNet trunk with a masked policy head and a tanh value head."""

    def __init__(
        self,
        in_planes: int,
        height: int,
        width: int,
        num_actions: int,
        channels: tuple[int, ...] = _DEFAULTS.channels,
        blocks_per_stage: int = _DEFAULTS.blocks_per_stage,
        hidden: int = _DEFAULTS.hidden,
    ):
        super().__init__()
        stages: list[nn.Module] = []
        c_in, h, w = in_planes, height, width
        for c in channels:
            stages += [nn.Conv2d(c_in, c, 3, padding=1), nn.MaxPool2d(3, stride=2, padding=1)]
            stages += [ResidualBlock(c) for _ in range(blocks_per_stage)]
            c_in, h, w = c, (h + 1) // 2, (w + 1) // 2
        self.trunk = nn.Sequential(*stages)
        self.fc = nn.Linear(c_in * h * w, hidden)
        self.policy = nn.Linear(hidden, num_actions)
        self.value = nn.Linear(hidden, 1)
        self.num_actions = num_actions

    def forward(self, observations: torch.Tensor, action_mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.relu(self.trunk(observations)).flatten(1)
        x = torch.relu(self.fc(x))
        logits = mask_logits(self.policy(x), action_mask)
        value = torch.tanh(self.value(x)).squeeze(-1)
        return logits, value


def section_model_config(section: AlphaZeroSection) -> dict[str, Any]:
    """The module's ``model_config`` for an algorithm section (written by the wing's ``build`` hook)."""
    return {"channels": list(section.channels), "blocks_per_stage": section.blocks_per_stage, "hidden": section.hidden}


def network_options(config: dict[str, Any] | None) -> dict[str, Any]:
    """The network fields of a module's ``model_config``, read back; a missing one takes the
    :class:`~rllib_ext.binpack.config.AlphaZeroSection` default (the only set of defaults)."""
    config = config or {}
    return {
        "channels": tuple(int(c) for c in config.get("channels", _DEFAULTS.channels)),
        "blocks_per_stage": int(config.get("blocks_per_stage", _DEFAULTS.blocks_per_stage)),
        "hidden": int(config.get("hidden", _DEFAULTS.hidden)),
    }


def net_kwargs(observation_space, action_space, model_config: dict[str, Any] | None) -> dict[str, Any]:
    """PolicyValueNet arguments from the env's spaces and the module's model_config."""
    planes = observation_space["observations"] if hasattr(observation_space, "spaces") else observation_space
    in_planes, height, width = planes.shape
    return {
        "in_planes": int(in_planes),
        "height": int(height),
        "width": int(width),
        "num_actions": int(action_space.n),
        **network_options(model_config),
    }


class PolicyValueModule(TorchRLModule):
    """RLModule around :class:`PolicyValueNet` (attribute ``net``; export that attribute)."""

    def setup(self) -> None:
        self.net = PolicyValueNet(**net_kwargs(self.observation_space, self.action_space, self.model_config))

    def _forward(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        logits, value = self.net(batch[Columns.OBS], batch[MASK_KEY])
        return {Columns.ACTION_DIST_INPUTS: logits, Columns.VF_PREDS: value}

    def predict(self, observations: np.ndarray, action_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Priors ``[B, A]`` (softmax of the masked logits) and values ``[B]`` for numpy inputs."""
        return policy.predict(self.net, observations, action_mask)
