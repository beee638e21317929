"""What keeps runs from overwriting, mixing or racing each other (used by :mod:`rllib_ext.run`).

* a new run never writes into a directory that holds another experiment;
* one driver at a time per experiment directory (an ``flock`` on :data:`LOCK_FILE`,
  released by the kernel when the driver dies, so a SIGKILLed sweep can resume);
* ``--resume`` refuses a config that differs from the one the experiment started with,
  naming the keys (Tune would resume the original trials and ignore the edits), except a
  changed ``training.iterations``: the experiment's trials then train on to the new count
  (lowered: only while no trial has passed it);
* ``--resume`` repairs a saved state that names a checkpoint ``keep_checkpoints`` already
  deleted (a driver killed between the deletion and the next state save).
"""

from __future__ import annotations

import fcntl
import json
import os
from pathlib import Path
from typing import IO, Any

import yaml

from envs.common.config import ConfigError
from rllib_ext import experiment as exp_mod

#: File inside an experiment directory held (flock) by the driver that runs it.
LOCK_FILE = ".coopmarl.lock"


def check_new_experiment_dir(exp_dir: Path, name: str) -> None:
    """ConfigError when ``exp_dir`` already holds an experiment (anything but a lock file)."""
    if exp_dir.exists() and any(p.name != LOCK_FILE for p in exp_dir.iterdir()):
        raise ConfigError(
            f"training.name: {name!r} already holds an experiment ({exp_dir}); choose another "
            f"training.name, remove that directory, or continue it with --resume (coopmarl train or tune)"
        )


def lock_experiment(exp_dir: Path) -> IO[str]:
    """Hold an exclusive lock on ``exp_dir`` for this driver (close the handle to release it)."""
    exp_dir.mkdir(parents=True, exist_ok=True)
    handle = open(exp_dir / LOCK_FILE, "a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.seek(0)
        holder = handle.read().strip() or "another process"
        handle.close()
        raise ConfigError(
            f"{exp_dir}: another coopmarl driver ({holder}) is running this experiment; wait for it or stop it first"
        ) from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"pid {os.getpid()}")
    handle.flush()
    return handle


def _flat(node: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(node, dict):
        out: dict[str, Any] = {}
        for key, value in node.items():
            out |= _flat(value, f"{prefix}.{key}" if prefix else str(key))
        return out
    return {prefix: node}


#: The one key ``--resume`` lets change: the trials then train to the new count (:func:`extend_trials`).
ITERATIONS_KEY = "training.iterations"


def check_resume_config(exp_dir: Path, experiment: exp_mod.Experiment) -> int | None:
    """ConfigError listing the keys where ``experiment`` differs from the config the experiment started with.

    ``training.iterations`` may change (with the FIFO scheduler: the others' rungs, populations and
    logs are laid out over the original count): raised, or lowered to no less than the iteration any
    trial has logged (a long run's planned end brought forward). Returns the new count when it
    changed, else None.
    """
    from rllib_ext import training as tr
    from rllib_ext import tuning

    stored_path = exp_dir / "coopmarl_experiment.yaml"
    if not stored_path.is_file():
        return None
    try:
        stored = yaml.safe_load(stored_path.read_text()) or {}
    except yaml.YAMLError as err:
        raise ConfigError(f"{stored_path}: corrupt ({err})") from None
    old, new = _flat(stored), _flat(json.loads(json.dumps(experiment.raw)))
    differ = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    raised = None
    if ITERATIONS_KEY in differ:
        before = old.get(ITERATIONS_KEY, tr.TrainingSection().iterations)
        after = tr.sections(experiment)[2].iterations
        scheduler = tuning.tune_section(experiment).scheduler.name
        reached = {d.name: max(iteration_rows(d), default=0) for d in exp_dir.iterdir() if d.is_dir()}
        past = {name: it for name, it in reached.items() if it > after}
        if past:
            name, it = max(past.items(), key=lambda kv: kv[1])
            raise ConfigError(
                f"--resume {str(exp_dir)!r}: {ITERATIONS_KEY} ({before!r} -> {after!r}): trial {name} has already "
                f"trained {it} iterations; a resumed experiment cannot train shorter than it has"
            )
        if after != before and scheduler != "fifo":
            raise ConfigError(
                f"--resume {str(exp_dir)!r}: {ITERATIONS_KEY} ({before!r} -> {after!r}) with tune.scheduler "
                f"{scheduler!r}: only the fifo scheduler's trials can train on (the others lay out their "
                f"rungs and perturbations over the original count)"
            )
        differ.remove(ITERATIONS_KEY)
        raised = after if after != before else None
    if differ:
        shown = ", ".join(f"{k} ({old.get(k)!r} -> {new.get(k)!r})" for k in differ[:5])
        raise ConfigError(
            f"--resume {str(exp_dir)!r}: the config differs from the one this experiment started with "
            f"at {shown}{' ...' if len(differ) > 5 else ''}; a resumed sweep keeps its trials' original "
            f"parameters, so undo the edits (or start a new run under another training.name; "
            f"only {ITERATIONS_KEY} may change)"
        )
    return raised


def extend_trials(exp_dir: Path, iterations: int) -> list[str]:
    """Let every trial of the saved state train to ``iterations`` (more, or fewer than it was to).

    Its stopping criterion and its config's ``training.iterations`` become ``iterations``, and a
    finished (TERMINATED) trial that stopped short of it is marked PAUSED, so that Tune's resume
    continues it from its latest checkpoint: its iteration count, env-step counters, optimizer state
    and ``result.json`` go on where they stopped. Errored and unfinished trials are resumed anyway
    and only get the new criterion (:func:`check_resume_config` refused a count below one reached).
    Run after :func:`repair_deleted_checkpoints` and before :func:`finish_trials_at_their_stop`. Local
    experiment directories only; the state is unpickled, as Tune's own restore does.

    Returns one line per extended trial.
    """
    return _edit_saved_trials(exp_dir, lambda trial, meta: _extend_trial(trial, meta, iterations))


def _extend_trial(trial: dict[str, Any], meta: dict[str, Any], iterations: int) -> str | None:
    """:func:`extend_trials` for one trial of the saved state (edited in place); its line, or None."""
    criterion = dict(trial.get("stopping_criterion") or {})
    stop_at = criterion.get("training_iteration")
    if stop_at is None or stop_at == iterations:
        return None
    criterion["training_iteration"] = iterations
    trial["stopping_criterion"] = criterion
    for key in ("config", "_Trial__unresolved_config", "evaluated_params"):
        training = ((trial.get(key) or {}).get("coopmarl_experiment") or {}).get("training")
        if isinstance(training, dict):
            training["iterations"] = iterations
    reached = int((meta.get("last_result") or {}).get("training_iteration", 0))
    finished = trial.get("status") == "TERMINATED"
    if finished and reached < iterations:
        trial["status"] = "PAUSED"
    name = trial.get("relative_logdir") or trial.get("trial_id")
    state = "finished" if finished else str(trial.get("status", "")).lower()
    return f"{name}: {state} at iteration {reached}, trains on to {ITERATIONS_KEY} {iterations} (was {stop_at})"


def _checkpoint_index(path: Path) -> int:
    return int(path.name.rpartition("_")[2])


def _checkpoint_files(path: Path) -> set[str] | None:
    """The files of an RLlib checkpoint directory, relative to it, or None when it is visibly incomplete:
    no ``algorithm_state.pkl`` or ``rllib_checkpoint.json``, or a component directory (one with
    ``class_and_ctor_args.pkl``) without its ``state.pkl`` / ``module_state.pkl``, which is what a
    ``keep_checkpoints`` deletion cut short by a kill leaves behind."""
    files = {f.relative_to(path) for f in path.rglob("*") if f.is_file()}
    if not {Path("algorithm_state.pkl"), Path("rllib_checkpoint.json")} <= files:
        return None
    for f in files:
        d = f.parent
        if (
            f.name == "class_and_ctor_args.pkl"
            and d != Path(".")
            and not {d / "state.pkl", d / "module_state.pkl"} & files
        ):
            return None
    return {str(f) for f in files}


def complete_checkpoints(trial_dir: Path) -> list[Path]:
    """The checkpoints of a trial directory that a restore can read, oldest first: each one that
    :func:`_checkpoint_files` does not find incomplete and that holds every file the trial's other such
    checkpoints hold (a half-deleted checkpoint can lose a whole component directory first)."""
    listed = {p: _checkpoint_files(p) for p in trial_dir.glob("checkpoint_*") if p.is_dir()}
    found = {p: files for p, files in listed.items() if files is not None}
    union: set[str] = set().union(*found.values())
    return sorted((p for p, files in found.items() if files >= union), key=_checkpoint_index)


def iteration_rows(trial_dir: Path) -> dict[int, dict[str, Any]]:
    """training_iteration -> the last row result.json holds for it (a half-written last line is skipped).

    A resumed trial logs again the iterations between its checkpoint and the kill: the last row is the one
    its later checkpoints descend from."""
    rows: dict[int, dict[str, Any]] = {}
    path = trial_dir / "result.json"
    if path.is_file():
        for line in path.read_text(errors="replace").splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(row, dict) and "training_iteration" in row:
                rows[int(row["training_iteration"])] = row
    return rows


def repair_deleted_checkpoints(exp_dir: Path) -> list[str]:
    """Point each trial whose saved latest checkpoint is gone at the newest checkpoint still on disk.

    Tune deletes checkpoints beyond ``keep_checkpoints`` as soon as a newer one is registered,
    but writes its experiment state only every ``training.experiment_state_every_s``. A driver
    killed in between leaves a state naming a checkpoint that no longer exists, and the resumed
    trial fails twice with "Could not recover from checkpoint as it does not exist on storage
    anymore"; killed during the deletion, it leaves one half deleted (:func:`complete_checkpoints`),
    and the restore fails on a missing ``state.pkl``. The checkpoints left in the trial directory whose iteration result.json logged are
    registered in the order Tune wrote them (with that row, so ``keep_checkpoints`` ranks them as
    Tune would have), the trial continues from the newest of them and its checkpoint index follows;
    one persisted but never logged (the driver died first) is skipped and later overwritten, as
    Tune does after any kill. A trial with no such checkpoint left starts again from iteration 1. The state file is rewritten atomically
    (the original is kept beside it, ``.bak``). Local experiment directories only; like Tune's own
    restore, this unpickles the experiment state: resume only directories you trust.

    Returns one line per repaired trial.
    """
    return _edit_saved_trials(exp_dir, _repair_trial)


def _repair_trial(trial: dict[str, Any], meta: dict[str, Any]) -> str | None:
    """:func:`repair_deleted_checkpoints` for one trial of the saved state (edited in place); its line, or None."""
    import pickle

    from ray.train._internal.session import _TrainingResult
    from ray.tune import Checkpoint

    manager: Any = meta.get("checkpoint_manager")
    latest = getattr(manager, "latest_checkpoint_result", None)
    if latest is None or getattr(latest.checkpoint.filesystem, "type_name", "local") != "local":
        return None
    trial_dir = Path(latest.checkpoint.path).parent
    left = complete_checkpoints(trial_dir)
    if Path(latest.checkpoint.path) in left:
        return None
    what = "half-deleted" if Path(latest.checkpoint.path).exists() else "deleted"
    known = {r.checkpoint.path for r in manager._checkpoint_results if Path(r.checkpoint.path) in left}
    manager._checkpoint_results = [r for r in manager._checkpoint_results if r.checkpoint.path in known]
    manager._latest_checkpoint_result = None
    rows = iteration_rows(trial_dir)
    usable = []
    for path in left:
        if str(path) in known:
            usable.append(path)
            continue
        with open(path / "algorithm_state.pkl", "rb") as f:
            iteration = int(pickle.load(f).get("training_iteration", 0))
        if iteration not in rows:
            # persisted by the trial but never logged by the driver: skipped, and overwritten later,
            # as Tune does after any kill (its checkpoint index restarts from the one it continues from)
            continue
        manager.register_checkpoint(
            _TrainingResult(
                checkpoint=Checkpoint(str(path), filesystem=latest.checkpoint.filesystem), metrics=rows[iteration]
            )
        )
        usable.append(path)
    left = [p for p in usable if p.exists()]  # registering applies keep_checkpoints
    if left:
        newest = max(left, key=_checkpoint_index)
        manager._latest_checkpoint_result = next(
            (r for r in manager._checkpoint_results if r.checkpoint.path == str(newest)),
            manager._latest_checkpoint_result,
        )
        trial["storage"].current_checkpoint_index = _checkpoint_index(newest)
        return (
            f"{trial_dir.name}: its saved checkpoint {Path(latest.checkpoint.path).name} was {what} "
            f"by keep_checkpoints before the state was saved; continuing from {newest.name}"
        )
    manager._checkpoint_results = []
    trial["storage"].current_checkpoint_index = -1
    return f"{trial_dir.name}: no checkpoint of a logged iteration is left; the trial starts again from iteration 1"


def _edit_saved_trials(exp_dir: Path, edit) -> list[str]:
    """``edit(trial, meta)`` on every trial of the newest saved experiment state; the lines it returns.

    ``trial`` and ``meta`` are the decoded state and run metadata of one trial. ``edit`` changes them in
    place and returns a line saying what it did, or None to leave the trial as it was. When any line is
    returned, the state file is rewritten atomically and the first original kept beside it (``.bak``).
    """
    from ray.tune.execution.experiment_state import _find_newest_experiment_checkpoint
    from ray.tune.utils.serialization import TuneFunctionDecoder, TuneFunctionEncoder

    state_path = _find_newest_experiment_checkpoint(str(exp_dir))
    if state_path is None:
        return []
    state_file = Path(state_path)
    data = json.loads(state_file.read_text())
    lines: list[str] = []
    for entry in data.get("trial_data", []):
        trial = json.loads(entry[0], cls=TuneFunctionDecoder, allow_cloudpickle=True)
        meta = json.loads(entry[1], cls=TuneFunctionDecoder, allow_cloudpickle=True)
        line = edit(trial, meta)
        if line is None:
            continue
        lines.append(line)
        entry[0] = json.dumps(trial, indent=2, cls=TuneFunctionEncoder)
        entry[1] = json.dumps(meta, indent=2, cls=TuneFunctionEncoder)
    if lines:
        backup = state_file.with_name(state_file.name + ".bak")
        if not backup.exists():
            backup.write_bytes(state_file.read_bytes())
        tmp = state_file.with_name(state_file.name + ".tmp")
        tmp.write_text(json.dumps(data, cls=TuneFunctionEncoder))
        os.replace(tmp, state_file)
    return lines


def finish_trials_at_their_stop(exp_dir: Path) -> list[str]:
    """Mark TERMINATED each unfinished trial whose latest checkpoint already reached its last iteration.

    Tune checkpoints a trial's last iteration (``checkpoint_at_end``) before it marks the trial
    TERMINATED, and saves its experiment state only every ``training.experiment_state_every_s``.
    A driver killed in between leaves a state with the trial RUNNING and its final checkpoint
    registered. Tune's resume restores such a trial and checks its stopping criteria only on the
    next result, so the trial would train one iteration past ``training.iterations``. Such a trial
    is finished: its status becomes TERMINATED and its last result that checkpoint's row. Run after
    :func:`repair_deleted_checkpoints` (which may change a trial's latest checkpoint). Local
    experiment directories only; the state is unpickled, as Tune's own restore does.

    Returns one line per finished trial.
    """
    return _edit_saved_trials(exp_dir, _finish_trial)


def _finish_trial(trial: dict[str, Any], meta: dict[str, Any]) -> str | None:
    """:func:`finish_trials_at_their_stop` for one trial of the saved state (edited in place); its line, or None."""
    if trial.get("status") in ("TERMINATED", "ERROR"):
        return None
    stop_at = (trial.get("stopping_criterion") or {}).get("training_iteration")
    latest = getattr(meta.get("checkpoint_manager"), "latest_checkpoint_result", None)
    if stop_at is None or latest is None:
        return None
    reached = int(latest.metrics.get("training_iteration", 0))
    if reached < stop_at or not Path(latest.checkpoint.path).exists():
        return None
    trial["status"] = "TERMINATED"
    if int((meta.get("last_result") or {}).get("training_iteration", 0)) < reached:
        meta["last_result"] = dict(latest.metrics)
    return (
        f"{Path(latest.checkpoint.path).parent.name}: saved as unfinished, but its checkpoint "
        f"{Path(latest.checkpoint.path).name} is of its last iteration ({reached}); it stays finished"
    )
