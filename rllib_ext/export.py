"""``coopmarl export CHECKPOINT OUT_DIR``: an actor-only policy artefact.

Reads the shared actor RLModule from a coopmarl checkpoint, rebuilds it with
``inference_only=True`` (so the critic is never constructed, and its
parameters are not copied), wraps its forward pass in a module of flat
tensors in and out, and saves that as TorchScript (plus ONNX when the
``onnx`` package is importable). ``policy.json`` beside it describes the
artefact (see :mod:`rllib_ext.deploy`, the Ray-free loader, for the layout).

The TorchScript program is produced by ``torch.jit.trace`` of the RLModule's
own ``_forward`` (the very code ``forward_inference`` runs), so the artefact
computes what the trained actor computes; the export tests check equal greedy
actions, including the LSTM state carried across steps.
"""

from __future__ import annotations

import json
import platform
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from ray.rllib.core.columns import Columns
from torch import nn

from envs.common.config import ConfigError
from rllib_ext import deploy
from rllib_ext.evaluate import load_checkpoint

MODULE_ID = "shared"


class FlatActor(nn.Module):
    """``(obs[, state][, h, c]) -> logits[, h, c]`` around an RLModule's ``_forward``.

    ``obs [B, F]``; ``state [B, N, F]`` (communicating actor only); ``h, c
    [B, layers, cell]`` (LSTM only); ``logits [B, A]``. The LSTM runs one time
    step per call.
    """

    def __init__(self, module: nn.Module, needs_state: bool, recurrent: bool):
        super().__init__()
        self.module = module
        self.needs_state = needs_state
        self.recurrent = recurrent

    def forward(self, *inputs: torch.Tensor):
        obs = inputs[0]
        rest = list(inputs[1:])
        state = rest.pop(0) if self.needs_state else None
        if self.recurrent:
            obs_dict = {"obs": obs.unsqueeze(1)}
            if state is not None:
                obs_dict["state"] = state.unsqueeze(1)
            batch = {Columns.OBS: obs_dict, Columns.STATE_IN: {"h": rest[0], "c": rest[1]}}
            out = self.module._forward(batch)
            logits = out[Columns.ACTION_DIST_INPUTS].squeeze(1)
            return logits, out[Columns.STATE_OUT]["h"], out[Columns.STATE_OUT]["c"]
        obs_dict = {"obs": obs}
        if state is not None:
            obs_dict["state"] = state
        return self.module._forward({Columns.OBS: obs_dict})[Columns.ACTION_DIST_INPUTS]


def actor_only(module) -> nn.Module:
    """A copy of ``module`` built with ``inference_only=True`` carrying only the actor's weights."""
    drop = tuple(module.get_non_inference_attributes()) if hasattr(module, "get_non_inference_attributes") else ()
    actor = type(module)(
        observation_space=module.observation_space,
        action_space=module.action_space,
        inference_only=True,
        model_config=module.model_config,
    )
    weights = {k: v for k, v in module.state_dict().items() if k.split(".")[0] not in drop}
    actor.load_state_dict(weights, strict=True)
    actor.eval()
    leftover = [name for name, _ in actor.named_parameters() if name.split(".")[0] in drop]
    if leftover:
        raise RuntimeError(f"inference-only module still holds {leftover[0]}")
    return actor


def _space_json(space) -> dict[str, Any]:
    import gymnasium as gym

    if isinstance(space, gym.spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n)}
    if isinstance(space, gym.spaces.Box):
        def bound(x):
            v = float(np.asarray(x).reshape(-1)[0]) if np.all(np.asarray(x) == np.asarray(x).reshape(-1)[0]) else None
            return None if v is None or not np.isfinite(v) else v
        return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype),
                "low": bound(space.low), "high": bound(space.high)}
    if isinstance(space, gym.spaces.Dict):
        return {"type": "Dict", "spaces": {k: _space_json(s) for k, s in space.spaces.items()}}
    return {"type": type(space).__name__, "repr": repr(space)}


def _versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for name in ("coopmarl", "torch", "ray", "numpy", "gymnasium"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = "unknown"
    return out


def export(checkpoint: str | Path, out_dir: str | Path, onnx: bool | None = None) -> dict[str, Any]:
    """Write the artefact for ``checkpoint`` into ``out_dir``; returns its ``policy.json`` content."""
    module, experiment = load_checkpoint(checkpoint)
    if experiment.env.name != "maintenance":
        raise ConfigError(f"{checkpoint}: exporting {experiment.env.name!r} policies is not implemented yet")
    training = experiment.sections.get("training")
    if getattr(training, "agent_view", "per_agent") != "per_agent":
        raise ConfigError(f"{checkpoint}: exporting a training.agent_view: {training.agent_view!r} policy is not "
                          f"implemented yet (export works for the per-agent view)")
    from envs.common.config import to_mapping
    from envs.maintenance import MaintenanceCore
    from rllib_ext.maintenance_env import MaintenanceMultiAgentEnv

    out = Path(out_dir)
    if out.exists() and any(out.iterdir()) and not (out / deploy.ARTEFACT_FILE).is_file():
        raise ConfigError(f"{out}: exists and is not an exported policy; choose an empty or new directory")
    out.mkdir(parents=True, exist_ok=True)

    actor = actor_only(module)
    recurrent = bool(getattr(actor, "use_lstm", False))
    needs_state = getattr(actor, "actor_type", "local") == "comm"
    flat = FlatActor(actor, needs_state, recurrent).eval()

    env_config = experiment.env.config
    core = MaintenanceCore(env_config)
    core.reset(0)
    n = env_config.num_assets
    obs = torch.from_numpy(np.array(core.obs, dtype=np.float32))
    example: list[torch.Tensor] = [obs]
    names_in, names_out = ["obs"], ["logits"]
    if needs_state:
        example.append(obs.unsqueeze(0).expand(n, *obs.shape).contiguous())
        names_in.append("state")
    recurrent_spec = None
    if recurrent:
        init = actor.get_initial_state()
        layers, cell = init["h"].shape
        example += [torch.zeros(n, layers, cell), torch.zeros(n, layers, cell)]
        names_in += ["h", "c"]
        names_out += ["h", "c"]
        recurrent_spec = {"layers": int(layers), "cell_size": int(cell), "initial": "zeros",
                          "layout": "[batch, layers, cell]"}
    ts_name = f"{MODULE_ID}.pt"
    with warnings.catch_warnings(), torch.no_grad():
        # torch 2.13 marks TorchScript deprecated in favour of torch.export, and the LSTM's
        # input-size checks trace as constants (the sizes are fixed for a given artefact)
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        program = torch.jit.trace(flat, tuple(example), check_trace=False)
        torch.jit.save(program, str(out / ts_name))

    onnx_name = None
    if onnx is not False:
        onnx_name = _maybe_onnx(flat, tuple(example), names_in, names_out, out / f"{MODULE_ID}.onnx", required=bool(onnx))

    agents = list(MaintenanceMultiAgentEnv(to_mapping(env_config)).possible_agents)
    obs_space, action_space = actor.observation_space, actor.action_space
    params = sum(p.numel() for p in actor.parameters())
    meta = {
        "format": deploy.ARTEFACT_FORMAT,
        "format_version": deploy.ARTEFACT_VERSION,
        "env": {"name": experiment.env.name, "config": to_mapping(env_config)},
        "agents": agents,
        "agent_to_module": {a: MODULE_ID for a in agents},
        "observation": _space_json(obs_space["obs"]),
        "modules": {
            MODULE_ID: {
                "torchscript": ts_name,
                "onnx": onnx_name,
                "inputs": names_in,
                "outputs": names_out,
                "observation_space": _space_json(obs_space),
                "action_space": _space_json(action_space),
                "reads": ["obs", "state"] if needs_state else ["obs"],
                "recurrent": recurrent_spec,
                "actor": getattr(actor, "actor_type", "local"),
                "parameters": int(params),
                "parameter_names": [name for name, _ in actor.named_parameters()],
            }
        },
        "observation_preprocessing": {
            "type": "none",
            "detail": "the actor reads the agent's local observation vector exactly as the simulator emits it "
                      "(envs.maintenance core.obs row i for agent asset_i: noisy condition readings, operational "
                      "status, one-hot asset id); no observation filter or connector state is involved",
        },
        "action_selection": "greedy: argmax of logits (sample from softmax(logits) to explore)",
        "source_checkpoint": str(Path(checkpoint).resolve()),
        "experiment": experiment.raw,
        "versions": _versions(),
    }
    (out / deploy.ARTEFACT_FILE).write_text(json.dumps(meta, indent=2))
    return meta


def _maybe_onnx(flat: nn.Module, example, names_in, names_out, path: Path, required: bool) -> str | None:
    """ONNX beside the TorchScript when ``onnx`` is importable (TorchScript-based exporter)."""
    try:
        import onnx  # noqa: F401
    except ImportError:
        if required:
            raise ConfigError("--onnx: the onnx package is not installed") from None
        return None
    try:
        torch.onnx.export(flat, example, str(path), input_names=names_in, output_names=names_out,
                          dynamic_axes={name: {0: "batch"} for name in names_in + names_out}, dynamo=False)
    except Exception as err:  # an exporter gap must not cost the TorchScript artefact
        if required:
            raise
        print(f"export: ONNX export skipped ({type(err).__name__}: {err})")
        if path.exists():
            path.unlink()
        return None
    return path.name
