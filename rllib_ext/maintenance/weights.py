"""The maintenance actor rebuilt from plain tensors and a JSON architecture (``coopmarl infer --weights-only``).

Ray-free (standard library, numpy, torch and :mod:`rllib_ext.layers`): no
TorchScript program and no pickle from the artefact is loaded, only the
tensors of ``modules.shared.weights.file`` (safetensors, or an ``.npz`` read
with ``allow_pickle=False``) into the network described by
``modules.shared.weights.architecture``. The network is the actor half of
:class:`rllib_ext.maintenance.modules.MaintenanceActorCritic` with the same
parameter names, computing the same function (the export tests compare it
with the TorchScript program and the RLModule):

``local`` actor
    ``actor_encoder`` (FCN on the agent's observation) -> optional 2-layer
    ``actor_lstm`` -> ``pi``.
``comm`` actor (commMAAC, thesis eq. 3.12-3.13)
    every agent's observation through ``actor_encoder``; agent ``i`` attends
    over itself and its graph neighbours (``attention.q/k/v``, ``heads``
    heads of ``head_dim``, temperature ``tau``) and ``pi`` reads
    ``[h_i, relu(concat_m sum_j alpha^m_ij V^m h_j)]``.
``graph`` actor (issue 19)
    ``actor_encoder`` on every node, ``graph_rounds`` rounds of
    ``g <- relu(propagate(graph_layers.k(g)))`` over the graph handed in
    (:func:`rllib_ext.layers.graph_propagate`), ``pi`` on ``[h_i, g_i]``.

Shapes: ``obs [B, F]``, ``state [B, N, F]`` (comm only), ``h, c [B, 2, cell]``
(LSTM only) -> ``logits [B, A]`` (and ``h, c``), as the TorchScript artefact; the
graph actor takes ``obs [N, F]`` (every node) and ``edge_index [2, E]``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from envs.common.config import ConfigError
from rllib_ext.deploy import ARTEFACT_FILE, arch_int, fit_tensors, load_tensors
from rllib_ext.layers import graph_propagate, mlp

#: ``weights.architecture.kind`` of this network.
KIND = "maintenance-actor"
#: The 9 dynamic features of an observation before the one-hot id (envs.maintenance OBS_FIELDS).
N_DYNAMIC_FEATURES = 9


def architecture(actor: nn.Module, edge_index: np.ndarray) -> dict[str, Any]:
    """The JSON architecture of an inference-only maintenance actor (``actor`` is the RLModule)."""
    settings = actor.settings
    arch: dict[str, Any] = {
        "kind": KIND,
        "obs_dim": int(actor.actor_encoder[0].in_features),
        "actor_hidden": [int(w) for w in settings.actor_hidden],
        "actor": actor.actor_type,
        "use_lstm": bool(actor.use_lstm),
        "lstm_cell_size": int(actor.lstm_cell_size),
        "lstm_layers": 2,
        "num_actions": int(actor.pi.out_features),
    }
    if actor.actor_type == "comm":
        arch |= {
            "num_assets": int(actor.num_assets),
            "attention_heads": int(settings.attention_heads),
            "attention_dim": int(settings.attention_dim),
            "attention_temperature": float(settings.attention_temperature),
            "edge_index": np.asarray(edge_index, dtype=np.int64).reshape(2, -1).tolist(),
        }
    if actor.actor_type == "graph":
        arch["graph_rounds"] = int(settings.graph_rounds)
    return arch


_int = arch_int


class WeightsActor(nn.Module):
    """The maintenance actor built from ``architecture`` alone (no RLlib, no TorchScript)."""

    def __init__(self, arch: dict[str, Any], where: str = "weights.architecture"):
        super().__init__()
        if arch.get("kind") != KIND:
            raise ConfigError(f"{where}.kind: {arch.get('kind')!r} is not {KIND!r}")
        obs_dim = _int(arch, "obs_dim", where)
        hidden = arch.get("actor_hidden")
        if (
            not isinstance(hidden, list)
            or not hidden
            or not all(isinstance(w, int) and 1 <= w <= 1 << 16 for w in hidden)
        ):
            raise ConfigError(f"{where}.actor_hidden: expected a list of widths, got {hidden!r}")
        self.actor_type = arch.get("actor")
        if self.actor_type not in ("local", "comm", "graph"):
            raise ConfigError(f"{where}.actor: {self.actor_type!r} is not 'local', 'comm' or 'graph'")
        self.use_lstm = arch.get("use_lstm") is True
        self.actor_encoder = mlp([obs_dim, *hidden])
        feat = hidden[-1]
        if self.actor_type == "comm":
            n = _int(arch, "num_assets", where)
            if obs_dim != N_DYNAMIC_FEATURES + n:
                raise ConfigError(f"{where}: a comm actor needs obs_dim = 9 + num_assets")
            self.heads = _int(arch, "attention_heads", where)
            self.head_dim = _int(arch, "attention_dim", where)
            self.temperature = float(arch.get("attention_temperature", 1.0))
            edges = np.asarray(arch.get("edge_index", [[], []]), dtype=np.int64).reshape(2, -1)
            if edges.size and (edges.min() < 0 or edges.max() >= n):
                raise ConfigError(f"{where}.edge_index: names an asset outside 0..{n - 1}")
            adjacency = torch.eye(n, dtype=torch.bool)
            adjacency[torch.as_tensor(edges[1]), torch.as_tensor(edges[0])] = True  # row i: who sends to i
            self.register_buffer("neighbours", adjacency, persistent=False)
            width = self.heads * self.head_dim
            self.attention = nn.ModuleDict({k: nn.Linear(feat, width, bias=False) for k in ("q", "k", "v")})
            feat += width
        if self.actor_type == "graph":
            rounds = _int(arch, "graph_rounds", where, maximum=4)
            self.graph_layers = nn.ModuleList(nn.Linear(feat, feat) for _ in range(rounds))
            feat *= 2
        if self.use_lstm:
            self.lstm_cell_size = _int(arch, "lstm_cell_size", where)
            self.actor_lstm = nn.LSTM(
                feat, self.lstm_cell_size, num_layers=_int(arch, "lstm_layers", where), batch_first=True
            )
            feat = self.lstm_cell_size
        self.pi = nn.Linear(feat, _int(arch, "num_actions", where))

    def _messages(self, h_self: torch.Tensor, state: torch.Tensor, own: torch.Tensor) -> torch.Tensor:
        """Neighbour attention (thesis eq. 3.12-3.13) for agents ``own [B, F]`` over ``state [B, N, F]``."""
        b, n, _ = state.shape
        h_all = self.actor_encoder(state)
        att = self.attention
        q = att["q"](h_self).view(b, self.heads, 1, self.head_dim)
        k = att["k"](h_all).view(b, n, self.heads, self.head_dim).transpose(1, 2)
        v = att["v"](h_all).view(b, n, self.heads, self.head_dim).transpose(1, 2)
        scores = self.temperature * (q * k).sum(-1)
        index = own[:, N_DYNAMIC_FEATURES:].argmax(-1)
        scores = scores.masked_fill(~self.neighbours[index][:, None, :], float("-inf"))
        alpha = torch.softmax(scores, dim=-1)
        return torch.relu((alpha.unsqueeze(-1) * v).sum(dim=2).reshape(b, -1))

    def forward(
        self,
        obs: torch.Tensor,
        state: torch.Tensor | None = None,
        h: torch.Tensor | None = None,
        c: torch.Tensor | None = None,
        edge_index: torch.Tensor | None = None,
    ):
        x = self.actor_encoder(obs)
        if self.actor_type == "graph":
            if edge_index is None:
                raise ValueError("the graph actor needs the network graph (edge_index)")
            g = x
            for layer in self.graph_layers:
                g = torch.relu(graph_propagate(layer(g), edge_index))
            x = torch.cat([x, g], dim=-1)
        if self.actor_type == "comm":
            if state is None:
                raise ValueError("the comm actor needs the network state")
            x = torch.cat([x, self._messages(x, state, obs)], dim=-1)
        if not self.use_lstm:
            return self.pi(x)
        if h is None or c is None:
            raise ValueError("the LSTM actor needs its state h, c")
        # [B, layers, cell] (the artefact's layout) -> torch's [layers, B, cell]
        out, (h1, c1) = self.actor_lstm(
            x.unsqueeze(1), (h.transpose(0, 1).contiguous(), c.transpose(0, 1).contiguous())
        )
        return self.pi(out.squeeze(1)), h1.transpose(0, 1), c1.transpose(0, 1)


class WeightsModule:
    """One maintenance module for ``--weights-only``: the interface of :class:`rllib_ext.deploy.ExportedModule`."""

    def __init__(self, out_dir: Path, module_id: str, spec: dict[str, Any]):
        where = f"{Path(out_dir) / ARTEFACT_FILE}: modules[{module_id!r}].weights"
        weights = spec.get("weights")
        if not isinstance(weights, dict) or not isinstance(weights.get("architecture"), dict):
            raise ConfigError(f"{where}: missing (this artefact has no plain-tensor weights)")
        self.module_id = module_id
        self.spec = spec
        self.actor = WeightsActor(weights["architecture"], f"{where}.architecture")
        tensors = load_tensors(out_dir, weights, where)
        expected = self.actor.state_dict()
        state = fit_tensors(tensors, expected, where)
        self.actor.load_state_dict(state, strict=True)
        self.actor.eval()
        self.inputs = list(spec["inputs"])
        self.recurrent = spec.get("recurrent")
        self._state: tuple[torch.Tensor, torch.Tensor] | None = None

    def reset(self, batch: int) -> None:
        if self.actor.use_lstm:
            shape = (batch, 2, self.actor.lstm_cell_size)
            self._state = (torch.zeros(shape), torch.zeros(shape))

    def logits(
        self, obs: np.ndarray, state: np.ndarray | None = None, edge_index: np.ndarray | None = None
    ) -> np.ndarray:
        obs_t = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        if self.actor.actor_type == "graph":
            if edge_index is None:
                raise ValueError(f"module {self.module_id!r} needs the network graph (actor: graph)")
            edges = torch.as_tensor(np.array(edge_index, dtype=np.int64).reshape(2, -1))
            if edges.numel() and (int(edges.min()) < 0 or int(edges.max()) >= obs_t.shape[0]):
                raise ValueError(f"edge_index names a node outside 0..{obs_t.shape[0] - 1}")
            with torch.no_grad():
                return self.actor(obs_t, edge_index=edges).numpy()
        state_t = None
        if self.actor.actor_type == "comm":
            if state is None:
                raise ValueError(f"module {self.module_id!r} needs the network state (actor: comm)")
            st = torch.as_tensor(np.asarray(state, dtype=np.float32))
            state_t = st.unsqueeze(0).expand(obs_t.shape[0], *st.shape) if st.dim() == 2 else st
        with torch.no_grad():
            if not self.actor.use_lstm:
                return self.actor(obs_t, state_t).numpy()
            if self._state is None or self._state[0].shape[0] != obs_t.shape[0]:
                self.reset(obs_t.shape[0])
            assert self._state is not None
            logits, h, c = self.actor(obs_t, state_t, self._state[0], self._state[1])
            self._state = (h, c)
            return logits.numpy()
