"""Independent REINFORCE learner with the Eccles et al. biases (thesis 5.1.2; docs/architecture.md).

One Learner holds every agent's module (speakers and listeners, independent
parameters, one Adam optimizer each: lr 3e-4, global-norm clip 1.0). Per module:

speaker::

    L_s = -sum_i log pi_s(m_i|o_i) r_i + ps_coeff * L_ps(lambda(t))

listener::

    L_l = -sum_i log pi_l(a_i|o_i, m_i) r_i + pl_coeff * L_pl + ce_coeff * L_ce
          - entropy_coeff * mean_i H(pi_l(.|o_i, m_i))

(:mod:`rllib_ext.referential.biases` has each term; all are sums over the batch except
the listener's entropy bonus, a batch mean, as in the author's code; with
``loss_reduction: mean`` the sums are divided by the batch size). The message reaches the
listener as a one-hot observation of a sampled symbol: no gradient crosses
the channel. ``lambda(t)`` follows the configured schedule in training
epochs; the driver passes ``t`` in the ``timesteps`` dict of every update
(key :data:`EPOCH_KEY`).
"""

from __future__ import annotations

from typing import Any

from ray.rllib.core.columns import Columns
from ray.rllib.core.learner.torch.torch_learner import TorchLearner

from rllib_ext.gradients import FusedFiniteCheckMixin
from rllib_ext.learners import ConfiguredLRMixin
from rllib_ext.referential import biases
from rllib_ext.referential.modules import NO_MESSAGE_LOGITS, ListenerModule

EPOCH_KEY = "comm_epoch"


class EcclesLearner(FusedFiniteCheckMixin, ConfiguredLRMixin, TorchLearner):
    """REINFORCE + positive signalling (speakers) / positive listening (listeners).

    Every loss weight is read from ``learner_config_dict`` at each update and a restored
    optimizer takes the config's ``lr`` (:class:`rllib_ext.learners.ConfiguredLRMixin`), so
    population-based training can change lr, lambda, beta, the entropy target and the listener's
    entropy coefficient through checkpoint-and-restore, keeping each agent's Adam state.
    """

    def build(self) -> None:
        super().build()
        self.epoch = 0.0

    def before_gradient_based_update(self, *, timesteps: dict[str, Any]) -> None:
        super().before_gradient_based_update(timesteps=timesteps)
        self.epoch = float(timesteps.get(EPOCH_KEY, 0.0))

    def current_entropy_weight(self) -> float:
        c = self.config.learner_config_dict
        return biases.entropy_weight(
            c["entropy_schedule"], c["entropy_weight"], self.epoch, c["entropy_schedule_epochs"]
        )

    def current_entropy_target_weight(self) -> float:
        """beta(t): the per-sample term's weight, scaled by the schedule when ``schedule_entropy_target``."""
        c = self.config.learner_config_dict
        if not c.get("schedule_entropy_target", False):
            return float(c["entropy_target_weight"])
        factor = biases.entropy_weight(c["entropy_schedule"], 1.0, self.epoch, c["entropy_schedule_epochs"])
        return float(c["entropy_target_weight"]) * factor

    def compute_loss_for_module(self, *, module_id, config, batch, fwd_out):
        c = config.learner_config_dict
        module = self.module[module_id].unwrapped()
        logits = fwd_out[Columns.ACTION_DIST_INPUTS]
        actions, rewards = batch[Columns.ACTIONS], batch[Columns.REWARDS].float()
        if c.get("reward_baseline", "none") == "batch_mean":
            rewards = rewards - rewards.mean()
        scale = 1.0 / logits.shape[0] if c.get("loss_reduction", "sum") == "mean" else 1.0
        policy_loss = scale * biases.reinforce_loss(logits, actions, rewards)
        entropy = biases.categorical_entropy(logits)
        if isinstance(module, ListenerModule):
            free = fwd_out[NO_MESSAGE_LOGITS]
            pl = scale * biases.positive_listening_loss(logits, free)
            ce = scale * biases.no_message_cross_entropy(logits, free)
            total = policy_loss + c["pl_coeff"] * pl + c["ce_coeff"] * ce - c["listener_entropy_coeff"] * entropy.mean()
            self.metrics.log_dict(
                {
                    "policy_loss": policy_loss,
                    "positive_listening_loss": pl,
                    "no_message_cross_entropy": ce,
                    "entropy": entropy.mean(),
                },
                key=module_id,
                window=1,
            )
            return total
        weight = self.current_entropy_weight()
        target_weight = self.current_entropy_target_weight()
        ps = scale * biases.positive_signalling_loss(logits, weight, target_weight, c["entropy_target"])
        total = policy_loss + c["ps_coeff"] * ps
        self.metrics.log_dict(
            {
                "policy_loss": policy_loss,
                "positive_signalling_loss": ps,
                "entropy": entropy.mean(),
                "batch_mean_entropy": biases.batch_mean_entropy(logits),
                "entropy_weight": weight,
                "entropy_target_weight": target_weight,
            },
            key=module_id,
            window=1,
        )
        return total
