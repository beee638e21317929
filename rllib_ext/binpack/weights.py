"""The bin-packing policy-value network rebuilt from plain tensors and a JSON architecture
(``coopmarl infer --weights-only``).

Ray-free (standard library, numpy, torch, ``envs`` and :mod:`rllib_ext.layers`):
no TorchScript program and no pickle from the artefact is loaded, only the
tensors of ``modules.default_policy.weights.file`` (safetensors, or an ``.npz``
read with ``allow_pickle=False``) into the network described by
``modules.default_policy.weights.architecture``. :class:`WeightsNetwork` is
:class:`rllib_ext.binpack.network.PolicyValueNet` written again without its
RLModule (that module imports Ray), with the same parameter names and the same
function (the weights-only tests compare it with the TorchScript program):

* trunk: per stage (``channels``) a 3x3 conv, a 3x3 max-pool with stride 2, then
  ``blocks_per_stage`` residual blocks ``x + conv1(relu(conv0(relu(x))))``;
  then ReLU, flatten, ``fc`` (``hidden``) + ReLU;
* ``policy``: linear -> ``num_actions`` logits masked with :func:`rllib_ext.layers.mask_logits`;
* ``value``: linear -> tanh.

Shapes: ``observations [B, in_planes, height, width]``, ``action_mask [B, num_actions]``
-> ``logits [B, num_actions]``, ``value [B]``, as the TorchScript artefact.

:func:`load_network` builds the network on torch's ``meta`` device, checks every
tensor's name, shape and dtype against it and only then takes the file's tensors
as its parameters, so an architecture edited to absurd sizes allocates nothing.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from torch import nn

from envs.binpack.config import MAX_BIN_SIDE, MAX_ITEMS
from envs.common.config import ConfigError
from rllib_ext.deploy import ARTEFACT_FILE, arch_int, check_rebuilt, fit_tensors, load_tensors
from rllib_ext.layers import ResidualBlock, mask_logits
from rllib_ext.sizes import MAX_LAYERS, MAX_WIDTH

#: ``weights.architecture.kind`` of this network.
KIND = "binpack-policy-value"
#: Most residual blocks per stage (``algorithm.blocks_per_stage``).
MAX_BLOCKS = 64


def _stage_out(side: int) -> int:
    """A side after one stage's 3x3 max-pool with stride 2 and padding 1."""
    return (side + 1) // 2


def architecture(network: nn.Module, observation_shape: Sequence[int]) -> dict[str, Any]:
    """The JSON architecture of a :class:`~rllib_ext.binpack.network.PolicyValueNet` whose
    observations are ``observation_shape = [in_planes, height, width]`` (the network itself does not
    keep its input's height and width). RuntimeError when the network is not one this module rebuilds."""
    in_planes, height, width = (int(s) for s in observation_shape)
    convs = [m for m in network.trunk if isinstance(m, nn.Conv2d)]
    stages = len(convs)
    if not stages or len(network.trunk) % stages:
        raise RuntimeError(f"architecture: unexpected trunk layout ({len(network.trunk)} layers)")
    arch: dict[str, Any] = {
        "kind": KIND,
        "in_planes": in_planes,
        "height": height,
        "width": width,
        "channels": [int(c.out_channels) for c in convs],
        "blocks_per_stage": len(network.trunk) // stages - 2,
        "hidden": int(network.fc.out_features),
        "num_actions": int(network.policy.out_features),
    }
    # the rebuilt network must hold exactly the exported tensors (checked here, at export, not first at infer)
    with torch.device("meta"):
        rebuilt = WeightsNetwork(arch, "architecture")
    check_rebuilt(network, rebuilt)
    return arch


_int = arch_int


class WeightsNetwork(nn.Module):
    """The policy-value network built from ``architecture`` alone (no RLlib, no TorchScript).

    Every field is checked; a bad one is a ConfigError naming ``where.<field>``."""

    def __init__(self, arch: Mapping[str, Any], where: str = "weights.architecture"):
        super().__init__()
        if not isinstance(arch, Mapping):
            raise ConfigError(f"{where}: expected a mapping, got {type(arch).__name__}")
        if arch.get("kind") != KIND:
            raise ConfigError(f"{where}.kind: {arch.get('kind')!r} is not {KIND!r}")
        self.in_planes = _int(arch, "in_planes", where, 2, MAX_ITEMS + 1)
        self.height = _int(arch, "height", where, 1, MAX_BIN_SIDE)
        self.width = _int(arch, "width", where, 1, MAX_BIN_SIDE)
        channels = arch.get("channels")
        if (
            not isinstance(channels, list)
            or not 1 <= len(channels) <= MAX_LAYERS
            or not all(isinstance(c, int) and not isinstance(c, bool) and 1 <= c <= MAX_WIDTH for c in channels)
        ):
            raise ConfigError(
                f"{where}.channels: expected a list of 1 to {MAX_LAYERS} channel counts in [1, {MAX_WIDTH}], "
                f"got {channels!r}"
            )
        blocks = _int(arch, "blocks_per_stage", where, 0, MAX_BLOCKS)
        hidden = _int(arch, "hidden", where, 1, MAX_WIDTH)
        self.num_actions = _int(arch, "num_actions", where, 1, MAX_ITEMS * MAX_BIN_SIDE)
        stages: list[nn.Module] = []
        c_in, h, w = self.in_planes, self.height, self.width
        for c in channels:
            stages += [nn.Conv2d(c_in, c, 3, padding=1), nn.MaxPool2d(3, stride=2, padding=1)]
            stages += [ResidualBlock(c) for _ in range(blocks)]
            c_in, h, w = c, _stage_out(h), _stage_out(w)
        self.trunk = nn.Sequential(*stages)
        self.fc = nn.Linear(c_in * h * w, hidden)
        self.policy = nn.Linear(hidden, self.num_actions)
        self.value = nn.Linear(hidden, 1)

    def forward(self, observations: torch.Tensor, action_mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.relu(self.trunk(observations)).flatten(1)
        x = torch.relu(self.fc(x))
        logits = mask_logits(self.policy(x), action_mask)
        value = torch.tanh(self.value(x)).squeeze(-1)
        return logits, value


def check_layout(network: WeightsNetwork, env_config: Mapping[str, Any], where: str) -> None:
    """ConfigError naming the architecture field that does not fit the artefact's simulator config
    (observations ``[num_items + 1, bin_height, bin_width]``, ``num_items * bin_width`` actions)."""
    sizes: dict[str, int] = {}
    for key in ("num_items", "bin_height", "bin_width"):
        value = env_config.get(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: env.config.{key} is {value!r}, not an integer")
        sizes[key] = value
    n, height, width = sizes["num_items"], sizes["bin_height"], sizes["bin_width"]
    for field, got, want, rule in (
        ("in_planes", network.in_planes, n + 1, "num_items + 1"),
        ("height", network.height, height, "bin_height"),
        ("width", network.width, width, "bin_width"),
        ("num_actions", network.num_actions, n * width, "num_items * bin_width"),
    ):
        if got != want:
            raise ConfigError(f"{where}.{field}: {got}, but the artefact's env.config gives {rule} = {want}")


def load_network(
    out_dir: str | Path, spec: Mapping[str, Any], module_id: str, env_config: Mapping[str, Any] | None = None
) -> WeightsNetwork:
    """The network of ``modules.<module_id>`` of an artefact, from its plain tensors (eval mode, no grad).

    ConfigError naming the field for a missing or malformed architecture, an architecture that does not
    fit ``env_config`` (the artefact's simulator config, when given) and tensors whose names, shapes or
    dtypes are not the architecture's."""
    where = f"{Path(out_dir) / ARTEFACT_FILE}: modules[{module_id!r}].weights"
    weights = spec.get("weights")
    if not isinstance(weights, dict) or not isinstance(weights.get("architecture"), dict):
        raise ConfigError(f"{where}: missing (this artefact has no plain-tensor weights)")
    with torch.device("meta"):  # shapes only: nothing is allocated before the tensors are checked
        network = WeightsNetwork(weights["architecture"], f"{where}.architecture")
    if env_config is not None:
        check_layout(network, env_config, f"{where}.architecture")
    tensors = load_tensors(out_dir, weights, where)
    expected = network.state_dict()
    state = fit_tensors(tensors, expected, where)
    network.load_state_dict(state, strict=True, assign=True)
    network.requires_grad_(False)
    return network.eval()
