"""Algorithms: PPO and an A2C (thesis Algorithm 3) on RLlib's new API stack.

Both share RLlib's PPO sampling and learner-connector pipeline (GAE with
``lambda_``; with ``lambda_ = 0`` the advantage is exactly the one-step TD error
``r + gamma V(O') - V(O)`` of thesis eq. 3.8; RLlib standardises advantages per
batch). They differ in the loss:

* :class:`CoopPPO`: RLlib's clipped-surrogate PPO loss (MAPPO-style updates
  when the module has a centralised critic).
* :class:`A2C`: ``-log pi(a|o) A + c_v (V - V_target)^2 - c_H H(pi)`` (thesis
  eq. 3.9-3.10), no ratio or clipping, one pass over each fresh batch: one
  gradient step by default, or several sequential steps when
  ``algorithm.minibatch_size`` is smaller than the batch.

Both learners give the actor and the critic separate Adam optimizers with
their own learning rates (thesis Table 3.5: actor 1e-4, critic 5e-4); RLlib
clips each optimizer's gradients by global norm (``grad_clip``). The optimizers are
torch's fused Adam (:func:`adam`). With
``learner_config_dict["smdp_discount"]`` both discount per env time step
across macro-actions (:mod:`rllib_ext.smdp`).

Checkpoints written by these algorithms carry ``coopmarl_experiment.json``:
the validated experiment config that produced them, so ``evaluate``,
``export`` and ``replay`` need nothing else.
"""

from __future__ import annotations

from typing import Any

import torch
from ray.rllib.algorithms.ppo import PPO, PPOConfig
from ray.rllib.algorithms.ppo.torch.ppo_torch_learner import PPOTorchLearner
from ray.rllib.core.columns import Columns
from ray.rllib.core.learner.learner import ENTROPY_KEY, POLICY_LOSS_KEY, VF_LOSS_KEY
from ray.rllib.evaluation.postprocessing import Postprocessing

from rllib_ext.checkpoints import init_modules_from, write_coopmarl_files
from rllib_ext.gradients import FusedFiniteCheckMixin
from rllib_ext.minibatches import IndexedMinibatchesMixin
from rllib_ext.smdp import SMDPLearnerMixin
from rllib_ext.training import resolve_trial_config

CRITIC_PREFIX = "critic"


def adam(params: list[torch.nn.Parameter], lr: float = 1e-3) -> torch.optim.Adam:
    """torch's Adam with ``fused=True``: one kernel over all of ``params`` per step.

    On CPU torch otherwise steps Adam one tensor at a time: for the maintenance modules (20
    tensors, 61,000 weights) a step took 0.97 ms that way and 0.25 ms fused (torch 2.13, one
    thread), and an A2C update steps two optimizers. The update is the same algorithm; the
    weights it gives differ from the per-tensor path's in the last bit of float32 rounding.
    """
    return torch.optim.Adam(params, lr=lr, fused=True)


class ConfiguredLRMixin:
    """A restored optimizer steps at the learning rate of this Learner's config, not the checkpoint's.

    torch's ``Optimizer.load_state_dict`` brings back ``param_groups`` with the ``lr`` they were
    saved with, and RLlib re-applies its lr schedule only after the next update, so that update
    would run at the checkpoint's rate. Population-based training restores a donor's checkpoint
    into a trial built from a mutated config: the optimizer state (Adam's ``exp_avg``,
    ``exp_avg_sq``, ``step``) is the donor's, the learning rate the new config's. Everything else
    a mutation can change (entropy coefficients, the Eccles lambda/beta targets, loss weights) is
    read from the config at every update and is never in a checkpoint.
    """

    def _set_optimizer_state(self, state) -> None:
        super()._set_optimizer_state(state)  # type: ignore[misc]  # a mixin: the Learner is further down the MRO
        for optimizer, schedule in self._optimizer_lr_schedules.items():
            self._set_optimizer_lr(optimizer, lr=float(schedule.get_current_value()))


class SeparateLRMixin(ConfiguredLRMixin):
    """Two optimizers per module: ``actor`` (everything but the critic) and ``critic``."""

    def configure_optimizers_for_module(self, module_id, config=None) -> None:
        module = self._module[module_id]
        named = list(module.named_parameters())
        critic = [p for n, p in named if n.split(".")[0] == CRITIC_PREFIX]
        actor = [p for n, p in named if n.split(".")[0] != CRITIC_PREFIX]
        extra = config.learner_config_dict
        self.register_optimizer(
            module_id=module_id,
            optimizer_name="actor",
            optimizer=adam(actor),
            params=actor,
            lr_or_lr_schedule=extra.get("actor_lr", config.lr),
        )
        if critic:
            self.register_optimizer(
                module_id=module_id,
                optimizer_name="critic",
                optimizer=adam(critic),
                params=critic,
                lr_or_lr_schedule=extra.get("critic_lr", config.lr),
            )


ENTROPY_FLOOR_KEY = "entropy_floor_penalty"
"""Learner metric: the mean over the batch of ``max(0, floor - H)`` (``algorithm.entropy_floor``)."""


def entropy_floor_penalty(entropy: torch.Tensor, mean, config) -> torch.Tensor | None:
    """``mean(max(0, floor - H_i))`` over the batch's decisions, or None without ``algorithm.entropy_floor``.

    ``entropy`` holds each sample's policy entropy as the loss sees it. On joint samples with
    per-agent semantics (``per_agent_mean`` = N) that is a sum over N agents, so it is divided by N
    first: the floor is per agent's decision in every view. Every decision below the floor is pushed
    up with weight ``entropy_floor_coeff`` (on top of ``entropy_coeff``); those above it are left
    alone. A decision with one legal action has entropy 0 and no gradient, so it pays a constant.
    """
    extra = config.learner_config_dict
    floor = extra.get("entropy_floor")
    if floor is None:
        return None
    per_agent = extra.get("per_agent_mean") or 1
    return mean(torch.relu(floor - entropy / per_agent))


class EntropyFloorMixin:
    """Adds ``entropy_floor_coeff * entropy_floor_penalty`` to the loss of every module."""

    def _add_entropy_floor(self, total, *, module_id, config, entropy, mean):
        penalty = entropy_floor_penalty(entropy, mean, config)
        if penalty is None:
            return total
        self.metrics.log_value((module_id, ENTROPY_FLOOR_KEY), penalty.detach(), window=1)  # type: ignore[attr-defined]
        return total + config.learner_config_dict["entropy_floor_coeff"] * penalty


def masked_mean(batch):
    """The batch mean over the samples that count (RLlib's ``LOSS_MASK``, when the batch has one)."""
    if Columns.LOSS_MASK not in batch:
        return torch.mean
    mask = batch[Columns.LOSS_MASK]
    num_valid = torch.sum(mask)

    def mean(x):
        return torch.sum(x[mask]) / num_valid

    return mean


class CoopTorchLearner(
    EntropyFloorMixin,
    FusedFiniteCheckMixin,
    IndexedMinibatchesMixin,
    SMDPLearnerMixin,
    SeparateLRMixin,
    PPOTorchLearner,
):
    """What both of our learners add to RLlib's PPO learner pipeline; each defines its own loss."""


class CoopPPOTorchLearner(CoopTorchLearner):
    """RLlib's PPO loss with separate actor / critic learning rates (and the optional entropy floor)."""

    def compute_loss_for_module(self, *, module_id, config, batch, fwd_out):
        total = super().compute_loss_for_module(module_id=module_id, config=config, batch=batch, fwd_out=fwd_out)
        if config.learner_config_dict.get("entropy_floor") is None:
            return total
        module = self.module[module_id].unwrapped()
        dist = module.get_train_action_dist_cls().from_logits(fwd_out[Columns.ACTION_DIST_INPUTS])
        return self._add_entropy_floor(
            total, module_id=module_id, config=config, entropy=dist.entropy(), mean=masked_mean(batch)
        )


class A2CTorchLearner(CoopTorchLearner):
    """Advantage actor-critic loss (thesis Algorithm 3) on the PPO pipeline."""

    def compute_loss_for_module(self, *, module_id, config, batch, fwd_out):
        module = self.module[module_id].unwrapped()
        mean = masked_mean(batch)
        dist = module.get_train_action_dist_cls().from_logits(fwd_out[Columns.ACTION_DIST_INPUTS])
        advantages = batch[Postprocessing.ADVANTAGES]
        entropy = dist.entropy()
        values = module.compute_values(batch, embeddings=fwd_out.get(Columns.EMBEDDINGS))
        vf_loss = torch.pow(values - batch[Postprocessing.VALUE_TARGETS], 2.0)
        if advantages.dim() > entropy.dim():
            # per-agent values on joint samples ([B, N], learner_config_dict["per_agent_values"]): each
            # agent's log-probability meets its own advantage; the sum over agents is what the per-agent
            # view adds up over its rows (per_agent_mean divides it by N below)
            pg = (-dist.agent_logp(batch[Columns.ACTIONS]) * advantages).sum(-1)
            vf_loss = vf_loss.mean(-1)
        else:
            pg = -dist.logp(batch[Columns.ACTIONS]) * advantages
        entropy_coeff = self.entropy_coeff_schedulers_per_module[module_id].get_current_value()
        policy_loss = mean(pg)
        mean_vf = mean(vf_loss)
        mean_entropy = mean(entropy)
        per_agent = config.learner_config_dict.get("per_agent_mean")
        if per_agent:  # joint samples, per-agent objective: logp and entropy are sums over the agents
            policy_loss = policy_loss / per_agent
            mean_entropy = mean_entropy / per_agent
        total = policy_loss + config.vf_loss_coeff * mean_vf - entropy_coeff * mean_entropy
        self.metrics.log_dict(
            {POLICY_LOSS_KEY: policy_loss, VF_LOSS_KEY: mean_vf, ENTROPY_KEY: mean_entropy},
            key=module_id,
            window=1,
        )
        return self._add_entropy_floor(total, module_id=module_id, config=config, entropy=entropy, mean=mean)


class CoopPPOConfig(PPOConfig):
    """PPOConfig that also carries the coopmarl experiment (written into checkpoints)."""

    def __init__(self, algo_class=None):
        super().__init__(algo_class=algo_class or CoopPPO)
        self.coopmarl_experiment: dict[str, Any] = {}

    def get_default_learner_class(self):
        return CoopPPOTorchLearner


class CoopmarlParamSpace:
    """Mixin for Algorithm classes: accept a coopmarl param space.

    Tune hands a trial ``{"coopmarl_experiment": raw, "grid": {...}}``; the
    AlgorithmConfig is rebuilt from it inside the trial (and for the resource
    request), see :func:`rllib_ext.training.resolve_trial_config`.
    """

    def __init__(self, config=None, env=None, **kwargs):
        super().__init__(config=resolve_trial_config(config), env=env, **kwargs)

    def setup(self, config) -> None:
        super().setup(config)  # type: ignore[misc]  # the Algorithm class this mixes into
        init_modules_from(self)  # training.init_from; a trial restoring its own checkpoint overwrites this

    @classmethod
    def default_resource_request(cls, config):
        return super().default_resource_request(resolve_trial_config(config))


class CoopPPO(CoopmarlParamSpace, PPO):
    """PPO that accepts a coopmarl param space (see :mod:`rllib_ext.training`)."""

    @classmethod
    def get_default_config(cls) -> CoopPPOConfig:
        return CoopPPOConfig()

    def save_checkpoint(self, checkpoint_dir):
        result = super().save_checkpoint(checkpoint_dir)
        write_coopmarl_files(checkpoint_dir, self)
        return result


class A2CConfig(CoopPPOConfig):
    """A2C: one pass (``num_epochs = 1``) over each fresh batch, no ratio clipping."""

    def __init__(self, algo_class=None):
        super().__init__(algo_class=algo_class or A2C)
        self.num_epochs = 1
        self.lambda_ = 0.0
        self.use_kl_loss = False

    def get_default_learner_class(self):
        return A2CTorchLearner


class A2C(CoopPPO):
    @classmethod
    def get_default_config(cls) -> A2CConfig:
        return A2CConfig()


ALGORITHMS = {"ppo": (CoopPPO, CoopPPOConfig), "a2c": (A2C, A2CConfig)}
