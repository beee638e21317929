"""The one owner of the coopmarl checkpoint layout, used by every Algorithm class.

A checkpoint is RLlib's own directory (``Algorithm.save_checkpoint``) plus::

    CHECKPOINT/
      coopmarl_experiment.json             the validated experiment that trained it
      learner_group/learner/rl_module/M/   each RLModule M (RLlib's layout)
      init_from.json                       a run started with training.init_from: what it loaded
      <domain state>.json                  what a domain's Algorithm holds beyond RLlib's state
                                           (binpack: alphazero_state.json, the Ranked-Reward
                                           buffer; referential: comm_state.json, the carousel)

RLlib restores modules by unpickling: load only checkpoints you trust.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from envs.common.config import ConfigError
from rllib_ext import experiment as exp_mod
from rllib_ext import training as tr  # noqa: F401  (registers the training sections)

EXPERIMENT_FILE = "coopmarl_experiment.json"
MODULES_SUBDIR = Path("learner_group", "learner", "rl_module")
#: What ``training.init_from`` loaded, written into each checkpoint of the run: the checkpoint it started from
#: and, per module, the parameters that kept their initial values (``training.init_from_mismatch: fresh``).
INIT_FROM_FILE = "init_from.json"


def write_experiment(checkpoint_dir: str | Path, experiment: dict[str, Any] | None) -> None:
    """Store the experiment beside RLlib's files (``evaluate``, ``export`` and ``replay`` need nothing else)."""
    if experiment:
        Path(checkpoint_dir, EXPERIMENT_FILE).write_text(json.dumps(experiment, indent=2))


def write_coopmarl_files(checkpoint_dir: str | Path, algo: Any) -> None:
    """What a coopmarl Algorithm adds to RLlib's checkpoint: the experiment and, for a run started with
    ``training.init_from``, what it loaded (:data:`INIT_FROM_FILE`)."""
    write_experiment(checkpoint_dir, getattr(algo.config, "coopmarl_experiment", None))
    record = getattr(algo, "coopmarl_init_from", None)
    if record:
        Path(checkpoint_dir, INIT_FROM_FILE).write_text(json.dumps(record, indent=1) + "\n")


def load_experiment(checkpoint: str | Path) -> exp_mod.Experiment:
    """The validated experiment stored in a coopmarl checkpoint; ConfigError if it is not one."""
    path = Path(checkpoint)
    if not path.is_dir():
        raise ConfigError(f"{path}: checkpoint directory not found")
    meta = path / EXPERIMENT_FILE
    if not meta.is_file():
        raise ConfigError(f"{path}: not a coopmarl checkpoint (missing {EXPERIMENT_FILE})")
    try:
        raw = json.loads(meta.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{meta}: corrupt experiment file ({err})") from None
    return exp_mod.validate(raw, meta)


def saved_iteration(checkpoint: str | Path) -> int:
    """The training iteration an RLlib checkpoint holds (``algorithm_state.pkl``); ConfigError if unreadable.

    Tune numbers a trial's checkpoint directories 0, 1, ... in the order it saved them, which says the
    iteration only while every save came ``checkpoint_every`` iterations after the last; this reads it.
    """
    import pickle

    path = Path(checkpoint, "algorithm_state.pkl")
    try:
        with open(path, "rb") as f:
            return int(pickle.load(f)["training_iteration"])
    except (OSError, EOFError, pickle.UnpicklingError, KeyError, TypeError, ValueError) as err:
        raise ConfigError(f"{path}: cannot read the checkpoint's training_iteration ({err})") from None


def checkpoints_by_iteration(trial: str | Path) -> dict[int, Path]:
    """``{iteration: checkpoint directory}`` of the checkpoints kept in a trial directory."""
    return dict(sorted((saved_iteration(c), c) for c in Path(trial).glob("checkpoint_*") if c.is_dir()))


def checkpoint_of_iteration(trial: str | Path, iteration: int | None = None) -> tuple[Path, int]:
    """The trial's kept checkpoint of ``iteration`` (None: its latest) and the iteration it holds.

    ConfigError naming the trial and the kept iterations when there is no such checkpoint.
    """
    kept = checkpoints_by_iteration(trial)
    if not kept:
        raise ConfigError(f"{trial}: no checkpoint_* kept in this trial directory")
    if iteration is None:
        iteration = max(kept)
    if iteration not in kept:
        raise ConfigError(f"{trial}: no checkpoint of iteration {iteration} (kept: {sorted(kept)})")
    return kept[iteration], iteration


def module_ids(checkpoint: str | Path) -> list[str]:
    """The RLModule ids stored in ``checkpoint``."""
    root = Path(checkpoint, MODULES_SUBDIR)
    return sorted(p.name for p in root.iterdir() if p.is_dir()) if root.is_dir() else []


def load_module(checkpoint: str | Path, module_id: str | None = None):
    """A bare RLModule (eval mode) from ``CHECKPOINT/learner_group/learner/rl_module/<module_id>``.

    Default module: ``shared`` (maintenance per-agent view), else ``default_policy``.
    """
    import torch  # noqa: F401  (RLModule restore needs torch loaded)
    from ray.rllib.core.rl_module.rl_module import RLModule

    root = Path(checkpoint, MODULES_SUBDIR)
    if module_id is None:
        module_id = (
            "shared" if (root / "shared").is_dir() or not (root / "default_policy").is_dir() else "default_policy"
        )
    module_dir = root / module_id
    if not module_dir.is_dir():
        raise ConfigError(f"{checkpoint}: no policy module {module_id!r} (missing {module_dir})")
    try:
        module = RLModule.from_checkpoint(str(module_dir.resolve()))  # pyarrow needs an absolute path
    except Exception as err:  # pickle/torch errors from a damaged checkpoint
        raise ConfigError(f"{module_dir}: cannot load the policy module ({type(err).__name__}: {err})") from None
    module.eval()
    return module


def check_init_from(path: str | Path) -> list[str]:
    """The module ids of the checkpoint that ``training.init_from`` names; ConfigError naming the key if it is
    not a coopmarl checkpoint with modules."""
    try:
        load_experiment(path)
    except ConfigError as err:
        raise ConfigError(f"training.init_from: {err}") from None
    ids = module_ids(path)
    if not ids:
        raise ConfigError(f"training.init_from: {path}: no RLModules (missing {Path(path, MODULES_SUBDIR)})")
    return ids


def _module_states(path: str | Path) -> dict[str, dict[str, Any]]:
    """``{module id: state dict}`` of every RLModule of the checkpoint at ``path``."""
    states = {}
    for module_id in check_init_from(path):
        try:
            states[module_id] = load_module(path, module_id).state_dict()
        except ConfigError as err:
            raise ConfigError(f"training.init_from: {err}") from None
    return states


def copy_matching(target_module: Any, source: dict[str, Any], module_id: str, mismatch: str) -> list[str]:
    """Load ``source`` (a state dict) into ``target_module`` by parameter name; the names kept fresh.

    A name the source lacks or holds with another shape is a ConfigError (``mismatch == "error"``) or keeps
    the target's value (``"fresh"``); a source module none of whose parameters fit is always an error.
    """
    own = target_module.state_dict()
    fresh = {
        name: f"{name} {list(value.shape)} (checkpoint: {list(source[name].shape) if name in source else 'none'})"
        for name, value in own.items()
        if name not in source or tuple(source[name].shape) != tuple(value.shape)
    }
    if fresh and mismatch == "error":
        raise ConfigError(
            f"training.init_from: module {module_id!r}: {len(fresh)} parameter(s) do not fit, first "
            f"{next(iter(fresh.values()))}; set training.init_from_mismatch: fresh to keep those at this run's "
            "initial values"
        )
    if own and len(fresh) == len(own):
        raise ConfigError(f"training.init_from: module {module_id!r}: no parameter of the checkpoint fits")
    target_module.load_state_dict({name: (own[name] if name in fresh else source[name]) for name in own})
    return list(fresh.values())


def modules_of(container: Any) -> dict[str, Any]:
    """``{module id: RLModule}`` of a Learner's or EnvRunner's module: a MultiRLModule's, or a single RLModule (the
    AlphaZero Learner's) as ``default_policy``, the id its checkpoint stores it under."""
    if hasattr(container, "keys"):
        return {module_id: container[module_id] for module_id in container.keys()}
    return {"default_policy": container}


def init_modules_from(algo: Any) -> None:
    """Apply ``training.init_from`` to a freshly set-up Algorithm: every Learner's modules, then the EnvRunners."""
    raw = getattr(algo.config, "coopmarl_experiment", None)
    if not raw:
        return
    training = tr.sections(exp_mod.validate(raw))[2]
    if training.init_from is None:
        return
    source = _module_states(training.init_from)

    def load(learner) -> dict[str, list[str]]:
        report = {}
        for module_id, module in modules_of(learner.module).items():
            if module_id not in source:
                raise ConfigError(
                    f"training.init_from: {training.init_from}: no module {module_id!r} (it has {sorted(source)})"
                )
            report[module_id] = copy_matching(module, source[module_id], module_id, training.init_from_mismatch)
        return report

    report: dict[str, list[str]] = {}
    for result in algo.learner_group.foreach_learner(load):
        if not result.ok:  # a remote Learner's error comes back as a value
            raise result.get()
        report = result.get()
    for module_id, fresh in report.items():
        loaded = "all parameters" if not fresh else f"all but {len(fresh)}, kept fresh: {'; '.join(fresh)}"
        print(f"training.init_from: module {module_id!r} takes {loaded} from {training.init_from}", flush=True)
    # written into every checkpoint of the run (a trial's stdout stays in Ray's worker logs)
    algo.coopmarl_init_from = {"init_from": str(training.init_from), "kept_fresh": report}
    if algo.env_runner_group is not None:
        algo.env_runner_group.sync_weights(from_worker_or_learner_group=algo.learner_group, inference_only=True)
