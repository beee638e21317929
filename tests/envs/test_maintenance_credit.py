"""Difference rewards (``model.credit: difference``): each asset's share of the shared reward.

Asset ``i``'s difference reward is the shared reward (eq. 3.11) minus the shared reward had ``i``
been up and not visited. The counterfactual is checked by recomputing availability with ``i``
brought up, on trees, stars, a DAG with several parents per asset and a network without
dependencies.
"""

from __future__ import annotations

import numpy as np
import pytest

from envs.maintenance.core import (
    ACTION_NAMES,
    MaintenanceConfig,
    MaintenanceCore,
    build_graphs,
    difference_blame,
    sole_cause,
)
from envs.maintenance.vector import MaintenanceVectorEnv
from envs.maintenance.views import MaintenanceJointView

DAG = MaintenanceConfig(
    topology="custom",
    num_assets=7,
    dependencies=((1, 0), (2, 0), (3, 1), (3, 2), (4, 3), (5, 2), (5, 1), (6, 4)),
)
NETWORKS = [
    MaintenanceConfig(topology="tree", num_assets=40, branching=3),
    MaintenanceConfig(topology="star", num_assets=9),
    MaintenanceConfig(topology="complete", num_assets=9),
    DAG,
]


def _usable(up: np.ndarray, levels) -> int:
    usable = up.copy()
    for child, parent in levels:
        usable[child[~usable[parent]]] = False
    return int(usable.sum())


@pytest.mark.parametrize("config", NETWORKS, ids=lambda c: c.topology)
def test_blame_counts_the_assets_that_bringing_one_asset_up_would_restore(config):
    levels = build_graphs(config).levels
    n = config.num_assets
    rng = np.random.default_rng(5)
    for _ in range(200):
        up = rng.random(n) < rng.uniform(0.3, 0.95)
        base = _usable(up, levels)
        want = [_usable(np.where(np.arange(n) == i, True, up), levels) - base for i in range(n)]
        np.testing.assert_array_equal(difference_blame(up, levels), want)


def test_an_asset_with_two_down_ancestors_is_nobodys_alone():
    levels = build_graphs(DAG).levels
    up = np.ones(7, dtype=bool)
    up[[1, 2]] = False  # 3 and 5 depend on both; 4 and 6 through 3
    cause = sole_cause(up, levels)
    assert cause[1] == 1 and cause[2] == 2
    assert (cause[[3, 4, 5, 6]] == -1).all()
    up[2] = True  # now 1 alone holds 3, 4, 5 and 6 down
    np.testing.assert_array_equal(difference_blame(up, levels), [0, 5, 0, 0, 0, 0, 0])


def test_difference_rewards_are_the_shared_reward_minus_its_counterfactual():
    config = MaintenanceConfig(topology="tree", num_assets=30, branching=3, crew_limit=5, alpha=0.7, beta=1.3)
    core = MaintenanceCore(config)
    core.reset(11)
    rng = np.random.default_rng(0)
    levels = build_graphs(config).levels
    seen_blame = False
    for _ in range(config.episode_length):
        actions = rng.integers(0, 7, size=30) * (rng.random(30) < 0.3)
        reward = core.step(actions)
        got = core.difference_rewards()
        for i in range(30):
            up = core.up.copy()
            up[i] = True
            counterfactual = -config.alpha * (core.last_costs.sum() - core.last_costs[i])
            counterfactual -= config.beta * (30 - _usable(up, levels))
            assert got[i] == pytest.approx(reward - counterfactual)
        seen_blame |= bool((got < -config.alpha * core.last_costs - 1e-9).any())
    assert seen_blame  # some asset was charged for others it held down


@pytest.mark.parametrize("credit", ["difference", "crew_difference"])
def test_the_joint_and_vector_views_hand_out_the_scaled_difference_rewards(credit):
    config = MaintenanceConfig(topology="tree", num_assets=13, branching=3, crew_limit=2)
    crews = credit == "crew_difference"
    view = MaintenanceJointView(config, reward_scale=0.5, credit=credit)
    vec = MaintenanceVectorEnv(config, 2, reward_scale=0.5, credit=credit)
    view.reset(seed=3)
    vec.reset([3, 4])
    rng = np.random.default_rng(1)
    crew_charged = False
    for _ in range(30):
        actions = rng.integers(0, 7, size=(2, 13))
        _, shared, *_ = view.step(actions[0])
        _, vec_shared, *_ = vec.step(actions)
        np.testing.assert_allclose(view.agent_rewards, view.core.difference_rewards(crews=crews) * 0.5 * 13)
        np.testing.assert_allclose(vec.agent_rewards[0], view.agent_rewards, rtol=1e-6)
        assert vec_shared[0] == pytest.approx(shared)  # the shared reward is unchanged
        crew_charged |= not np.allclose(view.agent_rewards, view.core.difference_rewards() * 0.5 * 13)
    assert crew_charged == crews  # only the crew-aware credit charges for crews
    assert MaintenanceVectorEnv(config, 2).agent_rewards is None
    with pytest.raises(ValueError, match="credit: 'own'"):
        MaintenanceJointView(config, credit="own")


def _covers(action: int) -> np.ndarray:
    """The components an action maintains, read off its Table 3.4 name."""
    name = ACTION_NAMES[action]
    return np.array(["c1" in name, "c2" in name])


@pytest.mark.parametrize("charge_unserved", [True, False])
def test_crew_difference_charges_a_served_request_for_the_waiting_one_its_crew_would_have_fixed(charge_unserved):
    config = MaintenanceConfig(
        topology="tree", num_assets=30, branching=3, crew_limit=4, alpha=0.7, beta=1.3, charge_unserved=charge_unserved
    )
    core = MaintenanceCore(config)
    core.reset(12)
    rng = np.random.default_rng(2)
    levels = build_graphs(config).levels
    costs = np.asarray(config.action_costs)
    charged = 0
    for _ in range(config.episode_length):
        actions = rng.integers(1, 7, size=30) * (rng.random(30) < rng.uniform(0.05, 0.5))
        core.step(actions)
        got = core.difference_rewards(crews=True) - core.difference_rewards()
        waiting = np.flatnonzero((actions != 0) & ~core.served)
        gains = []
        for j in waiting:  # serve j instead: it comes up when its operation covers every failed component
            up = core.up.copy()
            up[j] |= not (core.failed[j] & ~_covers(actions[j])).any()
            gain = config.beta * (_usable(up, levels) - _usable(core.up, levels))
            gains.append(gain - (0.0 if charge_unserved else config.alpha * costs[actions[j]]))
        want = np.where(core.served, np.mean(gains) if gains else 0.0, 0.0)
        np.testing.assert_allclose(-got, want, atol=1e-12)
        if np.count_nonzero(actions) <= config.crew_limit:
            assert not got.any()  # no crew was taken from anyone
        charged += bool((got < 0).any())
    assert charged  # some served request was charged
