"""Run exported speakers and listeners without Ray (``coopmarl infer``; the wing's ``infer`` hook).

Imports only the standard library, numpy, torch, ``envs``, :mod:`rllib_ext.deploy`
and the wing's Ray-free modules (:mod:`rllib_ext.referential.games`,
:mod:`rllib_ext.referential.weights`). The games are the ones ``coopmarl evaluate``
plays: ``--episodes`` batches of ``env.config.eval_batch_size`` games per pair, batch ``k`` drawn from
``np.random.default_rng(episode_seeds(seed, episodes)[k])``, on the **test**
split unless ``--env`` names another split; the same greedy agents (argmax of
the exported logits) and the same per-batch metrics
(:func:`rllib_ext.referential.games.batch_row`: ``accuracy``,
``effective_cardinality`` per speaker averaged, entropies, ``mean_reward``).
Carousel: the original pairs (as ``evaluate``), the pairs at the checkpoint's
episode when they differ (``current_partners``), and the pairwise reward
matrix of every speaker x listener pairing on the same games as ``evaluate``'s.

``weights_only`` (``coopmarl infer --weights-only``): every agent is rebuilt
from its plain tensors and JSON architecture
(:mod:`rllib_ext.referential.weights`) instead of loading its TorchScript
program; the same games, no code from the artefact runs. The result's
``loaded_from`` says which (``weights`` or ``torchscript``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import torch

from envs.common.config import ConfigError, from_mapping
from envs.common.stats import episode_seeds, summarise
from envs.referential.carousel import CarouselConfig
from envs.referential.core import ReferentialConfig, ReferentialCore, load_split
from rllib_ext.deploy import ARTEFACT_FILE, ExportedModule
from rllib_ext.referential.games import batch_row, pairwise_rewards, play_round
from rllib_ext.referential.weights import load_agent


class CommProgram:
    """One exported speaker or listener: ``logits_for(obs)`` with ``obs`` keyed by its input names.

    ``program``: the TorchScript program, or with ``weights_only`` the agent rebuilt from its plain
    tensors (:func:`rllib_ext.referential.weights.load_agent`, checked against ``meta``, the
    artefact's ``policy.json``); ``loaded_from`` says which. Both take the inputs in ``inputs`` order."""

    def __init__(
        self, out_dir: Path, module_id: str, spec: dict[str, Any], meta: dict[str, Any], weights_only: bool = False
    ):
        self.module_id = module_id
        self.loaded_from = "weights" if weights_only else "torchscript"
        self.program: Any
        if weights_only:
            self.program = load_agent(out_dir, spec, module_id, meta)
            self.inputs = list(spec["inputs"])  # load_agent checked that the architecture reads these
        else:
            exported = ExportedModule(out_dir, module_id, spec)
            self.program, self.inputs = exported.program, exported.inputs

    def logits_for(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        missing = [name for name in self.inputs if name not in obs]
        if missing:
            raise ConfigError(
                f"module {self.module_id!r}: the game gives no {missing[0]!r} input "
                f"(inputs in {ARTEFACT_FILE}: {self.inputs})"
            )
        args = [torch.as_tensor(np.asarray(obs[name], dtype=np.float32)) for name in self.inputs]
        with torch.no_grad():
            return self.program(*args).numpy()

    def greedy(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self.logits_for(obs).argmax(-1).astype(np.int64)


class ExportedAgents:
    """Every exported speaker and listener of an artefact, with the greedy ``speak``/``listen`` of a round."""

    def __init__(self, out_dir: str | Path, meta: dict[str, Any], weights_only: bool = False):
        self.out_dir = Path(out_dir)
        self.meta = meta
        self.speakers, self.listeners = list(meta["speakers"]), list(meta["listeners"])
        mapping = meta["agent_to_module"]
        specs = meta["modules"]
        missing = [a for a in self.speakers + self.listeners if mapping.get(a) not in specs]
        if missing:
            raise ConfigError(f"{self.out_dir / ARTEFACT_FILE}: agent {missing[0]!r} maps to no exported module")
        self.programs = {
            a: CommProgram(self.out_dir, mapping[a], specs[mapping[a]], meta, weights_only)
            for a in self.speakers + self.listeners
        }

    def speak(self, s: int, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self.programs[self.speakers[s]].greedy(obs)

    def listen(self, j: int, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self.programs[self.listeners[j]].greedy(obs)

    def play(self, core: ReferentialCore, pairing=None):
        return play_round(
            core,
            len(self.speakers),
            self.speak,
            self.listen,
            pairing,
            partner_ids=self.meta["env"]["name"] == "carousel",
        )


def env_config_for(meta: dict[str, Any], env_config):
    """The config infer plays: the artefact's own (on its test split) or ``env_config`` when it fits."""
    name = meta["env"]["name"]
    cls = CarouselConfig if name == "carousel" else ReferentialConfig
    if env_config is None:
        return dataclasses.replace(from_mapping(cls, meta["env"]["config"], prefix="env.config"), split="test")
    if not isinstance(env_config, cls):
        raise ConfigError(f"env.config: a {type(env_config).__name__} but the policy was exported for {name!r}")
    if env_config.num_messages != meta["num_messages"]:
        raise ConfigError(
            f"env.config.num_messages: {env_config.num_messages} but the exported agents use "
            f"{meta['num_messages']} messages"
        )
    if name == "carousel" and env_config.num_pairs != len(meta["speakers"]):
        raise ConfigError(
            f"env.config.num_pairs: {env_config.num_pairs} but the policy has {len(meta['speakers'])} pairs"
        )
    return env_config


def infer(
    meta: dict[str, Any],
    out_dir: Path,
    env_config,
    episodes: int,
    seed: int,
    progress=None,
    weights_only: bool = False,
) -> dict[str, Any]:
    """The ``infer`` hook: greedy games with the exported agents (no Ray; with ``weights_only`` no
    TorchScript either)."""
    config = env_config_for(meta, env_config)
    # as in training and coopmarl evaluate: small CNN batches run fastest single-threaded on a shared machine
    torch.set_num_threads(int(meta.get("torch_threads", 1)))
    agents = ExportedAgents(out_dir, meta, weights_only=weights_only)
    data, dataset = load_split(config)
    shape = [1, *data.image_shape]
    if shape != list(meta["image_shape"]):
        raise ConfigError(
            f"env.config.dataset: {config.dataset!r} has images {shape}, the exported agents read {meta['image_shape']}"
        )
    n = len(agents.speakers)
    carousel = meta["env"]["name"] == "carousel"
    current = meta.get("pairing", {}).get("at_checkpoint") if carousel else None
    if current is not None and list(current) == list(range(n)):
        current = None
    core = ReferentialCore(config, num_games=config.eval_batch_size * n, data=data)
    seeds = episode_seeds(seed, episodes)
    per_episode, per_episode_current = [], []
    for i, s in enumerate(seeds):
        core.rng = np.random.default_rng(s)  # the images coopmarl evaluate (and the heuristics) play for this seed
        per_episode.append(batch_row(agents.play(core), n))
        if current is not None:
            core.rng = np.random.default_rng(s)
            per_episode_current.append(batch_row(agents.play(core, np.asarray(current)), n))
        if progress:
            progress(i + 1, len(seeds))
    result: dict[str, Any] = {
        "policy": "exported-greedy",
        "loaded_from": "weights" if weights_only else "torchscript",
        "episodes": episodes,
        "seed": seed,
        "artefact": str(Path(out_dir)),
        "split": config.split,
        "dataset": dataset,
        "metrics": summarise(per_episode),
    }
    if carousel:
        pcore = ReferentialCore(config, num_games=config.eval_batch_size * n, data=data)
        pcore.rng = np.random.default_rng(seed)  # coopmarl evaluate's pairwise games
        result["pairwise_reward"] = pairwise_rewards(lambda pairing: agents.play(pcore, pairing), n).round(4).tolist()
        if current is not None:
            result["current_partners"] = {"pairing": list(current), "metrics": summarise(per_episode_current)}
    return result
