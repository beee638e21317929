"""Warehouse order picking with AGVs and pickers (thesis 4): simulator, PettingZoo env, heuristics.

>>> import envs.warehouse as wh
>>> env = wh.parallel_env(**wh.PRESETS["small"])
>>> obs, infos = env.reset(seed=0)
>>> view = wh.make_hierarchy(hierarchy="hsnac", **wh.PRESETS["small"])   # the HSNAC / SNAC MDP (dict API)
>>> obs, infos = view.reset(seed=0)

Registry protocol (:mod:`envs.registry`): ``CONFIG_CLASS``, ``parallel_env``,
``BASELINES`` (``fm``, ``pdm`` and ``random``, the non-learning floor; ``follow_me``
and ``pick_dont_move`` are accepted too), ``run_baseline`` and ``plot_baseline``.
"""

from __future__ import annotations

from typing import Any

from envs.common.config import from_mapping
from envs.warehouse.core import PRESETS, SMALL, WarehouseConfig, WarehouseCore, layout_and_tables
from envs.warehouse.env import WarehouseParallelEnv
from envs.warehouse.evaluation import (
    METRICS,
    completion_vectors,
    cosine_similarity,
    plot_baseline,
    run_baseline,
    run_episode,
    sector_vectors,
)
from envs.warehouse.features import ACTION_FEATURES, SECTOR_FEATURES, WarehouseFeatures
from envs.warehouse.heuristics import (
    ALIASES,
    HEURISTICS,
    FollowMe,
    PickDontMove,
    RandomTargets,
    make_policy,
    tsp_route,
)
from envs.warehouse.hierarchy import (
    EPISODE_METRICS,
    HierarchyConfig,
    HierarchyParallelEnv,
    WarehouseHierarchy,
    agent_type,
    hierarchy_parallel_env,
    make_hierarchy,
)
from envs.warehouse.layout import CoordinateIndex, Layout, LayoutSpec, PathTables, build_layout, shortest_path_tables
from envs.warehouse.vector import DecisionBatch, WarehouseVectorHierarchy

CONFIG_CLASS = WarehouseConfig
BASELINES = tuple(HEURISTICS) + ("follow_me", "pick_dont_move")


def parallel_env(render_mode: str | None = None, **config: Any) -> WarehouseParallelEnv:
    """The PettingZoo ParallelEnv; ``config`` keys are :class:`WarehouseConfig` fields (checked strictly)."""
    return WarehouseParallelEnv(from_mapping(WarehouseConfig, config), render_mode=render_mode)


__all__ = [
    "CONFIG_CLASS",
    "BASELINES",
    "METRICS",
    "PRESETS",
    "SMALL",
    "WarehouseConfig",
    "WarehouseCore",
    "WarehouseParallelEnv",
    "parallel_env",
    "run_baseline",
    "run_episode",
    "plot_baseline",
    "completion_vectors",
    "sector_vectors",
    "cosine_similarity",
    "HEURISTICS",
    "ALIASES",
    "FollowMe",
    "PickDontMove",
    "RandomTargets",
    "make_policy",
    "tsp_route",
    "CoordinateIndex",
    "Layout",
    "LayoutSpec",
    "PathTables",
    "build_layout",
    "shortest_path_tables",
    "layout_and_tables",
    "HierarchyConfig",
    "WarehouseHierarchy",
    "WarehouseVectorHierarchy",
    "DecisionBatch",
    "HierarchyParallelEnv",
    "make_hierarchy",
    "hierarchy_parallel_env",
    "agent_type",
    "EPISODE_METRICS",
    "WarehouseFeatures",
    "ACTION_FEATURES",
    "SECTOR_FEATURES",
]
