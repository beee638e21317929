"""Run an exported maintenance policy without Ray (``coopmarl infer``; :mod:`rllib_ext.deploy` is the loader).

Imports only the standard library, numpy, torch and ``envs``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from envs.common.config import ConfigError, from_mapping
from envs.common.stats import episode_seeds, summarise
from envs.maintenance import MaintenanceConfig, MaintenanceCore, agent_ids, stacked_observations
from envs.maintenance.evaluation import run_episode
from rllib_ext.deploy import ARTEFACT_FILE, ExportedModule, read_metadata
from rllib_ext.maintenance.weights import WeightsModule


class ExportedPolicy:
    """A whole exported multi-agent policy; ``policy(core) -> actions`` for ``envs`` episode runners.

    Every agent's action comes from its mapped module applied to that agent's
    own row of the observation (``core.obs[i]`` for agent ``possible_agents[i]``).
    ``weights_only``: each module is rebuilt from its plain tensors and JSON
    architecture (:mod:`rllib_ext.maintenance.weights`) instead of its TorchScript program.
    """

    def __init__(self, out_dir: str | Path, weights_only: bool = False, num_assets: int | None = None):
        self.out_dir = Path(out_dir)
        self.meta = read_metadata(self.out_dir)
        self.agents: list[str] = list(self.meta["agents"])
        mapping = self.meta["agent_to_module"]
        if num_assets is not None and num_assets != len(self.agents):
            # an id-free shared local actor: every asset of a network of another size runs the one module
            module_id = transferable_module(self.meta, num_assets)
            self.agents = agent_ids(num_assets)
            mapping = {a: module_id for a in self.agents}
        loader = WeightsModule if weights_only else ExportedModule
        self.modules = {mid: loader(self.out_dir, mid, spec) for mid, spec in self.meta["modules"].items()}
        missing = [a for a in self.agents if mapping.get(a) not in self.modules]
        if missing:
            raise ConfigError(f"{self.out_dir / ARTEFACT_FILE}: agent {missing[0]!r} maps to no exported module")
        # rows of the observation matrix each module serves
        self.rows = {
            mid: np.array([i for i, a in enumerate(self.agents) if mapping[a] == mid], dtype=np.int64)
            for mid in self.modules
        }
        # modules whose actor reads the network state too (commMAAC: the neighbours' messages)
        self.reads_state = {mid: "state" in spec["inputs"] for mid, spec in self.meta["modules"].items()}
        # modules whose actor takes the network graph as an input (actor: graph; rows = all the graph's nodes)
        self.reads_graph = {mid: "edge_index" in spec["inputs"] for mid, spec in self.meta["modules"].items()}
        self.num_actions = int(next(iter(self.meta["modules"].values()))["action_space"]["n"])

    def reset(self) -> None:
        for mid, module in self.modules.items():
            module.reset(len(self.rows[mid]))

    def logits(self, obs: np.ndarray, edge_index: np.ndarray | None = None) -> np.ndarray:
        """``[N, A]`` logits for the agents' observations ``obs [N, F]`` (row i = agent i).

        ``edge_index [2, E]``: the network graph, for a ``graph`` actor (``MaintenanceCore.edge_index``).
        """
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape[0] != len(self.agents):
            raise ValueError(f"observation has {obs.shape[0]} rows; the policy has {len(self.agents)} agents")
        out = np.zeros((len(self.agents), self.num_actions), dtype=np.float32)
        layout = stacked_observations(obs)  # the trained per-agent layout; "state" is a broadcast, not a copy
        for mid, module in self.modules.items():
            rows = self.rows[mid]
            if self.reads_graph[mid]:  # one module serves every node (transferable_module checks it)
                if edge_index is None:
                    raise ValueError(f"module {mid!r} needs the network graph (edge_index; actor: graph)")
                out[rows] = module.logits(layout["obs"][rows], edge_index=edge_index)
                continue
            state = layout["state"][rows] if self.reads_state[mid] else None
            out[rows] = module.logits(layout["obs"][rows], state=state)
        return out

    def actions(self, obs: np.ndarray, edge_index: np.ndarray | None = None) -> np.ndarray:
        """Greedy actions ``[N]``."""
        return self.logits(obs, edge_index).argmax(-1).astype(np.int64)

    def __call__(self, core) -> np.ndarray:
        if core.t == 0:
            self.reset()
        return self.actions(core.obs, core.edge_index if any(self.reads_graph.values()) else None)


def transferable_module(meta: dict[str, Any], num_assets: int) -> str:
    """The module id that can run every asset of a ``num_assets``-asset network, or ConfigError saying why not.

    A policy runs on a network of another size when all its agents share one
    module whose actor reads only its own asset's observation (``reads: [obs]``;
    an LSTM keeps one state per asset) or its own and its graph neighbours'
    (``reads: [obs, graph]``: the graph is an input) and that observation has no asset id
    (``include_asset_id: false``; :func:`check_env_matches` compares the widths).
    A communicating actor (``actor: comm``) reads the whole network's state, and
    separate modules per agent have no rule for the assets they never saw.
    """
    n_agents = len(meta["agents"])
    used = sorted(set(meta["agent_to_module"].values()))
    why = None
    if len(used) != 1:
        why = f"its {n_agents} agents use {len(used)} modules (only a parameter-shared actor runs on other sizes)"
    elif meta["modules"][used[0]].get("reads", ["obs"]) not in (["obs"], ["obs", "graph"]):
        why = f"module {used[0]!r} reads the network state ({meta['modules'][used[0]].get('actor')!r} actor)"
    elif meta["env"]["config"].get("include_asset_id", True):
        why = "it was trained with env.config.include_asset_id: true (its observation holds a one-hot asset id)"
    if why:
        raise ConfigError(
            f"env.config.num_assets: {num_assets} but the policy has {n_agents} agents, and it "
            f"cannot run on another size: {why}"
        )
    return used[0]


def require_one_network(env_config, command: str, how: str) -> None:
    """ConfigError naming ``env.config.family`` when ``env_config`` is a family: ``command`` runs one network
    (a policy trained on a family is run on a network named by ``how``, whose env.config has no family)."""
    if env_config.family is not None:
        raise ConfigError(
            f"env.config.family: a family of networks draws one per episode; {command} runs one network: "
            f"name it ({how}, whose env.config has no family)"
        )


def check_env_matches(meta: dict[str, Any], env_config) -> None:
    """ConfigError when the simulator ``env_config`` does not fit the exported policy.

    The number of assets may differ from the trained one for an id-free shared
    local actor (:func:`transferable_module`); the observation width must match.
    """
    core = MaintenanceCore(env_config)
    n_agents, obs_dim = len(meta["agents"]), int(meta["observation"]["shape"][-1])
    if env_config.num_assets != n_agents:
        transferable_module(meta, env_config.num_assets)
    if core.obs_dim != obs_dim:
        raise ConfigError(
            f"env.config: observations have {core.obs_dim} features, the policy expects {obs_dim} "
            f"(check include_asset_id and the sensor settings)"
        )


def infer(
    meta: dict[str, Any], out_dir: Path, env_config, episodes: int, seed: int, progress=None, weights_only: bool = False
) -> dict[str, Any]:
    """The ``infer`` hook: run the artefact for ``episodes`` seeded episodes (no Ray; with
    ``weights_only`` no TorchScript either)."""
    if env_config is None:
        env_config = from_mapping(MaintenanceConfig, meta["env"]["config"], prefix="env.config")
    require_one_network(env_config, "infer", "coopmarl infer ARTEFACT CONFIG.yaml, or --env ENV_CONFIG")
    check_env_matches(meta, env_config)
    policy = ExportedPolicy(out_dir, weights_only=weights_only, num_assets=env_config.num_assets)
    core = MaintenanceCore(env_config)
    per_episode = []
    seeds = episode_seeds(seed, episodes)
    for i, s in enumerate(seeds):
        per_episode.append(run_episode(core, policy, s).metrics())
        if progress:
            progress(i + 1, len(seeds))
    return {
        "policy": "exported-greedy",
        "loaded_from": "weights" if weights_only else "torchscript",
        "episodes": episodes,
        "seed": seed,
        "artefact": str(Path(out_dir)),
        "num_assets": env_config.num_assets,
        "trained_num_assets": len(meta["agents"]),
        "metrics": summarise(per_episode),
    }
