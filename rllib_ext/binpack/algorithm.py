"""AlphaZero with Ranked Reward as an RLlib Algorithm (thesis 3.1.2, Table 3.1).

One training iteration (:meth:`AlphaZero.training_step`):

1. every self-play EnvRunner (the local one when ``num_env_runners: 0``) plays
   its share of ``episodes_per_iteration`` games with MCTS guided by its copy
   of the network and ranks each game's reward against the Ranked-Reward
   buffer sent with the call (:mod:`rllib_ext.binpack.env_runner`);
2. the Algorithm adds the games' rewards to its buffer (in runner order) and
   keeps the last ``sample_window`` iterations of samples;
3. the LearnerGroup trains the network on them for ``num_epochs`` passes of
   minibatches of ``batch_size`` with the loss of eq. 3.3
   (:mod:`rllib_ext.binpack.learner`);
4. the new weights are broadcast to every EnvRunner (``sync_weights``).

Like :class:`rllib_ext.learners.CoopPPO`, the Algorithm accepts the coopmarl
Tune param space and rebuilds its config inside the trial. A checkpoint
carries ``coopmarl_experiment.json`` and ``alphazero_state.json`` (the
Ranked-Reward buffer, which ``coopmarl evaluate`` uses to value terminal
states in its search) next to RLlib's own files.
"""

from __future__ import annotations

import json
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
from ray.rllib.algorithms.algorithm import Algorithm
from ray.rllib.algorithms.algorithm_config import AlgorithmConfig
from ray.rllib.core import DEFAULT_MODULE_ID
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch
from ray.rllib.utils.metrics import (
    ENV_RUNNER_RESULTS,
    ENV_RUNNER_SAMPLING_TIMER,
    LEARNER_RESULTS,
    LEARNER_UPDATE_TIMER,
    NUM_ENV_STEPS_SAMPLED_LIFETIME,
    SYNCH_WORKER_WEIGHTS_TIMER,
    TIMERS,
)
from ray.tune.registry import register_env

from envs.binpack.gym_env import BinPackEnv
from envs.common.config import ConfigError, to_mapping
from rllib_ext import training as tr
from rllib_ext.binpack.config import AlphaZeroSection
from rllib_ext.binpack.env_runner import SelfPlayEnvRunner, binpack_config
from rllib_ext.binpack.learner import AlphaZeroTorchLearner
from rllib_ext.binpack.network import PolicyValueModule, section_model_config
from rllib_ext.binpack.ranked_reward import RankedReward
from rllib_ext.checkpoints import write_coopmarl_files
from rllib_ext.learners import CoopmarlParamSpace

ENV_NAME = "coopmarl_binpack"
STATE_FILE = "alphazero_state.json"
SAMPLE_KEYS = ("obs", "action_mask", "mcts_policy", "ranked_reward")


class AlphaZeroConfig(AlgorithmConfig):
    """AlgorithmConfig carrying the ``alphazero`` section (read by the runners) and the coopmarl experiment."""

    def __init__(self, algo_class=None):
        super().__init__(algo_class=algo_class or AlphaZero)
        self.alphazero = AlphaZeroSection()
        self.coopmarl_experiment: dict[str, Any] = {}
        self.env_runner_cls = SelfPlayEnvRunner
        self.lr = self.alphazero.lr
        self.num_epochs = self.alphazero.num_epochs
        self.minibatch_size = self.alphazero.batch_size
        self.shuffle_batch_per_epoch = True

    def get_default_learner_class(self):
        return AlphaZeroTorchLearner

    def get_default_rl_module_spec(self):
        return RLModuleSpec(module_class=PolicyValueModule)


def episodes_for_runner(total: int, num_remote: int, worker_index: int) -> int:
    """This runner's share of ``total`` episodes (all of them on the local runner when none is remote)."""
    if num_remote <= 0:
        return total
    base, extra = divmod(total, num_remote)
    return base + (1 if worker_index - 1 < extra else 0)


class AlphaZero(CoopmarlParamSpace, Algorithm):
    """Self-play with Ranked Reward: EnvRunners search, the Learner fits (v - z)^2 - pi_hat^T log pi."""

    @classmethod
    def get_default_config(cls) -> AlphaZeroConfig:
        return AlphaZeroConfig()

    def setup(self, config) -> None:
        super().setup(config)
        section: AlphaZeroSection = self.config.alphazero
        self.ranked_reward = RankedReward(section.buffer_size, section.alpha, section.buffer_eviction)
        self.sample_window: deque = deque(maxlen=section.sample_window)

    def training_step(self) -> None:
        section: AlphaZeroSection = self.config.alphazero
        greedy = self.iteration >= section.greedy_after
        buffer = list(self.ranked_reward.values)
        total = section.episodes_per_iteration
        num_remote = self.env_runner_group.num_healthy_remote_workers()

        def self_play(runner, buffer=buffer, greedy=greedy, total=total, num_remote=num_remote):
            n = episodes_for_runner(total, num_remote, runner.worker_index or 0)
            return runner.self_play(n, buffer, greedy), runner.get_metrics()

        with self.metrics.log_time((TIMERS, ENV_RUNNER_SAMPLING_TIMER)):
            results = self.env_runner_group.foreach_env_runner(self_play, local_env_runner=num_remote <= 0)
        if not results:
            return
        self.metrics.aggregate([metrics for _, metrics in results], key=ENV_RUNNER_RESULTS)
        samples = [s for s, _ in results]
        for s in samples:
            for r in s["episode_rewards"]:
                self.ranked_reward.add(r)
        self.sample_window.append({k: np.concatenate([s[k] for s in samples]) for k in SAMPLE_KEYS})
        train = {k: np.concatenate([w[k] for w in self.sample_window]) for k in SAMPLE_KEYS}
        num_samples = len(train["ranked_reward"])
        self.metrics.log_dict(
            {
                "ranked_reward_threshold": float(self.ranked_reward.threshold),
                "ranked_reward_buffer_size": len(self.ranked_reward),
                "ranked_reward_positive_fraction": float(
                    np.mean(np.concatenate([s["ranked_reward"] for s in samples]) > 0)
                ),
                "num_training_samples": num_samples,
                "greedy_self_play": float(greedy),
            },
            key="alphazero",
            window=1,
        )
        if num_samples == 0:
            return

        with self.metrics.log_time((TIMERS, LEARNER_UPDATE_TIMER)):
            batch = MultiAgentBatch({DEFAULT_MODULE_ID: SampleBatch(train)}, env_steps=num_samples)
            learner_results = self.learner_group.update(
                batch=batch,
                timesteps={
                    NUM_ENV_STEPS_SAMPLED_LIFETIME: self.metrics.peek(
                        (ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME), default=0
                    )
                },
                num_epochs=self.config.num_epochs,
                minibatch_size=min(self.config.minibatch_size, num_samples),
                shuffle_batch_per_epoch=True,
            )
        self.metrics.aggregate(learner_results, key=LEARNER_RESULTS)

        with self.metrics.log_time((TIMERS, SYNCH_WORKER_WEIGHTS_TIMER)):
            self.env_runner_group.sync_weights(from_worker_or_learner_group=self.learner_group, inference_only=True)

    # ------------------------------------------------------------ checkpoints
    def save_checkpoint(self, checkpoint_dir):
        result = super().save_checkpoint(checkpoint_dir)
        write_coopmarl_files(checkpoint_dir, self)
        rr = self.ranked_reward
        state = {
            "ranked_reward": {"values": rr.values, "size": rr.size, "alpha": rr.alpha, "eviction": rr.eviction},
            "iteration": self.iteration,
        }
        Path(checkpoint_dir, STATE_FILE).write_text(json.dumps(state))
        return result

    def load_checkpoint(self, checkpoint_dir) -> None:
        super().load_checkpoint(checkpoint_dir)
        self.ranked_reward = load_ranked_reward(checkpoint_dir, self.config.alphazero)


def load_ranked_reward(checkpoint_dir, section: AlphaZeroSection) -> RankedReward:
    """The Ranked-Reward buffer saved in a checkpoint (an empty one if the file is absent)."""
    path = Path(checkpoint_dir, STATE_FILE)
    if not path.is_file():
        return RankedReward(section.buffer_size, section.alpha, section.buffer_eviction)
    try:
        saved = json.loads(path.read_text())["ranked_reward"]
        return RankedReward(saved["size"], saved["alpha"], saved["eviction"], saved["values"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
        raise ConfigError(f"{path}: corrupt AlphaZero state ({type(err).__name__}: {err})") from None


# ------------------------------------------------------------ coopmarl glue
def env_creator(env_config):
    return BinPackEnv(binpack_config(env_config))


def build_binpack_config(experiment) -> AlphaZeroConfig:
    """AlphaZeroConfig for a ``binpack`` experiment (``algorithm.name: alphazero``): the wing's ``build`` hook."""
    algo, _, training = tr.sections(experiment)
    # episode_return_mean is the same number as mean_reward here (the only reward is the terminal r)
    known = (
        "env_runners/episode_return_mean",
        "env_runners/mean_reward",
        "env_runners/optimality_ratio",
        "env_runners/utilisation",
    )
    if training.checkpoint_metric.startswith("env_runners/") and training.checkpoint_metric not in known:
        raise ConfigError(
            f"training.checkpoint_metric: {training.checkpoint_metric!r} is not reported by binpack "
            f"self-play; use one of {list(known)}"
        )
    tune_metric = getattr(experiment.sections.get("tune"), "metric", None)
    if tune_metric is not None and tune_metric.startswith("env_runners/") and tune_metric not in known:
        raise ConfigError(
            f"tune.metric: {tune_metric!r} is not reported by binpack self-play; use one of {list(known)}"
        )
    register_env(ENV_NAME, env_creator)
    config = (
        AlphaZeroConfig()
        .environment(ENV_NAME, env_config=to_mapping(experiment.env.config))
        .framework("torch")
        .env_runners(env_runner_cls=SelfPlayEnvRunner)
        .rl_module(rl_module_spec=RLModuleSpec(module_class=PolicyValueModule, model_config=section_model_config(algo)))
        .training(lr=algo.lr, num_epochs=algo.num_epochs, minibatch_size=algo.batch_size, shuffle_batch_per_epoch=True)
    )
    config.alphazero = algo
    return config
