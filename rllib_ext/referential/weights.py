"""Speakers and listeners rebuilt from plain tensors and a JSON architecture (``coopmarl infer --weights-only``).

Ray-free (standard library, torch, ``envs``, :mod:`rllib_ext.deploy`,
:mod:`rllib_ext.layers` and :mod:`rllib_ext.sizes`): no TorchScript
program and no pickle from the artefact is loaded, only the tensors of
``modules.<agent>.weights.file`` (safetensors, or an ``.npz`` read with
``allow_pickle=False``) into the network described by
``modules.<agent>.weights.architecture``. :class:`WeightsAgent` is the
inference path of :class:`rllib_ext.referential.modules.CommModule` (the
pieces :class:`rllib_ext.referential.export.FlatCommActor` traces) written
again without its RLModule (that module imports Ray), with the same parameter
names and the same function (the export checks it on real images, and so do
the weights-only tests):

* ``trunk``: per entry of ``trunk.channels`` a ``kernel`` x ``kernel`` conv with
  ``padding``, ReLU, a ``pool`` x ``pool`` max-pool; then flatten to
  ``num_features`` (the 28x28 MNIST trunk is unpadded, the 8x8 digits one
  padded by 2: :func:`rllib_ext.referential.modules.conv_trunk`);
* the head input: the parts named in ``head_input`` concatenated in that order
  (``features`` and the program inputs but ``image``: ``partner`` ``[N]``,
  ``message`` ``[|M|]``, ``message_received`` ``[1]``);
* ``heads``: ``heads`` copies of ``Linear + ReLU`` per ``head_hidden`` width, then
  ``Linear -> num_actions`` logits; ``head_select: partner_offset`` (multi-head,
  thesis 5.2.2) keeps for row ``b`` head ``(argmax(partner_b) - self_index) mod
  num_partners``, ``single`` the one head.

Shapes: the program's inputs in ``inputs`` order (``image [B, 1, H, W]``, then
``message [B, |M|]``, ``message_received [B, 1]`` for a listener, ``partner
[B, N]`` in the carousel) -> ``logits [B, num_actions]``, as the TorchScript artefact.

:func:`load_agent` builds the network on torch's ``meta`` device, checks every
tensor's name, shape and dtype against it (:func:`rllib_ext.deploy.fit_tensors`)
and only then takes the file's tensors as its parameters, so an architecture
edited to absurd sizes allocates nothing.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from torch import nn

from envs.common.config import ConfigError
from rllib_ext.deploy import ARTEFACT_FILE, arch_int, check_rebuilt, fit_tensors, load_tensors
from rllib_ext.layers import mlp
from rllib_ext.sizes import MAX_LAYERS, MAX_WIDTH

#: ``weights.architecture.kind`` of this network.
KIND = "referential-agent"
#: Largest image side (pixels) an architecture may declare.
MAX_IMAGE_SIDE = 4096
#: Largest conv kernel, padding or pool size.
MAX_KERNEL = 64
#: The inputs a program may take besides ``image`` (widths ``num_messages``, 1 and ``num_partners``).
OTHER_INPUTS = ("message", "message_received", "partner")
#: ``head_select`` rules: one head, or one head per partner chosen by the partner id.
HEAD_SELECT = ("single", "partner_offset")


def head_input_order(role: str, num_partners: int) -> list[str]:
    """What :meth:`CommModule.head_inputs <rllib_ext.referential.modules.CommModule.head_inputs>`
    concatenates, in its order (features, the partner id, then the listener's message)."""
    order = ["features"] + (["partner"] if num_partners else [])
    return order + (["message", "message_received"] if role == "listener" else [])


def architecture(actor: nn.Module, role: str, inputs: Sequence[str]) -> dict[str, Any]:
    """The JSON architecture of an inference-only speaker or listener (``actor``: the
    :class:`~rllib_ext.referential.modules.CommModule`) whose program takes ``inputs``.
    RuntimeError when the module is not one this file rebuilds."""
    convs = [m for m in actor.trunk if isinstance(m, nn.Conv2d)]
    pools = [m for m in actor.trunk if isinstance(m, nn.MaxPool2d)]
    first = actor.heads[0]
    linears = [m for m in first if isinstance(m, nn.Linear)]
    if not convs or len(pools) != len(convs) or len(actor.trunk) != 3 * len(convs) + 1 or len(linears) < 2:
        raise RuntimeError(f"architecture: unexpected layout (trunk {len(actor.trunk)} layers, head {len(first)})")

    def size(x: Any) -> int:
        return int(x[0] if isinstance(x, tuple) else x)

    arch: dict[str, Any] = {
        "kind": KIND,
        "role": role,
        "inputs": list(inputs),
        "image_shape": [int(s) for s in actor.image_shape],
        "trunk": {
            "channels": [int(c.out_channels) for c in convs],
            "kernel": size(convs[0].kernel_size),
            "padding": size(convs[0].padding),
            "pool": size(pools[0].kernel_size),
        },
        "num_features": int(actor.num_features),
        "num_messages": int(actor.num_messages),
        "num_partners": int(actor.num_partners),
        "head_input": head_input_order(role, int(actor.num_partners)),
        "head_hidden": [int(m.out_features) for m in linears[:-1]],
        "num_actions": int(linears[-1].out_features),
        "heads": len(actor.heads),
        "head_select": "partner_offset" if len(actor.heads) > 1 else "single",
        "self_index": int(actor.self_index),
    }
    # the rebuilt network must hold exactly the exported tensors (checked here, at export, not first at infer)
    with torch.device("meta"):
        rebuilt = WeightsAgent(arch, "architecture")
    check_rebuilt(actor, rebuilt)
    return arch


_int = arch_int


def _ints(arch: Mapping[str, Any], key: str, where: str, length: tuple[int, int], bounds: tuple[int, int]) -> list[int]:
    value = arch.get(key)
    if (
        not isinstance(value, list)
        or not length[0] <= len(value) <= length[1]
        or not all(isinstance(v, int) and not isinstance(v, bool) and bounds[0] <= v <= bounds[1] for v in value)
    ):
        raise ConfigError(
            f"{where}.{key}: expected a list of {length[0]} to {length[1]} integers in [{bounds[0]}, {bounds[1]}], "
            f"got {value!r}"
        )
    return value


def _names(arch: Mapping[str, Any], key: str, where: str, allowed: set[str]) -> list[str]:
    value = arch.get(key)
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value) or len(set(value)) != len(value):
        raise ConfigError(f"{where}.{key}: expected a list of distinct names, got {value!r}")
    unknown = [v for v in value if v not in allowed]
    if unknown:
        raise ConfigError(f"{where}.{key}: unknown name {unknown[0]!r} (known: {sorted(allowed)})")
    return value


class WeightsAgent(nn.Module):
    """One speaker or listener built from ``architecture`` alone (no RLlib, no TorchScript).

    Every field is checked; a bad one is a ConfigError naming ``where.<field>``."""

    def __init__(self, arch: Mapping[str, Any], where: str = "weights.architecture"):
        super().__init__()
        if not isinstance(arch, Mapping):
            raise ConfigError(f"{where}: expected a mapping, got {type(arch).__name__}")
        if arch.get("kind") != KIND:
            raise ConfigError(f"{where}.kind: {arch.get('kind')!r} is not {KIND!r}")
        self.role = arch.get("role")
        if self.role not in ("speaker", "listener"):
            raise ConfigError(f"{where}.role: {self.role!r} is not 'speaker' or 'listener'")
        self.inputs = _names(arch, "inputs", where, {"image", *OTHER_INPUTS})
        if self.inputs[:1] != ["image"]:
            raise ConfigError(f"{where}.inputs: {self.inputs!r} must start with 'image'")
        has_message = {"message", "message_received"} & set(self.inputs)
        if (self.role == "listener") != bool(has_message) or len(has_message) == 1:
            raise ConfigError(
                f"{where}.inputs: {self.inputs!r}: a listener reads 'message' and 'message_received', "
                f"a speaker neither (role: {self.role!r})"
            )
        shape = _ints(arch, "image_shape", where, (3, 3), (1, MAX_IMAGE_SIDE))
        if shape[0] != 1:
            raise ConfigError(f"{where}.image_shape: {shape!r} is not [1, H, W]")
        self.image_shape = tuple(shape)
        self.num_messages = _int(arch, "num_messages", where, 1, MAX_WIDTH)
        self.num_partners = _int(arch, "num_partners", where, 0, MAX_WIDTH)
        if ("partner" in self.inputs) != (self.num_partners > 0):
            raise ConfigError(
                f"{where}.inputs: {self.inputs!r} with num_partners {self.num_partners}: "
                f"the partner id is an input exactly when num_partners > 0"
            )

        trunk = arch.get("trunk")
        if not isinstance(trunk, Mapping):
            raise ConfigError(f"{where}.trunk: expected a mapping, got {trunk!r}")
        channels = _ints(trunk, "channels", f"{where}.trunk", (1, MAX_LAYERS), (1, MAX_WIDTH))
        kernel = _int(trunk, "kernel", f"{where}.trunk", 1, MAX_KERNEL)
        padding = _int(trunk, "padding", f"{where}.trunk", 0, MAX_KERNEL)
        pool = _int(trunk, "pool", f"{where}.trunk", 1, MAX_KERNEL)
        layers: list[nn.Module] = []
        c_in, (h, w) = 1, shape[1:]
        for c in channels:
            layers += [nn.Conv2d(c_in, c, kernel, padding=padding), nn.ReLU(), nn.MaxPool2d(pool)]
            c_in, h, w = c, (h + 2 * padding - kernel + 1) // pool, (w + 2 * padding - kernel + 1) // pool
            if h < 1 or w < 1:
                raise ConfigError(f"{where}.trunk: shrinks the {shape[1]}x{shape[2]} image to nothing")
        self.trunk = nn.Sequential(*layers, nn.Flatten())
        features = c_in * h * w
        if arch.get("num_features") != features:
            raise ConfigError(
                f"{where}.num_features: {arch.get('num_features')!r}, but the trunk gives {c_in} x {h} x {w} = {features}"
            )

        self.head_input = _names(arch, "head_input", where, {"features", *OTHER_INPUTS})
        if sorted(self.head_input) != sorted(["features", *self.inputs[1:]]):
            raise ConfigError(
                f"{where}.head_input: {self.head_input!r} must name 'features' and every input but 'image' once"
            )
        widths = {"features": features, "message_received": 1}
        widths |= {"message": self.num_messages, "partner": self.num_partners}
        in_dim = sum(widths[name] for name in self.head_input)
        hidden = _ints(arch, "head_hidden", where, (1, MAX_LAYERS), (1, MAX_WIDTH))
        self.num_actions = _int(arch, "num_actions", where, 1, MAX_WIDTH)
        num_heads = _int(arch, "heads", where, 1, MAX_WIDTH)
        self.self_index = _int(arch, "self_index", where, 0, max(self.num_partners, 1) - 1)
        self.head_select = arch.get("head_select")
        if self.head_select not in HEAD_SELECT:
            raise ConfigError(f"{where}.head_select: {self.head_select!r} is not one of {list(HEAD_SELECT)}")
        if (self.head_select == "single") != (num_heads == 1) or (
            self.head_select == "partner_offset" and num_heads != self.num_partners
        ):
            raise ConfigError(
                f"{where}.heads: {num_heads} with head_select {self.head_select!r} and num_partners "
                f"{self.num_partners} (single: 1 head; partner_offset: one head per partner)"
            )
        # the module's head: Linear + ReLU per hidden width, then the output layer (same parameter names)
        self.heads = nn.ModuleList(
            nn.Sequential(*mlp([in_dim, *hidden]), nn.Linear(hidden[-1], self.num_actions)) for _ in range(num_heads)
        )

    def forward(self, *tensors: torch.Tensor) -> torch.Tensor:
        obs = dict(zip(self.inputs, tensors))
        parts = {"features": self.trunk(obs["image"]), **obs}
        x = torch.cat([parts[name] for name in self.head_input], -1)
        if len(self.heads) == 1:
            return self.heads[0](x)
        # as FlatCommActor: every head on every row, row b keeps head (argmax(partner) - self_index) mod N
        every = torch.stack([h(x) for h in self.heads], 1)  # [B, heads, A]
        index = (obs["partner"].argmax(-1) - self.self_index) % self.num_partners
        return every.gather(1, index.view(-1, 1, 1).expand(-1, 1, every.shape[-1])).squeeze(1)


def check_layout(agent: WeightsAgent, spec: Mapping[str, Any], meta: Mapping[str, Any], where: str) -> None:
    """ConfigError naming the architecture field that does not fit what the games feed the agent
    (``modules.<id>.inputs`` and ``role``; ``image_shape``, ``num_messages``, ``num_actions`` and the
    carousel's pairs in ``policy.json``)."""
    listener = agent.role == "listener"
    carousel = meta.get("env", {}).get("name") == "carousel"
    pairs = len(meta.get("speakers", [])) if carousel else 0
    for field, got, want, rule in (
        ("role", agent.role, spec.get("role"), "modules.<id>.role"),
        ("inputs", agent.inputs, spec.get("inputs"), "modules.<id>.inputs"),
        ("image_shape", list(agent.image_shape), meta.get("image_shape"), "image_shape"),
        ("num_messages", agent.num_messages, meta.get("num_messages"), "num_messages"),
        (
            "num_actions",
            agent.num_actions,
            meta.get("num_actions" if listener else "num_messages"),
            "num_actions" if listener else "num_messages",
        ),
        ("num_partners", agent.num_partners, pairs, "the carousel's pairs (0 for the referential game)"),
    ):
        if got != want:
            raise ConfigError(f"{where}.{field}: {got!r}, but the artefact gives {rule} = {want!r}")


def load_agent(
    out_dir: str | Path, spec: Mapping[str, Any], module_id: str, meta: Mapping[str, Any] | None = None
) -> WeightsAgent:
    """The speaker or listener of ``modules.<module_id>`` of an artefact, from its plain tensors (eval mode,
    no grad). ConfigError naming the field for a missing or malformed architecture, one that does not fit
    the artefact's ``meta`` (its ``policy.json``, when given) and tensors whose names, shapes or dtypes
    are not the architecture's."""
    where = f"{Path(out_dir) / ARTEFACT_FILE}: modules[{module_id!r}].weights"
    weights = spec.get("weights")
    if not isinstance(weights, dict) or not isinstance(weights.get("architecture"), dict):
        raise ConfigError(f"{where}: missing (this artefact has no plain-tensor weights)")
    with torch.device("meta"):  # shapes only: nothing is allocated before the tensors are checked
        agent = WeightsAgent(weights["architecture"], f"{where}.architecture")
    if meta is not None:
        check_layout(agent, spec, meta, f"{where}.architecture")
    tensors = load_tensors(out_dir, weights, where)
    state = fit_tensors(tensors, agent.state_dict(), where)
    agent.load_state_dict(state, strict=True, assign=True)
    agent.requires_grad_(False)
    return agent.eval()
