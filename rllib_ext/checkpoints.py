"""The one owner of the coopmarl checkpoint layout, used by every Algorithm class.

A checkpoint is RLlib's own directory (``Algorithm.save_checkpoint``) plus::

    CHECKPOINT/
      coopmarl_experiment.json             the validated experiment that trained it
      learner_group/learner/rl_module/M/   each RLModule M (RLlib's layout)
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


def write_experiment(checkpoint_dir: str | Path, experiment: dict[str, Any] | None) -> None:
    """Store the experiment beside RLlib's files (``evaluate``, ``export`` and ``replay`` need nothing else)."""
    if experiment:
        Path(checkpoint_dir, EXPERIMENT_FILE).write_text(json.dumps(experiment, indent=2))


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
