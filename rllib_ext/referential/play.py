"""Playing batches of referential games with speaker/listener RLModules, vectorised.

The referential game is a one-shot exchange (the speaker sends, the listener
answers, the episode ends), so REINFORCE needs no trajectories: a batch of
``B`` games per pair is played by one :class:`ReferentialCore` with
``N * B`` games and one forward pass per agent, instead of ``2 N B`` RLlib
env steps. Game ``g`` belongs to speaker ``g // B``; ``pairing[s]`` is the
listener speaker ``s`` plays with (the identity for the two-agent game).

:class:`GamePlayer` returns, per module, the observation/action/reward
arrays that the learner trains on, plus the per-game record for metrics. The
round itself (observation layout, turn order) is
:func:`rllib_ext.referential.games.play_round`, which the Ray-free deployment shares.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from ray.rllib.core.columns import Columns

from envs.referential.core import ReferentialCore
from rllib_ext.referential.games import pairwise_rewards, play_round


@dataclass
class PlayedBatch:
    """One round of ``N * B`` games: per-module training columns and the per-game record."""

    columns: dict[str, dict]
    messages: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    speaker_labels: np.ndarray
    targets: np.ndarray


class GamePlayer:
    """Plays rounds of games on ``core`` with the modules named ``speakers[i]`` / ``listeners[j]``."""

    def __init__(
        self,
        core: ReferentialCore,
        speakers: list[str],
        listeners: list[str],
        partner_ids: bool,
        generator: torch.Generator | None = None,
    ):
        if core.num_games % len(speakers):
            raise ValueError(f"num_games {core.num_games} is not a multiple of {len(speakers)} speakers")
        self.core = core
        self.speakers, self.listeners = list(speakers), list(listeners)
        self.n = len(speakers)
        self.per_pair = core.num_games // self.n
        self.partner_ids = partner_ids
        #: draws the sampled messages and answers (None: torch's global generator); a trainer
        #: that owns one can save and restore it, so a restored run samples what it would have.
        self.generator = generator

    def _act(self, module, obs: dict, greedy: bool, train: dict | None) -> np.ndarray:
        tensors = {k: torch.from_numpy(v) for k, v in obs.items()}
        batch = {Columns.OBS: tensors}
        if train is not None:  # a training round: the pass the learner will train on (rllib_ext.referential.modules)
            logits = module.play_pass(batch)
            train[id(obs)] = tensors
        else:
            with torch.no_grad():
                logits = module.forward_inference(batch)[Columns.ACTION_DIST_INPUTS]
        if greedy:
            return logits.argmax(-1).numpy()
        probs = torch.softmax(logits, -1)  # what Categorical(logits=...).sample() draws from
        return torch.multinomial(probs, 1, True, generator=self.generator).squeeze(-1).numpy()

    def play(
        self, modules, pairing: np.ndarray | None = None, greedy: bool = False, train: bool = False
    ) -> PlayedBatch:
        """Reset the core (continuing its random stream) and play one round of every game.

        ``train``: a round the Learner trains on next. Each module's training pass is kept for it
        (:meth:`CommModule.play_pass <rllib_ext.referential.modules.CommModule.play_pass>`), and the
        columns are torch tensors, the observations the very ones the pass read.
        """
        kept: dict | None = {} if train else None
        played = play_round(
            self.core,
            self.n,
            speak=lambda s, obs: self._act(modules[self.speakers[s]], obs, greedy, kept),
            listen=lambda j, obs: self._act(modules[self.listeners[j]], obs, greedy, kept),
            pairing=pairing,
            partner_ids=self.partner_ids,
        )
        b, rewards = self.per_pair, played.rewards

        def column(obs: dict, actions: np.ndarray, games) -> dict:
            out = {
                Columns.OBS: obs,
                Columns.ACTIONS: actions[games],
                Columns.REWARDS: rewards[games].astype(np.float32),
            }
            if kept is None:
                return out
            return {
                Columns.OBS: kept[id(obs)],
                Columns.ACTIONS: torch.from_numpy(out[Columns.ACTIONS]),
                Columns.REWARDS: torch.from_numpy(out[Columns.REWARDS]),
            }

        columns: dict[str, dict] = {}
        for s, mid in enumerate(self.speakers):
            columns[mid] = column(played.speaker_obs[s], played.messages, slice(s * b, (s + 1) * b))
        for j, mid in enumerate(self.listeners):
            columns[mid] = column(played.listener_obs[j], played.actions, played.listener_games[j])
        return PlayedBatch(columns, played.messages, played.actions, rewards, played.speaker_labels, played.targets)

    def pairwise_rewards(self, modules, greedy: bool = True) -> np.ndarray:
        """``[N, N]`` mean reward of speaker ``s`` with listener ``l`` (N cyclic shifts cover every pair)."""
        return pairwise_rewards(lambda pairing: self.play(modules, pairing, greedy=greedy), self.n)
