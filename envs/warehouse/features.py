"""Per-layout static data and the feature builders of the HSNAC / SNAC view (:mod:`envs.warehouse.hierarchy`).

Location ids are fed to the networks as normalised ``(x, y)`` coordinates, so
that nearness is a smooth function of the input (thesis eq. 4.1-4.2 list ids).

=====================  ======================================================
``global_obs``         manager input ``[G]``, ``G = 1 + 4W + 2W + 3VM + V + W``:
                       elapsed fraction, every worker's (current, target) xy,
                       moving and busy flags, every AGV's open lines (xy +
                       valid, ``[V, M, 3]``), order complete flags, which
                       workers are deciding now
``worker_obs``         AGV ``[1 + V + 2 + 3M + 1 + 4W + W + S]`` (own lines
                       only, eq. 4.2), picker ``[1 + P + 2 + 3VM + V + 4W + W
                       + S]`` (every AGV's lines, eq. 4.1): is-AGV, one-hot
                       index, own xy, lines, complete, positions, moving, the
                       assigned sector one-hot (zeros without a manager)
``action_features``    ``[A, ACTION_FEATURES]`` per target (ours, optional)
``sector_features``    ``[S, SECTOR_FEATURES]`` per sector (ours, optional)
``distances``          ``[A]`` shortest path from the worker to every target,
                       divided by the layout's largest one
=====================  ======================================================

Pure numpy; moved unchanged from the RLlib env (the numbers trained on are the same).
"""

from __future__ import annotations

import numpy as np

from envs.warehouse.core import WarehouseCore, open_lines_of, order_complete_of, target_locations_of

#: Per-target features per worker (see :meth:`WarehouseFeatures.action_features`).
ACTION_FEATURES = 8
#: Per-sector features of a manager head (see :meth:`WarehouseFeatures.sector_features`).
SECTOR_FEATURES = 2 + 2 * ACTION_FEATURES


def _agv_columns(d_me, here, open_, station, picker_eta, pickers_there) -> np.ndarray:
    """The 8 AGV action-feature columns (order of :meth:`WarehouseFeatures.action_features`), stacked last;
    the inputs broadcast against each other."""
    cols = np.broadcast_arrays(
        d_me, here * open_, here * (1.0 - open_), open_, station, picker_eta, pickers_there, open_ * picker_eta
    )
    return np.stack(cols, axis=-1)


def _picker_columns(d_me, here, waiting, heading, meet, others_there, requested) -> np.ndarray:
    """The 8 picker action-feature columns, stacked last; the inputs broadcast against each other."""
    cols = np.broadcast_arrays(d_me, here, here * (waiting > 0), waiting, heading, meet, others_there, requested)
    return np.stack(cols, axis=-1)


def core_state(cores: list[WarehouseCore]) -> dict[str, np.ndarray]:
    """The state of ``cores`` (one layout) that the observations read, each array stacked on a leading axis
    (for one core, views of its arrays)."""
    names = {"target": "target", "node": "node", "hold": "hold", "need": "need", "items": "order_items"}
    names |= {"order_id": "order_id", "remaining": "remaining"}
    if len(cores) == 1:
        (c,) = cores
        return {"t": np.array([c.t])} | {k: getattr(c, a)[None] for k, a in names.items()}
    return {"t": np.array([c.t for c in cores])} | {
        k: np.stack([getattr(c, a) for c in cores]) for k, a in names.items()
    }


def reduce_by_sector(key: np.ndarray, vals: np.ndarray, is_agv: np.ndarray, S: int) -> np.ndarray:
    """``[rows, S, SECTOR_FEATURES]``: :meth:`WarehouseFeatures.sector_features` of each row from its (row,
    legal target) pairs, keyed ``row * S + sector`` with the pairs' action features ``vals``; ``is_agv``
    per row. The pairs are sorted so each key is one run, and each run reduced with ``reduceat``."""
    k = ACTION_FEATURES
    order = np.argsort(key, kind="stable")
    key, vals = key[order], vals[order]
    res = np.zeros((is_agv.size * S, SECTOR_FEATURES), dtype=np.float32)
    res[:, 0] = np.repeat(is_agv, S).astype(np.float32)
    if key.size:
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        runs = key[starts]
        res[runs, 1] = np.diff(np.r_[starts, key.size]) / 10.0
        res[runs, 2 : 2 + k] = np.minimum.reduceat(vals, starts, axis=0)
        res[runs, 2 + k :] = np.maximum.reduceat(vals, starts, axis=0)
    return res.reshape(is_agv.size, S, SECTOR_FEATURES)


class WarehouseFeatures:
    """Static per-layout data and the vectorised feature builders (coordinates, not ids)."""

    def __init__(self, core: WarehouseCore, distance_scale_m: float = 0.0):
        lay = core.layout
        self.core = core
        xy = lay.xy[: core.n_locations]
        lo = xy.min(0)
        self.xy = ((xy - lo) / max(float(np.ptp(xy, axis=0).max()), 1e-9)).astype(np.float32)
        self.sector = lay.sector[: core.n_locations].astype(np.int64)
        self.S = int(lay.spec.num_sectors)
        #: what distances (cm) are divided by: the layout's largest shortest path, or a fixed length
        self.dist_scale = (
            100.0 * float(distance_scale_m)
            if distance_scale_m > 0
            else float(max(int(core.dist[:, : core.n_locations].max()), 1))
        )
        V, P, W, M = core.V, core.P, core.W, core.M
        self.global_dim = 1 + 4 * W + 2 * W + 3 * V * M + V + W
        self.agv_dim = 1 + V + 2 + 3 * M + 1 + 4 * W + W + self.S
        self.picker_dim = 1 + P + 2 + 3 * V * M + V + 4 * W + W + self.S

    def common(self) -> dict[str, np.ndarray]:
        """The pieces every observation of one decision point shares (computed once per point)."""
        return {k: v[0] for k, v in self.common_many(core_state([self.core])).items()}

    def common_many(self, state: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """:meth:`common` of several warehouses of this layout at once, each piece with a leading warehouse
        axis; ``state``: :func:`core_state` of their cores."""
        T, N = state["target"], state["node"]
        core = self.core
        cur = core.location_of_node[N]
        tgt = target_locations_of(T, cur)
        need = state["need"]
        lines = open_lines_of(need, state["items"])
        valid = lines >= 0
        line_xy = np.where(valid[..., None], self.xy[np.maximum(lines, 0)], 0.0)
        return {
            "frac": np.minimum(state["t"] / core.config.max_steps, 1.0).astype(np.float32)[:, None],
            "cur": cur,
            "pos": np.concatenate([self.xy[cur], self.xy[tgt]], axis=2).reshape(len(T), -1),
            "moving": (T >= 0).astype(np.float32),
            "busy": (state["hold"] > 0).astype(np.float32),
            "lines": np.concatenate([line_xy, valid[..., None]], axis=3).astype(np.float32),  # [n, V, M, 3]
            "complete": order_complete_of(state["order_id"], need).astype(np.float32),
        }

    def global_obs(self, c: dict[str, np.ndarray], deciding: np.ndarray) -> np.ndarray:
        return np.concatenate(
            [
                c["frac"],
                c["pos"],
                c["moving"],
                c["busy"],
                c["lines"].ravel(),
                c["complete"],
                deciding.astype(np.float32),
            ]
        ).astype(np.float32)

    def worker_obs(self, c: dict[str, np.ndarray], i: int, sector: int | None) -> np.ndarray:
        core = self.core
        V = core.V
        sec = np.zeros(self.S, dtype=np.float32)
        if sector is not None:
            sec[sector] = 1.0
        if i < V:
            ident = np.zeros(V, dtype=np.float32)
            ident[i] = 1.0
            own = [c["lines"][i].ravel(), c["complete"][i : i + 1]]
        else:
            ident = np.zeros(core.P, dtype=np.float32)
            ident[i - V] = 1.0
            own = [c["lines"].ravel(), c["complete"]]
        return np.concatenate(
            [
                np.ones(1, np.float32) if i < V else np.zeros(1, np.float32),
                ident,
                self.xy[c["cur"][i]],
                *own,
                c["pos"],
                c["moving"],
                sec,
            ]
        ).astype(np.float32)

    def worker_obs_many(self, c: dict[str, np.ndarray], which: np.ndarray, sectors: np.ndarray) -> np.ndarray:
        """``[n, dim]``: :meth:`worker_obs` of the workers ``which`` (all AGVs or all pickers), assigned sectors
        ``sectors`` (``-1``: none), in a few array operations (the same numbers, tested)."""
        which = np.asarray(which, dtype=np.int64)
        n = len(which)

        def rows(x: np.ndarray) -> np.ndarray:
            return np.broadcast_to(x, (n, *x.shape))

        return self.worker_obs_rows(
            which, sectors, c["cur"][which], rows(c["lines"]), rows(c["complete"]), rows(c["pos"]), rows(c["moving"])
        )

    def worker_obs_rows(
        self,
        which: np.ndarray,
        sectors: np.ndarray,
        cur: np.ndarray,
        lines: np.ndarray,
        complete: np.ndarray,
        pos: np.ndarray,
        moving: np.ndarray,
    ) -> np.ndarray:
        """:meth:`worker_obs_many` from per-row pieces of :meth:`common` (each row its worker's warehouse:
        ``cur`` its location ``[n]``, ``lines [n, V, M, 3]``, ``complete [n, V]``, ``pos [n, 4W]``,
        ``moving [n, W]``), so the rows may come from several warehouses of one layout."""
        core = self.core
        V, n = core.V, len(which)
        agv = bool(which[0] < V)
        sec = np.zeros((n, self.S), dtype=np.float32)
        has = sectors >= 0
        sec[np.flatnonzero(has), sectors[has]] = 1.0
        ident = np.zeros((n, V if agv else core.P), dtype=np.float32)
        ident[np.arange(n), which if agv else which - V] = 1.0
        if agv:
            r = np.arange(n)
            own = [lines[r, which].reshape(n, -1), complete[r, which][:, None]]
        else:
            own = [lines.reshape(n, -1), complete]
        blocks = [np.full((n, 1), 1.0 if agv else 0.0, dtype=np.float32), ident, self.xy[cur], *own, pos, moving, sec]
        return np.concatenate(blocks, axis=1).astype(np.float32)

    def _requests(self, tgt: np.ndarray, A: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per item location ``< A``: AGVs waiting there with the line open, AGVs heading there with it open,
        and the soonest such AGV's remaining distance (0 when one waits; inf where none). ``tgt``: every
        worker's target, or its location when at rest."""
        tv, requesting, resting, remaining = (x[0] for x in self._agv_requests(core_state([self.core]), tgt[None]))
        ok = requesting & (tv < A)
        waiting = np.bincount(tv[ok & resting], minlength=A)[:A].astype(np.float32)
        head = ok & ~resting
        heading = np.bincount(tv[head], minlength=A)[:A].astype(np.float32)
        eta = np.full(A, np.inf, dtype=np.float32)
        np.minimum.at(eta, tv[head], remaining[head])
        eta[waiting > 0] = 0.0
        return waiting, heading, eta

    def _agv_requests(
        self, state: dict[str, np.ndarray], tgt: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The AGVs' pick requests that the picker features count, over warehouses of this layout (``state``
        their :func:`core_state`, ``tgt [n, W]`` their workers' target locations): each AGV's target item
        location ``[n, V]``, whether it requests a pick there (one of its open lines is there), whether it is
        at rest there, and its remaining distance over the distance scale (float32)."""
        V = self.core.V
        tv = tgt[:, :V]
        need, items = state["need"], state["items"]
        requesting = (tv < self.core.n_items) & (need & (items == tv[..., None])).any(axis=2)
        remaining = (state["remaining"][:, :V] / self.dist_scale).astype(np.float32)
        return tv, requesting, state["target"][:, :V] < 0, remaining

    def action_features(self, c: dict[str, np.ndarray], i: int) -> np.ndarray:
        """``[A, ACTION_FEATURES]`` per-target features of worker ``i`` (``action_features``; ours).

        Distances are shortest paths divided by the layout's largest one, or by ``distance_scale_m`` metres.
        AGV (targets: every location): ``distance``, ``wait at an open line``
        (own location holding one of its order's open lines), ``wait elsewhere``,
        ``open line``, ``station and order complete``, ``nearest picker``
        (distance from the nearest picker's node), ``pickers there`` (pickers at
        or heading to it), ``open line x nearest picker``. Picker (targets: item
        locations): ``distance``, ``here``, ``here and an AGV waits here``,
        ``AGVs waiting`` (at rest there with the line open), ``AGVs heading``
        there with the line open, ``meeting time`` (max of its own and the
        soonest such AGV's distance; 1 where none), ``other pickers there``,
        ``requested`` (some AGV waits or heads there).
        """
        core = self.core
        V = core.V
        A = int(core.max_target[i])
        scale = self.dist_scale
        d_me = core.dist[core.node[i], :A].astype(np.float32) / scale
        here = np.zeros(A, dtype=np.float32)
        if c["cur"][i] < A:
            here[c["cur"][i]] = 1.0
        tgt = target_locations_of(core.target, c["cur"])
        if i < V:
            lines = core.open_lines()[i]
            open_ = np.zeros(A, dtype=np.float32)
            open_[lines[lines >= 0]] = 1.0
            station = np.zeros(A, dtype=np.float32)
            if c["complete"][i]:
                station[self.core.layout.stations[self.core.layout.stations < A]] = 1.0
            picker_eta = core.dist[core.node[V:], :A].min(axis=0).astype(np.float32) / scale
            pickers_there = np.bincount(tgt[V:][tgt[V:] < A], minlength=A)[:A].astype(np.float32)
            return _agv_columns(d_me, here, open_, station, picker_eta, pickers_there)
        waiting, heading, eta = self._requests(tgt, A)
        requested = ((waiting + heading) > 0).astype(np.float32)
        meet = np.where(requested > 0, np.minimum(np.maximum(d_me, eta), 1.0), 1.0).astype(np.float32)
        others = np.delete(tgt[V:], i - V)
        others_there = np.bincount(others[others < A], minlength=A)[:A].astype(np.float32)
        return _picker_columns(d_me, here, waiting, heading, meet, others_there, requested)

    def sector_features(self, c: dict[str, np.ndarray], i: int, legal: np.ndarray) -> np.ndarray:
        """``[S, SECTOR_FEATURES]`` per-sector summary of worker ``i``'s legal targets (manager input; ours).

        Per sector: ``[is AGV, legal targets there / 10, min over them of each
        action feature, max over them of each action feature]`` (zeros where
        the sector holds no legal target).
        """
        f = self.action_features(c, i)
        sec = self.sector[: f.shape[0]]
        out = np.zeros((self.S, SECTOR_FEATURES), dtype=np.float32)
        out[:, 0] = float(i < self.core.V)
        k = f.shape[1]
        for s in range(self.S):
            rows = legal & (sec == s)
            n = int(rows.sum())
            if n:
                g = f[rows]
                out[s, 1] = n / 10.0
                out[s, 2 : 2 + k] = g.min(axis=0)
                out[s, 2 + k :] = g.max(axis=0)
        return out

    # ------------------------------------------------ all deciding workers at once
    def action_features_many(self, c: dict[str, np.ndarray], which: np.ndarray) -> dict[int, np.ndarray]:
        """:meth:`action_features` of every worker in ``which`` (``{i: [A, 8]}``), in a few array operations.

        The same numbers as the per-worker method (tested for equality); the
        pieces every AGV or every picker shares are computed once.
        """
        core = self.core
        V, scale = core.V, self.dist_scale
        which = np.asarray(which, dtype=np.int64)
        out: dict[int, np.ndarray] = {}
        tgt = target_locations_of(core.target, c["cur"])
        agvs, pickers = which[which < V], which[which >= V]
        if agvs.size:
            A = core.n_locations
            n = agvs.size
            rows = np.arange(n)
            d_me = core.dist[core.node[agvs], :A].astype(np.float32) / scale
            here = np.zeros((n, A), dtype=np.float32)
            cur = c["cur"][agvs]
            ok = cur < A
            here[rows[ok], cur[ok]] = 1.0
            lines = core.open_lines()[agvs]
            keep = lines >= 0
            open_ = np.zeros((n, A), dtype=np.float32)
            open_[np.repeat(rows, lines.shape[1])[keep.ravel()], lines[keep]] = 1.0
            station = np.zeros((n, A), dtype=np.float32)
            complete = c["complete"][agvs] != 0
            if complete.any():
                stations = self.core.layout.stations
                station[np.ix_(rows[complete], stations[stations < A])] = 1.0
            picker_eta = core.dist[core.node[V:], :A].min(axis=0).astype(np.float32) / scale
            t = tgt[V:]
            pickers_there = np.bincount(t[t < A], minlength=A)[:A].astype(np.float32)
            feats = _agv_columns(d_me, here, open_, station, picker_eta, pickers_there)
            out.update(zip(agvs.tolist(), feats))
        if pickers.size:
            A = core.n_items
            n = pickers.size
            rows = np.arange(n)
            d_me = core.dist[core.node[pickers], :A].astype(np.float32) / scale
            here = np.zeros((n, A), dtype=np.float32)
            cur = c["cur"][pickers]
            ok = cur < A
            here[rows[ok], cur[ok]] = 1.0
            waiting, heading, eta = self._requests(tgt, A)  # shared by every picker
            requested = ((waiting + heading) > 0).astype(np.float32)
            meet = np.where(requested > 0, np.minimum(np.maximum(d_me, eta), 1.0), 1.0).astype(np.float32)
            t = tgt[V:]
            there = np.bincount(t[t < A], minlength=A)[:A].astype(np.float32)
            others_there = np.repeat(there[None], n, axis=0)
            own = tgt[pickers]
            ok = own < A
            others_there[rows[ok], own[ok]] -= 1.0
            feats = _picker_columns(d_me, here, waiting, heading, meet, others_there, requested)
            out.update(zip(pickers.tolist(), feats))
        return out

    def action_features_pairs(self, c: dict[str, np.ndarray], workers: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """``[n, ACTION_FEATURES]``: :meth:`action_features` of worker ``workers[k]`` at target ``targets[k]``.

        The same numbers as the dense builders at those entries (tested for
        equality), computed only for the pairs asked for: the legal targets of
        the deciding workers, a few dozen against ``A`` = 1,276-1,284 per worker at
        the thesis preset. Every ``targets[k]`` must be below that worker's
        ``max_target``.
        """
        workers = np.asarray(workers, dtype=np.int64)
        one = {"cur": c["cur"][None], "complete": c["complete"][None]}
        return self.pair_features(
            core_state([self.core]), one, np.zeros(workers.size, dtype=np.int64), workers, targets
        )

    def pair_features(
        self,
        state: dict[str, np.ndarray],
        c: dict[str, np.ndarray],
        copies: np.ndarray,
        workers: np.ndarray,
        targets: np.ndarray,
    ) -> np.ndarray:
        """:meth:`action_features_pairs` over several warehouses of this layout: ``state`` is their
        :func:`core_state`, ``c`` their :meth:`common_many` (``cur`` and ``complete`` are read), and pair
        ``k`` is worker ``workers[k]`` of warehouse ``copies[k]`` at ``targets[k]``."""
        core = self.core
        V, scale = core.V, self.dist_scale
        cc = np.asarray(copies, dtype=np.int64)
        w = np.asarray(workers, dtype=np.int64)
        a = np.asarray(targets, dtype=np.int64)
        out = np.zeros((a.size, ACTION_FEATURES), dtype=np.float32)
        if not a.size:
            return out
        cur, N, T = c["cur"], state["node"], state["target"]
        need, items = state["need"], state["items"]
        tgt = target_locations_of(T, cur)
        d_me = core.dist[N[cc, w], a].astype(np.float32) / scale
        here = (cur[cc, w] == a).astype(np.float32)
        agv = w < V
        if agv.any():
            c2, w2, a2 = cc[agv], w[agv], a[agv]
            open_ = (open_lines_of(need[c2, w2], items[c2, w2]) == a2[:, None]).any(axis=1).astype(np.float32)
            station = (np.isin(a2, core.layout.stations) & (c["complete"][c2, w2] != 0)).astype(np.float32)
            picker_eta = core.dist[N[c2, V:], a2[:, None]].min(axis=1).astype(np.float32) / scale
            pickers_there = (tgt[c2, V:] == a2[:, None]).sum(axis=1).astype(np.float32)
            out[agv] = _agv_columns(d_me[agv], here[agv], open_, station, picker_eta, pickers_there)
        picker = ~agv
        if picker.any():
            c2, w2, a2 = cc[picker], w[picker], a[picker]
            tv, requesting, resting, remaining = self._agv_requests(state, tgt)
            there = (tv[c2] == a2[:, None]) & requesting[c2]  # [pairs, V]
            rest = resting[c2]
            wa = (there & rest).sum(axis=1).astype(np.float32)
            he = (there & ~rest).sum(axis=1).astype(np.float32)
            soonest = np.where(there & ~rest, remaining[c2], np.inf).min(axis=1)
            et = np.where(wa > 0, 0.0, soonest).astype(np.float32)
            requested = ((wa + he) > 0).astype(np.float32)
            d = d_me[picker]
            meet = np.where(requested > 0, np.minimum(np.maximum(d, et), 1.0), 1.0).astype(np.float32)
            others = (tgt[c2, V:] == a2[:, None]).sum(axis=1) - (tgt[c2, w2] == a2)
            out[picker] = _picker_columns(d, here[picker], wa, he, meet, others.astype(np.float32), requested)
        return out

    def sector_features_many(
        self,
        feats: dict[int, np.ndarray],
        masks: list[np.ndarray],
        which: np.ndarray,
        compact: bool = False,
        legal: dict[int, np.ndarray] | None = None,
    ) -> dict[int, np.ndarray]:
        """:meth:`sector_features` of every worker in ``which``, from :meth:`action_features_many`'s output
        (or, with ``compact``, from per-worker rows at its legal targets only, in ``flatnonzero(masks[i])``
        order: :meth:`action_features_pairs`). ``legal``: ``flatnonzero(masks[i])`` per worker, where the
        caller has it already.

        Only the legal targets are read (a handful per worker): every
        (worker, legal target) pair is keyed by (worker, sector), sorted, and
        reduced per key with ``reduceat`` (the same numbers as the per-worker
        method, tested for equality).
        """
        out: dict[int, np.ndarray] = {}
        S = self.S
        idx = np.asarray(which, dtype=np.int64).tolist()
        if not idx:
            return out
        # every (worker, legal target) pair, keyed by (row, sector) and sorted so each key is one run
        rows, targets = [], []
        for r, i in enumerate(idx):
            t = np.flatnonzero(masks[i]) if legal is None else legal[i]
            rows.append(np.full(t.size, r, dtype=np.int64))
            targets.append(t)
        row, tgt = np.concatenate(rows), np.concatenate(targets)
        vals = np.concatenate([feats[i] if compact else feats[i][t] for i, t in zip(idx, targets)])  # [pairs, k]
        res = reduce_by_sector(row * S + self.sector[tgt], vals, np.asarray(idx) < self.core.V, S)
        out.update(zip(idx, res))
        return out

    def distances(self, i: int) -> np.ndarray:
        core = self.core
        return (core.dist[core.node[i], : int(core.max_target[i])] / self.dist_scale).astype(np.float32)
