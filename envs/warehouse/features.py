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

from envs.warehouse.core import WarehouseCore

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
        core = self.core
        cur, tgt = core.current_locations(), core.target_locations()
        lines = core.open_lines()
        valid = lines >= 0
        line_xy = np.where(valid[..., None], self.xy[np.maximum(lines, 0)], 0.0)
        return {
            "frac": np.array([min(core.t / core.config.max_steps, 1.0)], dtype=np.float32),
            "cur": cur,
            "pos": np.concatenate([self.xy[cur], self.xy[tgt]], axis=1).ravel(),
            "moving": (core.target >= 0).astype(np.float32),
            "busy": (core.hold > 0).astype(np.float32),
            "lines": np.concatenate([line_xy, valid[..., None]], axis=2).astype(np.float32),  # [V, M, 3]
            "complete": core.order_complete().astype(np.float32),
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
        core = self.core
        V, n = core.V, len(which)
        which = np.asarray(which, dtype=np.int64)
        agv = bool(which[0] < V)
        sec = np.zeros((n, self.S), dtype=np.float32)
        has = sectors >= 0
        sec[np.flatnonzero(has), sectors[has]] = 1.0
        ident = np.zeros((n, V if agv else core.P), dtype=np.float32)
        ident[np.arange(n), which if agv else which - V] = 1.0
        if agv:
            own = [c["lines"][which].reshape(n, -1), c["complete"][which, None]]
        else:
            own = [np.broadcast_to(c["lines"].ravel(), (n, c["lines"].size)), np.broadcast_to(c["complete"], (n, V))]
        blocks = [
            np.full((n, 1), 1.0 if agv else 0.0, dtype=np.float32),
            ident,
            self.xy[c["cur"][which]],
            *own,
            np.broadcast_to(c["pos"], (n, c["pos"].size)),
            np.broadcast_to(c["moving"], (n, c["moving"].size)),
            sec,
        ]
        return np.concatenate(blocks, axis=1).astype(np.float32)

    def _requests(self, tgt: np.ndarray, A: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per item location ``< A``: AGVs waiting there with the line open, AGVs heading there with it open,
        and the soonest such AGV's remaining distance (0 when one waits; inf where none). ``tgt``: every
        worker's target, or its location when at rest."""
        core = self.core
        waiting = np.zeros(A, dtype=np.float32)
        heading = np.zeros(A, dtype=np.float32)
        eta = np.full(A, np.inf, dtype=np.float32)
        for v in range(core.V):
            loc = int(tgt[v])
            if loc >= A or not (core.need[v] & (core.order_items[v] == loc)).any():
                continue
            if core.target[v] < 0:
                waiting[loc] += 1.0
                eta[loc] = 0.0
            else:
                heading[loc] += 1.0
                eta[loc] = min(eta[loc], core.remaining[v] / self.dist_scale)
        return waiting, heading, eta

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
        tgt = np.where(core.target >= 0, core.target, c["cur"])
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
        tgt = np.where(core.target >= 0, core.target, c["cur"])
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
        core = self.core
        V, scale = core.V, self.dist_scale
        workers = np.asarray(workers, dtype=np.int64)
        targets = np.asarray(targets, dtype=np.int64)
        out = np.zeros((workers.size, ACTION_FEATURES), dtype=np.float32)
        if not workers.size:
            return out
        tgt = np.where(core.target >= 0, core.target, c["cur"])
        d_me = core.dist[core.node[workers], targets].astype(np.float32) / scale
        here = (c["cur"][workers] == targets).astype(np.float32)
        agv = workers < V
        if agv.any():
            w, a = workers[agv], targets[agv]
            open_ = (core.open_lines()[w] == a[:, None]).any(axis=1).astype(np.float32)
            station = (np.isin(a, self.core.layout.stations) & (c["complete"][w] != 0)).astype(np.float32)
            picker_eta = core.dist[np.ix_(core.node[V:], a)].min(axis=0).astype(np.float32) / scale
            pickers_there = (tgt[V:][None, :] == a[:, None]).sum(axis=1).astype(np.float32)
            out[agv] = _agv_columns(d_me[agv], here[agv], open_, station, picker_eta, pickers_there)
        picker = ~agv
        if picker.any():
            w, a = workers[picker], targets[picker]
            waiting, heading, eta = self._requests(tgt, core.n_items)
            wa, he, et = waiting[a], heading[a], eta[a]
            requested = ((wa + he) > 0).astype(np.float32)
            d = d_me[picker]
            meet = np.where(requested > 0, np.minimum(np.maximum(d, et), 1.0), 1.0).astype(np.float32)
            others = (tgt[V:][None, :] == a[:, None]).sum(axis=1) - (tgt[w] == a)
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
        k, S = ACTION_FEATURES, self.S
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
        key = row * S + self.sector[tgt]
        order = np.argsort(key, kind="stable")
        key, vals = key[order], vals[order]
        res = np.zeros((len(idx) * S, SECTOR_FEATURES), dtype=np.float32)
        res[:, 0] = np.repeat(np.asarray(idx) < self.core.V, S).astype(np.float32)
        if key.size:
            starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
            runs = key[starts]
            res[runs, 1] = np.diff(np.r_[starts, key.size]) / 10.0
            res[runs, 2 : 2 + k] = np.minimum.reduceat(vals, starts, axis=0)
            res[runs, 2 + k :] = np.maximum.reduceat(vals, starts, axis=0)
        out.update(zip(idx, res.reshape(len(idx), S, SECTOR_FEATURES)))
        return out

    def distances(self, i: int) -> np.ndarray:
        core = self.core
        return (core.dist[core.node[i], : int(core.max_target[i])] / self.dist_scale).astype(np.float32)
