"""``training.sampler: vector``: the numpy vector view and the VectorEnvRunner against the stock path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from envs.maintenance import MaintenanceConfig
from envs.maintenance.vector import MaintenanceVectorEnv
from envs.maintenance.views import MaintenanceJointView
from rllib_ext import training as tr
from rllib_ext.experiment import load_experiment

REPO = Path(__file__).resolve().parents[2]
QUICKSTART = REPO / "tune_configs/maintenance/quickstart.yaml"


def test_vector_view_replays_k_independent_joint_views_across_episode_ends():
    config = MaintenanceConfig(topology="star", episode_length=20)
    k, seed = 3, 11
    venv = MaintenanceVectorEnv(config, k, reward_scale=0.5)
    singles = [MaintenanceJointView(config, reward_scale=0.5) for _ in range(k)]
    obs = venv.reset([seed + i for i in range(k)])
    for i, view in enumerate(singles):
        np.testing.assert_array_equal(obs[i], view.reset(seed=seed + i)[0])
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(50):  # 2.5 episodes per copy
        actions = rng.integers(0, 7, size=(k, config.num_assets))
        obs, rewards, terminated, truncated, infos = venv.step(actions)
        for i, view in enumerate(singles):
            o, r, te, tr_, info = view.step(actions[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rewards[i] == r and terminated[i] == te and truncated[i] == tr_ and infos[i] == info
            if tr_:
                ends += 1
                np.testing.assert_array_equal(venv.reset_one(i), view.reset()[0])
    assert ends == 2 * k


def test_vector_view_can_end_its_episodes_terminated_at_the_time_limit():
    config = MaintenanceConfig(topology="star", episode_length=20)
    plain, ending = MaintenanceVectorEnv(config, 2), MaintenanceVectorEnv(config, 2, time_limit_terminates=True)
    np.testing.assert_array_equal(plain.reset([3, 4]), ending.reset([3, 4]))
    rng = np.random.default_rng(1)
    for t in range(20):
        actions = rng.integers(0, 7, size=(2, config.num_assets))
        obs_a, rew_a, term_a, trunc_a, info_a = plain.step(actions)
        obs_b, rew_b, term_b, trunc_b, info_b = ending.step(actions)
        np.testing.assert_array_equal(obs_a, obs_b)
        np.testing.assert_array_equal(rew_a, rew_b)
        assert info_a == info_b
        last = t == 19
        assert list(trunc_a) == [last, last] and not term_a.any()
        assert list(term_b) == [last, last] and not trunc_b.any()
    with pytest.raises(ValueError, match="time_limit_terminates"):
        MaintenanceVectorEnv(config, 2, time_limit_terminates="yes")


def test_vector_view_names_the_copy_and_agent_of_a_bad_action():
    venv = MaintenanceVectorEnv(MaintenanceConfig(topology="star"), 2)
    venv.reset([0, 1])
    actions = np.zeros((2, 9), dtype=np.int64)
    actions[1, 3] = 9
    with pytest.raises(ValueError, match=r"copy 1: .*asset_3.*9"):
        venv.step(actions)


def _runner(cls, overrides):
    experiment = load_experiment(QUICKSTART, ["training.seed=5", "training.num_envs_per_env_runner=3", *overrides])
    return cls(config=tr.build_algorithm_config(experiment))


def _completed(episodes):
    done = [e for e in episodes if e.is_done]
    return sorted(done, key=lambda e: e.get_observations(0).tobytes())


@pytest.mark.slow
def test_vector_runner_gives_the_stock_runners_episodes_for_the_same_seed_and_policy():
    from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner

    from rllib_ext.vector_runner import VectorEnvRunner

    stock = _runner(SingleAgentEnvRunner, ["training.agent_view=joint"])
    vector = _runner(VectorEnvRunner, ["training.agent_view=joint", "training.sampler=vector"])
    vector.module.set_state(stock.module.get_state())
    a = _completed(stock.sample(num_timesteps=3 * 230, explore=False))
    b = _completed(vector.sample(num_timesteps=3 * 230, explore=False))
    assert len(a) == len(b) == 6  # two 100-step episodes per copy
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.get_observations(), y.get_observations())
        np.testing.assert_array_equal(x.get_actions(), y.get_actions())
        np.testing.assert_allclose(x.get_rewards(), y.get_rewards())


def test_vector_sampler_per_agent_semantics_reach_the_learner_config():
    experiment = load_experiment(QUICKSTART, ["training.sampler=vector"])
    config = tr.build_algorithm_config(experiment)
    assert config.env_runner_cls.__name__ == "VectorEnvRunner"
    assert config.learner_config_dict["per_agent_mean"] == 9
    assert config.minibatch_size == 45  # 400 agent steps = 45 network steps of 9 assets (rounded up)
    # per-agent semantics end at the time limit terminated, as the per-agent view's MultiAgentEpisode does
    assert config.env_config["time_limit_terminates"] is True
    joint = tr.build_algorithm_config(
        load_experiment(QUICKSTART, ["training.sampler=vector", "training.agent_view=joint"])
    )
    assert "per_agent_mean" not in joint.learner_config_dict and joint.minibatch_size == 400
    assert "time_limit_terminates" not in joint.env_config  # the joint view's stock episodes stay truncated


@pytest.mark.parametrize(
    "override, key",
    [
        (["model.critic=iac", "training.agent_view=joint"], "training.agent_view: 'joint' needs a centralised critic"),
        (["algorithm.name=ppo"], "training.sampler: 'vector' with per-agent semantics trains algorithm.name: a2c"),
        (
            ["training.fault_injection_step=3", "training.fault_injection_marker=/tmp/x"],
            "training.fault_injection_step",
        ),
    ],
)
def test_vector_sampler_rejects_what_it_cannot_honour(override, key):
    from envs.common.config import ConfigError

    with pytest.raises(ConfigError, match=key):
        tr.build_algorithm_config(load_experiment(QUICKSTART, ["training.sampler=vector", *override]))


def test_domains_without_a_vector_view_reject_the_vector_sampler():
    from envs.common.config import ConfigError

    for path in ("tune_configs/binpack/alphazero_tiny.yaml", "tune_configs/referential/digits.yaml"):
        with pytest.raises(ConfigError, match=r"training.sampler: 'vector' is not supported by env"):
            tr.build_algorithm_config(load_experiment(REPO / path, ["training.sampler=vector"]))


@pytest.mark.slow
def test_vector_sampler_trains_with_finite_losses_and_reports_the_domain_metrics(tmp_path):
    experiment = load_experiment(
        QUICKSTART,
        ["training.sampler=vector", "training.num_envs_per_env_runner=4", "env.config.include_asset_id=false"],
    )
    algo = tr.build_algorithm_config(experiment).build_algo()
    try:
        for _ in range(2):
            result = algo.train()
        checkpoint = tmp_path / "checkpoint"
        algo.save_to_path(str(checkpoint))
    finally:
        algo.stop()
    runners, learner = result["env_runners"], result["learners"]["default_policy"]
    assert 0.0 < runners["availability"] <= 1.0 and runners["episode_len_mean"] == 100
    assert np.isfinite(learner["policy_loss"]) and np.isfinite(learner["vf_loss"])
    assert result["num_env_steps_sampled_lifetime"] == 800

    # the joint module exports as the per-agent actor: a row's observation in, Discrete(7) logits out,
    # the same logits the trained module gives that row of the joint observation, on any network size
    import torch
    from ray.rllib.core.columns import Columns

    from envs.maintenance import MaintenanceConfig, MaintenanceCore
    from rllib_ext.checkpoints import load_module, write_experiment
    from rllib_ext.export import export
    from rllib_ext.maintenance.deploy import ExportedPolicy

    write_experiment(checkpoint, experiment.raw)
    meta = export(checkpoint, tmp_path / "art")
    spec = meta["modules"]["shared"]
    assert spec["action_space"] == {"type": "Discrete", "n": 7} and meta["observation"]["shape"] == [9]
    module = load_module(checkpoint)
    for n in (9, 40):
        core = MaintenanceCore(MaintenanceConfig(topology="tree", num_assets=n, include_asset_id=False))
        core.reset(1)
        obs = torch.from_numpy(np.array(core.obs, dtype=np.float32))
        with torch.no_grad():
            joint = module.forward_inference({Columns.OBS: obs.unsqueeze(0)})[Columns.ACTION_DIST_INPUTS]
        np.testing.assert_allclose(
            ExportedPolicy(tmp_path / "art", num_assets=n).logits(core.obs),
            joint.reshape(n, 7).numpy(),
            rtol=1e-5,
            atol=1e-5,
        )


@pytest.mark.slow
def test_vector_runner_samples_as_a_remote_ray_actor_feeding_the_driver_learner():
    experiment = load_experiment(
        QUICKSTART, ["training.sampler=vector", "training.num_env_runners=1", "training.num_envs_per_env_runner=4"]
    )
    algo = tr.build_algorithm_config(experiment).build_algo()
    try:
        assert algo.env_runner_group.num_remote_env_runners() == 1
        first = algo.train()
        second = algo.train()
    finally:
        algo.stop()
    assert second["num_env_steps_sampled_lifetime"] == 800
    # weights reached the remote runner: the policy it samples with changed after the first update
    assert second["env_runners"]["weights_seq_no"] > first["env_runners"]["weights_seq_no"]
    assert 0.0 < second["env_runners"]["availability"] <= 1.0


def test_a_minibatch_of_a_few_env_steps_on_the_vector_sampler_is_warned_about(capsys):
    """minibatch_size counts agent steps: at N = 100 the default 400 is 4 env steps on the vector sampler,
    ~100 gradient steps per batch (every such run collapsed); the builder says so on stderr, once."""
    from rllib_ext.maintenance import builder

    builder._warned.clear()
    tree = ["env.config.topology=tree", "env.config.num_assets=100", "env.config.crew_limit=22"]
    experiment = load_experiment(QUICKSTART, ["training.sampler=vector", *tree])
    tr.build_algorithm_config(experiment)
    tr.build_algorithm_config(experiment)
    err = capsys.readouterr().err
    assert err.count("warning: algorithm.minibatch_size: 400 agent steps is 4 env step(s) of 100 assets") == 1
    assert "about 100 gradient steps per 400-env-step batch" in err
    for overrides in (
        ["training.sampler=vector", *tree, "algorithm.minibatch_size=null"],  # one step per batch
        ["training.sampler=vector"],  # the star: 45 env steps
        tree,  # the per-agent view: 400 agent steps are 400 module steps
    ):
        builder._warned.clear()
        tr.build_algorithm_config(load_experiment(QUICKSTART, overrides))
        assert "warning" not in capsys.readouterr().err, overrides
