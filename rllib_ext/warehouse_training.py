"""HSNAC / SNAC training and evaluation for the warehouse (thesis 4.5-4.6) on RLlib.

* :func:`build_warehouse_config`: the ``warehouse`` builder of
  :mod:`rllib_ext.training` (registered lazily there). Modules ``agv``,
  ``picker`` (one shared network per worker type) and, for HSNAC, ``manager``
  in a MultiRLModule; the A2C or PPO learners of :mod:`rllib_ext.algorithms`
  (GAE with ``algorithm.gae_lambda``, per-module per-batch advantage
  standardisation done by RLlib's GAE connector, separate actor/critic
  optimizers per module).
* :class:`WarehouseMetrics`: Table 4.1 metrics of every finished episode,
  reported per iteration as ``env_runners/<metric>``.
* :func:`evaluate_warehouse`: the ``warehouse`` evaluator of ``coopmarl
  evaluate``: the learned policy beside FM and PDM on the same episode seeds,
  and the picker cosine-similarity heatmap (thesis Fig. 4.8) as a PNG.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from ray.rllib.callbacks.callbacks import RLlibCallback

from envs.common.config import to_mapping
from envs.common.stats import episode_seeds, summarise
from rllib_ext import experiment as exp_mod
from rllib_ext.warehouse_config import WarehouseModelSection
from rllib_ext.warehouse_env import EPISODE_METRICS, WarehouseMultiAgentEnv, module_of

MODULES = ("manager", "agv", "picker")


def model_section(experiment: exp_mod.Experiment) -> WarehouseModelSection:
    model = experiment.sections.get("model")
    return model if isinstance(model, WarehouseModelSection) else WarehouseModelSection()


def module_specs(env: WarehouseMultiAgentEnv, model: WarehouseModelSection) -> dict[str, Any]:
    """RLModuleSpecs (with explicit spaces) of the modules that ``env``'s agents map to."""
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    from rllib_ext.modules.warehouse import ManagerActorCritic, WorkerActorCritic

    worker_cfg = {
        "worker_hidden": list(model.worker_hidden), "critic_hidden": list(model.critic_hidden),
        "distance_bias": model.distance_bias, "distance_bias_init": model.distance_bias_init,
        "wait_bias_init": model.wait_bias_init, "action_scorer_hidden": model.action_scorer_hidden,
    }
    specs = {}
    for mid, agent in (("agv", "agv_0"), ("picker", "picker_0")):
        specs[mid] = RLModuleSpec(module_class=WorkerActorCritic, observation_space=env.observation_spaces[agent],
                                  action_space=env.action_spaces[agent], model_config=dict(worker_cfg))
    if env.hierarchical:
        agent = env.managers[0]
        specs["manager"] = RLModuleSpec(
            module_class=ManagerActorCritic, observation_space=env.observation_spaces[agent],
            action_space=env.action_spaces[agent],
            model_config={"manager_hidden": list(model.manager_hidden), "num_workers": env.core.W,
                          "action_scorer_hidden": model.action_scorer_hidden},
        )
    return specs


def build_warehouse_config(experiment: exp_mod.Experiment):
    """A2CConfig / CoopPPOConfig for an HSNAC or SNAC warehouse experiment."""
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec

    from rllib_ext.algorithms import ALGORITHMS
    from rllib_ext.training import sections
    from rllib_ext.warehouse_env import policy_mapping_fn, register

    algo, _, training = sections(experiment)
    model = model_section(experiment)
    env_name = register()
    env_config = {"warehouse": to_mapping(experiment.env.config), "model": to_mapping(model)}
    probe = WarehouseMultiAgentEnv(warehouse=experiment.env.config, model=model)
    specs = module_specs(probe, model)
    _, config_class = ALGORITHMS[algo.name]
    from rllib_ext.training import apply_algorithm_section

    config = (
        config_class()
        .environment(env_name, env_config=env_config)
        .framework("torch")
        .env_runners(
            num_env_runners=training.num_env_runners,
            num_envs_per_env_runner=training.num_envs_per_env_runner,
            rollout_fragment_length="auto",
        )
        .multi_agent(policies=list(specs), policy_mapping_fn=policy_mapping_fn)  # a list: build order (and so init) must not follow str hashing
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs=specs))
        .callbacks(WarehouseMetrics)
        .debugging(seed=training.seed)
    )
    # the warehouse's tuned configs take minibatches of train_batch_size agent steps
    config = apply_algorithm_section(config, algo, training,
                                     minibatch_size=algo.minibatch_size or algo.train_batch_size)
    if model.smdp_discount:
        config.learners(learner_config_dict={**config.learner_config_dict, "smdp_discount": True})
    return config


class WarehouseMetrics(RLlibCallback):
    """Logs the Table 4.1 metrics (and warehouse steps) of every finished episode."""

    def on_episode_end(self, *, episode, metrics_logger=None, **kwargs) -> None:
        if metrics_logger is None:
            return
        infos = episode.get_infos(-1)
        info = infos.get("agv_0") if isinstance(infos, dict) else None
        if not info:
            return
        for name in EPISODE_METRICS:
            if name in info:
                metrics_logger.log_value(name, float(info[name]), reduce="mean", clear_on_reduce=True)
        if "warehouse_steps" in info:
            metrics_logger.log_value("warehouse_steps_sampled", float(info["warehouse_steps"]), reduce="sum",
                                     clear_on_reduce=True)


# ------------------------------------------------------------------ evaluation
class ModulesPolicy:
    """Drives a :class:`WarehouseMultiAgentEnv` with RLModules (greedy, or sampled with ``explore``)."""

    def __init__(self, modules: dict[str, Any], explore: bool = False, seed: int = 0):
        import torch

        self.torch = torch
        self.modules = modules
        self.explore = explore
        self.generator = torch.Generator().manual_seed(seed)

    def __call__(self, obs: dict[str, dict[str, np.ndarray]]) -> dict[str, int]:
        torch = self.torch
        from ray.rllib.core.columns import Columns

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


def run_learned_episode(env: WarehouseMultiAgentEnv, policy, seed: int) -> WarehouseMultiAgentEnv:
    """One episode of ``policy`` from the core's reset seed ``seed`` (the heuristics' seeds)."""
    obs, _ = env.reset(options={"episode_seed": seed})
    while True:
        obs, _, term, trunc, _ = env.step(policy(obs))
        if term["__all__"] or trunc["__all__"]:
            return env


def sector_vectors(core, counts: np.ndarray) -> np.ndarray:
    """``[P, S]`` completion counts binned by sector (thesis Fig. 4.7-4.8)."""
    sectors = core.layout.sector[: core.n_items]
    out = np.zeros((core.P, int(sectors.max()) + 1))
    np.add.at(out, (slice(None), sectors), counts)
    return out


def mean_off_diagonal(sim: np.ndarray) -> float:
    n = sim.shape[0]
    return float((sim.sum() - np.trace(sim)) / max(n * (n - 1), 1))


def evaluate_warehouse(checkpoint, experiment, episodes: int, seed: int, explore: bool = False, progress=None,
                       plot: str | None = None, heuristics: tuple[str, ...] = ("fm", "pdm")) -> dict[str, Any]:
    """The checkpoint's policy and FM/PDM on the same episode seeds; writes the similarity heatmap PNG.

    The PNG goes to ``plot``, by default ``<checkpoint>_picker_similarity.png`` beside the checkpoint.
    """
    from envs.warehouse import completion_vectors, cosine_similarity, run_baseline
    from envs.warehouse.render import save_similarity_figure
    from rllib_ext.evaluate import load_module

    model = model_section(experiment)
    config = experiment.env.config
    env = WarehouseMultiAgentEnv(warehouse=config, model=model)
    needed = ("manager", "agv", "picker") if env.hierarchical else ("agv", "picker")
    modules = {mid: load_module(checkpoint, mid) for mid in needed}
    policy = ModulesPolicy(modules, explore=explore, seed=seed)
    seeds = episode_seeds(seed, episodes)
    per_episode = []
    counts = np.zeros((env.core.P, env.core.n_items), dtype=np.int64)
    fallbacks = 0
    for i, s in enumerate(seeds):
        run_learned_episode(env, policy, s)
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
        "baselines": {h: summarise(run_baseline(config, h, seeds)) for h in heuristics},
        "picker_similarity": {k: mean_off_diagonal(v) for k, v in sims.items()},
        "similarity_png": str(plot_path),
        "sector_fallbacks": fallbacks,
    }
