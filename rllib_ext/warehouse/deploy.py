"""Run an exported HSNAC / SNAC policy without Ray (``coopmarl infer``; :mod:`rllib_ext.deploy` is the loader).

Imports only the standard library, numpy, torch, ``envs``, :mod:`rllib_ext.deploy` and this wing's
Ray-free :mod:`rllib_ext.warehouse.weights`. The artefact's
programs (:mod:`rllib_ext.warehouse.export`) act in the numpy view that was
trained, :class:`envs.warehouse.hierarchy.WarehouseHierarchy`, built from the
artefact's ``env.config`` and ``hierarchy``: at each env step every agent in
the observation dict (manager heads, then their workers) takes the argmax of
its module's logits.

``weights_only`` (``coopmarl infer --weights-only``): every module is rebuilt from
its plain tensors and JSON architecture (:mod:`rllib_ext.warehouse.weights`)
instead of loading its TorchScript program; the same episodes, no code from
the artefact runs.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from envs.common.config import ConfigError, from_mapping, to_mapping
from envs.common.stats import episode_seeds, summarise
from envs.warehouse.core import WarehouseConfig
from envs.warehouse.hierarchy import HierarchyConfig, WarehouseHierarchy, agent_type
from rllib_ext.deploy import ARTEFACT_FILE, ExportedModule, read_metadata
from rllib_ext.warehouse.weights import WeightsModule


class ExportedWarehousePolicy:
    """``policy(obs_dict) -> action_dict`` (greedy) from an exported artefact.

    Each module is its TorchScript program, or with ``weights_only`` the network rebuilt from its plain
    tensors (:class:`rllib_ext.warehouse.weights.WeightsModule`); ``loaded_from`` says which."""

    def __init__(self, out_dir: str | Path, weights_only: bool = False, meta: dict[str, Any] | None = None):
        self.out_dir = Path(out_dir)
        self.meta = read_metadata(self.out_dir) if meta is None else meta
        self.agent_to_module: dict[str, str] = dict(self.meta["agent_to_module"])
        loader = WeightsModule if weights_only else ExportedModule
        self.modules: dict[str, ExportedModule | WeightsModule] = {
            mid: loader(self.out_dir, mid, spec) for mid, spec in self.meta["modules"].items()
        }
        # what was loaded, not what was asked for
        self.loaded_from = (
            "weights" if all(isinstance(m, WeightsModule) for m in self.modules.values()) else "torchscript"
        )
        missing = [a for a, m in self.agent_to_module.items() if m not in self.modules]
        if missing:
            raise ConfigError(f"{self.out_dir / ARTEFACT_FILE}: agent {missing[0]!r} maps to no exported module")
        #: every module reads no layout-sized input: agents of another layout map to their type's module
        self.layout_free = is_layout_free(self.meta)

    def logits(self, obs: dict[str, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        """Per acting agent, its ``[A]`` logits (agents of one module run as one batch)."""
        groups: dict[str, list[str]] = {}
        for agent in obs:
            mid = self.agent_to_module.get(agent)
            if mid is None and self.layout_free and agent_type(agent) in self.modules:
                mid = agent_type(agent)
            if mid is None:
                raise ConfigError(f"{self.out_dir / ARTEFACT_FILE}: agent {agent!r} is not in agent_to_module")
            groups.setdefault(mid, []).append(agent)
        out: dict[str, np.ndarray] = {}
        for mid, agents in groups.items():
            module = self.modules[mid]
            args = [torch.from_numpy(np.stack([obs[a][k] for a in agents])) for k in module.inputs]
            with torch.no_grad():
                logits = module.program(*args).numpy()
            out.update(zip(agents, logits))
        return out

    def __call__(self, obs: dict[str, dict[str, np.ndarray]]) -> dict[str, int]:
        return {a: int(np.argmax(row)) for a, row in self.logits(obs).items()}


def run_episode(view: WarehouseHierarchy, policy, seed: int) -> WarehouseHierarchy:
    """One episode of ``policy`` from the core's reset seed ``seed`` (the heuristics' and ``evaluate``'s seeds)."""
    obs, _ = view.reset(options={"episode_seed": seed})
    while True:
        obs, _, term, trunc, _ = view.step(policy(obs))
        if term["__all__"] or trunc["__all__"]:
            return view


def is_layout_free(meta: dict[str, Any]) -> bool:
    """Whether every module of the artefact is ``layout_free`` (runs on any layout)."""
    modules = meta.get("modules") or {}
    return bool(modules) and all(bool(spec.get("layout_free")) for spec in modules.values())


def check_layout_free_matches(meta: dict[str, Any], view: WarehouseHierarchy) -> None:
    """A layout-free artefact on ``view``'s layout: ConfigError naming the entry when a module's input is
    missing there or has another per-target feature width (the only widths such an actor fixes)."""
    for agent in view.possible_agents:
        mid = agent_type(agent)
        if mid not in meta["modules"]:
            raise ConfigError(
                f"hierarchy: {agent!r} needs a {mid!r} module, which the artefact lacks "
                f"(exported modules: {sorted(meta['modules'])})"
            )
        spec = meta["modules"][mid]
        want = spec["observation_space"]["spaces"]
        space = view.observation_spaces[agent]
        for k in spec["inputs"]:
            if k not in space.spaces:
                raise ConfigError(f"modules[{mid!r}].inputs: {k!r} is not in this env's {agent} observations")
            got, exp = list(space[k].shape), want[k]["shape"]
            if len(got) != len(exp) or got[1:] != exp[1:]:
                raise ConfigError(
                    f"modules[{mid!r}]: {k!r} has shape {got} here, {exp} in the artefact "
                    f"(a layout-free actor fixes every axis but the first: targets or sectors)"
                )


def check_env_matches(meta: dict[str, Any], view: WarehouseHierarchy, env_config: WarehouseConfig) -> None:
    """ConfigError naming the field when ``env_config`` changes an input or action shape of the artefact
    (for a layout-free artefact, :func:`check_layout_free_matches`)."""
    if is_layout_free(meta):
        check_layout_free_matches(meta, view)
        return
    exported = from_mapping(WarehouseConfig, meta["env"]["config"], prefix="env.config")
    for agent, mid in meta["agent_to_module"].items():
        spec = meta["modules"][mid]
        want = spec["observation_space"]["spaces"]
        space = view.observation_spaces[agent]
        shapes_differ = any(list(space[k].shape) != want[k]["shape"] for k in spec["inputs"])
        if "targets" in spec["inputs"]:  # slots name location ids: their range is part of the layout
            shapes_differ |= float(np.max(getattr(space["targets"], "high", -1))) != want["targets"]["high"]
        if shapes_differ or int(view.action_spaces[agent].n) != int(spec["action_space"]["n"]):
            for f in fields(WarehouseConfig):
                if getattr(env_config, f.name) != getattr(exported, f.name):
                    raise ConfigError(
                        f"env.config.{f.name}: {getattr(env_config, f.name)!r} changes the "
                        f"observation/action layout of the exported policy (exported with "
                        f"{getattr(exported, f.name)!r})"
                    )
            raise ConfigError(
                f"env.config: {agent}'s observation/action layout differs from modules[{mid!r}]."
                f"observation_space / action_space of the exported policy"
            )


def infer(
    meta: dict[str, Any],
    out_dir: Path,
    env_config,
    episodes: int,
    seed: int,
    progress=None,
    weights_only: bool = False,
) -> dict[str, Any]:
    """The ``infer`` hook: the artefact greedy in the numpy view for ``episodes`` seeded episodes (no Ray;
    with ``weights_only`` no TorchScript either)."""
    # One small forward pass per decision: torch's intra-op threads only add contention
    # (measured here on 2 busy cores: 6.7 ms per manager call with 2 threads, 0.6 ms with 1).
    torch.set_num_threads(1)
    policy = ExportedWarehousePolicy(out_dir, weights_only=weights_only, meta=meta)
    hierarchy = from_mapping(HierarchyConfig, meta.get("hierarchy"), prefix="hierarchy")
    if env_config is None:
        env_config = from_mapping(WarehouseConfig, meta["env"]["config"], prefix="env.config")
    view = WarehouseHierarchy(env_config, hierarchy)
    # the rebuilt networks were checked against the spaces in policy.json: the view must have those spaces
    if weights_only or to_mapping(env_config) != meta["env"]["config"]:
        check_env_matches(meta, view, env_config)
    per_episode = []
    seeds = episode_seeds(seed, episodes)
    for i, s in enumerate(seeds):
        run_episode(view, policy, s)
        per_episode.append(view.core.metrics())
        if progress:
            progress(i + 1, len(seeds))
    return {
        "policy": "exported-greedy",
        "loaded_from": policy.loaded_from,
        "hierarchy": hierarchy.hierarchy,
        "episodes": episodes,
        "seed": seed,
        "artefact": str(Path(out_dir)),
        "metrics": summarise(per_episode),
    }
