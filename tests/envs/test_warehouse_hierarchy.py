"""The HSNAC / SNAC view of the warehouse (envs.warehouse.hierarchy): PettingZoo API, config checks, bad actions.

Everything here runs without Ray or torch; the RLlib adapter is compared with
this view step for step in tests/rllib/test_warehouse_adapter.py.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import envs.warehouse as wh
from envs.common.config import ConfigError
from envs.warehouse.hierarchy import MANAGER_PREFIX, HierarchyConfig, WarehouseHierarchy

TINY = dict(
    aisles=2,
    bays_per_side=4,
    cross_aisles=2,
    bay_width_m=1.0,
    rack_depth_m=1.0,
    num_sectors=2,
    packing_stations=1,
    idle_spots=1,
    num_agvs=2,
    num_pickers=1,
    num_orders=4,
    mean_order_lines=2.0,
    max_order_lines=3,
    time_limit_s=1800.0,
)
VARIANTS = [
    dict(hierarchy="hsnac"),
    dict(hierarchy="snac"),
    dict(hierarchy="hsnac", smdp_discount=True, action_features=True, mask_manager=False),
    dict(hierarchy="hsnac", action_features=True, target_layout="legal"),
]
IDS = ["hsnac", "snac", "hsnac-smdp-features-unmasked", "hsnac-legal-slots"]


def random_legal(obs, rng):
    return {a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in obs.items()}


@pytest.mark.parametrize("variant", VARIANTS, ids=IDS)
def test_parallel_api(variant):
    parallel_api_test(wh.hierarchy_parallel_env(**TINY, **variant), num_cycles=400)


@pytest.mark.parametrize("variant", VARIANTS[:2], ids=["hsnac", "snac"])
def test_parallel_seed(variant):
    parallel_seed_test(lambda: wh.hierarchy_parallel_env(**TINY, **variant), num_cycles=100)


@pytest.mark.parametrize("variant", VARIANTS, ids=IDS)
def test_parallel_env_agrees_with_the_view_step_for_step(variant):
    """Deciding agents get the view's observation and info; the others a zero placeholder with no legal action."""
    par = wh.hierarchy_parallel_env(**TINY, **variant)
    view = wh.make_hierarchy(**TINY, **variant)
    rng = np.random.default_rng(3)
    obs_p, infos_p = par.reset(seed=11)
    obs_v, infos_v = view.reset(seed=11)
    steps = 0
    while True:
        assert set(obs_p) == set(par.possible_agents) == set(par.agents)
        for agent, o in obs_p.items():
            assert par.observation_space(agent).contains(o)
            if agent in obs_v:
                assert infos_p[agent]["deciding"]
                for k in o:
                    assert np.array_equal(o[k], obs_v[agent][k]), (agent, k)
                assert {k: v for k, v in infos_p[agent].items() if k != "deciding"} == infos_v.get(agent, {})
            else:
                assert not infos_p[agent]["deciding"] and not o["action_mask"].any()
                assert all(not v.any() for v in o.values())
        acts = random_legal(obs_v, rng)
        # actions of agents that are not deciding are ignored: send junk for them
        junk = {a: 0 for a in par.agents if a not in obs_v}
        obs_p, rew_p, term_p, trunc_p, infos_p = par.step(acts | junk)
        obs_v, rew_v, term_v, trunc_v, infos_v = view.step(acts)
        steps += 1
        assert rew_p == {a: rew_v.get(a, 0.0) for a in par.possible_agents}
        done = term_v["__all__"] or trunc_v["__all__"]
        assert all(term_p[a] == term_v["__all__"] and trunc_p[a] == trunc_v["__all__"] for a in term_p)
        if done:
            assert par.agents == [] and set(obs_v) == set(par.possible_agents)
            assert set(infos_v["agv_0"]) == set(wh.EPISODE_METRICS)
            break
    assert steps > 20


def test_view_episode_is_a_function_of_the_seed():
    a, b = wh.make_hierarchy(**TINY), wh.make_hierarchy(**TINY)
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    rng_a, rng_b = np.random.default_rng(0), np.random.default_rng(0)
    while True:
        ra = a.step(random_legal(oa, rng_a))
        rb = b.step(random_legal(ob, rng_b))
        oa, ob = ra[0], rb[0]
        assert ra[1] == rb[1] and ra[2] == rb[2]
        if ra[2]["__all__"] or ra[3]["__all__"]:
            break
    assert a.core.metrics() == b.core.metrics()
    # reset(seed=...) seeds the episode stream; options' episode_seed names the core's seed directly
    c = wh.make_hierarchy(**TINY)
    c.reset(options={"episode_seed": 123})
    d = wh.WarehouseCore(wh.WarehouseConfig(**TINY))
    d.reset(123)
    assert np.array_equal(c.core.order_table, d.order_table)


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("hierarchy", "feudal", "hierarchy"),
        ("manager_reward", "mean", "manager_reward"),
        ("reward_offset", float("nan"), "reward_offset"),
        ("reward_offset", 1e4, "reward_offset"),
        ("mask_manager", 1, "mask_manager"),
        ("target_layout", "sparse", "target_layout"),
        ("distance_scale_m", -1.0, "distance_scale_m"),
        ("distance_scale_m", float("inf"), "distance_scale_m"),
        ("distance_scale_m", True, "distance_scale_m"),
    ],
)
def test_hierarchy_config_rejects_bad_values_naming_the_field(field, value, match):
    with pytest.raises(ConfigError, match=match):
        HierarchyConfig(**{field: value})


def test_make_hierarchy_splits_and_checks_keys():
    view = wh.make_hierarchy(**TINY, hierarchy="snac", reward_offset=0.05)
    assert view.config == HierarchyConfig(hierarchy="snac", reward_offset=0.05)
    assert view.warehouse.num_agvs == 2 and not view.managers
    with pytest.raises(ConfigError, match="num_agv"):
        wh.make_hierarchy(num_agv=3)
    with pytest.raises(ConfigError, match="hierarchy"):
        wh.make_hierarchy(hierarchy="feudal")


def test_bad_actions_raise_value_errors_naming_the_agent():
    view = WarehouseHierarchy(wh.WarehouseConfig(**TINY), HierarchyConfig())
    obs, _ = view.reset(seed=0)
    first = sorted(obs)[0]
    good = {a: int(np.flatnonzero(o["action_mask"])[0]) for a, o in obs.items()}
    with pytest.raises(ValueError, match=first):
        view.step({a: v for a, v in good.items() if a != first})  # missing
    with pytest.raises(ValueError, match=first):
        view.step(good | {first: view.S})  # outside Discrete(S)
    with pytest.raises(ValueError, match=first):
        view.step(good | {first: 0.5})  # not an integer
    with pytest.raises(ValueError, match="nobody"):
        view.step(good | {"nobody": 0})
    obs, *_ = view.step(good)  # the failed calls changed nothing: the same heads still decide
    assert obs and all(a.startswith("agv") or a.startswith("picker") for a in obs)


@pytest.mark.parametrize(
    "preset, variant",
    [
        (wh.SMALL, dict(hierarchy="hsnac", action_features=True)),
        (wh.SMALL, dict(hierarchy="snac", action_features=True, smdp_discount=True)),
        (TINY, dict(hierarchy="hsnac", action_features=True, mask_manager=False)),  # with sector fallbacks
        (TINY, dict(hierarchy="snac")),
    ],
    ids=["small-hsnac", "small-snac-smdp", "tiny-hsnac-unmasked", "tiny-snac-no-features"],
)
def test_legal_layout_is_the_dense_process_over_slots(preset, variant):
    """``target_layout: legal`` shows each worker its legal targets in increasing order, padded, with the dense
    entries of those targets; a slot chosen there is that target chosen in the dense view: the same episodes."""
    config = wh.WarehouseConfig(**preset, enforce_masks=True)
    dense = WarehouseHierarchy(config, HierarchyConfig(**variant))
    legal = WarehouseHierarchy(config, HierarchyConfig(**variant, target_layout="legal"))
    for w in dense.workers:
        n = int(legal.action_spaces[w].n)
        assert n < dense.action_spaces[w].n and legal.observation_spaces[w]["targets"].shape == (n,)
    rng = np.random.default_rng(7)
    obs_d, _ = dense.reset(seed=2)
    obs_l, _ = legal.reset(seed=2)
    episodes = slots = 0
    fallbacks = 0
    for _ in range(1500):
        assert obs_d.keys() == obs_l.keys()
        act_d, act_l = {}, {}
        for agent, o in obs_d.items():
            got = obs_l[agent]
            assert legal.observation_spaces[agent].contains(got), agent
            if agent.startswith(MANAGER_PREFIX):
                assert all(np.array_equal(o[k], got[k]) for k in o) and o.keys() == got.keys()
                act_d[agent] = act_l[agent] = int(rng.choice(np.flatnonzero(o["action_mask"])))
                continue
            targets = np.flatnonzero(o["action_mask"])
            k = targets.size
            assert np.array_equal(got["targets"][:k], targets) and not got["targets"][k:].any()
            assert got["action_mask"][:k].all() and not got["action_mask"][k:].any()
            assert np.array_equal(got["observations"], o["observations"])
            assert np.array_equal(got["distance"][:k], o["distance"][targets])
            if "action_features" in o:
                assert np.array_equal(got["action_features"][:k], o["action_features"][targets])
                assert not got["action_features"][k:].any()
            slot = int(rng.integers(k))
            act_l[agent], act_d[agent] = slot, int(targets[slot])
            slots += 1
        step_d, step_l = dense.step(act_d), legal.step(act_l)
        obs_d, obs_l = step_d[0], step_l[0]
        assert step_d[1:] == step_l[1:]  # rewards, done flags and infos
        if step_d[2]["__all__"] or step_d[3]["__all__"]:
            assert dense.core.metrics() == legal.core.metrics()
            fallbacks += legal.fallbacks
            episodes += 1
            obs_d, _ = dense.reset()
            obs_l, _ = legal.reset()
    assert episodes >= 1 and slots > 200
    if variant.get("mask_manager") is False:
        assert fallbacks > 0  # the fallback branch (the whole legal mask) was taken


@pytest.mark.parametrize("layout", ["dense", "legal"])
def test_a_fixed_distance_scale_rescales_every_distance_and_nothing_else(layout):
    """``distance_scale_m``: the distances of the observations are in units of that many metres (on any layout)
    rather than of the layout's largest shortest path; counts, flags, masks and the episode are unchanged."""
    config = wh.WarehouseConfig(**TINY)
    variant = dict(hierarchy="hsnac", action_features=True, target_layout=layout)
    default = WarehouseHierarchy(config, HierarchyConfig(**variant))
    metres = WarehouseHierarchy(config, HierarchyConfig(**variant, distance_scale_m=4.0))
    largest = default.features.dist_scale  # cm
    assert metres.features.dist_scale == 400.0 and largest > 400.0
    ratio = np.float32(largest / 400.0)
    # the distance columns of the per-target features (envs.warehouse.features): AGV 0 (distance), 5 (nearest
    # picker), 7 (open line x nearest picker); picker 0 (distance); the picker's meeting time (5) is clamped at 1
    columns = {"agv": [0, 5, 7], "picker": [0]}
    clamped = {"agv": [], "picker": [5]}
    rng = np.random.default_rng(3)
    obs_a, _ = default.reset(seed=4)
    obs_b, _ = metres.reset(seed=4)
    compared = 0
    for _ in range(300):
        assert obs_a.keys() == obs_b.keys()
        for agent, a in obs_a.items():
            b = obs_b[agent]
            assert np.array_equal(a["action_mask"], b["action_mask"]) and np.array_equal(
                a["observations"], b["observations"]
            )
            if agent.startswith(MANAGER_PREFIX):
                continue
            np.testing.assert_allclose(b["distance"], a["distance"] * ratio, rtol=1e-5)
            kind = "agv" if agent.startswith("agv_") else "picker"
            cols = columns[kind]
            np.testing.assert_allclose(
                b["action_features"][..., cols], a["action_features"][..., cols] * ratio, rtol=1e-5
            )
            rest = [c for c in range(a["action_features"].shape[-1]) if c not in cols + clamped[kind]]
            assert np.array_equal(a["action_features"][..., rest], b["action_features"][..., rest])
            compared += 1
        actions = random_legal(obs_a, rng)
        step_a, step_b = default.step(actions), metres.step(actions)
        assert step_a[1:] == step_b[1:]
        obs_a, obs_b = step_a[0], step_b[0]
        if step_a[2]["__all__"] or step_a[3]["__all__"]:
            assert default.core.metrics() == metres.core.metrics()
            obs_a, _ = default.reset()
            obs_b, _ = metres.reset()
    assert compared > 100


def test_a_padding_slot_raises_naming_the_worker_and_changes_nothing():
    view = WarehouseHierarchy(wh.WarehouseConfig(**wh.SMALL), HierarchyConfig(hierarchy="snac", target_layout="legal"))
    obs, _ = view.reset(seed=0)
    first = sorted(obs)[0]
    good = {a: 0 for a in obs}
    padding = int(obs[first]["action_mask"].sum())
    assert padding < view.action_spaces[first].n
    t = view.core.t
    with pytest.raises(ValueError, match=f"{first}: action {padding} is a padding slot"):
        view.step(good | {first: padding})
    assert view.core.t == t
    obs2, *_ = view.step(good)
    assert view.core.t > t and obs2


def test_view_imports_neither_ray_nor_torch():
    code = (
        "import sys, envs.warehouse as wh; v = wh.make_hierarchy(**wh.SMALL); v.reset(seed=0); "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('ray', 'torch')]; assert not bad, bad"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
