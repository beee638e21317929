"""A sweep whose driver is SIGKILLed resumes with `coopmarl tune --resume`: finished trials are not rerun."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.slow

ITERATIONS = 20  # long enough that an idle machine does not finish a trial inside the kill window (10, about
# 0.42 s each here, did: the window needs the 2 s state period plus 2.5 s of the next trial)


def tune(cfg: Path, *args: str) -> subprocess.CompletedProcess:
    """``coopmarl tune CFG --json [ARGS]`` to the end."""
    return subprocess.run(
        [sys.executable, "-m", "rllib_ext", "tune", str(cfg), "--json", *args],
        capture_output=True,
        text=True,
        timeout=400,
    )


def trial_rows(trial_dir: Path) -> list[dict]:
    path = trial_dir / "result.json"
    rows = []
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                break
    return rows


def state_says_terminated(exp_dir: Path) -> int:
    """How many trials Tune's saved experiment state marks TERMINATED."""
    best = 0
    for state in exp_dir.glob("experiment_state-*.json"):
        try:
            best = max(
                best,
                state.read_text().count('\\"status\\": \\"TERMINATED\\"')
                + state.read_text().count('"status": "TERMINATED"'),
            )
        except OSError:
            pass
    return best


def saved_latest_checkpoints(exp_dir: Path) -> dict[str, tuple[str, Path]]:
    """Trial directory name -> (status, latest checkpoint) as Tune's newest saved experiment state records them."""
    from ray.tune.execution.experiment_state import _find_newest_experiment_checkpoint
    from ray.tune.utils.serialization import TuneFunctionDecoder

    data = json.loads(Path(_find_newest_experiment_checkpoint(str(exp_dir))).read_text())
    out = {}
    for trial_json, meta_json in data["trial_data"]:
        status = json.loads(trial_json, cls=TuneFunctionDecoder, allow_cloudpickle=True)["status"]
        meta = json.loads(meta_json, cls=TuneFunctionDecoder, allow_cloudpickle=True)
        latest = meta["checkpoint_manager"].latest_checkpoint_result
        if latest is not None:
            out[Path(latest.checkpoint.path).parent.name] = (status, Path(latest.checkpoint.path))
    return out


@pytest.mark.parametrize("how", ["deleted", "half-deleted"])
def test_sigkilled_sweep_resumes_without_rerunning_finished_trials(tmp_path, how):
    """Also the race of issue 17: Tune deletes checkpoints beyond keep_checkpoints as soon as a newer one is
    registered but saves its experiment state only every 2 s, so a driver killed in between leaves a state
    naming a deleted checkpoint ("Could not recover from checkpoint as it does not exist on storage
    anymore" on resume), or, killed during the deletion, a half-deleted one (the restore fails on a missing
    ``learner_group/learner/state.pkl``; seen in a full suite's random-kill test). The test makes that state
    every time: it keeps every checkpoint, then deletes (all of, or the learner's state of) the one the
    saved state names for the interrupted trial; --resume must continue from one that is left."""
    raw = {
        "env": {"name": "maintenance", "config": {"topology": "star"}},
        "algorithm": {"name": "a2c", "train_batch_size": 400},
        "model": {"critic": "iac", "actor_hidden": [16, 16], "critic_hidden": [16, 16]},
        "training": {
            "iterations": ITERATIONS,
            "checkpoint_every": 1,
            "keep_checkpoints": ITERATIONS,
            "output_dir": str(tmp_path / "results"),
            "name": "sweep",
        },
        "tune": {"grid": {"training.seed": [0, 1]}, "max_concurrent_trials": 1},
    }
    cfg = tmp_path / "sweep.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    exp_dir = tmp_path / "results" / "sweep"
    log = open(tmp_path / "driver.log", "w")
    driver = subprocess.Popen(
        [sys.executable, "-m", "rllib_ext", "tune", str(cfg), "--json"],
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    finished_before: dict[str, bytes] = {}
    try:
        deadline = time.time() + 240
        since: dict[str, float] = {}
        while time.time() < deadline:
            assert driver.poll() is None, (tmp_path / "driver.log").read_text()[-3000:]
            trials = sorted(p.parent for p in exp_dir.glob("*/params.json"))
            done = [t for t in trials if len(trial_rows(t)) >= ITERATIONS]
            running = [t for t in trials if t not in done and len(trial_rows(t)) >= 2]
            # Kill once one trial has finished (and Tune's saved state says so) and the next one
            # reported its second iteration, so that the saved state, written every
            # training.experiment_state_every_s = 2 s, knows its iteration-1 checkpoint.
            if done and running and state_says_terminated(exp_dir) >= len(done):
                first_seen = since.setdefault(running[0].name, time.time())
                if time.time() - first_seen > 2.5:
                    finished_before = {t.name: (t / "result.json").read_bytes() for t in done}
                    break
            time.sleep(0.3)
        else:
            pytest.fail("the sweep did not reach the kill point in time")
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait(timeout=30)
    finally:
        # the driver's own local Ray processes: same session, started by this test
        try:
            os.killpg(driver.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        log.close()
    assert driver.returncode == -signal.SIGKILL
    assert len(finished_before) == 1  # killed mid-sweep: the first trial had finished, the second had not
    interrupted = {
        name: ckpt for name, (status, ckpt) in saved_latest_checkpoints(exp_dir).items() if status != "TERMINATED"
    }
    assert interrupted, "the saved state records no checkpoint of the interrupted trial"
    for name, ckpt in interrupted.items():
        # the kill point (second iteration + 2.5 s) leaves an older checkpoint to continue from
        assert int(ckpt.name.rpartition("_")[2]) >= 1, (name, ckpt)
        if how == "deleted":
            shutil.rmtree(ckpt)  # what keep_checkpoints does when a newer one is registered before the state save
        else:  # its rmtree cut short by the kill: the root files are left, one component's state is gone
            (ckpt / "learner_group" / "learner" / "state.pkl").unlink()

    out = tune(cfg, "--resume")
    assert out.returncode == 0, out.stderr[-3000:]
    for name, ckpt in interrupted.items():
        assert f"{name}: its saved checkpoint {ckpt.name} was {how}" in out.stderr, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["trials"] == 2 and summary["failed_trials"] == 0
    assert Path(summary["experiment_dir"]) == exp_dir.resolve()

    trials = sorted(p.parent for p in exp_dir.glob("*/params.json"))
    assert len(trials) == 2  # no trial was created twice
    seeds = sorted(json.loads((t / "params.json").read_text())["grid"]["training.seed"] for t in trials)
    assert seeds == [0, 1]
    resumed_from_checkpoint = 0
    for t in trials:
        rows = trial_rows(t)
        if t.name in finished_before:
            # a finished trial was not run again: its results are byte for byte the same
            assert (t / "result.json").read_bytes() == finished_before[t.name]
        iterations = [r["training_iteration"] for r in rows]
        assert set(iterations) == set(range(1, ITERATIONS + 1)), (t.name, iterations)
        assert rows[-1]["training_iteration"] == ITERATIONS
        # a trial restored from a checkpoint reports iterations_since_restore < training_iteration
        if any(r["iterations_since_restore"] < r["training_iteration"] for r in rows):
            resumed_from_checkpoint += 1
    assert resumed_from_checkpoint >= 1  # the interrupted trial continued, it did not start over


def test_a_trial_saved_as_running_after_its_last_checkpoint_is_not_trained_again(tmp_path):
    """The window of a kill between a trial's final checkpoint (``checkpoint_at_end``) and the state save that
    marks it TERMINATED: Tune would restore it and train one iteration past ``training.iterations``. The test makes
    that state every time by marking a finished trial RUNNING again, as the saved state had it."""
    from ray.tune.execution.experiment_state import _find_newest_experiment_checkpoint
    from ray.tune.utils.serialization import TuneFunctionDecoder, TuneFunctionEncoder

    cfg, exp_dir, trial_dir = finished_two_iterations(tmp_path, "done")
    before = (trial_dir / "result.json").read_bytes()
    state_file = Path(_find_newest_experiment_checkpoint(str(exp_dir)))
    data = json.loads(state_file.read_text())
    (entry,) = data["trial_data"]
    trial = json.loads(entry[0], cls=TuneFunctionDecoder, allow_cloudpickle=True)
    assert trial["status"] == "TERMINATED"
    trial["status"] = "RUNNING"
    entry[0] = json.dumps(trial, indent=2, cls=TuneFunctionEncoder)
    state_file.write_text(json.dumps(data, cls=TuneFunctionEncoder))

    out = tune(cfg, "--resume")
    assert out.returncode == 0, out.stderr[-3000:]
    assert (trial_dir / "result.json").read_bytes() == before  # no third iteration, no row rewritten
    assert f"{trial_dir.name}: saved as unfinished" in out.stderr, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["trials"] == 1 and summary["failed_trials"] == 0
    assert summary["latest_checkpoint"] is not None


def finished_two_iterations(tmp_path: Path, name: str) -> tuple[Path, Path, Path]:
    """A tiny IAC trial trained to its end (2 iterations): its config, experiment and trial directories."""
    raw = {
        "env": {"name": "maintenance", "config": {"topology": "star"}},
        "algorithm": {"name": "a2c", "train_batch_size": 200},
        "model": {"critic": "iac", "actor_hidden": [16, 16], "critic_hidden": [16, 16]},
        "training": {"iterations": 2, "output_dir": str(tmp_path / "results"), "name": name},
    }
    cfg = tmp_path / f"{name}.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    first = tune(cfg)
    assert first.returncode == 0, first.stderr[-3000:]
    exp_dir = tmp_path / "results" / name
    (trial_dir,) = (p.parent for p in exp_dir.glob("*/params.json"))
    return cfg, exp_dir, trial_dir


def test_resume_with_more_iterations_trains_a_finished_trial_on_from_its_checkpoint(tmp_path):
    """``--resume --set training.iterations=N`` (a long run in parts): the finished trial continues from its last
    checkpoint, so its iteration count, env-step counters and result.json go on where they stopped. The count cannot
    go below what a trial has trained, and the stored config follows it, so the next resume compares against it."""
    cfg, exp_dir, trial_dir = finished_two_iterations(tmp_path, "parts")
    before = (trial_dir / "result.json").read_text().splitlines()

    out = tune(cfg, "--resume", "--set", "training.iterations=4")
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"{trial_dir.name}: finished at iteration 2, trains on to training.iterations 4" in out.stderr
    rows = trial_rows(trial_dir)
    assert (trial_dir / "result.json").read_text().splitlines()[:2] == before  # the first part's rows are kept
    assert [r["training_iteration"] for r in rows] == [1, 2, 3, 4]
    assert [r["iterations_since_restore"] for r in rows] == [1, 2, 1, 2]  # restored, not started over
    assert [r["num_env_steps_sampled_lifetime"] for r in rows] == [200, 400, 600, 800]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["metrics"]["training_iteration"] == 4 and summary["failed_trials"] == 0
    assert yaml.safe_load((exp_dir / "coopmarl_experiment.yaml").read_text())["training"]["iterations"] == 4
    assert json.loads((trial_dir / "params.json").read_text())["coopmarl_experiment"]["training"]["iterations"] == 4

    # the kept checkpoints say which iteration they hold (the tables pick one by iteration, not by directory number)
    from envs.common.config import ConfigError
    from rllib_ext.checkpoints import checkpoint_of_iteration, checkpoints_by_iteration, saved_iteration

    kept = checkpoints_by_iteration(trial_dir)
    assert max(kept) == 4 and set(kept) <= {1, 2, 3, 4} and kept[4].parent == trial_dir
    assert checkpoint_of_iteration(trial_dir) == (kept[4], 4)
    with pytest.raises(ConfigError, match=re.escape(f"no checkpoint of iteration 7 (kept: {sorted(kept)})")):
        checkpoint_of_iteration(trial_dir, 7)
    (kept[4].parent / "checkpoint_broken").mkdir()
    with pytest.raises(ConfigError, match="checkpoint_broken/algorithm_state.pkl: cannot read"):
        saved_iteration(kept[4].parent / "checkpoint_broken")
    (kept[4].parent / "checkpoint_broken").rmdir()

    again = tune(cfg, "--resume", "--set", "training.iterations=4")  # nothing left to train
    assert again.returncode == 0, again.stderr[-3000:]
    assert len(trial_rows(trial_dir)) == 4 and "trains on" not in again.stderr

    shorter = tune(cfg, "--resume", "--set", "training.iterations=3")
    assert shorter.returncode == 2
    assert f"training.iterations (4 -> 3): trial {trial_dir.name} has already trained 4 iterations" in shorter.stderr
    assert "Traceback" not in shorter.stderr and len(trial_rows(trial_dir)) == 4


def test_train_resume_trains_a_single_run_on_from_its_checkpoint(tmp_path):
    """``coopmarl train --resume --set training.iterations=N`` does for one run what ``tune --resume`` does for a
    sweep, also for a config whose ``tune`` section ``train`` ignores: the run goes on from its last checkpoint."""
    raw = {
        "env": {"name": "maintenance", "config": {"topology": "star"}},
        "algorithm": {"name": "a2c", "train_batch_size": 200},
        "model": {"critic": "iac", "actor_hidden": [16, 16], "critic_hidden": [16, 16]},
        "training": {"iterations": 2, "output_dir": str(tmp_path / "results"), "name": "single"},
        "tune": {"grid": {"training.seed": [0, 1]}},  # read by tune only: train runs one trial
    }
    cfg = tmp_path / "single.yaml"
    cfg.write_text(yaml.safe_dump(raw))

    def train(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "rllib_ext", "train", str(cfg), "--json", *args],
            capture_output=True,
            text=True,
            timeout=400,
        )

    first = train()
    assert first.returncode == 0, first.stderr[-3000:]
    (trial_dir,) = (p.parent for p in (tmp_path / "results" / "single").glob("*/params.json"))
    out = train("--resume", "--set", "training.iterations=3")
    assert out.returncode == 0, out.stderr[-3000:]
    rows = trial_rows(trial_dir)
    assert [r["training_iteration"] for r in rows] == [1, 2, 3]
    assert [r["iterations_since_restore"] for r in rows] == [1, 2, 1]  # restored, not started over
    assert len(list((tmp_path / "results" / "single").glob("*/params.json"))) == 1  # still one trial
