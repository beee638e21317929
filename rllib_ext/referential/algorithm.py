"""The Eccles REINFORCE algorithm on RLlib: config, Algorithm and the carousel's driver-side schedule.

:class:`Eccles` is an RLlib ``Algorithm`` whose Learner is
:class:`rllib_ext.referential.learner.EcclesLearner` (one local Learner holding
every speaker and listener module). Its ``training_step`` plays the games
itself, vectorised (:mod:`rllib_ext.referential.play`), instead of sampling through
EnvRunners: an episode of the referential game is one message and one
answer, so RLlib's per-episode machinery would cost far more than the game
(measured in ``benchmarks/comm_referential.py``). Each gradient step plays
``batch_size`` games per pair with the current policies (on-policy
REINFORCE) and hands them to ``LearnerGroup.update`` as a ``MultiAgentBatch``.

The carousel's partner schedule is owned here, on the driver: the episode
counter advances by ``batch_size`` per gradient step (one carousel episode
= one game per pair) and the pairing is
:func:`envs.referential.carousel.partners_at` of it. No EnvRunner keeps its
own counter, so nothing can drift. At episode 0, at every partner switch and
at the end of the schedule the pairwise reward matrix of all speaker x
listener pairings is measured (thesis Fig. 5.6); with ``head_init: copy``
the non-primary heads are initialised from the primary head at the first
switch (thesis 5.2.2). The counter, the switch history, the matrices and
the two random streams (the games drawn, the messages and answers sampled)
are saved with every checkpoint (``comm_state.json``), so a restored trial
trains exactly as the uninterrupted one would.

A local EnvRunner is still built (RLlib needs one for the spaces); its
modules are synced once per iteration, so an RLlib rollout of the env with
them plays the current policies.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
from ray.rllib.algorithms.algorithm import Algorithm
from ray.rllib.algorithms.algorithm_config import AlgorithmConfig
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch
from ray.rllib.utils.metrics import LEARNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME

from envs.common.config import from_mapping
from envs.referential import metrics as pm
from envs.referential.carousel import CarouselConfig, partners_at, schedule_phase, switch_episodes
from envs.referential.core import ReferentialConfig, ReferentialCore, load_split
from rllib_ext.checkpoints import write_coopmarl_files
from rllib_ext.learners import CoopmarlParamSpace
from rllib_ext.referential.biases import entropy_weight
from rllib_ext.referential.games import speaker_protocol
from rllib_ext.referential.learner import EPOCH_KEY, EcclesLearner
from rllib_ext.referential.modules import SpeakerModule
from rllib_ext.referential.play import GamePlayer
from rllib_ext.referential.plots import pairwise_heatmap

STATE_FILE = "comm_state.json"
SPLITS = ("train", "validation", "test")


class EcclesConfig(AlgorithmConfig):
    """AlgorithmConfig of :class:`Eccles`; ``comm`` holds the validated sections it needs."""

    def __init__(self, algo_class=None):
        super().__init__(algo_class=algo_class or Eccles)
        self.coopmarl_experiment: dict[str, Any] = {}
        self.comm: dict[str, Any] = {}
        self.lr = 3e-4
        self.grad_clip = 1.0
        self.grad_clip_by = "global_norm"

    def get_default_learner_class(self):
        return EcclesLearner

    def get_default_rl_module_spec(self):
        # Only fills gaps: the builder gives every agent its own complete spec.
        return RLModuleSpec(module_class=SpeakerModule)


class Eccles(CoopmarlParamSpace, Algorithm):
    """Independent REINFORCE speakers and listeners with the Eccles biases (accepts a coopmarl param space)."""

    @classmethod
    def get_default_config(cls) -> EcclesConfig:
        return EcclesConfig()

    # -------------------------------------------------------------- setup
    def setup(self, config) -> None:
        super().setup(config)
        comm = self.config.comm
        torch.set_num_threads(int(comm["algorithm"]["torch_threads"]))
        self.env_kind = comm["env_name"]
        self.env_config = from_mapping(
            CarouselConfig if self.env_kind == "carousel" else ReferentialConfig, comm["env_config"]
        )
        self.algo = comm["algorithm"]
        self.speakers, self.listeners = list(comm["speakers"]), list(comm["listeners"])
        self.num_pairs = len(self.speakers)
        self.partner_ids = self.env_kind == "carousel"
        b = self.algo["batch_size"]
        seed = int(comm["seed"])
        cfg = self.env_config
        train_split, self.dataset_metadata = load_split(_with_split(cfg, "train"))
        self.train_size = len(train_split)
        core = ReferentialCore(_with_split(cfg, "train"), num_games=b * self.num_pairs, data=train_split)
        core.reset(seed)  # seeds the game stream; every later reset continues it
        # The sampled messages and answers have their own generator, saved with each checkpoint
        # beside the game stream: a restored trial (Tune's pause and resume, PBT's exploit, a
        # replay's config switch) then trains on exactly what the uninterrupted one would have.
        self.sampler = torch.Generator().manual_seed(seed)
        self.player = GamePlayer(core, self.speakers, self.listeners, self.partner_ids, self.sampler)
        self.eval_players = {}
        for split in SPLITS:
            data, _ = load_split(_with_split(cfg, split))
            ecore = ReferentialCore(
                _with_split(cfg, split), num_games=self.algo["eval_games"] * self.num_pairs, data=data
            )
            self.eval_players[split] = GamePlayer(ecore, self.speakers, self.listeners, self.partner_ids)
        pcore = ReferentialCore(
            _with_split(cfg, "validation"),
            num_games=self.algo["pairwise_games"] * self.num_pairs,
            data=self.eval_players["validation"].core.data,
        )
        self.pairwise_player = GamePlayer(pcore, self.speakers, self.listeners, self.partner_ids)
        self.eval_seed = seed + 1_000_003
        self.updates_per_iteration = self.algo["updates_per_iteration"] or math.ceil(self.train_size / b)
        #: the learner trains on the play's own forward pass (rllib_ext.referential.modules); False recomputes it
        self.reuse_play_pass = True
        # driver-side schedule state (saved in checkpoints)
        self.updates = 0
        self.episodes = 0
        self.heads_copied = False
        self.pairwise_history: list[dict[str, Any]] = []
        self.events = (0, *switch_episodes(cfg)) if self.env_kind == "carousel" else ()
        self.next_event = 0

    # ------------------------------------------------------------ helpers
    @property
    def epoch(self) -> float:
        """Training epochs so far: speaker images seen / |train split| (the entropy schedule's t)."""
        return self.episodes / self.train_size  # each speaker sees one image per episode

    def pairing(self) -> np.ndarray:
        if self.env_kind != "carousel":
            return np.arange(self.num_pairs)
        return partners_at(self.env_config, self.episodes)

    def _on_learner(self, fn):
        """``fn(learner)`` on the (single, local) Learner."""
        return next(iter(self.learner_group.foreach_learner(fn))).get()

    def _modules(self):
        return self._on_learner(lambda learner: learner.module)

    def _on_events(self) -> None:
        """Carousel: record the pairwise matrix (and copy heads) at every schedule event reached."""
        while self.next_event < len(self.events) and self.episodes >= self.events[self.next_event]:
            episode = self.events[self.next_event]
            if self.next_event == 1 and self.config.comm["model"]["head_init"] == "copy" and not self.heads_copied:
                # thesis 5.2.2: after the first language, new heads start from the primary head
                self._on_learner(_copy_primary_heads)
                self.heads_copied = True
            self.pairwise_player.core.rng = np.random.default_rng(self.eval_seed)  # the same games at every event
            matrix = self.pairwise_player.pairwise_rewards(self._modules(), greedy=True)
            self.pairwise_history.append(
                {"episode": int(episode), "measured_at": int(self.episodes), "matrix": matrix.round(4).tolist()}
            )
            self._write_heatmap(matrix, episode)
            self.next_event += 1

    def _write_heatmap(self, matrix: np.ndarray, episode: int) -> None:
        # The trial directory in Tune's (local) storage, beside result.json; Tune does not
        # sync a trial's working directory by default. Outside Tune: the Trainable's logdir.
        storage = getattr(self, "_storage", None)
        logdir = getattr(storage, "trial_fs_path", None) if storage is not None else None
        if not logdir or not Path(logdir).is_dir():
            logdir = getattr(self, "logdir", None)
        if not logdir:
            return
        pairwise_heatmap(
            matrix, Path(logdir, f"pairwise_episode_{episode:08d}.png"), title=f"pairwise reward at episode {episode}"
        )

    # ------------------------------------------------------------ training
    def training_step(self) -> None:
        b = self.algo["batch_size"]
        rewards, per_pair = [], []
        phase = None
        for _ in range(self.updates_per_iteration):
            self._on_events()
            pairing = self.pairing()
            if self.env_kind == "carousel":
                phase = schedule_phase(self.env_config, self.episodes)
            played = self.player.play(self._modules(), pairing, train=self.reuse_play_pass)
            batch = MultiAgentBatch(
                {mid: SampleBatch(cols) for mid, cols in played.columns.items()}, env_steps=b * self.num_pairs
            )
            learner_results = self.learner_group.update(
                batch=batch,
                timesteps={EPOCH_KEY: self.epoch, NUM_ENV_STEPS_SAMPLED_LIFETIME: self.episodes * self.num_pairs},
            )
            self.metrics.aggregate(learner_results, key=LEARNER_RESULTS)
            self.updates += 1
            self.episodes += b
            rewards.append(float(played.rewards.mean()))
            per_pair.append(played.rewards.reshape(self.num_pairs, b).mean(1))
        self._on_events()
        self.env_runner_group.sync_weights(from_worker_or_learner_group=self.learner_group, inference_only=True)
        self._last_training = {
            "train_reward": float(np.mean(rewards)),
            "train_reward_per_pair": np.mean(per_pair, 0).round(4).tolist(),
            "updates": self.updates,
            "episodes": self.episodes,
            "epoch": self.epoch,
        }
        if phase is not None:
            self._last_training["phase"] = int(phase)

    # --------------------------------------------------------- evaluation
    def protocol_report(self) -> dict[str, Any]:
        """Greedy accuracy on each split, protocol metrics on a validation batch, carousel extras."""
        modules = self._modules()
        pairing = self.pairing()
        out: dict[str, Any] = dict(getattr(self, "_last_training", {}))
        for split, player in self.eval_players.items():
            played = _play_seeded(player, modules, pairing, self.eval_seed)  # the same batch every iteration
            out[f"{split}_accuracy"] = pm.accuracy(played.actions, played.targets)
            if split == "validation":
                out.update(speaker_protocol(played, self.num_pairs))
        a = self.algo  # lambda(t) at the reported epoch (the learner's last step used the epoch before it)
        out["entropy_weight"] = entropy_weight(
            a["entropy_schedule"], a["entropy_weight"], self.epoch, a["entropy_schedule_epochs"]
        )
        if self.env_kind == "carousel" and self.pairwise_history:
            last = self.pairwise_history[-1]
            out["pairwise_reward"] = last["matrix"]
            out["pairwise_episode"] = last["episode"]
        return out

    # -------------------------------------------------------- checkpoints
    def save_checkpoint(self, checkpoint_dir):
        result = super().save_checkpoint(checkpoint_dir)
        write_coopmarl_files(checkpoint_dir, self)
        state = {
            "updates": self.updates,
            "episodes": self.episodes,
            "heads_copied": self.heads_copied,
            "next_event": self.next_event,
            "pairwise_history": self.pairwise_history,
            "game_rng": self.player.core.rng.bit_generator.state,
            "sampler_rng": self.sampler.get_state().tolist(),
            "dataset": self.dataset_metadata,
        }
        Path(checkpoint_dir, STATE_FILE).write_text(json.dumps(state, default=_jsonable))
        return result

    def load_checkpoint(self, checkpoint_dir) -> None:
        super().load_checkpoint(checkpoint_dir)
        path = Path(checkpoint_dir, STATE_FILE)
        if path.is_file():
            state = json.loads(path.read_text())
            self.updates, self.episodes = int(state["updates"]), int(state["episodes"])
            self.heads_copied, self.next_event = bool(state["heads_copied"]), int(state["next_event"])
            self.pairwise_history = list(state["pairwise_history"])
            self.player.core.rng.bit_generator.state = state["game_rng"]
            if "sampler_rng" in state:  # absent from checkpoints written before it was saved
                self.sampler.set_state(torch.tensor(state["sampler_rng"], dtype=torch.uint8))


def _jsonable(x):
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x).__name__)


def _copy_primary_heads(learner) -> int:
    copied = 0
    for mid in learner.module.keys():
        module = learner.module[mid].unwrapped()
        if getattr(module, "multi_head", False):
            copied += module.copy_primary_head()
    return copied


def _with_split(cfg, split: str):
    return dataclasses.replace(cfg, split=split)


def _play_seeded(player: GamePlayer, modules, pairing, seed: int):
    player.core.rng = np.random.default_rng(seed)
    return player.play(modules, pairing, greedy=True)
