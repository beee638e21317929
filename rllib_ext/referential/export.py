"""The referential wing's ``export`` hook: every speaker and listener as TorchScript (+ ONNX) and plain tensors.

One program per agent (``<agent>.pt``): a ``torch.jit.trace`` of
:class:`FlatCommActor`, a flat tensors-in/logits-out wrapper around the
module's own trunk, head inputs and heads (the pieces ``forward_inference``
runs). Input contract (``modules.<agent>.inputs``, in that order; float32):

=====================  =====================================================
``image``              ``[B, 1, H, W]``: pixel / ``max_value`` (see ``image_preprocessing``)
``message``            listener only, ``[B, |M|]``: one-hot of the speaker's message
``message_received``   listener only, ``[B, 1]``: ones (the message has arrived)
``partner``            carousel only, ``[B, N]``: one-hot of the partner's index
                       (a speaker's listener, a listener's speaker)
=====================  =====================================================

Output: ``logits [B, |M|]`` (speaker) or ``[B, 2C - 1]`` (listener; the label
sum); the greedy action is their argmax. A multi-head agent keeps every head
in its one program: it evaluates all heads and returns, per row, the head
``(argmax(partner) - self_index) mod N`` (head 0 = the original partner), the
rule ``CommModule.head_index`` applies during training.

Each agent is also written as plain tensors (``<agent>.npz``, or
``.safetensors`` when that package is installed;
:func:`rllib_ext.export.save_weights`) with its JSON architecture
(:func:`rllib_ext.referential.weights.architecture`) in
``modules.<agent>.weights``: what ``coopmarl infer --weights-only`` loads,
running no code from the artefact. The export rebuilds every agent from those
files and checks that it reproduces ``forward_inference`` like the program.

What is left out, and why (decided from :mod:`rllib_ext.referential.modules`
and :mod:`rllib_ext.referential.learner`): the message-free listener policy
pi_bar_l(a|o) used by positive listening (L_pl) and trained by the
cross-entropy L_ce is *not a separate network*: it is the listener's own
trunk and heads run with the message inputs zeroed (``NO_MESSAGE_LOGITS``,
computed only in ``_forward_train``). So no parameter is learner-only; what
is learner-only is that second pass, and it is not in the program (nothing
at inference reads it). The head isolation (non-primary heads read detached
features) and ``copy_primary_head`` are training-time only and change no
inference output. Optimizer state is never exported. ``policy.json`` lists
every exported parameter name and, under ``learner_only``, the (empty) list
of checkpoint tensors the artefact leaves out, with this reason.
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from ray.rllib.core.columns import Columns
from torch import nn

from envs.common.config import ConfigError, to_mapping
from envs.referential.carousel import partners_at, phase_pairings, schedule_phase
from envs.referential.core import load_split
from rllib_ext.checkpoints import load_module
from rllib_ext.export import actor_only, maybe_onnx, save_torchscript, save_weights, space_json
from rllib_ext.referential.algorithm import STATE_FILE
from rllib_ext.referential.games import agent_names
from rllib_ext.referential.modules import CommModule, ListenerModule
from rllib_ext.referential.weights import architecture, load_agent

LEARNER_ONLY_REASON = (
    "The message-free listener policy pi_bar_l(a|o) of positive listening (L_pl) and its cross-entropy (L_ce) is "
    "the listener's own trunk and heads run with the message inputs zeroed (no_message_logits, computed only in "
    "ListenerModule._forward_train), not a separate head: no parameter is learner-only, and that second pass is "
    "not exported because inference never reads it. Per-head gradient isolation (detached features for "
    "non-primary heads) and copy_primary_head act only during training. Optimizer state is not exported."
)


def input_names(module: CommModule) -> list[str]:
    """The program's inputs, in order (the observation keys the module reads)."""
    names = ["image"]
    if isinstance(module, ListenerModule):
        names += ["message", "message_received"]
    if module.num_partners:
        names.append("partner")
    return names


class FlatCommActor(nn.Module):
    """``(image[, message, message_received][, partner]) -> logits`` around one speaker or listener.

    Runs the module's trunk, :meth:`CommModule.head_inputs` (message-conditioned)
    and heads. With several heads every head is applied to every row and row
    ``b`` keeps head :meth:`CommModule.head_index` (no data-dependent Python
    branch, so tracing keeps every head).
    """

    def __init__(self, module: CommModule, inputs: list[str]):
        super().__init__()
        self.module = module
        self.inputs = list(inputs)

    def forward(self, *tensors: torch.Tensor) -> torch.Tensor:
        module = self.module
        obs = dict(zip(self.inputs, tensors))
        features = module.trunk(obs["image"])
        x = torch.cat(module.head_inputs(obs, features, with_message=True), -1)
        if len(module.heads) == 1:
            return module.heads[0](x)
        every = torch.stack([h(x) for h in module.heads], 1)  # [B, heads, A]
        index = module.head_index(obs)
        return every.gather(1, index.view(-1, 1, 1).expand(-1, 1, every.shape[-1])).squeeze(1)


def example_inputs(module: CommModule, images: np.ndarray) -> dict[str, torch.Tensor]:
    """Observations for tracing and checking: real images, every partner id, varied messages."""
    b = images.shape[0]
    obs = {"image": torch.from_numpy(np.ascontiguousarray(images, dtype=np.float32))}
    if isinstance(module, ListenerModule):
        obs["message"] = torch.eye(module.num_messages)[torch.arange(b) % module.num_messages]
        obs["message_received"] = torch.ones(b, 1)
    if module.num_partners:
        obs["partner"] = torch.eye(module.num_partners)[torch.arange(b) % module.num_partners]
    return obs


def carousel_pairing(checkpoint: Path, config) -> dict[str, Any]:
    """The carousel's pairing rule, the original pairs and the pairs at the checkpoint's episode."""
    state_path = Path(checkpoint, STATE_FILE)
    episode = int(json.loads(state_path.read_text())["episodes"]) if state_path.is_file() else None
    out: dict[str, Any] = {
        "rule": "episode k is in phase p = min(k // episodes_per_partner, rotations + 1); in phase p speaker_i "
        "plays listener_{phase_pairings[p][i]} (phase 0 and the last phase: the original partner i)",
        "phase_pairings": phase_pairings(config).tolist(),
        "original": list(range(config.num_pairs)),
        "partner_input": "speaker_i's partner = one-hot of its listener's index; listener_j's partner = one-hot "
        "of its speaker's index",
        "infer_plays": "original (as coopmarl evaluate), the pairs at the checkpoint when they differ, and every "
        "speaker x listener pairing (pairwise_reward)",
        "checkpoint_episode": episode,
    }
    if episode is not None:
        out["checkpoint_phase"] = int(schedule_phase(config, episode))
        out["at_checkpoint"] = partners_at(config, episode).tolist()
    return out


def export(checkpoint: str | Path, experiment, out: Path, onnx: bool | None = None) -> dict[str, Any]:
    """The ``export`` hook: one program per speaker and listener in ``out``; the domain part of ``policy.json``."""
    env_name, config = experiment.env.name, experiment.env.config
    speakers, listeners = agent_names(env_name, config)
    data, dataset = load_split(config)
    validation = load_split(dataclasses.replace(config, split="validation"))[0]
    check_images = validation.float_images(np.arange(min(len(validation), 32)))
    modules: dict[str, Any] = {}
    learner_only: dict[str, list[str]] = {}
    roles = {a: "speaker" for a in speakers} | {a: "listener" for a in listeners}
    for agent in speakers + listeners:
        full = load_module(checkpoint, agent)
        actor = actor_only(full)
        if isinstance(actor, ListenerModule) != (roles[agent] == "listener"):
            raise ConfigError(f"{checkpoint}: module {agent!r} is a {type(actor).__name__}, not a {roles[agent]}")
        names = input_names(actor)
        flat = FlatCommActor(actor, names).eval()
        obs = example_inputs(actor, check_images)
        example = tuple(obs[k] for k in names)
        ts_name = f"{agent}.pt"
        save_torchscript(flat, example, out / ts_name)
        _check_program(out / ts_name, full, obs, example, agent)
        onnx_name = None
        if onnx is not False:
            onnx_name = maybe_onnx(flat, example, names, ["logits"], out / f"{agent}.onnx", required=bool(onnx))
        # the same agent as plain tensors + its architecture: `coopmarl infer --weights-only` runs no artefact code
        weights = save_weights(actor, out / agent)
        weights["architecture"] = architecture(actor, roles[agent], names)
        _check_weights(out, {"weights": weights, "inputs": names}, full, obs, agent)
        parameter_names = [n for n, _ in actor.named_parameters()]
        learner_only[agent] = sorted(set(full.state_dict()) - set(actor.state_dict()))
        modules[agent] = {
            "torchscript": ts_name,
            "onnx": onnx_name,
            "weights": weights,
            "role": roles[agent],
            "inputs": names,
            "outputs": ["logits"],
            "observation_space": space_json(actor.observation_space),
            "action_space": space_json(actor.action_space),
            "self_index": actor.self_index,
            "heads": len(actor.heads),
            "head_rule": (
                "(argmax(partner) - self_index) mod num_partners; head 0 = the original partner"
                if actor.multi_head
                else "single head (partner id, if any, is an input of it)"
            ),
            "parameters": int(sum(p.numel() for p in actor.parameters())),
            "parameter_names": parameter_names,
        }
    meta: dict[str, Any] = {
        "env": {"name": env_name, "config": to_mapping(config)},
        "agents": speakers + listeners,
        "roles": roles,
        "agent_to_module": {a: a for a in speakers + listeners},
        "speakers": speakers,
        "listeners": listeners,
        "num_messages": int(config.num_messages),
        "num_classes": int(data.num_classes),
        "num_actions": int(2 * data.num_classes - 1),
        "image_shape": [1, *data.image_shape],
        "multi_head": bool(experiment.sections["model"].multi_head),
        "image_preprocessing": {
            "type": "scale",
            "detail": "the dataset's uint8 image [H, W] as float32 pixel / max_value, channel-first [1, H, W] "
            "(envs.referential.data.ImageSplit.float_images): no mean/std normalisation, no resizing, "
            "no connector or filter state",
            "max_value": float(data.max_value),
            "dataset": dataset.get("dataset"),
            "source_dtype": "uint8",
        },
        "torch_threads": int(experiment.sections["algorithm"].torch_threads),
        "action_selection": "greedy: argmax of logits (speaker: the message; listener: the label sum)",
        "pairing": (
            carousel_pairing(Path(checkpoint), config)
            if env_name == "carousel"
            else {"rule": "one speaker, one listener", "original": [0], "infer_plays": "original"}
        ),
        "evaluation": {
            "split": "test unless --env names another split",
            "games_per_episode": "env.config.eval_batch_size per pair",
            "episode_seeds": "envs.common.stats.episode_seeds",
        },
        "learner_only": {"left_out_tensors": learner_only, "reason": LEARNER_ONLY_REASON},
        "modules": modules,
    }
    return meta


def _check_program(path: Path, module, obs: dict[str, torch.Tensor], example, agent: str) -> None:
    """The saved program must reproduce the RLModule's ``forward_inference`` on the example (every head)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # torch 2.13: TorchScript is deprecated
        program = torch.jit.load(str(path))
    with torch.no_grad():
        got = program(*example)
        want = module.forward_inference({Columns.OBS: obs})[Columns.ACTION_DIST_INPUTS]
    if not torch.allclose(got, want, rtol=1e-5, atol=1e-5):
        raise RuntimeError(
            f"export of {agent!r}: the traced program disagrees with forward_inference "
            f"(max |diff| {float((got - want).abs().max()):.3g})"
        )


def _check_weights(out: Path, spec: dict[str, Any], module, obs: dict[str, torch.Tensor], agent: str) -> None:
    """The agent rebuilt from the written tensors and architecture must reproduce ``forward_inference``."""
    rebuilt = load_agent(out, spec, agent)
    with torch.no_grad():
        got = rebuilt(*(obs[k] for k in spec["inputs"]))
        want = module.forward_inference({Columns.OBS: obs})[Columns.ACTION_DIST_INPUTS]
    if not torch.allclose(got, want, rtol=1e-5, atol=1e-5):
        raise RuntimeError(
            f"export of {agent!r}: the agent rebuilt from its weights disagrees with forward_inference "
            f"(max |diff| {float((got - want).abs().max()):.3g})"
        )
