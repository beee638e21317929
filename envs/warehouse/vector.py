"""K copies of the HSNAC / SNAC warehouse view stepped in lockstep, their observations built for all copies at once.

=============  ==============================================================
Copies         ``num_envs`` independent :class:`~envs.warehouse.hierarchy.WarehouseHierarchy`
               views of one config (each its own core, seeds and agents)
Dict API       per copy exactly the view's dict API: :meth:`step` takes one
               action dict per copy and returns one ``(obs, rewards,
               terminateds, truncateds, infos)`` per copy, the tuple that
               copy's own ``step`` would return; :meth:`reset` starts one
               copy's next episode (a finished copy is NOT reset by
               :meth:`step`: the caller decides when)
Array API      :meth:`reset_arrays` / :meth:`step_arrays` (``target_layout:
               legal`` only): the agents that act next in every copy as one
               :class:`DecisionBatch` (per agent kind, each observation entry
               stacked over the (copy, worker) requests), actions as one
               integer array over those requests, rewards as ``[K, W]``; a
               copy whose episode ends is reset in the same call (its last
               step in ``finals``). No Python object per agent, except the
               ``elapsed`` stamps of ``smdp_discount``. :meth:`batch_obs`
               turns a copy's rows back into its view's dicts (how the two
               are tested equal). One vector view is stepped through one API
Lockstep       every copy acts at every call; HSNAC copies alternate manager
               and worker env steps, so all running copies are in the same
               phase (a copy reset between calls starts in the manager phase,
               where the others are after their worker step)
Batched        with ``target_layout: legal``, the decision points of all copies
               (their masks, per-target and per-sector features, global and
               worker observations) are built in one pass of array operations
               over every (copy, deciding worker) pair and every (pair, legal
               target); the per-copy view builds the same numbers copy by copy
               (tested equal, entry for entry). With ``target_layout: dense``
               each copy builds its own. The cores step copy by copy; episode
               ends and resets use the per-copy code
Errors         every copy's actions are checked before any copy moves; a bad
               one raises ``ValueError`` naming the copy and the agent, and
               no copy changes
=============  ==============================================================

Pure numpy, no Ray.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from envs.warehouse.core import WarehouseConfig
from envs.warehouse.features import ACTION_FEATURES, core_state, reduce_by_sector
from envs.warehouse.hierarchy import HierarchyConfig, WarehouseHierarchy

_F32 = np.float32


@dataclass
class DecisionBatch:
    """The agents of every copy that act next, as arrays (:meth:`WarehouseVectorHierarchy.step_arrays`).

    Request ``r`` is worker ``worker[r]`` of copy ``copy[r]`` (its manager head in the manager phase); the
    requests run copy by copy, each copy's in the order its view lists them. ``kinds`` maps each agent kind
    in this phase (``manager``; or ``agv`` and ``picker``) to ``rows`` (its requests, increasing) and
    ``obs`` (each observation entry of the view, stacked over those rows: ``observations``, ``worker``,
    ``action_mask``, ... and ``elapsed`` with ``smdp_discount``). The actions of the next
    :meth:`~WarehouseVectorHierarchy.step_arrays` are one integer per request, as the view's action of that
    agent (a sector, or a slot).
    """

    phase: str
    copy: np.ndarray
    worker: np.ndarray
    kinds: dict[str, dict[str, Any]]
    rewards: np.ndarray
    """``[K, W]`` float64: each copy's workers' rewards from the env step that made this batch (the view's
    worker rewards; a manager head's is their sum or its worker's, ``manager_reward``); zeros after a
    manager step."""
    finals: dict[int, tuple] = field(default_factory=dict)
    """Copy -> the view's last ``(obs, rewards, terminateds, truncateds, infos)`` of the episode that ended in
    this env step; that copy was then reset (its next episode's agents are in this batch)."""

    @property
    def size(self) -> int:
        return int(self.copy.size)


class WarehouseVectorHierarchy:
    """``num_envs`` warehouse views in lockstep: per-copy dicts (:meth:`step`) or arrays (:meth:`step_arrays`)."""

    def __init__(
        self,
        warehouse: WarehouseConfig | None,
        config: HierarchyConfig | None,
        num_envs: int,
        views: list[WarehouseHierarchy] | None = None,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs: {num_envs!r} must be an integer >= 1")
        self.num_envs = int(num_envs)
        self.envs = views if views is not None else [WarehouseHierarchy(warehouse, config) for _ in range(num_envs)]
        e = self.envs[0]
        self.config, self.hierarchical = e.config, e.hierarchical
        self.batched = e.legal_layout
        """Observations built for all copies at once (``target_layout: legal``); else copy by copy."""
        core, f = e.core, e.features
        self.core, self.features = core, f  # the first copy's: the layout and tables every copy shares
        self.V, self.P, self.W, self.S = core.V, core.P, core.W, f.S
        self.dist, self.sector, self.scale = core.dist, f.sector, f.dist_scale
        self.agv_slots = e.num_slots(0) if self.V else 0
        self.picker_slots = e.num_slots(self.V) if self.P else 0
        self._point: tuple[tuple, dict[str, Any]] | None = None
        self._batch: DecisionBatch | None = None
        self._mode: str | None = None

    @classmethod
    def of(cls, views: list[WarehouseHierarchy]) -> WarehouseVectorHierarchy:
        """A vector view over existing views (their state, seeds and episodes stay theirs): all of one
        warehouse and one hierarchy config, else ``ValueError``."""
        if not views:
            raise ValueError("views: need at least one WarehouseHierarchy")
        first = views[0]
        for k, v in enumerate(views):
            if v.warehouse != first.warehouse or v.config != first.config:
                raise ValueError(f"views[{k}]: its warehouse or hierarchy config differs from views[0]'s")
        return cls(first.warehouse, first.config, len(views), views=list(views))

    # ------------------------------------------------------------------ api
    @property
    def total_warehouse_steps(self) -> int:
        """Warehouse steps simulated by all copies since they were built."""
        return sum(e.total_warehouse_steps for e in self.envs)

    def _enter(self, mode: str) -> None:
        if self._mode not in (None, mode):
            raise RuntimeError(f"this vector view is stepped with {self._mode}(): start {mode}() with its reset")
        self._mode = mode

    def reset(self, k: int, *, seed: int | None = None, options: dict | None = None):
        """Copy ``k``'s next episode (dict API): its view's ``reset`` (``(obs, infos)``)."""
        self._enter("step")
        return self.envs[k].reset(seed=seed, options=options)

    def step(self, actions: list[dict[str, Any]]) -> list[tuple]:
        """One env step of every copy; ``actions[k]`` is copy ``k``'s action dict (see the module table)."""
        self._enter("step")
        if len(actions) != self.num_envs:
            raise ValueError(f"actions: expected {self.num_envs} action dicts (one per copy), got {len(actions)}")
        decoded = []
        for k, (env, a) in enumerate(zip(self.envs, actions)):
            if not env.agents:
                raise RuntimeError(f"copy {k}: the episode is over; call reset({k})")
            try:
                d = env._decode(a)
                if env.phase == "worker" and env.core.config.enforce_masks:
                    env.core.validate_targets(d)
            except ValueError as err:
                raise ValueError(f"copy {k}: {err}") from None
            decoded.append(d)
        results: list[Any] = [None] * self.num_envs
        rewards: dict[int, dict[str, float]] = {}
        manager_phase: list[int] = []  # copies whose next observations are for heads
        worker_phase: list[int] = []  # ... and for workers
        for k, (env, d) in enumerate(zip(self.envs, decoded)):
            if env.phase == "manager":
                env._apply_manager(d)
                rewards[k] = {}
                worker_phase.append(k)
                continue
            r = env._apply_worker(d)
            if env.core.done:
                results[k] = env._stamp(*env._final(r))
                continue
            rewards[k] = r
            (manager_phase if self.hierarchical else worker_phase).append(k)
        for ks, phase in ((manager_phase, "manager"), (worker_phase, "worker")):
            if not ks:
                continue
            if self.batched:
                built = self._as_dicts(ks, self._build(ks, phase))
            else:
                built = [self._view_obs(self.envs[k], phase) for k in ks]
            for k, (obs, infos) in zip(ks, built):
                results[k] = self.envs[k]._stamp(obs, rewards[k], {"__all__": False}, {"__all__": False}, infos)
        return results

    def reset_arrays(self, seeds: list[int | None] | None = None) -> DecisionBatch:
        """Every copy's next episode (array API; copy ``k`` reseeded with ``seeds[k]`` as the view's
        ``reset(seed=...)``, ``None``: its episode-seed stream goes on); the first agents to act."""
        self._enter("step_arrays")
        if not self.batched:
            raise ValueError("target_layout: the array API needs 'legal' (slots); 'dense' has only the dict API")
        seeds = [None] * self.num_envs if seeds is None else list(seeds)
        if len(seeds) != self.num_envs:
            raise ValueError(f"seeds: expected {self.num_envs} (one per copy), got {len(seeds)}")
        for env, seed in zip(self.envs, seeds):
            env.reset(seed=seed)
        phase = "manager" if self.hierarchical else "worker"
        ks = list(range(self.num_envs))
        self._batch = self._batch_of(self._build(ks, phase), np.zeros((self.num_envs, self.W)), {})
        return self._batch

    def step_arrays(self, actions) -> DecisionBatch:
        """One env step of every copy: ``actions[r]`` is request ``r``'s action in the last batch (a sector in
        the manager phase, a slot in the worker phase). A copy whose episode ends is reset at once (its
        last step is in the new batch's ``finals``). A bad action raises ``ValueError`` naming the copy and
        the agent, and no copy moves."""
        self._enter("step_arrays")
        b = self._batch
        if b is None:
            raise RuntimeError("call reset_arrays() before step_arrays()")
        a = np.asarray(actions)
        if a.shape != (b.size,) or (b.size and not np.issubdtype(a.dtype, np.integer)):
            raise ValueError(
                f"actions: expected {b.size} integers (one per request of the last batch), got "
                f"shape {a.shape} dtype {a.dtype}"
            )
        a = a.astype(np.int64, copy=False)
        if b.phase == "manager":
            bound = np.full(b.size, self.S, dtype=np.int64)
        else:
            bound = np.zeros(b.size, dtype=np.int64)
            for kind in b.kinds.values():
                bound[kind["rows"]] = kind["num_actions"]
        bad = np.flatnonzero((a < 0) | (a >= bound))
        if bad.size:
            r = int(bad[0])
            k, env = int(b.copy[r]), self.envs[int(b.copy[r])]
            name = (env.managers if b.phase == "manager" else env.workers)[int(b.worker[r])]
            what = f"outside 0..{bound[r] - 1}" + ("" if b.phase == "manager" else " (the legal slots it was shown)")
            raise ValueError(f"copy {k}: {name}: action {int(a[r])} is {what}")
        starts = np.searchsorted(b.copy, np.arange(self.num_envs + 1))
        rewards = np.zeros((self.num_envs, self.W), dtype=np.float64)
        finals: dict[int, tuple] = {}
        if b.phase == "manager":
            for k, env in enumerate(self.envs):
                env._apply_manager(a[starts[k] : starts[k + 1]])
            phase = "worker"
        else:
            targets = np.full((self.num_envs, self.W), -1, dtype=np.int64)
            for kind in b.kinds.values():
                rows = kind["rows"]
                targets[b.copy[rows], b.worker[rows]] = kind["slot_targets"][np.arange(rows.size), a[rows]]
            for k, env in enumerate(self.envs):
                rewards[k] = env._advance(targets[k])
                if env.core.done:
                    finals[k] = env._stamp(*env._final(env._reward_dict(rewards[k])))
                    env.reset()
            phase = "manager" if self.hierarchical else "worker"
        self._batch = self._batch_of(self._build(list(range(self.num_envs)), phase), rewards, finals)
        return self._batch

    def batch_obs(self, batch: DecisionBatch, k: int) -> tuple[dict[str, Any], dict[str, Any]]:
        """Copy ``k``'s part of ``batch`` as the view's ``(obs, infos)`` dicts (what its own view shows)."""
        names = self.envs[k].managers if batch.phase == "manager" else self.envs[k].workers
        obs, infos = {}, {}
        for kind in batch.kinds.values():
            rows = kind["rows"]
            for j in np.flatnonzero(batch.copy[rows] == k).tolist():
                name = names[int(batch.worker[rows[j]])]
                obs[name] = {e: v[j] for e, v in kind["obs"].items()}
                if batch.phase == "worker":
                    infos[name] = {"sector": int(kind["sector"][j]), "sector_fallback": bool(kind["fallback"][j])}
        order = [names[int(i)] for i in batch.worker[batch.copy == k].tolist()]
        return {a: obs[a] for a in order}, {a: infos[a] for a in order if a in infos}

    # ---------------------------------------------------------- observation
    def _view_obs(self, env: WarehouseHierarchy, phase: str) -> tuple[dict, dict]:
        """A copy's own builders (``target_layout: dense``)."""
        env.phase = phase
        if phase == "manager":
            return env._manager_obs(), {}
        return env._worker_obs(env.sectors if self.hierarchical else None)

    def _batch_of(self, built: dict[str, Any], rewards: np.ndarray, finals: dict[int, tuple]) -> DecisionBatch:
        """The built arrays as a batch, with each request's ``elapsed`` (``smdp_discount``) stamped as the view's
        ``_stamp`` does."""
        if self.config.smdp_discount:
            for kind in built["kinds"].values():
                rows = kind["rows"]
                elapsed = np.zeros((rows.size, 1), dtype=_F32)
                for j, (c, i) in enumerate(zip(built["copy"][rows].tolist(), built["worker"][rows].tolist())):
                    env = self.envs[c]
                    name = (env.managers if built["phase"] == "manager" else env.workers)[i]
                    t = env.core.t
                    elapsed[j, 0] = t - env._last_seen[name]
                    env._last_seen[name] = t
                kind["obs"]["elapsed"] = elapsed
        return DecisionBatch(built["phase"], built["copy"], built["worker"], built["kinds"], rewards, finals)

    def _as_dicts(self, ks: list[int], built: dict[str, Any]) -> list[tuple[dict, dict]]:
        """:meth:`_build`'s arrays as each copy's ``(obs, infos)``, with what the dict API keeps per copy (the
        slots' location ids its actions decode against)."""
        batch = DecisionBatch(built["phase"], built["copy"], built["worker"], built["kinds"], np.zeros(0))
        if built["phase"] == "worker":
            for kind in built["kinds"].values():
                rows = kind["rows"]
                for j, (c, i) in enumerate(zip(built["copy"][rows].tolist(), built["worker"][rows].tolist())):
                    self.envs[c]._slot_targets[i] = kind["slot_targets"][j, : kind["num_actions"][j]].copy()
        return [self.batch_obs(batch, k) for k in ks]

    def _build(self, ks: list[int], phase: str) -> dict[str, Any]:
        """The next observations of copies ``ks`` in ``phase``, as arrays over their requests."""
        for k in ks:
            self.envs[k].phase = phase
        p = self._points(ks)
        copies = np.asarray(ks, dtype=np.int64)[p["req_c"]]
        kinds = self._manager_arrays(p, len(ks)) if phase == "manager" else self._worker_arrays(p, ks)
        return {"phase": phase, "copy": copies, "worker": p["req_w"], "kinds": kinds}

    def _manager_arrays(self, p: dict[str, Any], nc: int) -> dict[str, dict[str, Any]]:
        n, S, W = p["req_w"].size, self.S, self.W
        deciding = np.zeros((nc, W), dtype=_F32)
        deciding[p["req_c"], p["req_w"]] = 1.0
        g = np.concatenate(
            [p["frac"], p["pos"], p["moving"], p["busy"], p["lines"].reshape(nc, -1), p["complete"], deciding],
            axis=1,
        ).astype(_F32)
        onehots = np.zeros((n, W), dtype=_F32)
        onehots[np.arange(n), p["req_w"]] = 1.0
        key = p["pair_req"] * S + self.sector[p["pair_tgt"]]
        if self.config.mask_manager:
            sector_masks = (np.bincount(key, minlength=n * S).reshape(n, S) > 0).astype(np.int8)
        else:
            sector_masks = np.ones((n, S), dtype=np.int8)
        obs = {"observations": g[p["req_c"]], "worker": onehots, "action_mask": sector_masks}
        if self.config.action_features:
            obs["sector_features"] = reduce_by_sector(key, p["feats"], p["req_w"] < self.V, S)
        return {"manager": {"rows": np.arange(n), "obs": obs}}

    def _worker_arrays(self, p: dict[str, Any], ks: list[int]) -> dict[str, dict[str, Any]]:
        envs = [self.envs[k] for k in ks]
        req_c, req_w = p["req_c"], p["req_w"]
        V = self.V
        if self.hierarchical:
            assigned = np.concatenate([e.sectors[e.pending] for e in envs]).astype(np.int64)
        else:
            assigned = np.full(req_w.size, -1, dtype=np.int64)
        kinds: dict[str, dict[str, Any]] = {}
        for is_agv in (True, False):
            sel = np.flatnonzero((req_w < V) if is_agv else (req_w >= V))
            if not sel.size:
                continue
            legal = p["agv_legal"] if is_agv else p["picker_legal"]  # [n, A] rows of these requests
            n, sec, cc, w = sel.size, assigned[sel], req_c[sel], req_w[sel]
            A = legal.shape[1]
            mask = legal & ((sec[:, None] < 0) | (self.sector[None, :A] == sec[:, None]))
            fallback = ~mask.any(axis=1)
            if fallback.any():  # documented fallback: ignore the sector
                mask[fallback] = legal[fallback]
                for r in np.flatnonzero(fallback).tolist():
                    envs[cc[r]].fallbacks += 1
            rows, targets = np.nonzero(mask)
            counts = np.bincount(rows, minlength=n)
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            slot = np.arange(rows.size) - starts[rows]
            L = self.agv_slots if is_agv else self.picker_slots
            ids = np.zeros((n, L), dtype=np.int64)
            ids[rows, slot] = targets
            valid = np.zeros((n, L), dtype=np.int8)
            valid[rows, slot] = 1
            distance = np.zeros((n, L), dtype=_F32)
            distance[rows, slot] = self.dist[p["node"][cc[rows], w[rows]], targets] / self.scale
            obs = {
                "observations": self.features.worker_obs_rows(
                    w, sec, p["cur"][cc, w], p["lines"][cc], p["complete"][cc], p["pos"][cc], p["moving"][cc]
                ),
                "targets": ids,
                "action_mask": valid,
                "distance": distance,
            }
            if self.config.action_features:
                at = (np.cumsum(legal, axis=1) - 1)[rows, targets]
                feats = np.zeros((n, L, ACTION_FEATURES), dtype=_F32)
                feats[rows, slot] = p["feats"][p["pair_start"][sel][rows] + at]
                obs["action_features"] = feats
            kinds["agv" if is_agv else "picker"] = {
                "rows": sel,
                "obs": obs,
                "slot_targets": ids,
                "num_actions": counts,
                "sector": sec,
                "fallback": fallback,
            }
        return kinds

    def _points(self, ks: list[int]) -> dict[str, Any]:
        """The decision points of copies ``ks`` (their pending workers), in arrays over every copy.

        A manager env step and the worker env step after it read the same point (the cores do not move in
        between), so it is kept, keyed by every copy's (episode, time), and rebuilt when any copy moved.
        """
        envs = [self.envs[k] for k in ks]
        key = tuple(ks) + tuple((e.core.episode, e.core.t) for e in envs)
        if self._point is not None and self._point[0] == key:
            return self._point[1]
        V = self.V
        state = core_state([e.core for e in envs])
        p: dict[str, Any] = self.features.common_many(state)
        p["node"] = state["node"]
        cur, tgt = p["cur"], np.where(state["target"] >= 0, state["target"], p["cur"])
        lines = np.where(state["need"], state["items"], -1)
        nc = len(ks)
        pending = [e.pending for e in envs]
        sizes = np.array([x.size for x in pending], dtype=np.int64)
        req_c = np.repeat(np.arange(nc), sizes)
        req_w = np.concatenate(pending).astype(np.int64) if nc else np.zeros(0, dtype=np.int64)
        p["req_c"], p["req_w"] = req_c, req_w
        p["req_start"] = np.concatenate([[0], np.cumsum(sizes)])
        # Legal masks of the deciding (at-rest) workers: the rows WarehouseCore.action_masks gives them.
        agv, picker = np.flatnonzero(req_w < V), np.flatnonzero(req_w >= V)
        complete = p["complete"] != 0
        agv_legal, picker_legal = self.core.legal_at_rest(cur, tgt, lines, complete, req_c, req_w)
        p["agv_legal"], p["picker_legal"] = agv_legal, picker_legal
        # Every (request, legal target) pair, in request order, each request's targets increasing.
        ar, at = np.nonzero(agv_legal)
        prr, prt = np.nonzero(picker_legal)
        pair_req = np.concatenate([agv[ar], picker[prr]])
        pair_tgt = np.concatenate([at, prt])
        order = np.argsort(pair_req, kind="stable")
        pair_req, pair_tgt = pair_req[order], pair_tgt[order]
        p["pair_req"], p["pair_tgt"] = pair_req, pair_tgt
        per = np.bincount(pair_req, minlength=req_w.size)
        p["pair_start"] = np.concatenate([[0], np.cumsum(per)[:-1]]).astype(np.int64)
        if self.config.action_features:
            p["feats"] = self.features.pair_features(state, p, req_c[pair_req], req_w[pair_req], pair_tgt)
        self._point = (key, p)
        return p
