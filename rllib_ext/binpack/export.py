"""The bin-packing wing's ``export`` hook: the whole policy-value network as TorchScript (+ ONNX) and plain tensors.

The artefact holds :class:`~rllib_ext.binpack.network.PolicyValueNet`, traced
with ``torch.jit.trace`` on its flat signature ``(observations, action_mask)
-> (logits, value)``. The value head is exported on purpose: it is part of the
acting policy, because the search that chooses every move values its leaves
with it (thesis 3.1.2). The rule "no critic in the artefact" is about
learner-only parts; this module has none (the EnvRunners hold the same network
as the Learner), which :func:`rllib_ext.export.actor_only` confirms by
dropping nothing. The same network is also written as plain tensors
(:func:`rllib_ext.export.save_weights`) with its JSON architecture
(:func:`rllib_ext.binpack.weights.architecture`) in
``modules.default_policy.weights``: what ``coopmarl infer --weights-only``
loads, running no code from the artefact.

``policy.json`` also carries what ``coopmarl infer`` needs to replay
``coopmarl evaluate`` without the checkpoint: the simulator config, the
evaluation search (simulations, ``c_puct``, keep-best, playout mix, terminal
value) and, when that terminal value is ``ranked``, the checkpoint's
Ranked-Reward buffer (:class:`rllib_ext.binpack.policy.EvaluationSearch`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from envs.binpack import BinPackCore
from envs.common.config import to_mapping
from rllib_ext.binpack.algorithm import load_ranked_reward
from rllib_ext.binpack.config import AlphaZeroSection
from rllib_ext.binpack.evaluation import MODULE_ID, load_policy_value
from rllib_ext.binpack.network import network_options
from rllib_ext.binpack.policy import MODES, EvaluationSearch
from rllib_ext.binpack.weights import architecture
from rllib_ext.export import actor_only, maybe_onnx, save_torchscript, save_weights, space_json

INPUTS = ["observations", "action_mask"]
OUTPUTS = ["logits", "value"]


def export(checkpoint: str | Path, experiment, out: Path, onnx: bool | None = None) -> dict[str, Any]:
    """The ``export`` hook: write the policy-value network into ``out``; returns the domain part of ``policy.json``."""
    module = load_policy_value(checkpoint)
    actor = actor_only(module)  # inference_only=True: identical here (no learner-only parts)
    net = actor.net.eval()
    section: AlphaZeroSection = experiment.sections["algorithm"]
    search = EvaluationSearch.from_section(section, load_ranked_reward(checkpoint, section))

    env_config = experiment.env.config
    core = BinPackCore(env_config)
    core.reset(0)
    example = (
        torch.from_numpy(core.observation()[None]),
        torch.from_numpy(core.action_mask().astype(np.float32)[None]),
    )
    ts_name = f"{MODULE_ID}.pt"
    save_torchscript(net, example, out / ts_name)
    onnx_name = None
    if onnx is not False:
        onnx_name = maybe_onnx(net, example, INPUTS, OUTPUTS, out / f"{MODULE_ID}.onnx", required=bool(onnx))

    shape = [env_config.num_items + 1, env_config.bin_height, env_config.bin_width]
    # the same network as plain tensors + its architecture: `coopmarl infer --weights-only` runs no artefact code
    weights = save_weights(net, out / MODULE_ID)
    weights["architecture"] = architecture(net, shape)
    return {
        "env": {"name": experiment.env.name, "config": to_mapping(env_config)},
        "agents": ["default_agent"],
        "agent_to_module": {"default_agent": MODULE_ID},
        "modules": {
            MODULE_ID: {
                "torchscript": ts_name,
                "onnx": onnx_name,
                "weights": weights,
                "inputs": INPUTS,
                "outputs": OUTPUTS,
                "observation_space": space_json(actor.observation_space),
                "action_space": space_json(actor.action_space),
                "network": {
                    "in_planes": shape[0],
                    "height": shape[1],
                    "width": shape[2],
                    **{
                        k: (list(v) if isinstance(v, tuple) else v)
                        for k, v in network_options(actor.model_config).items()
                    },
                },
                "parameters": int(sum(p.numel() for p in net.parameters())),
                "parameter_names": [name for name, _ in net.named_parameters()],
            }
        },
        "learner_only": {
            "parts": [],
            "detail": "none: the value head is part of the acting policy (the search values every new leaf "
            "with it), and the EnvRunners hold the same network as the Learner, so the artefact "
            "is the whole PolicyValueNet (trunk, fc, policy and value heads)",
        },
        "observation_preprocessing": {
            "type": "none",
            "detail": f"observations [B, {shape[0]}, {shape[1]}, {shape[2]}] float32 are "
            "envs.binpack.BinPackCore.observation() (the bin plane, then one plane per unplaced item "
            "at the bottom-left); action_mask [B, A] is BinPackCore.action_mask() as float32 (0/1); "
            "logits are already masked (an illegal action's logit is finfo(float32).min lower)",
        },
        "infer_modes": list(MODES),
        "action_selection": {
            "mode": MODES[0],
            "modes": {
                "search": "the coopmarl evaluate search: PUCT guided by softmax(logits) and value, settings "
                "below, most-visited move (coopmarl infer --mode search)",
                "network": "the network alone: argmax of the masked logits, no search "
                "(coopmarl evaluate's policy_head; coopmarl infer --mode network)",
            },
            "search": search.to_json(),
        },
    }
