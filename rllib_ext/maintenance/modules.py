"""Shared-parameter actor with a centralised critic for network maintenance (thesis 3.3.4-3.3.8).

One module serves every asset (parameter sharing; the one-hot asset id in the
observation lets the shared actor specialise).

Actor:

``local`` (MAAC, convMAAC, IAC)
    2-layer FCN on the agent's own observation -> optional 2-layer LSTM
    (``use_lstm``) -> policy head.
``comm`` (commMAAC, thesis 3.3.8.1)
    every agent's observation is encoded by the same FCN; agent ``i``
    aggregates its neighbours' encodings (network graph plus itself) with
    multi-head dot-product attention, eq. 3.12-3.13 (DGN-style), and its
    policy head reads ``[h_i, h'_i]``. At execution an agent therefore needs
    its neighbours' observations (the messages), not the whole network.
``graph`` (ours, issue 19)
    every agent's observation is encoded by the same FCN; ``graph_rounds``
    rounds of ``g <- relu(GCN-propagate(W g))`` over the network graph (self
    loops, symmetric normalisation; :func:`rllib_ext.layers.graph_propagate`)
    start from the encodings, and the policy head reads ``[h_i, g_i]``. No
    asset id is needed and no parameter depends on N: the graph is an input,
    so the exported actor runs on networks of any size and shape. Only on
    joint observations ``[B, N, F]`` (vector sampler or joint view): a
    per-agent row does not say which node it is.

Critics (built only on the Learner, ``inference_only=False``; everything under
the ``critic`` attribute, which the EnvRunners' and exported copies lack):

``maac``
    2-layer FCN over the concatenation of all agents' observations.
``convmaac``
    per-agent 2-layer FCN encoder -> 2 GCN layers over the network graph
    (``torch_geometric.nn.GCNConv``: symmetric normalisation with self loops,
    thesis eq. 3.7) -> node-wise mean -> 2-layer FCN.
``iac``
    2-layer FCN on the agent's own observation only.

The centralised critics read each node's dynamic features only (not the
one-hot id): position (MAAC) or graph structure (convMAAC) identifies a node,
and the convMAAC critic's parameter count stays independent of N.

With ``critic_lstm`` (requires ``use_lstm``) a 2-layer LSTM follows the
critic's features, as in the thesis. RLlib computes values on the Learner over
the training sequences (``max_seq_len``), so the critic LSTM starts each
sequence from a zero state (the EnvRunners have no critic to carry its state).

Shapes: observations arrive as a Dict ``{"obs": [..., F], "state": [..., N, F]}``
where ``...`` is ``[B]`` or ``[B, T]`` (with the LSTM). Values come back as ``[...]``.
Trained on a family of networks (``env.config.family``), the convMAAC critic's
observation also holds ``"graph": [..., M, M]``, the normalised adjacency of
each sample's own network, with ``state`` zero-padded to the family's largest
size ``M``; the GCN then runs on that graph (:meth:`GraphEncoder.graph_forward`).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.apis import InferenceOnlyAPI, ValueFunctionAPI
from ray.rllib.core.rl_module.torch import TorchRLModule
from torch import nn

from rllib_ext.layers import graph_propagate, mlp
from rllib_ext.maintenance.config import read_model_config

N_DYNAMIC_FEATURES = 9  # envs.maintenance.core.OBS_FIELDS; the one-hot id follows


class GraphEncoder(nn.Module):
    """convMAAC critic body: encoder -> 2 GCN layers -> node mean.

    Each GCN layer is a ``torch_geometric.nn.GCNConv`` (its weights, bias and
    its ``gcn_norm`` symmetric normalisation with self loops, thesis eq. 3.7).
    ``impl="sparse"`` (default) precomputes the normalised adjacency once and
    propagates a whole batch with one sparse matmul per layer; ``impl="pyg"``
    calls GCNConv on the batch as one disconnected graph. Both compute the same
    function (tested); the sparse path is much faster on CPU for large N.

    Shapes: ``state [B, N, F] -> features [B, gcn_hidden]``.
    """

    def __init__(
        self, obs_dim: int, num_nodes: int, edge_index: torch.Tensor, hidden: int, gcn_hidden: int, impl: str = "sparse"
    ):
        super().__init__()
        from torch_geometric.nn import GCNConv
        from torch_geometric.nn.conv.gcn_conv import gcn_norm

        if impl not in ("sparse", "pyg"):
            raise ValueError(f"model.gcn_impl: {impl!r} is not one of ['sparse', 'pyg']")
        self.impl = impl
        self.num_nodes = num_nodes
        self.register_buffer("edge_index", edge_index, persistent=False)
        ei, w = gcn_norm(edge_index, None, num_nodes=num_nodes, add_self_loops=True)
        # out_i = sum over edges j -> i of w_ji x_j  (edge_index row 0: source, row 1: target)
        with warnings.catch_warnings():  # "sparse CSR support is in beta"
            warnings.simplefilter("ignore")
            adj = torch.sparse_coo_tensor(ei.flip(0), w, (num_nodes, num_nodes)).coalesce().to_sparse_csr()
        self.register_buffer("norm_adj", adj, persistent=False)
        self.encoder = mlp([obs_dim, hidden, hidden])
        self.gcn1 = GCNConv(hidden, gcn_hidden)
        self.gcn2 = GCNConv(gcn_hidden, gcn_hidden)
        self.out_dim = gcn_hidden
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

    def _propagate(self, conv, h: torch.Tensor) -> torch.Tensor:
        """One GCN layer on ``h [B, N, D]`` with the precomputed normalised adjacency."""
        b, n, _ = h.shape
        x = conv.lin(h)  # [B, N, D']
        flat = x.transpose(0, 1).reshape(n, -1)  # [N, B * D']
        out = (self.norm_adj @ flat).reshape(n, b, -1).transpose(0, 1)
        return out + conv.bias

    def node_embeddings(self, state: torch.Tensor) -> torch.Tensor:
        """``state [B, N, F] -> [B, N, gcn_hidden]`` after both GCN layers."""
        b, n, _ = state.shape
        h = self.encoder(state)
        if self.impl == "sparse":
            h = torch.relu(self._propagate(self.gcn1, h))
            return torch.relu(self._propagate(self.gcn2, h))
        ei = self.batched_edge_index(b)
        h = h.reshape(b * n, -1)
        h = torch.relu(self.gcn1(h, ei))
        h = torch.relu(self.gcn2(h, ei))
        return h.reshape(b, n, -1)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        return self.node_embeddings(state).mean(dim=1)

    def graph_forward(self, state: torch.Tensor, graph: torch.Tensor) -> torch.Tensor:
        """The same function over each sample's own network: ``state [B, M, F]``, ``graph [B, M, M]`` -> ``[B, D]``.

        ``graph`` is the normalised adjacency with self loops, zero-padded
        (:func:`envs.maintenance.core.normalised_adjacency`); the nodes on its
        positive diagonal are the sample's network, the rest padding, which
        neither sends nor receives and is left out of the node mean. On one
        unpadded network it equals :meth:`forward` (tested).
        """
        h = self.encoder(state)
        for conv in (self.gcn1, self.gcn2):
            h = torch.relu(torch.bmm(graph, conv.lin(h)) + conv.bias)
        valid = (torch.diagonal(graph, dim1=-2, dim2=-1) > 0).to(h.dtype).unsqueeze(-1)  # [B, M, 1]
        return (h * valid).sum(dim=1) / valid.sum(dim=1).clamp_min(1.0)


_ROW_HASH: dict[tuple[int, str], torch.Tensor] = {}


def distinct_rows(*tensors: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
    """``(first, inverse)`` with ``t[first][inverse]`` equal to ``t`` for every tensor, or None if no row repeats.

    Rows (along dim 0) are grouped by a fixed random projection of the first tensor, and the grouping is
    then checked exactly on all of them: where two different rows share a projection (never seen), the
    answer is None and the caller computes every row. The per-agent view hands every agent of an env
    step the same state, so a function of the state needs computing once per env step, not per agent.
    """
    x = tensors[0].reshape(tensors[0].shape[0], -1)
    key = (x.shape[1], str(x.device))
    r = _ROW_HASH.get(key)
    if r is None:
        gen = torch.Generator().manual_seed(20261222)
        r = _ROW_HASH[key] = torch.randn(x.shape[1], generator=gen, dtype=torch.float64).to(x.device)
    with torch.no_grad():
        codes, inverse = torch.unique(x.detach().double() @ r, return_inverse=True)
        if len(codes) == len(x):
            return None
        first = torch.empty(len(codes), dtype=torch.long, device=x.device)
        first.scatter_(0, inverse, torch.arange(len(x), device=x.device))
        for t in tensors:
            if not torch.equal(t[first][inverse], t):
                return None
    return first, inverse


class NeighbourAttention(nn.Module):
    """Multi-head dot-product attention over graph neighbours (thesis eq. 3.12-3.13).

    ``alpha^m_ij = softmax_{j in N(i) + i}(tau (W_Q^m h_i) . (W_K^m h_j))`` and
    ``h'_i = relu(concat_m sum_j alpha^m_ij W_V^m h_j)``.

    Shapes: ``h_self [B, D]``, ``h_all [B, N, D]``, ``neighbours [B, N]`` bool
    (True where agent j may send to agent i, self included) -> ``[B, heads * head_dim]``.
    """

    def __init__(self, dim: int, heads: int, head_dim: int, temperature: float):
        super().__init__()
        self.heads, self.head_dim, self.temperature = heads, head_dim, temperature
        self.q = nn.Linear(dim, heads * head_dim, bias=False)
        self.k = nn.Linear(dim, heads * head_dim, bias=False)
        self.v = nn.Linear(dim, heads * head_dim, bias=False)
        self.out_dim = heads * head_dim

    def forward(self, h_self: torch.Tensor, h_all: torch.Tensor, neighbours: torch.Tensor) -> torch.Tensor:
        b, n, _ = h_all.shape
        q = self.q(h_self).view(b, self.heads, 1, self.head_dim)
        k = self.k(h_all).view(b, n, self.heads, self.head_dim).transpose(1, 2)
        v = self.v(h_all).view(b, n, self.heads, self.head_dim).transpose(1, 2)
        scores = self.temperature * (q * k).sum(-1)  # [B, heads, N]
        scores = scores.masked_fill(~neighbours[:, None, :], float("-inf"))
        alpha = torch.softmax(scores, dim=-1)
        agg = (alpha.unsqueeze(-1) * v).sum(dim=2)  # [B, heads, head_dim]
        return torch.relu(agg.reshape(b, self.out_dim))


class MaintenanceActorCritic(TorchRLModule, ValueFunctionAPI, InferenceOnlyAPI):
    """Parameter-shared actor; MAAC / convMAAC / IAC critic; optional commMAAC actor.

    ``model_config``: the fields of :class:`rllib_ext.maintenance.config.MaintenanceModelSection`
    (absent ones take its defaults) plus ``num_assets``, ``obs_dim`` and
    ``edge_index`` (list ``[2, E]``), read back by
    :func:`rllib_ext.maintenance.config.read_model_config` into :attr:`settings`.
    """

    def setup(self) -> None:
        settings = read_model_config(self.model_config)
        model = self.settings = settings.model
        self.critic_type = model.critic
        self.actor_type = model.actor
        # model.credit difference / crew_difference with the GCN critic: one value per node (JointMaintenanceActorCritic)
        self.node_values = model.credit != "shared" and model.critic == "convmaac"
        obs_dim = settings.obs_dim
        n = self.num_assets = settings.num_assets
        actor_hidden = list(model.actor_hidden)
        critic_hidden = list(model.critic_hidden)
        self.use_lstm = model.use_lstm
        self.critic_lstm = model.critic_lstm
        self.lstm_cell_size = model.lstm_cell_size
        edge_index = torch.as_tensor(settings.edge_index)

        # ---- actor
        self.actor_encoder = mlp([obs_dim] + actor_hidden)
        feat = actor_hidden[-1]
        if self.actor_type == "comm":
            if obs_dim != N_DYNAMIC_FEATURES + n:
                raise ValueError("model.actor: 'comm' needs the one-hot asset id (env.config.include_asset_id: true)")
            adjacency = torch.eye(n, dtype=torch.bool)
            adjacency[edge_index[1], edge_index[0]] = True  # row i: who sends to i
            self.register_buffer("neighbours", adjacency, persistent=False)
            self.attention = NeighbourAttention(
                feat, model.attention_heads, model.attention_dim, model.attention_temperature
            )
            feat = feat + self.attention.out_dim
        if self.actor_type == "graph":
            self.register_buffer("graph_edge_index", edge_index.reshape(2, -1).long(), persistent=False)
            self.graph_layers = nn.ModuleList(nn.Linear(feat, feat) for _ in range(model.graph_rounds))
            feat = 2 * feat
        if self.use_lstm:
            self.actor_lstm = nn.LSTM(feat, self.lstm_cell_size, num_layers=2, batch_first=True)
            feat = self.lstm_cell_size
        space = self.action_space
        n_actions = int(space.n) if hasattr(space, "n") else int(space.nvec.reshape(-1)[0])  # joint: MultiDiscrete
        self.pi = nn.Linear(feat, n_actions)

        # ---- critic (learner only)
        if not self.inference_only:
            critic = nn.ModuleDict()
            # Centralised critics read the state without the one-hot ids: a node's
            # position (MAAC) or its place in the graph (convMAAC) identifies it, and
            # dropping the ids keeps the convMAAC critic's size independent of N.
            node_dim = min(obs_dim, N_DYNAMIC_FEATURES)
            self.critic_node_dim = node_dim
            if self.critic_type == "maac":
                critic["body"] = mlp([n * node_dim] + critic_hidden)
                out = critic_hidden[-1]
            elif self.critic_type == "iac":
                critic["body"] = mlp([obs_dim] + critic_hidden)
                out = critic_hidden[-1]
            else:
                body = GraphEncoder(node_dim, n, edge_index, critic_hidden[0], model.gcn_hidden, impl=model.gcn_impl)
                # credit: difference reads each node's embedding beside the network's mean
                width = body.out_dim * (2 if self.node_values else 1)
                critic["body"] = nn.Sequential(body, mlp([width] + critic_hidden))
                out = critic_hidden[-1]
            if self.critic_lstm:
                critic["lstm"] = nn.LSTM(out, self.lstm_cell_size, num_layers=2, batch_first=True)
                out = self.lstm_cell_size
            critic["value"] = nn.Linear(out, 1)
            self.critic = critic

    # --------------------------------------------------------------- actor
    def agent_initial_state(self) -> dict[str, np.ndarray]:
        """One agent's initial LSTM state ``{"h", "c": [layers, cell]}`` (empty without the LSTM)."""
        if not self.use_lstm:
            return {}
        zeros = np.zeros((2, self.lstm_cell_size), dtype=np.float32)
        return {"h": zeros, "c": zeros.copy()}

    def get_initial_state(self) -> dict[str, np.ndarray]:
        return self.agent_initial_state()

    def graph_features(self, h: torch.Tensor, edge_index: torch.Tensor) -> torch.Tensor:
        """``actor: graph``: ``[h, g]`` for encodings ``h [..., N, D]`` over the graph ``edge_index [2, E]``."""
        g = h
        for layer in self.graph_layers:
            g = torch.relu(graph_propagate(layer(g), edge_index))
        return torch.cat([h, g], dim=-1)

    def graph_logits(self, obs: torch.Tensor, edge_index: torch.Tensor) -> torch.Tensor:
        """``actor: graph``: logits ``[..., N, A]`` of every node of ``obs [..., N, F]`` (the exported program)."""
        return self.pi(self.graph_features(self.actor_encoder(obs), edge_index))

    def _actor_features(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        own = obs["obs"]
        h = self.actor_encoder(own)
        if self.actor_type == "graph":
            if not obs.get("_joint"):
                raise ValueError(
                    "model.actor: 'graph' reads the whole network ([B, N, F]); a per-agent row does not say "
                    "which node it is (train with training.sampler: vector)"
                )
            edge_index = obs.get("edge_index")
            return self.graph_features(h, self.graph_edge_index if edge_index is None else edge_index)
        if self.actor_type != "comm":
            return h
        state = obs["state"]
        lead = own.shape[:-1]
        flat_state = state.reshape(-1, *state.shape[-2:])
        h_all = self.actor_encoder(flat_state)  # [B*, N, D]
        index = own.reshape(-1, own.shape[-1])[:, N_DYNAMIC_FEATURES:].argmax(-1)
        messages = self.attention(h.reshape(-1, h.shape[-1]), h_all, self.neighbours[index])
        return torch.cat([h, messages.reshape(*lead, -1)], dim=-1)

    def _forward(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        x = self._actor_features(batch[Columns.OBS])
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

    # -------------------------------------------------------------- critic
    def compute_values(self, batch: dict[str, Any], embeddings: Any = None) -> torch.Tensor:
        obs = batch[Columns.OBS]
        if self.node_values:
            raise ValueError(
                "model.credit: 'difference' / 'crew_difference' gives one value per node of a joint sample; the per-agent view's "
                "rows have none (train with training.sampler: vector)"
            )
        if self.critic_type == "iac":
            x = obs["obs"]
            lead = x.shape[:-1]
            feats = self.critic["body"](x.reshape(-1, x.shape[-1]))
        else:
            state = obs["state"][..., : self.critic_node_dim]
            lead = state.shape[:-2]
            flat = state.reshape(-1, *state.shape[-2:])
            if self.critic_type == "maac":
                flat = flat.reshape(flat.shape[0], -1)
            if "graph" in obs:  # trained on a family: each sample's own (padded) network
                encoder, head = self.critic["body"]
                graph = obs["graph"].reshape(-1, *obs["graph"].shape[-2:])
                # every agent of an env step holds the same state and graph: run the GCN once per step
                shared = distinct_rows(flat, graph)
                if shared is None:
                    feats = head(encoder.graph_forward(flat, graph))
                else:
                    first, inverse = shared
                    feats = head(encoder.graph_forward(flat[first], graph[first]))[inverse]
            else:
                feats = self.critic["body"](flat)
        if self.critic_lstm:
            feats = feats.reshape(*lead, -1)
            if feats.dim() == 2:  # no time axis: a batch of length-1 sequences
                feats = feats.unsqueeze(1)
            feats, _ = self.critic["lstm"](feats)
        return self.critic["value"](feats).reshape(lead)

    def get_non_inference_attributes(self) -> list[str]:
        return ["critic"]


class IndependentCategoricals:
    """Product of per-asset categoricals over logits ``[..., N, A]`` (the joint policy).

    ``logp``/``entropy``/``kl`` sum over assets; one vectorised torch
    Categorical replaces RLlib's per-component Python loop (TorchMultiCategorical).
    """

    def __init__(self, logits: torch.Tensor):
        self.logits = logits
        self.dist = torch.distributions.Categorical(logits=logits, validate_args=False)

    @classmethod
    def from_logits(cls, logits: torch.Tensor, **kwargs) -> "IndependentCategoricals":
        return cls(logits)

    def sample(self, *, sample_shape=()) -> torch.Tensor:
        return self.dist.sample(sample_shape)

    def rsample(self, *, sample_shape=()):
        raise NotImplementedError("IndependentCategoricals has no reparameterised sample")

    def logp(self, value: torch.Tensor, **kwargs) -> torch.Tensor:
        return self.agent_logp(value).sum(-1)

    def agent_logp(self, value: torch.Tensor) -> torch.Tensor:
        """Each asset's log-probability ``[..., N]`` (the IAC loss weighs each by its own advantage)."""
        return self.dist.log_prob(value.long())

    def entropy(self) -> torch.Tensor:
        return self.dist.entropy().sum(-1)

    def kl(self, other: "IndependentCategoricals") -> torch.Tensor:
        return torch.distributions.kl_divergence(self.dist, other.dist).sum(-1)

    def sample_and_logp(self, *, sample_shape=()):
        s = self.sample(sample_shape=sample_shape)
        return s, self.logp(s)

    def to_deterministic(self):
        from ray.rllib.core.distribution.torch.torch_distribution import TorchDeterministic

        return TorchDeterministic(loc=self.logits.argmax(-1))

    @staticmethod
    def required_input_dim(space, **kwargs) -> int:
        return int(np.sum(space.nvec))


class JointMaintenanceActorCritic(MaintenanceActorCritic):
    """The same actor and critic on the joint view: observation ``[B, N, F]``, actions ``[B, N]``.

    The shared actor is applied to every row (asset); the critic reads the
    array as the global state. A Dict observation (``{"obs": [.., F], ...}``)
    falls back to the per-agent behaviour, so evaluation and export drive it
    exactly like :class:`MaintenanceActorCritic`.

    With ``use_lstm`` (vector sampler) joint rows carry a time axis, ``obs [B, T, N, F]``,
    and the state is every asset's: ``{"h", "c": [B, N, layers, cell]}``; each asset's
    LSTM runs over its own sequence, the computation of the per-agent view.
    """

    def setup(self) -> None:
        model = read_model_config(self.model_config).model
        if model.use_lstm and model.actor == "graph":
            raise ValueError("model.use_lstm: not supported with model.actor: 'graph' yet")
        super().setup()

    def _as_dict(self, batch: dict[str, Any]) -> dict[str, Any]:
        obs = batch[Columns.OBS]
        if isinstance(obs, dict):
            return batch
        joint = dict(batch)
        state = obs
        if self.actor_type == "comm":  # every row attends over the whole network state
            state = obs.unsqueeze(-3).expand(*obs.shape[:-2], obs.shape[-2], *obs.shape[-2:])
        joint[Columns.OBS] = {"obs": obs, "state": state, "_joint": True}
        return joint

    def get_initial_state(self) -> dict[str, np.ndarray]:
        """The joint row's state: every asset's LSTM state, ``{"h", "c": [N, layers, cell]}``."""
        return {k: np.repeat(v[None], self.num_assets, axis=0) for k, v in self.agent_initial_state().items()}

    def _forward(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        joint = self._as_dict(batch)
        if joint is batch or not self.use_lstm:  # a Dict observation: the per-agent behaviour
            return super()._forward(joint, **kwargs)
        # joint rows with a time axis: obs [B, T, N, F], state {"h", "c": [B, N, layers, cell]};
        # each asset's actor LSTM runs over its own sequence, as in the per-agent view
        x = self._actor_features(joint[Columns.OBS])  # [B, T, N, D]
        b, t, n, d = x.shape
        state = joint[Columns.STATE_IN]
        h0, c0 = (state[k].reshape(b * n, *state[k].shape[2:]).transpose(0, 1).contiguous() for k in ("h", "c"))
        y, (h, c) = self.actor_lstm(x.transpose(1, 2).reshape(b * n, t, d), (h0, c0))
        y = y.reshape(b, n, t, -1).transpose(1, 2)  # [B, T, N, cell]
        layers, cell = h.shape[0], h.shape[2]  # torch: [layers, B * N, cell]
        state_out = {k: v.transpose(0, 1).reshape(b, n, layers, cell) for k, v in (("h", h), ("c", c))}
        return {Columns.ACTION_DIST_INPUTS: self.pi(y), Columns.STATE_OUT: state_out}

    def compute_values(self, batch: dict[str, Any], embeddings: Any = None) -> torch.Tensor:
        """The state's value ``[B]``; with ``model.critic: iac`` each asset's own, ``[B, N]`` (its row only)."""
        obs = batch[Columns.OBS]
        if isinstance(obs, dict):
            return super().compute_values(batch, embeddings)
        if self.critic_type == "iac":
            return self._asset_values(obs)
        if self.node_values:
            return self._node_values(obs)
        return super().compute_values({Columns.OBS: {"obs": obs, "state": obs}}, embeddings)

    def _node_values(self, obs: torch.Tensor) -> torch.Tensor:
        """convMAAC with ``model.credit: difference`` on joint rows ``[B, (T,) N, F]``: node ``i``'s value from
        its GCN embedding beside the mean over the network's nodes, ``[B, (T,) N]``."""
        encoder, head = self.critic["body"]
        state = obs[..., : self.critic_node_dim]
        lead = state.shape[:-1]
        h = encoder.node_embeddings(state.reshape(-1, *state.shape[-2:]))  # [B*, N, H]
        h = torch.cat([h, h.mean(dim=1, keepdim=True).expand_as(h)], dim=-1)
        return self.critic["value"](head(h)).reshape(lead)

    def _asset_values(self, obs: torch.Tensor) -> torch.Tensor:
        """IAC on joint rows ``[B, (T,) N, F]``: each asset's value from its own row, ``[B, (T,) N]``; with
        the critic LSTM each asset's runs over its own sequence (a row without a time axis: length 1)."""
        feats = self.critic["body"](obs)
        if self.critic_lstm:
            seq = feats if obs.dim() == 4 else feats.unsqueeze(1)  # [B, T, N, H]
            b, t, n, h = seq.shape
            y, _ = self.critic["lstm"](seq.transpose(1, 2).reshape(b * n, t, h))
            feats = y.reshape(b, n, t, -1).transpose(1, 2)
            if obs.dim() == 3:
                feats = feats.squeeze(1)
        return self.critic["value"](feats).squeeze(-1)

    def get_train_action_dist_cls(self):
        return IndependentCategoricals

    def get_exploration_action_dist_cls(self):
        return IndependentCategoricals

    def get_inference_action_dist_cls(self):
        return IndependentCategoricals
