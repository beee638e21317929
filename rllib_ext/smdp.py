"""Semi-Markov (macro-action) advantages: GAE with a discount of ``gamma ** k`` per decision.

In the warehouse an agent's decision lasts ``k`` warehouse steps (a worker's
walk to its target, a manager head's wait until its worker needs a new
target), and RLlib sums the rewards of those ``k`` steps into the decision's
reward. With one discount per *decision*, a decision that waits one step is
discounted like one that walks for twenty, so a short discount biases agents
towards many short decisions (waiting), and a long one makes returns span the
whole episode. Here the discount is per warehouse step:

    delta_t = R_t + gamma^{k_t} V(s_{t+1}) (1 - terminated_t) - V(s_t)
    A_t     = delta_t + (gamma^{k_t} lambda) A_{t+1}        (within an episode chunk)

``k_t`` (the macro-action's duration) is read from the ``elapsed`` entry of
the *next* observation, which the env fills with the warehouse steps since the
agent's previous observation (``model.smdp_discount``). Rewards inside a
macro-action are summed undiscounted, as the env delivers them.

:class:`SMDPAdvantageEstimation` replaces RLlib's ``GeneralAdvantageEstimation``
learner-connector piece (same batch layout: episodes elongated by one step by
``AddOneTsToEpisodesAndTruncate``, advantages standardised per module and
batch); :func:`smdp_value_targets` is the recursion on plain arrays.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from ray.rllib.connectors.common.numpy_to_tensor import NumpyToTensor
from ray.rllib.connectors.learner import GeneralAdvantageEstimation
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.apis.value_function_api import ValueFunctionAPI
from ray.rllib.evaluation.postprocessing import Postprocessing
from ray.rllib.utils.numpy import convert_to_numpy
from ray.rllib.utils.postprocessing.zero_padding import split_and_zero_pad_n_episodes

ELAPSED_KEY = "elapsed"
#: Extra model output of a joint sample with one reward per agent (``[N]`` per step), stored by
#: :class:`rllib_ext.vector_runner.VectorEnvRunner`; it replaces the shared reward in the recursion.
AGENT_REWARDS = "agent_rewards"


def smdp_value_targets(
    values: np.ndarray,
    rewards: np.ndarray,
    terminateds: np.ndarray,
    truncateds: np.ndarray,
    discounts: np.ndarray,
    lambda_: float,
) -> np.ndarray:
    """GAE value targets with a per-step discount ``discounts[t]`` (= gamma ** k_t).

    Same conventions as RLlib's ``compute_value_targets`` (terminated: no
    bootstrap; truncated: bootstrap but no propagation across the boundary);
    with ``discounts`` all equal to ``gamma`` it returns exactly its result.
    ``values`` may carry trailing axes (``[T, N]``: one value per agent of a
    joint sample); the other arrays are ``[T]`` and apply to every agent, except
    ``rewards``, which may also be ``[T, N]`` (a reward per agent).
    """
    values = np.asarray(values, dtype=np.float64)
    tail = (1,) * (values.ndim - 1)

    def per_step(x):
        return np.asarray(x, dtype=np.float64).reshape(-1, *tail)

    non_terminal = 1.0 - per_step(terminateds)
    propagate = non_terminal * (1.0 - per_step(truncateds))
    discounts = per_step(discounts)
    next_values = np.concatenate([values[1:], np.zeros_like(values[:1])])
    rewards = np.asarray(rewards, dtype=np.float64)
    if rewards.shape != values.shape:
        rewards = per_step(rewards)
    delta = rewards + discounts * non_terminal * next_values - values
    advantages = np.zeros_like(delta)
    running = np.zeros_like(values[0])
    for t in range(delta.shape[0] - 1, -1, -1):
        running = delta[t] + discounts[t] * lambda_ * propagate[t] * running
        advantages[t] = running
    return (advantages + values).astype(np.float32)


def unpad_sequences(data: np.ndarray, episode_lens: list[int], max_seq_len: int) -> np.ndarray:
    """``[B, max_seq_len, ...]`` rows (each episode split into rows of ``max_seq_len`` steps, the last one
    zero-padded, as RLlib lays out a stateful module's batch) -> the episodes' steps ``[sum(lens), ...]``.
    RLlib's own ``unpad_data_if_necessary`` takes ``[B, T]`` only; a joint sample's values are ``[B, T, N]``."""
    need = sum(-(-n // max_seq_len) for n in episode_lens)
    if need != data.shape[0]:
        raise ValueError(f"{data.shape[0]} sequence rows, but the episodes of lengths {episode_lens} fill {need}")
    out, row = [], 0
    for n in episode_lens:
        k = -(-n // max_seq_len)
        out.append(data[row : row + k].reshape(k * max_seq_len, *data.shape[2:])[:n])
        row += k
    return np.concatenate(out) if out else data.reshape(0, *data.shape[2:])


def step_discounts(elapsed: np.ndarray, gamma: float) -> np.ndarray:
    """``gamma ** elapsed[t + 1]`` for every row (the last row, a bootstrap slot, gets ``gamma``).

    ``elapsed[t]`` is the duration stored in row ``t``'s observation, i.e. the
    length of the macro-action that *ended* there; the row after a decision
    therefore holds that decision's ``k``. Rows that start an episode hold 0,
    which only ever pairs with a previous episode's bootstrap slot, whose
    result is masked out of the loss.
    """
    k = np.asarray(elapsed, dtype=np.float64).reshape(-1)
    nxt = np.append(k[1:], 1.0)
    return np.power(gamma, np.maximum(nxt, 1.0))


class SMDPAdvantageEstimation(GeneralAdvantageEstimation):
    """``GeneralAdvantageEstimation`` with the discount ``gamma ** k`` per decision (see module doc).

    Modules whose observations carry no ``elapsed`` entry get RLlib's
    constant-gamma GAE unchanged.
    """

    def __call__(self, *, rl_module, episodes, batch: dict[str, Any], **kwargs):
        device = None
        vf_preds = rl_module.foreach_module(
            func=lambda mid, module: (
                module.compute_values(batch[mid]) if mid in batch and isinstance(module, ValueFunctionAPI) else None
            ),
            return_dict=True,
        )
        for module_id, preds in vf_preds.items():
            if preds is None:
                continue
            module = rl_module[module_id]
            device = preds.device
            mb = batch[module_id]
            obs = mb[Columns.OBS]
            elapsed = obs.get(ELAPSED_KEY) if isinstance(obs, dict) else None
            lens: list[int] = []
            seq = 0  # a stateful module's batch is zero-padded rows of max_seq_len steps per episode
            if module.is_stateful():
                if elapsed is not None:
                    raise ValueError(f"module {module_id!r}: SMDP advantages do not support stateful modules")
                seq = module.model_config["max_seq_len"]
                lens = [
                    len(e)
                    for e in self.single_agent_episode_iterator(episodes, agents_that_stepped_only=False)
                    if e.module_id in (None, module_id)
                ]

            def flat(x, lens=lens, seq=seq):  # [B, T, ...] zero-padded sequences -> [sum(lens), ...]
                return unpad_sequences(convert_to_numpy(x), lens, seq) if seq else convert_to_numpy(x)

            values = flat(preds)
            if elapsed is not None:
                discounts = step_discounts(convert_to_numpy(elapsed), self.gamma)
            else:
                discounts = np.full(values.shape[0], self.gamma)
            agent_rewards = mb.get(AGENT_REWARDS)
            rewards = flat(mb[Columns.REWARDS] if agent_rewards is None else agent_rewards)
            if agent_rewards is not None and rewards.shape != values.shape:
                raise ValueError(
                    f"module {module_id!r}: {AGENT_REWARDS} of shape {rewards.shape} do not match the "
                    f"values {values.shape} (per-agent rewards need a value per agent: per_agent_values)"
                )
            targets = smdp_value_targets(
                values,
                rewards,
                flat(mb[Columns.TERMINATEDS]),
                flat(mb[Columns.TRUNCATEDS]),
                discounts,
                self.lambda_,
            )
            adv = targets - values
            adv = ((adv - adv.mean()) / max(1e-4, adv.std())).astype(np.float32)
            if seq:  # back to the batch's sequences
                adv, targets = (np.stack(split_and_zero_pad_n_episodes(x, lens, seq)) for x in (adv, targets))
            mb[Postprocessing.ADVANTAGES] = adv
            mb[Postprocessing.VALUE_TARGETS] = targets
        if self._numpy_to_tensor_connector is None:
            self._numpy_to_tensor_connector = NumpyToTensor(as_learner_connector=True, device=device)
        tensors = self._numpy_to_tensor_connector(
            rl_module=rl_module,
            batch={
                mid: {
                    Postprocessing.ADVANTAGES: mb[Postprocessing.ADVANTAGES],
                    Postprocessing.VALUE_TARGETS: mb[Postprocessing.VALUE_TARGETS],
                }
                for mid, mb in batch.items()
                if vf_preds.get(mid) is not None
            },
            episodes=episodes,
        )
        for mid, mb in tensors.items():
            batch[mid].update(mb)
        return batch


class SMDPLearnerMixin:
    """Swaps the learner pipeline's GAE piece for :class:`SMDPAdvantageEstimation` when
    ``learner_config_dict["smdp_discount"]`` is set, or ``["per_agent_values"]``: a module whose
    ``compute_values`` gives one value per agent of a joint sample (``[B, N]``), which RLlib's GAE
    flattens into one sequence (with no ``elapsed`` entry the discount is ``gamma``: plain GAE per agent)."""

    def build(self) -> None:
        super().build()
        wanted = [k for k in ("smdp_discount", "per_agent_values") if self.config.learner_config_dict.get(k)]
        if not wanted:
            return
        if self._learner_connector is None or not self.config.add_default_connectors_to_learner_pipeline:
            raise ValueError(f"{wanted[0]}: needs RLlib's default learner connectors (the GAE piece to replace)")
        self._learner_connector.remove("GeneralAdvantageEstimation")
        self._learner_connector.append(SMDPAdvantageEstimation(gamma=self.config.gamma, lambda_=self.config.lambda_))
