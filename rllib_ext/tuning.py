"""Sweeps the way Tune users run them: the ``tune`` section as Tune's own search spaces, schedulers and searchers.

The YAML (each key documented on its dataclass in :mod:`rllib_ext.training`)::

    tune:
      num_samples: 16
      search_space:                                  # dotted keys, one distribution each
        algorithm.actor_lr: {loguniform: [1.0e-4, 3.0e-3]}
        algorithm.entropy_coeff: {choice: [0.0, 0.01, 0.03]}
      grid: {training.seed: [0, 1]}                  # crossed with every sample
      scheduler: {name: asha, grace_period: 2, reduction_factor: 2}
      # or {name: pbt, perturbation_interval: 2, quantile: 0.25,
      #     mutations: {algorithm.actor_lr: {loguniform: [1.0e-4, 3.0e-3]}}}
      search: {name: random, seed: 0}                # or {name: optuna, seed: 0}

How it reaches Tune. A trial's config stays the coopmarl param space
``{"coopmarl_experiment": raw, "grid": {dotted key: value}}``: every sampled,
gridded or mutated value is one more dotted key in ``grid``, applied inside
the trial like a grid point (:func:`rllib_ext.training.resolve_trial_config`),
so ``params.json`` is the trial's exact config. :func:`param_grid` puts Tune's
sample types there (``tune.choice``, ``tune.uniform``, ``tune.loguniform``,
``tune.randint``, ``tune.grid_search``); :func:`build_scheduler` and
:func:`build_search_alg` build ``ASHAScheduler`` / ``PopulationBasedTraining`` /
``PB2`` / ``PopulationBasedTrainingReplay`` and ``BasicVariantGenerator`` /
``OptunaSearch`` with ``tune.metric`` and ``tune.mode``.

Everything is checked before Ray starts (:func:`check_sweep`): the keys and
values (each search-space and mutation key by applying its probe values to the
experiment and validating the result), the cross-section limits (ASHA's
``max_t`` within ``training.iterations``...), and the optional packages
(``optuna``: exit 2 naming ``tune.search.name`` and the install command).

This module imports Ray only inside the functions that build Tune objects.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import random
import sys
from pathlib import Path
from typing import Any

from envs.common.config import ConfigError
from rllib_ext import experiment as exp_mod
from rllib_ext import training as tr

#: Optional packages -> (modules that must import, how to install them).
OPTIONAL = {
    "optuna": (("optuna",), "pip install 'coopmarl[optuna]'"),
    "pb2": (("sklearn", "pandas"), "pip install scikit-learn pandas"),
}
#: The file, in a replay's experiment directory, holding the schedule it follows.
REPLAY_POLICY_FILE = "pbt_replay_policy.txt"
#: Fewest checkpoints a trial keeps under pbt/pb2 (Tune warns that <= 2 can delete a donor's too early).
POPULATION_MIN_CHECKPOINTS = 4


def _installed(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def tune_section(experiment: exp_mod.Experiment) -> tr.TuneSection:
    return experiment.sections.get("tune") or tr.TuneSection()


def grid_product(section: tr.TuneSection) -> list[dict[str, Any]]:
    """Every point of ``tune.grid`` (``[{}]`` without one)."""
    import itertools

    keys = list(section.grid)
    return [dict(zip(keys, values)) for values in itertools.product(*(section.grid[k] for k in keys))]


# ------------------------------------------------------------------ validation, before Ray
def _probe(experiment: exp_mod.Experiment, base: dict[str, Any], key: str, value: Any, where: str) -> dict[str, Any]:
    point = {**base, key: value}
    try:
        exp_mod.validate(exp_mod.apply_grid(experiment.raw, point))
    except ConfigError as err:
        raise ConfigError(f"{where}: value {value!r} gives an invalid experiment: {err}") from None
    return point


def probe_points(experiment: exp_mod.Experiment) -> list[dict[str, Any]]:
    """Points that stand for every search-space and mutation key: the first grid point with one
    key set to one of its probe values (both ends of a range, every listed value), each validated
    as a full experiment; then one point with every key at its first probe value, which is built
    (a value only the builder rejects fails here). ConfigError names the key."""
    section = tune_section(experiment)
    base = grid_product(section)[0]
    keyed = [(k, d, f"tune.search_space.{k}") for k, d in section.search_space.items()]
    mutations = getattr(section.scheduler, "mutations", {})
    keyed += [(k, d, f"tune.scheduler.mutations.{k}") for k, d in mutations.items()]
    points = []
    for key, dist, where in keyed:
        for value in dist.probe_values():
            points.append(_probe(experiment, base, key, value, where))
    if keyed:
        together = {**base, **{k: d.probe_values()[0] for k, d, _ in keyed}}
        try:
            tr.build_algorithm_config(exp_mod.validate(exp_mod.apply_grid(experiment.raw, together)))
        except ConfigError as err:
            raise ConfigError(f"tune.search_space point {together}: {err}") from None
        points.append(together)
    return points


def check_sweep(experiment: exp_mod.Experiment, sweep: bool) -> list[dict[str, Any]]:
    """Before Ray starts: ConfigError naming the key for anything the sweep cannot run; returns
    :func:`probe_points` (for the resource check)."""
    section = tune_section(experiment)
    scheduler, search = section.scheduler, section.search
    _, _, training = tr.sections(experiment)
    if scheduler.name == "pbt_replay":
        read_policy(Path(scheduler.policy_file))
        return []
    if not sweep:
        return []
    if search.name == "optuna" and not _installed("optuna"):
        raise ConfigError(
            f"tune.search.name: 'optuna' needs the optuna package, which is not installed ({OPTIONAL['optuna'][1]})"
        )
    if scheduler.name == "pb2":
        missing = [m for m in OPTIONAL["pb2"][0] if not _installed(m)]
        if missing:
            raise ConfigError(
                f"tune.scheduler.name: 'pb2' needs {', '.join(missing)}, not installed "
                f"({OPTIONAL['pb2'][1]}); or use name: pbt"
            )
    if scheduler.name == "asha":
        max_t = scheduler.max_t or training.iterations
        if max_t > training.iterations:
            raise ConfigError(
                f"tune.scheduler.max_t: {max_t} must be <= training.iterations ({training.iterations}): "
                f"every trial stops there"
            )
        if scheduler.grace_period > max_t:
            raise ConfigError(f"tune.scheduler.grace_period: {scheduler.grace_period} must be <= max_t ({max_t})")
    if section.is_population_based:
        start = max(scheduler.perturbation_interval, scheduler.burn_in_period)
        if start >= training.iterations:
            raise ConfigError(
                f"tune.scheduler.perturbation_interval: {scheduler.perturbation_interval} (burn-in "
                f"{scheduler.burn_in_period}) must be < training.iterations ({training.iterations}), "
                f"or no trial is ever perturbed"
            )
    return probe_points(experiment)


def population_size(section: tr.TuneSection) -> int:
    return section.num_samples * len(grid_product(section))


def check_concurrency(section: tr.TuneSection, fit: int) -> None:
    """pbt/pb2: a ``tune.max_concurrent_trials`` below what the cluster runs at once (``fit``) is an error.

    Tune's cap limits how many trials *exist* (it wraps the search algorithm), so with PBT it
    would split the population into generations that never meet; the cluster's CPUs already bound
    how many run, and PBT pauses the rest at each perturbation interval."""
    cap = section.max_concurrent_trials
    if section.is_population_based and cap is not None and cap < min(fit, population_size(section)):
        raise ConfigError(
            f"tune.max_concurrent_trials: {cap} with scheduler {section.scheduler.name!r}: the whole "
            f"population ({population_size(section)} trials) is created at once and the cluster runs "
            f"{fit} at a time, pausing the others at each perturbation interval; Tune's cap would "
            f"shrink the population instead. Leave it unset (or >= {min(fit, population_size(section))})"
        )


# ------------------------------------------------------------------ Tune objects
def to_tune_domain(dist: tr.Distribution):
    """The Tune sample type of one search-space entry."""
    from ray import tune

    args = list(dist.args)
    if dist.kind == "choice":
        return tune.choice(args)
    if dist.kind == "uniform":
        return tune.uniform(float(args[0]), float(args[1]))
    if dist.kind == "loguniform":
        return tune.loguniform(float(args[0]), float(args[1]))
    if dist.kind == "randint":
        return tune.randint(int(args[0]), int(args[1]))
    return tune.grid_search(args)


def mutation_space(dist: tr.Distribution):
    """What PBT's ``hyperparam_mutations`` takes for one key: a list for ``choice`` (PBT steps to a
    neighbouring value or resamples; ``tune.choice`` would be perturbed as a number), else the Tune domain."""
    return list(dist.args) if dist.kind == "choice" else to_tune_domain(dist)


def param_grid(experiment: exp_mod.Experiment, sweep: bool) -> dict[str, Any]:
    """The ``grid`` part of the param space: Tune's grid/sample types by dotted key.

    Under ``search: optuna`` the ``tune.grid`` points are not here: the searcher's repeater
    (:func:`build_search_alg`) gives each Optuna suggestion every grid point. Under pbt/pb2 a
    mutation key that is neither sampled nor gridded starts from a sample of its mutation space.
    """
    if not sweep:
        return {}
    section = tune_section(experiment)
    grid: dict[str, Any] = {}
    if section.search.name != "optuna":
        from ray import tune

        grid = {k: tune.grid_search(list(v)) for k, v in section.grid.items()}
    grid.update({k: to_tune_domain(d) for k, d in section.search_space.items()})
    for key, dist in getattr(section.scheduler, "mutations", {}).items():
        if key not in grid:
            grid[key] = to_tune_domain(dist)
    return grid


def build_scheduler(experiment: exp_mod.Experiment, exp_dir: Path | None = None):
    """Tune's scheduler for ``tune.scheduler`` (time: ``training_iteration``; metric/mode: ``tune.metric``/``tune.mode``)."""
    from ray.tune.schedulers import ASHAScheduler, FIFOScheduler, PopulationBasedTraining

    section = tune_section(experiment)
    s = section.scheduler
    _, _, training = tr.sections(experiment)
    common = {"time_attr": "training_iteration", "metric": section.metric, "mode": section.mode}
    if s.name == "asha":
        return ASHAScheduler(
            **common,
            max_t=s.max_t or training.iterations,
            grace_period=s.grace_period,
            reduction_factor=s.reduction_factor,
            brackets=s.brackets,
        )
    if s.name == "pbt":
        return _logging_checkpoint_step(PopulationBasedTraining)(
            **common,
            perturbation_interval=s.perturbation_interval,
            burn_in_period=s.burn_in_period,
            hyperparam_mutations={"grid": {k: mutation_space(d) for k, d in s.mutations.items()}},
            quantile_fraction=s.quantile,
            resample_probability=s.resample_probability,
            perturbation_factors=tuple(s.perturbation_factors),
            synch=s.synch,
        )
    if s.name == "pb2":
        from ray.tune.schedulers.pb2 import PB2

        return _logging_checkpoint_step(PB2)(
            **common,
            perturbation_interval=s.perturbation_interval,
            hyperparam_bounds={"grid": {k: [float(d.args[0]), float(d.args[1])] for k, d in s.mutations.items()}},
            quantile_fraction=s.quantile,
            synch=s.synch,
            custom_explore_fn=KeepExperiment(experiment.raw),
        )
    if s.name == "pbt_replay":
        if exp_dir is None:
            raise ValueError("a pbt_replay scheduler needs the replay's experiment directory")
        return pbt_replay_scheduler(experiment, Path(s.policy_file), exp_dir)
    return FIFOScheduler()


def _logging_checkpoint_step(scheduler_class):
    """``scheduler_class`` (PBT or PB2) whose policy log names the iteration the donor's weights are from.

    Tune 2.60 logs the donor's latest reported iteration as the step of an exploit, but hands over
    the checkpoint PBT saved at the donor's last perturbation; in an asynchronous population the
    donor has often trained on since (seen: logged 94, weights from 80, so the recipient went on
    from 81). Tune's replay switches config at the logged step, so it trained 14 iterations too
    many with the donor's old config. Here the step logged is the checkpointed result's.
    """
    from ray.tune.result import TRAINING_ITERATION
    from ray.tune.utils.util import SafeFallbackEncoder

    class LoggingCheckpointStep(scheduler_class):
        def _log_config_on_step(self, trial_state, new_state, trial, trial_to_clone, new_config):
            donor_result = new_state.last_result or trial_to_clone.last_result
            row = [
                trial_state.orig_tag,
                new_state.orig_tag,
                trial.last_result.get(TRAINING_ITERATION, 0),
                donor_result.get(TRAINING_ITERATION, 0),
                trial_to_clone.config,
                new_config,
            ]
            line = json.dumps(row, cls=SafeFallbackEncoder) + "\n"
            exp_dir = Path(trial.local_experiment_path)
            with open(exp_dir / "pbt_global.txt", "a") as f:
                f.write(line)
            # the recipient's chain: the donor's chain (it now holds the donor's weights), then this exploit
            donor_log = Path(trial_to_clone.local_experiment_path, f"pbt_policy_{trial_to_clone.trial_id}.txt")
            chain = donor_log.read_text() if donor_log.is_file() else ""
            Path(exp_dir, f"pbt_policy_{trial.trial_id}.txt").write_text(chain + line)

    LoggingCheckpointStep.__name__ = LoggingCheckpointStep.__qualname__ = scheduler_class.__name__
    return LoggingCheckpointStep


class KeepExperiment:
    """PB2's explore step: put the population's experiment back into the new config.

    PB2 flattens the donor's config and unflattens its new one, which drops every empty
    mapping of the experiment (``tune: {grid: {}}``, ``env: {config: {}}``). Every trial of a
    sweep shares the one experiment (only ``grid`` differs), so it is restored as it was.
    """

    def __init__(self, raw: dict[str, Any]):
        self.raw = raw

    def __call__(self, config: dict[str, Any]) -> dict[str, Any]:
        return {**config, "coopmarl_experiment": copy.deepcopy(self.raw)}


def _grid_repeater_class():
    """Tune's ``Repeater`` that hands each suggestion every ``tune.grid`` point as grid keys (not an index)."""
    from ray.tune.search import Repeater
    from ray.tune.search.repeater import TRIAL_INDEX

    class GridRepeater(Repeater):
        """Each suggestion of the wrapped searcher runs once per grid point; the searcher sees their mean."""

        def __init__(self, searcher, points: list[dict[str, Any]]):
            super().__init__(searcher, repeat=len(points), set_index=True)
            self.points = points

        def suggest(self, trial_id):
            config = super().suggest(trial_id)
            if isinstance(config, dict) and TRIAL_INDEX in config:
                config = copy.deepcopy(config)
                index = config.pop(TRIAL_INDEX)
                config["grid"] = {**(config.get("grid") or {}), **self.points[index]}
            return config

    return GridRepeater


def build_search_alg(experiment: exp_mod.Experiment, max_concurrent: int | None):
    """Tune's search algorithm for ``tune.search``, with the concurrency cap (None: none)."""
    section = tune_section(experiment)
    search = section.search
    if search.name == "optuna":
        from ray.tune.search import ConcurrencyLimiter
        from ray.tune.search.optuna import OptunaSearch

        searcher: Any = OptunaSearch(metric=section.metric, mode=section.mode, seed=search.seed)
        points = grid_product(section)
        if len(points) > 1:
            searcher = _grid_repeater_class()(searcher, points)
        return ConcurrencyLimiter(searcher, max_concurrent=max_concurrent) if max_concurrent else searcher
    from ray.tune.search import BasicVariantGenerator

    return BasicVariantGenerator(max_concurrent=max_concurrent or 0, random_state=search.seed)


def trial_dirname(trial: Any) -> str:
    """``<trainable>_<trial id>_<grid values>``: a trial's directory under a searcher (Tune's default
    then names it after every constant of the param space, i.e. the whole experiment)."""
    grid = (trial.config or {}).get("grid") or {}
    tags = ",".join(
        f"{k.rpartition('.')[2]}={v:.4g}" if isinstance(v, float) else f"{k.rpartition('.')[2]}={v}"
        for k, v in grid.items()
    )
    return f"{trial.trainable_name}_{trial.trial_id}_{tags}"[:120].rstrip("_")


def tune_config(experiment: exp_mod.Experiment, sweep: bool, max_concurrent: int, exp_dir: Path | None = None):
    """Tune's TuneConfig: search algorithm, scheduler and number of samples (``train``: one trial, as before)."""
    from ray import tune

    section = tune_section(experiment)
    if section.scheduler.name == "pbt_replay":
        return tune.TuneConfig(scheduler=build_scheduler(experiment, exp_dir), num_samples=1)
    if not sweep:
        return tune.TuneConfig(max_concurrent_trials=max_concurrent)
    if section.is_population_based:
        # PBT's explore step draws from these (in this driver); seeded so the mutations repeat
        import numpy as np

        random.seed(section.search.seed)
        np.random.seed(section.search.seed)
    cap = None if section.is_population_based else max_concurrent
    num_samples = section.num_samples
    if section.search.name == "optuna":
        num_samples *= len(grid_product(section))  # the repeater's trials count as samples
    dirname = trial_dirname if section.search.name == "optuna" else None
    return tune.TuneConfig(
        search_alg=build_search_alg(experiment, cap),
        scheduler=build_scheduler(experiment),
        num_samples=num_samples,
        trial_dirname_creator=dirname,
    )


def checkpoint_settings(experiment: exp_mod.Experiment, sweep: bool = True) -> tuple[int, int]:
    """(checkpoint every N iterations, checkpoints kept per trial).

    ``training.checkpoint_every`` / ``training.keep_checkpoints``, except under pbt/pb2: a trial
    checkpoints at every perturbation interval (Tune's PBT exploits the donor's checkpoint from
    that step; a trial paused for another resumes from it) and keeps at least
    :data:`POPULATION_MIN_CHECKPOINTS`, so a donor's checkpoint outlives the exploit.
    """
    _, _, training = tr.sections(experiment)
    section = tune_section(experiment)
    if sweep and section.is_population_based:
        return section.scheduler.perturbation_interval, max(training.keep_checkpoints, POPULATION_MIN_CHECKPOINTS)
    return training.checkpoint_every, training.keep_checkpoints


# ------------------------------------------------------------------ PBT schedules and their replay
def read_policy(path: Path) -> list[list[Any]]:
    """The rows of a ``pbt_policy_<trial>.txt`` (Tune's PBT log: ``[target tag, donor tag, target
    iteration, donor iteration, donor config, new config]`` per exploit); ConfigError naming the file."""
    if not path.is_file():
        raise ConfigError(f"tune.scheduler.policy_file: {str(path)!r} not found")
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as err:
            raise ConfigError(f"tune.scheduler.policy_file: {path}:{number}: not a PBT policy row ({err})") from None
        if not (isinstance(row, list) and len(row) == 6 and all(isinstance(c, dict) and "grid" in c for c in row[4:])):
            raise ConfigError(f"tune.scheduler.policy_file: {path}:{number}: not a coopmarl PBT policy row")
        rows.append(row)
    if not rows:
        raise ConfigError(f"tune.scheduler.policy_file: {path} is empty")
    return rows


def policy_file(exp_dir: Path, trial_id: str) -> Path:
    """Where Tune's PBT logged ``trial_id``'s exploits (absent when it was never perturbed)."""
    return Path(exp_dir) / f"pbt_policy_{trial_id}.txt"


def replay_raw(experiment: exp_mod.Experiment) -> dict[str, Any]:
    """The replay's experiment as its trial sees it: no ``tune`` section."""
    raw = copy.deepcopy(experiment.raw)
    raw.pop("tune", None)
    return raw


def pbt_replay_scheduler(experiment: exp_mod.Experiment, source: Path, exp_dir: Path):
    """Tune's ``PopulationBasedTrainingReplay`` of the schedule in ``source``.

    Tune's log holds each config as the sweep's param space; the copy written to
    ``exp_dir/pbt_replay_policy.txt`` (and replayed) keeps each config's ``grid`` (the values
    PBT chose) and takes ``coopmarl_experiment`` from the replay (its own output directory and
    name, no sweep). Tune starts the one trial with the first config of the chain that led to
    the trial's weights and switches config (checkpoint, restore) at each logged step. A step
    that the recipients' rows contradict (a log written by stock Tune, see
    :func:`_logging_checkpoint_step`) is replaced by the restored iteration, saying so on stderr.
    """
    from ray.tune.schedulers import PopulationBasedTrainingReplay, TrialScheduler

    raw = replay_raw(experiment)
    rows = read_policy(source)
    restored = restored_donor_steps(Path(source).parent)
    for row in rows:
        for i in (4, 5):
            row[i] = {"coopmarl_experiment": raw, "grid": row[i]["grid"]}
        step = restored.get((row[0], row[2], row[1]))
        if step is not None and step != row[3]:
            print(
                f"coopmarl replay: {source.name}: the exploit logged at donor iteration {row[3]} restored "
                f"the donor's checkpoint of iteration {step} (the recipient's result.json); switching after {step}",
                file=sys.stderr,
            )
            row[3] = step
    target = Path(exp_dir) / REPLAY_POLICY_FILE
    target.write_text("".join(json.dumps(row) + "\n" for row in rows))

    class Replay(PopulationBasedTrainingReplay):
        """Tune's replay, without the stop its own config switch leaves behind (Ray 2.60).

        At a switch the replay saves the trial and pauses it while that save is still pending, so
        the controller caches a STOP for the trial; the replay resolves the save itself, so nothing
        clears it, and the trial's next periodic checkpoint executes the STOP: a replay ended at the
        first ``training.checkpoint_every`` multiple after its first switch (seen: iteration 50 of
        200). The cached decision is dropped right after a switch.
        """

        def on_trial_result(self, tune_controller, trial, result):
            switches = self._num_perturbations
            decision = super().on_trial_result(tune_controller, trial, result)
            if self._num_perturbations != switches:
                cached = getattr(tune_controller, "_cached_trial_decisions", {})
                if cached.get(trial.trial_id) == TrialScheduler.STOP:
                    del cached[trial.trial_id]
            return decision

    return Replay(str(target))


def restored_donor_steps(exp_dir: Path) -> dict[tuple[str, int, str], int]:
    """:func:`match_restores` of ``exp_dir/pbt_global.txt`` against its trials' ``result.json``
    (empty when the experiment has no global log or a file is unreadable)."""
    log = Path(exp_dir) / "pbt_global.txt"
    if not log.is_file():
        return {}
    rows: dict[int, list[tuple[int, int]]] = {}
    try:
        for path in Path(exp_dir).glob("*/result.json"):
            results = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
            if results:
                index = int(str(results[0]["trial_id"]).rpartition("_")[2])
                rows[index] = [(int(r["training_iteration"]), int(r["iterations_since_restore"])) for r in results]
        exploits = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    return match_restores([tuple(e[:3]) for e in exploits], rows)


def match_restores(
    exploits: list[tuple[str, str, int]], rows: dict[int, list[tuple[int, int]]]
) -> dict[tuple[str, int, str], int]:
    """(recipient tag, logged recipient iteration, donor tag) -> the iteration of the checkpoint the
    recipient restored, for each exploit ``(recipient tag, donor tag, logged recipient iteration)`` of a
    PBT log in its order; ``rows[i]`` is trial ``i``'s ``(training_iteration, iterations_since_restore)``
    per reported result, in file order.

    After the exploit at its iteration ``n + 1`` (the log holds ``n``) a recipient's next row is the
    first since a restore, at the checkpoint's iteration + 1. An exploit whose recipient reported
    nothing after it is left out.
    """
    out: dict[tuple[str, int, str], int] = {}
    cursor: dict[int, int] = {}
    for recipient, donor, at in exploits:
        try:
            index = int(str(recipient).partition("_")[0])
        except ValueError:
            continue
        trial = rows.get(index, [])
        i = cursor.get(index, 0)
        while i < len(trial) and trial[i][0] != at + 1:
            i += 1
        cursor[index] = i + 1
        if i + 1 < len(trial) and trial[i + 1][1] == 1:
            out[(recipient, at, donor)] = trial[i + 1][0] - 1
    return out


def schedule(source: Path) -> tuple[dict[str, Any], list[tuple[int, dict[str, Any]]]]:
    """(initial grid, [(iteration, grid from then on), ...]) that Tune's replay reads from a policy file."""
    from ray.tune.schedulers import PopulationBasedTrainingReplay

    initial, changes = PopulationBasedTrainingReplay._load_policy(None, str(source))  # type: ignore[arg-type]
    return initial["grid"], [(int(step), conf["grid"]) for step, conf in changes]
