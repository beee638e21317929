"""Train an experiment in the test process: the validated experiment built into an Algorithm, no CLI or Tune."""

from __future__ import annotations

from pathlib import Path


def train_in_process(path: str | Path, iterations: int, overrides: list[str] | None = None) -> list[dict]:
    """``iterations`` results of the experiment at ``path`` with ``overrides`` (``key=value``); a local Ray
    this call started is shut down."""
    import ray

    from rllib_ext.experiment import load_experiment
    from rllib_ext.training import build_algorithm_config

    ours = not ray.is_initialized()  # build_algo starts a local Ray in this process if none runs
    algo = build_algorithm_config(load_experiment(path, overrides or ())).build_algo()
    try:
        return [algo.train() for _ in range(iterations)]
    finally:
        algo.stop()
        if ours:
            ray.shutdown()


def train_and_save(path: str | Path, overrides: list[str], iterations: int, checkpoint: Path) -> list[dict]:
    """``iterations`` results of the experiment at ``path`` with ``overrides`` (``key=value``), its Algorithm
    saved to ``checkpoint`` with the experiment written beside it (what ``coopmarl export`` reads); a local
    Ray this call started is shut down."""
    import ray

    from rllib_ext.checkpoints import write_experiment
    from rllib_ext.experiment import load_experiment
    from rllib_ext.training import build_algorithm_config

    experiment = load_experiment(path, overrides)
    ours = not ray.is_initialized()
    algo = build_algorithm_config(experiment).build_algo()
    try:
        results = [algo.train() for _ in range(iterations)]
        algo.save_to_path(str(checkpoint))
    finally:
        algo.stop()
        if ours:
            ray.shutdown()
    write_experiment(checkpoint, experiment.raw)
    return results
