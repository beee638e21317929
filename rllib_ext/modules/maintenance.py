"""Shared-parameter actor with a centralised critic for network maintenance (thesis 3.3.4-3.3.5).

One module serves every asset (parameter sharing; the one-hot asset id in the
observation lets the shared actor specialise).

Actor (all variants): 2-layer FCN on the agent's own observation, then
optionally a 2-layer LSTM (``use_lstm``), then the policy head.

Critics (built only on the Learner, ``inference_only=False``):

``maac``
    2-layer FCN over the concatenation of all agents' observations.
``convmaac``
    per-agent 2-layer FCN encoder -> 2 GCN layers over the network graph
    (``torch_geometric.nn.GCNConv``: symmetric normalisation with self loops,
    thesis eq. 3.7) -> node-wise mean -> 2-layer FCN -> state value.
``iac``
    2-layer FCN on the agent's own observation only.

Shapes: observations arrive as a Dict ``{"obs": [..., F], "state": [..., N, F]}``
where ``...`` is ``[B]`` or ``[B, T]`` (with the LSTM). Values come back as
``[...]``.

Not yet as in the thesis: the critics have no LSTM (the thesis's MAAC and
convMAAC critics end in a 2-layer LSTM); see issue #3's notes.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.apis import InferenceOnlyAPI, ValueFunctionAPI
from ray.rllib.core.rl_module.torch import TorchRLModule
from torch import nn

CRITICS = ("maac", "convmaac", "iac")


def mlp(sizes: list[int], activate_last: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if activate_last or i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class GraphCritic(nn.Module):
    """convMAAC critic: encoder -> 2 x GCNConv -> node mean -> value.

    Shapes: ``state [B, N, F] -> values [B]``; the fixed ``edge_index`` is
    offset per sample so a batch is one disconnected graph.
    """

    def __init__(self, obs_dim: int, num_nodes: int, edge_index: torch.Tensor, hidden: int, gcn_hidden: int):
        super().__init__()
        from torch_geometric.nn import GCNConv

        self.num_nodes = num_nodes
        self.register_buffer("edge_index", edge_index, persistent=False)
        self.encoder = mlp([obs_dim, hidden, hidden])
        self.gcn1 = GCNConv(hidden, gcn_hidden)
        self.gcn2 = GCNConv(gcn_hidden, gcn_hidden)
        self.head = nn.Sequential(mlp([gcn_hidden, hidden, hidden]), nn.Linear(hidden, 1))
        self._batched: dict[int, torch.Tensor] = {}

    def batched_edge_index(self, batch: int) -> torch.Tensor:
        cached = self._batched.get(batch)
        if cached is None or cached.device != self.edge_index.device:
            offsets = torch.arange(batch, device=self.edge_index.device).repeat_interleave(self.edge_index.shape[1])
            cached = self.edge_index.repeat(1, batch) + offsets * self.num_nodes
            if len(self._batched) > 8:
                self._batched.clear()
            self._batched[batch] = cached
        return cached

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        b, n, _ = state.shape
        h = self.encoder(state).reshape(b * n, -1)
        ei = self.batched_edge_index(b)
        h = torch.relu(self.gcn1(h, ei))
        h = torch.relu(self.gcn2(h, ei))
        pooled = h.reshape(b, n, -1).mean(dim=1)
        return self.head(pooled).squeeze(-1)


class MaintenanceActorCritic(TorchRLModule, ValueFunctionAPI, InferenceOnlyAPI):
    """Parameter-shared actor; MAAC / convMAAC / IAC critic selected by ``model_config["critic"]``.

    ``model_config`` keys: ``critic`` (maac|convmaac|iac), ``num_assets``,
    ``obs_dim``, ``edge_index`` (list ``[2, E]``), ``actor_hidden``,
    ``critic_hidden``, ``gcn_hidden``, ``use_lstm``, ``lstm_cell_size``.
    """

    def setup(self) -> None:
        cfg = self.model_config
        self.critic_type = cfg.get("critic", "convmaac")
        if self.critic_type not in CRITICS:
            raise ValueError(f"model.critic: {self.critic_type!r} is not one of {list(CRITICS)}")
        obs_dim = int(cfg["obs_dim"])
        n = int(cfg["num_assets"])
        actor_hidden = list(cfg.get("actor_hidden", (64, 64)))
        critic_hidden = list(cfg.get("critic_hidden", (128, 128)))
        self.use_lstm = bool(cfg.get("use_lstm", False))
        self.lstm_cell_size = int(cfg.get("lstm_cell_size", 64))

        self.actor_encoder = mlp([obs_dim] + actor_hidden)
        feat = actor_hidden[-1]
        if self.use_lstm:
            self.actor_lstm = nn.LSTM(feat, self.lstm_cell_size, num_layers=2, batch_first=True)
            feat = self.lstm_cell_size
        self.pi = nn.Linear(feat, self.action_space.n)

        if not self.inference_only:
            if self.critic_type == "maac":
                self.critic = nn.Sequential(mlp([n * obs_dim] + critic_hidden), nn.Linear(critic_hidden[-1], 1))
            elif self.critic_type == "iac":
                self.critic = nn.Sequential(mlp([obs_dim] + critic_hidden), nn.Linear(critic_hidden[-1], 1))
            else:
                edge_index = torch.as_tensor(np.asarray(cfg["edge_index"], dtype=np.int64).reshape(2, -1))
                self.critic = GraphCritic(obs_dim, n, edge_index, critic_hidden[0], int(cfg.get("gcn_hidden", 64)))

    # --------------------------------------------------------------- actor
    def get_initial_state(self) -> dict[str, np.ndarray]:
        if not self.use_lstm:
            return {}
        zeros = np.zeros((2, self.lstm_cell_size), dtype=np.float32)
        return {"h": zeros, "c": zeros.copy()}

    def _actor(self, batch: dict[str, Any]) -> dict[str, Any]:
        obs = batch[Columns.OBS]["obs"]
        x = self.actor_encoder(obs)
        out: dict[str, Any] = {}
        if self.use_lstm:
            state = batch[Columns.STATE_IN]
            # RLlib batches states as [B, layers, cell]; torch wants [layers, B, cell].
            h0 = state["h"].transpose(0, 1).contiguous()
            c0 = state["c"].transpose(0, 1).contiguous()
            x, (h, c) = self.actor_lstm(x, (h0, c0))
            out[Columns.STATE_OUT] = {"h": h.transpose(0, 1), "c": c.transpose(0, 1)}
        out[Columns.ACTION_DIST_INPUTS] = self.pi(x)
        return out

    def _forward(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        return self._actor(batch)

    # -------------------------------------------------------------- critic
    def compute_values(self, batch: dict[str, Any], embeddings: Any = None) -> torch.Tensor:
        obs = batch[Columns.OBS]
        if self.critic_type == "iac":
            x = obs["obs"]
            return self.critic(x).squeeze(-1)
        state = obs["state"]
        lead = state.shape[:-2]
        flat = state.reshape(-1, *state.shape[-2:])
        if self.critic_type == "maac":
            values = self.critic(flat.reshape(flat.shape[0], -1)).squeeze(-1)
        else:
            values = self.critic(flat)
        return values.reshape(lead)

    def get_non_inference_attributes(self) -> list[str]:
        return ["critic"]
