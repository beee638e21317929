"""``training.sampler: vector`` on the warehouse: the same episodes as RLlib's stock runner, and it trains.

The stock ``MultiAgentEnvRunner`` and :class:`MultiAgentVectorEnvRunner` are
built from one config and seed, the vector runner gets the stock runner's
weights, and both sample greedily (deterministic actions), so both play the
same episodes. Their chunks are compared agent by agent (observations,
actions, rewards, flags, agent-step offsets, stored module outputs) across
fragment cuts with pending macro-actions and an episode end, and the learner
connector (GAE / SMDP advantages, loss mask) turns both into the same batch.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from ray.rllib.core.columns import Columns

import rllib_ext.training as tr
from rllib_ext.experiment import load_experiment

TINY = "tune_configs/warehouse/hsnac_tiny.yaml"
FEATURES = ["model.action_features=true", "model.smdp_discount=true"]


def _algo(sampler: str, extra: list[str], num_envs: int = 1):
    experiment = load_experiment(
        TINY,
        [
            f"training.sampler={sampler}",
            f"training.num_envs_per_env_runner={num_envs}",
            "training.seed=5",
            "env.config.time_limit_s=300.0",  # greedy untrained workers rarely finish: end episodes by the limit
            *extra,
        ],
    )
    return tr.build_algorithm_config(experiment).build_algo()


SLOTS = ["model.target_layout=legal", *FEATURES]


@pytest.fixture(scope="module", params=[[], FEATURES, SLOTS], ids=["plain", "features+smdp", "slots+features+smdp"])
def pair(request):
    stock, vector = _algo("rllib", request.param), _algo("vector", request.param)
    try:
        weights = stock.env_runner_group.local_env_runner.module.get_state()
        vector.env_runner_group.local_env_runner.module.set_state(weights)
        yield stock, vector
    finally:
        stock.stop()
        vector.stop()


def _leaves(x):
    if isinstance(x, dict):
        return {k: np.asarray(v) for k, v in x.items()}
    return {"": np.asarray(x)}


def _assert_same_chunk(a, b):
    assert (len(a), a.env_t_started, a.is_terminated, a.is_truncated) == (
        len(b),
        b.env_t_started,
        b.is_terminated,
        b.is_truncated,
    )
    assert set(a.agent_episodes) == set(b.agent_episodes)
    for agent, sa in a.agent_episodes.items():
        sb = b.agent_episodes[agent]
        assert (len(sa), sa.t_started, sa.is_terminated, sa.is_truncated, sa.module_id) == (
            len(sb),
            sb.t_started,
            sb.is_terminated,
            sb.is_truncated,
            sb.module_id,
        ), agent
        for key, va in _leaves(sa.get_observations()).items():
            np.testing.assert_array_equal(va, _leaves(sb.get_observations())[key], err_msg=f"{agent} obs {key}")
        np.testing.assert_array_equal(sa.get_actions(), sb.get_actions(), err_msg=agent)
        np.testing.assert_allclose(sa.get_rewards(), sb.get_rewards(), rtol=0, atol=1e-9, err_msg=agent)
        for col in (Columns.ACTION_DIST_INPUTS, Columns.ACTION_LOGP):
            np.testing.assert_allclose(
                sa.get_extra_model_outputs(col), sb.get_extra_model_outputs(col), rtol=1e-5, atol=1e-5
            )


def _same_greedy_fragment(ra, rb, steps: int):
    """One greedy fragment of ``steps`` env steps from each runner, asserted chunk for chunk alike."""
    a = ra.sample(num_timesteps=steps, explore=False)
    b = rb.sample(num_timesteps=steps, explore=False)
    assert len(a) == len(b)
    for ea, eb in zip(a, b):
        _assert_same_chunk(ea, eb)
    return a, b


def test_greedy_chunks_match_the_stock_runner_across_cuts_and_episode_ends(pair):
    stock, vector = pair
    rs, rv = stock.env_runner_group.local_env_runner, vector.env_runner_group.local_env_runner
    assert type(rv).__name__ == "MultiAgentVectorEnvRunner"
    finished = 0
    pending_at_cut = 0
    for _ in range(12):  # 12 fragments of 37 env steps: several cuts and episode ends
        a, b = _same_greedy_fragment(rs, rv, 37)
        for ea, eb in zip(a, b):
            finished += int(ea.is_done)
            if not ea.is_done:
                pending_at_cut += len(ea._hanging_actions_end)
                assert set(ea._hanging_actions_end) == set(eb._hanging_actions_end)
        if finished:
            infos_a = [e.get_infos(-1) for e in a if e.is_done]
            infos_b = [e.get_infos(-1) for e in b if e.is_done]
            assert [i.get("agv_0") for i in infos_a] == [i.get("agv_0") for i in infos_b]
    assert finished >= 2 and pending_at_cut >= 1


def _agents_in_one_order(episodes):
    """The episodes with each one's agents in sorted order. The learner connector walks
    ``episode.agent_ids``, a set built from ``agent_episodes``, so a module's rows come out in an order
    that depends on the dict's insertion order (the stock runner adds agents as they first step) and on
    the string hashes: under some ``PYTHONHASHSEED`` values the two runners' identical rows differ in
    order. Training runs fix the hash seed (``run.py``); a pytest process does not."""
    for episode in episodes:
        episode.agent_episodes = dict(sorted(episode.agent_episodes.items()))
    return episodes


def test_the_learner_connector_builds_the_same_batch(pair):
    stock, vector = pair
    rs, rv = stock.env_runner_group.local_env_runner, vector.env_runner_group.local_env_runner
    a = rs.sample(num_timesteps=120, explore=False, force_reset=True)
    b = rv.sample(num_timesteps=120, explore=False, force_reset=True)
    learner = stock.learner_group._learner
    batches = []
    for episodes in (a, b):
        batch = learner._learner_connector(
            rl_module=learner.module,
            batch={},
            episodes=_agents_in_one_order(copy.deepcopy(episodes)),
            shared_data={},
            metrics=None,
        )
        batches.append(batch)
    ba, bb = batches
    assert set(ba) == set(bb)
    for module_id in ba:
        for col in (Columns.ACTIONS, Columns.REWARDS, Columns.ADVANTAGES, Columns.VALUE_TARGETS, Columns.LOSS_MASK):
            x, y = ba[module_id][col], bb[module_id][col]
            x = x.numpy() if isinstance(x, torch.Tensor) else np.asarray(x)
            y = y.numpy() if isinstance(y, torch.Tensor) else np.asarray(y)
            np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-5, err_msg=f"{module_id} {col}")


def test_vector_sampler_trains_with_several_copies_and_reports_the_warehouse_metrics():
    algo = _algo("vector", ["algorithm.train_batch_size=300"], num_envs=3)
    try:
        runner = algo.env_runner_group.local_env_runner
        assert len(runner._copies) == 3
        results = [algo.train() for _ in range(4)]
    finally:
        algo.stop()
    last = results[-1]
    runners = last["env_runners"]
    assert runners["num_env_steps_sampled"] >= 300
    assert "picker_pick_rate" in runners and np.isfinite(runners["picker_pick_rate"])
    assert np.isfinite(runners["episode_return_mean"])
    losses = {mid: v for mid, v in last["learners"].items() if mid != "__all_modules__"}
    assert set(losses) == {"manager", "agv", "picker"}
    for mid, stats in losses.items():
        assert np.isfinite(stats["total_loss"]), mid


def test_vector_sampler_refuses_random_actions_and_both_targets():
    algo = _algo("vector", [])
    try:
        runner = algo.env_runner_group.local_env_runner
        with pytest.raises(ValueError, match="random actions"):
            runner.sample(num_timesteps=10, random_actions=True)
        with pytest.raises(ValueError, match="not both"):
            runner.sample(num_timesteps=10, num_episodes=1)
    finally:
        algo.stop()


def test_vector_sampler_runs_in_a_remote_env_runner_with_the_learners_weights():
    """The rollout worker / central learner layout: one remote MultiAgentVectorEnvRunner actor samples,
    the learner in the driver trains, and the actor weights it syncs back are the ones the actor samples with
    (the remote module is built with its critic, which the sync leaves alone and sampling never reads)."""
    algo = _algo("vector", ["training.num_env_runners=1", "algorithm.train_batch_size=200"], num_envs=2)
    try:
        assert algo.env_runner_group.num_remote_env_runners() == 1
        kinds = algo.env_runner_group.foreach_env_runner(lambda r: type(r).__name__, local_env_runner=False)
        first, second = algo.train(), algo.train()
        remote = algo.env_runner_group.foreach_env_runner(
            lambda r: {k: v.detach().numpy().copy() for k, v in r.module["picker"].state_dict().items()},
            local_env_runner=False,
        )[0]
        learned = {k: v.detach().numpy() for k, v in algo.learner_group._learner.module["picker"].state_dict().items()}
    finally:
        algo.stop()
    assert kinds == ["MultiAgentVectorEnvRunner"]
    assert second["env_runners"]["num_env_steps_sampled_lifetime"] >= 400
    assert second["env_runners"]["weights_seq_no"] > first["env_runners"]["weights_seq_no"]
    synced = {k for k in remote if not k.startswith("critic")}  # the weight sync carries the actor only
    assert synced and synced <= set(learned)
    for key in synced:
        np.testing.assert_array_equal(remote[key], learned[key], err_msg=key)


def test_step_many_gives_the_episodes_of_stepping_each_copy():
    """The warehouse's step_many (every copy's observations built in one pass) against the runner stepping each
    copy alone: three copies, greedy, the same weights and seeds, across cuts and episode ends."""
    batched, alone = _algo("vector", SLOTS, num_envs=3), _algo("vector", SLOTS, num_envs=3)
    try:
        rb, ra = batched.env_runner_group.local_env_runner, alone.env_runner_group.local_env_runner
        assert rb._step_many is not None
        ra._step_many = None
        ra.module.set_state(rb.module.get_state())
        finished = 0
        for _ in range(8):
            a, _ = _same_greedy_fragment(rb, ra, 60)
            finished += sum(int(e.is_done) for e in a)
        assert finished >= 2
        assert [e.view.total_warehouse_steps for e in rb._copies] == [e.view.total_warehouse_steps for e in ra._copies]
    finally:
        batched.stop()
        alone.stop()
