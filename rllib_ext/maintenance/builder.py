"""The RLlib AlgorithmConfig of a maintenance experiment: MAAC, convMAAC, IAC, commMAAC (thesis 3.3.5).

The spine (:func:`rllib_ext.training.build_algorithm_config`) calls
:func:`build_config`, then applies the generic ``training`` fields.
"""

from __future__ import annotations

import sys

from ray.rllib.core.rl_module.rl_module import RLModuleSpec

from envs.common.config import ConfigError, to_mapping
from rllib_ext import experiment as exp_mod
from rllib_ext import learners
from rllib_ext.maintenance.callbacks import MaintenanceMetrics
from rllib_ext.maintenance.env import module_model_config, register, register_joint
from rllib_ext.maintenance.modules import JointMaintenanceActorCritic, MaintenanceActorCritic
from rllib_ext.training import apply_algorithm_section, sections

#: The one module every asset maps to (parameter sharing).
SHARED_MODULE = "shared"


def shared_policy(agent_id, episode=None, **kwargs) -> str:
    """Every asset uses the one shared module (parameter sharing)."""
    return SHARED_MODULE


#: Vector-sampler minibatches shorter than this many env steps get a warning (warn_tiny_minibatch).
TINY_VECTOR_MINIBATCH = 16
_warned: set[tuple[int, int]] = set()


def warn_tiny_minibatch(algo, minibatch: int, num_assets: int) -> None:
    """Say once per process that a per-agent minibatch became a few env steps on the vector sampler.

    ``minibatch_size`` counts agent steps; the vector sampler trains on joint samples of N agents each, so
    at N = 100 the default 400 is 4 env steps and ~100 gradient steps per 400-env-step batch. Every such run
    we made collapsed to visiting every asset at every step (docs/results/maintenance_transfer.md);
    ``minibatch_size: null`` (one step per batch) trained.
    """
    key = (minibatch, num_assets)
    if key in _warned:
        return
    _warned.add(key)
    steps = -(-algo.train_batch_size // minibatch)
    print(
        f"warning: algorithm.minibatch_size: {algo.minibatch_size} agent steps is {minibatch} env step(s) of "
        f"{num_assets} assets on training.sampler: 'vector', about {steps} gradient steps per "
        f"{algo.train_batch_size}-env-step batch; runs with this few env steps per minibatch collapsed to "
        "visiting every asset (docs/results/maintenance_transfer.md). algorithm.minibatch_size: null takes "
        "one step per batch",
        file=sys.stderr,
    )


#: The largest ``env.config.family.max_assets`` the convMAAC critic trains on: every agent's
#: observation then carries the padded ``[M, F]`` state and ``[M, M]`` graph (M^2 floats per agent step).
FAMILY_GRAPH_CRITIC_MAX_ASSETS = 64


def check_family(model, training, family) -> None:
    """ConfigError naming the key that cannot train on ``env.config.family`` (a network drawn per episode).

    Only the per-agent view draws networks. What trains on them: the local actor; the local (IAC)
    critic; the convMAAC critic, which reads each sample's own network (its state and graph,
    zero-padded to the family's largest: ``family_state``). MAAC's critic (a position per asset),
    the joint samples of the vector sampler and the graph and attention actors are laid out over
    one network's assets.
    """
    if training.sampler == "vector" or training.agent_view == "joint":
        key = "training.sampler: 'vector'" if training.sampler == "vector" else "training.agent_view: 'joint'"
        raise ConfigError(f"{key}: env.config.family draws a network per episode; only the per-agent view does")
    if model.critic not in ("iac", "convmaac"):
        raise ConfigError(
            f"model.critic: {model.critic!r} reads the state by asset position, which changes with "
            "env.config.family's draws; train a family with model.critic: iac or convmaac"
        )
    if model.critic == "convmaac" and family.max_assets > FAMILY_GRAPH_CRITIC_MAX_ASSETS:
        raise ConfigError(
            f"env.config.family.max_assets: {family.max_assets} is above {FAMILY_GRAPH_CRITIC_MAX_ASSETS}, the "
            "largest family model.critic: convmaac trains on (every agent step carries the padded state "
            "and graph); use model.critic: iac or a smaller family"
        )
    if model.actor != "local":
        raise ConfigError(
            f"model.actor: {model.actor!r} is laid out over one network's assets; train a family with "
            "model.actor: local"
        )


def check_difference_credit(model, training, env_config) -> None:
    """ConfigError naming the key where ``model.credit`` (``difference`` or ``crew_difference``) cannot run.

    The per-asset rewards live in the vector view (``envs.maintenance.vector``) and reach the
    learner through the vector sampler's joint samples, with a value per asset: per-agent semantics
    on ``training.sampler: vector``, and a critic that gives one value per node.
    """
    if training.sampler != "vector" or training.agent_view == "joint":
        raise ConfigError(
            f"model.credit: {model.credit!r} trains on training.sampler: 'vector' with training.agent_view: "
            f"'per_agent' (got sampler {training.sampler!r}, agent_view {training.agent_view!r})"
        )
    if model.critic == "maac":
        raise ConfigError(
            f"model.credit: {model.credit!r} needs a value per asset: model.critic convmaac (one per node) or iac, "
            "not maac (one value of the whole network's positions)"
        )
    if model.critic_lstm and model.critic == "convmaac":
        raise ConfigError(f"model.critic_lstm: not supported with model.credit: {model.credit!r} and convmaac yet")
    if env_config.family is not None:
        raise ConfigError(f"model.credit: {model.credit!r} does not train on a family (env.config.family) yet")


def default_reward_scale(scale: float | None, env_config) -> float:
    """``algorithm.reward_scale``; by default 1/N, or 1 on a family (its view divides by each draw's N)."""
    if scale is not None:
        return scale
    return 1.0 if env_config.family is not None else 1.0 / env_config.num_assets


def model_config(experiment: exp_mod.Experiment) -> dict:
    """The RLModule's ``model_config``: the ``model`` section as a mapping plus the network's static facts.

    The module reads it back with :func:`rllib_ext.maintenance.config.read_model_config`.
    """
    _, model, _ = sections(experiment)
    return to_mapping(model) | module_model_config(experiment.env.config)


def build_config(experiment: exp_mod.Experiment):
    """CoopPPOConfig / A2CConfig for a maintenance experiment (MAAC, convMAAC, IAC, commMAAC)."""
    algo, model, training = sections(experiment)
    joint = training.agent_view == "joint"
    vector = training.sampler == "vector"
    # the vector sampler steps joint views (the state stored once per env step) whatever the semantics
    view_key = "training.agent_view: 'joint'" if joint else "training.sampler: 'vector'"
    if experiment.env.config.family is not None:
        check_family(model, training, experiment.env.config.family)
    if joint and model.critic == "iac":
        # one joint action, one value: IAC's per-asset values fit per-agent semantics only
        raise ConfigError(f"{view_key} needs a centralised critic (model.critic maac|convmaac), not iac")
    if joint and model.use_lstm:
        raise ConfigError(
            "training.agent_view: 'joint' does not support model.use_lstm yet (use training.sampler: vector)"
        )
    if model.use_lstm and model.actor == "graph":
        raise ConfigError(
            "model.use_lstm: not supported with model.actor: 'graph' yet (its export takes no LSTM state)"
        )
    if model.actor == "comm" and not experiment.env.config.include_asset_id:
        # the attention actor tells its neighbours apart by their one-hot ids (was an error inside the trial)
        raise ConfigError("model.actor: 'comm' needs the one-hot asset id (env.config.include_asset_id: true)")
    if model.actor == "graph" and not (joint or vector):
        # a per-agent row does not say which node of the graph it is; the joint samples hold them all
        raise ConfigError(
            "model.actor: 'graph' reads the whole network at once: train it with training.sampler: 'vector' "
            "(or training.agent_view: 'joint'), not the per-agent view"
        )
    if model.credit != "shared":
        check_difference_credit(model, training, experiment.env.config)
    if vector and training.fault_injection_step is not None:
        raise ConfigError("training.fault_injection_step: not supported with training.sampler: 'vector'")
    if vector and not joint and algo.name != "a2c":
        raise ConfigError(
            f"training.sampler: 'vector' with per-agent semantics trains algorithm.name: a2c; "
            f"{algo.name!r} would clip the joint ratio (set training.agent_view: joint for that)"
        )
    env_name = register_joint() if (joint or vector) else register()
    config_class = learners.ALGORITHMS[algo.name][1]
    env_config = experiment.env.config
    wrapper: dict[str, object] = {"reward_scale": default_reward_scale(algo.reward_scale, env_config)}
    if env_config.family is not None and model.critic == "convmaac":
        wrapper["family_state"] = True  # the critic reads each sample's own network
    if model.credit != "shared":
        wrapper["credit"] = model.credit  # the vector view keeps every asset's difference reward
    if vector and not joint:
        # per-agent semantics: RLlib's MultiAgentEpisode turns the per-agent view's all-truncated end into
        # termination (no bootstrap at the time limit); the vector sampler's episodes end the same way
        wrapper["time_limit_terminates"] = True
    config = (
        config_class()
        .environment(env_name, env_config=to_mapping(env_config) | wrapper)
        .framework("torch")
        .env_runners(rollout_fragment_length="auto")
        .callbacks(MaintenanceMetrics)
    )
    # None: no minibatching, the whole batch in one step per epoch. minibatch_size counts module
    # steps: agent steps in the per-agent view, so on the vector sampler's joint samples (one per
    # network step) the same per-agent minibatch is minibatch_size / N of them.
    minibatch = algo.minibatch_size
    if vector and not joint and minibatch is not None:
        minibatch = max(1, -(-minibatch // env_config.num_assets))
        if minibatch < TINY_VECTOR_MINIBATCH:
            warn_tiny_minibatch(algo, minibatch, env_config.num_assets)
    apply_algorithm_section(config, algo, minibatch_size=minibatch)
    if vector and not joint:
        # per-agent semantics on joint samples: the A2C loss averages over assets, as the per-agent view does
        extra: dict[str, object] = {"per_agent_mean": env_config.num_assets}
        if model.critic == "iac" or model.credit != "shared":
            extra["per_agent_values"] = True  # [B, N] values: GAE per asset (rllib_ext.smdp)
        config.learners(learner_config_dict={**config.learner_config_dict, **extra})
    if not (joint or vector):
        config.multi_agent(policies={SHARED_MODULE}, policy_mapping_fn=shared_policy)
    # A single RLModuleSpec (not a MultiRLModuleSpec) so that RLlib builds the
    # EnvRunners' copy with inference_only=True, i.e. without the critic.
    config.rl_module(
        rl_module_spec=RLModuleSpec(
            module_class=JointMaintenanceActorCritic if (joint or vector) else MaintenanceActorCritic,
            model_config=model_config(experiment),
        )
    )
    return config
