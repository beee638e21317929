"""The warehouse wing's ``export`` hook: the manager (HSNAC) and both worker actors as TorchScript (+ ONNX).

Each module is rebuilt actor-only (:func:`rllib_ext.export.actor_only`: the
critics are never constructed) and traced through its own ``_forward`` (the
code ``forward_inference`` runs) behind a flat wrapper whose inputs are the
entries of the agent's observation dict that the actor reads, in the order
listed in ``policy.json`` (``modules.<id>.inputs``):

* workers (``agv``, ``picker``): ``observations [B, F]``, ``action_mask [B, A]``
  (int8), ``distance [B, A]``, and ``action_features [B, A, 8]`` when the
  policy was trained with them; with ``target_layout: legal`` these are over ``L`` slots and
  ``targets [B, L]`` (int64 location ids) comes right after ``observations``;
* ``manager``: ``observations [B, G]``, ``worker [B, W]`` (one-hot: which
  worker's head), ``action_mask [B, S]`` (int8), and ``sector_features [B, S, 18]``.

A ``layout_free`` actor (``modules.<id>.layout_free: true``) reads none of ``observations``,
``targets`` and ``worker``: its inputs are ``action_mask``, ``distance`` and ``action_features``
(workers) or ``action_mask`` and ``sector_features`` (manager), over any number ``A`` of targets or
``S`` of sectors, so the same program runs on any layout (``coopmarl infer`` checks only the
feature widths then).

The output is ``logits [B, A]`` (``[B, L]``: one per slot) with masked actions at ``finfo(float32).min``;
the greedy action is their argmax. ``elapsed`` (SMDP discounting) is read
only by the learner and is not an input. :mod:`rllib_ext.warehouse.deploy`
runs the artefact in :class:`envs.warehouse.hierarchy.WarehouseHierarchy`,
which produces exactly these dicts.

Each actor is also written as plain tensors (:func:`rllib_ext.export.save_weights`:
``<id>.safetensors``, or ``<id>.npz`` without the ``safetensors`` package) with its
JSON architecture (:func:`rllib_ext.warehouse.weights.architecture`) in
``modules.<id>.weights``: what ``coopmarl infer --weights-only`` loads, running no
code from the artefact.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from ray.rllib.core.columns import Columns
from torch import nn

from envs.common.config import ConfigError, to_mapping
from envs.warehouse.hierarchy import WarehouseHierarchy, agent_type
from rllib_ext.checkpoints import load_module, module_ids
from rllib_ext.export import actor_only, maybe_onnx, save_torchscript, save_weights, space_json
from rllib_ext.warehouse.config import hierarchy_config, model_section
from rllib_ext.warehouse.weights import architecture

#: Observation entries an actor may read, in the order of the flat program's inputs.
ACTOR_INPUTS = ("observations", "targets", "worker", "action_mask", "distance", "action_features", "sector_features")
#: The entries whose width the layout sets (numbers of workers, AGVs, order lines, locations): a
#: ``layout_free`` actor reads none of them.
LAYOUT_INPUTS = ("observations", "targets", "worker")


class FlatActor(nn.Module):
    """``(*inputs) -> logits`` around an RLModule's ``_forward``; ``inputs`` named by ``names``."""

    def __init__(self, module: nn.Module, names: list[str]):
        super().__init__()
        self.module = module
        self.names = list(names)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        obs = dict(zip(self.names, inputs))
        return self.module._forward({Columns.OBS: obs})[Columns.ACTION_DIST_INPUTS]


def example_inputs(view: WarehouseHierarchy, module_id: str, names: list[str]) -> tuple[torch.Tensor, ...]:
    """A batch of two real observations of ``module_id``'s agents (first decision points of seed 0)."""
    obs, _ = view.reset(options={"episode_seed": 0})
    rows: list[dict[str, np.ndarray]] = []
    while len(rows) < 2:
        rows += [o for a, o in obs.items() if agent_type(a) == module_id]
        if len(rows) >= 2:
            break
        obs, _, term, trunc, _ = view.step({a: int(np.flatnonzero(o["action_mask"])[0]) for a, o in obs.items()})
        if term["__all__"] or trunc["__all__"]:
            obs, _ = view.reset()
    return tuple(torch.from_numpy(np.stack([r[k] for r in rows[:2]])) for k in names)


def export(checkpoint: str | Path, experiment, out: Path, onnx: bool | None = None) -> dict[str, Any]:
    """The ``export`` hook: every actor of the checkpoint into ``out``; returns the domain part of ``policy.json``."""
    model = model_section(experiment)
    hierarchy = hierarchy_config(model)
    view = WarehouseHierarchy(experiment.env.config, hierarchy)
    needed = (["manager"] if view.hierarchical else []) + ["agv", "picker"]
    stored = module_ids(checkpoint)
    missing = [m for m in needed if m not in stored]
    if missing:
        raise ConfigError(
            f"{checkpoint}: no policy module {missing[0]!r} for hierarchy {hierarchy.hierarchy!r} (stored: {stored})"
        )
    agents = list(view.possible_agents)
    agent_to_module = {a: agent_type(a) for a in agents}
    modules: dict[str, Any] = {}
    for mid in needed:
        actor = actor_only(load_module(checkpoint, mid))
        agent = next(a for a in agents if agent_to_module[a] == mid)
        space = view.observation_spaces[agent]
        layout_free = bool(getattr(actor, "layout_free", False))
        names = [k for k in ACTOR_INPUTS if k in space.spaces and not (layout_free and k in LAYOUT_INPUTS)]
        flat = FlatActor(actor, names).eval()
        example = example_inputs(view, mid, names)
        ts_name = f"{mid}.pt"
        save_torchscript(flat, example, out / ts_name)
        onnx_name = None
        if onnx is not False:
            # a layout-free actor's entries are over any number of targets (sectors): axis 1 varies too
            axes = {n: {0: "batch", 1: "targets"} for n in names + ["logits"]} if layout_free else None
            onnx_name = maybe_onnx(
                flat, example, names, ["logits"], out / f"{mid}.onnx", required=bool(onnx), dynamic_axes=axes
            )
        # the same actor as plain tensors + its architecture: `coopmarl infer --weights-only` runs no artefact code
        weights = save_weights(actor, out / mid)
        weights["architecture"] = architecture(actor, mid)
        modules[mid] = {
            "torchscript": ts_name,
            "onnx": onnx_name,
            "weights": weights,
            "inputs": names,
            "outputs": ["logits"],
            "observation_space": space_json(space),
            "action_space": space_json(view.action_spaces[agent]),
            "recurrent": None,
            "layout_free": layout_free,
            "parameters": int(sum(p.numel() for p in actor.parameters())),
            "parameter_names": [name for name, _ in actor.named_parameters()],
        }
    return {
        "env": {"name": experiment.env.name, "config": to_mapping(experiment.env.config)},
        "hierarchy": to_mapping(hierarchy),
        "agents": agents,
        "agent_to_module": agent_to_module,
        "modules": modules,
        "observation_preprocessing": {
            "type": "warehouse-hierarchy",
            "detail": "the observation dicts of envs.warehouse.hierarchy.WarehouseHierarchy built with env.config "
            "and the stored 'hierarchy' config (normalised coordinates, masks, distances and the optional "
            "per-target features, as in training); the inputs listed per module are entries of that "
            "dict, stacked over the agents of one module that act in the same step; no observation "
            "filter or connector state is involved",
        },
        "action_selection": "greedy: argmax of logits over each acting agent's row (masked actions never win); "
        "HSNAC: manager heads first (a sector per deciding worker), then those workers",
    }
