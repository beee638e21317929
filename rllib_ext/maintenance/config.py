"""The ``model`` section of a maintenance experiment (thesis 3.3.5.1, Table 3.5).

Pure dataclass: importing it loads neither Ray nor torch, so validating a
YAML file stays fast. The RLModule's ``model_config`` is the section as a
mapping (``envs.common.config.to_mapping``) plus the network's static facts
(:data:`GRAPH_KEYS`, from ``rllib_ext.maintenance.env.module_model_config``);
:func:`read_model_config` is the one way back from it to the typed section.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from envs.common.config import ConfigError, from_mapping, require
from rllib_ext.sizes import require_width, require_widths


@dataclass(frozen=True)
class MaintenanceModelSection:
    """The ``model`` section: actor and critic architecture (thesis 3.3.5.1)."""

    critic: Literal["maac", "convmaac", "iac"] = "convmaac"
    """Centralised FCN critic (``maac``), GCN critic (``convmaac``) or local critic (``iac``)."""
    actor: Literal["local", "comm", "graph"] = "local"
    """``local``: the actor reads its own observation. ``comm``: commMAAC, the actor also
    attends over its graph neighbours' encodings (thesis eq. 3.12-3.13). ``graph`` (ours, issue
    19): the actor also reads ``graph_rounds`` rounds of GCN messages from its neighbours in the
    network graph; no asset id needed and its parameters do not depend on N, so the exported
    actor runs on any network (it takes the graph as an input). Trains on the joint samples of
    ``training.sampler: vector`` or ``training.agent_view: joint``."""
    actor_hidden: tuple[int, ...] = (64, 64)
    """Widths of the actor's FCN layers (thesis: 2 layers)."""
    critic_hidden: tuple[int, ...] = (128, 128)
    """Widths of the critic's FCN layers (convMAAC: encoder and head)."""
    gcn_hidden: int = 64
    """Width of the two GCN layers (``convmaac``)."""
    use_lstm: bool = False
    """Put a 2-layer LSTM after the actor's FCN (thesis: yes; off by default because on
    this machine the FCN actor trains as well and twice as fast, see docs/results)."""
    critic_lstm: bool = False
    """Put a 2-layer LSTM after the critic's features too (requires ``use_lstm``)."""
    lstm_cell_size: int = 64
    """LSTM width."""
    attention_heads: int = 4
    """commMAAC: attention heads (M in eq. 3.13)."""
    attention_dim: int = 16
    """commMAAC: width of each head's query/key/value."""
    attention_temperature: float = 1.0
    """commMAAC: tau in eq. 3.12."""
    graph_rounds: int = 1
    """``actor: graph``: rounds of message passing (each a linear layer, one GCN propagation over
    the network graph with self loops, ReLU): a node hears its ``graph_rounds``-hop neighbourhood."""
    max_seq_len: int = 20
    """Length of the sequences the LSTM is trained on."""
    credit: Literal["shared", "difference", "crew_difference"] = "shared"
    """How each asset's action is credited (ours, issue 19). ``shared``: every asset learns from the
    shared reward (eq. 3.11), as in the thesis. ``difference``: asset ``i`` learns from its difference
    reward, the shared reward minus what it would have been had ``i`` been up and not visited
    (``envs.maintenance.core.MaintenanceCore.difference_rewards``), against a value of its own: the
    convMAAC critic reads out one value per node (its GCN embedding beside the network's mean), IAC
    its local one. At N = 1,000 a shared reward gives each asset's gradient the noise of the other 999.
    ``crew_difference``: the same, and a served request is also charged for the crew it took from the
    waiting ones when requests exceed the crews (``difference_rewards(crews=True)``).
    Trains on ``training.sampler: vector`` with per-agent semantics; ``maac`` is refused."""
    gcn_impl: Literal["sparse", "pyg"] = "sparse"
    """How the convMAAC critic runs its GCNConv layers: ``sparse`` propagates a whole batch
    with one sparse matmul per layer over the precomputed normalised adjacency (fast on
    CPU), ``pyg`` calls ``torch_geometric``'s GCNConv on the batch as one disconnected
    graph. Same function, same parameters (tested equal)."""

    def __post_init__(self) -> None:
        for name in ("actor_hidden", "critic_hidden"):
            value = getattr(self, name)
            require_widths(name, value)
        require_width("gcn_hidden", self.gcn_hidden)
        require_width("lstm_cell_size", self.lstm_cell_size)
        require(self.max_seq_len >= 1, "max_seq_len", self.max_seq_len, "must be >= 1")
        require(not self.critic_lstm or self.use_lstm, "critic_lstm", self.critic_lstm, "requires use_lstm: true")
        require(1 <= self.attention_heads <= 256, "attention_heads", self.attention_heads, "must be in [1, 256]")
        require_width("attention_dim", self.attention_dim)
        require(1 <= self.graph_rounds <= 4, "graph_rounds", self.graph_rounds, "must be in [1, 4]")
        require(self.attention_temperature > 0, "attention_temperature", self.attention_temperature, "must be > 0")


#: Keys of the RLModule's ``model_config`` that describe the network, not the ``model`` section.
GRAPH_KEYS = ("num_assets", "obs_dim", "edge_index")


@dataclass(frozen=True)
class ModuleSettings:
    """What a maintenance RLModule is built from: the typed ``model`` section and the network's facts."""

    model: MaintenanceModelSection
    num_assets: int
    """N, the number of assets (agents)."""
    obs_dim: int
    """F, the width of one agent's local observation."""
    edge_index: np.ndarray
    """``[2, E]`` int64 network graph (both directions) for the GCN critic and commMAAC."""


def read_model_config(model_config: Mapping[str, Any]) -> ModuleSettings:
    """An RLModule's ``model_config`` -> :class:`ModuleSettings` (ConfigError naming ``model.<key>``).

    Section keys that are absent take the section's defaults (one place holds
    them); keys that are neither section fields nor :data:`GRAPH_KEYS` are
    ignored, because RLlib merges its own (``vf_share_layers``, ...) into
    every module's ``model_config``.
    """
    names = {f.name for f in dataclasses.fields(MaintenanceModelSection)}
    section = from_mapping(
        MaintenanceModelSection, {k: v for k, v in model_config.items() if k in names}, prefix="model"
    )
    missing = [key for key in GRAPH_KEYS if key not in model_config]
    if missing:
        raise ConfigError(
            f"model_config: missing {missing[0]!r} (the network facts of rllib_ext.maintenance.env.module_model_config)"
        )
    edges = np.asarray(model_config["edge_index"], dtype=np.int64)
    if edges.size and (edges.ndim != 2 or edges.shape[0] != 2):
        raise ConfigError(f"model_config.edge_index: expected [2, E] (sources, targets), got shape {edges.shape}")
    return ModuleSettings(
        model=section,
        num_assets=int(model_config["num_assets"]),
        obs_dim=int(model_config["obs_dim"]),
        edge_index=edges.reshape(2, -1),
    )
