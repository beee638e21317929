"""Tests of the optional Follow-Me variants (envs.warehouse.heuristics.FollowMe options)."""

from __future__ import annotations

import numpy as np
import pytest

import envs.warehouse as wh
from envs.warehouse.core import WarehouseConfig, WarehouseCore
from envs.warehouse.heuristics import FollowMe, _nearest_station, tsp_route


def small(**overrides) -> WarehouseConfig:
    return WarehouseConfig(**{**wh.SMALL, **overrides})


class ReferenceFollowMe:
    """Follow-Me as it was before the options were added (a frozen copy of its decision rule)."""

    def reset(self, core: WarehouseCore) -> None:
        V, P = core.V, core.P
        self.picker_of = np.arange(V) % P
        self.group = [np.flatnonzero(self.picker_of == p) for p in range(P)]
        self.route = [[] for _ in range(P)]
        self.known = [set() for _ in range(P)]

    def __call__(self, core: WarehouseCore) -> np.ndarray:
        targets = np.full(core.W, -1, dtype=np.int64)
        V = core.V
        rest = core.target < 0
        node = core.node
        for p in range(core.P):
            w = V + p
            if not rest[w]:
                continue
            needed = {}
            for v in self.group[p]:
                for loc in core.order_items[v][core.need[v]]:
                    needed.setdefault(int(loc), []).append(int(v))
            here = int(node[w])
            if here in needed:
                targets[w] = here
                continue
            keys = set(needed)
            if keys - self.known[p]:
                self.route[p] = tsp_route(core.dist, here, keys)
            else:
                self.route[p] = [s for s in self.route[p] if s in keys]
            self.known[p] = keys
            targets[w] = self.route[p][0] if self.route[p] else here
        complete = core.order_complete()
        for v in np.flatnonzero(rest[:V]):
            here = int(node[v])
            if complete[v]:
                targets[v] = _nearest_station(core, here)
            elif core.order_id[v] < 0:
                targets[v] = here
            else:
                w = V + int(self.picker_of[v])
                targets[v] = int(targets[w] if rest[w] else core.target[w])
        return targets


def play(config: WarehouseConfig, policy, seed: int) -> tuple[list[list[int]], dict[str, float]]:
    core = WarehouseCore(config)
    core.reset(seed)
    policy.reset(core)
    actions = []
    while not core.done:
        a = policy(core)
        actions.append(a.tolist())
        core.step(a)
    return actions, core.metrics()


@pytest.mark.parametrize("overrides", [{}, {"num_agvs": 6, "num_pickers": 3, "pick_seconds": 0.0}])
@pytest.mark.parametrize("seed", [0, 5])
def test_default_follow_me_is_unchanged(overrides, seed):
    config = small(**overrides)
    ref_actions, ref_metrics = play(config, ReferenceFollowMe(), seed)
    actions, metrics = play(config, FollowMe(), seed)
    assert actions == ref_actions
    assert metrics == ref_metrics
    explicit = FollowMe(follow="target", wait="none", serve="all", assign="fixed", replan="merge")
    assert play(config, explicit, seed)[0] == ref_actions
    assert play(config, wh.make_policy("fm"), seed)[0] == ref_actions


VARIANTS = [
    {"follow": "position"},
    {"wait": "convoy"},
    {"wait": "wave"},
    {"serve": "one"},
    {"assign": "least_loaded"},
    {"assign": "nearest"},
    {"replan": "append"},
    {"follow": "position", "replan": "append"},
    {"follow": "position", "serve": "one", "wait": "wave", "assign": "least_loaded"},
]


@pytest.mark.parametrize("options", VARIANTS, ids=lambda o: ",".join(f"{k}={v}" for k, v in o.items()))
@pytest.mark.parametrize("pick_seconds", [0.0, 15.0])
def test_every_variant_delivers_every_order(options, pick_seconds):
    config = small(num_agvs=5, num_pickers=2, num_orders=12, pick_seconds=pick_seconds)
    policy = wh.make_policy("fm", **options)
    assert policy.options == {**FollowMe().options, **options}
    core = WarehouseCore(config)
    for seed in (1, 2):
        wh.run_episode(core, policy, seed)
        assert core.terminated and not core.truncated
        assert core.delivered == config.num_orders
        assert core.lines[: core.V].sum() == core.lines[core.V :].sum() == core.order_lines.sum()


def test_variants_change_the_behaviour():
    config = small()
    ref = play(config, FollowMe(), 3)[0]
    for options in VARIANTS[:4]:
        assert play(config, FollowMe(**options), 3)[0] != ref, options


@pytest.mark.parametrize("option", ["follow", "wait", "serve", "assign", "replan"])
def test_invalid_option_values_raise_naming_the_option(option):
    with pytest.raises(ValueError, match=rf"^{option}: 'bogus' is not "):
        FollowMe(**{option: "bogus"})
    with pytest.raises(ValueError, match=rf"^{option}: "):
        wh.make_policy("follow_me", **{option: None})
    with pytest.raises(TypeError):
        wh.make_policy("fm", colour="red")
