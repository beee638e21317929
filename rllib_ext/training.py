"""Experiment sections for learning, and their translation into an RLlib AlgorithmConfig.

An experiment YAML for training adds these sections to ``env``::

    algorithm: {name: a2c, actor_lr: 1.0e-4, critic_lr: 5.0e-4, grad_clip: 1.0}
    model:     {critic: convmaac, use_lstm: true}
    training:  {iterations: 100, seed: 0, num_env_runners: 0}
    tune:      {grid: {training.seed: [0, 1, 2]}}     # only read by `coopmarl tune`

``tune`` also takes ``num_samples``, a ``search_space`` of distributions, a ``scheduler``
(fifo, asha, pbt, pb2) and a ``search`` (random, optuna): :class:`TuneSection`, mapped onto
Tune's own objects by :mod:`rllib_ext.tuning`.

Each section is a frozen dataclass below; every field is documented and
validated, and YAML maps 1:1 onto it. :func:`build_algorithm_config` is the
only place that knows RLlib's names for these settings.

How Tune sees an experiment: the param space is
``{"coopmarl_experiment": <validated raw YAML dict>, "grid": {dotted key: value}}``;
:class:`rllib_ext.learners.CoopPPO` rebuilds the AlgorithmConfig inside the
trial from the experiment with the grid values applied, so a trial's
``params.json`` holds its exact config and seed.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import os
from dataclasses import dataclass, field
from typing import Any, Literal, Optional, Union

from envs.common.config import ConfigError, from_mapping, require
from rllib_ext import domains
from rllib_ext import experiment as exp_mod
from rllib_ext.sizes import MAX_EPOCHS, MAX_TRAIN_BATCH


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
    entropy_floor: Optional[float] = None
    """Entropy floor in nats per decision (default: none). The loss adds
    ``entropy_floor_coeff * mean_i max(0, entropy_floor - H_i)`` over the batch's decisions, so
    only decisions whose policy entropy fell below the floor are pushed back up. On joint samples
    with per-agent semantics ``H_i`` is the mean over the agents. Against policies that turn
    deterministic and deadlock late in training (the warehouse's HSNAC at the thesis preset)."""
    entropy_floor_coeff: Optional[float] = None
    """Weight of the entropy-floor penalty (default 1.0; only with ``entropy_floor``)."""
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
        if self.entropy_floor is not None:
            require(self.entropy_floor > 0, "entropy_floor", self.entropy_floor, "must be > 0 nats")
        if self.entropy_floor_coeff is not None:
            require(
                self.entropy_floor is not None,
                "entropy_floor_coeff",
                self.entropy_floor_coeff,
                "does nothing without algorithm.entropy_floor",
            )
            require(self.entropy_floor_coeff > 0, "entropy_floor_coeff", self.entropy_floor_coeff, "must be > 0")
        if self.reward_scale is not None:
            require(self.reward_scale > 0, "reward_scale", self.reward_scale, "must be > 0")
        require(
            1 <= self.train_batch_size <= MAX_TRAIN_BATCH,
            "train_batch_size",
            self.train_batch_size,
            f"must be in [1, {MAX_TRAIN_BATCH}]",
        )
        require(1 <= self.num_epochs <= MAX_EPOCHS, "num_epochs", self.num_epochs, f"must be in [1, {MAX_EPOCHS}]")
        if self.name == "a2c":
            require(self.num_epochs == 1, "num_epochs", self.num_epochs, "must be 1 for a2c")
        if self.minibatch_size is not None:
            require(
                1 <= self.minibatch_size <= self.train_batch_size,
                "minibatch_size",
                self.minibatch_size,
                f"must be in [1, train_batch_size={self.train_batch_size}]",
            )

    @property
    def lambda_(self) -> float:
        if self.gae_lambda is not None:
            return self.gae_lambda
        return 0.0 if self.name == "a2c" else 0.95


#: URI schemes of ``training.output_dir`` that go to Tune's storage as URIs (pyarrow filesystems).
STORAGE_SCHEMES = ("file", "s3", "gs", "gcs", "hdfs", "abfs", "abfss", "az")
#: Largest ``training.seed`` (RLlib passes it, plus per-runner offsets, to numpy's 32-bit legacy seeding).
MAX_SEED = 2**31 - 1
#: Largest ``training.num_env_runners`` (one Ray actor, and at least one CPU, each).
MAX_ENV_RUNNERS = 1024
#: Largest ``training.num_envs_per_env_runner`` (every sub-env is held in the EnvRunner's memory).
MAX_ENVS_PER_RUNNER = 10_000


@dataclass(frozen=True)
class TrainingSection:
    """The ``training`` section: run length, seed, resources, checkpoints and output."""

    iterations: int = 20
    """Training iterations (each collects ``algorithm.train_batch_size`` env steps)."""
    seed: int = 0
    """Seed of the run (RLlib, torch, numpy and the env's episode stream); in [0, 2**31 - 1]
    (RLlib seeds numpy's legacy generator, which takes 32-bit seeds, with offsets per EnvRunner)."""
    num_env_runners: int = 0
    """Remote EnvRunner actors; 0 samples in the trial's own process (best on 2 cores); at most 1024."""
    num_envs_per_env_runner: int = 1
    """Vectorised sub-envs per EnvRunner; at most 10,000."""
    num_cpus_for_main_process: int = 1
    """CPUs reserved for the trial's main process (driver + local learner)."""
    agent_view: Literal["per_agent", "joint"] = "per_agent"
    """``per_agent``: one RLlib agent per asset sharing one module (the default).
    ``joint``: the fast path, the whole network as one RLlib agent whose action is
    one action per asset from the same shared actor (same A2C gradient with a
    shared reward and centralised critic; not for IAC or the LSTM actor)."""
    sampler: Literal["rllib", "vector"] = "rllib"
    """``rllib``: RLlib's stock EnvRunner steps the domain's RLlib env. ``vector``:
    :class:`rllib_ext.vector_runner.VectorEnvRunner` steps the domain's numpy vector view,
    ``num_envs_per_env_runner`` copies in lockstep with one forward pass per step
    (domains with a ``vector_env`` hook; same learner, weight sync, restarts, metrics);
    for a domain with a ``vector_runner`` instead (the warehouse), that runner:
    :class:`rllib_ext.ma_vector_runner.MultiAgentVectorEnvRunner` steps the sub-envs of the
    domain's own MultiAgentEnv with one forward pass per module per step."""
    checkpoint_every: int = 5
    """Checkpoint every N iterations (and always at the end). A driver or trial killed
    without warning (SIGKILL, a lost node) loses at most ``N - 1`` iterations per trial:
    ``--resume`` and Tune's retries continue from the last checkpoint."""
    keep_checkpoints: int = 3
    """Keep the best K checkpoints by ``checkpoint_metric``, plus always the latest one
    (what ``--resume`` and a retried trial continue from)."""
    checkpoint_metric: str = "env_runners/episode_return_mean"
    """Result key (``/``-separated) that ranks checkpoints; higher is better. The
    default is the (sampled) return, which the reward trades off between
    availability and maintenance cost; availability alone favours over-maintaining."""
    output_dir: str = "results"
    """Where experiment directories go: a local path (relative to the working directory), or a
    URI that Tune's storage opens as it is (``s3://bucket/runs``, ``gs://...``, ``file:///abs/path``;
    schemes :data:`STORAGE_SCHEMES`). Under remote storage the driver's lock and the MLflow/W&B
    files stay on this machine."""
    name: Optional[str] = None
    """Experiment directory name; default ``<config file stem>-<timestamp>``."""
    loggers: tuple[Literal["tensorboard", "csv", "json", "mlflow", "wandb"], ...] = ("tensorboard", "csv", "json")
    """Where Tune writes each trial's results (its own logger callbacks): ``tensorboard``
    (event files), ``csv`` (``progress.csv``), ``json`` (``result.json`` and ``params.json``,
    required: ``coopmarl plot``, ``replay`` and ``--resume`` read them), ``mlflow`` (one MLflow
    run per trial in experiment ``name``; tracking URI ``$MLFLOW_TRACKING_URI``, else the local
    file store ``<output_dir>/mlruns``; needs ``coopmarl[mlflow]``) and ``wandb`` (project
    ``$WANDB_PROJECT`` or ``coopmarl``, group ``name``; offline unless ``$WANDB_MODE`` says
    otherwise, files under ``<output_dir>/wandb``; needs ``coopmarl[wandb]``). Every logger
    names a metric by its ``/``-joined result key (``env_runners/episode_return_mean``);
    TensorBoard puts Tune's ``ray/tune/`` in front."""
    restart_failed_env_runners: bool = True
    """Replace an EnvRunner that died (its env raised, its process was lost) with a fresh
    copy and keep training (RLlib ``fault_tolerance``); needs ``num_env_runners >= 1``."""
    max_env_runner_restarts: int = 1000
    """How many EnvRunner restarts a trial tolerates."""
    env_runner_restart_delay_s: float = 1.0
    """Seconds between EnvRunner restarts (RLlib's default is 60)."""
    restart_failed_sub_environments: bool = False
    """Recreate a failed sub-env inside its EnvRunner instead of restarting the runner."""
    max_trial_failures: int = 1
    """Tune retries a failed trial (an error in its process, a lost node) from its last
    checkpoint this many times (from the start when it has none yet; -1: forever; 0: never).
    The default survives one failure per trial."""
    min_env_steps_per_iteration: Optional[int] = None
    """An iteration keeps sampling until it has this many new env steps (RLlib
    ``min_sample_timesteps_per_iteration``). Set it to ``algorithm.train_batch_size`` so
    that an iteration whose EnvRunner died waits for the restarted one instead of
    reporting an iteration without samples. Default: no minimum."""
    experiment_state_every_s: float = 2.0
    """How often Tune saves the sweep's state (trial statuses) that ``--resume`` reads; a
    driver killed sooner than this after a trial finished would resume that trial."""
    init_from: Optional[str] = None
    """A coopmarl checkpoint directory whose RLModule weights start this run (fine-tuning, or a
    curriculum from a smaller env): before the first iteration every module takes the parameters of
    the checkpoint's module with the same id, and the EnvRunners get them. The optimizers, the
    iteration count and a domain's own state (binpack's Ranked-Reward buffer, the referential
    carousel) start fresh. A trial that restores its own checkpoint (``--resume``, a retry) continues
    from that one instead. A relative path is read from the working directory of ``coopmarl``.
    RLlib restores modules by unpickling: start only from checkpoints you trust."""
    init_from_mismatch: Literal["error", "fresh"] = "error"
    """What happens to a parameter of this run's module that the checkpoint's module lacks or holds
    with another shape (a critic over a larger layout's observation): ``error`` (the trial fails
    naming the module, the parameter and both shapes) or ``fresh`` (that parameter keeps this run's
    initial value; each checkpoint of the run lists them in its ``init_from.json``). A module
    the checkpoint lacks is always an error."""
    fault_injection_step: Optional[int] = None
    """Testing only: an env of a remote EnvRunner raises once at this step of its life
    (the one-shot is recorded in ``fault_injection_marker``)."""
    fault_injection_marker: Optional[str] = None
    """Absolute path of the file that records that the injected fault has happened."""

    def __post_init__(self) -> None:
        require(self.iterations >= 1, "iterations", self.iterations, "must be >= 1")
        scheme, sep, rest = self.output_dir.partition("://")
        if sep:
            require(
                scheme.lower() in STORAGE_SCHEMES,
                "output_dir",
                self.output_dir,
                f"has an unsupported scheme {scheme!r} (Tune storage: {', '.join(STORAGE_SCHEMES)})",
            )
            if scheme.lower() == "file":
                require(
                    rest.startswith("/"),
                    "output_dir",
                    self.output_dir,
                    "must be file:///ABSOLUTE/PATH (no host, an absolute path)",
                )
            else:
                require(bool(rest.strip("/")), "output_dir", self.output_dir, "names no bucket or path")
        require(0 <= self.seed <= MAX_SEED, "seed", self.seed, f"must be in [0, {MAX_SEED}]")
        require(
            self.num_env_runners <= MAX_ENV_RUNNERS,
            "num_env_runners",
            self.num_env_runners,
            f"must be <= {MAX_ENV_RUNNERS}",
        )
        require(
            self.num_envs_per_env_runner <= MAX_ENVS_PER_RUNNER,
            "num_envs_per_env_runner",
            self.num_envs_per_env_runner,
            f"must be <= {MAX_ENVS_PER_RUNNER}",
        )
        if self.name is not None:
            # one directory under output_dir: a path here would write outside it
            require(
                bool(self.name)
                and self.name not in (".", "..")
                and not set(self.name) & set("/\\\0")
                and not self.name.startswith("."),
                "name",
                self.name,
                "must be a plain directory name (no '/', no leading '.')",
            )
        require(
            "json" in self.loggers,
            "loggers",
            list(self.loggers),
            "must include json (coopmarl plot, replay and --resume read result.json and params.json)",
        )
        require(len(set(self.loggers)) == len(self.loggers), "loggers", list(self.loggers), "lists a logger twice")
        require(
            self.max_env_runner_restarts >= 0, "max_env_runner_restarts", self.max_env_runner_restarts, "must be >= 0"
        )
        require(
            self.env_runner_restart_delay_s >= 0,
            "env_runner_restart_delay_s",
            self.env_runner_restart_delay_s,
            "must be >= 0",
        )
        require(self.max_trial_failures >= -1, "max_trial_failures", self.max_trial_failures, "must be >= -1")
        if self.min_env_steps_per_iteration is not None:
            require(
                self.min_env_steps_per_iteration >= 1,
                "min_env_steps_per_iteration",
                self.min_env_steps_per_iteration,
                "must be >= 1",
            )
        require(
            self.experiment_state_every_s > 0, "experiment_state_every_s", self.experiment_state_every_s, "must be > 0"
        )
        if self.fault_injection_step is not None:
            require(self.fault_injection_step >= 1, "fault_injection_step", self.fault_injection_step, "must be >= 1")
            require(
                bool(self.fault_injection_marker) and os.path.isabs(self.fault_injection_marker),
                "fault_injection_marker",
                self.fault_injection_marker,
                "must be an absolute path when fault_injection_step is set",
            )
        if self.init_from is not None:
            require(bool(self.init_from.strip()), "init_from", self.init_from, "must name a checkpoint directory")
            require(
                "://" not in self.init_from,
                "init_from",
                self.init_from,
                "must be a checkpoint directory on this machine (no URI)",
            )
        require(self.num_env_runners >= 0, "num_env_runners", self.num_env_runners, "must be >= 0")
        require(
            self.num_envs_per_env_runner >= 1, "num_envs_per_env_runner", self.num_envs_per_env_runner, "must be >= 1"
        )
        require(
            self.num_cpus_for_main_process >= 1,
            "num_cpus_for_main_process",
            self.num_cpus_for_main_process,
            "must be >= 1",
        )
        require(self.checkpoint_every >= 1, "checkpoint_every", self.checkpoint_every, "must be >= 1")
        require(self.keep_checkpoints >= 1, "keep_checkpoints", self.keep_checkpoints, "must be >= 1")

    @property
    def cpus_per_trial(self) -> int:
        """CPUs one trial asks Ray for (main process + one per remote EnvRunner)."""
        return self.num_cpus_for_main_process + self.num_env_runners


#: The distributions of ``tune.search_space`` and of a population-based scheduler's ``mutations``.
DISTRIBUTION_KINDS = ("choice", "uniform", "loguniform", "randint", "grid")


@dataclass(frozen=True)
class Distribution:
    """One search-space entry, written ``{KIND: ARGS}`` in YAML (e.g. ``{loguniform: [1.0e-4, 3.0e-3]}``).

    =============  ==============================  ===========================================
    kind           args                            Tune's sample type
    =============  ==============================  ===========================================
    ``choice``     ``[v1, v2, ...]`` (>= 1 value)  ``tune.choice`` (each value equally likely)
    ``uniform``    ``[low, high]``, low < high     ``tune.uniform`` (real)
    ``loguniform`` ``[low, high]``, 0 < low < high ``tune.loguniform`` (real, uniform in log)
    ``randint``    ``[low, high]`` integers        ``tune.randint``: low <= x < high (high excluded)
    ``grid``       ``[v1, v2, ...]`` (>= 1 value)  ``tune.grid_search`` (every value, crossed)
    =============  ==============================  ===========================================

    Built by :func:`parse_distribution`, which names the dotted key in every error.
    """

    kind: Literal["choice", "uniform", "loguniform", "randint", "grid"]
    """Which distribution (the single key of the YAML mapping)."""
    args: tuple[Any, ...]
    """Its values (``choice``/``grid``) or bounds ``(low, high)`` (the others)."""

    def __post_init__(self) -> None:
        kind, args = self.kind, list(self.args)
        require(kind in DISTRIBUTION_KINDS, "kind", kind, f"is not one of {list(DISTRIBUTION_KINDS)}")
        if kind in ("choice", "grid"):
            if not args:
                raise ConfigError(f"{kind} needs a list of at least one value, got {args}")
            return
        if kind == "randint":
            ok = (
                len(args) == 2
                and all(isinstance(a, int) and not isinstance(a, bool) for a in args)
                and args[0] < args[1]
            )
            if not ok:
                raise ConfigError(f"randint needs [low, high] integers with low < high (high excluded), got {args}")
            return
        numeric = len(args) == 2 and all(
            isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a) for a in args
        )
        if kind == "uniform" and not (numeric and args[0] < args[1]):
            raise ConfigError(f"uniform needs [low, high] with low < high, got {args}")
        if kind == "loguniform" and not (numeric and 0 < args[0] < args[1]):
            raise ConfigError(f"loguniform needs [low, high] with 0 < low < high, got {args}")

    def probe_values(self) -> tuple[Any, ...]:
        """Values that stand for the whole range when a key is validated before Ray starts:
        every listed value, or both ends (``randint``: ``low`` and ``high - 1``)."""
        if self.kind in ("choice", "grid"):
            return self.args
        if self.kind == "randint":
            return (self.args[0], self.args[1] - 1)
        return (float(self.args[0]), float(self.args[1]))

    def as_yaml(self) -> dict[str, list[Any]]:
        return {self.kind: list(self.args)}


def parse_distribution(value: Any, key: str) -> Distribution:
    """``{KIND: ARGS}`` (YAML) -> :class:`Distribution`; ConfigError naming ``key`` (the full dotted key)."""
    if isinstance(value, Distribution):
        return value
    if not isinstance(value, dict) or len(value) != 1:
        raise ConfigError(
            f"{key}: expected one distribution such as {{loguniform: [1.0e-4, 3.0e-3]}} "
            f"(one of {list(DISTRIBUTION_KINDS)}), got {value!r}"
        )
    ((kind, args),) = value.items()
    if kind not in DISTRIBUTION_KINDS:
        raise ConfigError(f"{key}: {kind!r} is not a distribution (one of {list(DISTRIBUTION_KINDS)})")
    if isinstance(args, (str, bytes)) or not isinstance(args, (list, tuple)):
        raise ConfigError(f"{key}: {kind} needs a list, got {args!r}")
    try:
        return Distribution(kind=kind, args=tuple(args))
    except ConfigError as err:
        raise ConfigError(f"{key}: {err}") from None


def _check_tune_key(key: str, where: str) -> None:
    if not isinstance(key, str) or not key or not all(key.split(".")):
        raise ConfigError(f"{where}: {key!r} is not a dotted experiment key such as algorithm.actor_lr")
    if key.split(".")[0] == "tune":
        raise ConfigError(f"{where}: {key!r} cannot sweep the tune section itself")


@dataclass(frozen=True)
class FifoSchedulerSection:
    """``tune.scheduler: {name: fifo}`` (the default): every trial runs ``training.iterations``."""

    name: Literal["fifo"] = "fifo"
    """Selects this scheduler (Tune's ``FIFOScheduler``)."""


@dataclass(frozen=True)
class AshaSchedulerSection:
    """``tune.scheduler: {name: asha, ...}``: asynchronous successive halving (Tune's ``ASHAScheduler``).

    Time is ``training_iteration``. At each rung (``grace_period``, ``grace_period *
    reduction_factor``, ...) a trial continues only if its ``tune.metric`` is in the top
    ``1 / reduction_factor`` of the trials that reached that rung; the others stop early.
    """

    name: Literal["asha"] = "asha"
    """Selects this scheduler."""
    grace_period: int = 1
    """Iterations every trial runs before it can be stopped (Tune's default 1)."""
    reduction_factor: float = 4.0
    """Keep the top ``1 / reduction_factor`` at each rung (Tune's default 4; 2 halves)."""
    max_t: Optional[int] = None
    """Iterations of the longest trial; default (and at most) ``training.iterations``."""
    brackets: int = 1
    """Hyperband brackets (Tune's default 1: plain ASHA)."""

    def __post_init__(self) -> None:
        require(self.grace_period >= 1, "grace_period", self.grace_period, "must be >= 1")
        require(self.reduction_factor > 1, "reduction_factor", self.reduction_factor, "must be > 1")
        require(self.brackets >= 1, "brackets", self.brackets, "must be >= 1")
        if self.max_t is not None:
            require(
                self.max_t >= self.grace_period, "max_t", self.max_t, f"must be >= grace_period ({self.grace_period})"
            )


def _parse_mutations(mutations: Any, allowed: tuple[str, ...], scheduler: str) -> dict[str, Distribution]:
    if not isinstance(mutations, dict) or not mutations:
        raise ConfigError(
            f"tune.scheduler.mutations: {scheduler} needs a mapping of at least one dotted key to a "
            f"distribution, e.g. {{algorithm.actor_lr: {{loguniform: [1.0e-4, 3.0e-3]}}}}, got {mutations!r}"
        )
    out = {}
    for key, value in mutations.items():
        where = f"tune.scheduler.mutations.{key}"
        _check_tune_key(key, where)
        dist = parse_distribution(value, where)
        if dist.kind not in allowed:
            raise ConfigError(f"{where}: {scheduler} mutates with {' or '.join(allowed)}, not {dist.kind}")
        out[key] = dist
    return out


@dataclass(frozen=True)
class PbtSchedulerSection:
    """``tune.scheduler: {name: pbt, ...}``: population-based training (Tune's ``PopulationBasedTraining``).

    The population is every trial of the sweep (``num_samples`` x the grid). Every
    ``perturbation_interval`` iterations a trial in the bottom ``quantile`` of ``tune.metric``
    copies the weights (and optimizer state) of one in the top ``quantile`` and continues with
    that trial's hyperparameters, mutated: each ``mutations`` key is resampled from its
    distribution with ``resample_probability``, else multiplied by one of
    ``perturbation_factors`` (``choice``: moved to a neighbouring listed value). A mutation key
    that is neither in ``tune.search_space`` nor in ``tune.grid`` starts from a sample of its
    mutation distribution. Every trial checkpoints each ``perturbation_interval`` iterations
    (this replaces ``training.checkpoint_every``) and keeps at least 4 checkpoints, so a donor's
    checkpoint is still there when a trial restores it. Trials beyond what the cluster runs at
    once wait PAUSED and resume from their checkpoints. Each exploit is logged in the experiment
    directory (``pbt_policy_<trial id>.txt``), which ``coopmarl replay`` replays.
    """

    name: Literal["pbt"] = "pbt"
    """Selects this scheduler."""
    mutations: dict[str, Any] = field(default_factory=dict)
    """Dotted experiment key -> distribution (required): ``choice`` (a list PBT steps through),
    ``uniform``, ``loguniform`` or ``randint``."""
    perturbation_interval: int = 4
    """Iterations between two exploit/explore decisions of a trial."""
    quantile: float = 0.25
    """Fraction of the population in the top and in the bottom quantile (Tune's ``quantile_fraction``), in (0, 0.5]."""
    resample_probability: float = 0.25
    """Probability of resampling a mutated key instead of perturbing it."""
    perturbation_factors: tuple[float, float] = (1.2, 0.8)
    """Factors a continuous key is multiplied by (one at random)."""
    burn_in_period: int = 0
    """Iterations before the first perturbation."""
    synch: bool = False
    """Synchronous PBT: every trial waits for the whole population at each interval."""

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "mutations", _parse_mutations(self.mutations, ("choice", "uniform", "loguniform", "randint"), "pbt")
        )
        _check_population_fields(self)
        require(
            0 <= self.resample_probability <= 1, "resample_probability", self.resample_probability, "must be in [0, 1]"
        )
        require(
            all(f > 0 for f in self.perturbation_factors),
            "perturbation_factors",
            list(self.perturbation_factors),
            "must be > 0",
        )


def _check_population_fields(section: Any) -> None:
    require(section.perturbation_interval >= 1, "perturbation_interval", section.perturbation_interval, "must be >= 1")
    require(0 < section.quantile <= 0.5, "quantile", section.quantile, "must be in (0, 0.5]")
    require(section.burn_in_period >= 0, "burn_in_period", section.burn_in_period, "must be >= 0")


@dataclass(frozen=True)
class Pb2SchedulerSection:
    """``tune.scheduler: {name: pb2, ...}``: PBT whose explore step is a GP bandit (Tune's ``PB2``).

    As ``pbt`` (population, checkpoints, logs, replay), but the new values come from a
    Gaussian-process upper confidence bound over ``mutations``, which must be ``uniform``
    bounds. Needs ``GPy`` and ``scikit-learn`` (``pip install GPy scikit-learn``).
    """

    name: Literal["pb2"] = "pb2"
    """Selects this scheduler."""
    mutations: dict[str, Any] = field(default_factory=dict)
    """Dotted experiment key -> ``{uniform: [low, high]}`` (Tune's ``hyperparam_bounds``)."""
    perturbation_interval: int = 4
    """Iterations between two exploit/explore decisions of a trial."""
    quantile: float = 0.25
    """Fraction of the population in the top and in the bottom quantile, in (0, 0.5]."""
    burn_in_period: int = 0
    """Iterations before the first perturbation."""
    synch: bool = False
    """Synchronous PB2."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "mutations", _parse_mutations(self.mutations, ("uniform",), "pb2"))
        _check_population_fields(self)


@dataclass(frozen=True)
class PbtReplaySchedulerSection:
    """``tune.scheduler: {name: pbt_replay, policy_file: ...}``: one trial that follows a PBT trial's
    schedule (Tune's ``PopulationBasedTrainingReplay``). ``coopmarl replay`` writes it for a trial
    that PBT perturbed; ``train`` runs it too. ``num_samples`` must be 1, with no grid or search space."""

    name: Literal["pbt_replay"] = "pbt_replay"
    """Selects this scheduler."""
    policy_file: str = ""
    """The ``pbt_policy_<trial id>.txt`` that PBT wrote into the experiment directory (required)."""

    def __post_init__(self) -> None:
        require(bool(self.policy_file), "policy_file", self.policy_file, "must name a pbt_policy_<trial id>.txt file")


#: ``tune.scheduler.name`` -> its section.
SCHEDULER_SECTIONS: dict[str, type] = {
    "fifo": FifoSchedulerSection,
    "asha": AshaSchedulerSection,
    "pbt": PbtSchedulerSection,
    "pb2": Pb2SchedulerSection,
    "pbt_replay": PbtReplaySchedulerSection,
}
SchedulerSection = Union[
    FifoSchedulerSection, AshaSchedulerSection, PbtSchedulerSection, Pb2SchedulerSection, PbtReplaySchedulerSection
]


@dataclass(frozen=True)
class SearchSection:
    """``tune.search``: how ``tune.search_space`` is sampled."""

    name: Literal["random", "optuna"] = "random"
    """``random`` (Tune's ``BasicVariantGenerator``: independent samples, grids crossed) or ``optuna``
    (Tune's ``OptunaSearch``, TPE by default: each sample conditioned on the results so far;
    needs ``pip install 'coopmarl[optuna]'``; every suggestion runs at every ``tune.grid`` point,
    Optuna seeing their mean (Tune's ``Repeater``); no ``grid`` distributions)."""
    seed: int = 0
    """Seed of the sampler (``random_state`` / Optuna's sampler seed). With ``pbt``/``pb2`` it also
    seeds the driver's ``random`` and ``numpy.random``, which Tune's PBT explore step draws from."""


def _sub_section(classes: dict[str, type], value: Any, key: str, default: str):
    """Parse ``tune.<key>`` (a mapping with a ``name``) into the section its name selects."""
    if value is None:
        value = {}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return value
    if isinstance(value, str):  # ``scheduler: asha`` is ``{name: asha}``
        value = {"name": value}
    if not isinstance(value, dict):
        raise ConfigError(f"tune.{key}: expected a mapping such as {{name: {next(iter(classes))}}}, got {value!r}")
    name = value.get("name", default)
    if name not in classes:
        raise ConfigError(f"tune.{key}.name: {name!r} is not one of {list(classes)}")
    cls = classes[name]
    valid = [f.name for f in dataclasses.fields(cls)]
    unknown = [k for k in value if k not in valid]
    if unknown:
        raise ConfigError(f"tune.{key}.{unknown[0]}: not a field of {key} {name!r} (its fields: {valid})")
    return from_mapping(cls, value, prefix=f"tune.{key}")


@dataclass(frozen=True)
class TuneSection:
    """The ``tune`` section, read by ``coopmarl tune``: the sweep.

    The trials are ``num_samples`` draws of ``search_space`` (by ``search``), each crossed with
    every point of ``grid``; ``scheduler`` decides when a trial stops, pauses or is perturbed.
    Every key is validated before Ray starts, and every search-space key by applying its
    :meth:`Distribution.probe_values` to the experiment (:mod:`rllib_ext.tuning`).
    """

    grid: dict[str, tuple[Any, ...]] = field(default_factory=dict)
    """Dotted experiment key -> list of values; the sweep is their Cartesian product
    (e.g. ``{training.seed: [0, 1, 2], algorithm.actor_lr: [1.0e-4, 3.0e-4]}``)."""
    max_concurrent_trials: Optional[int] = None
    """Trials run at once; default: as many as the cluster's CPUs fit. With ``pbt``/``pb2`` the
    whole population is created at once and the cluster's CPUs bound how many run (Tune's cap
    would shrink the population instead), so a value below that is an error."""
    metric: str = "env_runners/episode_return_mean"
    """Result key used to pick the best trial, and the one schedulers and searchers optimise
    (default: the return, the RL objective)."""
    mode: Literal["max", "min"] = "max"
    """Whether ``metric`` is maximised or minimised."""
    num_samples: int = 1
    """Samples of ``search_space``; each is crossed with every ``grid`` point (Tune's ``num_samples``)."""
    search_space: dict[str, Any] = field(default_factory=dict)
    """Dotted experiment key -> one :class:`Distribution` (``{choice: [...]}``, ``{uniform: [lo, hi]}``,
    ``{loguniform: [lo, hi]}``, ``{randint: [lo, hi]}``, ``{grid: [...]}``)."""
    scheduler: Any = None
    """``{name: fifo}`` (default), ``{name: asha, ...}``, ``{name: pbt, ...}``, ``{name: pb2, ...}`` or
    ``{name: pbt_replay, policy_file: ...}``: see :class:`AshaSchedulerSection`,
    :class:`PbtSchedulerSection`, :class:`Pb2SchedulerSection`, :class:`PbtReplaySchedulerSection`."""
    search: Any = None
    """``{name: random, seed: 0}`` (default) or ``{name: optuna, seed: 0}``: :class:`SearchSection`."""

    def __post_init__(self) -> None:
        for key, values in self.grid.items():
            require(len(values) >= 1, f"grid.{key}", list(values), "must list at least one value")
            require(not key.startswith("tune."), f"grid.{key}", key, "cannot sweep the tune section itself")
        if self.max_concurrent_trials is not None:
            require(
                self.max_concurrent_trials >= 1, "max_concurrent_trials", self.max_concurrent_trials, "must be >= 1"
            )
        require(self.num_samples >= 1, "num_samples", self.num_samples, "must be >= 1")
        space = {}
        for key, value in self.search_space.items():
            _check_tune_key(key, f"tune.search_space.{key}")
            if key in self.grid:
                raise ConfigError(f"tune.search_space.{key}: also in tune.grid; give a key one of them")
            space[key] = parse_distribution(value, f"tune.search_space.{key}")
        object.__setattr__(self, "search_space", space)
        scheduler = _sub_section(SCHEDULER_SECTIONS, self.scheduler, "scheduler", "fifo")
        search = self.search if isinstance(self.search, SearchSection) else _parse_search(self.search)
        object.__setattr__(self, "scheduler", scheduler)
        object.__setattr__(self, "search", search)
        population = scheduler.name in ("pbt", "pb2")
        if search.name == "optuna":
            grids = [k for k, d in space.items() if d.kind == "grid"]
            if grids:
                raise ConfigError(
                    f"tune.search_space.{grids[0]}: search 'optuna' samples each trial from the results "
                    f"so far and cannot run a grid distribution; use choice, put the key in tune.grid "
                    f"(every suggestion runs at every grid point), or search: {{name: random}}"
                )
            if population:
                raise ConfigError(
                    f"tune.search.name: 'optuna' cannot be combined with scheduler {scheduler.name!r} "
                    f"(population-based training chooses the configs itself); use search: {{name: random}}"
                )
        if scheduler.name == "pbt_replay" and (self.num_samples != 1 or self.grid or space):
            raise ConfigError(
                "tune.scheduler.name: 'pbt_replay' replays one trial: num_samples must be 1, with no "
                "tune.grid or tune.search_space"
            )

    @property
    def is_population_based(self) -> bool:
        """``pbt`` or ``pb2``: trials exchange weights and change hyperparameters mid-run."""
        return self.scheduler.name in ("pbt", "pb2")


def _parse_search(value: Any) -> SearchSection:
    if value is None:
        return SearchSection()
    if isinstance(value, str):
        value = {"name": value}
    if not isinstance(value, dict):
        raise ConfigError(f"tune.search: expected a mapping such as {{name: random, seed: 0}}, got {value!r}")
    valid = [f.name for f in dataclasses.fields(SearchSection)]
    unknown = [k for k in value if k not in valid]
    if unknown:
        raise ConfigError(f"tune.search.{unknown[0]}: not a field of tune.search (its fields: {valid})")
    return from_mapping(SearchSection, value, prefix="tune.search")


# ------------------------------------------------------------ parsing, via the domain registry
def _env_name(raw: dict[str, Any]) -> str | None:
    env = raw.get("env")
    name = env.get("name") if isinstance(env, dict) else None
    return name if isinstance(name, str) else None


def _domain_of(raw: dict[str, Any]) -> domains.Domain | None:
    name = _env_name(raw)
    if name is None:
        return None
    try:
        return domains.get_domain(name)
    except ConfigError:
        return None  # an env with a simulator but no training: only the env section is used


def _parse_algorithm(value, raw):
    if value is not None and not isinstance(value, dict):
        raise ConfigError(f"algorithm: expected a mapping such as {{name: a2c}}, got {value!r}")
    value = dict(value or {})
    domain = _domain_of(raw)
    sections = dict(domain.algorithms) if domain else dict(GENERIC_ALGORITHMS)
    name = value.get("name", next(iter(sections)))
    if not isinstance(name, str) or name not in sections:
        where = f" for env {_env_name(raw)!r}" if domain else ""
        raise ConfigError(f"algorithm.name: {name!r} is not one of {sorted(sections)}{where}")
    return from_mapping(sections[name], value, prefix="algorithm")


def _parse_model(value, raw):
    domain = _domain_of(raw)
    if domain is not None and domain.model_section is None:
        if value:
            raise ConfigError(
                f"model: env {_env_name(raw)!r} has no model section"
                + (f"; {domain.model_section_hint}" if domain.model_section_hint else "")
            )
        return None
    if domain is None:
        raise ConfigError(f"model: env {_env_name(raw)!r} has no training, so no model section")
    return from_mapping(domain.model_section, value or {}, prefix="model")


def _section(cls, name):
    def parse(value, raw):
        return from_mapping(cls, value or {}, prefix=name)

    return parse


#: The update rules of :mod:`rllib_ext.learners`, shared by the domains that list them.
GENERIC_ALGORITHMS: dict[str, type] = {"a2c": AlgorithmSection, "ppo": AlgorithmSection}
#: The EnvRunner of ``training.sampler: vector`` (resolved when used: it imports Ray).
VECTOR_ENV_RUNNER = "rllib_ext.vector_runner:VectorEnvRunner"
#: Their Algorithm classes (``"module:Class"``, resolved by :mod:`rllib_ext.domains`).
GENERIC_ALGORITHM_CLASSES: dict[str, str] = {"a2c": "rllib_ext.learners:A2C", "ppo": "rllib_ext.learners:CoopPPO"}

exp_mod.register_section("algorithm", _parse_algorithm)
exp_mod.register_section("model", _parse_model)
for _cls, _name in ((TrainingSection, "training"), (TuneSection, "tune")):
    exp_mod.register_section(_name, _section(_cls, _name))


# ------------------------------------------------------------ translation
def sections(experiment: exp_mod.Experiment) -> tuple[Any, Any, TrainingSection]:
    """(algorithm section, model section or None, training section) of ``experiment``, defaults filled in."""
    s = experiment.sections
    domain = domains.get_domain(experiment.env.name)
    algo = s.get("algorithm")
    if algo is None:
        algo = next(iter(domain.algorithms.values()))()
    model = s.get("model")
    if model is None and domain.model_section is not None:
        model = domain.model_section()
    return algo, model, s.get("training") or TrainingSection()


def build_algorithm_config(experiment: exp_mod.Experiment):
    """The RLlib AlgorithmConfig for ``experiment``: the domain's builder, then every generic field."""
    domain = domains.get_domain(experiment.env.name)
    check_capabilities(experiment, domain)
    config = domain.hook("build")(experiment)
    apply_generic(config, experiment)
    config.coopmarl_experiment = experiment.raw
    return config


def algorithm_class(experiment: exp_mod.Experiment) -> type:
    """The RLlib Algorithm class that runs ``experiment`` (Tune gets the class, not a string)."""
    algo, _, _ = sections(experiment)
    return domains.get_domain(experiment.env.name).algorithm_class(algo.name)


def check_capabilities(experiment: exp_mod.Experiment, domain: domains.Domain) -> None:
    """ConfigError naming the key when a generic setting is one the domain cannot honour."""
    algo, _, training = sections(experiment)
    caps, env = domain.capabilities, experiment.env.name
    if training.agent_view not in caps.agent_views:
        raise ConfigError(
            f"training.agent_view: {training.agent_view!r} is not supported by env {env!r} "
            f"(supported: {list(caps.agent_views)})"
        )
    if training.num_env_runners >= 1 and not caps.remote_env_runners:
        raise ConfigError(
            f"training.num_env_runners: {training.num_env_runners} is not supported by env {env!r}: "
            f"its learner plays in the trial's own process; set it to 0"
        )
    if training.num_envs_per_env_runner > 1 and not caps.vector_envs:
        raise ConfigError(
            f"training.num_envs_per_env_runner: {training.num_envs_per_env_runner} is not supported "
            f"by env {env!r} (it batches its games itself); set it to 1"
        )
    if training.fault_injection_step is not None and not caps.fault_injection:
        raise ConfigError(f"training.fault_injection_step: not supported by env {env!r}")
    if training.sampler == "vector" and not (domain.vector_env or domain.vector_runner):
        raise ConfigError(
            f"training.sampler: 'vector' is not supported by env {env!r} (it has no vector view yet); use 'rllib'"
        )
    if getattr(algo, "reward_scale", None) is not None and not caps.reward_scale:
        raise ConfigError(f"algorithm.reward_scale: not supported by env {env!r}")


#: Result keys that every trial reports whatever its domain (Tune's and RLlib Algorithm's own);
#: ``prefix/*`` matches every key under ``prefix/``.
RESULT_KEYS: tuple[str, ...] = (
    "training_iteration",
    "time_total_s",
    "time_this_iter_s",
    "time_since_restore",
    "iterations_since_restore",
    "timestamp",
    "num_env_steps_sampled_lifetime",
    "learners/*",
    "timers/*",
    "perf/*",
    "fault_tolerance/*",
)
#: RLlib's own EnvRunner metrics: a wing whose trials sample with RLlib EnvRunners lists them in its
#: ``Domain.metric_keys`` beside its own ``env_runners/<metric>`` keys.
ENV_RUNNER_RESULT_KEYS: tuple[str, ...] = tuple(
    f"env_runners/{k}"
    for k in (
        "episode_return_mean",
        "episode_return_max",
        "episode_return_min",
        "episode_len_mean",
        "episode_len_max",
        "episode_len_min",
        "episode_duration_sec_mean",
        "num_env_steps_sampled",
        "num_env_steps_sampled_lifetime",
        "num_episodes",
        "num_episodes_lifetime",
        "module_episode_returns_mean/*",
        "agent_episode_returns_mean/*",
    )
)


def _matches(key: str, pattern: str) -> bool:
    return key == pattern or (pattern.endswith("/*") and key.startswith(pattern[:-1]))


def check_metric_names(experiment: exp_mod.Experiment, domain: domains.Domain, sweep: bool = False) -> None:
    """ConfigError naming ``training.checkpoint_metric`` or ``tune.metric`` when it is not a result key
    the domain reports (its ``metric_keys`` and :data:`RESULT_KEYS`), before any trial runs.

    ``tune.metric`` is checked when the file has a ``tune`` section, and with ``sweep`` (``coopmarl
    tune``) also its default. A domain with empty ``metric_keys`` is not checked.
    """
    if not domain.metric_keys:
        return
    allowed = RESULT_KEYS + tuple(domain.metric_keys)
    _, _, training = sections(experiment)
    names = [("training.checkpoint_metric", training.checkpoint_metric)]
    tune_section = experiment.sections.get("tune")
    if tune_section is not None or sweep:
        names.append(("tune.metric", (tune_section or TuneSection()).metric))
    for key, name in names:
        if any(_matches(name, pattern) for pattern in allowed):
            continue
        close = difflib.get_close_matches(name, [p for p in allowed if not p.endswith("/*")], n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise ConfigError(
            f"{key}: {name!r} is not a result key of env {experiment.env.name!r}; {hint}"
            f"its keys: {', '.join(domain.metric_keys)}; and every trial's: {', '.join(RESULT_KEYS)}"
        )


def apply_generic(config, experiment: exp_mod.Experiment):
    """Every generic ``training`` field, for every domain: resources, EnvRunners, seed, fault tolerance.

    The domain's builder has set the env, the modules, the learner and what
    only it knows (e.g. a custom EnvRunner class); this is the one place that
    translates the rest, so a generic key can never validate and then be
    ignored by one domain.
    """
    _, _, training = sections(experiment)
    config.resources(num_cpus_for_main_process=training.num_cpus_for_main_process)
    config.learners(num_learners=0)
    config.env_runners(
        num_env_runners=training.num_env_runners, num_envs_per_env_runner=training.num_envs_per_env_runner
    )
    config.debugging(seed=training.seed)
    if training.sampler == "vector":
        domain = domains.get_domain(experiment.env.name)
        runner = VECTOR_ENV_RUNNER if domain.vector_env else domain.vector_runner
        config.env_runners(env_runner_cls=domains.resolve(runner))
    apply_fault_tolerance(config, training)
    config.callbacks(on_train_result=functools.partial(add_checkpoint_score, metric=training.checkpoint_metric))
    return config


#: Top-level result key holding the value of ``training.checkpoint_metric`` (Tune ranks checkpoints by it).
CHECKPOINT_SCORE_KEY = "checkpoint_score"


def add_checkpoint_score(*, result: dict[str, Any], metric: str, **_: Any) -> None:
    """``result[CHECKPOINT_SCORE_KEY]`` = the (``/``-nested) ``metric`` of ``result``, NaN while absent.

    Tune's checkpoint manager looks its ``checkpoint_score_attribute`` up among the
    *top-level* keys of a result; a nested RLlib key such as
    ``env_runners/episode_return_mean`` is never found there, and then
    ``keep_checkpoints`` silently keeps the latest K checkpoints instead of the best K.
    The flat copy makes it rank by the configured metric (NaN ranks lowest).
    """
    node: Any = result
    for part in metric.split("/"):
        node = node.get(part) if isinstance(node, dict) else None
    if metric in result:  # a top-level key that itself contains '/'
        node = result[metric]
    ok = isinstance(node, (int, float)) and not isinstance(node, bool)
    result[CHECKPOINT_SCORE_KEY] = float(node) if ok else float("nan")


def apply_algorithm_section(config, algo: AlgorithmSection, *, minibatch_size):
    """The local learner with its two learning rates, and the A2C/PPO hyperparameters."""
    extra: dict[str, Any] = {"actor_lr": algo.actor_lr, "critic_lr": algo.critic_lr}
    if algo.entropy_floor is not None:
        coeff = 1.0 if algo.entropy_floor_coeff is None else algo.entropy_floor_coeff
        extra |= {"entropy_floor": algo.entropy_floor, "entropy_floor_coeff": coeff}
    config.learners(learner_config_dict=extra)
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
        # Read (and removed) by the env adapters of domains with capabilities.fault_injection.
        config.env_config = dict(config.env_config) | {
            "_fault_injection_step": training.fault_injection_step,
            "_fault_injection_marker": training.fault_injection_marker,
        }
    return config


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


def summary_metrics(experiment_raw: dict[str, Any], metrics: dict[str, Any]) -> dict[str, Any]:
    """The headline numbers of a result row that the domain names (``train``/``tune`` print them)."""
    out = {"training_iteration": metrics.get("training_iteration")}
    name = _env_name(experiment_raw)
    try:
        keys = domains.get_domain(name).summary_metrics if name else ()
    except ConfigError:
        keys = ()
    for key in keys:
        parts = key.split("/")
        node: Any = metrics
        for part in parts[:-1]:
            node = node.get(part) if isinstance(node, dict) else None
        if not isinstance(node, dict):
            continue
        if parts[-1] == "*":
            out.update({k: v for k, v in node.items() if isinstance(v, (int, float)) and not isinstance(v, bool)})
        elif parts[-1] in node:
            out[parts[-1]] = node[parts[-1]]
    return out


def local_cpus() -> int:
    return os.cpu_count() or 1
