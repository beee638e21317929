"""Run warehouse episodes with a heuristic and collect the Table 4.1 metrics."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from envs.warehouse.core import WarehouseConfig, WarehouseCore
from envs.warehouse.heuristics import make_policy

#: Per-episode metrics reported by ``baseline`` (SPEC names first).
METRICS = (
    "agv_pick_rate",  # order-lines received per AGV per hour of the episode
    "picker_pick_rate",  # order-lines picked per picker per hour of the episode
    "agv_distance_m",  # mean full-scale metres driven per AGV
    "picker_distance_m",  # mean full-scale metres walked per picker
    "agv_idle_s",  # mean seconds per AGV at rest without picking or delivering
    "picker_idle_s",  # mean seconds per picker at rest without picking
    "episode_time_s",  # warehouse seconds until the last delivery (or the time limit)
    "orders_delivered",
    "order_lines_picked",
    "completed",  # 1 if every order was delivered before the time limit
)


def run_episode(core: WarehouseCore, policy, seed: int | None, max_steps: int | None = None) -> WarehouseCore:
    """Play one episode of ``policy`` from ``core.reset(seed)``; returns the core at the end."""
    core.reset(seed)
    policy.reset(core)
    steps = 0
    while not core.done and (max_steps is None or steps < max_steps):
        core.step(policy(core))
        steps += 1
    return core


def run_baseline(
    config: WarehouseConfig,
    policy: str,
    seeds: Sequence[int],
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, float]]:
    """One metrics dict per reset seed, for the heuristic named ``policy`` (``fm`` or ``pdm``)."""
    pol = make_policy(policy)
    core = WarehouseCore(config)
    results = []
    for i, seed in enumerate(seeds):
        run_episode(core, pol, seed)
        results.append(core.metrics())
        if progress is not None:
            progress(i + 1, len(seeds))
    return results


def completion_vectors(config: WarehouseConfig, policy: str, seeds: Sequence[int], by: str = "sector") -> np.ndarray:
    """``[P, K]`` each picker's order-line completion counts over ``seeds``, per sector or per location.

    Thesis Fig. 4.7 averages and normalises each picker's completion locations
    into a vector; ``by="sector"`` bins them into the layout's sectors (an aisle
    each at the thesis preset), ``by="location"`` keeps every item location.
    """
    pol = make_policy(policy)
    core = WarehouseCore(config)
    total = np.zeros((core.P, core.n_items), dtype=np.int64)
    for seed in seeds:
        run_episode(core, pol, seed)
        total += core.completion_counts()
    if by == "location":
        return total
    if by != "sector":
        raise ValueError(f"by: {by!r} is not 'sector' or 'location'")
    return sector_vectors(core, total)


def sector_vectors(core: WarehouseCore, counts: np.ndarray) -> np.ndarray:
    """``[P, S]``: per-location completion counts ``[P, items]`` (``core.completion_counts()``) binned by sector."""
    sectors = core.layout.sector[: core.n_items]
    out = np.zeros((core.P, int(sectors.max()) + 1), dtype=np.int64)
    np.add.at(out, (slice(None), sectors), counts)
    return out


def cosine_similarity(vectors: np.ndarray) -> np.ndarray:
    """Pairwise cosine similarity of the rows of ``vectors`` (a zero row has similarity 0)."""
    v = np.asarray(vectors, dtype=np.float64)
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    unit = np.divide(v, norm, out=np.zeros_like(v), where=norm > 0)
    return unit @ unit.T


def plot_baseline(config: WarehouseConfig, policy: str, seed: int, path: str) -> None:
    """PNG of one episode of ``policy``: a mid-episode snapshot and the picker similarity heatmap."""
    from envs.warehouse.render import draw_episode_figure

    pol = make_policy(policy)
    core = WarehouseCore(config)
    length = run_episode(core, pol, seed).t
    # Replay (deterministic for the seed) to a third of the episode, when every worker is busy.
    core.reset(seed)
    pol.reset(core)
    for _ in range(max(1, length // 3)):
        core.step(pol(core))
    snapshot = draw_state_arrays(core)
    while not core.done:
        core.step(pol(core))
    counts = core.completion_counts()
    sectors = core.layout.sector[: core.n_items]
    vec = np.zeros((core.P, int(sectors.max()) + 1))
    np.add.at(vec, (slice(None), sectors), counts)
    draw_episode_figure(core, snapshot, cosine_similarity(vec), policy, core.metrics(), path)


def draw_state_arrays(core: WarehouseCore) -> dict[str, np.ndarray]:
    """The worker positions and targets needed to draw a snapshot later."""
    from envs.warehouse.render import worker_positions

    return {
        "xy": worker_positions(core),
        "target": core.target_locations().copy(),
        "moving": (core.target >= 0).copy(),
        "time_s": np.array(core.time_s),
    }
