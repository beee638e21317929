"""The random-target floor (``make_policy("random")``): legal, repeatable, and leaves the episodes' orders alone."""

from dataclasses import replace

import numpy as np
import pytest

import envs.warehouse as wh
from envs.warehouse.evaluation import run_baseline, run_episode

SMALL = wh.WarehouseConfig(**wh.SMALL)  # tune_configs/warehouse/small.yaml


def test_every_target_is_legal_and_the_episode_finishes():
    core = wh.WarehouseCore(replace(SMALL, enforce_masks=True))  # a masked-out target raises
    run_episode(core, wh.make_policy("random"), seed=3)
    assert core.done and core.metrics()["completed"] == 1.0


def test_it_draws_from_every_legal_target_and_only_when_a_worker_decides():
    core = wh.WarehouseCore(SMALL)
    policy = wh.make_policy("random", seed=1)
    core.reset(5)
    policy.reset(core)
    chosen, legal = set(), set()
    while not core.done:
        agv, picker = core.action_masks()
        deciding = core.needs_decision()
        targets = policy(core)
        assert np.all(targets[~deciding] == -1)
        for w in np.flatnonzero(deciding):
            legal |= {(w, int(t)) for t in np.flatnonzero((list(agv) + list(picker))[w])}
            chosen.add((w, int(targets[w])))
        core.step(targets)
    assert chosen <= legal
    assert len(chosen) > len(legal) / 3  # not one fixed choice per worker: a spread over what was legal


def test_the_same_seed_repeats_and_another_seed_differs_on_the_same_orders():
    seeds = [0, 1, 2]
    a = run_baseline(SMALL, "random", seeds)
    assert a == run_baseline(SMALL, "random", seeds)
    other = wh.RandomTargets(seed=7)
    core = wh.WarehouseCore(SMALL)
    b = []
    for s in seeds:
        run_episode(core, other, s)
        b.append(core.metrics())
    assert a != b
    # the policy has its own generator: the orders of an episode are those any other policy meets
    core_pdm, core_random = wh.WarehouseCore(SMALL), wh.WarehouseCore(SMALL)
    run_episode(core_pdm, wh.make_policy("pdm"), 4)
    run_episode(core_random, wh.make_policy("random"), 4)
    assert np.array_equal(core_pdm.order_table, core_random.order_table)


def test_the_floor_is_below_both_heuristics():
    seeds = list(range(6))
    rate = {name: np.mean([m["picker_pick_rate"] for m in run_baseline(SMALL, name, seeds)]) for name in wh.HEURISTICS}
    assert rate["random"] < 0.8 * min(rate["fm"], rate["pdm"]), rate


@pytest.mark.parametrize("seed", ["x", 1.5])
def test_a_bad_seed_is_refused(seed):
    with pytest.raises((TypeError, ValueError)):
        wh.make_policy("random", seed=seed)
