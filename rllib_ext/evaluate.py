"""``coopmarl evaluate CHECKPOINT``: the domain metrics of a trained policy beside its heuristics.

The spine reads the experiment stored in the checkpoint and hands it to the
``evaluate`` hook of the domain that trained it (:mod:`rllib_ext.domains`).
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

from envs.common.config import ConfigError
from rllib_ext import domains
from rllib_ext.checkpoints import load_experiment


def evaluate(
    checkpoint: str | Path, episodes: int, seed: int, explore: bool = False, progress=None, **options
) -> dict[str, Any]:
    """Dispatch to the checkpoint's domain (``options``: evaluator extras, e.g. ``plot``).

    ``env`` (an :class:`rllib_ext.experiment` env section, ``coopmarl evaluate --env``): evaluate on that
    env instead of the trained one; it must be the checkpoint's env, and its domain's hook must take it.
    """
    experiment = load_experiment(checkpoint)
    domain = domains.get_domain(experiment.env.name)
    hook = domain.hook("evaluate")
    env = options.pop("env", None)
    if env is not None:
        if env.name != experiment.env.name:
            raise ConfigError(
                f"--env: env.name {env.name!r}, but the checkpoint was trained on {experiment.env.name!r}"
            )
        if "env_config" not in inspect.signature(hook).parameters:
            raise ConfigError(f"--env: {domain.name} checkpoints are evaluated on the env they trained on only")
        options["env_config"] = env.config
    return hook(checkpoint, experiment, episodes, seed, explore, progress, **options)
