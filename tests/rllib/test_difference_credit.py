"""``model.credit: difference`` on the vector sampler: each asset learns from its own difference reward
against a value of its own.

The vector view keeps every asset's difference reward (``envs.maintenance.vector``); the vector
sampler stores it with each step as the ``agent_rewards`` extra model output; the learner's GAE runs
per asset on those rewards and the critic's per-node values (``rllib_ext.smdp``). Checked here on a
real 13-asset tree: the batch's value targets are RLlib's GAE of each asset's own reward column, the
convMAAC critic's value of a node moves with its own neighbourhood, and a setting that cannot carry
per-asset rewards is refused naming the key.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.evaluation.postprocessing import Postprocessing
from ray.rllib.utils.postprocessing.value_predictions import compute_value_targets

from envs.common.config import ConfigError
from rllib_ext import training as tr
from rllib_ext.experiment import load_experiment
from rllib_ext.maintenance.env import MaintenanceJointEnv, MaintenanceMultiAgentEnv
from rllib_ext.smdp import AGENT_REWARDS, smdp_value_targets

REPO = Path(__file__).resolve().parents[2]
QUICKSTART = REPO / "tune_configs/maintenance/quickstart.yaml"
TREE = [
    "env.config.topology=tree",
    "env.config.num_assets=13",
    "env.config.branching=3",
    "env.config.crew_limit=3",
    "env.config.include_asset_id=false",
    "training.sampler=vector",
    "training.num_envs_per_env_runner=2",
    "training.seed=2",
    "model.credit=difference",
]


def test_per_agent_rewards_give_each_agent_rllibs_gae_of_its_own_column():
    rng = np.random.default_rng(8)
    t, n, gamma, lam = 50, 4, 0.95, 0.9
    values, rewards = rng.normal(size=(t, n)), rng.normal(size=(t, n))
    terminateds, truncateds = np.zeros(t), np.zeros(t)
    terminateds[19] = 1.0
    truncateds[[33, 49]] = 1.0
    got = smdp_value_targets(values, rewards, terminateds, truncateds, np.full(t, gamma), lam)
    for i in range(n):
        want = compute_value_targets(values[:, i], rewards[:, i], terminateds, truncateds, gamma, lam)
        np.testing.assert_allclose(got[:, i], want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("credit", ["difference", "crew_difference"])
def test_the_learner_batch_uses_each_assets_difference_reward_and_node_value(credit):
    experiment = load_experiment(QUICKSTART, [*TREE, f"model.credit={credit}"])
    algo = tr.build_algorithm_config(experiment).build_algo()
    try:
        assert algo.config.learner_config_dict["per_agent_values"] is True
        runner = algo.env_runner_group.local_env_runner
        assert {view.credit for view in runner.venv.views} == {credit}  # the setting reaches every copy
        episodes = runner.sample(num_timesteps=60, explore=True, force_reset=True)
        for episode in episodes:
            agent_rewards = np.asarray(episode.get_extra_model_outputs(AGENT_REWARDS))
            assert agent_rewards.shape == (len(episode), 13)
        steps = sum(len(e) + 1 for e in episodes)  # each chunk and its bootstrap slot
        learner = algo.learner_group._learner
        batch = learner._learner_connector(
            rl_module=learner.module, batch={}, episodes=episodes, shared_data={}, metrics=None
        )["default_policy"]
        module = learner.module["default_policy"]
        with torch.no_grad():
            values = module.compute_values(batch).numpy()
        assert values.shape == (steps, 13)
        rewards = batch[AGENT_REWARDS].numpy().astype(np.float64)
        shared = batch[Columns.REWARDS].numpy().astype(np.float64)
        term, trunc = (batch[c].numpy().astype(np.float64) for c in ("terminateds", "truncateds"))
        targets = batch[Postprocessing.VALUE_TARGETS].numpy()
        gamma, lam = algo.config.gamma, algo.config.lambda_
        for i in range(13):
            want = compute_value_targets(values[:, i], rewards[:, i], term, trunc, gamma, lam)
            np.testing.assert_allclose(targets[:, i], want, rtol=1e-4, atol=1e-4)
        # not the shared reward's targets: the per-asset rewards differ from it and from one another
        shared_targets = compute_value_targets(values[:, 0], shared, term, trunc, gamma, lam)
        assert not np.allclose(targets[:, 0], shared_targets, atol=1e-3)
        assert not np.allclose(rewards[:, 0], rewards[:, 5])
        # one value per node, not the network's value copied: perturbing leaf 12 moves its value, and
        # leaves 11 and 12 (siblings) get different values
        obs = batch[Columns.OBS].clone()
        obs[..., 12, :] += 1.0
        with torch.no_grad():
            moved = module.compute_values({Columns.OBS: obs}).numpy()
        own = np.abs(moved[:, 12] - values[:, 12]).mean()
        assert own > 0 and not np.allclose(moved[:, 12], moved[:, 11])
        result = algo.train()
        stats = result["learners"]["default_policy"]
        assert np.isfinite(stats["vf_loss"]) and np.isfinite(stats["policy_loss"])
    finally:
        algo.stop()


@pytest.mark.parametrize(
    "extra, match",
    [
        (["training.sampler=rllib"], "model.credit: 'difference' trains on training.sampler: 'vector'"),
        (["training.agent_view=joint"], "training.agent_view: 'per_agent'"),
        (["model.critic=maac"], "not maac"),
        (["model.use_lstm=true", "model.critic_lstm=true"], "model.critic_lstm"),
    ],
)
def test_settings_that_cannot_carry_per_asset_rewards_are_refused_naming_the_key(extra, match):
    experiment = load_experiment(QUICKSTART, [*TREE, *extra])
    with pytest.raises(ConfigError, match=match):
        tr.build_algorithm_config(experiment)


def test_the_adapters_without_per_asset_rewards_refuse_the_credit_option():
    config = {"topology": "star", "num_assets": 9, "credit": "difference"}
    for env in (MaintenanceMultiAgentEnv, MaintenanceJointEnv):
        with pytest.raises(ValueError, match="credit: 'difference' needs per-asset rewards"):
            env(config)
