"""Warehouse order picking with AGVs and human pickers (thesis 4.3-4.4), a numpy core.

Pickers and AGVs collaborate in a picker-to-pick warehouse: an AGV carries an
order and must be met at each of its items' locations by a picker, who loads
the item; a complete order is delivered to a packing station. One
:meth:`WarehouseCore.step` moves every worker with a handful of array
operations over workers, using precomputed shortest-path tables.

=====================  ======================================================
Agents                 ``num_agvs`` AGVs (``agv_0`` ...) then ``num_pickers``
                       pickers (``picker_0`` ...); thesis: 16 and 8
Action                 macro-action = a target location id. AGV: any location
                       in ``L`` (``Discrete(|L|)``); picker: any item location
                       in ``L_i`` (``Discrete(|L_i|)``; item ids come first, so
                       an id names the same place for both). Choosing the
                       current location waits one step. Only workers at rest
                       decide (:meth:`WarehouseCore.needs_decision`); the
                       entries of the others are ignored (pass ``-1``)
Observation            every worker's (current, target) location ids; the
                       open order-lines (item location ids, ``-1`` padded) of
                       every AGV (pickers, eq. 4.1) or of the AGV itself (AGVs,
                       eq. 4.2); action masks, see :meth:`action_masks`
Reward (per worker)    picker: +0.1 on a step it completes a pick, else
                       -0.05 (eq. 4.3); AGV: +0.1 for receiving a picked item,
                       +0.1 for delivering an order, else -0.05 (eq. 4.4)
Start state            AGVs at the packing stations (round robin), each with
                       the next order of the FIFO queue; pickers at the front
                       bay of aisles spread evenly over the width; orders drawn
                       from the episode's generator
Episode end            terminated when every order is delivered; truncated at
                       ``time_limit_s`` of warehouse time
Arguments              :class:`WarehouseConfig`
Version history        v0: first release
=====================  ======================================================

Dynamics (thesis 4.4.1): the warehouse is modelled at 1:3 scale, workers move
at ``speed_mps`` (1.66 m/s) and one step is ``step_seconds`` (5 s) of warehouse
time. A worker commits to its target until it arrives (no re-planning on the
way) and follows the stored shortest path; there are no collisions. After the
moves of a step, every AGV at rest at an item location of its open order is
loaded by a picker at rest at the same location (if several pickers stand
there, the lowest-numbered one picks; one picker may load several AGVs); both
then stay busy for ``pick_seconds`` (whole steps; 0 = instantaneous, as the
thesis states). An AGV at rest at a packing station with a complete order
delivers it (busy for ``delivery_seconds``) and takes the next order from the
FIFO queue (AGVs in index order).

Orders: ``num_orders`` per episode, each with ``1 + Poisson(mean_order_lines - 1)``
order-lines (capped at ``max_order_lines``), items distinct within an order and
uniform over the item locations (each item location stores one item, qty = 1).

Accounting per worker: distance moved, idle time (time at rest in a step in
which the worker neither picked, received an item nor delivered) and the
order-lines it handled; each picker's pick locations and times are kept for
the completion-location similarity of thesis Fig. 4.7. Reported distances are
full-scale metres, ``report_distance_scale`` (3) times the simulated ones: the
thesis's Table 4.1 distances exceed what 1.66 m/s allows in its episodes
otherwise (see docs/results/warehouse.md).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from envs.common.config import require
from envs.warehouse.layout import (
    ITEM,
    CoordinateIndex,
    Layout,
    LayoutSpec,
    PathTables,
    build_layout,
    shortest_path_tables,
)

#: Largest count accepted for ``aisles``, ``bays_per_side``, ``packing_stations``, ``idle_spots``,
#: ``num_agvs`` and ``num_pickers`` (the layout's memory is bounded separately, below).
MAX_COUNT = 10_000
#: Largest ``num_orders`` per episode.
MAX_ORDERS = 1_000_000
#: Largest episode in steps (``time_limit_s / step_seconds``).
MAX_EPISODE_STEPS = 1_000_000
#: Largest memory the all-pairs shortest-path tables may take while they are built
#: (:meth:`WarehouseConfig.estimated_bytes`: about 48 bytes per pair of graph nodes).
MAX_CONFIG_BYTES = 2 * 1024**3


@dataclass(frozen=True)
class WarehouseConfig:
    """Configuration of the warehouse simulator (thesis 4.6 preset by default).

    Every field can be set from YAML under ``env.config``. Lengths are in
    simulated metres (the model is at 1:3 scale).

    Size bounds: ``aisles``, ``bays_per_side``, ``packing_stations``, ``idle_spots``,
    ``num_agvs`` and ``num_pickers`` are at most :data:`MAX_COUNT` (10,000), ``num_orders``
    at most :data:`MAX_ORDERS`, an episode at most :data:`MAX_EPISODE_STEPS` steps, and the
    layout's shortest-path tables at most :data:`MAX_CONFIG_BYTES` (2 GiB, about 6,700 graph
    nodes; :meth:`estimated_bytes`) -- the thesis layout has 1,372 nodes.
    """

    aisles: int = 22
    """Number of parallel aisles; each has item locations on both faces."""
    bays_per_side: int = 29
    """Item locations along one face of an aisle (22 x 2 x 29 = 1276, thesis 4.6)."""
    cross_aisles: int = 4
    """Cross-aisles including the front and back ones (>= 2); the middle ones split the bays in blocks."""
    bay_width_m: float = 0.4
    """Distance between neighbouring item locations on one face (simulated m)."""
    aisle_width_m: float = 1.0
    """Distance across an aisle between its two faces (simulated m)."""
    rack_depth_m: float = 0.5
    """Depth of one rack; two back-to-back racks separate neighbouring aisles."""
    cross_aisle_width_m: float = 1.0
    """Width of a cross-aisle (simulated m)."""
    packing_stations: int = 4
    """Packing/delivery stations in front of the front cross-aisle."""
    idle_spots: int = 4
    """Idle locations behind the back cross-aisle (part of L, not used by the heuristics)."""
    num_sectors: int = 22
    """Equal-sized sectors of item locations (HSNAC's manager actions, thesis 4.6: 22)."""
    num_agvs: int = 16
    """Number of AGVs |V|."""
    num_pickers: int = 8
    """Number of pickers |P|."""
    speed_mps: float = 1.66
    """Walking/driving speed of every worker (simulated m/s)."""
    step_seconds: float = 5.0
    """Warehouse time per step (thesis: 5 s, 0.2 FPS)."""
    num_orders: int = 80
    """Orders per episode."""
    mean_order_lines: float = 5.0
    """Mean order-lines per order (1 + Poisson(mean - 1), capped)."""
    max_order_lines: int = 12
    """Largest order (fixes the observation size)."""
    time_limit_s: float = 7200.0
    """Episode truncation in warehouse seconds."""
    pick_seconds: float = 15.0
    """Time a picker and an AGV stay put, busy, after a pick (rounded up to whole steps).
    The thesis calls loading instantaneous, but with instantaneous picks both
    heuristics run about twice as fast as Table 4.1 on this layout; 15 s (3 steps)
    lands them on its pick rates (docs/results/warehouse.md). 0: instantaneous."""
    delivery_seconds: float = 5.0
    """Time an AGV stays at the station, busy, after a delivery (rounded up to whole steps)."""
    pick_reward: float = 0.1
    """Picker reward for a step with a completed pick, AGV reward for receiving an item (eq. 4.3-4.4)."""
    order_reward: float = 0.1
    """AGV reward for delivering an order (eq. 4.4)."""
    step_penalty: float = -0.05
    """Reward of a step without a pick, item or delivery (eq. 4.3-4.4)."""
    report_distance_scale: float = 3.0
    """Factor from simulated to reported metres (3 for the 1:3 scale)."""
    enforce_masks: bool = False
    """Reject (ValueError) targets outside the action mask. Masks are a learning
    aid in the thesis, so by default any in-range target is legal."""

    def __post_init__(self) -> None:
        # size bounds first, so that nothing below computes with astronomically large counts
        for name in ("aisles", "bays_per_side", "packing_stations", "idle_spots", "num_agvs", "num_pickers"):
            value = getattr(self, name)
            require(value <= MAX_COUNT, name, value, f"must be <= {MAX_COUNT}")
        require(self.num_orders <= MAX_ORDERS, "num_orders", self.num_orders, f"must be <= {MAX_ORDERS}")
        require(self.aisles >= 1, "aisles", self.aisles, "must be >= 1")
        require(self.bays_per_side >= 1, "bays_per_side", self.bays_per_side, "must be >= 1")
        require(
            2 <= self.cross_aisles <= self.bays_per_side + 1,
            "cross_aisles",
            self.cross_aisles,
            f"must be in [2, bays_per_side + 1 = {self.bays_per_side + 1}]",
        )
        for name in (
            "bay_width_m",
            "aisle_width_m",
            "rack_depth_m",
            "cross_aisle_width_m",
            "speed_mps",
            "step_seconds",
            "time_limit_s",
            "report_distance_scale",
        ):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, value, "must be a finite number > 0")
        for name in ("pick_seconds", "delivery_seconds"):
            value = getattr(self, name)
            require(math.isfinite(value) and value >= 0, name, value, "must be a finite number >= 0")
        require(self.packing_stations >= 1, "packing_stations", self.packing_stations, "must be >= 1")
        require(self.idle_spots >= 0, "idle_spots", self.idle_spots, "must be >= 0")
        n_items = 2 * self.aisles * self.bays_per_side
        require(
            1 <= self.num_sectors <= n_items,
            "num_sectors",
            self.num_sectors,
            f"must be in [1, number of item locations = {n_items}]",
        )
        require(self.num_agvs >= 1, "num_agvs", self.num_agvs, "must be >= 1")
        require(self.num_pickers >= 1, "num_pickers", self.num_pickers, "must be >= 1")
        require(self.num_orders >= 1, "num_orders", self.num_orders, "must be >= 1")
        require(self.max_order_lines >= 1, "max_order_lines", self.max_order_lines, "must be >= 1")
        require(
            self.max_order_lines <= n_items,
            "max_order_lines",
            self.max_order_lines,
            f"must be <= number of item locations ({n_items})",
        )
        require(
            1.0 <= self.mean_order_lines <= self.max_order_lines,
            "mean_order_lines",
            self.mean_order_lines,
            f"must be in [1, max_order_lines = {self.max_order_lines}]",
        )
        require(
            round(self.speed_mps * self.step_seconds * 100) >= 1,
            "speed_mps",
            self.speed_mps,
            "times step_seconds must cover at least 1 cm per step",
        )
        require(
            self.time_limit_s / self.step_seconds <= MAX_EPISODE_STEPS,
            "time_limit_s",
            self.time_limit_s,
            f"is more than {MAX_EPISODE_STEPS} steps of step_seconds={self.step_seconds}",
        )
        need = self.estimated_bytes()
        require(
            need <= MAX_CONFIG_BYTES,
            "aisles",
            self.aisles,
            f"with bays_per_side={self.bays_per_side} makes a layout of about {self.estimated_nodes()} nodes "
            f"whose shortest-path tables need about {need / 1024**3:.1f} GiB to build (limit "
            f"{MAX_CONFIG_BYTES / 1024**3:g} GiB); use a smaller layout",
        )

    def estimated_nodes(self) -> int:
        """Nodes of the layout graph: item locations, aisle/cross-aisle junctions, stations, idle spots."""
        return (
            2 * self.aisles * self.bays_per_side
            + self.aisles * self.cross_aisles
            + self.packing_stations
            + self.idle_spots
        )

    def estimated_bytes(self) -> int:
        """Peak memory of building the all-pairs shortest-path tables (a few int64 ``[n, n]`` arrays)."""
        return 48 * self.estimated_nodes() ** 2

    @property
    def layout_spec(self) -> LayoutSpec:
        return LayoutSpec(
            aisles=self.aisles,
            bays_per_side=self.bays_per_side,
            cross_aisles=self.cross_aisles,
            bay_width_m=self.bay_width_m,
            aisle_width_m=self.aisle_width_m,
            rack_depth_m=self.rack_depth_m,
            cross_aisle_width_m=self.cross_aisle_width_m,
            packing_stations=self.packing_stations,
            idle_spots=self.idle_spots,
            num_sectors=self.num_sectors,
        )

    @property
    def step_cm(self) -> int:
        """Distance covered in one step, in cm."""
        return int(round(self.speed_mps * self.step_seconds * 100))

    @property
    def pick_steps(self) -> int:
        return int(math.ceil(self.pick_seconds / self.step_seconds - 1e-9))

    @property
    def delivery_steps(self) -> int:
        return int(math.ceil(self.delivery_seconds / self.step_seconds - 1e-9))

    @property
    def max_steps(self) -> int:
        return int(math.ceil(self.time_limit_s / self.step_seconds))


#: A small layout for tests and quick runs (4 aisles x 2 faces x 8 bays = 64 item locations), with
#: long enough bays that most moves take a few steps.
SMALL = dict(
    aisles=4,
    bays_per_side=8,
    cross_aisles=2,
    bay_width_m=1.0,
    rack_depth_m=1.0,
    num_sectors=4,
    packing_stations=2,
    idle_spots=2,
    num_agvs=4,
    num_pickers=2,
    num_orders=10,
    mean_order_lines=3.0,
    max_order_lines=6,
    time_limit_s=3600.0,
)
PRESETS = {"thesis": {}, "small": SMALL}


@functools.lru_cache(maxsize=8)
def layout_and_tables(spec: LayoutSpec, step_cm: int) -> tuple[Layout, PathTables]:
    """Build (once per process and geometry) a layout and its shortest-path tables."""
    layout = build_layout(spec)
    return layout, shortest_path_tables(layout, step_cm)


def order_complete_of(order_id: np.ndarray, need: np.ndarray) -> np.ndarray:
    """:meth:`WarehouseCore.order_complete` from ``order_id [..., V]`` and ``need [..., V, M]`` (any leading axes)."""
    return (order_id >= 0) & ~need.any(axis=-1)


def target_locations_of(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """:meth:`WarehouseCore.target_locations` from ``target`` (``-1`` at rest) and the current locations."""
    return np.where(target >= 0, target, current)


def open_lines_of(need: np.ndarray, order_items: np.ndarray) -> np.ndarray:
    """:meth:`WarehouseCore.open_lines` from ``need`` and ``order_items`` (any leading axes)."""
    return np.where(need, order_items, -1)


class WarehouseCore:
    """The simulator's mechanics, with no framework base class.

    Workers are indexed AGVs first (``0 .. V-1``) then pickers (``V .. V+P-1``).
    Use :meth:`reset`, then :meth:`step` with an ``[W]`` integer array of
    target location ids (``-1`` for workers that do not decide). State arrays
    are public and updated in place; treat them as read-only.
    """

    def __init__(self, config: WarehouseConfig | None = None):
        self.config = c = config or WarehouseConfig()
        self.layout, self.tables = layout_and_tables(c.layout_spec, c.step_cm)
        lay = self.layout
        self.V, self.P = c.num_agvs, c.num_pickers
        self.W = self.V + self.P
        self.M = c.max_order_lines
        self.n_items, self.n_locations = lay.n_items, lay.n_locations
        self.worker_names = tuple([f"agv_{i}" for i in range(self.V)] + [f"picker_{i}" for i in range(self.P)])
        self.is_agv = np.arange(self.W) < self.V
        # Target id bound per worker: AGVs any location, pickers item locations only.
        self.max_target = np.where(self.is_agv, self.n_locations, self.n_items)
        self.dist = self.tables.dist
        self.next_hop = self.tables.next_hop
        self.reach = self.tables.reach
        self.step_cm = self.tables.step_cm
        self.speed_cm_s = c.speed_mps * 100.0
        self.dt = c.step_seconds
        # The location a worker on a junction node reports: the nearest location by path length.
        loc = np.arange(lay.num_nodes)
        junctions = np.arange(self.n_locations, lay.num_nodes)
        if junctions.size:
            loc[junctions] = np.argmin(self.dist[junctions, : self.n_locations], axis=1)
        self.location_of_node = loc
        self.is_station = np.zeros(lay.num_nodes, dtype=bool)
        self.is_station[lay.stations] = True
        self.is_item = lay.kind == ITEM
        self.coords = CoordinateIndex(lay.xy)
        # Picker start locations: the front-left bay of aisles spread evenly.
        aisle = np.floor((np.arange(self.P) + 0.5) * c.aisles / self.P).astype(np.int64)
        self.picker_start = (aisle * 2) * c.bays_per_side
        self.agv_start = lay.stations[np.arange(self.V) % lay.stations.size]
        self.rng = np.random.default_rng()
        self.episode = 0
        self._started = False

    # ------------------------------------------------------------------ state
    def reset(self, seed: int | None = None) -> None:
        """Start a new episode; all randomness comes from ``np.random.default_rng(seed)``."""
        c = self.config
        self.rng = rng = np.random.default_rng(seed)
        n_lines = 1 + rng.poisson(c.mean_order_lines - 1.0, size=c.num_orders)
        n_lines = np.minimum(n_lines, self.M)
        items = np.full((c.num_orders, self.M), -1, dtype=np.int64)
        for o, k in enumerate(n_lines):
            items[o, :k] = rng.choice(self.n_items, size=int(k), replace=False)
        self.order_lines = n_lines
        self.order_table = items
        self.node = np.concatenate([self.agv_start, self.picker_start]).astype(np.int64)
        self.target = np.full(self.W, -1, dtype=np.int64)
        self.remaining = np.zeros(self.W, dtype=np.int64)
        self.hold = np.zeros(self.W, dtype=np.int64)
        self.order_id = np.full(self.V, -1, dtype=np.int64)
        self.order_items = np.full((self.V, self.M), -1, dtype=np.int64)
        self.need = np.zeros((self.V, self.M), dtype=bool)
        self.next_order = 0
        self.delivered = 0
        self.t = 0
        # Accounting.
        self.distance_cm = np.zeros(self.W, dtype=np.int64)
        self.idle_s = np.zeros(self.W, dtype=np.float64)
        self.lines = np.zeros(self.W, dtype=np.int64)
        self.orders_delivered = np.zeros(self.V, dtype=np.int64)
        self.pick_log: list[tuple[int, int, int, int]] = []  # (step, picker, agv, location)
        self.last_picked = np.zeros(self.W, dtype=bool)
        self.last_delivered = np.zeros(self.V, dtype=bool)
        self.last_rewards = np.zeros(self.W, dtype=np.float64)
        self._started = True
        self.episode += 1
        self._assign_orders(np.arange(self.V))

    def _assign_orders(self, agvs: np.ndarray) -> None:
        """Give the next queued orders (FIFO) to ``agvs`` in index order; no order once the queue is empty."""
        for v in agvs:
            if self.next_order < self.config.num_orders:
                o = self.next_order
                self.next_order += 1
                self.order_id[v] = o
                self.order_items[v] = self.order_table[o]
                self.need[v] = self.order_table[o] >= 0
            else:
                self.order_id[v] = -1
                self.order_items[v] = -1
                self.need[v] = False

    @property
    def time_s(self) -> float:
        """Warehouse time elapsed."""
        return self.t * self.dt

    @property
    def terminated(self) -> bool:
        return self.delivered >= self.config.num_orders

    @property
    def truncated(self) -> bool:
        return not self.terminated and self.t >= self.config.max_steps

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated

    def needs_decision(self) -> np.ndarray:
        """``[W]`` bool: workers at rest (arrived, waiting or just freed), who choose a target this step.

        A worker busy loading or delivering (``hold > 0``) does not decide."""
        return (self.target < 0) & (self.hold == 0)

    def order_complete(self) -> np.ndarray:
        """``[V]`` bool: AGVs holding an order with every line picked (to be delivered)."""
        return order_complete_of(self.order_id, self.need)

    # ------------------------------------------------------------ observation
    def current_locations(self) -> np.ndarray:
        """``[W]`` location id of each worker (at rest: where it is; moving: the last location node passed,
        or the location nearest to the junction it last passed)."""
        return self.location_of_node[self.node]

    def target_locations(self) -> np.ndarray:
        """``[W]`` target location id of each worker (its current location when at rest)."""
        return target_locations_of(self.target, self.location_of_node[self.node])

    def open_lines(self) -> np.ndarray:
        """``[V, M]`` item location ids of each AGV's order-lines not yet picked, ``-1`` elsewhere."""
        return open_lines_of(self.need, self.order_items)

    def action_masks(self) -> tuple[np.ndarray, np.ndarray]:
        """``(agv_mask [V, |L|], picker_mask [P, |L_i|])`` bool.

        At rest, an AGV may pick the open order-lines of its order, the packing
        stations once its order is complete, and its own location (wait);
        a picker may pick the item locations that are some AGV's current or
        target location, and its own location (wait). A moving worker's mask
        holds only its committed target (its action is ignored anyway).
        """
        V = self.V
        cur = self.current_locations()
        tgt = self.target_locations()
        one = np.zeros(self.W, dtype=np.int64)
        agv, picker = self.legal_at_rest(
            cur[None], tgt[None], self.open_lines()[None], self.order_complete()[None], one, np.arange(self.W)
        )
        busy = ~self.needs_decision()
        if busy.any():
            b = np.flatnonzero(busy[:V])
            agv[b] = False
            agv[b, tgt[b]] = True
            b = np.flatnonzero(busy[V:])
            picker[b] = False
            picker[b, tgt[V + b]] = True
        return agv, picker

    def legal_at_rest(
        self,
        cur: np.ndarray,
        tgt: np.ndarray,
        lines: np.ndarray,
        complete: np.ndarray,
        copies: np.ndarray,
        workers: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The masks rule of :meth:`action_masks` for workers at rest, over warehouses of this layout:
        ``cur``, ``tgt`` ``[n, W]`` (current / target locations), ``lines`` ``[n, V, M]`` (open lines),
        ``complete`` ``[n, V]`` stacked per warehouse; request ``r`` is worker ``workers[r]`` of warehouse
        ``copies[r]``. Returns ``(agv [AGV requests, |L|], picker [picker requests, |L_i|])`` bool, the
        rows in request order within each type."""
        V = self.V
        agv_r, picker_r = np.flatnonzero(workers < V), np.flatnonzero(workers >= V)
        ac, aw = copies[agv_r], workers[agv_r]
        na, npk = agv_r.size, picker_r.size
        agv = np.zeros((na, self.n_locations), dtype=bool)
        own_lines = lines[ac, aw]  # [na, M]
        rows = np.repeat(np.arange(na), own_lines.shape[1])
        flat = own_lines.ravel()
        keep = flat >= 0
        agv[rows[keep], flat[keep]] = True
        done = complete[ac, aw]
        if done.any():
            agv[np.ix_(np.flatnonzero(done), self.layout.stations)] = True
        agv[np.arange(na), cur[ac, aw]] = True
        pc, pw = copies[picker_r], workers[picker_r]
        picker = np.zeros((npk, self.n_items), dtype=bool)
        spots = np.concatenate([cur[:, :V], tgt[:, :V]], axis=1)[pc]  # [npk, 2V]: AGVs' current and target
        rows = np.repeat(np.arange(npk), spots.shape[1])
        flat = spots.ravel()
        keep = flat < self.n_items
        picker[rows[keep], flat[keep]] = True
        own = cur[pc, pw]
        keep = own < self.n_items
        picker[np.arange(npk)[keep], own[keep]] = True
        return agv, picker

    # ------------------------------------------------------------------- step
    def validate_targets(self, targets: np.ndarray) -> np.ndarray:
        """``targets`` as int64 ``[W]``; ValueError naming the first deciding worker with an invalid target."""
        a = np.asarray(targets)
        if a.shape != (self.W,):
            raise ValueError(f"targets: expected shape ({self.W},), got {a.shape}")
        if not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"targets: expected integer location ids, got dtype {a.dtype}")
        a = a.astype(np.int64, copy=False)
        deciding = self.needs_decision()
        bad = deciding & ((a < -1) | (a >= self.max_target))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            what = "a location id" if self.is_agv[i] else "an item location id"
            raise ValueError(
                f"{self.worker_names[i]}: target {int(a[i])} is not {what} "
                f"(valid: 0..{int(self.max_target[i]) - 1}, or -1 to wait)"
            )
        if self.config.enforce_masks:
            agv, picker = self.action_masks()
            for i in np.flatnonzero(deciding & (a >= 0)):
                ok = agv[i, a[i]] if i < self.V else picker[i - self.V, a[i]]
                if not ok:
                    raise ValueError(f"{self.worker_names[i]}: target {int(a[i])} is masked out (enforce_masks is on)")
        return a

    def _set_targets(self, workers: np.ndarray, targets: np.ndarray) -> None:
        """Commit ``workers`` to ``targets[workers]`` (location ids)."""
        self.target[workers] = targets[workers]
        self.remaining[workers] = self.dist[self.node[workers], targets[workers]]

    def _move(self) -> np.ndarray:
        """Advance every worker with a target by one step along its stored shortest path; ``[W]`` cm moved."""
        dist = self.dist
        moved = np.zeros(self.W, dtype=np.int64)
        moving = np.flatnonzero(self.target >= 0)
        if moving.size:
            rem = self.remaining[moving]
            arrive = rem <= self.step_cm
            moved[moving] = np.where(arrive, rem, self.step_cm)
            if arrive.any():
                m = moving[arrive]
                self.node[m] = self.target[m]
                self.target[m] = -1
                self.remaining[m] = 0
            if not arrive.all():
                m = moving[~arrive]
                tgt = self.target[m]
                left = rem[~arrive] - self.step_cm
                # Jump one step's worth from the last node passed, then pass the
                # one or two nodes the carried-over distance still covers.
                node = self.reach[self.node[m], tgt].astype(np.int64)
                while True:
                    nxt = self.next_hop[node, tgt].astype(np.int64)
                    passed = dist[nxt, tgt] >= left
                    if not passed.any():
                        break
                    node = np.where(passed, nxt, node)
                self.node[m] = node
                self.remaining[m] = left
        return moved

    def step(self, targets: np.ndarray) -> np.ndarray:
        """Advance one step; ``targets[i]`` is worker ``i``'s new target if it is at rest (``-1``: wait).

        Returns the ``[W]`` rewards of the step.
        """
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self.done:
            raise RuntimeError("the episode is over; call reset()")
        a = self.validate_targets(targets)
        free = self.hold == 0
        deciding = free & (self.target < 0) & (a >= 0)
        if deciding.any():
            self._set_targets(np.flatnonzero(deciding), a)
        moved = self._move()
        self.distance_cm += moved

        # Picks: an AGV at rest at one of its open items and a picker at rest there.
        V = self.V
        rest = (self.target < 0) & free
        picked = np.zeros(self.W, dtype=bool)
        cand = np.flatnonzero(rest[:V] & self.is_item[self.node[:V]] & self.need.any(axis=1))
        if cand.size:
            pickers = np.flatnonzero(rest[V:])[::-1]
            here = np.full(self.layout.num_nodes, -1, dtype=np.int64)
            here[self.node[V + pickers]] = pickers  # reversed: the lowest index wins
            p = here[self.node[cand]]
            match = self.need[cand] & (self.order_items[cand] == self.node[cand][:, None])
            ok = (p >= 0) & match.any(axis=1)
            if ok.any():
                v, p = cand[ok], p[ok]
                self.need[v, np.argmax(match[ok], axis=1)] = False
                picked[v] = True
                picked[V + p] = True
                self.lines[v] += 1
                np.add.at(self.lines, V + p, 1)
                self.pick_log.extend(zip([self.t] * v.size, p.tolist(), v.tolist(), self.node[v].tolist()))

        # Deliveries: an AGV at rest at a station with a complete order; then FIFO reassignment.
        delivered = rest[:V] & self.is_station[self.node[:V]] & self.order_complete()
        if delivered.any():
            d = np.flatnonzero(delivered)
            self.delivered += d.size
            self.orders_delivered[d] += 1
            self._assign_orders(d)

        # Rewards (eq. 4.3-4.4) and accounting.
        c = self.config
        handled = picked | ~free
        handled[:V] |= delivered
        gains = picked * c.pick_reward
        gains[:V] += delivered * c.order_reward
        got = picked.copy()
        got[:V] |= delivered
        rewards = np.where(got, gains, c.step_penalty)
        rest_s = self.dt - moved / self.speed_cm_s
        self.idle_s += np.where(handled, 0.0, np.maximum(rest_s, 0.0))
        self.hold[~free] -= 1
        if c.pick_steps:
            self.hold[picked] = c.pick_steps
        if c.delivery_steps:
            self.hold[:V][delivered] = np.maximum(self.hold[:V][delivered], c.delivery_steps)
        self.last_picked = picked
        self.last_delivered = delivered
        self.last_rewards = rewards
        self.t += 1
        return rewards

    # ------------------------------------------------------------------ metrics
    def metrics(self) -> dict[str, float]:
        """Per-worker-class episode metrics so far (thesis Table 4.1 columns, plus extras)."""
        V = self.V
        hours = max(self.time_s, self.dt) / 3600.0
        scale = self.config.report_distance_scale / 100.0
        return {
            "agv_pick_rate": float(self.lines[:V].mean() / hours),
            "picker_pick_rate": float(self.lines[V:].mean() / hours),
            "agv_distance_m": float(self.distance_cm[:V].mean() * scale),
            "picker_distance_m": float(self.distance_cm[V:].mean() * scale),
            "agv_idle_s": float(self.idle_s[:V].mean()),
            "picker_idle_s": float(self.idle_s[V:].mean()),
            "episode_time_s": float(self.time_s),
            "orders_delivered": float(self.delivered),
            "order_lines_picked": float(self.lines[:V].sum()),
            "completed": float(self.terminated),
        }

    def completion_counts(self) -> np.ndarray:
        """``[P, |L_i|]`` number of order-lines each picker completed at each item location."""
        counts = np.zeros((self.P, self.n_items), dtype=np.int64)
        if self.pick_log:
            log = np.asarray(self.pick_log, dtype=np.int64)
            np.add.at(counts, (log[:, 1], log[:, 3]), 1)
        return counts
