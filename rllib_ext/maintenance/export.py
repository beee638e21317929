"""The maintenance wing's ``export`` hook: the shared actor as TorchScript (+ ONNX), and as plain tensors.

The TorchScript program is produced by ``torch.jit.trace`` of the RLModule's
own ``_forward`` (the very code ``forward_inference`` runs), so the artefact
computes what the trained actor computes; the export tests check equal greedy
actions, including the LSTM state carried across steps. The plain-tensor copy
(:func:`rllib_ext.export.save_weights` + the JSON architecture of
:mod:`rllib_ext.maintenance.weights`) is what ``coopmarl infer --weights-only`` loads.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from ray.rllib.core.columns import Columns
from torch import nn

from envs.common.config import ConfigError, to_mapping
from envs.maintenance import MaintenanceCore, agent_ids, stacked_observations
from rllib_ext.checkpoints import load_module
from rllib_ext.export import actor_only, maybe_onnx, save_torchscript, save_weights, space_json
from rllib_ext.maintenance.builder import SHARED_MODULE
from rllib_ext.maintenance.config import read_model_config
from rllib_ext.maintenance.weights import architecture

MODULE_ID = SHARED_MODULE


class FlatActor(nn.Module):
    """``(obs[, state][, h, c]) -> logits[, h, c]`` around an RLModule's ``_forward``.

    ``obs [B, F]``; ``state [B, N, F]`` (communicating actor only); ``h, c
    [B, layers, cell]`` (LSTM only); ``logits [B, A]``. The LSTM runs one time
    step per call. The graph actor is ``(obs [N, F], edge_index [2, E]) -> logits [N, A]``
    (:meth:`MaintenanceActorCritic.graph_logits`, the code its ``_forward`` runs), for any N and E.
    """

    def __init__(self, module: nn.Module, needs_state: bool, recurrent: bool, graph: bool = False):
        super().__init__()
        self.module = module
        self.needs_state = needs_state
        self.recurrent = recurrent
        self.graph = graph

    def forward(self, *inputs: torch.Tensor):
        obs = inputs[0]
        if self.graph:
            return self.module.graph_logits(obs, inputs[1])
        rest = list(inputs[1:])
        state = rest.pop(0) if self.needs_state else None
        if self.recurrent:
            obs_dict = {"obs": obs.unsqueeze(1)}
            if state is not None:
                obs_dict["state"] = state.unsqueeze(1)
            batch = {Columns.OBS: obs_dict, Columns.STATE_IN: {"h": rest[0], "c": rest[1]}}
            out = self.module._forward(batch)
            logits = out[Columns.ACTION_DIST_INPUTS].squeeze(1)
            return logits, out[Columns.STATE_OUT]["h"], out[Columns.STATE_OUT]["c"]
        obs_dict = {"obs": obs}
        if state is not None:
            obs_dict["state"] = state
        return self.module._forward({Columns.OBS: obs_dict})[Columns.ACTION_DIST_INPUTS]


def per_agent_spaces(obs_space, action_space):
    """The spaces of one agent's row: what the artefact's contract states, however the module was trained.

    A per-agent module has them already (``Dict(obs=Box[F], state=...)``, ``Discrete(A)``); the
    vector sampler trains the same actor as a joint module (``Box[N, F]``, ``MultiDiscrete([A] * N)``),
    whose rows are the per-agent observation ``{"obs": Box[F]}`` and action ``Discrete(A)``.
    """
    import gymnasium as gym

    if isinstance(obs_space, gym.spaces.Dict):
        return obs_space, action_space
    row = gym.spaces.Box(low=obs_space.low[0], high=obs_space.high[0], dtype=obs_space.dtype)
    return gym.spaces.Dict({"obs": row}), gym.spaces.Discrete(int(action_space.nvec[0]))


def export(checkpoint: str | Path, experiment, out: Path, onnx: bool | None = None) -> dict[str, Any]:
    """The ``export`` hook: write the shared actor into ``out``; returns the domain part of ``policy.json``."""
    module = load_module(checkpoint)  # "shared", or "default_policy" when trained with training.sampler: vector
    training = experiment.sections.get("training")
    if getattr(training, "agent_view", "per_agent") != "per_agent":
        raise ConfigError(
            f"{checkpoint}: exporting a training.agent_view: {training.agent_view!r} policy is not "
            f"implemented yet (export works for the per-agent view)"
        )
    actor = actor_only(module)
    recurrent = bool(getattr(actor, "use_lstm", False))
    needs_state = getattr(actor, "actor_type", "local") == "comm"
    graph = getattr(actor, "actor_type", "local") == "graph"
    flat = FlatActor(actor, needs_state, recurrent, graph).eval()

    env_config = experiment.env.config
    # trained on a family: the example input (and the agent list) is the family's largest network
    network = env_config.layout_network()
    core = MaintenanceCore(network)
    core.reset(0)
    n = network.num_assets
    # the per-agent layout the trained view hands the actor, stacked over agents
    layout = stacked_observations(torch.from_numpy(np.array(core.obs, dtype=np.float32)), torch.broadcast_to)
    example: list[torch.Tensor] = [layout["obs"]]
    names_in, names_out = ["obs"], ["logits"]
    if needs_state:
        example.append(layout["state"].contiguous())
        names_in.append("state")
    if graph:
        example.append(torch.from_numpy(np.array(core.edge_index, dtype=np.int64)))
        names_in.append("edge_index")
    recurrent_spec = None
    if recurrent:
        init = actor.agent_initial_state()
        layers, cell = init["h"].shape
        example += [torch.zeros(n, layers, cell), torch.zeros(n, layers, cell)]
        names_in += ["h", "c"]
        names_out += ["h", "c"]
        recurrent_spec = {
            "layers": int(layers),
            "cell_size": int(cell),
            "initial": "zeros",
            "layout": "[batch, layers, cell]",
        }
    ts_name = f"{MODULE_ID}.pt"
    save_torchscript(flat, tuple(example), out / ts_name)

    onnx_name = None
    if onnx is not False:
        # the graph actor: any number of nodes (obs, logits axis 0) and edges (edge_index axis 1)
        axes = {"obs": {0: "nodes"}, "edge_index": {1: "edges"}, "logits": {0: "nodes"}} if graph else None
        onnx_name = maybe_onnx(
            flat, tuple(example), names_in, names_out, out / f"{MODULE_ID}.onnx", required=bool(onnx), dynamic_axes=axes
        )
    # the same actor as plain tensors + its architecture: `coopmarl infer --weights-only` runs no artefact code
    weights = save_weights(actor, out / MODULE_ID)
    weights["architecture"] = architecture(actor, read_model_config(actor.model_config).edge_index)

    agents = agent_ids(n)
    obs_space, action_space = per_agent_spaces(actor.observation_space, actor.action_space)
    params = sum(p.numel() for p in actor.parameters())
    meta = {
        "env": {"name": experiment.env.name, "config": to_mapping(env_config)},
        "agents": agents,
        "agent_to_module": {a: MODULE_ID for a in agents},
        "observation": space_json(obs_space["obs"]),
        "modules": {
            MODULE_ID: {
                "torchscript": ts_name,
                "onnx": onnx_name,
                "weights": weights,
                "inputs": names_in,
                "outputs": names_out,
                "observation_space": space_json(obs_space),
                "action_space": space_json(action_space),
                "reads": ["obs", "state"] if needs_state else ["obs", "graph"] if graph else ["obs"],
                "recurrent": recurrent_spec,
                "actor": getattr(actor, "actor_type", "local"),
                # the model section the actor was built from (rllib_ext.maintenance.config)
                "model_config": to_mapping(read_model_config(actor.model_config).model),
                "parameters": int(params),
                "parameter_names": [name for name, _ in actor.named_parameters()],
            }
        },
        "observation_preprocessing": {
            "type": "none",
            "detail": "the actor reads the agent's local observation vector exactly as the simulator emits it "
            "(envs.maintenance core.obs row i for agent asset_i: noisy condition readings, operational "
            "status, one-hot asset id); no observation filter or connector state is involved",
        },
        "action_selection": "greedy: argmax of logits (sample from softmax(logits) to explore)",
    }
    return meta
