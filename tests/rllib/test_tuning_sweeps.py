"""Real sweeps on the local 2-core cluster (``coopmarl tune`` / ``replay`` subprocesses):
ASHA stops trials early; PBT with a population larger than the trials that fit pauses and
resumes them from checkpoints, changes hyperparameters mid-trial as its log says, and
``coopmarl replay`` replays a perturbed trial's schedule. Nothing stays PENDING: every trial
ends TERMINATED."""

import json
import math
import statistics
import subprocess
import sys
from pathlib import Path

import pytest
from ray.tune import ExperimentAnalysis

from rllib_ext import tuning
from rllib_ext.lifecycle import load_trials, replay_experiment
from tests.conftest import REPO

pytestmark = pytest.mark.slow

QUICKSTART = str(REPO / "tune_configs" / "maintenance" / "quickstart.yaml")
ITERATIONS = 3
# tiny budgets: one 100-step episode per iteration, small networks
TINY = [
    "--set",
    "algorithm.train_batch_size=100",
    "--set",
    "algorithm.minibatch_size=100",
    "--set",
    "training.num_envs_per_env_runner=1",
    "--set",
    "model.actor_hidden=[16, 16]",
    "--set",
    "model.critic_hidden=[16, 16]",
    "--set",
    "model.gcn_hidden=8",
]
METRIC = ("env_runners", "episode_return_mean")
MUTATED = ("actor_lr", "entropy_coeff")


def coopmarl(*args, timeout=900):
    return subprocess.run(
        [sys.executable, "-m", "rllib_ext", *args], capture_output=True, text=True, timeout=timeout, cwd=REPO
    )


def rows(trial_dir):
    return [json.loads(line) for line in Path(trial_dir, "result.json").read_text().splitlines()]


def statuses(exp_dir):
    return [t.status for t in ExperimentAnalysis(str(exp_dir)).trials]


def values(row):
    """The mutated hyperparameters the row's iteration ran with (the trial's rebuilt experiment)."""
    algorithm = row["config"]["coopmarl_experiment"]["algorithm"]
    return tuple(algorithm[k] for k in MUTATED)


@pytest.fixture(scope="module")
def asha(tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("asha")
    out = coopmarl(
        "tune",
        QUICKSTART,
        "--json",
        *TINY,
        "--set",
        "training.iterations=4",
        "--set",
        f"training.output_dir={out_dir}",
        "--set",
        "training.name=asha",
        "--set",
        "tune.grid={}",
        "--set",
        "tune.num_samples=4",
        "--set",
        "tune.search_space={training.seed: {randint: [0, 1000]}, algorithm.actor_lr: {loguniform: [1.0e-5, 1.0e-2]}}",
        "--set",
        "tune.scheduler={name: asha, grace_period: 1, reduction_factor: 2}",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_asha_sweep_stops_some_trials_early_and_leaves_none_pending(asha):
    exp_dir = Path(asha["experiment_dir"])
    assert asha["trials"] == 4 and asha["failed_trials"] == 0
    assert statuses(exp_dir) == ["TERMINATED"] * 4
    trials = load_trials(exp_dir)
    lengths = sorted(len(t.rows) for t in trials)
    assert lengths[-1] == 4  # the best trial ran to max_t = training.iterations
    assert lengths[0] < 4, lengths  # and ASHA stopped others at a rung (1 or 2 iterations)
    assert set(lengths) <= {1, 2, 4}
    # each trial's params.json is its exact config: the sampled values, inside the bounds
    seeds = {t.grid["training.seed"] for t in trials}
    assert len(seeds) == 4 and all(0 <= s < 1000 and isinstance(s, int) for s in seeds)
    assert all(1e-5 <= t.grid["algorithm.actor_lr"] <= 1e-2 for t in trials)
    for t in trials:
        assert t.final()["config"]["coopmarl_experiment"]["training"]["seed"] == t.grid["training.seed"]


@pytest.fixture(scope="module")
def pbt(tmp_path_factory):
    """Population 3 (seeds 0-2) on 2 CPUs (one per trial): the third waits, PBT pauses the others."""
    out_dir = tmp_path_factory.mktemp("pbt")
    out = coopmarl(
        "tune",
        QUICKSTART,
        "--json",
        *TINY,
        "--set",
        f"training.iterations={ITERATIONS}",
        "--set",
        f"training.output_dir={out_dir}",
        "--set",
        "training.name=pbt",
        "--set",
        "tune.grid={training.seed: [0, 1, 2]}",
        "--set",
        "tune.scheduler={name: pbt, perturbation_interval: 1, quantile: 0.25, mutations: "
        "{algorithm.actor_lr: {loguniform: [1.0e-4, 3.0e-3]}, "
        "algorithm.entropy_coeff: {choice: [0.0, 0.01, 0.03]}}}",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def perturbed_trials(exp_dir):
    return [t for t in load_trials(exp_dir) if tuning.policy_file(exp_dir, t.trial_id).is_file()]


def test_pbt_population_larger_than_the_cluster_pauses_resumes_and_finishes(pbt):
    exp_dir = Path(pbt["experiment_dir"])
    assert pbt["trials"] == 3 and pbt["failed_trials"] == 0
    assert statuses(exp_dir) == ["TERMINATED"] * 3
    trials = load_trials(exp_dir)
    for t in trials:
        assert t.final()["training_iteration"] == ITERATIONS  # PBT stops no trial
        # checkpoints every perturbation interval (kept: at least 4), which resumes and exploits read
        assert len(list(t.path.glob("checkpoint_*"))) >= 2
    # resumed from a checkpoint: an iteration that was not the first since its (re)start
    assert any(r["iterations_since_restore"] < r["training_iteration"] for t in trials for r in t.rows)


def test_pbt_changes_hyperparameters_mid_trial_as_its_log_says(pbt):
    exp_dir = Path(pbt["experiment_dir"])
    perturbed = perturbed_trials(exp_dir)
    assert perturbed, "PBT logged no exploit"
    for t in perturbed:
        policy = tuning.read_policy(tuning.policy_file(exp_dir, t.trial_id))
        last = policy[-1]
        # the trial's last config is the last exploit's new config (params.json = the trial's exact config)
        assert t.grid == last[5]["grid"]
        assert values(t.final()) == tuple(last[5]["grid"][f"algorithm.{k}"] for k in MUTATED)
        # and it continued from the donor's iteration
        restarts = [r for r in t.rows if r["iterations_since_restore"] == 1 and r["training_iteration"] > 1]
        assert any(r["training_iteration"] == last[3] + 1 and values(r) == values(t.final()) for r in restarts)


def test_replay_follows_the_pbt_schedule_and_reaches_the_metric_within_seed_noise(pbt, tmp_path):
    exp_dir = Path(pbt["experiment_dir"])
    target = perturbed_trials(exp_dir)[0]
    initial, changes = tuning.schedule(tuning.policy_file(exp_dir, target.trial_id))
    assert changes

    out = coopmarl("replay", str(exp_dir), "--trial", target.trial_id, "--out", str(tmp_path), "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    replay = json.loads(out.stdout.strip().splitlines()[-1])
    assert replay["replayed_trial"] == target.trial_id
    replay_dir = Path(replay["experiment_dir"])
    assert statuses(replay_dir) == ["TERMINATED"]
    (trial,) = load_trials(replay_dir)
    assert [r["training_iteration"] for r in trial.rows] == list(range(1, ITERATIONS + 1))

    # the schedule: the chain's first config, then each logged config from the step after its change
    def expected(iteration):
        grid = initial
        for step, conf in changes:
            if iteration > step:
                grid = conf
        return tuple(grid[f"algorithm.{k}"] for k in MUTATED)

    assert [values(r) for r in trial.rows] == [expected(r["training_iteration"]) for r in trial.rows]
    assert trial.grid == changes[-1][1]  # the replay ends on the original's last config ...
    assert values(trial.final()) == values(target.final())
    assert trial.raw["training"]["name"] == replay_dir.name  # ... written where the replay runs, not the sweep
    assert "tune" not in trial.raw

    # Tolerance: 3 sigma of the seed noise, sigma = the spread of the population's metric at
    # iteration 1. Iteration 1's episodes are sampled by the initial policies before any update or
    # perturbation, so trials then differ only by seed. The replay cannot be exact: every restore
    # re-seeds the env (RLlib checkpoints no env RNG state), and the original paused and restored
    # its trials at every interval (the population outnumbers the CPUs), the replay only at the
    # schedule's changes, so they sample different episodes in between.
    first = [next(r for r in t.rows if r["training_iteration"] == 1) for t in load_trials(exp_dir)]
    sigma = statistics.stdev(r[METRIC[0]][METRIC[1]] for r in first)
    original, replayed = (x[METRIC[0]][METRIC[1]] for x in (target.final(), trial.final()))
    assert sigma > 0 and math.isfinite(replayed)
    assert abs(replayed - original) <= 3 * sigma, (original, replayed, sigma)


def test_a_replay_checkpointing_after_a_switch_runs_to_the_end(pbt, tmp_path):
    """Tune 2.60's replay left a STOP cached at its first config switch, which the trial's next periodic
    checkpoint executed: the replay ended there (iteration 50 of 200 in docs/results/referential_pbt.md).
    Here every iteration checkpoints and the replay runs past the schedule's last switch."""
    exp_dir = Path(pbt["experiment_dir"])
    target = perturbed_trials(exp_dir)[0]
    _, changes = tuning.schedule(tuning.policy_file(exp_dir, target.trial_id))
    last = ITERATIONS + 2
    assert changes and changes[-1][0] < last - 1
    out = coopmarl(
        "replay",
        str(exp_dir),
        "--trial",
        target.trial_id,
        "--out",
        str(tmp_path),
        "--json",
        "--set",
        "training.checkpoint_every=1",
        "--set",
        f"training.iterations={last}",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    (trial,) = load_trials(Path(json.loads(out.stdout.strip().splitlines()[-1])["experiment_dir"]))
    assert [r["training_iteration"] for r in trial.rows] == list(range(1, last + 1))


def test_replay_best_picks_pbt_replay_only_for_a_perturbed_trial(pbt, tmp_path):
    exp_dir = Path(pbt["experiment_dir"])
    perturbed = {t.trial_id for t in perturbed_trials(exp_dir)}
    for t in load_trials(exp_dir):
        _, experiment = replay_experiment(exp_dir, t.trial_id, out_dir=tmp_path)
        scheduler = experiment.sections["tune"].scheduler.name if "tune" in experiment.sections else "fifo"
        assert scheduler == ("pbt_replay" if t.trial_id in perturbed else "fifo"), t.trial_id
        assert experiment.sections["training"].seed == t.resolved_raw()["training"]["seed"]
    best, _ = replay_experiment(exp_dir, "best", out_dir=tmp_path)
    assert best.trial_id in {t.trial_id for t in load_trials(exp_dir)}


# --------------------------------------------------------------- referential: an exact replay
ECCLES_PBT = str(REPO / "tune_configs" / "referential" / "eccles_digits_pbt.yaml")
REF_ITERATIONS = 6
REF_METRICS = ("train_reward", "validation_accuracy", "test_accuracy", "effective_cardinality")


@pytest.fixture(scope="module")
def referential_pbt(tmp_path_factory):
    """The shipped Eccles PBT config, tiny: a population of 4 on 2 CPUs (trials pause and resume), a
    perturbation every 2 iterations, the bottom half exploits the top half (so some trial is exploited
    whatever order the trials report in). A donor often trains on past the checkpoint it hands over."""
    out_dir = tmp_path_factory.mktemp("referential_pbt")
    out = coopmarl(
        "tune",
        ECCLES_PBT,
        "--json",
        "--set",
        f"training.iterations={REF_ITERATIONS}",
        "--set",
        "algorithm.updates_per_iteration=3",
        "--set",
        "algorithm.eval_games=100",
        "--set",
        "model.head_hidden=16",
        "--set",
        f"training.output_dir={out_dir}",
        "--set",
        "training.name=ref_pbt",
        "--set",
        "tune.scheduler.perturbation_interval=2",
        "--set",
        "tune.scheduler.quantile=0.5",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return Path(json.loads(out.stdout.strip().splitlines()[-1])["experiment_dir"])


def _exploits(exp_dir):
    """(recipient trial id, logged recipient iteration, logged donor iteration) of every exploit, in order."""
    by_index = {t.path.name.split("_")[3]: t for t in load_trials(exp_dir)}  # Eccles_<id>_<index>_<tag>
    rows_ = [json.loads(line) for line in Path(exp_dir, "pbt_global.txt").read_text().splitlines()]
    return [(by_index[r[0].split("_")[0]], r[2], r[3]) for r in rows_]


def test_the_pbt_log_names_the_iteration_the_donors_weights_are_from(referential_pbt):
    """After each exploit the recipient's next result is the donor's checkpointed iteration + 1
    (Tune restores the iteration count with the weights); the log's donor step must be that one."""
    exploits = _exploits(referential_pbt)
    assert exploits, "no trial was exploited: the test checks nothing"
    cursor: dict[str, int] = {}
    checked = 0
    for recipient, at, donor_step in exploits:
        its = [r["training_iteration"] for r in recipient.rows]
        i = cursor.get(recipient.trial_id, 0)
        i = its.index(at + 1, i)  # the result at which the recipient was exploited
        cursor[recipient.trial_id] = i + 1
        if i + 1 < len(its):
            assert its[i + 1] == donor_step + 1, (recipient.trial_id, at, donor_step, its)
            checked += 1
    assert checked


def test_a_replay_of_a_referential_pbt_trial_reproduces_it_exactly(referential_pbt, tmp_path):
    """Every restore (pause and resume, exploit, the replay's switches) continues the games and the
    sampled messages where they were, and the replay switches at the donors' checkpointed
    iterations: the replay then trains what the trial's lineage trained, to the last bit."""
    targets = perturbed_trials(referential_pbt)
    assert targets
    target = max(targets, key=lambda t: len(tuning.schedule(tuning.policy_file(referential_pbt, t.trial_id))[1]))
    _, changes = tuning.schedule(tuning.policy_file(referential_pbt, target.trial_id))
    out = coopmarl("replay", str(referential_pbt), "--trial", target.trial_id, "--out", str(tmp_path), "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    (trial,) = load_trials(Path(json.loads(out.stdout.strip().splitlines()[-1])["experiment_dir"]))
    assert [r["training_iteration"] for r in trial.rows] == list(range(1, REF_ITERATIONS + 1))
    original = {r["training_iteration"]: r for r in target.rows}  # the last lineage of each iteration
    last_switch = changes[-1][0]
    assert last_switch < REF_ITERATIONS
    for r in trial.rows:
        if r["training_iteration"] > last_switch:
            o = original[r["training_iteration"]]
            assert [r["comm"][k] for k in REF_METRICS] == [o["comm"][k] for k in REF_METRICS], r["training_iteration"]


def test_a_replay_of_a_stock_tune_log_switches_at_the_restored_iteration(referential_pbt, tmp_path, capsys):
    """Logs written by stock Tune 2.60 (or by coopmarl before its fix) can name a donor iteration later
    than the checkpoint handed over. Here the sweep's log is made late by one iteration, as stock Tune
    writes it when the donor trained one more iteration: the replay's schedule takes the iteration the
    recipient restored, from its result.json, and says so."""
    import shutil

    exp_dir = tmp_path / "sweep"
    shutil.copytree(referential_pbt, exp_dir)
    target = perturbed_trials(exp_dir)[0]
    policy = tuning.policy_file(exp_dir, target.trial_id)
    true_steps = [row[3] for row in tuning.read_policy(policy)]
    late = [json.loads(line) for line in policy.read_text().splitlines()]
    for row in late:
        row[3] += 1
    policy.write_text("".join(json.dumps(r) + "\n" for r in late))
    glob_log = exp_dir / "pbt_global.txt"
    rows_ = [json.loads(line) for line in glob_log.read_text().splitlines()]
    for row in rows_:
        row[3] += 1
    glob_log.write_text("".join(json.dumps(r) + "\n" for r in rows_))

    _, experiment = replay_experiment(exp_dir, target.trial_id, out_dir=tmp_path / "out")
    out = tmp_path / "replay"
    out.mkdir()
    tuning.build_scheduler(experiment, out)
    replayed = tuning.read_policy(out / tuning.REPLAY_POLICY_FILE)
    assert [row[3] for row in replayed] == true_steps
    assert "restored the donor's checkpoint of iteration" in capsys.readouterr().err
