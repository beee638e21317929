"""``coopmarl evaluate`` for warehouse checkpoints: the learned policy beside FM and PDM on the same
episode seeds, and the picker cosine-similarity heatmap (thesis Fig. 4.8) as a PNG."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from ray.rllib.core.columns import Columns

from envs.common.stats import episode_seeds, summarise
from envs.warehouse import completion_vectors, cosine_similarity, run_baseline, sector_vectors
from envs.warehouse.hierarchy import WarehouseHierarchy
from envs.warehouse.render import save_similarity_figure
from rllib_ext.checkpoints import load_module
from rllib_ext.warehouse.config import hierarchy_config, model_section
from rllib_ext.warehouse.deploy import run_episode
from rllib_ext.warehouse.env import module_of


class ModulesPolicy:
    """Drives the warehouse view (or its RLlib adapter) with RLModules (greedy, or sampled with ``explore``)."""

    def __init__(self, modules: dict[str, Any], explore: bool = False, seed: int = 0):
        self.modules = modules
        self.explore = explore
        self.generator = torch.Generator().manual_seed(seed)

    def __call__(self, obs: dict[str, dict[str, np.ndarray]]) -> dict[str, int]:
        groups: dict[str, list[str]] = {}
        for agent in obs:
            groups.setdefault(module_of(agent), []).append(agent)
        actions: dict[str, int] = {}
        for mid, agents in groups.items():
            batch = {k: torch.from_numpy(np.stack([obs[a][k] for a in agents])) for k in obs[agents[0]]}
            with torch.no_grad():
                logits = self.modules[mid].forward_inference({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS]
            if self.explore:
                choice = torch.multinomial(torch.softmax(logits, -1), 1, generator=self.generator).squeeze(-1)
            else:
                choice = logits.argmax(-1)
            actions.update(zip(agents, choice.tolist()))
        return actions


def mean_off_diagonal(sim: np.ndarray) -> float:
    n = sim.shape[0]
    return float((sim.sum() - np.trace(sim)) / max(n * (n - 1), 1))


def evaluate_warehouse(
    checkpoint,
    experiment,
    episodes: int,
    seed: int,
    explore: bool = False,
    progress=None,
    plot: str | None = None,
    heuristics: tuple[str, ...] = ("fm", "pdm"),
    floors: tuple[str, ...] = ("random",),
) -> dict[str, Any]:
    """The checkpoint's policy and FM/PDM on the same episode seeds; writes the similarity heatmap PNG.

    ``baselines`` also holds the ``floors``: non-learning policies (uniformly random legal targets) that a
    policy must beat to have learned anything; they are not drawn in the heatmap.

    The PNG goes to ``plot``, by default ``<checkpoint>_picker_similarity.png`` beside the checkpoint.
    """
    torch.set_num_threads(1)  # tiny per-decision forward passes: extra intra-op threads only contend
    model = model_section(experiment)
    config = experiment.env.config
    env = WarehouseHierarchy(config, hierarchy_config(model))
    needed = ("manager", "agv", "picker") if env.hierarchical else ("agv", "picker")
    modules = {mid: load_module(checkpoint, mid) for mid in needed}
    policy = ModulesPolicy(modules, explore=explore, seed=seed)
    seeds = episode_seeds(seed, episodes)
    per_episode = []
    counts = np.zeros((env.core.P, env.core.n_items), dtype=np.int64)
    fallbacks = 0
    for i, s in enumerate(seeds):
        run_episode(env, policy, s)
        per_episode.append(env.core.metrics())
        counts += env.core.completion_counts()
        fallbacks += env.fallbacks
        if progress:
            progress(i + 1, len(seeds))
    name = model.hierarchy.upper()
    sims = {f"{name} (learned)": cosine_similarity(sector_vectors(env.core, counts))}
    for h in heuristics:
        sims[h.upper()] = cosine_similarity(completion_vectors(config, h, seeds))
    plot_path = Path(plot) if plot else Path(str(Path(checkpoint).resolve()) + "_picker_similarity.png")
    save_similarity_figure(sims, str(plot_path))
    return {
        "policy": f"{model.hierarchy}-learned" + ("-sampled" if explore else "-greedy"),
        "episodes": episodes,
        "seed": seed,
        "checkpoint": str(checkpoint),
        "metrics": summarise(per_episode),
        "baselines": {h: summarise(run_baseline(config, h, seeds)) for h in (*heuristics, *floors)},
        "picker_similarity": {k: mean_off_diagonal(v) for k, v in sims.items()},
        "similarity_png": str(plot_path),
        "sector_fallbacks": fallbacks,
    }
