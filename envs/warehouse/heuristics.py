"""Follow-Me and Pick-Don't-Move, the industry heuristics of thesis 4.3.2, and a random-target floor.

A policy is an object with ``reset(core)`` and ``__call__(core) -> [W]``
target location ids (``-1`` for workers that need no decision); it reads the
simulator's true state. Both heuristics route with :func:`tsp_route`.

Follow-Me (``fm``)
    AGV ``v`` is assigned to picker ``v mod P`` (16 AGVs / 8 pickers: two per
    picker). The open order-lines of a picker's AGVs are concatenated and
    routed as one open TSP path from the picker's position; the picker walks
    the route and waits at a stop until the AGV needing that item is there.
    AGVs follow their picker: an AGV at rest heads for its picker's target
    (its position when the picker is at rest); an AGV whose order is complete
    drives to the nearest packing station, delivers, takes the next order and
    rejoins its picker. The route is recomputed when new order-lines join the
    group; a picked line is just dropped from it. Optional constructor arguments
    (``follow``, ``wait``, ``serve``, ``assign``, ``replan``; see :class:`FollowMe`)
    give other readings of thesis 4.3.2; their defaults are the behaviour above.

Pick-Don't-Move (``pdm``)
    Picker ``p`` owns a zone: a contiguous group of whole aisles (aisles split
    as evenly as possible over the pickers; with more pickers than aisles,
    contiguous equal chunks of item locations). Each AGV routes through its own
    order by a TSP path from where it received the order, waits at each stop
    until loaded, and delivers to the nearest station when complete. A picker at
    rest serves the AGV requests in its zone (an AGV heading to or waiting at an
    open line there) by proximity: it picks the request with the earliest
    possible meeting time ``max(picker's walk, AGV's remaining drive)`` (ties: the
    smaller sum) and waits in place when there is none.

TSP construction: nearest neighbour from the start, then 2-opt segment
reversals (open path, start fixed) until no reversal shortens the route.
"""

from __future__ import annotations

import numpy as np

from envs.warehouse.core import WarehouseCore


def route_length(dist: np.ndarray, start: int, stops: list[int]) -> int:
    """Length (cm) of the open path ``start -> stops[0] -> ... -> stops[-1]``."""
    total, here = 0, start
    for s in stops:
        total += int(dist[here, s])
        here = s
    return total


def tsp_route(dist: np.ndarray, start: int, stops) -> list[int]:
    """An open TSP path from ``start`` through every node of ``stops`` (start not repeated).

    Nearest-neighbour construction followed by 2-opt improvement; duplicates in
    ``stops`` are visited once.
    """
    stops = list(dict.fromkeys(int(s) for s in stops if int(s) != start))
    k = len(stops)
    if k <= 1:
        return stops
    nodes = [int(start)] + stops
    d = dist[np.ix_(nodes, nodes)].astype(np.int64).tolist()
    # Nearest neighbour.
    route = [0]
    left = set(range(1, k + 1))
    while left:
        here = d[route[-1]]
        nxt = min(left, key=lambda j: (here[j], j))
        route.append(nxt)
        left.remove(nxt)
    # 2-opt: reverse route[i..j] when it shortens the path (route[0] stays first).
    improved = True
    while improved:
        improved = False
        for i in range(1, k):
            a, b = route[i - 1], route[i]
            for j in range(i + 1, k + 1):
                c = route[j]
                delta = d[a][c] - d[a][b]
                if j < k:
                    e = route[j + 1]
                    delta += d[b][e] - d[c][e]
                if delta < 0:
                    route[i : j + 1] = route[i : j + 1][::-1]
                    b = route[i]
                    improved = True
    return [nodes[r] for r in route[1:]]


def _nearest_station(core: WarehouseCore, node: int) -> int:
    stations = core.layout.stations
    return int(stations[int(np.argmin(core.dist[node, stations]))])


class _EpisodeHeuristic:
    """Base of the heuristics: per-episode state, rebuilt at the first decision of each episode."""

    _episode: tuple[int, int] | None = None

    def reset(self, core: WarehouseCore) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def _begin(self, core: WarehouseCore) -> np.ndarray:
        """Reset on a new episode; return the all-``-1`` (no new target) action array."""
        if self._episode != (id(core), core.episode):
            self.reset(core)
            self._episode = (id(core), core.episode)
        return np.full(core.W, -1, dtype=np.int64)


def _option(name: str, value, allowed: tuple[str, ...]) -> str:
    """``value`` if it is one of ``allowed``, else ValueError naming the option ``name``."""
    if value not in allowed:
        choices = ", ".join(repr(a) for a in allowed[:-1]) + f" or {allowed[-1]!r}"
        raise ValueError(f"{name}: {value!r} is not {choices}")
    return value


class FollowMe(_EpisodeHeuristic):
    """Follow-Me (thesis 4.3.2): AGVs follow their picker along the TSP route of their concatenated orders.

    The defaults are the Follow-Me described in the module docstring. The options are
    alternative readings of thesis 4.3.2, kept to find out which one (if any) reproduces
    the thesis's Table 4.1 row (``benchmarks/warehouse_fm_calibration.py``):

    ``follow``
        ``target``: an AGV at rest heads for its picker's target; ``position``: for the
        picker's current location (it trails the picker by at least one decision).
    ``wait``
        ``none``: the picker moves on as soon as no AGV of its group needs the current
        location; ``convoy``: it also waits until every AGV of its group holding an order
        stands at rest at its location (it waits for each delivery round trip; AGVs
        stay with a picker that is busy loading instead of going ahead);
        ``wave``: it routes the open lines of its group as one batch and starts the
        next batch only once that batch is picked and every AGV of its group holding an
        order has open lines again (lines received during a batch wait for the next one).
    ``serve``
        ``all``: one route through the lines of all of the picker's AGVs; ``one``: the
        picker serves one AGV at a time (the nearest of its group with open lines, kept
        until that order is complete); the others follow.
    ``assign``
        ``fixed``: AGV ``v`` belongs to picker ``v mod P``; ``least_loaded``: an AGV that
        receives an order joins the picker whose group has the fewest open lines (ties:
        nearest, then lowest index); ``nearest``: the picker nearest to the AGV then.
    ``replan``
        ``merge``: new lines re-route all open lines of the group by TSP; ``append``: the
        route so far is kept and the new lines are routed after its last stop.
    """

    name = "fm"
    FOLLOW = ("target", "position")
    WAIT = ("none", "convoy", "wave")
    SERVE = ("all", "one")
    ASSIGN = ("fixed", "least_loaded", "nearest")
    REPLAN = ("merge", "append")

    def __init__(
        self,
        follow: str = "target",
        wait: str = "none",
        serve: str = "all",
        assign: str = "fixed",
        replan: str = "merge",
    ):
        self.follow = _option("follow", follow, self.FOLLOW)
        self.wait = _option("wait", wait, self.WAIT)
        self.serve = _option("serve", serve, self.SERVE)
        self.assign = _option("assign", assign, self.ASSIGN)
        self.replan = _option("replan", replan, self.REPLAN)

    @property
    def options(self) -> dict[str, str]:
        """The constructor options, for reports."""
        return {k: getattr(self, k) for k in ("follow", "wait", "serve", "assign", "replan")}

    def reset(self, core: WarehouseCore) -> None:
        V, P = core.V, core.P
        self.picker_of = np.arange(V) % P
        self.group = [np.flatnonzero(self.picker_of == p) for p in range(P)]
        self.route: list[list[int]] = [[] for _ in range(P)]
        self.known: list[set[int]] = [set() for _ in range(P)]
        self.order_seen = np.full(V, -2, dtype=np.int64)
        self.serving = np.full(P, -1, dtype=np.int64)
        self.batch: list[set[int]] = [set() for _ in range(P)]

    def _needed(self, core: WarehouseCore, p: int) -> dict[int, list[int]]:
        """Open item locations of picker ``p``'s AGVs -> the AGVs needing them."""
        out: dict[int, list[int]] = {}
        for v in self.group[p]:
            for loc in core.order_items[v][core.need[v]]:
                out.setdefault(int(loc), []).append(int(v))
        return out

    def _reassign(self, core: WarehouseCore) -> None:
        """``assign`` other than ``fixed``: AGVs that received an order since the last decision pick a picker."""
        new = np.flatnonzero((core.order_id != self.order_seen) & (core.order_id >= 0))
        self.order_seen = core.order_id.copy()
        if new.size == 0:
            return
        V, P = core.V, core.P
        pickers = core.node[V:]
        open_lines = core.need.sum(axis=1)
        load = np.zeros(P, dtype=np.int64)
        settled = np.setdiff1d(np.arange(V), new)
        np.add.at(load, self.picker_of[settled], open_lines[settled])
        for v in new:
            d = core.dist[core.node[v], pickers].astype(np.int64)
            if self.assign == "least_loaded":
                p = int(np.lexsort((np.arange(P), d, load))[0])
            else:
                p = int(np.lexsort((np.arange(P), d))[0])
            self.picker_of[v] = p
            load[p] += open_lines[v]
        self.group = [np.flatnonzero(self.picker_of == p) for p in range(P)]

    def _served(self, core: WarehouseCore, p: int, here: int) -> int:
        """``serve="one"``: the AGV picker ``p`` serves now (``-1``: none of its AGVs has open lines)."""
        s = int(self.serving[p])
        if s >= 0 and self.picker_of[s] == p and core.need[s].any():
            return s
        cand = [int(v) for v in self.group[p] if core.need[v].any()]
        s = min(cand, key=lambda v: (int(core.dist[core.node[v], here]), v)) if cand else -1
        self.serving[p] = s
        return s

    def _batch(self, core: WarehouseCore, p: int, needed: dict[int, list[int]]) -> dict[int, list[int]]:
        """``wait="wave"``: the open lines of the current batch (a new batch once the last one is picked)."""
        batch = self.batch[p] & set(needed)
        if not batch:
            holding = [v for v in self.group[p] if core.order_id[v] >= 0]
            if all(core.need[v].any() for v in holding):
                batch = set(needed)
        self.batch[p] = batch
        return {loc: needed[loc] for loc in batch}

    def _present(self, core: WarehouseCore, p: int, here: int) -> bool:
        """``wait="convoy"``: every AGV of picker ``p``'s group holding an order is at rest at ``here``."""
        return all(core.node[v] == here and core.target[v] < 0 for v in self.group[p] if core.order_id[v] >= 0)

    def __call__(self, core: WarehouseCore) -> np.ndarray:
        targets = self._begin(core)
        V = core.V
        rest = core.target < 0
        node = core.node
        if self.assign != "fixed":
            self._reassign(core)
        for p in range(core.P):
            w = V + p
            if not rest[w]:
                continue
            needed = self._needed(core, p)
            here = int(node[w])
            if self.serve == "one":
                s = self._served(core, p, here)
                needed = {loc: [s] for loc, agvs in needed.items() if s in agvs}
            if self.wait == "wave":
                needed = self._batch(core, p, needed)
            # Wait where an AGV of the group still has to be loaded.
            if here in needed:
                targets[w] = here
                continue
            if self.wait == "convoy" and not self._present(core, p, here):
                targets[w] = here
                continue
            keys = set(needed)
            new = keys - self.known[p]
            if new and self.replan == "merge":
                self.route[p] = tsp_route(core.dist, here, keys)
            else:
                self.route[p] = [s for s in self.route[p] if s in keys]
                if new:
                    start = self.route[p][-1] if self.route[p] else here
                    self.route[p] += tsp_route(core.dist, start, sorted(new))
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
                if self.follow == "position":
                    lead = core.location_of_node[node[w]]
                elif self.wait == "convoy" and core.hold[w] > 0:
                    # The convoy stays together: a picker busy loading keeps its AGVs where it is.
                    lead = node[w]
                else:
                    # Follow the picker: its target, or where it stands (decided this step above).
                    lead = targets[w] if rest[w] else core.target[w]
                targets[v] = int(lead)
        return targets


class PickDontMove(_EpisodeHeuristic):
    """Pick-Don't-Move (thesis 4.3.2): pickers serve their zone; AGVs route their own order by TSP."""

    name = "pdm"

    def __init__(self, trigger: str = "in_zone", priority: str = "meet"):
        if trigger not in ("in_zone", "heading", "arrived"):
            raise ValueError(f"trigger: {trigger!r} is not 'in_zone', 'heading' or 'arrived'")
        self.trigger = trigger
        if priority not in ("meet", "picker"):
            raise ValueError(f"priority: {priority!r} is not 'meet' or 'picker'")
        self.priority = priority
        """``meet``: earliest meeting time ``max(walk, drive)``; ``picker``: the picker's nearest request."""
        """``in_zone``: a picker reacts to an AGV once the AGV is inside the zone (on an
        item location of it), as thesis 4.3.2 words it; ``heading``: as soon as the AGV
        targets an open line in the zone."""

    def reset(self, core: WarehouseCore) -> None:
        c = core.config
        lay = core.layout
        P = core.P
        if P <= c.aisles:
            zone_of_aisle = np.zeros(c.aisles, dtype=np.int64)
            for p, aisles in enumerate(np.array_split(np.arange(c.aisles), P)):
                zone_of_aisle[aisles] = p
            zone = zone_of_aisle[lay.item_aisle]
        else:
            zone = (np.arange(core.n_items) * P) // core.n_items
        self.zone = np.full(lay.num_nodes, -1, dtype=np.int64)
        self.zone[: core.n_items] = zone
        self.route: list[list[int]] = [[] for _ in range(core.V)]
        self.route_order = np.full(core.V, -2, dtype=np.int64)

    def __call__(self, core: WarehouseCore) -> np.ndarray:
        targets = self._begin(core)
        V = core.V
        rest = core.target < 0
        node = core.node
        complete = core.order_complete()
        # AGVs: next open stop of the order's TSP route; wait there until loaded.
        for v in np.flatnonzero(rest[:V]):
            here = int(node[v])
            if complete[v]:
                targets[v] = _nearest_station(core, here)
                continue
            if core.order_id[v] < 0:
                targets[v] = here
                continue
            open_locs = set(int(x) for x in core.order_items[v][core.need[v]])
            if self.route_order[v] != core.order_id[v]:
                self.route[v] = tsp_route(core.dist, here, sorted(open_locs))
                self.route_order[v] = core.order_id[v]
            if here in open_locs:
                targets[v] = here
                continue
            self.route[v] = [s for s in self.route[v] if s in open_locs]
            targets[v] = self.route[v][0]
        # Requests: (location, AGV's remaining drive) for AGVs heading to / waiting at an open line.
        agv_goal = np.where(core.target[:V] >= 0, core.target[:V], targets[:V])
        agv_goal = np.where(agv_goal >= 0, agv_goal, node[:V])
        goal_open = (core.order_items == agv_goal[:, None]) & core.need
        requests = np.flatnonzero(goal_open.any(axis=1))
        pickers = np.flatnonzero(rest[V:])
        if pickers.size == 0:
            return targets
        if requests.size == 0:
            targets[V + pickers] = node[V + pickers]
            return targets
        locs = agv_goal[requests]
        drive = np.where(
            core.target[requests] >= 0, core.remaining[requests], core.dist[node[requests], locs].astype(np.int64)
        )
        req_zone = self.zone[locs]
        if self.trigger == "in_zone":
            # Only AGVs already inside the zone of their goal count.
            req_zone = np.where(self.zone[node[requests]] == req_zone, req_zone, -1)
        elif self.trigger == "arrived":
            req_zone = np.where((core.target[requests] < 0) & (node[requests] == locs), req_zone, -1)
        for p in pickers:
            w = V + p
            here = int(node[w])
            mine = req_zone == p
            if not mine.any():
                targets[w] = here
                continue
            l = locs[mine]
            walk = core.dist[here, l].astype(np.int64)
            if self.priority == "meet":
                best = np.lexsort((walk + drive[mine], np.maximum(walk, drive[mine])))[0]
            else:
                best = np.lexsort((drive[mine], walk))[0]
            targets[w] = int(l[best])
        return targets


class RandomTargets(_EpisodeHeuristic):
    """The non-learning floor: every worker at rest picks uniformly among its legal targets
    (:meth:`WarehouseCore.action_masks`, waiting in place included). Not a thesis heuristic; a learned
    policy has to beat it to show that it learned anything. Its own generator, seeded with ``seed`` and
    the core's episode count, so the episodes' orders (the core's generator) are those of any other policy."""

    name = "random"

    def __init__(self, seed: int = 0):
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed: {seed!r} is not an integer")
        self.seed = int(seed)

    def reset(self, core: WarehouseCore) -> None:
        self.rng = np.random.default_rng([self.seed, core.episode])

    def __call__(self, core: WarehouseCore) -> np.ndarray:
        targets = self._begin(core)
        agv, picker = core.action_masks()
        masks = list(agv) + list(picker)
        for w in np.flatnonzero(core.needs_decision()):
            targets[w] = int(self.rng.choice(np.flatnonzero(masks[w])))
        return targets


HEURISTICS = {"fm": FollowMe, "pdm": PickDontMove, "random": RandomTargets}
#: Accepted spellings of the heuristic names.
ALIASES = {
    "fm": "fm",
    "follow_me": "fm",
    "follow-me": "fm",
    "pdm": "pdm",
    "pick_dont_move": "pdm",
    "pick-dont-move": "pdm",
    "random": "random",
}


def make_policy(name: str, **options):
    """A fresh heuristic policy object for ``name`` (``fm``/``follow_me`` or ``pdm``/``pick_dont_move``).

    ``options`` go to the heuristic's constructor (e.g. ``make_policy("fm", wait="convoy")``,
    ``make_policy("pdm", trigger="arrived")``); none gives the documented defaults."""
    key = ALIASES.get(name)
    if key is None:
        raise ValueError(f"policy: {name!r} is not a warehouse heuristic; choose from {sorted(ALIASES)}")
    return HEURISTICS[key](**options)
