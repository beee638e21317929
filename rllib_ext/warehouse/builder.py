"""HSNAC / SNAC on RLlib for the warehouse (thesis 4.5-4.6): the AlgorithmConfig.

* :func:`build_warehouse_config`: the wing's ``build`` hook. Modules ``agv``,
  ``picker`` (one shared network per worker type) and, for HSNAC, ``manager``
  in a MultiRLModule; the A2C or PPO learners of :mod:`rllib_ext.learners`
  (GAE with ``algorithm.gae_lambda``, per-module per-batch advantage
  standardisation done by RLlib's GAE connector, separate actor/critic
  optimizers per module).
"""

from __future__ import annotations

from typing import Any

from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec

from envs.common.config import to_mapping
from rllib_ext import experiment as exp_mod
from rllib_ext import learners
from rllib_ext.training import apply_algorithm_section, sections
from rllib_ext.warehouse.callbacks import WarehouseMetrics
from rllib_ext.warehouse.config import WarehouseModelSection, hierarchy_config, model_section
from rllib_ext.warehouse.env import WarehouseMultiAgentEnv, policy_mapping_fn, register
from rllib_ext.warehouse.modules import ManagerActorCritic, WorkerActorCritic

MODULES = ("manager", "agv", "picker")


def module_specs(env: WarehouseMultiAgentEnv, model: WarehouseModelSection) -> dict[str, Any]:
    """RLModuleSpecs (with explicit spaces) of the modules that ``env``'s agents map to.

    Every module's ``model_config`` is the whole section as a mapping (read back with
    :meth:`WarehouseModelSection.from_model_config`); the manager's adds ``num_workers``.
    """
    section = to_mapping(model)
    specs = {}
    for mid, agent in (("agv", "agv_0"), ("picker", "picker_0")):
        specs[mid] = RLModuleSpec(
            module_class=WorkerActorCritic,
            observation_space=env.observation_spaces[agent],
            action_space=env.action_spaces[agent],
            model_config=dict(section),
        )
    if env.hierarchical:
        agent = env.managers[0]
        specs["manager"] = RLModuleSpec(
            module_class=ManagerActorCritic,
            observation_space=env.observation_spaces[agent],
            action_space=env.action_spaces[agent],
            model_config={**section, "num_workers": env.core.W},
        )
    return specs


def build_warehouse_config(experiment: exp_mod.Experiment):
    """A2CConfig / CoopPPOConfig for an HSNAC or SNAC warehouse experiment."""
    algo, _, _ = sections(experiment)
    model = model_section(experiment)
    env_name = register()
    hierarchy = hierarchy_config(model)
    env_config = {"warehouse": to_mapping(experiment.env.config), "hierarchy": to_mapping(hierarchy)}
    probe = WarehouseMultiAgentEnv(warehouse=experiment.env.config, hierarchy=hierarchy)
    specs = module_specs(probe, model)
    _, config_class = learners.ALGORITHMS[algo.name]
    config = (
        config_class()
        # RLlib's env check steps with unmasked random actions; with slots a padding slot is an error by design
        .environment(env_name, env_config=env_config, disable_env_checking=model.target_layout == "legal")
        .framework("torch")
        .env_runners(rollout_fragment_length="auto")
        .multi_agent(
            policies=list(specs), policy_mapping_fn=policy_mapping_fn
        )  # a list: build order (and so init) must not follow str hashing
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs=specs))
        .callbacks(WarehouseMetrics)
    )
    # the warehouse's tuned configs take minibatches of train_batch_size agent steps
    config = apply_algorithm_section(config, algo, minibatch_size=algo.minibatch_size or algo.train_batch_size)
    if model.smdp_discount:
        config.learners(learner_config_dict={**config.learner_config_dict, "smdp_discount": True})
    return config
