"""The warehouse as an RLlib ``MultiAgentEnv``: a thin adapter over :class:`envs.warehouse.hierarchy.WarehouseHierarchy`.

The decision process (HSNAC / SNAC decision points, sector masks and their
fallback, per-target features, SMDP ``elapsed``, manager rewards,
``reward_offset``) is the numpy view in :mod:`envs.warehouse.hierarchy`; its
module docstring is the spec table. This class holds one view and forwards
``reset``/``step`` and the spaces unchanged (tested step for step), so what
RLlib trains is what the Ray-free code, tests and ``coopmarl infer`` run.

Arguments: ``{"warehouse": WarehouseConfig fields, "hierarchy": HierarchyConfig
fields}`` (RLlib ``env_config``, written by the builder), or a whole
``"model"`` section mapping instead of ``"hierarchy"``; in Python also
``warehouse=``/``hierarchy=``/``model=`` objects.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from ray.rllib.env.multi_agent_env import MultiAgentEnv

from envs.common.config import ConfigError, from_mapping
from envs.warehouse.core import WarehouseConfig
from envs.warehouse.features import ACTION_FEATURES, SECTOR_FEATURES, WarehouseFeatures
from envs.warehouse.hierarchy import EPISODE_METRICS, MANAGER_PREFIX, HierarchyConfig, WarehouseHierarchy, agent_type
from rllib_ext.warehouse.config import WarehouseModelSection, hierarchy_config

ENV_NAME = "coopmarl_warehouse"

__all__ = [
    "ENV_NAME",
    "MANAGER_PREFIX",
    "ACTION_FEATURES",
    "SECTOR_FEATURES",
    "EPISODE_METRICS",
    "WarehouseFeatures",
    "WarehouseMultiAgentEnv",
    "module_of",
    "policy_mapping_fn",
    "register",
]


def module_of(agent_id: str) -> str:
    """Module id serving ``agent_id``: ``manager``, ``agv`` or ``picker`` (one shared module per agent type)."""
    return agent_type(agent_id)


def policy_mapping_fn(agent_id, episode=None, **kwargs) -> str:
    return module_of(agent_id)


class WarehouseMultiAgentEnv(MultiAgentEnv):
    """RLlib's face of :class:`WarehouseHierarchy` (``self.view``); attributes read through to the view."""

    def __init__(
        self,
        config: dict[str, Any] | None = None,
        *,
        warehouse: WarehouseConfig | None = None,
        hierarchy: HierarchyConfig | None = None,
        model: WarehouseModelSection | None = None,
    ):
        super().__init__()
        config = dict(config or {})
        warehouse = warehouse or from_mapping(WarehouseConfig, dict(config.get("warehouse") or {}), prefix="env.config")
        if hierarchy is None:
            if model is None and "hierarchy" in config:
                hierarchy = from_mapping(HierarchyConfig, dict(config["hierarchy"] or {}), prefix="hierarchy")
            else:
                if model is None:
                    model = from_mapping(WarehouseModelSection, dict(config.get("model") or {}), prefix="model")
                hierarchy = hierarchy_config(model)
        elif model is not None and hierarchy_config(model) != hierarchy:
            raise ConfigError("hierarchy: differs from the env half of the given model section")
        self.view = WarehouseHierarchy(warehouse, hierarchy)
        self._vector: Any = None  # the WarehouseVectorHierarchy of step_many, over this env and its siblings
        self.possible_agents = list(self.view.possible_agents)
        self.agents = list(self.view.agents)
        self.observation_spaces = self.view.observation_spaces
        self.action_spaces = self.view.action_spaces

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        out = self.view.reset(seed=seed, options=options)
        self.agents = list(self.view.agents)
        return out

    def step(self, action_dict: dict[str, Any]):
        out = self.view.step(action_dict)
        self.agents = list(self.view.agents)
        return out

    @staticmethod
    def step_many(envs: list[WarehouseMultiAgentEnv], actions: list[dict[str, Any]]) -> list[tuple]:
        """``[env.step(a) for env, a in zip(envs, actions)]``, with the copies' observations built in one pass
        (``envs.warehouse.vector``; the same tuples, tested). The vector sampler calls it when its sub-envs
        offer it."""
        from envs.warehouse.vector import WarehouseVectorHierarchy

        views = [e.view for e in envs]
        vec = envs[0]._vector
        if vec is None or vec.envs != views:
            vec = envs[0]._vector = WarehouseVectorHierarchy.of(views)
        out = vec.step(actions)
        for e in envs:
            e.agents = list(e.view.agents)
        return out

    # ------------------------------------------------------ the view's state
    @property
    def config(self) -> HierarchyConfig:
        return self.view.config

    @property
    def warehouse(self) -> WarehouseConfig:
        return self.view.warehouse

    @property
    def core(self):
        return self.view.core

    @property
    def features(self) -> WarehouseFeatures:
        return self.view.features

    @property
    def hierarchical(self) -> bool:
        return self.view.hierarchical

    @property
    def workers(self) -> list[str]:
        return self.view.workers

    @property
    def managers(self) -> list[str]:
        return self.view.managers

    @property
    def S(self) -> int:
        return self.view.S

    @property
    def fallbacks(self) -> int:
        return self.view.fallbacks

    @property
    def warehouse_steps(self) -> int:
        return self.view.warehouse_steps

    @property
    def total_warehouse_steps(self) -> int:
        return self.view.total_warehouse_steps

    def legal_masks(self) -> list[np.ndarray]:
        return self.view.legal_masks()


def env_creator(config: dict[str, Any]) -> WarehouseMultiAgentEnv:
    # Sampling runs many tiny forward passes; on 2 shared cores torch's intra-op
    # thread pool only adds contention (measured: ~60% of sampling time under load).
    import torch

    torch.set_num_threads(1)
    return WarehouseMultiAgentEnv(config)


def register() -> str:
    """Register the env with Ray Tune's registry under :data:`ENV_NAME`; returns the name."""
    from ray.tune.registry import register_env

    register_env(ENV_NAME, env_creator)
    return ENV_NAME
