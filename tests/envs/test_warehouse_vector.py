"""K warehouse views in lockstep (envs.warehouse.vector): the same transitions as K independent views.

The vector view builds every copy's observations in one pass of array
operations; each copy must still see exactly what its own
``WarehouseHierarchy`` would show it (keys, order, dtypes, values), through
episode ends and resets, for HSNAC and SNAC, both layouts and the feature flags.
"""

from __future__ import annotations

import numpy as np
import pytest

import envs.warehouse as wh
from envs.warehouse.hierarchy import HierarchyConfig, WarehouseHierarchy
from envs.warehouse.vector import WarehouseVectorHierarchy

SHORT = dict(wh.SMALL, num_orders=3)  # episodes of a few dozen env steps: several ends per test
VARIANTS = [
    dict(hierarchy="hsnac", action_features=True, smdp_discount=True, target_layout="legal"),
    dict(hierarchy="snac", action_features=True, target_layout="legal"),
    dict(hierarchy="hsnac", target_layout="legal", mask_manager=False),
    dict(hierarchy="hsnac", action_features=True, mask_manager=False, target_layout="legal", manager_reward="sum"),
    dict(hierarchy="hsnac", action_features=True),  # dense: the copies build their own
]
IDS = ["hsnac-features-smdp", "snac-features", "hsnac-unmasked", "hsnac-unmasked-features", "hsnac-dense"]


def assert_same(a, b, where="obs"):
    """Equal nested dicts: the same keys in the same order, arrays of the same dtype, shape and values."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), f"{where}: keys {list(a)} != {list(b)}"
        for k in a:
            assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (tuple, list)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape, where
        assert np.array_equal(a, b), f"{where}: values differ"
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} != {b!r}"


def random_actions(obs, rng):
    return {a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in obs.items()}


@pytest.mark.parametrize("variant", VARIANTS, ids=IDS)
def test_copies_step_as_independent_views(variant):
    K, steps = 3, 160
    warehouse, config = wh.WarehouseConfig(**SHORT), HierarchyConfig(**variant)
    vec = WarehouseVectorHierarchy(warehouse, config, K)
    solo = [WarehouseHierarchy(warehouse, config) for _ in range(K)]
    assert vec.batched == (config.target_layout == "legal")
    rng = np.random.default_rng(0)
    obs = []
    for k in range(K):
        got, want = vec.reset(k, seed=10 + k), solo[k].reset(seed=10 + k)
        assert_same(got, want, f"reset {k}")
        obs.append(got[0])
    ends = 0
    for t in range(steps):
        actions = [random_actions(o, rng) for o in obs]
        results = vec.step(actions)
        for k in range(K):
            want = solo[k].step(actions[k])
            assert_same(results[k], want, f"step {t} copy {k}")
            obs[k] = results[k][0]
            if results[k][2]["__all__"] or results[k][3]["__all__"]:
                ends += 1
                got, want = vec.reset(k), solo[k].reset()
                assert_same(got, want, f"reset {k} after step {t}")
                obs[k] = got[0]
    assert ends >= K  # every copy went through an episode end and a reset
    assert vec.total_warehouse_steps == sum(v.total_warehouse_steps for v in solo)
    assert [e.fallbacks for e in vec.envs] == [v.fallbacks for v in solo]


def test_thesis_preset_copies_step_as_independent_views():
    """The preset the fast path trains on: 1,276 item locations, 16 AGVs and 8 pickers, slots and features."""
    K = 2
    warehouse = wh.WarehouseConfig()
    config = HierarchyConfig(hierarchy="hsnac", action_features=True, smdp_discount=True, target_layout="legal")
    vec = WarehouseVectorHierarchy(warehouse, config, K)
    solo = [WarehouseHierarchy(warehouse, config) for _ in range(K)]
    rng = np.random.default_rng(1)
    obs = [vec.reset(k, seed=k)[0] for k in range(K)]
    for k in range(K):
        solo[k].reset(seed=k)
    for t in range(120):
        actions = [random_actions(o, rng) for o in obs]
        results = vec.step(actions)
        for k in range(K):
            assert_same(results[k], solo[k].step(actions[k]), f"step {t} copy {k}")
            obs[k] = results[k][0]


def test_a_bad_action_names_the_copy_and_moves_no_copy():
    warehouse = wh.WarehouseConfig(**SHORT)
    config = HierarchyConfig(hierarchy="snac", target_layout="legal")
    vec = WarehouseVectorHierarchy(warehouse, config, 2)
    obs = [vec.reset(k, seed=k)[0] for k in range(2)]
    before = [(e.core.t, e.core.node.copy(), e.core.target.copy()) for e in vec.envs]
    good = [{a: 0 for a in o} for o in obs]
    bad = dict(good[1])
    agent = next(iter(bad))
    bad[agent] = 10**6
    with pytest.raises(ValueError, match=rf"copy 1: {agent}: action 1000000 is outside"):
        vec.step([good[0], bad])
    missing = dict(good[1])
    missing.pop(agent)
    with pytest.raises(ValueError, match=rf"copy 1: actions: {agent!r} is in the observation dict but has no action"):
        vec.step([good[0], missing])
    with pytest.raises(ValueError, match="expected 2 action dicts"):
        vec.step(good[:1])
    for (t, node, target), e in zip(before, vec.envs):
        assert e.core.t == t and np.array_equal(e.core.node, node) and np.array_equal(e.core.target, target)
    vec.step(good)  # the same actions, corrected, still step both copies
    assert all(e.core.t > t for (t, _, _), e in zip(before, vec.envs))


@pytest.mark.parametrize("bad", [0, -1, 2.0, True])
def test_num_envs_must_be_a_positive_integer(bad):
    with pytest.raises(ValueError, match="num_envs"):
        WarehouseVectorHierarchy(wh.WarehouseConfig(**SHORT), HierarchyConfig(), bad)


def random_batch_actions(batch, rng):
    """One uniformly random legal action per request, drawn for each agent kind in one array operation."""
    out = np.zeros(batch.size, dtype=np.int64)
    for kind in batch.kinds.values():
        mask = kind["obs"]["action_mask"]
        out[kind["rows"]] = np.argmax(rng.random(mask.shape) * mask, axis=1)
    return out


def view_rewards(view, rewards_row):
    """The view's reward dict for a worker step whose workers got ``rewards_row``."""
    return view._reward_dict(rewards_row)


@pytest.mark.parametrize("variant", VARIANTS[:4], ids=IDS[:4])
def test_array_api_is_the_views_process(variant):
    """step_arrays: every copy's batch rows are its own view's observations; rewards and episode ends too,
    with the copy reset at once after an end (its next episode's agents in the same batch)."""
    K, steps = 3, 300
    warehouse, config = wh.WarehouseConfig(**SHORT), HierarchyConfig(**variant)
    vec = WarehouseVectorHierarchy(warehouse, config, K)
    solo = [WarehouseHierarchy(warehouse, config) for _ in range(K)]
    rng = np.random.default_rng(3)
    batch = vec.reset_arrays([20 + k for k in range(K)])
    want = [v.reset(seed=20 + k) for k, v in enumerate(solo)]
    for k in range(K):
        assert_same(vec.batch_obs(batch, k), want[k], f"reset {k}")
    ends = 0
    for t in range(steps):
        actions = random_batch_actions(batch, rng)
        phase = batch.phase
        per_copy = []
        for k in range(K):
            names = [n for n in vec.batch_obs(batch, k)[0]]
            per_copy.append(dict(zip(names, actions[batch.copy == k].tolist())))
        batch = vec.step_arrays(actions)
        for k in range(K):
            obs, rewards, terms, truncs, infos = solo[k].step(per_copy[k])
            if phase == "worker":
                assert view_rewards(solo[k], batch.rewards[k]) == rewards
            else:
                assert not batch.rewards[k].any() and rewards == {}
            if terms["__all__"] or truncs["__all__"]:
                ends += 1
                assert_same(batch.finals[k], (obs, rewards, terms, truncs, infos), f"final {k} at {t}")
                obs, infos = solo[k].reset()
            else:
                assert k not in batch.finals
            assert_same(vec.batch_obs(batch, k), (obs, infos), f"step {t} copy {k}")
    assert ends >= K


def test_array_api_checks_actions_naming_the_copy_and_agent_and_moves_nothing():
    vec = WarehouseVectorHierarchy(wh.WarehouseConfig(**SHORT), HierarchyConfig(target_layout="legal"), 2)
    batch = vec.reset_arrays([0, 1])
    assert batch.phase == "manager"
    t0 = [e.core.t for e in vec.envs]
    bad = np.zeros(batch.size, dtype=np.int64)
    bad[-1] = vec.S
    last = vec.envs[int(batch.copy[-1])].managers[int(batch.worker[-1])]
    with pytest.raises(ValueError, match=rf"copy 1: {last}: action {vec.S} is outside 0..{vec.S - 1}"):
        vec.step_arrays(bad)
    with pytest.raises(ValueError, match="expected .* integers"):
        vec.step_arrays(np.zeros(batch.size, dtype=np.float32))
    with pytest.raises(ValueError, match="expected .* integers"):
        vec.step_arrays(np.zeros(batch.size + 1, dtype=np.int64))
    batch = vec.step_arrays(random_batch_actions(batch, np.random.default_rng(0)))
    assert batch.phase == "worker"
    slots = np.zeros(batch.size, dtype=np.int64)
    kind = next(iter(batch.kinds.values()))
    j = 0
    r = int(kind["rows"][j])
    slots[r] = kind["num_actions"][j]  # the first padding slot of that request
    with pytest.raises(ValueError, match="the legal slots it was shown"):
        vec.step_arrays(slots)
    assert [e.core.t for e in vec.envs] == t0
    with pytest.raises(RuntimeError, match="stepped with step_arrays"):
        vec.reset(0)
    dense = WarehouseVectorHierarchy(wh.WarehouseConfig(**SHORT), HierarchyConfig(), 2)
    with pytest.raises(ValueError, match="target_layout"):
        dense.reset_arrays()


def test_a_vector_view_over_existing_views_keeps_them_and_refuses_mixed_configs():
    warehouse = wh.WarehouseConfig(**SHORT)
    legal = HierarchyConfig(hierarchy="snac", target_layout="legal")
    views = [WarehouseHierarchy(warehouse, legal) for _ in range(2)]
    vec = WarehouseVectorHierarchy.of(views)
    assert vec.envs == views and vec.num_envs == 2
    obs = [v.reset(seed=k)[0] for k, v in enumerate(views)]  # reset through the views themselves
    vec.step([random_actions(o, np.random.default_rng(0)) for o in obs])
    assert all(v.core.t > 0 for v in views)
    with pytest.raises(ValueError, match=r"views\[1\]: its warehouse or hierarchy config differs"):
        WarehouseVectorHierarchy.of([views[0], WarehouseHierarchy(warehouse, HierarchyConfig(target_layout="legal"))])
    with pytest.raises(ValueError, match="at least one"):
        WarehouseVectorHierarchy.of([])
