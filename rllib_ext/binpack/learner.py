"""The AlphaZero Learner: the loss of thesis eq. 3.3 on self-play samples.

    l = (v_theta(s) - z)^2 - pi_hat^T log pi_theta(s)

averaged over the minibatch, with ``z`` the ranked reward of the sample's
episode and ``pi_hat`` the MCTS visit distribution at ``s``. The policy term
is a cross-entropy over the masked logits: illegal actions have pi_hat = 0
and contribute nothing. Adam with the configured ``lr`` (RLlib's default
TorchLearner optimizer).
"""

from __future__ import annotations

import torch
from ray.rllib.core.columns import Columns
from ray.rllib.core.learner.learner import POLICY_LOSS_KEY, VF_LOSS_KEY
from ray.rllib.core.learner.torch.torch_learner import TorchLearner

from rllib_ext.gradients import FusedFiniteCheckMixin

POLICY_KEY = "mcts_policy"
TARGET_KEY = "ranked_reward"


def alphazero_loss(
    logits: torch.Tensor, values: torch.Tensor, mcts_policy: torch.Tensor, ranked_reward: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(value loss, policy loss) of eq. 3.3, each a minibatch mean; the loss is their sum."""
    value_loss = torch.mean((values - ranked_reward) ** 2)
    log_pi = torch.log_softmax(logits, dim=-1)
    # 0 * (-1e9) for illegal actions is 0; where() keeps a stray -inf from making NaN
    policy_loss = -torch.mean(torch.sum(torch.where(mcts_policy > 0, mcts_policy * log_pi, 0.0), dim=-1))
    return value_loss, policy_loss


class AlphaZeroTorchLearner(FusedFiniteCheckMixin, TorchLearner):
    def compute_loss_for_module(self, *, module_id, config, batch, fwd_out):
        value_loss, policy_loss = alphazero_loss(
            fwd_out[Columns.ACTION_DIST_INPUTS], fwd_out[Columns.VF_PREDS], batch[POLICY_KEY], batch[TARGET_KEY]
        )
        self.metrics.log_dict({VF_LOSS_KEY: value_loss, POLICY_LOSS_KEY: policy_loss}, key=module_id, window=1)
        return value_loss + policy_loss
