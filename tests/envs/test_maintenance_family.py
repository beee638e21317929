"""A family of maintenance networks (issue 19): the per-agent view draws each episode's network from it."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from envs.common.config import ConfigError, from_mapping
from envs.maintenance import EpisodeRecorder, MaintenanceAgentView, MaintenanceConfig, MaintenanceCore
from envs.maintenance.core import NetworkFamily
from envs.maintenance.views import MaintenanceJointView

FAMILY = NetworkFamily(topologies=("tree", "star"), min_assets=5, max_assets=30, branching=(2, 4))


def family_config(**family) -> MaintenanceConfig:
    return MaintenanceConfig(include_asset_id=False, family=NetworkFamily(**family) if family else FAMILY)


def test_pettingzoo_api_with_a_network_drawn_per_episode():
    parallel_api_test(MaintenanceAgentView(family_config()), num_cycles=250)
    parallel_seed_test(lambda: MaintenanceAgentView(family_config()))


def play(view: MaintenanceAgentView, episodes: int, seed: int, scale: float):
    """Random actions on the family view; each episode replayed on a bare core of the drawn network."""
    rng = np.random.default_rng(3)
    obs, infos = view.reset(seed=seed)
    for episode in range(episodes):
        if episode:
            obs, infos = view.reset()
        net = view.network
        n = net.num_assets
        assert net.family is None and net.crew_limit == max(1, round(n * 2 / 9))
        assert view.agents == [f"asset_{i}" for i in range(n)] and set(obs) == set(infos) == set(view.agents)
        core = MaintenanceCore(net)
        core.reset(view.episode_seed)
        recorder = EpisodeRecorder(core)
        while True:
            for i, a in enumerate(view.agents):
                assert set(obs[a]) == {"obs"} and np.array_equal(obs[a]["obs"], core.obs[i])
                assert view.observation_space(a).contains(obs[a])
            actions = rng.integers(0, 7, size=n)
            obs, rewards, _, truncs, infos = view.step({f"asset_{i}": int(actions[i]) for i in range(n)})
            raw = core.step(actions)
            recorder.record(actions, raw)
            assert set(rewards) == set(truncs) == {f"asset_{i}" for i in range(n)}
            assert set(rewards.values()) == {raw * scale / n}  # every size weighs alike
            if core.done:
                break
        assert all(infos[a] == recorder.metrics() for a in infos) and view.agents == []
        yield (net.topology, n, net.branching, view.episode_seed, recorder.metrics()["availability"])


def test_each_episode_is_the_drawn_network_simulated_and_the_draws_repeat_with_the_seed():
    episodes = list(play(MaintenanceAgentView(family_config(), reward_scale=0.5), 12, seed=4, scale=0.5))
    assert episodes == list(play(MaintenanceAgentView(family_config(), reward_scale=0.5), 12, seed=4, scale=0.5))
    assert episodes != list(play(MaintenanceAgentView(family_config(), reward_scale=0.5), 12, seed=5, scale=0.5))
    sizes = {n for _, n, _, _, _ in episodes}
    assert {t for t, *_ in episodes} == {"tree", "star"} and len(sizes) >= 6 and sizes <= set(range(5, 31))
    assert {b for t, _, b, _, _ in episodes if t == "tree"} <= {2, 4}


def test_spaces_are_the_largest_networks_and_the_first_draw_changes_nothing_without_a_family():
    view = MaintenanceAgentView(family_config())
    assert view.possible_agents == [f"asset_{i}" for i in range(30)]
    assert view.observation_space("asset_29")["obs"].shape == (MaintenanceCore(MaintenanceConfig()).obs_dim - 9,)
    # without a family the seed stream is as before: the same episode seeds as a plain view
    plain, again = MaintenanceAgentView(MaintenanceConfig()), MaintenanceAgentView(MaintenanceConfig())
    plain.reset(seed=3)
    seeds = [plain.episode_seed] + [plain.reset() and plain.episode_seed for _ in range(2)]
    rng = np.random.default_rng(3)
    assert seeds == [int(rng.integers(2**31)) for _ in range(3)]
    again.reset(seed=3)
    assert again.episode_seed == seeds[0]


def test_an_agent_outside_the_drawn_network_is_refused_and_nothing_changes():
    view = MaintenanceAgentView(family_config(min_assets=5, max_assets=6))
    view.reset(seed=0)
    while view.network.num_assets != 5:
        view.reset()
    t = view.core.t
    actions = {f"asset_{i}": 0 for i in range(6)}
    with pytest.raises(ValueError, match=r"unknown agent 'asset_5' \(this episode's agents are asset_0..asset_4\)"):
        view.step(actions)
    assert view.core.t == t and view.agents == [f"asset_{i}" for i in range(5)]


@pytest.mark.parametrize(
    "raw, match",
    [
        ({"family": {}}, r"include_asset_id: True must be false with a family"),
        ({"include_asset_id": False, "num_assets": 50, "family": {}}, r"num_assets: 50 is drawn per episode"),
        ({"include_asset_id": False, "topology": "star", "family": {}}, r"topology: 'star' is drawn per episode"),
        ({"include_asset_id": False, "family": {"topologies": ["ring"]}}, r"family.topologies: 'ring' must be one"),
        ({"include_asset_id": False, "family": {"topologies": []}}, r"family.topologies: \[\] must name"),
        ({"include_asset_id": False, "family": {"min_assets": 1}}, r"family.min_assets: 1 must be in \[2, 1000\]"),
        ({"include_asset_id": False, "family": {"min_assets": 9, "max_assets": 8}}, r"family.max_assets: 8"),
        ({"include_asset_id": False, "family": {"crews_per_asset": 0}}, r"family.crews_per_asset: 0"),
        ({"include_asset_id": False, "family": {"size": 3}}, r"unknown config key 'env.config.family.size'"),
    ],
)
def test_bad_family_settings_name_the_field(raw, match):
    with pytest.raises(ConfigError, match=match):
        from_mapping(MaintenanceConfig, raw, prefix="env.config")


def test_one_network_simulators_refuse_a_family():
    config = family_config()
    with pytest.raises(ConfigError, match="family: a simulator runs one network"):
        MaintenanceCore(config)
    with pytest.raises(ConfigError, match="family: a simulator runs one network"):
        MaintenanceJointView(config)


def test_with_family_state_each_agent_also_sees_its_networks_padded_state_and_graph():
    from envs.maintenance.core import normalised_adjacency

    view = MaintenanceAgentView(family_config(), family_state=True)
    parallel_api_test(MaintenanceAgentView(family_config(), family_state=True), num_cycles=120)
    space = view.observation_space("asset_0")
    assert space["state"].shape == (30, space["obs"].shape[0]) and space["graph"].shape == (30, 30)
    rng = np.random.default_rng(0)
    obs, _ = view.reset(seed=2)
    seen = set()
    for episode in range(6):
        if episode:
            obs, _ = view.reset()
        n = view.core.num_assets
        seen.add((view.network.topology, n))
        graph = normalised_adjacency(view.core.edge_index, n, 30)
        for _ in range(3):
            for i, a in enumerate(view.agents):
                o = obs[a]
                assert space.contains(o) and np.array_equal(o["obs"], view.core.obs[i])
                assert np.array_equal(o["state"][:n], view.core.obs) and not o["state"][n:].any()
                assert np.array_equal(o["graph"], graph)
                assert np.array_equal(np.flatnonzero(np.diagonal(o["graph"])), np.arange(n))  # who is in it
            obs, *_ = view.step({a: int(rng.integers(7)) for a in view.agents})
    assert len(seen) >= 4
    # the graph is the drawn network's: a star's router talks to everyone, a tree's leaves to one parent
    star = next(c for c in view._cores.values() if c.config.topology == "star")
    g = normalised_adjacency(star.edge_index, star.num_assets, 30)
    assert (g[0, : star.num_assets] > 0).all() and (g[1, 2 : star.num_assets] == 0).all()


def test_family_state_needs_a_family_and_dict_observations():
    with pytest.raises(ValueError, match="family_state: .*config.family is not set"):
        MaintenanceAgentView(MaintenanceConfig(), family_state=True)
    with pytest.raises(ValueError, match="family_state: .*local_only"):
        MaintenanceAgentView(family_config(), local_only=True, family_state=True)
