"""HSNAC / SNAC networks for warehouse order picking (thesis 4.5.2), with exact action masking.

Workers (:class:`WorkerActorCritic`, one module per worker type, shared by all
AGVs or all pickers): an actor of ``worker_hidden`` FC layers (thesis 2 x 64,
ReLU) over the worker's observation, a policy head over every target, and a
separate critic network of ``critic_hidden`` layers (built only on the
Learner). Optional distance bias (``distance_bias``, ours)::

    logits_a = pi(o)_a + w_d * distance_a + w_w * [distance_a == 0]

(``distance_a``: normalised shortest path from the worker to target ``a``; 0
only for its own location, i.e. waiting).

Manager (:class:`ManagerActorCritic`): a shared trunk of ``manager_hidden``
layers (thesis 3 x 128, ReLU) over the global observation, and a policy head
(``S`` sector logits) and a value head per worker, held as one ``Linear``
each and indexed by the worker's one-hot ``worker`` input. Each manager head
acts as its own RLlib agent (``mgr_<worker>``), so it has its own
advantages; all heads share the module's parameters.

Masking (both): ``masked = logits + clamp(log(mask), min=finfo.min)``; a masked
action's logit is ``finfo(float32).min`` below every legal logit, so softmax
gives it probability exactly 0 (``exp`` underflows) while entropies stay
finite. The env guarantees at least one legal action (see the fallback in
:mod:`envs.warehouse.hierarchy`).

Shapes: ``observations [B, F]``, ``action_mask [B, A]``, ``distance [B, A]``
(worker) or ``worker [B, W]`` (manager) -> logits ``[B, A]``, values ``[B]``.
With ``target_layout: legal`` a worker's entries are over ``L`` slots and
``targets [B, L]`` names each slot's location id: ``pi(o)_a`` is then
``W_pi[targets] . h + b_pi[targets]`` (the same ``Linear(hidden, A)`` gathered
per slot), so logits ``[B, L]`` hold the dense logits of the slots' targets.

``layout_free`` (ours, issue 19): the actors keep only their per-target and per-sector scorers,
``logits_a = scorer(action_features_a) [+ distance bias]`` and ``logits_s =
sector_scorer(sector_features_s)``; the FC trunks over ``observations`` are built for the critics
alone. Nothing an actor reads has a width set by the layout, so one actor runs on any warehouse.
"""

from __future__ import annotations

from typing import Any

import torch
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.apis import InferenceOnlyAPI, ValueFunctionAPI
from ray.rllib.core.rl_module.torch import TorchRLModule
from torch import nn

from rllib_ext.layers import mask_logits, mlp
from rllib_ext.warehouse.config import WarehouseModelSection


class WorkerActorCritic(TorchRLModule, ValueFunctionAPI, InferenceOnlyAPI):
    """Shared actor and separate critic of one worker type (AGV or picker).

    ``model_config``: the warehouse ``model`` section as a mapping (:meth:`WarehouseModelSection.from_model_config`);
    reads ``worker_hidden``, ``critic_hidden``, ``distance_bias``, ``distance_bias_init``, ``wait_bias_init``,
    ``action_scorer_hidden``.
    """

    def setup(self) -> None:
        cfg = WarehouseModelSection.from_model_config(self.model_config)
        obs_dim = int(self.observation_space["observations"].shape[0])
        hidden = list(cfg.worker_hidden)
        #: ``layout_free``: the logits are the per-target scorer's (and the distance bias): no input of the
        #: actor has a layout-sized width, so it runs on any warehouse
        self.layout_free = cfg.layout_free
        #: ``target_layout: legal``: the observation's ``targets`` name each slot's location id
        self.slotted = "targets" in self.observation_space.spaces and not self.layout_free
        if not self.layout_free:
            self.actor_encoder = mlp([obs_dim] + hidden)
            num_targets = (
                int(self.observation_space["targets"].high.max()) + 1 if self.slotted else int(self.action_space.n)
            )
            self.pi = nn.Linear(hidden[-1], num_targets)
        self.use_distance_bias = cfg.distance_bias
        if self.use_distance_bias:
            self.distance_weight = nn.Parameter(torch.tensor(float(cfg.distance_bias_init)))
            self.wait_weight = nn.Parameter(torch.tensor(float(cfg.wait_bias_init)))
        self.use_action_features = "action_features" in self.observation_space.spaces
        if self.layout_free and not self.use_action_features:
            raise ValueError("model.layout_free: the worker's observations have no action_features")
        if self.use_action_features:
            k = int(self.observation_space["action_features"].shape[-1])
            width = cfg.action_scorer_hidden
            self.action_scorer = nn.Sequential(nn.Linear(k, width), nn.ReLU(), nn.Linear(width, 1))
        if not self.inference_only:
            critic_hidden = list(cfg.critic_hidden)
            self.critic = nn.Sequential(mlp([obs_dim] + critic_hidden), nn.Linear(critic_hidden[-1], 1))

    def logits(self, obs: dict[str, torch.Tensor], legal_only: bool = False) -> torch.Tensor:
        """Masked logits ``[B, A]``.

        ``legal_only``: run the action scorer on the legal targets only (a few
        dozen of the ~1,300 at the thesis preset) and leave the others' score at
        0. A masked logit is ``finfo.min`` plus its unmasked value, which rounds
        to ``finfo.min`` either way, and its probability is exactly 0, so the
        logits, log-probabilities, entropies and gradients are those of the
        dense pass (to float rounding; tested). The training and exploration
        passes use it; ``_forward`` (inference, the exported artefact) stays dense.
        """
        if self.layout_free:
            x = torch.zeros_like(obs["action_mask"], dtype=torch.float32)
        else:
            h = self.actor_encoder(obs["observations"])
            if self.slotted:  # the policy head's rows of each slot's target: [B, L]
                idx = obs["targets"].long()
                x = torch.einsum("blh,bh->bl", self.pi.weight[idx], h) + self.pi.bias[idx]
            else:
                x = self.pi(h)
        if self.use_distance_bias:
            d = obs["distance"]
            x = x + self.distance_weight * d + self.wait_weight * (d == 0).to(x.dtype)
        if self.use_action_features:
            features = obs["action_features"]
            if legal_only and not self.slotted:
                legal = obs["action_mask"] > 0
                scores = x.new_zeros(x.shape)
                scores[legal] = self.action_scorer(features[legal]).squeeze(-1)
                x = x + scores
            else:
                x = x + self.action_scorer(features).squeeze(-1)
        return mask_logits(x, obs["action_mask"])

    def _forward(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        return {Columns.ACTION_DIST_INPUTS: self.logits(batch[Columns.OBS])}

    def _forward_exploration(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        return {Columns.ACTION_DIST_INPUTS: self.logits(batch[Columns.OBS], legal_only=True)}

    _forward_train = _forward_exploration

    def compute_values(self, batch: dict[str, Any], embeddings: Any = None) -> torch.Tensor:
        return self.critic(batch[Columns.OBS]["observations"]).squeeze(-1)

    def get_non_inference_attributes(self) -> list[str]:
        return ["critic"]


class ManagerActorCritic(TorchRLModule, ValueFunctionAPI, InferenceOnlyAPI):
    """Feudal manager: shared FC trunk, a sector-policy head and a value head per worker.

    ``model_config``: the warehouse ``model`` section as a mapping (reads ``manager_hidden``,
    ``action_scorer_hidden``) plus ``num_workers``; the sector count is the action space's ``n``.
    The value heads (``critic``) read the same trunk; on the Learner they get
    their own optimizer (the critic learning rate), the trunk and policy heads the actor's.
    """

    def setup(self) -> None:
        cfg = WarehouseModelSection.from_model_config(self.model_config)
        obs_dim = int(self.observation_space["observations"].shape[0])
        hidden = list(cfg.manager_hidden)
        self.num_workers = int(self.model_config["num_workers"])
        self.num_sectors = int(self.action_space.n)
        #: ``layout_free``: the logits are the per-sector scorer's alone; the trunk is the critic's
        self.layout_free = cfg.layout_free
        self.use_sector_features = "sector_features" in self.observation_space.spaces
        if self.layout_free and not self.use_sector_features:
            raise ValueError("model.layout_free: the manager's observations have no sector_features")
        if not self.layout_free:
            self.trunk = mlp([obs_dim] + hidden)
            self.pi = nn.Linear(hidden[-1], self.num_workers * self.num_sectors)
        if self.use_sector_features:
            k = int(self.observation_space["sector_features"].shape[-1])
            width = cfg.action_scorer_hidden
            self.sector_scorer = nn.Sequential(nn.Linear(k, width), nn.ReLU(), nn.Linear(width, 1))
        if not self.inference_only:
            if self.layout_free:  # the value heads on a trunk of their own (trained at the critic's rate)
                self.critic = nn.Sequential(mlp([obs_dim] + hidden), nn.Linear(hidden[-1], self.num_workers))
            else:
                self.critic = nn.Linear(hidden[-1], self.num_workers)

    def _head(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.trunk(obs["observations"])
        return h, obs["worker"].argmax(-1)

    def logits(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        if self.layout_free:
            return mask_logits(self.sector_scorer(obs["sector_features"]).squeeze(-1), obs["action_mask"])
        h, worker = self._head(obs)
        all_heads = self.pi(h).reshape(*h.shape[:-1], self.num_workers, self.num_sectors)
        idx = worker[..., None, None].expand(*worker.shape, 1, self.num_sectors)
        mine = torch.gather(all_heads, -2, idx).squeeze(-2)
        if self.use_sector_features:
            mine = mine + self.sector_scorer(obs["sector_features"]).squeeze(-1)
        return mask_logits(mine, obs["action_mask"])

    def _forward(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        return {Columns.ACTION_DIST_INPUTS: self.logits(batch[Columns.OBS])}

    def compute_values(self, batch: dict[str, Any], embeddings: Any = None) -> torch.Tensor:
        obs = batch[Columns.OBS]
        if self.layout_free:
            values = self.critic(obs["observations"])
        else:
            h, _ = self._head(obs)
            values = self.critic(h)
        return torch.gather(values, -1, obs["worker"].argmax(-1)[..., None]).squeeze(-1)

    def get_non_inference_attributes(self) -> list[str]:
        return ["critic"]
