"""Load and run an exported policy artefact without Ray.

This module imports only the standard library, numpy, torch and ``envs``;
``coopmarl infer`` runs in a Python where ``import ray`` fails (tested). The
artefact is written by :mod:`rllib_ext.export`; its layout::

    OUT_DIR/
      policy.json      metadata: spaces, agent -> module mapping, inputs/outputs,
                       observation preprocessing, recurrent state, versions, and
                       ``files``: the SHA-256 and size of every other file
      <module>.pt      TorchScript of each module's actor (flat tensors in/out)
      <module>.onnx    the same as ONNX, only when ``onnx`` was importable
      <module>.safetensors | <module>.npz
                       the actor's weights as plain tensors (wings that offer
                       ``coopmarl infer --weights-only``; ``.npz`` when the
                       ``safetensors`` package is not installed), with the
                       architecture in ``modules.<id>.weights`` of policy.json

Each TorchScript program takes the tensors named in ``modules.<id>.inputs``
(in that order) and returns those in ``outputs``:

``obs``     ``[B, F]`` float32: row ``b`` is one agent's local observation;
``state``   ``[B, N, F]``: only for the communicating actor (``actor: comm``),
            the observations of the whole network (its neighbours' messages);
``h``, ``c`` ``[B, layers, cell]``: LSTM state in (and out); zeros at episode start;
``logits``  ``[B, A]``: unnormalised action log-probabilities; the greedy
            action is their argmax.

What loading executes: a TorchScript file is a *program* (``torch.jit.load``
does not unpickle arbitrary Python objects, but the program's code runs at
inference, with whatever it was written to do), so load artefacts you trust.
Before anything is loaded, :func:`read_metadata` checks that every file named
in ``policy.json`` lies inside the artefact directory (no absolute paths, no
``..``, no symlink out) and matches its recorded SHA-256; a mismatch is bad
input naming the file. The hashes catch corruption and a swapped file, not a
deliberate forger who rewrites ``policy.json`` too: they are not a signature.
``--weights-only`` (:func:`load_tensors`) reads plain tensors (safetensors, or
an ``.npz`` opened with ``allow_pickle=False``) into an actor rebuilt from the
JSON architecture by the wing's own code: no code from the artefact runs.
Checkpoints, by contrast, are pickles (RLlib's ``from_checkpoint``, used by
``evaluate`` and ``export``): loading one runs code, so only load your own.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from envs.common.config import ConfigError
from rllib_ext import domains

ARTEFACT_FILE = "policy.json"
ARTEFACT_FORMAT = "coopmarl-policy"
#: 2: ``files`` (SHA-256 of every file) is required and checked before loading.
ARTEFACT_VERSION = 2
#: Formats of the plain-tensor weights files (``--weights-only``).
WEIGHT_FORMATS = ("safetensors", "npz")


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def artefact_path(out_dir: str | Path, name: Any, what: str) -> Path:
    """``out_dir / name`` for a file name read from ``policy.json``; ConfigError naming ``what``
    unless it is a relative path that stays inside ``out_dir`` (no ``..``, no symlink leading out)."""
    root = Path(out_dir)
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{root / ARTEFACT_FILE}: {what}: expected a file name, got {name!r}")
    rel = Path(name)
    if rel.is_absolute() or ".." in rel.parts or name.startswith("~"):
        raise ConfigError(
            f"{root / ARTEFACT_FILE}: {what}: {name!r} is outside the artefact directory "
            f"(only plain relative names are allowed)"
        )
    path = root / rel
    if not os.path.realpath(path).startswith(os.path.realpath(root) + os.sep):
        raise ConfigError(f"{root / ARTEFACT_FILE}: {what}: {name!r} leads outside the artefact directory")
    return path


def _check_files(root: Path, meta: dict[str, Any]) -> None:
    """Every file ``policy.json`` lists exists inside ``root`` with its recorded SHA-256 and size, and
    every file a module names is one of them."""
    meta_path = root / ARTEFACT_FILE
    files = meta.get("files")
    if not isinstance(files, dict) or not files:
        raise ConfigError(f"{meta_path}: missing 'files' (the SHA-256 of every artefact file); re-export")
    for name, entry in files.items():
        path = artefact_path(root, name, f"files[{name!r}]")
        if not isinstance(entry, dict) or not isinstance(entry.get("sha256"), str):
            raise ConfigError(f"{meta_path}: files[{name!r}]: expected {{sha256, bytes}}, got {entry!r}")
        if not path.is_file():
            raise ConfigError(f"{root}: missing {name} (listed in {ARTEFACT_FILE})")
        if path.stat().st_size != entry.get("bytes", path.stat().st_size) or sha256(path) != entry["sha256"]:
            raise ConfigError(
                f"{path}: its SHA-256 does not match {ARTEFACT_FILE} (the file was modified, "
                f"truncated or replaced); re-export the policy"
            )
    modules = meta.get("modules")
    if not isinstance(modules, dict) or not modules:
        raise ConfigError(f"{meta_path}: missing 'modules' (module id -> its files and inputs)")
    for mid, spec in modules.items():
        if not isinstance(spec, dict):
            raise ConfigError(f"{meta_path}: modules[{mid!r}]: expected a mapping, got {spec!r}")
        named = [("torchscript", spec.get("torchscript")), ("onnx", spec.get("onnx"))]
        if isinstance(spec.get("weights"), dict):
            named.append(("weights.file", spec["weights"].get("file")))
        for key, name in named:
            if name is None and key != "torchscript":
                continue
            artefact_path(root, name, f"modules[{mid!r}].{key}")
            if name not in files:
                raise ConfigError(f"{meta_path}: modules[{mid!r}].{key}: {name!r} has no SHA-256 in 'files'")
        if not isinstance(spec.get("inputs"), list) or not all(isinstance(i, str) for i in spec["inputs"]):
            raise ConfigError(f"{meta_path}: modules[{mid!r}].inputs: expected a list of input names")


def read_metadata(out_dir: str | Path) -> dict[str, Any]:
    """``policy.json`` of an artefact; ConfigError naming the path if missing, corrupt or foreign."""
    path = Path(out_dir)
    meta_path = path / ARTEFACT_FILE
    if not path.is_dir():
        raise ConfigError(f"{path}: exported policy directory not found")
    if not meta_path.is_file():
        raise ConfigError(f"{path}: not an exported coopmarl policy (missing {ARTEFACT_FILE})")
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError as err:
        raise ConfigError(f"{meta_path}: corrupt metadata ({err})") from None
    if not isinstance(meta, dict) or meta.get("format") != ARTEFACT_FORMAT:
        raise ConfigError(f"{meta_path}: not a {ARTEFACT_FORMAT} file")
    if meta.get("format_version") != ARTEFACT_VERSION:
        raise ConfigError(
            f"{meta_path}: format_version {meta.get('format_version')!r} is not "
            f"{ARTEFACT_VERSION} (re-export with this coopmarl)"
        )
    env = meta.get("env")
    if not isinstance(env, dict) or not isinstance(env.get("name"), str) or not isinstance(env.get("config"), dict):
        raise ConfigError(f"{meta_path}: missing or malformed 'env' (expected {{name, config}})")
    _check_files(path, meta)
    return meta


def arch_int(arch: Any, key: str, where: str, minimum: int = 1, maximum: int = 1 << 20) -> int:
    """``arch[key]`` as an integer in ``[minimum, maximum]`` (not a bool), else a ConfigError naming ``where.key``:
    the check every weights-only architecture reader applies to its sizes."""
    value = arch.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or not minimum <= value <= maximum:
        raise ConfigError(f"{where}.{key}: expected an integer in [{minimum}, {maximum}], got {value!r}")
    return value


def check_rebuilt(exported: Any, rebuilt: Any, what: str = "network") -> None:
    """RuntimeError unless ``rebuilt`` (a weights-only rebuild, e.g. on torch's meta device) holds exactly the
    tensor names and shapes of ``exported``: checked at export, not first at infer."""
    want = {k: tuple(v.shape) for k, v in exported.state_dict().items()}
    got = {k: tuple(v.shape) for k, v in rebuilt.state_dict().items()}
    if want != got:
        diff = sorted(set(want.items()) ^ set(got.items()))[:3]
        raise RuntimeError(f"architecture: the rebuilt {what} differs from the exported one ({diff})")


def fit_tensors(tensors: dict[str, np.ndarray], expected: dict[str, Any], where: str) -> dict[str, Any]:
    """``tensors`` (from :func:`load_tensors`) as float32 torch tensors for ``load_state_dict``, or ConfigError
    unless they have exactly the names, shapes and a float dtype of the ``expected`` state dict."""
    import torch

    missing = sorted(set(expected) - set(tensors))
    extra = sorted(set(tensors) - set(expected))
    if missing or extra:
        raise ConfigError(
            f"{where}.file: the tensors do not fit the architecture (missing {missing[:3]}, unexpected {extra[:3]})"
        )
    state = {}
    for name, array in tensors.items():
        if tuple(array.shape) != tuple(expected[name].shape) or array.dtype.kind != "f":
            raise ConfigError(
                f"{where}.file: tensor {name!r} has shape {tuple(array.shape)} dtype {array.dtype}, "
                f"the architecture needs {tuple(expected[name].shape)} float"
            )
        state[name] = torch.from_numpy(np.ascontiguousarray(array, dtype=np.float32))
    return state


def load_tensors(out_dir: str | Path, weights: dict[str, Any], what: str) -> dict[str, np.ndarray]:
    """The plain tensors of a ``weights`` entry of ``policy.json`` (safetensors or a pickle-free ``.npz``)."""
    fmt = weights.get("format")
    path = artefact_path(out_dir, weights.get("file"), f"{what}.file")
    if fmt not in WEIGHT_FORMATS:
        raise ConfigError(
            f"{Path(out_dir) / ARTEFACT_FILE}: {what}.format: {fmt!r} is not one of {list(WEIGHT_FORMATS)}"
        )
    try:
        if fmt == "safetensors":
            try:
                from safetensors.numpy import load_file  # type: ignore[import-not-found]
            except ImportError:
                raise ConfigError(
                    f"{path}: reading safetensors weights needs the safetensors package (pip install safetensors)"
                ) from None
            return dict(load_file(str(path)))
        with np.load(path, allow_pickle=False) as archive:  # object arrays would need pickle: refused
            return {name: archive[name] for name in archive.files}
    except ConfigError:
        raise
    except Exception as err:  # truncated or foreign file
        raise ConfigError(f"{path}: cannot read the weights ({type(err).__name__}: {_first_line(err)})") from None


def _first_line(err: BaseException) -> str:
    """The first line of an error message (TorchScript errors carry their own multi-line traceback)."""
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


class ExportedModule:
    """One exported actor: ``step(inputs) -> logits`` with the recurrent state kept inside."""

    def __init__(self, out_dir: Path, module_id: str, spec: dict[str, Any]):
        import torch

        self.torch = torch
        self.module_id = module_id
        self.spec = spec
        path = artefact_path(out_dir, spec.get("torchscript"), f"modules[{module_id!r}].torchscript")
        if not path.is_file():
            raise ConfigError(f"{out_dir}: missing {spec['torchscript']} for module {module_id!r}")
        self.path = path
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)  # torch 2.13: TorchScript is deprecated
                self.program = torch.jit.load(str(path), map_location="cpu")
        except Exception as err:  # truncated or foreign file
            raise ConfigError(
                f"{path}: cannot load the TorchScript policy ({type(err).__name__}: {_first_line(err)})"
            ) from None
        self.program.eval()
        self.inputs = list(spec["inputs"])
        self.recurrent = spec.get("recurrent")
        self._state: tuple[Any, Any] | None = None

    def reset(self, batch: int) -> None:
        """Zero recurrent state for ``batch`` agents (episode start)."""
        if self.recurrent:
            shape = (batch, int(self.recurrent["layers"]), int(self.recurrent["cell_size"]))
            self._state = (self.torch.zeros(shape), self.torch.zeros(shape))

    def logits(
        self, obs: np.ndarray, state: np.ndarray | None = None, edge_index: np.ndarray | None = None
    ) -> np.ndarray:
        """``[B, A]`` logits for ``obs [B, F]`` (and the network state for ``comm`` actors, the
        network graph ``edge_index [2, E]`` for ``graph`` actors, whose rows are the graph's nodes)."""
        torch = self.torch
        obs_t = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        if self.recurrent and (self._state is None or self._state[0].shape[0] != obs_t.shape[0]):
            self.reset(obs_t.shape[0])
        args = []
        for name in self.inputs:
            if name == "obs":
                args.append(obs_t)
            elif name == "state":
                if state is None:
                    raise ValueError(f"module {self.module_id!r} needs the network state (actor: comm)")
                st = torch.as_tensor(np.asarray(state, dtype=np.float32))
                args.append(st.unsqueeze(0).expand(obs_t.shape[0], *st.shape) if st.dim() == 2 else st)
            elif name == "edge_index":
                if edge_index is None:
                    raise ValueError(f"module {self.module_id!r} needs the network graph (actor: graph)")
                args.append(torch.as_tensor(np.array(edge_index, dtype=np.int64).reshape(2, -1)))
            elif name == "h":
                args.append(self._state[0])
            elif name == "c":
                args.append(self._state[1])
            else:
                raise ConfigError(f"module {self.module_id!r}: unknown input {name!r} in {ARTEFACT_FILE}")
        with torch.no_grad():
            out = self.program(*args)
        if self.recurrent:
            logits, h, c = out
            self._state = (h, c)
        else:
            logits = out
        return logits.numpy()


def infer(
    out_dir: str | Path,
    env_name: str | None,
    env_config,
    episodes: int,
    seed: int,
    progress=None,
    mode: str | None = None,
    weights_only: bool = False,
) -> dict[str, Any]:
    """Run the artefact for ``episodes`` seeded episodes; the ``--json`` object of ``coopmarl infer``.

    Dispatches to the ``infer`` hook of the domain named in ``policy.json``;
    with ``env_config`` None the simulator config stored in the artefact is used.
    ``mode`` (``coopmarl infer --mode``): how to act, one of the artefact's
    ``infer_modes`` (passed to the hook as ``mode=``); an artefact without
    ``infer_modes`` offers none. ``weights_only`` (``--weights-only``): the
    actor is rebuilt from plain tensors, no TorchScript is loaded; only
    artefacts whose ``policy.json`` says ``weights_only: true`` offer it
    (passed to the hook as ``weights_only=True``).
    """
    meta = read_metadata(out_dir)
    exported_for = meta["env"]["name"]
    if env_name is not None and env_name != exported_for:
        raise ConfigError(f"env.name: {env_name!r} but the policy was exported for {exported_for!r}")
    domain = domains.get_domain(exported_for)
    options: dict[str, Any] = {}
    if mode is not None:
        modes = list(meta.get("infer_modes") or [])
        if mode not in modes:
            raise ConfigError(
                f"--mode: {mode!r} is not offered by this {exported_for} policy; "
                + (f"choose from {modes}" if modes else "it has no modes (valid values: none)")
            )
        options["mode"] = mode
    if weights_only:
        if meta.get("weights_only") is not True:
            raise ConfigError(
                f"--weights-only: this {exported_for} artefact has no plain-tensor weights (it was exported "
                f"before they were written); re-export it, or run it without --weights-only"
            )
        options["weights_only"] = True
    import torch

    meta_path = Path(out_dir) / ARTEFACT_FILE
    try:
        return domain.hook("infer")(meta, Path(out_dir), env_config, episodes, seed, progress, **options)
    except KeyError as err:  # a key the domain's artefact needs is missing from policy.json
        raise ConfigError(
            f"{meta_path}: missing key {err.args[0]!r} (edited or from another version; re-export the policy)"
        ) from None
    except torch.jit.Error as err:  # the program failed; its message carries a TorchScript traceback
        raise ConfigError(f"{out_dir}: an exported program failed: {_first_line(err)}") from None
