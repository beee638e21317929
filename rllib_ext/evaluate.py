"""Evaluate a trained maintenance policy beside the heuristics on the same episode seeds.

The actor is loaded from a checkpoint as a bare RLModule (no Algorithm, no
EnvRunners) and driven with each agent's local observation only: the batch
handed to it holds ``obs`` and never ``state``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from envs.common.config import ConfigError
from envs.common.stats import episode_seeds, summarise
from envs.maintenance import MaintenanceCore, run_baseline
from envs.maintenance.evaluation import run_episode
from rllib_ext import experiment as exp_mod
from rllib_ext.algorithms import EXPERIMENT_FILE

MODULE_SUBDIR = Path("learner_group", "learner", "rl_module", "shared")


#: ``env.name`` -> evaluator(checkpoint_dir, experiment, episodes, seed, explore, progress) -> result dict
#: (the ``--json`` object of ``coopmarl evaluate``). Other domains register theirs.
EVALUATORS: dict[str, Any] = {}


def register_evaluator(env_name: str, fn) -> None:
    EVALUATORS[env_name] = fn


def load_experiment(checkpoint: str | Path) -> exp_mod.Experiment:
    """The validated experiment stored in a coopmarl checkpoint; ConfigError if it is not one."""
    import rllib_ext.training  # noqa: F401  (registers the training sections)

    path = Path(checkpoint)
    if not path.is_dir():
        raise ConfigError(f"{path}: checkpoint directory not found")
    meta = path / EXPERIMENT_FILE
    if not meta.is_file():
        raise ConfigError(f"{path}: not a coopmarl checkpoint (missing {EXPERIMENT_FILE})")
    try:
        raw = json.loads(meta.read_text())
    except json.JSONDecodeError as err:
        raise ConfigError(f"{meta}: corrupt experiment file ({err})") from None
    return exp_mod.validate(raw, meta)


def load_module(checkpoint: str | Path, module_id: str | None = None):
    """A bare RLModule (eval mode) from ``CHECKPOINT/learner_group/learner/rl_module/<module_id>``.

    Default module: ``shared`` (per-agent view), else ``default_policy`` (joint view).
    """
    import torch  # noqa: F401  (RLModule restore needs torch loaded)
    from ray.rllib.core.rl_module.rl_module import RLModule

    if module_id is None:
        root = Path(checkpoint, *MODULE_SUBDIR.parts[:-1])
        module_id = "shared" if (root / "shared").is_dir() or not (root / "default_policy").is_dir() else "default_policy"
    module_dir = Path(checkpoint, *MODULE_SUBDIR.parts[:-1], module_id)
    if not module_dir.is_dir():
        raise ConfigError(f"{checkpoint}: no policy module {module_id!r} (missing {module_dir})")
    try:
        module = RLModule.from_checkpoint(str(module_dir.resolve()))  # pyarrow needs an absolute path
    except Exception as err:  # pickle/torch errors from a damaged checkpoint
        raise ConfigError(f"{module_dir}: cannot load the policy module ({type(err).__name__}: {err})") from None
    module.eval()
    return module


def load_checkpoint(checkpoint: str | Path):
    """(shared actor RLModule, validated experiment) from a maintenance checkpoint."""
    experiment = load_experiment(checkpoint)
    return load_module(checkpoint), experiment


class ModulePolicy:
    """Maintenance policy ``core -> actions`` from a shared-parameter actor RLModule."""

    def __init__(self, module, explore: bool = False, seed: int = 0):
        import torch

        self.torch = torch
        self.module = module
        self.explore = explore
        self.use_lstm = bool(getattr(module, "use_lstm", False))
        self.generator = torch.Generator().manual_seed(seed)
        self._state = None

    def __call__(self, core: MaintenanceCore) -> np.ndarray:
        torch = self.torch
        from ray.rllib.core.columns import Columns

        obs = torch.from_numpy(np.array(core.obs, dtype=np.float32))
        n = obs.shape[0]
        batch: dict[str, Any] = {}
        comm = getattr(self.module, "actor_type", "local") == "comm"
        if self.use_lstm:
            if core.t == 0 or self._state is None:
                init = self.module.get_initial_state()
                self._state = {k: torch.from_numpy(v).unsqueeze(0).repeat(n, 1, 1) for k, v in init.items()}
            batch[Columns.OBS] = {"obs": obs.unsqueeze(1)}
            if comm:  # messages: the actor reads its neighbours' rows of the state
                batch[Columns.OBS]["state"] = obs.unsqueeze(0).expand(n, n, -1).unsqueeze(1)
            batch[Columns.STATE_IN] = self._state
        else:
            batch[Columns.OBS] = {"obs": obs}
            if comm:
                batch[Columns.OBS]["state"] = obs.unsqueeze(0).expand(n, n, -1)
        with torch.no_grad():
            out = self.module.forward_inference(batch)
        logits = out[Columns.ACTION_DIST_INPUTS].reshape(n, -1)
        if self.use_lstm:
            self._state = out[Columns.STATE_OUT]
        if self.explore:
            actions = torch.multinomial(torch.softmax(logits, -1), 1, generator=self.generator).squeeze(-1)
        else:
            actions = logits.argmax(-1)
        return actions.numpy().astype(np.int64)


def evaluate(checkpoint: str | Path, episodes: int, seed: int, explore: bool = False, progress=None,
             **options) -> dict[str, Any]:
    """Dispatch to the evaluator registered for the checkpoint's env (``options``: evaluator extras, e.g. ``plot``)."""
    experiment = load_experiment(checkpoint)
    if "maintenance" not in EVALUATORS:
        register_evaluator("maintenance", evaluate_maintenance)
    if "warehouse" not in EVALUATORS:
        from rllib_ext.warehouse_training import evaluate_warehouse

        register_evaluator("warehouse", evaluate_warehouse)
    if "referential" not in EVALUATORS:
        from rllib_ext.comm.registry import register_evaluators

        register_evaluators()
    if "binpack" not in EVALUATORS:
        from rllib_ext.alphazero import register as register_alphazero

        register_alphazero()
    fn = EVALUATORS.get(experiment.env.name)
    if fn is None:
        raise ConfigError(f"{checkpoint}: no evaluator for env {experiment.env.name!r} yet")
    return fn(checkpoint, experiment, episodes, seed, explore, progress, **options)


def evaluate_maintenance(checkpoint, experiment, episodes: int, seed: int, explore: bool = False,
                         progress=None, heuristics: tuple[str, ...] = ("corrective", "preventive")) -> dict[str, Any]:
    """Metrics of the checkpoint's policy and of the heuristics over the same ``episodes`` seeds."""
    module = load_module(checkpoint)
    config = experiment.env.config
    seeds = episode_seeds(seed, episodes)
    policy = ModulePolicy(module, explore=explore, seed=seed)
    core = MaintenanceCore(config)
    per_episode = []
    for i, s in enumerate(seeds):
        per_episode.append(run_episode(core, policy, s).metrics())
        if progress:
            progress(i + 1, len(seeds))
    result = {
        "policy": "learned" + ("-sampled" if explore else "-greedy"),
        "episodes": episodes,
        "seed": seed,
        "checkpoint": str(checkpoint),
        "metrics": summarise(per_episode),
        "baselines": {name: summarise(run_baseline(config, name, seeds)) for name in heuristics},
    }
    return result
