"""IAC on ``training.sampler: vector``: each asset's own value on the joint samples, and the update of
the per-agent view.

The per-agent view trains IAC on one row per asset and step; the vector sampler holds a network step in
one joint sample ``[N, F]``. There the critic gives ``[B, N]`` values, GAE runs per asset
(``learner_config_dict["per_agent_values"]``), and the A2C loss weighs each asset's log-probability by
its own advantage. For the same weights and the same chunk, with and without the LSTMs, each asset's
value targets are the per-agent view's, and the same advantages give the same loss.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.evaluation.postprocessing import Postprocessing
from ray.rllib.utils.postprocessing.value_predictions import compute_value_targets
from ray.rllib.utils.postprocessing.zero_padding import split_and_zero_pad_n_episodes

from rllib_ext import training as tr
from rllib_ext.experiment import load_experiment
from rllib_ext.smdp import smdp_value_targets, unpad_sequences

REPO = Path(__file__).resolve().parents[2]
QUICKSTART = REPO / "tune_configs/maintenance/quickstart.yaml"
IAC = ["model.critic=iac", "training.seed=4", "env.config.topology=star"]


def test_per_agent_gae_is_rllibs_gae_on_each_agents_column():
    rng = np.random.default_rng(3)
    t, n, gamma, lam = 60, 5, 0.97, 0.9
    values = rng.normal(size=(t, n))
    rewards = rng.normal(size=t)
    terminateds = np.zeros(t)
    truncateds = np.zeros(t)
    terminateds[24] = 1.0  # an episode ends
    truncateds[[41, 59]] = 1.0  # chunk boundaries: bootstrap, no propagation
    got = smdp_value_targets(values, rewards, terminateds, truncateds, np.full(t, gamma), lam)
    assert got.shape == (t, n)
    for i in range(n):
        want = compute_value_targets(values[:, i], rewards, terminateds, truncateds, gamma, lam)
        np.testing.assert_allclose(got[:, i], want, rtol=1e-5, atol=1e-5)
    # and the columns are not one another's: each follows its own values
    assert not np.allclose(got[:, 0], got[:, 1])


def test_unpad_sequences_undoes_rllibs_zero_padding_with_an_agent_axis():
    steps = np.arange(2 * 13, dtype=np.float32).reshape(13, 2)  # two episodes, 9 and 4 steps, 2 agents
    rows = np.stack(split_and_zero_pad_n_episodes(steps, [9, 4], 4))
    assert rows.shape == (4, 4, 2)  # 3 rows for the first episode, 1 for the second
    np.testing.assert_array_equal(unpad_sequences(rows, [9, 4], 4), steps)
    with pytest.raises(ValueError, match="4 sequence rows"):
        unpad_sequences(rows, [9, 9], 4)


def _algo(overrides):
    experiment = load_experiment(QUICKSTART, [*IAC, "training.num_envs_per_env_runner=1", *overrides])
    return tr.build_algorithm_config(experiment).build_algo()


def _loss(algo, episodes):
    """The learner's A2C loss on ``episodes`` (the learner connector's batch, one forward pass)."""
    learner = algo.learner_group._learner
    batch = learner._learner_connector(
        rl_module=learner.module, batch={}, episodes=episodes, shared_data={}, metrics=None
    )
    (module_id,) = batch
    module = learner.module[module_id]
    with torch.no_grad():
        fwd = module.forward_train(batch[module_id])
        total = learner.compute_loss_for_module(
            module_id=module_id, config=learner.config, batch=batch[module_id], fwd_out=fwd
        )
    return float(total), batch[module_id], module


LSTM = [
    "model.use_lstm=true",
    "model.critic_lstm=true",
    "model.lstm_cell_size=8",
    "model.actor_hidden=[16, 16]",
    "model.critic_hidden=[16, 16]",
    "model.max_seq_len=7",
    "algorithm.minibatch_size=null",
]


@pytest.mark.parametrize("extra", [[], LSTM], ids=["mlp", "lstm"])
def test_vector_iac_values_are_each_assets_own_and_its_loss_is_the_per_agent_views(extra):
    stock, vector = _algo(extra), _algo(["training.sampler=vector", *extra])
    seq = 7 if extra else None  # a stateful module's batch: each episode in zero-padded rows of 7 steps
    steps = 61  # the chunk's 60 steps and its bootstrap slot

    def per_step(x, episodes=1, length=steps):  # the batch's rows -> [episodes * length, ...] in step order
        x = np.asarray(x)
        return unpad_sequences(x, [length] * episodes, seq) if seq else x

    def as_rows(x, episodes=1):  # the inverse of per_step
        return np.stack(split_and_zero_pad_n_episodes(x, [steps] * episodes, seq)) if seq else x

    try:
        assert vector.config.learner_config_dict["per_agent_values"] is True
        # the same weights (the per-agent module's parameter names are the joint module's)
        state = stock.learner_group._learner.module["shared"].get_state()
        vector.learner_group._learner.module["default_policy"].set_state(state)
        vector.env_runner_group.local_env_runner.module.set_state(
            stock.env_runner_group.local_env_runner.module["shared"].get_state()
        )
        # the first 60 steps of a 100-step episode, greedy: the same chunk (same seed, same actor), cut
        # mid-episode, so both bootstrap from the cut's observation
        runners = stock.env_runner_group.local_env_runner, vector.env_runner_group.local_env_runner
        a, b = (r.sample(num_timesteps=60, explore=False, force_reset=True) for r in runners)
        assert [e.is_done for e in a] == [False] and [e.is_done for e in b] == [False]
        joint_actions = np.asarray(b[0].get_actions())
        for i in range(9):
            np.testing.assert_array_equal(a[0].agent_episodes[f"asset_{i}"].get_actions(), joint_actions[:, i])

        loss_b, batch, module = _loss(vector, b)
        # the per-agent view's batch: each asset's steps, one block per asset in the order the learner
        # connector walks the agents (a set: asset ids say which block is which)
        learner = stock.learner_group._learner
        per_agent = learner._learner_connector(
            rl_module=learner.module, batch={}, episodes=a, shared_data={}, metrics=None
        )["shared"]
        order = [int(aid.split("_")[1]) for aid in a[0].agent_ids]
        targets_a = per_step(per_agent[Postprocessing.VALUE_TARGETS], 9).reshape(9, steps)
        targets_b = per_step(batch[Postprocessing.VALUE_TARGETS])
        assert targets_b.shape == (steps, 9)
        for block, asset in enumerate(order):
            # every step's value target is the per-agent view's for that asset (the bootstrap slot is not
            # a step: RLlib's GAE runs over the concatenated blocks, so there it reads the next block)
            np.testing.assert_allclose(targets_b[:60, asset], targets_a[block, :60], rtol=1e-5, atol=1e-5)
        # the same advantages in, the same loss out: the joint loss (each asset's log-probability times its
        # own advantage, summed and divided by N; the value loss averaged over assets) is the per-agent mean
        for col in (Postprocessing.ADVANTAGES, Postprocessing.VALUE_TARGETS):
            blocks = per_step(batch[col])[:, order].T.reshape(-1).copy()
            per_agent[col] = torch.as_tensor(as_rows(blocks, 9))
        with torch.no_grad():
            fwd = learner.module["shared"].forward_train(per_agent)
            loss_a = learner.compute_loss_for_module(
                module_id="shared", config=learner.config, batch=per_agent, fwd_out=fwd
            )
        np.testing.assert_allclose(loss_b, float(loss_a), rtol=1e-5)

        # at the time limit both end terminated (docs/results/vector_sampling.md): RLlib's multi-agent episode
        # declares itself terminated once every agent is done, truncated or not, and the vector sampler's
        # per-agent semantics end its joint sample the same way, so neither bootstraps the last step
        end_a, end_b = (r.sample(num_timesteps=40, explore=False) for r in runners)
        assert end_a[0].is_terminated and end_b[0].is_terminated and not end_b[0].is_truncated
        _, end_batch, _ = _loss(vector, end_b)
        end_per_agent = learner._learner_connector(
            rl_module=learner.module, batch={}, episodes=end_a, shared_data={}, metrics=None
        )["shared"]
        end_order = [int(aid.split("_")[1]) for aid in end_a[0].agent_ids]
        end_steps = 41  # the 40 steps to the limit and the (masked) slot after the last
        end_targets_a = per_step(end_per_agent[Postprocessing.VALUE_TARGETS], 9, end_steps).reshape(9, end_steps)
        end_targets_b = per_step(end_batch[Postprocessing.VALUE_TARGETS], 1, end_steps)
        for block, asset in enumerate(end_order):
            np.testing.assert_allclose(end_targets_b[:40, asset], end_targets_a[block, :40], rtol=1e-5, atol=1e-5)

        # per-asset values and GAE: one value per asset, each column RLlib's GAE on that asset's values
        obs = batch[Columns.OBS]
        with torch.no_grad():
            values = per_step(module.compute_values(batch).numpy())
        assert values.shape == (steps, 9)
        gamma, lam = vector.config.gamma, vector.config.lambda_
        rewards, term, trunc = (
            per_step(batch[c].numpy()).astype(np.float64) for c in (Columns.REWARDS, "terminateds", "truncateds")
        )
        for i in range(9):
            want = compute_value_targets(values[:, i], rewards, term, trunc, gamma, lam)
            np.testing.assert_allclose(targets_b[:, i], want, rtol=1e-4, atol=1e-4)
        # a value reads its own asset's row (and, with the LSTM, its own earlier rows) only
        perturbed = obs.clone()
        perturbed[..., 3, :] += 1.0
        with torch.no_grad():
            moved = per_step(module.compute_values({Columns.OBS: perturbed}).numpy())
        np.testing.assert_array_equal(np.delete(moved, 3, axis=1), np.delete(values, 3, axis=1))
        assert not np.allclose(moved[:, 3], values[:, 3])
    finally:
        stock.stop()
        vector.stop()


@pytest.mark.slow
def test_vector_iac_trains_its_actor_and_per_asset_critic():
    algo = _algo(["training.sampler=vector", "training.num_envs_per_env_runner=4"])
    try:
        module = algo.learner_group._learner.module["default_policy"]
        before = {k: v.detach().clone() for k, v in module.state_dict().items()}
        results = [algo.train() for _ in range(3)]
        after = module.state_dict()
    finally:
        algo.stop()
    stats = results[-1]["learners"]["default_policy"]
    assert np.isfinite(stats["vf_loss"]) and np.isfinite(stats["policy_loss"])
    assert 0.0 < results[-1]["env_runners"]["availability"] <= 1.0
    assert results[-1]["num_env_steps_sampled_lifetime"] == 1200
    moved = {k for k in before if not torch.equal(before[k], after[k])}
    assert any(k.startswith("critic.") for k in moved) and any(k.startswith("pi.") for k in moved), sorted(moved)
