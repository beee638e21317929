"""Network maintenance planning: a vectorised multi-asset, two-component degradation POSG.

Implements the simulator of thesis section 3.3 (Tables 3.4-3.6). All arrays
are ``[N, 2]`` over assets x components; one :meth:`MaintenanceCore.step` is a
handful of numpy operations whatever the number of assets.

=====================  ======================================================
Agents                 one per asset, ``N`` (9 in the thesis presets)
Action (per asset)     ``Discrete(7)``: the asset-level joint actions of
                       Table 3.4, see :data:`ACTION_NAMES` / :data:`ACTION_COSTS`
Observation (local)    ``[F]`` float32, ``F = 9 + N`` (``9`` without the id):
                       per component a noisy condition reading, a failed flag
                       and the repair count / 5; the asset's own up and usable
                       flags; the elapsed fraction of the episode; a one-hot
                       asset id
Global state           ``[N, F]``: every asset's observation, for centralised
                       critics, plus the static ``edge_index`` of the network
                       graph
Reward (shared)        ``r = -alpha * sum_i m_i - beta * sum_i f_i`` (eq. 3.11)
Start state            each component's RUL ~ U(95, 105), no repairs, all up
Episode end            truncation after ``episode_length`` (100) steps
=====================  ======================================================

Degradation model (the thesis leaves the exact law open; this one is ours and
is calibrated so the corrective and preventive heuristics land on Table 3.6):

* A component carries a remaining useful life ``RUL``; its condition is
  ``RUL / rul_nominal``. Each step a working component loses
  ``w ~ Gamma(wear_shape, wear_mean / wear_shape)`` units (mean 5, so a new
  component lasts about 20 steps: "100 steps = 5 full life cycles").
* Sudden breakdown: each step a working component also fails outright with
  probability ``hazard_max * (1 - condition)^hazard_power``: the chance of a
  jump straight to breakdown grows as the component ages (thesis Fig. 3.5).
  A component also fails when its RUL reaches 0. A failed component has
  ``RUL = 0`` and stays failed until it is repaired or replaced.
* Replacement restores factory condition (a fresh ``RUL ~ U(95, 105)``) and
  resets the repair count. Repair restores the lost life with effectiveness
  ``eps = repair_base ** k`` where ``k`` counts the component's repairs since its
  last replacement including this one: ``RUL += eps * (rul_nominal - RUL)``.
* An asset is *up* when both components work (both are critical). It is
  *usable* when it is up and every asset it depends on (transitively, along the
  dependency graph) is usable: the star's router takes every base station down.
* Maintenance completes within the step it is served, before that step's wear.

Workforce: every asset whose action is not "do nothing" requests one crew visit
(a joint action on both components is one visit; that is why it is cheaper).
At most ``crew_limit`` visits are served per step; when more are requested a
uniformly random subset (drawn from the env's generator) is served and the
rest do nothing this step. ``charge_unserved`` decides whether an unserved
request still costs its price (default: yes, the cost is that of the
*scheduled* operation, thesis eq. 3.11).

Metrics (per step, averaged over an episode): ``availability`` is the
fraction of service assets (base stations: by default the assets nothing
depends on) that are usable; ``maintenance_frequency`` counts requested
visits, served or not (the thesis's IAC row exceeds the crew limit, so it
counts requests); ``completed_operations`` counts served visits.

Arguments: see :class:`MaintenanceConfig`. Version history: v0, first release.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal, Optional, cast

import numpy as np

from envs.common.config import ConfigError, require

NUM_COMPONENTS = 2

#: Asset-level actions of thesis Table 3.4, in id order.
ACTION_NAMES = (
    "do nothing",
    "replace c1",
    "repair c2",
    "replace c2",
    "replace c1 and c2",
    "repair c1",
    "repair c1 and c2",
)
#: Default cost of each action (Table 3.4).
ACTION_COSTS = (0.0, 0.3, 0.1, 0.3, 0.55, 0.1, 0.175)
NUM_ACTIONS = len(ACTION_NAMES)

_NONE, _REPLACE, _REPAIR = 0, 1, 2
#: Per-action operation on (c1, c2): 0 nothing, 1 replace, 2 repair.
ACTION_OPS = np.array(
    [
        [_NONE, _NONE],
        [_REPLACE, _NONE],
        [_NONE, _REPAIR],
        [_NONE, _REPLACE],
        [_REPLACE, _REPLACE],
        [_REPAIR, _NONE],
        [_REPAIR, _REPAIR],
    ],
    dtype=np.int8,
)
_REPLACE_MASK = ACTION_OPS == _REPLACE  # [7, 2] bool
_REPAIR_MASK = ACTION_OPS == _REPAIR
_MAINTAINED_MASK = _REPLACE_MASK | _REPAIR_MASK
#: Replacement action for each (replace c1?, replace c2?) pair.
REPLACE_ACTION = np.array([[0, 3], [1, 4]], dtype=np.int64)
#: Repair action for each (repair c1?, repair c2?) pair.
REPAIR_ACTION = np.array([[0, 2], [5, 6]], dtype=np.int64)

#: Columns of the per-asset observation (before the one-hot id).
OBS_FIELDS = (
    "c1_condition",
    "c2_condition",
    "c1_failed",
    "c2_failed",
    "c1_repairs",
    "c2_repairs",
    "up",
    "usable",
    "time_fraction",
)
_N_DYNAMIC = len(OBS_FIELDS)

Topology = Literal["complete", "star", "tree", "custom"]

#: Largest ``num_assets`` (and ``branching``): the observation alone is ``N x (9 + N)`` float32.
MAX_ASSETS = 10_000
#: Largest ``episode_length``.
MAX_EPISODE_LENGTH = 1_000_000
#: Largest memory a config may need for its static arrays (:meth:`MaintenanceConfig.estimated_bytes`).
MAX_CONFIG_BYTES = 2 * 1024**3


#: Topologies a :class:`NetworkFamily` draws from (``custom`` networks are given, not drawn).
FAMILY_TOPOLOGIES = ("complete", "star", "tree")
#: Largest network a family may draw (the per-agent view pays Python per asset per step).
MAX_FAMILY_ASSETS = 1_000


@dataclass(frozen=True)
class NetworkFamily:
    """A distribution of networks (issue 19): the per-agent view draws each episode's network from it.

    An episode's network has a topology drawn uniformly from ``topologies``, ``num_assets`` uniform
    in ``[min_assets, max_assets]``, a tree's ``branching`` uniform from ``branching``, and
    ``crew_limit = max(1, round(num_assets * crews_per_asset))`` (the thesis's 2 crews per 9 assets by
    default). Every other simulator setting is the enclosing :class:`MaintenanceConfig`'s.
    """

    topologies: tuple[str, ...] = ("tree", "star")
    """Drawn uniformly per episode; each of ``complete``, ``star``, ``tree``."""
    min_assets: int = 5
    """Smallest network drawn (at least 2: a star needs a router and a base station)."""
    max_assets: int = 50
    """Largest network drawn (at most :data:`MAX_FAMILY_ASSETS`)."""
    branching: tuple[int, ...] = (2, 4, 8)
    """A tree's children per non-leaf asset, drawn uniformly per tree."""
    crews_per_asset: float = 2 / 9
    """Crews per asset; the drawn network's ``crew_limit`` is this times its size, rounded, at least 1."""

    def __post_init__(self) -> None:
        require(len(self.topologies) >= 1, "family.topologies", list(self.topologies), "must name a topology")
        for name in self.topologies:
            require(name in FAMILY_TOPOLOGIES, "family.topologies", name, f"must be one of {list(FAMILY_TOPOLOGIES)}")
        require(
            2 <= self.min_assets <= MAX_FAMILY_ASSETS,
            "family.min_assets",
            self.min_assets,
            f"must be in [2, {MAX_FAMILY_ASSETS}]",
        )
        require(
            self.min_assets <= self.max_assets <= MAX_FAMILY_ASSETS,
            "family.max_assets",
            self.max_assets,
            f"must be in [family.min_assets ({self.min_assets}), {MAX_FAMILY_ASSETS}]",
        )
        require(len(self.branching) >= 1, "family.branching", list(self.branching), "must give a branching")
        for b in self.branching:
            require(1 <= b <= MAX_FAMILY_ASSETS, "family.branching", b, f"must be in [1, {MAX_FAMILY_ASSETS}]")
        require(0 < self.crews_per_asset <= 1, "family.crews_per_asset", self.crews_per_asset, "must be in (0, 1]")

    def network(self, base: MaintenanceConfig, topology: str, num_assets: int, branching: int = 8):
        """``base`` as one network of the family: its topology, size, branching and crews set, no family."""
        from dataclasses import replace

        return replace(
            base,
            family=None,
            topology=cast(Topology, topology),
            num_assets=int(num_assets),
            branching=int(branching) if topology == "tree" else 8,
            crew_limit=max(1, round(num_assets * self.crews_per_asset)),
        )

    def draw(self, base: MaintenanceConfig, rng: np.random.Generator) -> MaintenanceConfig:
        """One network of the family (:meth:`network`), drawn with ``rng``."""
        topology = self.topologies[int(rng.integers(len(self.topologies)))]
        n = int(rng.integers(self.min_assets, self.max_assets + 1))
        branching = self.branching[int(rng.integers(len(self.branching)))]
        return self.network(base, topology, n, branching)

    def largest(self, base: MaintenanceConfig) -> MaintenanceConfig:
        """The family's largest network of its first topology (what fixes the spaces and the example input)."""
        return self.network(base, self.topologies[0], self.max_assets, self.branching[0])


#: The fields a :class:`NetworkFamily` sets per episode; with ``family`` they must keep their defaults.
FAMILY_FIELDS = ("topology", "num_assets", "branching", "crew_limit", "dependencies", "network_edges", "service_assets")


@dataclass(frozen=True)
class MaintenanceConfig:
    """Configuration of the network maintenance simulator.

    Every field can be set from YAML under ``env.config``.
    """

    topology: Topology = "complete"
    """``complete``: independent base stations, network graph K_N. ``star``:
    asset 0 is a router every other asset depends on. ``tree``: asset 0 is the
    core, asset ``i`` depends on asset ``(i - 1) // branching`` (a hierarchical
    access network of any size). ``custom``: ``dependencies`` and
    ``network_edges`` define the graphs."""
    num_assets: int = 9
    """Number of assets N (thesis: 9). Any size in [1, :data:`MAX_ASSETS` = 10,000]; 1000+ is
    supported. The static arrays must also fit :data:`MAX_CONFIG_BYTES` (see :meth:`estimated_bytes`)."""
    branching: int = 8
    """``tree`` only (an error with another topology): children per non-leaf asset, at most ``MAX_ASSETS``."""
    dependencies: tuple[tuple[int, int], ...] = ()
    """``custom`` only: ``(asset, depends_on)`` pairs; must form a DAG."""
    network_edges: Optional[tuple[tuple[int, int], ...]] = None
    """Undirected message-passing graph for GCN critics / commMAAC. Default:
    K_N for ``complete``, otherwise the dependency edges."""
    service_assets: Optional[tuple[int, ...]] = None
    """Assets whose usability counts towards availability (base stations).
    Default: the assets no other asset depends on."""
    episode_length: int = 100
    """Steps per episode (thesis: 100, about 5 component life cycles); at most 1,000,000."""
    crew_limit: int = 2
    """Maximum maintenance visits served per step, network-wide (Table 3.4)."""
    rul_init_low: float = 95.0
    """Lower bound of a new component's RUL (Table 3.4: U(95, 105))."""
    rul_init_high: float = 105.0
    """Upper bound of a new component's RUL."""
    rul_nominal: float = 100.0
    """RUL of condition 1.0; repairs restore towards it."""
    wear_mean: float = 5.25
    """Mean RUL lost per step by a working component."""
    wear_shape: float = 6.0
    """Gamma shape of the per-step wear (larger: less variable)."""
    wear_acceleration: float = 0.5
    """Wear speeds up with age: the mean fall at condition ``c`` is proportional
    to ``1 + wear_acceleration * (1 - c)``, scaled so that the average fall over a
    new component's life is still about ``wear_mean`` (exact in continuous time)."""
    hazard_max: float = 0.5
    """Sudden-breakdown probability per step of a component at condition 0."""
    hazard_power: float = 10.0
    """Exponent of the sudden-breakdown law ``hazard_max * (1 - condition)^p``."""
    repair_base: float = 0.7
    """Repair effectiveness base: eps = repair_base ** (repairs since replacement)."""
    sensor_noise: float = 0.05
    """Std of the Gaussian noise on condition readings."""
    alpha: float = 1.0
    """Weight of maintenance cost in the reward (eq. 3.11)."""
    beta: float = 1.0
    """Weight of unusable assets in the reward (eq. 3.11)."""
    action_costs: tuple[float, ...] = ACTION_COSTS
    """Cost of each of the 7 actions (Table 3.4)."""
    charge_unserved: bool = True
    """Charge requested-but-unserved visits (the scheduled cost) as well."""
    include_asset_id: bool = True
    """Append a one-hot asset id to each observation (for shared parameters)."""
    family: Optional[NetworkFamily] = None
    """Train on a family of networks (issue 19): the per-agent view draws each episode's network from
    it (:class:`NetworkFamily`), and the fields it draws (:data:`FAMILY_FIELDS`) keep their defaults
    here. Needs ``include_asset_id: false`` (an id's width is the network's size). A simulator runs one
    network: :class:`MaintenanceCore` refuses a config with a family."""

    def layout_network(self) -> MaintenanceConfig:
        """The one network this config fixes spaces and example inputs by: itself, or with a family its
        largest network (:meth:`NetworkFamily.largest`)."""
        return self.family.largest(self) if self.family is not None else self

    def __post_init__(self) -> None:
        if self.family is not None:
            import dataclasses

            require(
                not self.include_asset_id,
                "include_asset_id",
                self.include_asset_id,
                "must be false with a family (the one-hot id's width is the drawn network's size)",
            )
            defaults = {f.name: f.default for f in dataclasses.fields(MaintenanceConfig)}
            for name in FAMILY_FIELDS:
                require(
                    getattr(self, name) == defaults[name],
                    name,
                    getattr(self, name),
                    "is drawn per episode by family (set family.topologies, min_assets, max_assets, branching, "
                    "crews_per_asset instead)",
                )
        require(1 <= self.num_assets <= MAX_ASSETS, "num_assets", self.num_assets, f"must be in [1, {MAX_ASSETS}]")
        if self.topology == "star":
            require(self.num_assets >= 2, "num_assets", self.num_assets, "must be >= 2 for a star")
        require(1 <= self.branching <= MAX_ASSETS, "branching", self.branching, f"must be in [1, {MAX_ASSETS}]")
        if self.topology != "tree":
            require(
                self.branching == 8,
                "branching",
                self.branching,
                f"is only used with topology 'tree' (topology is {self.topology!r})",
            )
        require(
            1 <= self.episode_length <= MAX_EPISODE_LENGTH,
            "episode_length",
            self.episode_length,
            f"must be in [1, {MAX_EPISODE_LENGTH}]",
        )
        require(self.crew_limit >= 0, "crew_limit", self.crew_limit, "must be >= 0")
        require(
            0 < self.rul_init_low <= self.rul_init_high,
            "rul_init_low",
            self.rul_init_low,
            f"must satisfy 0 < rul_init_low <= rul_init_high ({self.rul_init_high})",
        )
        require(self.rul_nominal > 0, "rul_nominal", self.rul_nominal, "must be > 0")
        require(self.wear_mean > 0, "wear_mean", self.wear_mean, "must be > 0")
        require(self.wear_shape > 0, "wear_shape", self.wear_shape, "must be > 0")
        require(self.wear_acceleration >= 0, "wear_acceleration", self.wear_acceleration, "must be >= 0")
        require(0 <= self.hazard_max <= 1, "hazard_max", self.hazard_max, "must be in [0, 1]")
        require(self.hazard_power > 0, "hazard_power", self.hazard_power, "must be > 0")
        require(0 <= self.repair_base <= 1, "repair_base", self.repair_base, "must be in [0, 1]")
        require(self.sensor_noise >= 0, "sensor_noise", self.sensor_noise, "must be >= 0")
        require(
            len(self.action_costs) == NUM_ACTIONS, "action_costs", self.action_costs, f"must have {NUM_ACTIONS} entries"
        )
        require(all(c >= 0 for c in self.action_costs), "action_costs", self.action_costs, "must be non-negative")
        require(self.action_costs[0] == 0, "action_costs", self.action_costs, "must cost 0 for 'do nothing'")
        if self.topology != "custom":
            require(
                not self.dependencies,
                "dependencies",
                self.dependencies,
                f"is only used with topology 'custom' (topology is {self.topology!r})",
            )
        # node ids checked as Python ints first: a huge id would overflow numpy's int64
        for name in ("dependencies", "network_edges"):
            for pair in getattr(self, name) or ():
                for node in pair:
                    require(
                        0 <= node < self.num_assets,
                        name,
                        tuple(pair),
                        f"names an unknown asset {node} (assets are 0..{self.num_assets - 1})",
                    )
        for node in self.service_assets or ():
            require(
                0 <= node < self.num_assets,
                "service_assets",
                node,
                f"is an unknown asset (assets are 0..{self.num_assets - 1})",
            )
        need = self.estimated_bytes()
        require(
            need <= MAX_CONFIG_BYTES,
            "num_assets",
            self.num_assets,
            f"needs about {need / 1024**3:.1f} GiB for its observation and network graph (limit "
            f"{MAX_CONFIG_BYTES / 1024**3:g} GiB); use fewer assets, or a sparser topology than 'complete'",
        )
        # Building the graphs validates node ids and acyclicity.
        build_graphs(self)

    def estimated_bytes(self) -> int:
        """Memory of the static arrays a simulator and its trained views allocate for this config:
        the ``[N, F]`` float32 observation (a few copies) and the ``[2, E]`` int64 network graph
        (``complete`` without ``network_edges``: K_N, ``N (N - 1)`` directed edges)."""
        n = self.num_assets
        obs = 4 * 4 * n * (_N_DYNAMIC + (n if self.include_asset_id else 0))
        if self.network_edges is not None:
            edges = 2 * len(self.network_edges)
        elif self.topology == "complete":
            edges = n * (n - 1)
        else:
            edges = 2 * n
        return obs + 2 * 8 * edges


@dataclass(frozen=True)
class Graphs:
    """Static graphs of a network (built once per config)."""

    dependency_edges: np.ndarray
    """``[2, D]`` int64: row 0 the asset, row 1 the asset it depends on."""
    service_assets: np.ndarray
    """Indices of the assets that count towards availability."""
    levels: tuple[tuple[np.ndarray, np.ndarray], ...]
    """Dependency edges grouped by the depth of their asset, in topological order."""


def _check_pairs(pairs: np.ndarray, n: int, field: str) -> None:
    if pairs.size == 0:
        return
    bad = (pairs < 0) | (pairs >= n)
    if bad.any():
        i = int(np.argwhere(bad)[0][0])
        raise ConfigError(
            f"{field}: pair {tuple(int(x) for x in pairs[i])} names an unknown asset (assets are 0..{n - 1})"
        )
    loops = pairs[:, 0] == pairs[:, 1]
    if loops.any():
        i = int(np.flatnonzero(loops)[0])
        raise ConfigError(f"{field}: pair {tuple(int(x) for x in pairs[i])} is a self loop")


def _depths(n: int, deps: np.ndarray) -> np.ndarray:
    """Depth of each asset in the dependency DAG (Kahn's algorithm); ConfigError on a cycle."""
    depth = np.zeros(n, dtype=np.int64)
    if deps.size == 0:
        return depth
    child, parent = deps[:, 0], deps[:, 1]
    indegree = np.bincount(child, minlength=n)
    frontier = np.flatnonzero(indegree == 0)
    order = np.argsort(parent, kind="stable")
    starts = np.searchsorted(parent[order], np.arange(n + 1))
    seen = 0
    while frontier.size:
        seen += frontier.size
        nxt = []
        for p in frontier:
            for e in order[starts[p] : starts[p + 1]]:
                c = child[e]
                depth[c] = max(depth[c], depth[p] + 1)
                indegree[c] -= 1
                if indegree[c] == 0:
                    nxt.append(c)
        frontier = np.asarray(nxt, dtype=np.int64)
    if seen < n:
        cyclic = np.flatnonzero(indegree > 0)
        raise ConfigError(f"dependencies: the dependency graph has a cycle through assets {cyclic[:10].tolist()}")
    return depth


@functools.lru_cache(maxsize=16)
def build_graphs(config: MaintenanceConfig) -> Graphs:
    """Dependency graph, its topological levels and the service assets (cached per config)."""
    n = config.num_assets
    if config.topology == "complete":
        deps = np.zeros((0, 2), dtype=np.int64)
    elif config.topology == "star":
        deps = np.stack([np.arange(1, n), np.zeros(n - 1, dtype=np.int64)], axis=1)
    elif config.topology == "tree":
        children = np.arange(1, n)
        deps = np.stack([children, (children - 1) // config.branching], axis=1)
    else:
        deps = np.asarray(config.dependencies, dtype=np.int64).reshape(-1, 2)
        _check_pairs(deps, n, "dependencies")
    deps = deps.astype(np.int64)
    depth = _depths(n, deps)

    if config.network_edges is not None:
        _check_pairs(np.asarray(config.network_edges, dtype=np.int64).reshape(-1, 2), n, "network_edges")

    if config.service_assets is not None:
        service = np.asarray(config.service_assets, dtype=np.int64)
        if service.size == 0:
            raise ConfigError("service_assets: must name at least one asset")
        bad = (service < 0) | (service >= n)
        if bad.any():
            raise ConfigError(f"service_assets: {int(service[bad][0])} is an unknown asset (assets are 0..{n - 1})")
        service = np.unique(service)
    else:
        is_parent = np.zeros(n, dtype=bool)
        is_parent[deps[:, 1]] = True
        service = np.flatnonzero(~is_parent)

    levels = []
    if deps.size:
        edge_depth = depth[deps[:, 0]]
        for d in range(1, int(depth.max()) + 1):
            sel = edge_depth == d
            levels.append((deps[sel, 0].copy(), deps[sel, 1].copy()))
    return Graphs(
        _frozen(np.ascontiguousarray(deps.T)), _frozen(service), tuple((_frozen(c), _frozen(p)) for c, p in levels)
    )


def sole_cause(up: np.ndarray, levels: tuple[tuple[np.ndarray, np.ndarray], ...]) -> np.ndarray:
    """For each asset, the one down asset among itself and everything it depends on, else -1.

    ``up [N]`` bool (asset in service on its own), ``levels`` the dependency edges
    of :attr:`Graphs.levels`. Asset ``j`` gets ``i`` when ``i`` is the only down
    asset among ``j`` and its ancestors, so bringing ``i`` alone back up would
    make ``j`` usable; ``-1`` when ``j`` is usable or has two or more down
    ancestors. A dependency DAG (several parents per asset) is handled: the
    smallest and the largest down id over the ancestors are propagated and the
    set is one asset exactly when they agree.
    """
    n = up.shape[0]
    ids = np.arange(n)
    lo = np.where(up, n, ids)  # n: no down asset so far
    hi = np.where(up, -1, ids)
    for child, parent in levels:
        np.minimum.at(lo, child, lo[parent])
        np.maximum.at(hi, child, hi[parent])
    return np.where(lo == hi, lo, -1)


def difference_blame(up: np.ndarray, levels: tuple[tuple[np.ndarray, np.ndarray], ...]) -> np.ndarray:
    """``[N]`` int: how many assets (itself included) would become usable if asset ``i`` alone came back up.

    The availability part of asset ``i``'s difference reward: the shared reward
    with ``i`` up minus the shared reward as it is, divided by ``beta``
    (:meth:`MaintenanceCore.difference_rewards`). Zero for assets that are up.
    """
    cause = sole_cause(up, levels)
    return np.bincount(cause[cause >= 0], minlength=up.shape[0])


def _frozen(array: np.ndarray) -> np.ndarray:
    """Mark a cached array read-only so no caller can corrupt the cache."""
    array.flags.writeable = False
    return array


@functools.lru_cache(maxsize=16)
def network_edge_index(config: MaintenanceConfig) -> np.ndarray:
    """``[2, E]`` int64 undirected network graph (both directions, no self loops).

    Built on first use and cached per config: for ``complete`` it is K_N,
    which has N(N-1) directed edges.
    """
    n = config.num_assets
    if config.network_edges is None and config.topology == "complete":
        src, dst = np.nonzero(~np.eye(n, dtype=bool))
        return _frozen(np.stack([src, dst]).astype(np.int64))
    if config.network_edges is not None:
        und = np.asarray(config.network_edges, dtype=np.int64).reshape(-1, 2)
    else:
        und = build_graphs(config).dependency_edges.T
    if und.size == 0:
        return _frozen(np.zeros((2, 0), dtype=np.int64))
    both = np.unique(np.concatenate([und, und[:, ::-1]], axis=0), axis=0)
    return _frozen(np.ascontiguousarray(both.T))


def normalised_adjacency(edge_index: np.ndarray, num_nodes: int, size: int | None = None) -> np.ndarray:
    """``[size, size]`` float32 ``D^-1/2 (A + I) D^-1/2`` of a graph on ``num_nodes`` nodes, zero-padded.

    ``edge_index [2, E]`` lists the graph's edges in both directions (row 0 senders, row 1
    receivers, no self loops). Entry ``[i, j]`` is the weight with which node ``i`` receives
    from node ``j``: the GCN propagation with self loops and symmetric normalisation (thesis
    eq. 3.7, ``torch_geometric``'s ``gcn_norm``). Rows and columns ``num_nodes..size-1`` are
    zero, so padded nodes neither send nor receive, and the diagonal is positive exactly on
    the graph's nodes. ``size`` defaults to ``num_nodes``.
    """
    size = num_nodes if size is None else int(size)
    if not 0 < num_nodes <= size:
        raise ValueError(f"num_nodes: {num_nodes} must be in [1, size ({size})]")
    a = np.zeros((size, size), dtype=np.float64)
    if edge_index.size:
        a[edge_index[1], edge_index[0]] = 1.0
    a[np.arange(num_nodes), np.arange(num_nodes)] += 1.0
    d = a.sum(axis=1)
    inv = np.zeros(size)
    inv[:num_nodes] = d[:num_nodes] ** -0.5
    return (inv[:, None] * a * inv[None, :]).astype(np.float32)


class MaintenanceCore:
    """The simulator's mechanics, with no framework base class.

    Use :meth:`reset` then :meth:`step` with an ``[N]`` integer action array.
    The observation buffer :attr:`obs` (``[N, F]`` float32) is updated in place
    every step; treat it as read-only (copy it to keep it).
    """

    def __init__(self, config: MaintenanceConfig | None = None):
        self.config = config or MaintenanceConfig()
        c = self.config
        if c.family is not None:
            raise ConfigError(
                "family: a simulator runs one network; the per-agent view (MaintenanceAgentView) draws one per "
                "episode, or take one with config.family.draw(config, rng)"
            )
        self.num_assets = c.num_assets
        self.graphs = build_graphs(c)
        self._costs = np.asarray(c.action_costs, dtype=np.float64)
        # Mean fall at condition 1 such that the life-average fall is wear_mean:
        # life = integral of rul_nominal dc / (mu0 (1 + k (1 - c))) = rul_nominal ln(1 + k) / (mu0 k).
        k = c.wear_acceleration
        self._wear0 = c.wear_mean * (np.log1p(k) / k if k > 0 else 1.0)
        self._wear_scale = self._wear0 / c.wear_shape
        self._inv_nominal = 1.0 / c.rul_nominal
        self.obs_dim = _N_DYNAMIC + (c.num_assets if c.include_asset_id else 0)
        self.obs = np.zeros((c.num_assets, self.obs_dim), dtype=np.float32)
        if c.include_asset_id:
            self.obs[:, _N_DYNAMIC:] = np.eye(c.num_assets, dtype=np.float32)
        self._service = self.graphs.service_assets
        self._all_service = self._service.size == c.num_assets
        self.rng = np.random.default_rng()
        self.t = c.episode_length  # step() before reset() is an error
        self._started = False

    # ------------------------------------------------------------------ state
    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start a new episode; all randomness comes from ``np.random.default_rng(seed)``."""
        c = self.config
        n = self.num_assets
        self.rng = np.random.default_rng(seed)
        self.rul = self.rng.uniform(c.rul_init_low, c.rul_init_high, size=(n, NUM_COMPONENTS))
        self.repairs = np.zeros((n, NUM_COMPONENTS), dtype=np.int64)
        self.failed = np.zeros((n, NUM_COMPONENTS), dtype=bool)
        self.up = np.ones(n, dtype=bool)
        self.usable = np.ones(n, dtype=bool)
        self.requested = np.zeros(n, dtype=bool)
        self.served = np.zeros(n, dtype=bool)
        # the actions of the last step's requests left without a crew (0 elsewhere); None when all were served
        self.waiting_actions: np.ndarray | None = None
        self.t = 0
        self._started = True
        self.last_cost = 0.0
        self.last_costs = np.zeros(n)
        self.last_reward = 0.0
        self.last_availability = 1.0
        self.obs[:, 4:6] = 0.0
        self._write_obs()
        return self.obs

    @property
    def done(self) -> bool:
        """True once ``episode_length`` steps have been played."""
        return self.t >= self.config.episode_length

    def validate_actions(self, actions: np.ndarray) -> np.ndarray:
        """Return ``actions`` as an integer ``[N]`` array; ValueError naming the first bad entry."""
        a = np.asarray(actions)
        if a.shape != (self.num_assets,):
            raise ValueError(f"actions: expected shape ({self.num_assets},), got {a.shape}")
        if a.dtype.kind not in "iu":
            raise ValueError(f"actions: expected integer action ids, got dtype {a.dtype}")
        if a.min() < 0 or a.max() >= NUM_ACTIONS:
            bad = (a < 0) | (a >= NUM_ACTIONS)
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"actions: asset {i} has action {int(a[i])}, valid actions are 0..{NUM_ACTIONS - 1}")
        return a

    def step(self, actions: np.ndarray) -> float:
        """Advance one step with one action per asset; returns the shared reward.

        Written as a short sequence of whole-array operations (no loop over
        assets): at N = 9 the cost is dominated by numpy's per-call overhead,
        so each line here is one deliberate call.
        """
        if self.t >= self.config.episode_length:
            if not self._started:
                raise RuntimeError("call reset() before step()")
            raise RuntimeError("the episode is over (episode_length reached); call reset()")
        c = self.config
        a = self.validate_actions(actions)
        rng = self.rng

        # Workforce: a uniformly random subset of at most crew_limit requests is served.
        waiting_actions: np.ndarray | None
        requested = a != 0
        n_requested = np.count_nonzero(requested)
        if n_requested > c.crew_limit:
            candidates = np.flatnonzero(requested)
            if c.crew_limit:
                keys = rng.random(n_requested)
                chosen = candidates[np.argpartition(keys, c.crew_limit - 1)[: c.crew_limit]]
            else:
                chosen = candidates[:0]
            served = np.zeros(self.num_assets, dtype=bool)
            served[chosen] = True
            served_actions = a * served
            waiting_actions = a - served_actions  # the requests left without a crew
        else:
            served = requested
            served_actions = a
            waiting_actions = None

        # Maintenance, completed within the step (before this step's wear).
        if n_requested and c.crew_limit:
            replace = _REPLACE_MASK[served_actions]
            if replace.any():
                self.rul[replace] = rng.uniform(c.rul_init_low, c.rul_init_high, size=np.count_nonzero(replace))
                self.repairs[replace] = 0
            repair = _REPAIR_MASK[served_actions]
            if repair.any():
                self.repairs[repair] += 1
                eps = c.repair_base ** self.repairs[repair]
                self.rul[repair] += eps * (c.rul_nominal - self.rul[repair])
            self.obs[:, 4:6] = self.repairs * 0.2

        # Degradation: gradual (optionally accelerating) wear plus sudden breakdown.
        # Failed components have RUL 0, so their "new" RUL is negative and they stay failed.
        rul = self.rul
        wear = rng.gamma(c.wear_shape, self._wear_scale, size=rul.shape)
        shock = rng.random(rul.shape)
        if c.wear_acceleration:
            # factor = 1 + k * (1 - min(condition, 1))
            wear *= (1.0 + c.wear_acceleration) - c.wear_acceleration * np.minimum(rul * self._inv_nominal, 1.0)
        rul = rul - wear
        hazard = np.maximum(1.0 - rul * self._inv_nominal, 0.0) ** c.hazard_power
        hazard *= c.hazard_max
        failed = (rul <= 0.0) | (shock < hazard)
        rul[failed] = 0.0
        self.rul, self.failed = rul, failed

        # Operational status along the dependency graph.
        up = ~(failed[:, 0] | failed[:, 1])
        usable = up
        if self.graphs.levels:
            usable = up.copy()
            for child, parent in self.graphs.levels:
                blocked = child[~usable[parent]]
                if blocked.size:
                    usable[blocked] = False
        self.up, self.usable = up, usable
        self.requested, self.served, self.waiting_actions = requested, served, waiting_actions

        self.last_costs = self._costs[a if c.charge_unserved else served_actions]
        cost = float(self.last_costs.sum())
        n_usable = np.count_nonzero(usable)
        reward = -c.alpha * cost - c.beta * (self.num_assets - n_usable)
        self.t += 1
        self.last_cost = cost
        self.last_reward = reward
        if self._all_service:
            self.last_availability = n_usable / self.num_assets
        else:
            self.last_availability = np.count_nonzero(usable[self._service]) / self._service.size
        self._write_obs()
        return reward

    def difference_rewards(self, crews: bool = False) -> np.ndarray:
        """Each asset's difference reward for the last step, ``[N]`` float64 (``model.credit: difference``).

        Asset ``i`` gets ``-alpha * cost_i - beta * blame_i``: its own visit's
        cost, and the assets that are unusable only because ``i`` is down
        (:func:`difference_blame`), i.e. the shared reward (eq. 3.11) minus the
        shared reward had ``i`` been up and not visited. An asset's reward no
        longer carries the noise of the other N - 1 assets' luck; an asset that
        others depend on is charged for all of them.

        ``crews=True`` (``model.credit: crew_difference``) also charges a served
        request for the crew it took when requests exceeded ``crew_limit``: had
        ``i`` not asked, its crew would have gone to one of the waiting (requested,
        unserved) assets, uniformly at random. Every served asset is charged the
        mean over the waiting assets ``j`` of what serving ``j`` would have added
        to this step's shared reward: ``beta * blame_j`` when ``j`` is down and its
        requested operation covers every failed component of it (to first order:
        the maintained components are taken to survive the step's wear, the rest
        to fail as they did), less ``alpha * cost_j`` when unserved requests are
        not charged (``charge_unserved: false``).
        """
        c = self.config
        blame = difference_blame(self.up, self.graphs.levels)
        rewards = -c.alpha * self.last_costs - c.beta * blame
        if crews:
            rewards -= self.crew_charge(blame)
        return rewards

    def crew_charge(self, blame: np.ndarray) -> np.ndarray:
        """``[N]``: what each served request cost the waiting ones, given this step's :func:`difference_blame`."""
        charge = np.zeros(self.num_assets)
        if self.waiting_actions is None:  # every request was served
            return charge
        waiting = np.flatnonzero(self.waiting_actions)
        ops = self.waiting_actions[waiting]
        c = self.config
        covered = _MAINTAINED_MASK[ops]  # [W, 2] components the waiting request would maintain
        fixable = ~self.up[waiting] & ~(self.failed[waiting] & ~covered).any(axis=1)
        gain = c.beta * blame[waiting] * fixable
        if not c.charge_unserved:
            gain = gain - c.alpha * self._costs[ops]
        charge[self.served] = gain.mean()
        return charge

    def _write_obs(self) -> None:
        """Refresh the dynamic columns of :attr:`obs` (sensor noise is drawn here)."""
        c = self.config
        obs = self.obs
        reading = self.rul * self._inv_nominal
        if c.sensor_noise:
            reading += c.sensor_noise * self.rng.standard_normal(reading.shape)
        obs[:, 0:2] = reading
        obs[:, 2:4] = self.failed
        obs[:, 6] = self.up
        obs[:, 7] = self.usable
        obs[:, 8] = self.t / c.episode_length

    # ------------------------------------------------------------- interface
    @property
    def edge_index(self) -> np.ndarray:
        """``[2, E]`` network graph (both directions) for GCN critics and commMAAC."""
        return network_edge_index(self.config)

    @property
    def dependency_edges(self) -> np.ndarray:
        """``[2, D]``: row 0 an asset, row 1 the asset it depends on."""
        return self.graphs.dependency_edges

    @property
    def service_assets(self) -> np.ndarray:
        """Assets whose usability defines availability."""
        return self._service

    def global_state(self) -> np.ndarray:
        """A copy of all assets' observations, ``[N, F]``."""
        return self.obs.copy()
