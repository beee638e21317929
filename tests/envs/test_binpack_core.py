"""Bin-packing core: generators, legal-move mask, placement, reward, state snapshots, instance files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from envs.binpack import BinPackConfig, BinPackCore, BinPackInstance, load_instances, save_instances
from envs.binpack.instances import fixed_demand_instance, guillotine_instance
from envs.common.config import ConfigError, from_mapping


def naive_mask(core: BinPackCore) -> np.ndarray:
    """Legal moves straight from the rules on a dense grid (slow, obvious)."""
    grid = core.bin_grid()
    bin_h, width = grid.shape
    mask = np.zeros(core.num_actions, dtype=np.int8)
    for i in range(core.n):
        if core.xs[i] >= 0:
            continue
        c, d = core.heights[i], core.durations[i]
        for x in range(width - d + 1):
            free_rows = [r for r in range(bin_h) if not grid[r, x : x + d].any()]
            if len(free_rows) >= c and (x == 0 or grid[free_rows[0], x - 1]):
                mask[i * width + x] = 1
    return mask


def core_for(heights, durations, height=15, width=15, num_items=None, optimum=None) -> BinPackCore:
    core = BinPackCore(BinPackConfig(bin_height=height, bin_width=width, num_items=num_items or len(heights)))
    core.load(BinPackInstance(heights=heights, durations=durations, optimum=optimum))
    return core


# ---------------------------------------------------------------- generators
@pytest.mark.parametrize("seed", range(40))
def test_guillotine_pieces_tile_the_optimum_rectangle_exactly(seed):
    rng = np.random.default_rng(seed)
    inst = guillotine_instance(rng, num_items=10, width=15, low=2, high=15)
    assert 2 <= inst.optimum <= 15 and inst.num_items == 10
    cover = np.zeros((inst.optimum, 15), dtype=int)
    for (x, y, d, c), hk, dk in zip(inst.pieces, inst.heights, inst.durations):
        assert (d, c) == (dk, hk) and d >= 1 and c >= 1
        assert x + d <= 15 and y + c <= inst.optimum
        cover[y : y + c, x : x + d] += 1
    assert (cover == 1).all()  # every cell of C* x D* exactly once
    assert inst.lower_bound(15) == inst.optimum


def test_guillotine_draws_the_whole_optimum_range_and_shuffles_items():
    optima = {guillotine_instance(np.random.default_rng(s), 10, 15, 2, 15).optimum for s in range(400)}
    assert optima == set(range(2, 16))
    # the first item is not always the block at the origin
    first_xy = {guillotine_instance(np.random.default_rng(s), 10, 15, 2, 15).pieces[0][:2] for s in range(50)}
    assert len(first_xy) > 5


def test_fixed_demand_keeps_heights_and_draws_durations_in_range():
    heights = (3, 7, 4, 2, 2, 5, 2, 2, 2, 8)
    for seed in range(20):
        inst = fixed_demand_instance(np.random.default_rng(seed), heights, 1, 5, 0.5 * 225)
        assert inst.heights == heights and inst.optimum is None
        assert all(1 <= d <= 5 for d in inst.durations)
        assert inst.area <= 112.5
    seen = {fixed_demand_instance(np.random.default_rng(s), heights, 1, 5, 112.5).durations for s in range(5)}
    assert len(seen) > 1


def test_core_reset_is_seeded():
    core = BinPackCore()
    core.reset(seed=5)
    a = core.instance
    core.reset(seed=6)
    core.reset(seed=5)
    assert core.instance == a


# ---------------------------------------------------------------- legality and placement
def test_empty_bin_allows_only_column_zero():
    core = core_for((3, 2), (4, 5))
    assert core.legal_actions() == [0, 15]


def test_left_adjacency_is_judged_at_the_items_lowest_row():
    core = core_for((2, 1, 1), (1, 2, 1), height=5, width=5)
    core.step(0 * 5 + 0)  # item 0 (2 x 1) at column 0: rows 0, 1 of column 0
    legal = set(core.legal_actions())
    assert {5 + 0, 5 + 1} <= legal  # item 1 (1 x 2) at columns 0 and 1
    assert 5 + 2 not in legal  # column 1, row 0 is free: not adjacent
    assert 10 + 1 in legal and 10 + 2 not in legal
    assert (naive_mask(core) == core.action_mask()).all()


def test_item_fills_lowest_free_rows_even_when_not_contiguous():
    core = core_for((2, 1, 1, 2), (1, 1, 2, 1), height=5, width=3)
    core.step(0 * 3 + 0)  # A at column 0: rows {0, 1}
    core.step(1 * 3 + 1)  # B at column 1: row {0}
    core.step(2 * 3 + 0)  # C spans columns 0-1: first row free in both is 2
    assert core.rows[2] == 0b100
    core.step(3 * 3 + 1)  # D in column 1: free rows are 1, 3, 4 -> takes {1, 3}
    assert core.rows[3] == 0b1010
    assert core.height == 4
    assert core.item_grid()[:, 1].tolist() == [1, 3, 2, 3, -1]


@pytest.mark.parametrize("seed", range(25))
def test_mask_matches_naive_reference_along_random_episodes(seed):
    core = BinPackCore()
    core.reset(seed=seed)
    rng = np.random.default_rng(100 + seed)
    while True:
        mask = core.action_mask()
        assert (mask == naive_mask(core)).all()
        legal = np.flatnonzero(mask)
        assert sorted(core.legal_actions()) == legal.tolist()
        for a in rng.choice(core.num_actions, size=20):
            assert (core.explain_illegal(int(a)) is None) == bool(mask[a])
        if legal.size == 0:
            break
        core.step(int(rng.choice(legal)))


def test_search_actions_collapse_identical_items():
    core = core_for((2, 2, 1), (3, 3, 3))
    assert core.legal_actions() == [0, 15, 30]
    assert core.search_actions() == [0, 30]


# ---------------------------------------------------------------- reward and metrics
def test_reward_uses_ceiling_of_area_bound():
    # area 6 on a 4-wide horizon: H* = ceil(6 / 4) = 2, not 1.5
    core = core_for((1, 1), (3, 3), height=4, width=4)
    assert core.step(0) == 0.0
    r = core.step(4 + 0)
    assert core.done and core.height == 2
    assert r == pytest.approx(1.0)
    m = core.metrics()
    assert m["optimality_ratio"] == 0.0 or m["optimality_ratio"] == 1.0
    assert m["utilisation"] == pytest.approx(6 / (2 * 3))  # used span is 3 slots


def test_reward_uses_tallest_item_bound():
    # area 4 on a 4-wide horizon, but the tallest item is 3: H* = 3
    good = core_for((3, 1), (1, 1), height=4, width=4, optimum=3)
    good.step(0)
    assert good.step(4 + 1) == pytest.approx(1.0)
    assert good.metrics()["optimality_ratio"] == 1.0
    bad = core_for((3, 1), (1, 1), height=4, width=4, optimum=3)
    bad.step(0)
    assert bad.step(4 + 0) == pytest.approx(3 / 4)  # stacked on top: H~ = 4
    m = bad.metrics()
    assert m["optimality_ratio"] == 0.0 and m["used_height"] == 4.0
    assert m["utilisation"] == pytest.approx(4 / (4 * 1))


def test_unplaceable_item_ends_the_episode_with_zero_reward():
    core = core_for((1, 1, 1), (1, 1, 2), height=2, width=2)
    core.step(0)  # 1 x 1 at column 0, row 0
    assert core.step(1 * 2 + 0) == 0.0  # second 1 x 1 on top: column 0 full
    assert core.done and not core.all_placed and core.legal_actions() == []
    assert core.reward() == 0.0
    m = core.metrics()
    assert m["mean_reward"] == 0.0 and m["failed"] == 1.0 and m["utilisation"] == 0.0


def test_optimality_without_known_optimum_uses_the_lower_bound():
    core = core_for((2, 2), (3, 3), height=5, width=6)
    core.step(0)
    core.step(6 + 3)
    assert core.height == 2 and core.metrics()["optimality_ratio"] == 1.0


# ---------------------------------------------------------------- state snapshots
def test_get_state_set_state_round_trip():
    core = BinPackCore()
    core.reset(seed=11)
    rng = np.random.default_rng(0)
    for _ in range(3):
        core.step(int(rng.choice(core.legal_actions())))
    snap = core.get_state()
    obs, mask = core.observation(), core.action_mask()
    trail = []
    while not core.done:
        a = int(rng.choice(core.legal_actions()))
        trail.append((a, core.step(a)))
    end = core.get_state()
    core.set_state(snap)
    assert (core.observation() == obs).all() and (core.action_mask() == mask).all()
    replay = [(a, core.step(a)) for a, _ in trail]
    assert replay == trail and core.get_state() == end


def test_observation_planes():
    core = core_for((2, 3), (4, 1), height=5, width=6, num_items=3)
    obs = core.observation()
    assert obs.shape == (4, 5, 6) and obs.dtype == np.float32
    assert obs[1].sum() == 8 and obs[1, :2, :4].all()
    assert obs[3].sum() == 0  # padding slot
    core.step(0)
    obs = core.observation()
    assert obs[1].sum() == 0 and obs[0, :2, :4].all() and obs[0].sum() == 8
    assert not core.action_mask()[2 * 6 :].any()  # padding item never legal


# ---------------------------------------------------------------- instance files and errors
def test_instances_json_round_trip_and_file_generator(tmp_path):
    rng = np.random.default_rng(3)
    insts = [guillotine_instance(rng, 10, 15, 2, 15) for _ in range(4)]
    insts.append(BinPackInstance(heights=(3, 7), durations=(2, 2), source="fixed_demand"))
    path = tmp_path / "inst.json"
    save_instances(path, insts, 15, 15)
    assert load_instances(path) == insts
    core = BinPackCore(BinPackConfig(generator="file", instance_file=str(path)))
    core.reset(seed=0)
    assert core.instance in insts


def test_relative_instance_file_is_fixed_when_the_config_is_made(tmp_path, monkeypatch):
    rng = np.random.default_rng(4)
    insts = [guillotine_instance(rng, 10, 15, 2, 15) for _ in range(2)]
    (tmp_path / "data").mkdir()
    save_instances(tmp_path / "data" / "inst.json", insts, 15, 15)
    monkeypatch.chdir(tmp_path)
    config = from_mapping(BinPackConfig, {"generator": "file", "instance_file": "data/inst.json"})
    assert config.instance_file == str(tmp_path / "data" / "inst.json")
    monkeypatch.chdir(tmp_path / "data")  # as a Tune trial does: its own working directory
    core = BinPackCore(config)
    core.reset(seed=0)
    assert core.instance in insts
    # the config a trial receives (absolute by then) is the same config
    assert from_mapping(BinPackConfig, {"generator": "file", "instance_file": config.instance_file}) == config


def test_item_that_can_never_fit_is_an_error_naming_it(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"instances": [{"heights": [3, 16], "durations": [2, 2]}]}))
    with pytest.raises(ValueError, match=r"instances\[0\]\.heights\[1\]: 16"):
        load_instances(path, 15, 15)
    with pytest.raises(ValueError, match=r"durations\[0\]: 20"):
        BinPackInstance(heights=(2,), durations=(20,)).check_fits(15, 15)
    with pytest.raises(ValueError, match="instance_file"):
        BinPackCore(BinPackConfig(generator="file", instance_file=str(path)))
    core = BinPackCore()
    with pytest.raises(ValueError, match=r"heights\[0\]"):
        core.load(BinPackInstance(heights=(16,), durations=(1,)))


@pytest.mark.parametrize(
    "data, key",
    [
        ({"bin_height": 0}, "bin_height"),
        ({"num_items": 0}, "num_items"),
        ({"optimum_high": 16}, "optimum_high"),
        ({"optimum_low": 9, "optimum_high": 3}, "optimum_high"),
        ({"generator": "fixed_demand", "heights": [3, 16]}, "heights[1]"),
        ({"generator": "fixed_demand", "heights": [3], "duration_high": 16}, "duration_high"),
        ({"generator": "fixed_demand", "heights": [15] * 10, "max_fill": 0.5}, "max_fill"),
        ({"generator": "file"}, "instance_file"),
        ({"generator": "nonsense"}, "generator"),
        ({"bin_hieght": 15}, "bin_hieght"),
        ({"mcts": {"num_simulations": 0}}, "num_simulations"),
    ],
)
def test_invalid_configs_name_the_field(data, key):
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        from_mapping(BinPackConfig, data, prefix="env.config")


def test_illegal_step_names_the_action():
    core = core_for((2, 3), (14, 2), num_items=3)
    with pytest.raises(ValueError, match="action: 45"):
        core.step(45)
    with pytest.raises(ValueError, match="past the horizon"):
        core.step(0 * 15 + 5)
    with pytest.raises(ValueError, match="not left-adjacent"):
        core.step(1 * 15 + 3)
    core.step(0)
    with pytest.raises(ValueError, match="already placed"):
        core.step(0)
    with pytest.raises(ValueError, match="has 2 items"):
        core.step(2 * 15)
