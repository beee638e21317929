"""The batched feature builders give exactly the per-worker builders' numbers, at every decision point.

``WarehouseHierarchy`` builds the per-target and per-sector features of all
deciding workers at once (``action_features_many`` / ``sector_features_many``)
and shares them between the manager and worker phases of a decision point.
Here every observation of random episodes is recomputed from the view's state
with the per-worker methods (``action_features``, ``sector_features``, the
sector mask as the set of sectors holding a legal target) and compared for
equality, not closeness.
"""

from __future__ import annotations

import numpy as np
import pytest

from envs.warehouse.core import SMALL, WarehouseConfig
from envs.warehouse.hierarchy import HierarchyConfig, WarehouseHierarchy


def _reference_check(view: WarehouseHierarchy, obs: dict) -> int:
    f = view.features
    c = f.common()
    masks = view.legal_masks()
    checked = 0
    for agent, o in obs.items():
        if agent.startswith("mgr_"):
            i = view.managers.index(agent)
            if view.config.mask_manager:
                expected = np.zeros(view.S, dtype=np.int8)
                expected[np.unique(f.sector[: masks[i].size][masks[i]])] = 1
                np.testing.assert_array_equal(o["action_mask"], expected)
            ref = f.sector_features(c, i, masks[i])
            assert o["sector_features"].dtype == ref.dtype
            np.testing.assert_array_equal(o["sector_features"], ref)
        else:
            i = view.workers.index(agent)
            ref = f.action_features(c, i)
            assert o["action_features"].dtype == ref.dtype and o["action_features"].shape == ref.shape
            np.testing.assert_array_equal(o["action_features"], ref)
        checked += 1
    return checked


@pytest.mark.parametrize(
    "hierarchy",
    [
        HierarchyConfig(hierarchy="hsnac", action_features=True),
        HierarchyConfig(hierarchy="hsnac", action_features=True, mask_manager=False),
        HierarchyConfig(hierarchy="snac", action_features=True),
    ],
    ids=["hsnac", "hsnac-unmasked-manager", "snac"],
)
def test_every_observation_matches_the_per_worker_builders(hierarchy):
    warehouse = WarehouseConfig(**{**SMALL, "num_orders": 6})
    view = WarehouseHierarchy(warehouse, hierarchy)
    rng = np.random.default_rng(3)
    checked = episodes = 0
    obs, _ = view.reset(seed=11)
    checked += _reference_check(view, obs)
    for _ in range(600):
        actions = {a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in obs.items()}
        obs, _, term, trunc, _ = view.step(actions)
        checked += _reference_check(view, obs)
        if term["__all__"] or trunc["__all__"]:
            episodes += 1
            obs, _ = view.reset()
            checked += _reference_check(view, obs)
    # the episodes cross every kind of point: pickers and AGVs deciding, waiting and walking
    assert checked > 1000
    kinds = {a.split("_")[0] for a in view.possible_agents}
    assert kinds >= {"agv", "picker"}


def test_requests_and_shared_picker_targets_are_covered():
    """The picker features that depend on other workers (requests, pickers there) are non-trivial in these episodes."""
    view = WarehouseHierarchy(WarehouseConfig(**SMALL), HierarchyConfig(hierarchy="snac", action_features=True))
    rng = np.random.default_rng(0)
    obs, _ = view.reset(seed=2)
    seen_request = seen_others = False
    for _ in range(400):
        for agent, o in obs.items():
            if agent.startswith("picker"):
                seen_request |= bool(o["action_features"][:, 7].any())
                seen_others |= bool(o["action_features"][:, 6].any())
        _reference_check(view, obs)
        obs, _, term, trunc, _ = view.step(
            {a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in obs.items()}
        )
        if term["__all__"] or trunc["__all__"]:
            obs, _ = view.reset()
    assert seen_request and seen_others


def _requests_by_agv(view: WarehouseHierarchy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The AGV requests of the picker features, written AGV by AGV: per item location, AGVs waiting there with
    that line open, AGVs heading there with it open, and the soonest one's remaining distance (0 if one waits)."""
    core, f = view.core, view.features
    A = core.n_items
    waiting, heading = np.zeros(A, np.float32), np.zeros(A, np.float32)
    eta = np.full(A, np.inf, np.float32)
    tgt = core.target_locations()
    for v in range(core.V):
        loc = int(tgt[v])
        if loc >= A or not (core.need[v] & (core.order_items[v] == loc)).any():
            continue
        if core.target[v] < 0:
            waiting[loc] += 1.0
            eta[loc] = 0.0
        else:
            heading[loc] += 1.0
            eta[loc] = min(eta[loc], core.remaining[v] / f.dist_scale)
    return waiting, heading, eta


def test_agv_requests_match_an_agv_by_agv_count():
    """``_requests`` (one array pass over AGVs and locations, shared with the vector view) against a loop."""
    view = WarehouseHierarchy(WarehouseConfig(**SMALL), HierarchyConfig(hierarchy="snac", action_features=True))
    rng = np.random.default_rng(5)
    obs, _ = view.reset(seed=4)
    seen = {"waiting": False, "heading": False}
    for _ in range(400):
        got = view.features._requests(view.core.target_locations(), view.core.n_items)
        ref = _requests_by_agv(view)
        for g, r in zip(got, ref):
            assert g.dtype == r.dtype
            np.testing.assert_array_equal(g, r)
        seen["waiting"] |= bool(ref[0].any())
        seen["heading"] |= bool(ref[1].any())
        obs, _, term, trunc, _ = view.step(
            {a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in obs.items()}
        )
        if term["__all__"] or trunc["__all__"]:
            obs, _ = view.reset()
    assert all(seen.values()), seen
