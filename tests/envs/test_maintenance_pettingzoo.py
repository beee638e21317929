"""The maintenance PettingZoo wrapper: API compliance, agreement with the core, bad input."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import envs.maintenance as maintenance
from envs.maintenance import MaintenanceConfig, MaintenanceCore


@pytest.mark.parametrize("config", [{}, {"topology": "star"}, {"topology": "tree", "num_assets": 30, "branching": 3}])
def test_pettingzoo_api(config):
    parallel_api_test(maintenance.parallel_env(**config), num_cycles=150)
    parallel_seed_test(lambda: maintenance.parallel_env(**config))


def test_core_and_wrapper_agree_step_for_step():
    config = MaintenanceConfig(topology="star")
    env = maintenance.MaintenanceParallelEnv(config)
    core = MaintenanceCore(config)
    obs, _ = env.reset(seed=11)
    core_obs = core.reset(11)
    rng = np.random.default_rng(0)
    steps = 0
    while env.agents:
        assert np.array_equal(np.stack([obs[a] for a in env.possible_agents]), core_obs)
        actions = rng.integers(0, 7, size=9)
        obs, rewards, terms, truncs, infos = env.step({f"asset_{i}": int(actions[i]) for i in range(9)})
        reward = core.step(actions)
        assert all(r == reward for r in rewards.values())
        assert [infos[f"asset_{i}"]["served"] for i in range(9)] == core.served.tolist()
        steps += 1
    assert steps == config.episode_length
    assert all(truncs.values()) and not any(terms.values())


def test_state_and_graph_interface():
    env = maintenance.parallel_env(topology="star")
    obs, _ = env.reset(seed=0)
    state = env.state()
    assert state.shape == env.state_space.shape == (9, 18)
    assert np.array_equal(state[4], obs["asset_4"])
    assert env.edge_index.shape == (2, 16) and env.edge_index.dtype == np.int64
    assert env.dependency_edges.shape == (2, 8)
    # each agent sees its own asset: the one-hot id sits at its own index
    for i in range(9):
        assert obs[f"asset_{i}"][9 + i] == 1.0 and obs[f"asset_{i}"][9:].sum() == 1.0
    assert env.observation_space("asset_0") is env.observation_space("asset_0")


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"asset_3": 9}, "asset_3.*out of range"),
        ({"asset_3": -1}, "asset_3.*out of range"),
        ({"asset_3": 1.0}, "asset_3.*integer"),
        ({"asset_3": "2"}, "asset_3.*integer"),
        ({"asset_3": True}, "asset_3.*integer"),
        ({"asset_99": 0}, "unknown agent 'asset_99'"),
    ],
)
def test_invalid_actions_raise_value_error_naming_the_agent(bad, match):
    env = maintenance.parallel_env()
    env.reset(seed=0)
    actions = {a: 0 for a in env.agents}
    actions.update(bad)
    with pytest.raises(ValueError, match=match):
        env.step(actions)
    assert env.core.t == 0  # nothing happened


def test_missing_action_is_an_error():
    env = maintenance.parallel_env()
    env.reset(seed=0)
    actions = {a: 0 for a in env.agents}
    del actions["asset_5"]
    with pytest.raises(ValueError, match="asset_5"):
        env.step(actions)


def test_parallel_env_rejects_unknown_and_invalid_config():
    with pytest.raises(ValueError, match="crew_limt"):
        maintenance.parallel_env(crew_limt=2)
    with pytest.raises(ValueError, match="crew_limit"):
        maintenance.parallel_env(crew_limit=-2)
    with pytest.raises(ValueError, match="topology"):
        maintenance.parallel_env(topology="mesh")


def test_thousand_asset_network_runs():
    env = maintenance.parallel_env(topology="tree", num_assets=1000, branching=10, episode_length=3)
    obs, _ = env.reset(seed=0)
    assert len(obs) == 1000 and obs["asset_999"].shape == (1009,)
    while env.agents:
        env.step({a: 0 for a in env.agents})
