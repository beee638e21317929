"""``coopmarl train`` and ``coopmarl tune``: Ray Tune runs of an experiment file.

``train`` is a one-trial Tune run (so it gets the same TensorBoard logs,
checkpoints and results table as a sweep); ``tune`` expands ``tune.grid``.
Every grid point is validated before Ray starts, and a trial that the cluster
cannot schedule is an error before any trial is queued (no PENDING forever).
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import importlib.util
import itertools
import json
import math
import os
import sys
import time
import urllib.parse
from pathlib import Path
from typing import Any

import yaml

from envs.common.config import ConfigError
from envs.registry import EXTRA_ENV_VAR
from rllib_ext import domains, guards, tuning
from rllib_ext import experiment as exp_mod
from rllib_ext import training as tr
from rllib_ext.checkpoints import check_init_from


def grid_points(experiment: exp_mod.Experiment) -> list[dict[str, Any]]:
    """Every combination of ``tune.grid``, each validated as a full experiment."""
    tune_section: tr.TuneSection = experiment.sections.get("tune") or tr.TuneSection()
    keys = list(tune_section.grid)
    points = [dict(zip(keys, values)) for values in itertools.product(*(tune_section.grid[k] for k in keys))]
    for point in points:
        try:
            # validated and built: a value only the builder rejects fails here, not inside a trial
            resolved = exp_mod.validate(exp_mod.apply_grid(experiment.raw, point))
            tr.build_algorithm_config(resolved)
            init_from = tr.sections(resolved)[2].init_from
            if init_from is not None:  # a checkpoint to start from, read before Ray starts
                check_init_from(init_from)
        except ConfigError as err:
            raise ConfigError(f"tune.grid point {point}: {err}") from None
    return points


def absolute_init_from(experiment: exp_mod.Experiment) -> exp_mod.Experiment:
    """``experiment`` with ``training.init_from`` (and its ``tune.grid`` values) made absolute against the working
    directory: each trial runs in its own directory."""
    raw = copy.deepcopy(experiment.raw)

    def absolute(value: Any) -> Any:
        return str(Path(value).expanduser().resolve()) if isinstance(value, str) else value

    training = raw.get("training")
    if isinstance(training, dict) and training.get("init_from") is not None:
        training["init_from"] = absolute(training["init_from"])
    grid = (raw.get("tune") or {}).get("grid") if isinstance(raw.get("tune"), dict) else None
    if isinstance(grid, dict) and isinstance(grid.get("training.init_from"), list):
        grid["training.init_from"] = [absolute(v) for v in grid["training.init_from"]]
    return experiment if raw == experiment.raw else exp_mod.validate(raw, experiment.path)


def check_points_fit(experiment: exp_mod.Experiment, points: list[dict[str, Any]], cpus: float) -> int:
    """ConfigError naming the first grid point whose trial the cluster cannot schedule; the largest CPU need."""
    need = 1
    for point in points:
        training = tr.sections(exp_mod.validate(exp_mod.apply_grid(experiment.raw, point)))[2]
        try:
            tr.check_resources(training, cpus)
        except ConfigError as err:
            raise ConfigError(f"tune.grid point {point}: {err}" if point else str(err)) from None
        need = max(need, training.cpus_per_trial)
    return need


#: Seconds to wait for a TCP connection to ``--address`` before giving up. Ray's
#: own client retries an unreachable GCS for a minute or more.
CONNECT_TIMEOUT_S = 5.0


def check_reachable(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """ConfigError within ``timeout`` seconds when nothing listens at ``HOST:PORT`` (``auto`` is Ray's)."""
    import socket

    if address in ("auto", "local") or address.startswith("ray://"):
        return
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ConfigError(f"--address {address!r}: expected auto or HOST:PORT")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as err:
        raise ConfigError(
            f"--address {address!r}: no Ray cluster reachable there within {timeout:g}s ({err}); "
            f"start one with cluster/start_head.sh or omit --address for a local Ray"
        ) from None


def worker_runtime_env() -> dict[str, Any]:
    """The job's runtime env: a fixed Python hash seed in every Ray worker.

    RLlib iterates over sets of agent ids while sampling, so with Python's
    per-process hash randomisation two runs with the same ``training.seed``
    draw their actions in different agent orders and diverge from the first
    iteration. With ``PYTHONHASHSEED`` fixed (the driver's own value if set,
    else 0) a seeded CPU run repeats exactly (``coopmarl replay`` relies on it).
    """
    env_vars = {"PYTHONHASHSEED": os.environ.get("PYTHONHASHSEED") or "0"}
    # domains and simulators registered by name outside the package (plugins, tests)
    for var in (domains.EXTRA_DOMAINS_VAR, EXTRA_ENV_VAR):
        if os.environ.get(var):
            env_vars[var] = os.environ[var]
    return {"env_vars": env_vars}


def start_ray(address: str | None) -> float:
    """Connect to ``address`` (or start a local Ray sized to the machine); returns cluster CPUs."""
    import ray

    if ray.is_initialized():
        return float(ray.cluster_resources().get("CPU", 0))
    if address:
        os.environ.setdefault("RAY_AUTH_MODE", "token")  # Ray 2.60 heads use token auth
        check_reachable(address)
        try:
            ray.init(address=address, log_to_driver=False, runtime_env=worker_runtime_env())
        except Exception as err:  # ConnectionError, auth errors, timeouts
            raise ConfigError(f"--address {address!r}: cannot connect to a Ray cluster there ({err})") from None
    else:
        ray.init(
            num_cpus=tr.local_cpus(),
            include_dashboard=False,
            log_to_driver=False,
            runtime_env=worker_runtime_env(),
            # Ray starts one idle worker per CPU for the first driver, without this job's runtime env
            # (worker_runtime_env), so no trial or EnvRunner can use them: they only take CPU (about 2 s
            # of the 2 cores at each start) while the driver and the trial's own worker start.
            _system_config={"prestart_worker_first_driver": False},
        )
    return float(ray.cluster_resources().get("CPU", 0))


#: ``training.loggers`` entries that need a package beyond the core install -> (module, what to install).
LOGGER_PACKAGES: dict[str, tuple[str, str]] = {
    "tensorboard": ("tensorboardX", "tensorboardX"),
    "mlflow": ("mlflow", "coopmarl[mlflow]"),
    "wandb": ("wandb", "coopmarl[wandb]"),
}


def check_loggers(training: tr.TrainingSection) -> None:
    """ConfigError naming ``training.loggers`` and the package when a listed logger cannot be imported."""
    for logger in training.loggers:
        module, install = LOGGER_PACKAGES.get(logger, (None, None))
        if module and importlib.util.find_spec(module) is None:
            raise ConfigError(
                f"training.loggers: {logger!r} needs the {module} package, which is not installed "
                f"(pip install '{install}')"
            )


def storage_location(output_dir: str) -> tuple[str, Path | None]:
    """(Tune's ``storage_path``, the directory on this machine or None) for ``training.output_dir``.

    A plain path is resolved locally. A URI (``s3://bucket/runs``, ``file:///abs/runs``) is passed
    to Tune as the URI, not turned into a local ``s3:/bucket`` directory; a ``file://`` URI is also
    this machine's directory (its path), where coopmarl keeps its lock and config copy.
    """
    scheme, sep, _ = str(output_dir).partition("://")
    if not sep:
        local = Path(output_dir).expanduser().resolve()
        return str(local), local
    if scheme.lower() == "file":
        return str(output_dir).rstrip("/"), Path(urllib.parse.unquote(urllib.parse.urlparse(output_dir).path))
    return str(output_dir).rstrip("/"), None


def local_dir(storage: str | Path) -> Path:
    """Where files beside the experiments go on this machine (MLflow's default store, W&B's files):
    the local storage directory, or the working directory under remote storage."""
    return storage_location(str(storage))[1] or Path.cwd()


def check_storage(output_dir: str) -> None:
    """ConfigError naming ``training.output_dir`` when the local directory cannot hold experiments."""
    _, local = storage_location(output_dir)
    if local is None:
        return
    existing = next((p for p in (local, *local.parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise ConfigError(f"training.output_dir: {output_dir!r}: {existing} is a file, not a directory")
    if existing is not None and not os.access(existing, os.W_OK | os.X_OK):
        raise ConfigError(f"training.output_dir: {output_dir!r}: {existing} is not writable")


def mlflow_tracking_uri(storage: Path | str) -> str:
    """``$MLFLOW_TRACKING_URI``, else a local file store beside the experiment directories."""
    return os.environ.get("MLFLOW_TRACKING_URI") or (local_dir(storage) / "mlruns").as_uri()


def _mlflow_logger_class() -> type:
    """Tune's MLflowLoggerCallback, given only the numbers of each result row.

    RLlib repeats its whole AlgorithmConfig under ``config`` in every row; Tune's
    CSV and W&B loggers leave it out, its MLflow logger would log each number of
    it as a metric, and it parses strings as numbers (a trial id of digits
    becomes a metric). Without both, MLflow's metrics are the numeric result
    keys, named as in ``progress.csv``. (Built here so that this module imports no Ray.)
    """
    from numbers import Number

    from ray.air.integrations.mlflow import MLflowLoggerCallback

    def numbers(row: dict) -> dict:  # numpy scalars are Numbers too
        return {k: numbers(v) if isinstance(v, dict) else v for k, v in row.items() if isinstance(v, (dict, Number))}

    class MLflowResultLogger(MLflowLoggerCallback):
        def log_trial_result(self, iteration, trial, result):
            super().log_trial_result(iteration, trial, numbers({k: v for k, v in result.items() if k != "config"}))

    return MLflowResultLogger


def logger_callbacks(experiment: exp_mod.Experiment, name: str, storage: Path | str) -> list:
    """Tune's logger callbacks for ``training.loggers``, in the listed order."""
    from ray.tune.logger import CSVLoggerCallback, JsonLoggerCallback, TBXLoggerCallback

    _, _, training = tr.sections(experiment)
    check_loggers(training)
    callbacks: list = []
    for logger in training.loggers:
        if logger == "tensorboard":
            callbacks.append(TBXLoggerCallback())
        elif logger == "csv":
            callbacks.append(CSVLoggerCallback())
        elif logger == "json":
            callbacks.append(JsonLoggerCallback())
        elif logger == "mlflow":
            uri = mlflow_tracking_uri(storage)
            if uri.startswith("file:"):
                # MLflow 3 refuses its file store unless asked (it is in maintenance mode); a local
                # directory is still the tracking store that needs no server.
                os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
            callbacks.append(
                _mlflow_logger_class()(
                    tracking_uri=uri,
                    experiment_name=name,
                    tags={"coopmarl.env": experiment.env.name, "coopmarl.config": str(experiment.path or "")},
                )
            )
        elif logger == "wandb":
            from ray.air.integrations.wandb import WandbLoggerCallback

            # Tune's callback reads the mode from the environment (no API key needed offline).
            mode = os.environ.setdefault("WANDB_MODE", "offline")
            callbacks.append(
                WandbLoggerCallback(
                    project=os.environ.get("WANDB_PROJECT", "coopmarl"),
                    group=name,
                    mode=mode,
                    dir=str(local_dir(storage)),
                )
            )
    return callbacks


#: Tune's CLIReporter prints a progress table once more than this many seconds have passed
#: since the last one; its loop wakes often enough that tables come under 10 s apart.
PROGRESS_EVERY_S = 9


def progress_columns(experiment: exp_mod.Experiment) -> dict[str, str]:
    """Result key -> column of the progress table: the iteration, the elapsed time and the
    domain's headline metrics (its ``summary_metrics`` without wildcards, then ``training.checkpoint_metric``)."""
    _, _, training = tr.sections(experiment)
    keys = [k for k in domains.get_domain(experiment.env.name).summary_metrics if not k.endswith("*")]
    keys += [training.checkpoint_metric]
    columns = {"training_iteration": "iter", "time_total_s": "total time (s)"}
    for key in keys:
        title = key.rpartition("/")[2]
        columns.setdefault(key, key if title in columns.values() else title)
    return columns


def progress_reporter(experiment: exp_mod.Experiment):
    """Tune's CLIReporter: one row per trial (status, iteration, elapsed time, headline metrics)
    at most every :data:`PROGRESS_EVERY_S` seconds while trials run, and once at the end. It
    prints on stdout, which ``--json`` sends to stderr."""
    from ray import tune

    return tune.CLIReporter(
        metric_columns=progress_columns(experiment), max_report_frequency=PROGRESS_EVERY_S, max_column_length=24
    )


@contextlib.contextmanager
def tune_output_environment():
    """Around ``Tuner.fit``: Tune logs with ``training.loggers`` only and reports with our reporter.

    Without ``TUNE_DISABLE_AUTO_CALLBACK_LOGGERS`` Tune appends a CSV, JSON and
    TensorBoard logger to any list that lacks one, so leaving one out of
    ``training.loggers`` would not take effect; Tune's newer output engine
    (``RAY_AIR_NEW_OUTPUT``, on by default) ignores a ``progress_reporter`` and
    at verbosity 1 shows nothing between the configuration box and the end.
    Both are set only while the run lasts, and only where the caller has not
    set them.
    """
    wanted = {"TUNE_DISABLE_AUTO_CALLBACK_LOGGERS": "1", "RAY_AIR_NEW_OUTPUT": "0"}
    mine = [var for var in wanted if var not in os.environ]
    os.environ.update({var: wanted[var] for var in mine})
    try:
        yield
    finally:
        for var in mine:
            os.environ.pop(var, None)


def tune_run_config(
    experiment: exp_mod.Experiment, name: str, storage: Path | str, quiet: bool = False, sweep: bool = False
):
    """Tune's RunConfig from the generic ``training`` fields (the same for every domain).

    A ``tune`` sweep with ``scheduler: pbt``/``pb2`` checkpoints every perturbation interval
    instead of every ``training.checkpoint_every`` (:func:`rllib_ext.tuning.checkpoint_settings`).
    """
    from ray import tune

    _, _, training = tr.sections(experiment)
    every, keep = tuning.checkpoint_settings(experiment, sweep)
    return tune.RunConfig(
        name=name,
        storage_path=str(storage),
        callbacks=logger_callbacks(experiment, name, storage),
        stop={"training_iteration": training.iterations},
        checkpoint_config=tune.CheckpointConfig(
            num_to_keep=keep,
            # training.checkpoint_metric, copied to the top level of each result (Tune looks only there)
            checkpoint_score_attribute=tr.CHECKPOINT_SCORE_KEY,
            checkpoint_score_order="max",
            checkpoint_frequency=every,
            checkpoint_at_end=True,
        ),
        failure_config=tune.FailureConfig(max_failures=training.max_trial_failures),
        # Progress is reported under --json too (``quiet``): the CLI sends Tune's stdout to stderr.
        progress_reporter=progress_reporter(experiment),
        verbose=1,
    )


def run(
    experiment: exp_mod.Experiment,
    *,
    sweep: bool,
    address: str | None = None,
    resume: str | None = None,
    quiet: bool = False,
) -> dict[str, Any]:
    """Run the experiment (one trial, or the sweep of its ``tune`` section when ``sweep``); returns the JSON summary."""
    from ray import tune

    experiment = absolute_init_from(experiment)
    _, _, training = tr.sections(experiment)
    tune_section: tr.TuneSection = experiment.sections.get("tune") or tr.TuneSection()
    points = grid_points(experiment) if sweep else [{}]
    probes = tuning.check_sweep(experiment, sweep)  # search space, scheduler, searcher: before Ray starts
    tr.build_algorithm_config(experiment)  # fails fast on anything RLlib would reject later
    if not sweep and training.init_from is not None:  # a sweep's points were checked by grid_points
        check_init_from(training.init_from)
    check_loggers(training)  # a missing tracker package is exit 2 before Ray starts
    check_storage(training.output_dir)  # a file in the way, or no write access

    cpus = start_ray(address)
    per_trial = check_points_fit(experiment, points + probes, cpus)
    max_concurrent = tune_section.max_concurrent_trials or max(1, int(cpus // per_trial))
    if sweep:
        tuning.check_concurrency(tune_section, max(1, int(cpus // per_trial)))
    if max_concurrent * per_trial > cpus:
        raise ConfigError(
            f"tune.max_concurrent_trials: {max_concurrent} trials x {per_trial} CPUs exceed the cluster's {cpus:g} CPUs"
        )

    algo_class = tr.algorithm_class(experiment)  # Tune gets the class, not a string
    name = training.name or f"{Path(str(experiment.path or 'experiment')).stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    storage, local_root = storage_location(training.output_dir)
    param_space = {"coopmarl_experiment": experiment.raw, "grid": tuning.param_grid(experiment, sweep)}
    metric, mode = (tune_section.metric, tune_section.mode) if sweep else (training.checkpoint_metric, "max")

    run_config = tune_run_config(experiment, name, storage, quiet, sweep=sweep)
    # Tune's experiment-state period (default: adaptive, >= 10 s); it is read when the Tuner starts.
    os.environ.setdefault("TUNE_GLOBAL_CHECKPOINT_S", str(training.experiment_state_every_s))
    if resume is not None:
        path = resume_dir(experiment, resume)
        if isinstance(path, Path):
            raised = guards.check_resume_config(path, experiment)
            lock = guards.lock_experiment(path)
            lines = guards.repair_deleted_checkpoints(path)
            if raised is not None:
                lines += guards.extend_trials(path, raised)
                # the next --resume compares against the new count
                write_experiment_yaml(str(path.parent), path.parent, path.name, experiment.raw)
            for line in lines + guards.finish_trials_at_their_stop(path):
                print(f"coopmarl {'tune' if sweep else 'train'} --resume: {line}", file=sys.stderr)
        else:  # remote: the lock is this machine's only (guards.lock_experiment needs a local directory)
            name = path.rstrip("/").rpartition("/")[2]
            lock = guards.lock_experiment(remote_lock_dir(path.rstrip("/").rpartition("/")[0], name))
        # Finished trials stay as they are; unfinished and errored ones continue
        # from their last checkpoint. Tune restores by unpickling its state: only
        # resume experiment directories you trust.
        tuner = tune.Tuner.restore(
            str(path), trainable=algo_class, resume_unfinished=True, resume_errored=True, param_space=param_space
        )
        exp_dir = path
    else:
        exp_dir = local_root / name if local_root is not None else remote_lock_dir(storage, name)
        guards.check_new_experiment_dir(exp_dir, name)
        if local_root is None:
            check_new_remote_experiment(storage, name)
        lock = guards.lock_experiment(exp_dir)
        tuner = tune.Tuner(
            algo_class,
            param_space=param_space,
            tune_config=tuning.tune_config(experiment, sweep, max_concurrent, exp_dir),
            run_config=run_config,
        )
        write_experiment_yaml(storage, local_root, name, experiment.raw)
    try:
        with tune_output_environment():
            results = tuner.fit()
    finally:
        lock.close()  # releases the flock
    errors = [r.error for r in results if r.error is not None]
    best = results.get_best_result(metric=metric, mode=mode, filter_nan_and_inf=True)
    summary = {
        "experiment_dir": str(exp_dir) if local_root is not None or resume is not None else f"{storage}/{name}",
        "best_checkpoint": best_scored_checkpoint(best),
        "latest_checkpoint": best.checkpoint.path if best.checkpoint else None,
        "metrics": tr.summary_metrics(experiment.raw, best.metrics or {}),
        "trials": len(results),
        "failed_trials": len(errors),
    }
    summary["best_trial_dir"] = best.path
    params = Path(best.path, "params.json")
    if sweep and params.is_file():
        summary["best_grid"] = json.loads(params.read_text()).get("grid", {})
    if errors and len(errors) == len(results):
        raise RuntimeError(f"every trial failed; first error: {errors[0]}")
    return summary


def best_scored_checkpoint(result: Any) -> str | None:
    """The path of the best trial's kept checkpoint with the highest ``training.checkpoint_metric``.

    ``result.checkpoint`` is the trial's *latest* checkpoint (what ``--resume``
    continues from); the best one is looked up by the flat score every result
    carries (``training.CHECKPOINT_SCORE_KEY``). Checkpoints whose score is
    missing or not finite are skipped; with none left, the latest is returned.
    """
    scored = [
        (float(metrics[tr.CHECKPOINT_SCORE_KEY]), index, checkpoint)
        for index, (checkpoint, metrics) in enumerate(result.best_checkpoints or [])
        if isinstance(metrics.get(tr.CHECKPOINT_SCORE_KEY), (int, float))
        and math.isfinite(metrics[tr.CHECKPOINT_SCORE_KEY])
    ]
    if scored:  # ties go to the later checkpoint (more training behind the same score)
        return str(max(scored, key=lambda item: (item[0], item[1]))[2].path)
    return result.checkpoint.path if result.checkpoint else None


def remote_lock_dir(storage: str, name: str) -> Path:
    """A directory on this machine standing for remote experiment ``storage/name`` (its driver lock)."""
    digest = hashlib.sha256(f"{storage}/{name}".encode()).hexdigest()[:16]
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "coopmarl" / "remote-runs" / digest


def check_new_remote_experiment(storage: str, name: str) -> None:
    """ConfigError when the remote ``storage/name`` already holds files (the remote twin of
    :func:`rllib_ext.guards.check_new_experiment_dir`)."""
    import pyarrow.fs  # type: ignore[import-untyped]

    try:
        fs, root = pyarrow.fs.FileSystem.from_uri(f"{storage}/{name}")
        info = fs.get_file_info(root)
        used = info.type != pyarrow.fs.FileType.NotFound and bool(
            fs.get_file_info(pyarrow.fs.FileSelector(root, allow_not_found=True))
        )
    except Exception as err:  # unknown bucket, no credentials, no network
        raise ConfigError(
            f"training.output_dir: {storage!r}: cannot reach the storage ({type(err).__name__}: "
            f"{str(err).splitlines()[0] if str(err) else ''})"
        ) from None
    if used:
        raise ConfigError(
            f"training.name: {name!r} already holds an experiment ({storage}/{name}); choose another "
            f"training.name, or continue it with --resume (coopmarl train or tune)"
        )


def write_experiment_yaml(storage: str, local_root: Path | None, name: str, raw: dict[str, Any]) -> None:
    """``coopmarl_experiment.yaml`` in the experiment directory (through pyarrow for remote storage)."""
    text = yaml.safe_dump(raw, sort_keys=False)
    if local_root is not None:
        (local_root / name / "coopmarl_experiment.yaml").write_text(text)
        return
    import pyarrow.fs  # type: ignore[import-untyped]

    fs, root = pyarrow.fs.FileSystem.from_uri(f"{storage}/{name}")
    fs.create_dir(root, recursive=True)
    with fs.open_output_stream(f"{root}/coopmarl_experiment.yaml") as out:
        out.write(text.encode())


def resume_dir(experiment: exp_mod.Experiment, resume: str) -> Path:
    """The experiment directory ``--resume`` names; ``""`` means the config's own.

    The config's own is ``training.output_dir/training.name``, or without a
    ``training.name`` the newest ``<config stem>-<timestamp>`` directory there.
    """
    from ray import tune

    _, _, training = tr.sections(experiment)
    if resume and "://" in resume:  # a URI: file:// is this machine's directory, others Tune restores remotely
        uri, local = storage_location(resume)
        if local is None:
            if not tune.Tuner.can_restore(uri):
                raise ConfigError(f"--resume {uri!r}: no restorable Tune experiment there")
            return uri  # type: ignore[return-value]
        path = local
    elif resume:
        path = Path(resume)
    else:
        uri, storage = storage_location(training.output_dir)
        if storage is None:  # remote storage: Tune restores from the URI; candidates cannot be listed
            if not training.name:
                raise ConfigError(
                    f"--resume: training.output_dir {uri!r} is remote; set training.name (or name "
                    f"the experiment: --resume EXPERIMENT_DIR)"
                )
            if not tune.Tuner.can_restore(f"{uri}/{training.name}"):
                raise ConfigError(f"--resume {uri}/{training.name!r}: no restorable Tune experiment there")
            return f"{uri}/{training.name}"  # type: ignore[return-value]
        if training.name:
            path = storage / training.name
        else:
            stem = Path(str(experiment.path or "experiment")).stem
            candidates = sorted(
                (p for p in storage.glob(f"{stem}-*") if p.is_dir() and "-replay-" not in p.name),
                key=lambda p: p.stat().st_mtime,
            )
            if not candidates:
                raise ConfigError(
                    f"--resume: no experiment directory {storage}/{stem}-* to resume "
                    f"(name one: --resume EXPERIMENT_DIR)"
                )
            path = candidates[-1]
    path = path.resolve()
    if not tune.Tuner.can_restore(str(path)):
        raise ConfigError(f"--resume {str(path)!r}: no restorable Tune experiment there")
    return path


def print_summary(summary: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(summary))
        return
    print(f"experiment directory: {summary['experiment_dir']}")
    print(f"best checkpoint:      {summary['best_checkpoint']}")
    if summary.get("latest_checkpoint") not in (None, summary["best_checkpoint"]):
        print(f"latest checkpoint:    {summary['latest_checkpoint']}  (--resume continues from it)")
    for key, value in summary["metrics"].items():
        print(f"  {key:<32}{value}")
    if summary.get("failed_trials"):
        print(f"{summary['failed_trials']} of {summary['trials']} trials failed", file=sys.stderr)
