"""Experiment sections for learning, and their translation into an RLlib AlgorithmConfig.

An experiment YAML for training adds these sections to ``env``::

    algorithm: {name: a2c, actor_lr: 1.0e-4, critic_lr: 5.0e-4, grad_clip: 1.0}
    model:     {critic: convmaac, use_lstm: true}
    training:  {iterations: 100, seed: 0, num_env_runners: 0}
    tune:      {grid: {training.seed: [0, 1, 2]}}     # only read by `coopmarl tune`

Each section is a frozen dataclass below; every field is documented and
validated, and YAML maps 1:1 onto it. :func:`build_algorithm_config` is the
only place that knows RLlib's names for these settings.

How Tune sees an experiment: the param space is
``{"coopmarl_experiment": <validated raw YAML dict>, "grid": {dotted key: value}}``;
:class:`rllib_ext.algorithms.CoopPPO` rebuilds the AlgorithmConfig inside the
trial from the experiment with the grid values applied, so a trial's
``params.json`` holds its exact config and seed.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Literal, Optional

from envs.common.config import ConfigError, from_mapping, require
from rllib_ext import experiment as exp_mod


@dataclass(frozen=True)
class AlgorithmSection:
    """The ``algorithm`` section: which update rule and its hyperparameters."""

    name: Literal["a2c", "ppo"] = "a2c"
    """``a2c``: thesis Algorithm 3 (one gradient step per batch). ``ppo``: RLlib's PPO loss."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: Optional[float] = None
    """GAE lambda. Default: 0.0 for ``a2c`` (the one-step TD advantage of eq. 3.8), 0.95 for ``ppo``."""
    actor_lr: float = 1e-4
    """Actor learning rate (thesis Table 3.5: 1e-4; IAC 5e-5)."""
    critic_lr: float = 5e-4
    """Critic learning rate (Table 3.5: 5e-4)."""
    grad_clip: float = 1.0
    """Global-norm gradient clip per optimizer (Table 3.5: 1.0; IAC 0.5)."""
    entropy_coeff: float = 0.01
    """Weight of the policy-entropy bonus."""
    vf_loss_coeff: float = 1.0
    """Weight of the value loss (the critic has its own optimizer, so 1.0 is neutral)."""
    train_batch_size: int = 2000
    """Env steps collected per training iteration (20 episodes of 100 steps)."""
    num_epochs: int = 1
    """Passes over each batch (``a2c`` requires 1)."""
    minibatch_size: Optional[int] = None
    """Samples per gradient step, in RLlib's module steps: *agent* steps in the
    per-agent view (one env step of N assets = N samples), network steps in the
    joint view. Default: the whole batch, i.e. one gradient step per iteration.
    Smaller values make ``a2c`` take several sequential steps on one batch (the
    tuned maintenance configs use 400 agent steps: about 9 steps per 400-env-step
    batch, equivalent to ``44`` in the joint view). RLlib requires it to be at
    most ``train_batch_size``."""
    clip_param: float = 0.2
    """PPO ratio clip (``ppo`` only)."""
    vf_clip_param: float = 1e6
    """Clip of the squared value error (large: effectively off)."""
    reward_scale: Optional[float] = None
    """Multiply rewards seen by the learner (not the reported metrics). Default
    ``1 / num_assets``: the per-asset mean of the shared reward, so value targets
    stay O(10) whatever the network size."""

    def __post_init__(self) -> None:
        require(0 < self.gamma <= 1, "gamma", self.gamma, "must be in (0, 1]")
        if self.gae_lambda is not None:
            require(0 <= self.gae_lambda <= 1, "gae_lambda", self.gae_lambda, "must be in [0, 1]")
        for name in ("actor_lr", "critic_lr", "grad_clip", "clip_param", "vf_clip_param"):
            require(getattr(self, name) > 0, name, getattr(self, name), "must be > 0")
        require(self.entropy_coeff >= 0, "entropy_coeff", self.entropy_coeff, "must be >= 0")
        if self.reward_scale is not None:
            require(self.reward_scale > 0, "reward_scale", self.reward_scale, "must be > 0")
        require(self.train_batch_size >= 1, "train_batch_size", self.train_batch_size, "must be >= 1")
        require(self.num_epochs >= 1, "num_epochs", self.num_epochs, "must be >= 1")
        if self.name == "a2c":
            require(self.num_epochs == 1, "num_epochs", self.num_epochs, "must be 1 for a2c")
        if self.minibatch_size is not None:
            require(1 <= self.minibatch_size <= self.train_batch_size, "minibatch_size", self.minibatch_size,
                    f"must be in [1, train_batch_size={self.train_batch_size}]")

    @property
    def lambda_(self) -> float:
        if self.gae_lambda is not None:
            return self.gae_lambda
        return 0.0 if self.name == "a2c" else 0.95


@dataclass(frozen=True)
class ModelSection:
    """The ``model`` section: actor and critic architecture (thesis 3.3.5.1)."""

    critic: Literal["maac", "convmaac", "iac"] = "convmaac"
    """Centralised FCN critic (``maac``), GCN critic (``convmaac``) or local critic (``iac``)."""
    actor: Literal["local", "comm"] = "local"
    """``local``: the actor reads its own observation. ``comm``: commMAAC, the actor also
    attends over its graph neighbours' encodings (thesis eq. 3.12-3.13)."""
    actor_hidden: tuple[int, ...] = (64, 64)
    """Widths of the actor's FCN layers (thesis: 2 layers)."""
    critic_hidden: tuple[int, ...] = (128, 128)
    """Widths of the critic's FCN layers (convMAAC: encoder and head)."""
    gcn_hidden: int = 64
    """Width of the two GCN layers (``convmaac``)."""
    use_lstm: bool = False
    """Put a 2-layer LSTM after the actor's FCN (thesis: yes; off by default because on
    this machine the FCN actor trains as well and twice as fast, see docs/results)."""
    critic_lstm: bool = False
    """Put a 2-layer LSTM after the critic's features too (requires ``use_lstm``)."""
    lstm_cell_size: int = 64
    """LSTM width."""
    attention_heads: int = 4
    """commMAAC: attention heads (M in eq. 3.13)."""
    attention_dim: int = 16
    """commMAAC: width of each head's query/key/value."""
    attention_temperature: float = 1.0
    """commMAAC: tau in eq. 3.12."""
    max_seq_len: int = 20
    """Length of the sequences the LSTM is trained on."""

    def __post_init__(self) -> None:
        for name in ("actor_hidden", "critic_hidden"):
            value = getattr(self, name)
            require(len(value) >= 1 and all(w >= 1 for w in value), name, value, "must be a non-empty list of widths >= 1")
        require(self.gcn_hidden >= 1, "gcn_hidden", self.gcn_hidden, "must be >= 1")
        require(self.lstm_cell_size >= 1, "lstm_cell_size", self.lstm_cell_size, "must be >= 1")
        require(self.max_seq_len >= 1, "max_seq_len", self.max_seq_len, "must be >= 1")
        require(not self.critic_lstm or self.use_lstm, "critic_lstm", self.critic_lstm, "requires use_lstm: true")
        require(self.attention_heads >= 1, "attention_heads", self.attention_heads, "must be >= 1")
        require(self.attention_dim >= 1, "attention_dim", self.attention_dim, "must be >= 1")
        require(self.attention_temperature > 0, "attention_temperature", self.attention_temperature, "must be > 0")


@dataclass(frozen=True)
class TrainingSection:
    """The ``training`` section: run length, seed, resources, checkpoints and output."""

    iterations: int = 20
    """Training iterations (each collects ``algorithm.train_batch_size`` env steps)."""
    seed: int = 0
    """Seed of the run (RLlib, torch, numpy and the env's episode stream)."""
    num_env_runners: int = 0
    """Remote EnvRunner actors; 0 samples in the trial's own process (best on 2 cores)."""
    num_envs_per_env_runner: int = 1
    """Vectorised sub-envs per EnvRunner."""
    num_cpus_for_main_process: int = 1
    """CPUs reserved for the trial's main process (driver + local learner)."""
    agent_view: Literal["per_agent", "joint"] = "per_agent"
    """``per_agent``: one RLlib agent per asset sharing one module (the default).
    ``joint``: the fast path, the whole network as one RLlib agent whose action is
    one action per asset from the same shared actor (same A2C gradient with a
    shared reward and centralised critic; not for IAC or the LSTM actor)."""
    checkpoint_every: int = 10
    """Checkpoint every N iterations (and always at the end)."""
    keep_checkpoints: int = 3
    """Keep the best K checkpoints by ``checkpoint_metric``."""
    checkpoint_metric: str = "env_runners/episode_return_mean"
    """Result key (``/``-separated) that ranks checkpoints; higher is better. The
    default is the (sampled) return, which the reward trades off between
    availability and maintenance cost; availability alone favours over-maintaining."""
    output_dir: str = "results"
    """Where experiment directories go (relative to the working directory)."""
    name: Optional[str] = None
    """Experiment directory name; default ``<config file stem>-<timestamp>``."""
    restart_failed_env_runners: bool = True
    """Replace an EnvRunner that died (its env raised, its process was lost) with a fresh
    copy and keep training (RLlib ``fault_tolerance``); needs ``num_env_runners >= 1``."""
    max_env_runner_restarts: int = 1000
    """How many EnvRunner restarts a trial tolerates."""
    env_runner_restart_delay_s: float = 1.0
    """Seconds between EnvRunner restarts (RLlib's default is 60)."""
    restart_failed_sub_environments: bool = False
    """Recreate a failed sub-env inside its EnvRunner instead of restarting the runner."""
    max_trial_failures: int = 0
    """Tune retries a failed trial from its last checkpoint this many times (-1: forever)."""
    min_env_steps_per_iteration: Optional[int] = None
    """An iteration keeps sampling until it has this many new env steps (RLlib
    ``min_sample_timesteps_per_iteration``). Set it to ``algorithm.train_batch_size`` so
    that an iteration whose EnvRunner died waits for the restarted one instead of
    reporting an iteration without samples. Default: no minimum."""
    experiment_state_every_s: float = 2.0
    """How often Tune saves the sweep's state (trial statuses) that ``--resume`` reads; a
    driver killed sooner than this after a trial finished would resume that trial."""
    fault_injection_step: Optional[int] = None
    """Testing only: an env of a remote EnvRunner raises once at this step of its life
    (the one-shot is recorded in ``fault_injection_marker``)."""
    fault_injection_marker: Optional[str] = None
    """Absolute path of the file that records that the injected fault has happened."""

    def __post_init__(self) -> None:
        require(self.iterations >= 1, "iterations", self.iterations, "must be >= 1")
        require(self.max_env_runner_restarts >= 0, "max_env_runner_restarts", self.max_env_runner_restarts,
                "must be >= 0")
        require(self.env_runner_restart_delay_s >= 0, "env_runner_restart_delay_s", self.env_runner_restart_delay_s,
                "must be >= 0")
        require(self.max_trial_failures >= -1, "max_trial_failures", self.max_trial_failures, "must be >= -1")
        if self.min_env_steps_per_iteration is not None:
            require(self.min_env_steps_per_iteration >= 1, "min_env_steps_per_iteration",
                    self.min_env_steps_per_iteration, "must be >= 1")
        require(self.experiment_state_every_s > 0, "experiment_state_every_s", self.experiment_state_every_s,
                "must be > 0")
        if self.fault_injection_step is not None:
            require(self.fault_injection_step >= 1, "fault_injection_step", self.fault_injection_step, "must be >= 1")
            require(bool(self.fault_injection_marker) and os.path.isabs(self.fault_injection_marker),
                    "fault_injection_marker", self.fault_injection_marker,
                    "must be an absolute path when fault_injection_step is set")
        require(self.num_env_runners >= 0, "num_env_runners", self.num_env_runners, "must be >= 0")
        require(self.num_envs_per_env_runner >= 1, "num_envs_per_env_runner", self.num_envs_per_env_runner, "must be >= 1")
        require(self.num_cpus_for_main_process >= 1, "num_cpus_for_main_process", self.num_cpus_for_main_process,
                "must be >= 1")
        require(self.checkpoint_every >= 1, "checkpoint_every", self.checkpoint_every, "must be >= 1")
        require(self.keep_checkpoints >= 1, "keep_checkpoints", self.keep_checkpoints, "must be >= 1")

    @property
    def cpus_per_trial(self) -> int:
        """CPUs one trial asks Ray for (main process + one per remote EnvRunner)."""
        return self.num_cpus_for_main_process + self.num_env_runners


@dataclass(frozen=True)
class TuneSection:
    """The ``tune`` section, read by ``coopmarl tune``: the sweep."""

    grid: dict[str, tuple[Any, ...]] = field(default_factory=dict)
    """Dotted experiment key -> list of values; the sweep is their Cartesian product
    (e.g. ``{training.seed: [0, 1, 2], algorithm.actor_lr: [1.0e-4, 3.0e-4]}``)."""
    max_concurrent_trials: Optional[int] = None
    """Trials run at once; default: as many as the cluster's CPUs fit."""
    metric: str = "env_runners/episode_return_mean"
    """Result key used to pick the best trial (default: the return, the RL objective)."""
    mode: Literal["max", "min"] = "max"
    """Whether ``metric`` is maximised or minimised."""

    def __post_init__(self) -> None:
        for key, values in self.grid.items():
            require(len(values) >= 1, f"grid.{key}", list(values), "must list at least one value")
            require(not key.startswith("tune."), f"grid.{key}", key, "cannot sweep the tune section itself")
        if self.max_concurrent_trials is not None:
            require(self.max_concurrent_trials >= 1, "max_concurrent_trials", self.max_concurrent_trials, "must be >= 1")


#: ``algorithm.name`` -> the dataclass of the ``algorithm`` section. Other
#: domains register their own (e.g. AlphaZero's search settings) with
#: :func:`register_algorithm_section`; the Algorithm classes are in
#: :data:`rllib_ext.algorithms.ALGORITHMS`.
ALGORITHM_SECTIONS: dict[str, type] = {"a2c": AlgorithmSection, "ppo": AlgorithmSection}

#: ``env.name`` -> function(experiment) -> RLlib AlgorithmConfig.
BUILDERS: dict[str, Any] = {}


def register_algorithm_section(name: str, cls: type) -> None:
    ALGORITHM_SECTIONS[name] = cls


def register_builder(env_name: str, builder) -> None:
    BUILDERS[env_name] = builder


def _ensure_sections() -> None:
    """Register the sections of domains whose config modules are cheap to import (no ray/torch)."""
    if "eccles" not in ALGORITHM_SECTIONS:
        from rllib_ext.comm.registry import register_sections

        register_sections()


def _parse_algorithm(value, raw):
    _ensure_sections()
    value = dict(value or {})
    name = value.get("name", "a2c")
    if name not in ALGORITHM_SECTIONS:
        raise ConfigError(f"algorithm.name: {name!r} is not one of {sorted(ALGORITHM_SECTIONS)}")
    return from_mapping(ALGORITHM_SECTIONS[name], value, prefix="algorithm")


def _section(cls, name):
    def parse(value, raw):
        return from_mapping(cls, value or {}, prefix=name)
    return parse


#: ``env.name`` -> the dataclass of that domain's ``model`` section (default :class:`ModelSection`).
MODEL_SECTIONS: dict[str, type] = {}


def register_model_section(env_name: str, cls: type) -> None:
    MODEL_SECTIONS[env_name] = cls


def _parse_model(value, raw):
    _ensure_sections()
    if "warehouse" not in MODEL_SECTIONS:
        from rllib_ext.warehouse_config import WarehouseModelSection

        register_model_section("warehouse", WarehouseModelSection)
    env = raw.get("env")
    env_name = env.get("name") if isinstance(env, dict) else None
    return from_mapping(MODEL_SECTIONS.get(env_name, ModelSection), value or {}, prefix="model")


exp_mod.register_section("algorithm", _parse_algorithm)
exp_mod.register_section("model", _parse_model)
for _cls, _name in ((TrainingSection, "training"), (TuneSection, "tune")):
    exp_mod.register_section(_name, _section(_cls, _name))


# ------------------------------------------------------------ translation
def sections(experiment: exp_mod.Experiment) -> tuple[AlgorithmSection, ModelSection, TrainingSection]:
    s = experiment.sections
    return (s.get("algorithm") or AlgorithmSection(), s.get("model") or ModelSection(),
            s.get("training") or TrainingSection())


def build_algorithm_config(experiment: exp_mod.Experiment):
    """The RLlib AlgorithmConfig for ``experiment``, from the builder registered for its env."""
    _ensure_builders()
    builder = BUILDERS.get(experiment.env.name)
    if builder is None:
        raise ConfigError(f"env.name: no training is implemented for {experiment.env.name!r} yet "
                          f"(trainable envs: {sorted(BUILDERS)})")
    config = builder(experiment)
    config.coopmarl_experiment = experiment.raw
    return config


def _ensure_builders() -> None:
    if "maintenance" not in BUILDERS:
        register_builder("maintenance", build_maintenance_config)
    if "warehouse" not in BUILDERS:
        from rllib_ext.warehouse_training import build_warehouse_config

        register_builder("warehouse", build_warehouse_config)
    if "referential" not in BUILDERS:
        from rllib_ext.comm.registry import register_builders

        register_builders()
    if "binpack" not in BUILDERS:  # AlphaZero with Ranked Reward (rllib_ext.alphazero)
        from rllib_ext.alphazero import register as register_alphazero

        register_alphazero()


def build_maintenance_config(experiment: exp_mod.Experiment):
    """CoopPPOConfig / A2CConfig for a maintenance experiment (MAAC, convMAAC, IAC)."""
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    from rllib_ext.algorithms import ALGORITHMS
    from rllib_ext.callbacks import MaintenanceMetrics
    from rllib_ext.maintenance_env import module_model_config, register
    from rllib_ext.modules.maintenance import MaintenanceActorCritic

    from rllib_ext.maintenance_env import register_joint
    from rllib_ext.modules.maintenance import JointMaintenanceActorCritic

    algo, model, training = sections(experiment)
    joint = training.agent_view == "joint"
    if joint and model.critic == "iac":
        raise ConfigError("training.agent_view: 'joint' needs a centralised critic (model.critic maac|convmaac), not iac")
    if joint and model.use_lstm:
        raise ConfigError("training.agent_view: 'joint' does not support model.use_lstm yet")
    env_name = register_joint() if joint else register()
    algo_class, config_class = ALGORITHMS[algo.name]
    env_config = experiment.env.config
    model_config = module_model_config(env_config) | {
        "critic": model.critic,
        "actor": model.actor,
        "critic_lstm": model.critic_lstm,
        "attention_heads": model.attention_heads,
        "attention_dim": model.attention_dim,
        "attention_temperature": model.attention_temperature,
        "actor_hidden": list(model.actor_hidden),
        "critic_hidden": list(model.critic_hidden),
        "gcn_hidden": model.gcn_hidden,
        "use_lstm": model.use_lstm,
        "lstm_cell_size": model.lstm_cell_size,
        "max_seq_len": model.max_seq_len,
    }
    from envs.common.config import to_mapping

    config = (
        config_class()
        .environment(env_name, env_config=to_mapping(env_config) | {
            "reward_scale": algo.reward_scale if algo.reward_scale is not None else 1.0 / env_config.num_assets})
        .framework("torch")
        .env_runners(
            num_env_runners=training.num_env_runners,
            num_envs_per_env_runner=training.num_envs_per_env_runner,
            rollout_fragment_length="auto",
        )
        .callbacks(MaintenanceMetrics)
        .debugging(seed=training.seed)
    )
    # None: no minibatching, the whole batch in one step per epoch
    apply_algorithm_section(config, algo, training, minibatch_size=algo.minibatch_size)
    if not joint:
        config.multi_agent(policies={"shared"}, policy_mapping_fn=_shared_policy)
    # A single RLModuleSpec (not a MultiRLModuleSpec) so that RLlib builds the
    # EnvRunners' copy with inference_only=True, i.e. without the critic.
    config.rl_module(rl_module_spec=RLModuleSpec(
        module_class=JointMaintenanceActorCritic if joint else MaintenanceActorCritic,
        model_config=model_config))
    apply_fault_tolerance(config, training)
    return config


def apply_algorithm_section(config, algo: AlgorithmSection, training: TrainingSection, *, minibatch_size):
    """Resources, the local learner with its two learning rates, and the A2C/PPO hyperparameters."""
    config.resources(num_cpus_for_main_process=training.num_cpus_for_main_process)
    config.learners(num_learners=0, learner_config_dict={"actor_lr": algo.actor_lr, "critic_lr": algo.critic_lr})
    config.training(
        gamma=algo.gamma,
        lambda_=algo.lambda_,
        lr=algo.actor_lr,
        grad_clip=algo.grad_clip,
        grad_clip_by="global_norm",
        entropy_coeff=algo.entropy_coeff,
        vf_loss_coeff=algo.vf_loss_coeff,
        vf_clip_param=algo.vf_clip_param,
        clip_param=algo.clip_param,
        train_batch_size_per_learner=algo.train_batch_size,
        minibatch_size=minibatch_size,
        num_epochs=algo.num_epochs,
        use_kl_loss=False,
    )
    return config


def apply_fault_tolerance(config, training: TrainingSection):
    """EnvRunner restarts (RLlib ``fault_tolerance``) and the test-only injected env fault."""
    config.fault_tolerance(
        restart_failed_env_runners=training.restart_failed_env_runners,
        max_num_env_runner_restarts=training.max_env_runner_restarts,
        delay_between_env_runner_restarts_s=training.env_runner_restart_delay_s,
        restart_failed_sub_environments=training.restart_failed_sub_environments,
    )
    if training.min_env_steps_per_iteration is not None:
        config.reporting(min_sample_timesteps_per_iteration=training.min_env_steps_per_iteration)
    if training.fault_injection_step is not None:
        # Read (and removed) by the RLlib env wrappers, e.g. rllib_ext.maintenance_env.
        config.env_config = dict(config.env_config) | {
            "_fault_injection_step": training.fault_injection_step,
            "_fault_injection_marker": training.fault_injection_marker,
        }
    return config


def _shared_policy(agent_id, episode=None, **kwargs) -> str:
    """Every asset uses the one shared module (parameter sharing)."""
    return "shared"


def resolve_trial_config(config: Any):
    """Inside a trial: rebuild the AlgorithmConfig from a coopmarl param space, else pass through."""
    if isinstance(config, dict) and "coopmarl_experiment" in config:
        experiment = exp_mod.validate(exp_mod.apply_grid(config["coopmarl_experiment"], config.get("grid") or {}))
        return build_algorithm_config(experiment)
    return config


def check_resources(training: TrainingSection, available_cpus: float) -> None:
    """Fail fast (ConfigError) when one trial cannot be scheduled on the cluster (the 2-core trap)."""
    need = training.cpus_per_trial
    if need > available_cpus:
        raise ConfigError(
            f"training.num_env_runners: a trial needs {need} CPUs (num_cpus_for_main_process="
            f"{training.num_cpus_for_main_process} + num_env_runners={training.num_env_runners}) but the cluster "
            f"has {available_cpus:g}; lower training.num_env_runners (0 samples in the trial's own process)"
        )


def local_cpus() -> int:
    return os.cpu_count() or 1


# algorithm.name: alphazero (a Ray/torch-free module; imported last because it imports this one)
import rllib_ext.alphazero.config  # noqa: E402,F401
