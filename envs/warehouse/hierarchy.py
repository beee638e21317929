"""The HSNAC / SNAC decision process over :class:`~envs.warehouse.core.WarehouseCore` (thesis 4.5), in numpy.

This is the MDP that ``rllib_ext.warehouse`` trains: the RLlib ``MultiAgentEnv``
there only forwards to :class:`WarehouseHierarchy`, so the trained env can be
tested and benchmarked without Ray. The dict API is RLlib's multi-agent one
(``reset(seed=..., options=...) -> (obs, infos)``; ``step(actions) -> (obs,
rewards, terminateds, truncateds, infos)`` with an ``"__all__"`` key in the
two done dicts); :class:`HierarchyParallelEnv` is the PettingZoo view of it.

=====================  ======================================================
Agents                 workers ``agv_i``, ``picker_j``; with ``hierarchy:
                       hsnac`` also one manager head per worker,
                       ``mgr_agv_i`` / ``mgr_picker_j`` (all served by one
                       shared manager network when trained)
Time scales            an agent is in the observation dict exactly when it
                       must act. HSNAC: when some workers need a target, the
                       first env step shows the manager heads of *those*
                       workers; their sectors returned, the next env step
                       shows those workers, whose masks are cut to their
                       sectors; their targets start the next warehouse step.
                       SNAC: deciding workers only. Warehouse steps in which
                       nobody needs a decision are simulated inside one env
                       step (rewards are summed)
Actions                AGV ``Discrete(|L|)``, picker ``Discrete(|L_i|)``: a
                       target location id (own location = wait); manager
                       head ``Discrete(S)``: a sector. Every agent in the last
                       observation dict must act; actions of other known
                       agents are ignored; an out-of-range or non-integer
                       action, a missing one or an unknown agent id raises
                       ``ValueError`` naming the agent
Observations           ``Dict(observations=Box[F], action_mask=Box int8[A],
                       distance=Box[A])`` for workers (``distance``: shortest
                       path from the worker to every action, normalised);
                       ``Dict(observations=Box[G], worker=Box[W] one-hot,
                       action_mask=Box int8[S])`` for manager heads (feature
                       layouts: :mod:`envs.warehouse.features`). With
                       ``action_features``: ``action_features [A, 8]``
                       (workers) and ``sector_features [S, 18]`` (managers);
                       with ``smdp_discount``: ``elapsed [1]``, the warehouse
                       steps since the agent's previous observation. With
                       ``target_layout: legal`` a worker's entries are over
                       ``L`` slots instead of ``A`` targets (``targets [L]``
                       int64 location ids, ``action_mask [L]`` = slot holds a
                       legal target, ``distance [L]``, ``action_features [L,
                       8]``; padding is 0) and its action is a slot index,
                       ``Discrete(L)``; a padding slot raises ``ValueError``
Rewards                worker: its own eq. 4.3-4.4 rewards (+ ``reward_offset``
                       per warehouse step), summed over the warehouse steps
                       of the env step; given to every worker at every env
                       step that advances the warehouse (a learner adds the
                       rewards of agents without an observation to their
                       pending action, as RLlib does); manager head ``i``:
                       the sum over all workers (``manager_reward: sum``) or
                       worker ``i``'s. A manager env step gives no rewards
Start state            as the core (the episode seed is drawn from the
                       generator seeded by ``reset(seed=...)``, or given as
                       ``options={"episode_seed": s}``)
Episode end            as the core; at the end every agent gets a final
                       observation, ``terminateds``/``truncateds`` for every
                       agent and ``"__all__"``; ``infos["agv_0"]`` holds the
                       episode's :data:`EPISODE_METRICS`
Arguments              :class:`~envs.warehouse.core.WarehouseConfig` and
                       :class:`HierarchyConfig`
Version history        v0: moved from ``rllib_ext/warehouse/env.py`` (same
                       observations, rewards and infos)
=====================  ======================================================

Masks (thesis 4.5.2; exactly the core's :meth:`WarehouseCore.action_masks`
intersected with the assigned sector): AGV = open order-lines of its order,
the stations once complete, its own location; picker = the AGVs' current and
target item locations and its own location. **Fallback**: when the assigned
sector holds none of the worker's legal targets (possible only with
``mask_manager: false``), the worker gets its whole-warehouse legal mask and
its info carries ``sector_fallback: True``. With ``mask_manager: true`` (the
default) a manager head may only choose sectors holding a legal target, so the
fallback never fires. A worker's mask therefore always has a legal action.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Literal

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from envs.common.config import from_mapping, require
from envs.warehouse.core import WarehouseConfig, WarehouseCore
from envs.warehouse.features import ACTION_FEATURES, SECTOR_FEATURES, WarehouseFeatures

MANAGER_PREFIX = "mgr_"
#: Per-episode metrics put in the last info of ``agv_0`` (Table 4.1 columns and extras).
EPISODE_METRICS = (
    "agv_pick_rate",
    "picker_pick_rate",
    "agv_distance_m",
    "picker_distance_m",
    "agv_idle_s",
    "picker_idle_s",
    "episode_time_s",
    "orders_delivered",
    "completed",
    "warehouse_steps",
    "sector_fallbacks",
)


def agent_type(agent_id: str) -> str:
    """``manager``, ``agv`` or ``picker``: the kind of ``agent_id`` (one shared network per kind)."""
    if agent_id.startswith(MANAGER_PREFIX):
        return "manager"
    return "agv" if agent_id.startswith("agv_") else "picker"


@dataclass(frozen=True)
class HierarchyConfig:
    """How the warehouse is cut into decisions (the env half of a warehouse ``model`` section)."""

    hierarchy: Literal["hsnac", "snac"] = "hsnac"
    """``hsnac``: a manager head assigns each worker that needs a target a sector, then the
    worker picks a target inside it (thesis 4.5.2). ``snac``: workers only, over the whole warehouse."""
    mask_manager: bool = True
    """A manager head may only assign a sector holding at least one of its worker's legal
    targets (its own location always counts). Off: any sector, with the documented fallback."""
    manager_reward: Literal["sum", "worker"] = "sum"
    """Reward of manager head ``i``: the sum of all workers' rewards, or worker ``i``'s own."""
    smdp_discount: bool = False
    """Add ``elapsed`` (warehouse steps since the agent's previous observation) to every
    observation, for a learner that discounts ``gamma ** elapsed`` per decision."""
    action_features: bool = False
    """Add per-target ``action_features`` to worker and ``sector_features`` to manager observations."""
    reward_offset: float = 0.0
    """Added to every worker's reward in every warehouse step (0 = thesis eq. 4.3-4.4)."""
    target_layout: Literal["dense", "legal"] = "dense"
    """How a worker's targets are laid out. ``dense``: one entry per location (``action_mask``,
    ``distance``, ``action_features`` over all ``A`` targets; the action is a location id).
    ``legal``: one slot per legal target, ``L`` slots (``L`` = max(order lines, packing stations)
    + 1 for AGVs, 2 x AGVs + 1 for pickers, capped at ``A``): ``targets`` holds the location ids in
    increasing order, padded slots have ``action_mask`` 0, and the action is a slot index. The
    same decision process; at the thesis preset 33 slots for a picker and 13 for an AGV (1,276 and 1,284 targets)."""
    distance_scale_m: float = 0.0
    """What the distances in the observations (``distance``, the per-target features, the AGVs' remaining
    walks) are divided by. ``0``: the layout's largest shortest path, so they lie in [0, 1] on every layout.
    A length in metres: that length, the same on every layout, so a feature keeps its meaning (metres to
    walk) when a layout-free policy is run on another warehouse."""

    def __post_init__(self) -> None:
        require(self.hierarchy in ("hsnac", "snac"), "hierarchy", self.hierarchy, "is not 'hsnac' or 'snac'")
        require(
            self.target_layout in ("dense", "legal"), "target_layout", self.target_layout, "is not 'dense' or 'legal'"
        )
        require(
            self.manager_reward in ("sum", "worker"), "manager_reward", self.manager_reward, "is not 'sum' or 'worker'"
        )
        require(
            isinstance(self.distance_scale_m, (int, float))
            and not isinstance(self.distance_scale_m, bool)
            and math.isfinite(self.distance_scale_m)
            and 0 <= self.distance_scale_m <= 1e5,
            "distance_scale_m",
            self.distance_scale_m,
            "must be 0 (the layout's largest shortest path) or a length in metres up to 100000",
        )
        for name in ("mask_manager", "smdp_discount", "action_features"):
            require(isinstance(getattr(self, name), bool), name, getattr(self, name), "must be true or false")
        require(
            isinstance(self.reward_offset, (int, float))
            and math.isfinite(self.reward_offset)
            and abs(self.reward_offset) < 1e3,
            "reward_offset",
            self.reward_offset,
            "must be a finite number of magnitude < 1000",
        )

    @property
    def hierarchical(self) -> bool:
        return self.hierarchy == "hsnac"


class WarehouseHierarchy:
    """HSNAC / SNAC decision points over :class:`WarehouseCore`; see the module docstring for the protocol."""

    def __init__(self, warehouse: WarehouseConfig | None = None, config: HierarchyConfig | None = None):
        self.warehouse = warehouse or WarehouseConfig()
        self.config = config or HierarchyConfig()
        self.hierarchical = self.config.hierarchical
        self.core = core = WarehouseCore(self.warehouse)
        self.features = f = WarehouseFeatures(core, distance_scale_m=self.config.distance_scale_m)
        self.workers = list(core.worker_names)
        self.managers = [MANAGER_PREFIX + w for w in self.workers] if self.hierarchical else []
        self.possible_agents = self.managers + self.workers
        self.agents = list(self.possible_agents)
        self.S = f.S
        self.observation_spaces, self.action_spaces = self._build_spaces()
        self._index = {a: i for i, a in enumerate(self.workers)} | {m: i for i, m in enumerate(self.managers)}
        self._num_actions = {a: int(sp.n) for a, sp in self.action_spaces.items()}
        self._seed_rng = np.random.default_rng()
        self._last_seen = dict.fromkeys(self.possible_agents, 0)
        self.sectors = np.full(core.W, -1, dtype=np.int64)
        self.pending: np.ndarray = np.zeros(0, dtype=np.int64)
        """Indices of the workers whose decision is under way (their heads or they are in the obs dict)."""
        self.phase = "manager"
        self._cache: dict[str, Any] | None = None
        self._slot_targets: dict[int, np.ndarray] = {}
        """``target_layout: legal``: per worker in the last observation dict, its slots' location ids."""
        self.warehouse_steps = 0
        self.fallbacks = 0
        self.total_warehouse_steps = 0
        """Warehouse steps simulated by this env since it was built (throughput accounting)."""

    @property
    def legal_layout(self) -> bool:
        return self.config.target_layout == "legal"

    def num_slots(self, i: int) -> int:
        """Worker ``i``'s action count: its targets ``A`` (dense), or the most legal targets it can have (legal)."""
        core = self.core
        A = int(core.max_target[i])
        if not self.legal_layout:
            return A
        bound = max(core.M, int(core.layout.stations.size)) + 1 if core.is_agv[i] else 2 * core.V + 1
        return min(bound, A)

    def _build_spaces(self) -> tuple[dict[str, spaces.Dict], dict[str, spaces.Discrete]]:
        core, f, cfg = self.core, self.features, self.config
        obs_spaces: dict[str, spaces.Dict] = {}
        act_spaces: dict[str, spaces.Discrete] = {}
        for i, w in enumerate(self.workers):
            A = int(core.max_target[i])
            n = self.num_slots(i)
            dim = f.agv_dim if core.is_agv[i] else f.picker_dim
            parts = {"observations": spaces.Box(-1.0, 2.0, (dim,), np.float32)}
            if self.legal_layout:
                parts["targets"] = spaces.Box(0, A - 1, (n,), np.int64)
            parts |= {
                "action_mask": spaces.Box(0, 1, (n,), np.int8),
                "distance": spaces.Box(0.0, 1.0, (n,), np.float32),
            }
            if cfg.action_features:
                parts["action_features"] = spaces.Box(0.0, float(max(core.W, 1)), (n, ACTION_FEATURES), np.float32)
            obs_spaces[w] = spaces.Dict(parts)
            act_spaces[w] = spaces.Discrete(n)
        manager = {
            "observations": spaces.Box(-1.0, 2.0, (f.global_dim,), np.float32),
            "worker": spaces.Box(0.0, 1.0, (core.W,), np.float32),
            "action_mask": spaces.Box(0, 1, (self.S,), np.int8),
        }
        if cfg.action_features:
            manager["sector_features"] = spaces.Box(
                0.0, float(max(core.W, core.n_locations)), (self.S, SECTOR_FEATURES), np.float32
            )
        manager_space = spaces.Dict(manager)
        for m in self.managers:
            obs_spaces[m] = manager_space
            act_spaces[m] = spaces.Discrete(self.S)
        if cfg.smdp_discount:
            elapsed = spaces.Box(0.0, float(self.warehouse.max_steps), (1,), np.float32)
            obs_spaces = {a: spaces.Dict({**sp.spaces, "elapsed": elapsed}) for a, sp in obs_spaces.items()}
        return obs_spaces, act_spaces

    # ------------------------------------------------------------------ api
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """New episode; ``options={"episode_seed": s}`` fixes the core's seed (the heuristics' seeds)."""
        if seed is not None:
            self._seed_rng = np.random.default_rng(seed)
        episode_seed = (options or {}).get("episode_seed")
        if episode_seed is None:
            episode_seed = int(self._seed_rng.integers(2**31))
        self.core.reset(int(episode_seed))
        self.agents = list(self.possible_agents)
        self.warehouse_steps = 0
        self.fallbacks = 0
        self.sectors[:] = -1
        self.pending = np.flatnonzero(self.core.needs_decision())
        self._last_seen = dict.fromkeys(self.possible_agents, 0)
        return self._stamp(*self._decision_obs())

    def step(self, action_dict: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("the episode is over; call reset()")
        if self.phase == "manager":
            obs, *rest = self._manager_step(action_dict)
        else:
            obs, *rest = self._worker_step(action_dict)
        self._stamp(obs)
        return (obs, *rest)

    def legal_masks(self) -> list[np.ndarray]:
        """Per worker, the core's bool action mask (AGVs over ``L``, pickers over ``L_i``)."""
        agv, picker = self.core.action_masks()
        return list(agv) + list(picker)

    # ------------------------------------------------------------ protocol
    def _stamp(self, obs, *rest):
        """With ``smdp_discount``: each observation's ``elapsed`` = warehouse steps since the agent's last one."""
        if self.config.smdp_discount:
            t = self.core.t
            for agent, o in obs.items():
                o["elapsed"] = np.array([t - self._last_seen[agent]], dtype=np.float32)
                self._last_seen[agent] = t
        return (obs, *rest) if rest else obs

    def _chosen(self, action_dict: dict[str, Any], names: list[str]) -> list[int]:
        """The actions of the pending workers' ``names`` (heads or workers), checked; ValueError naming the agent."""
        for agent in action_dict:
            if agent not in self._index:
                raise ValueError(f"actions: {agent!r} is not an agent of this env")
        out = []
        for i in self.pending:
            name = names[i]
            if name not in action_dict:
                raise ValueError(f"actions: {name!r} is in the observation dict but has no action")
            value = action_dict[name]
            if type(value) is int or isinstance(value, np.integer):  # the common case, without an array
                a = int(value)
            else:
                value = np.asarray(value)
                if value.shape != () or not np.issubdtype(value.dtype, np.integer):
                    raise ValueError(f"{name}: action {action_dict[name]!r} is not an integer")
                a = int(value)
            n = self._num_actions[name]
            if not 0 <= a < n:
                raise ValueError(f"{name}: action {a} is outside Discrete({n})")
            out.append(a)
        return out

    def _decision_obs(self):
        """Observations for the next decision of the workers in ``self.pending``."""
        if self.hierarchical:
            self.phase = "manager"
            return self._manager_obs(), {}
        self.phase = "worker"
        return self._worker_obs(None)

    def _manager_step(self, action_dict):
        self._apply_manager(self._decode(action_dict))
        obs, infos = self._worker_obs(self.sectors)
        return obs, {}, {"__all__": False}, {"__all__": False}, infos

    def _decode(self, action_dict) -> np.ndarray:
        """The pending workers' decisions in ``action_dict``, checked (ValueError naming the agent; nothing
        changes): their heads' sectors in the manager phase, their target location ids in the worker phase
        (the ``[W]`` array the core steps with, ``-1`` for the others)."""
        if self.phase == "manager":
            return np.asarray(self._chosen(action_dict, self.managers), dtype=np.int64)
        core = self.core
        targets = np.full(core.W, -1, dtype=np.int64)
        chosen = self._chosen(action_dict, self.workers)
        if self.legal_layout:  # slot -> location id
            for k, (i, a) in enumerate(zip(self.pending.tolist(), chosen)):
                slots = self._slot_targets[i]
                if a >= slots.size:
                    raise ValueError(
                        f"{self.workers[i]}: action {a} is a padding slot (this observation has "
                        f"{slots.size} legal targets, slots 0..{slots.size - 1})"
                    )
                chosen[k] = int(slots[a])
        targets[self.pending] = chosen
        return targets

    def _apply_manager(self, sectors: np.ndarray) -> None:
        """The state half of a manager env step: record the heads' decoded sectors (:meth:`_decode`)."""
        self.sectors[self.pending] = sectors
        self.phase = "worker"

    def _worker_step(self, action_dict):
        out_rewards = self._apply_worker(self._decode(action_dict))
        if self.core.done:
            return self._final(out_rewards)
        obs, infos = self._decision_obs()
        return obs, out_rewards, {"__all__": False}, {"__all__": False}, infos

    def _apply_worker(self, targets: np.ndarray) -> dict[str, float]:
        """The state half of a worker env step: step the core with the decoded ``targets``
        (:meth:`_decode`) and past the warehouse steps nobody decides in, and set ``pending`` to the next
        deciders (unless the episode ended). Returns the env step's rewards; the caller builds the
        observations (:meth:`_decision_obs` or :meth:`_final`)."""
        return self._reward_dict(self._advance(targets))

    def _reward_dict(self, rewards: np.ndarray) -> dict[str, float]:
        """The env step's reward dict from the workers' ``[W]`` rewards (managers' as ``manager_reward`` says)."""
        out_rewards = {w: float(rewards[i]) for i, w in enumerate(self.workers)}
        if self.hierarchical:
            total = float(rewards.sum())
            for i, m in enumerate(self.managers):
                out_rewards[m] = total if self.config.manager_reward == "sum" else float(rewards[i])
        return out_rewards

    def _advance(self, targets: np.ndarray) -> np.ndarray:
        """:meth:`_apply_worker` with the rewards as the ``[W]`` workers' array (float64)."""
        core = self.core
        offset = self.config.reward_offset
        rewards = core.step(targets).astype(np.float64) + offset
        self.warehouse_steps += 1
        self.total_warehouse_steps += 1
        # Skip warehouse steps in which nobody has to decide (macro-actions in flight).
        while not core.done and not core.needs_decision().any():
            rewards += core.step(np.full(core.W, -1, dtype=np.int64)) + offset
            self.warehouse_steps += 1
            self.total_warehouse_steps += 1
        if not core.done:
            self.pending = np.flatnonzero(core.needs_decision())
        return rewards

    def _final(self, rewards):
        core = self.core
        self.pending = np.flatnonzero(core.needs_decision())
        obs: dict[str, Any] = {}
        if self.hierarchical:
            obs.update(self._manager_obs(np.arange(core.W)))
        self.sectors[:] = -1
        worker_obs, _ = self._worker_obs(None, np.arange(core.W), count=False)
        obs.update(worker_obs)
        term, trunc = bool(core.terminated), bool(core.truncated)
        terminateds = dict.fromkeys(obs, term) | {"__all__": term}
        truncateds = dict.fromkeys(obs, trunc) | {"__all__": trunc}
        metrics = core.metrics()
        metrics["warehouse_steps"] = float(self.warehouse_steps)
        metrics["sector_fallbacks"] = float(self.fallbacks)
        infos = {self.workers[0]: {k: metrics[k] for k in EPISODE_METRICS}}
        self.agents = []
        return obs, rewards, terminateds, truncateds, infos

    # ---------------------------------------------------------- observation
    def _point(self, which: np.ndarray) -> dict[str, Any]:
        """The shared pieces of this decision point (features, masks; per-target features of ``which``).

        The core does not move between a manager step and the worker step that
        follows it, so both phases of one decision point read one cache, keyed
        by the core's episode and time (it is rebuilt whenever the core has
        stepped or reset, from here or from outside).
        """
        point = self._cache
        key = (self.core.episode, self.core.t)
        if point is None or point["key"] != key:
            f = self.features
            agv, picker = self.core.action_masks()
            masks = list(agv) + list(picker)  # rows of the two arrays: views, not copies
            point = self._cache = {
                "key": key,
                "c": f.common(),
                "masks": masks,
                "by_type": (agv, picker),
                "legal": {},  # worker -> flatnonzero(masks[worker]), filled on demand
                "feats": {},
            }
        if self.config.action_features:
            missing = [i for i in np.asarray(which).tolist() if i not in point["feats"]]
            if missing and self.legal_layout:  # rows at each worker's legal targets only
                legal = self._legal_targets(point, missing)
                rows = self.features.action_features_pairs(
                    point["c"],
                    np.repeat(missing, [legal[i].size for i in missing]),
                    np.concatenate([legal[i] for i in missing]),
                )
                point["feats"].update(zip(missing, np.split(rows, np.cumsum([legal[i].size for i in missing])[:-1])))
            elif missing:
                point["feats"].update(self.features.action_features_many(point["c"], np.asarray(missing)))
        return point

    def _legal_targets(self, point: dict[str, Any], which) -> dict[int, np.ndarray]:
        """``flatnonzero`` of the legal mask of every worker in ``which`` (cached in the point), one
        ``nonzero`` per worker type."""
        known = point["legal"]
        missing = np.asarray([i for i in np.asarray(which).tolist() if i not in known], dtype=np.int64)
        V = self.core.V
        for is_agv, legal_2d in zip((True, False), point["by_type"]):
            w = missing[missing < V] if is_agv else missing[missing >= V]
            if not w.size:
                continue
            rows, targets = np.nonzero(legal_2d[w if is_agv else w - V])
            counts = np.bincount(rows, minlength=w.size)
            known.update(zip(w.tolist(), np.split(targets, np.cumsum(counts)[:-1])))
        return known

    def _manager_obs(self, which: np.ndarray | None = None):
        f = self.features
        which = self.pending if which is None else which
        point = self._point(which)
        c, masks = point["c"], point["masks"]
        deciding = np.zeros(self.core.W, dtype=bool)
        deciding[self.pending] = True
        g = f.global_obs(c, deciding)
        legal = self._legal_targets(point, which)
        if self.config.action_features:
            sector_feats = f.sector_features_many(point["feats"], masks, which, compact=self.legal_layout, legal=legal)
        idx = np.asarray(which, dtype=np.int64)
        n = idx.size
        onehots = np.zeros((n, self.core.W), dtype=np.float32)
        onehots[np.arange(n), idx] = 1.0
        if self.config.mask_manager:  # a sector is allowed where the worker has a legal target
            per = [legal[i] for i in idx.tolist()]
            rows = np.repeat(np.arange(n), [t.size for t in per])
            held = np.bincount(rows * self.S + f.sector[np.concatenate(per)], minlength=n * self.S)
            sector_masks = (held.reshape(n, self.S) > 0).astype(np.int8)
        else:
            sector_masks = np.ones((n, self.S), dtype=np.int8)
        out = {}
        for r, i in enumerate(idx.tolist()):
            out[self.managers[i]] = {"observations": g, "worker": onehots[r], "action_mask": sector_masks[r]}
            if self.config.action_features:
                out[self.managers[i]]["sector_features"] = sector_feats[int(i)]
        return out

    def _worker_obs(self, sectors: np.ndarray | None, which: np.ndarray | None = None, count: bool = True):
        which = self.pending if which is None else which
        if self.legal_layout:
            return self._slot_obs_many(sectors, np.asarray(which, dtype=np.int64), count)
        f = self.features
        point = self._point(which)
        c, masks = point["c"], point["masks"]
        obs, infos = {}, {}
        for i in which:
            legal = masks[i]
            sector = None if sectors is None or sectors[i] < 0 else int(sectors[i])
            mask = legal
            fallback = False
            if sector is not None:
                mask = legal & (f.sector[: legal.size] == sector)
                if not mask.any():  # documented fallback: ignore the sector
                    mask, fallback = legal, True
                    self.fallbacks += int(count)
            name = self.workers[i]
            obs[name] = {
                "observations": f.worker_obs(c, int(i), sector),
                "action_mask": mask.astype(np.int8),
                "distance": f.distances(int(i)),
            }
            if self.config.action_features:
                obs[name]["action_features"] = point["feats"][int(i)]  # a row of this point's own array
            infos[name] = {"sector": -1 if sector is None else sector, "sector_fallback": fallback}
        return obs, infos

    def _slot_obs_many(self, sectors: np.ndarray | None, which: np.ndarray, count: bool):
        """``target_layout: legal``: the observations over slots of the workers ``which``, built per worker type
        in array operations (each worker's ``mask`` targets in increasing order, padded; the same entries as the
        dense layout's at those targets, tested). Each worker's entries are rows of its type's arrays."""
        core, f = self.core, self.features
        point = self._point(which)
        c = point["c"]
        V = core.V
        assigned = np.full(which.size, -1, dtype=np.int64) if sectors is None else sectors[which]
        obs, infos = {}, {}
        for is_agv, legal_2d in zip((True, False), point["by_type"]):
            pick = (which < V) if is_agv else (which >= V)
            w = which[pick]
            if not w.size:
                continue
            n, sec = w.size, assigned[pick]
            legal = legal_2d[w if is_agv else w - V]  # [n, A]
            A = legal.shape[1]
            mask = legal & ((sec[:, None] < 0) | (f.sector[None, :A] == sec[:, None]))
            fallback = ~mask.any(axis=1)
            if fallback.any():  # documented fallback: ignore the sector
                mask[fallback] = legal[fallback]
                self.fallbacks += int(count) * int(fallback.sum())
            rows, targets = np.nonzero(mask)  # row-major: each worker's targets in increasing order
            counts = np.bincount(rows, minlength=n)
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            slot = np.arange(rows.size) - starts[rows]
            L = self.num_slots(int(w[0]))
            ids = np.zeros((n, L), dtype=np.int64)
            ids[rows, slot] = targets
            valid = np.zeros((n, L), dtype=np.int8)
            valid[rows, slot] = 1
            distance = np.zeros((n, L), dtype=np.float32)
            distance[rows, slot] = core.dist[core.node[w[rows]], targets] / f.dist_scale
            observations = f.worker_obs_many(c, w, sec)
            if self.config.action_features:
                # each worker's rows at flatnonzero(legal) (the manager step's); the mask is a subset of them
                at = (np.cumsum(legal, axis=1) - 1)[rows, targets]
                pairs = np.concatenate([point["feats"][int(i)] for i in w])
                offset = np.concatenate([[0], np.cumsum(legal.sum(axis=1))[:-1]])
                feats = np.zeros((n, L, ACTION_FEATURES), dtype=np.float32)
                feats[rows, slot] = pairs[offset[rows] + at]
            for r, i in enumerate(w.tolist()):
                name = self.workers[i]
                self._slot_targets[i] = ids[r, : counts[r]].copy()  # what the action decodes against
                obs[name] = {"observations": observations[r], "targets": ids[r], "action_mask": valid[r]}
                obs[name]["distance"] = distance[r]
                if self.config.action_features:
                    obs[name]["action_features"] = feats[r]
                infos[name] = {"sector": int(sec[r]), "sector_fallback": bool(fallback[r])}
        # the dict in the order of ``which`` (as the dense layout builds it)
        return {self.workers[i]: obs[self.workers[i]] for i in which.tolist()}, {
            self.workers[i]: infos[self.workers[i]] for i in which.tolist()
        }


def split_config(config: dict[str, Any]) -> tuple[WarehouseConfig, HierarchyConfig]:
    """Keyword config -> (WarehouseConfig, HierarchyConfig); each key belongs to one of them (checked strictly)."""
    hierarchy_keys = {f.name for f in fields(HierarchyConfig)}
    warehouse = from_mapping(WarehouseConfig, {k: v for k, v in config.items() if k not in hierarchy_keys})
    hierarchy = from_mapping(HierarchyConfig, {k: v for k, v in config.items() if k in hierarchy_keys})
    return warehouse, hierarchy


def make_hierarchy(**config: Any) -> WarehouseHierarchy:
    """The dict-API view; ``config`` keys are :class:`WarehouseConfig` and :class:`HierarchyConfig` fields."""
    return WarehouseHierarchy(*split_config(config))


class HierarchyParallelEnv(ParallelEnv):
    """PettingZoo ``ParallelEnv`` over :class:`WarehouseHierarchy`.

    PettingZoo's parallel API has no place for agents that are alive but not
    acting: ``parallel_api_test`` samples an action for every agent in
    ``env.agents`` from ``obs[agent]`` and requires ``agents`` to shrink only
    by termination. So here every agent stays in ``agents`` (and in every
    dict) until the episode ends, and an agent that is not deciding gets a
    placeholder observation: zeros, with an all-zero ``action_mask``, and
    ``infos[agent]["deciding"] == False``; its action is ignored and may be
    left out. Deciding agents get exactly the view's observation and info
    (plus ``deciding: True``); rewards missing from the view's dict are 0.
    The view itself (what RLlib trains) shows only the deciding agents.
    """

    metadata = {"name": "warehouse_hierarchy_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(self, view: WarehouseHierarchy | None = None, render_mode: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: {render_mode!r} is not None or 'rgb_array'")
        self.view = view or WarehouseHierarchy()
        self.render_mode = render_mode
        self.possible_agents = list(self.view.possible_agents)
        self.agents: list[str] = []
        self._blank = {
            a: {k: np.zeros(sp.shape, sp.dtype) for k, sp in self.view.observation_spaces[a].spaces.items()}
            for a in self.possible_agents
        }

    # PettingZoo wants the same space object on every call: the view builds them once.
    def observation_space(self, agent: str) -> spaces.Dict:
        return self.view.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self.view.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.view.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents)
        return self._fill_obs(obs), self._fill_infos(obs, infos)

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("the episode is over; call reset()")
        live = set(self.agents)
        unknown = [a for a in actions if a not in live]
        if unknown:
            raise ValueError(f"actions: {unknown[0]!r} is not a live agent of this env")
        obs, rewards, terms, truncs, infos = self.view.step(actions)
        names = self.agents
        out_rewards = {a: float(rewards.get(a, 0.0)) for a in names}
        terminations = {a: bool(terms.get(a, terms["__all__"])) for a in names}
        truncations = {a: bool(truncs.get(a, truncs["__all__"])) for a in names}
        out_obs, out_infos = self._fill_obs(obs), self._fill_infos(obs, infos)
        if terms["__all__"] or truncs["__all__"]:
            self.agents = []
        return out_obs, out_rewards, terminations, truncations, out_infos

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from envs.warehouse.render import render_rgb

        return render_rgb(self.view.core)

    def close(self) -> None:
        pass

    def _fill_obs(self, obs):
        return {a: obs[a] if a in obs else {k: v.copy() for k, v in self._blank[a].items()} for a in self.agents}

    def _fill_infos(self, obs, infos):
        return {a: {**infos.get(a, {}), "deciding": a in obs and not self.view.core.done} for a in self.agents}


def hierarchy_parallel_env(render_mode: str | None = None, **config: Any) -> HierarchyParallelEnv:
    """The PettingZoo view of the HSNAC / SNAC process; ``config`` as :func:`make_hierarchy`."""
    return HierarchyParallelEnv(make_hierarchy(**config), render_mode=render_mode)
