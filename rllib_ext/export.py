"""``coopmarl export CHECKPOINT OUT_DIR``: an actor-only policy artefact, for every domain.

The spine loads the experiment stored in the checkpoint, asks its domain's
``export`` hook (:mod:`rllib_ext.domains`) to write the actor programs into a
fresh staging directory, adds the common part of ``policy.json`` (format,
versions, the experiment, the source checkpoint) and only then moves the
staging directory into place, so a failed export never leaves new weights
under old metadata. :mod:`rllib_ext.deploy` is the Ray-free loader.

The helpers here are what every wing's hook uses: :func:`actor_only` (the
module rebuilt with ``inference_only=True``: no critic is constructed or
copied), :func:`save_torchscript` (``torch.jit.trace`` of a flat
tensors-in/tensors-out wrapper), :func:`save_weights` (plain tensors for
``infer --weights-only``) and :func:`maybe_onnx`. After the hook, the spine
records the SHA-256 of every file in ``policy.json`` (``files``), which
:func:`rllib_ext.deploy.read_metadata` checks before loading anything.
"""

from __future__ import annotations

import json
import platform
import shutil
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from envs.common.config import ConfigError
from rllib_ext import deploy, domains
from rllib_ext.checkpoints import load_experiment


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


def space_json(space) -> dict[str, Any]:
    import gymnasium as gym

    if isinstance(space, gym.spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n)}
    if isinstance(space, gym.spaces.Box):

        def bound(x):
            v = float(np.asarray(x).reshape(-1)[0]) if np.all(np.asarray(x) == np.asarray(x).reshape(-1)[0]) else None
            return None if v is None or not np.isfinite(v) else v

        return {
            "type": "Box",
            "shape": list(space.shape),
            "dtype": str(space.dtype),
            "low": bound(space.low),
            "high": bound(space.high),
        }
    if isinstance(space, gym.spaces.Dict):
        return {"type": "Dict", "spaces": {k: space_json(s) for k, s in space.spaces.items()}}
    return {"type": type(space).__name__, "repr": repr(space)}


def versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for name in ("coopmarl", "torch", "ray", "numpy", "gymnasium"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = "unknown"
    return out


def save_torchscript(flat: nn.Module, example: tuple[torch.Tensor, ...], path: Path) -> None:
    """Trace ``flat`` on ``example`` and save the TorchScript program at ``path``."""
    with warnings.catch_warnings(), torch.no_grad():
        # torch 2.13 marks TorchScript deprecated in favour of torch.export, and the LSTM's
        # input-size checks trace as constants (the sizes are fixed for a given artefact)
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        program = torch.jit.trace(flat, example, check_trace=False)
        torch.jit.save(program, str(path))


def export(checkpoint: str | Path, out_dir: str | Path, onnx: bool | None = None) -> dict[str, Any]:
    """Write the artefact for ``checkpoint`` into ``out_dir``; returns its ``policy.json`` content."""
    out = Path(out_dir)
    # the destination first (cheap, and nothing is loaded for a path that cannot be written)
    if out.is_symlink() or (
        out.exists() and (not out.is_dir() or (any(out.iterdir()) and not (out / deploy.ARTEFACT_FILE).is_file()))
    ):
        raise ConfigError(f"{out}: exists and is not an exported policy; choose an empty or new directory")
    if not out.parent.is_dir() and out.parent.exists():
        raise ConfigError(f"{out}: its parent {out.parent} is not a directory")
    experiment = load_experiment(checkpoint)
    domain = domains.get_domain(experiment.env.name)
    if not domain.capabilities.exportable:
        raise ConfigError(f"{checkpoint}: exporting {experiment.env.name!r} policies is not implemented yet")
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.export-", dir=out.parent))
    try:
        meta: dict[str, Any] = {"format": deploy.ARTEFACT_FORMAT, "format_version": deploy.ARTEFACT_VERSION}
        meta |= domain.hook("export")(checkpoint, experiment, staging, onnx)
        meta |= {
            "source_checkpoint": str(Path(checkpoint).resolve()),
            "experiment": experiment.raw,
            "versions": versions(),
        }
        # every file the hook wrote, hashed: deploy.read_metadata checks them before anything is loaded
        meta["files"] = file_hashes(staging)
        meta["weights_only"] = all(isinstance(spec.get("weights"), dict) for spec in meta["modules"].values())
        (staging / deploy.ARTEFACT_FILE).write_text(json.dumps(meta, indent=2, allow_nan=False))
        if out.exists():  # replace a previous export of the same directory as a whole
            backup = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            out.rename(backup / out.name)
            staging.rename(out)
            shutil.rmtree(backup, ignore_errors=True)
        else:
            staging.rename(out)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    return meta


def file_hashes(root: Path) -> dict[str, dict[str, Any]]:
    """``{relative posix path: {"sha256", "bytes"}}`` of every file under ``root`` but policy.json."""
    out = {}
    for path in sorted(root.rglob("*")):
        if path.is_symlink():
            raise RuntimeError(f"export: {path} is a symlink; an artefact holds plain files only")
        if path.is_file() and path.name != deploy.ARTEFACT_FILE:
            out[path.relative_to(root).as_posix()] = {"sha256": deploy.sha256(path), "bytes": path.stat().st_size}
    return out


def save_weights(module: nn.Module, path_stem: Path) -> dict[str, Any]:
    """The module's parameters and persistent buffers as plain tensors (no pickle, no code), for
    ``coopmarl infer --weights-only``: ``<stem>.safetensors`` when the ``safetensors`` package is
    installed, else ``<stem>.npz`` (numpy arrays; read back with ``allow_pickle=False``).
    Returns the ``file``/``format``/``tensors`` (name -> shape) part of a module's ``weights`` entry."""
    tensors = {name: t.detach().cpu().contiguous() for name, t in module.state_dict().items()}
    try:
        from safetensors.torch import save_file  # type: ignore[import-not-found]
    except ImportError:
        path = path_stem.with_suffix(".npz")
        np.savez(path, **{name: t.numpy() for name, t in tensors.items()})
        fmt = "npz"
    else:
        path = path_stem.with_suffix(".safetensors")
        save_file(tensors, str(path))
        fmt = "safetensors"
    return {"file": path.name, "format": fmt, "tensors": {name: list(t.shape) for name, t in tensors.items()}}


def maybe_onnx(
    flat: nn.Module, example, names_in, names_out, path: Path, required: bool, dynamic_axes: dict | None = None
) -> str | None:
    """ONNX beside the TorchScript when ``onnx`` is importable (TorchScript-based exporter).

    ``dynamic_axes``: ONNX's mapping of input/output names to their variable axes (default: axis 0
    of every input and output is the batch)."""
    try:
        import onnx  # noqa: F401
    except ImportError:
        if required:
            raise ConfigError("--onnx: the onnx package is not installed") from None
        return None
    try:
        torch.onnx.export(
            flat,
            example,
            str(path),
            input_names=names_in,
            output_names=names_out,
            dynamic_axes=dynamic_axes or {name: {0: "batch"} for name in names_in + names_out},
            dynamo=False,
        )
    except Exception as err:  # an exporter gap must not cost the TorchScript artefact
        if required:
            raise
        print(f"export: ONNX export skipped ({type(err).__name__}: {err})", file=sys.stderr)
        if path.exists():
            path.unlink()
        return None
    return path.name
