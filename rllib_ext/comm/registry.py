"""Registration of the emergent-communication learner with the coopmarl CLI registries.

:mod:`rllib_ext.training` calls :func:`register_sections` before it parses an
``algorithm`` or ``model`` section and :func:`register_builders` from
``_ensure_builders``; :mod:`rllib_ext.evaluate` calls :func:`register_evaluators`.
None of them imports ray or torch; the builder registers the Algorithm class
in :data:`rllib_ext.algorithms.ALGORITHMS` when it first runs (before
``coopmarl train`` looks it up).
"""

from __future__ import annotations

from typing import Any

from envs.common.config import ConfigError, to_mapping
from rllib_ext.comm.config import ALGORITHM_NAME, CommModelSection, EcclesSection

ENVS = ("referential", "carousel")


def register_sections() -> None:
    """The ``eccles`` algorithm section and the ``model`` section of both envs (cheap: dataclasses only)."""
    from rllib_ext import training

    training.register_algorithm_section(ALGORITHM_NAME, EcclesSection)
    for name in ENVS:
        training.register_model_section(name, CommModelSection)


def register_builders() -> None:
    from rllib_ext import training

    register_sections()
    for name in ENVS:
        training.register_builder(name, build_comm_config)


def register_evaluators() -> None:
    from rllib_ext import evaluate

    for name in ENVS:
        evaluate.register_evaluator(name, _evaluate)


def _evaluate(*args, **kwargs):
    from rllib_ext.comm.evaluation import evaluate_comm

    return evaluate_comm(*args, **kwargs)


def agent_mapping(agent_id, episode=None, **kwargs) -> str:
    """Every agent has its own module (independent learners), named like the agent."""
    return agent_id


def build_comm_config(experiment) -> Any:
    """EcclesConfig for a referential or carousel experiment."""
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    from rllib_ext import algorithms
    from rllib_ext.comm.algorithm import Eccles, EcclesConfig
    from rllib_ext.comm.callbacks import CommMetrics
    from rllib_ext.comm.env import ENV_NAMES, make_carousel, make_referential, register as register_envs
    from rllib_ext.comm.modules import ListenerModule, SpeakerModule
    from rllib_ext.training import sections

    algorithms.ALGORITHMS.setdefault(ALGORITHM_NAME, (Eccles, EcclesConfig))
    algo, model, training = sections(experiment)
    if not isinstance(model, CommModelSection):
        model = CommModelSection()
    env_name = experiment.env.name
    if not isinstance(algo, EcclesSection):
        raise ConfigError(f"algorithm.name: {algo.name!r} does not train env {env_name!r}; use {ALGORITHM_NAME!r}")
    if training.num_env_runners != 0:
        raise ConfigError(f"training.num_env_runners: {training.num_env_runners}; the eccles learner plays its "
                          "games in the trial's own process, set it to 0")
    if model.multi_head and env_name != "carousel":
        raise ConfigError("model.multi_head: true needs partner identities, i.e. env.name: carousel")
    env_config = experiment.env.config
    register_envs()
    game = (make_carousel if env_name == "carousel" else make_referential)(env_config).game
    partners = len(game.speakers) if env_name == "carousel" else 0
    specs = {}
    for role, agents, cls in (("speaker", game.speakers, SpeakerModule), ("listener", game.listeners, ListenerModule)):
        for i, agent in enumerate(agents):
            specs[agent] = RLModuleSpec(
                module_class=cls,
                observation_space=game.observation_space(agent),
                action_space=game.action_space(agent),
                model_config={
                    "image_shape": list(game.core.image_shape),
                    "num_messages": game.core.num_messages,
                    "num_partners": partners,
                    "self_index": i,
                    "multi_head": model.multi_head,
                    "head_hidden": model.head_hidden,
                },
            )
    n_pairs = len(game.speakers)
    config = (
        EcclesConfig()
        .environment(ENV_NAMES[env_name], env_config=to_mapping(env_config))
        .framework("torch")
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1)
        .resources(num_cpus_for_main_process=training.num_cpus_for_main_process)
        .learners(num_learners=0, learner_config_dict=algo.learner_config())
        .multi_agent(policies=list(specs), policy_mapping_fn=agent_mapping)  # a list: build order (and so init) must not follow str hashing
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs=specs))
        .training(lr=algo.lr, grad_clip=algo.grad_clip, grad_clip_by="global_norm",
                  train_batch_size_per_learner=algo.batch_size * n_pairs)
        .callbacks(CommMetrics)
        .debugging(seed=training.seed)
    )
    config.comm = {
        "env_name": env_name,
        "env_config": to_mapping(env_config),
        "algorithm": to_mapping(algo),
        "model": to_mapping(model),
        "speakers": list(game.speakers),
        "listeners": list(game.listeners),
        "seed": training.seed,
    }
    return config
