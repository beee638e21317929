"""Nothing lost (issue 17): SIGKILLs at random points, a killed EnvRunner actor, a killed trial process,
checkpoint retention by the configured metric, and ``file://`` storage.

Every process killed here belongs to the test: the driver is started in its own session
(``start_new_session``) and a Ray process is killed only when its session id is the driver's.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from tests.rllib.test_lifecycle_resume import trial_rows

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
TINY_MODEL = {"critic": "iac", "actor_hidden": [16, 16], "critic_hidden": [16, 16]}


def coopmarl(*args, timeout=400):
    return subprocess.run(
        [sys.executable, "-m", "rllib_ext", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
        env=dict(os.environ, PYTHONHASHSEED="0"),
    )


def start(*args, log: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "rllib_ext", *map(str, args)],
        stdout=open(log, "w"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
        cwd=REPO,
        env=dict(os.environ, PYTHONHASHSEED="0"),
    )


def stop_session(driver: subprocess.Popen) -> None:
    """SIGKILL what is left of the driver's session (its local Ray), all started by this test."""
    try:
        os.killpg(driver.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    driver.wait(timeout=60)


def session_processes(session: int, title: str) -> list[int]:
    """Pids of processes in ``session`` whose command line starts with ``title`` (Ray names its workers)."""
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            stat = (proc / "stat").read_text()
            cmdline = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if int(fields[3]) == session and cmdline.startswith(title):  # field 6 of stat: the session id
            found.append(int(proc.name))
    return found


def wait_for(predicate, timeout: float, driver: subprocess.Popen, log: Path, what: str):
    deadline = time.time() + timeout
    while time.time() < deadline:
        assert driver.poll() is None, f"the driver ended before {what}: {log.read_text()[-3000:]}"
        value = predicate()
        if value:
            return value
        time.sleep(0.2)
    pytest.fail(f"timed out waiting for {what}")


def saved_statuses(exp_dir: Path) -> dict[str, str]:
    """Trial directory name -> status, as Tune's latest saved experiment state records them."""
    states = sorted(exp_dir.glob("experiment_state-*.json"))  # named by start time; the newest run's last
    for state in reversed(states):
        try:
            data = json.loads(state.read_text())
        except (OSError, json.JSONDecodeError):
            continue  # being rewritten
        out = {}
        for trial_json, _ in data["trial_data"]:
            trial = json.loads(trial_json)
            out[trial["relative_logdir"]] = trial["status"]
        return out
    return {}


def test_driver_sigkilled_at_a_random_point_resumes_every_trial_without_rerunning_finished_ones(tmp_path):
    iterations, trials = 5, 4
    seed = random.randrange(10**6)
    kill_at = random.Random(seed).randint(2, iterations * trials - 2)  # reported iterations, sweep-wide
    print(f"kill after {kill_at} reported iterations (random seed {seed})")
    raw = {
        "env": {"name": "maintenance", "config": {"topology": "star"}},
        "algorithm": {"name": "a2c", "train_batch_size": 200},
        "model": TINY_MODEL,
        "training": {
            "iterations": iterations,
            "checkpoint_every": 1,
            "keep_checkpoints": 1,
            "output_dir": str(tmp_path / "results"),
            "name": "sweep",
        },
        "tune": {"grid": {"training.seed": list(range(trials))}, "max_concurrent_trials": 2},
    }
    cfg = tmp_path / "sweep.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    exp_dir = tmp_path / "results" / "sweep"
    log = tmp_path / "driver.log"
    driver = start("tune", cfg, "--json", log=log)
    try:

        def progress():
            dirs = [p.parent for p in exp_dir.glob("*/params.json")]
            return sum(len(trial_rows(d)) for d in dirs) >= kill_at

        wait_for(progress, 300, driver, log, f"{kill_at} reported iterations")
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait(timeout=30)
        time.sleep(0.5)
    finally:
        stop_session(driver)
    statuses = saved_statuses(exp_dir)
    finished = {
        name: (exp_dir / name / "result.json").read_bytes()
        for name, status in statuses.items()
        if status == "TERMINATED"
    }
    print(f"at the kill: {statuses}")

    out = coopmarl("tune", cfg, "--resume", "--json", timeout=500)
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout)
    assert summary["trials"] == trials and summary["failed_trials"] == 0
    dirs = sorted(p.parent for p in exp_dir.glob("*/params.json"))
    assert len(dirs) == trials  # no trial was created twice
    assert sorted(json.loads((d / "params.json").read_text())["grid"]["training.seed"] for d in dirs) == list(
        range(trials)
    )
    assert set(saved_statuses(exp_dir).values()) == {"TERMINATED"}
    for d in dirs:
        rows = trial_rows(d)
        assert {r["training_iteration"] for r in rows} == set(range(1, iterations + 1)), d.name
        assert rows[-1]["training_iteration"] == iterations
        if d.name in finished:  # a trial Tune had recorded as finished was not run again
            assert (d / "result.json").read_bytes() == finished[d.name]
        assert list(d.glob("checkpoint_*"))  # the latest checkpoint is kept (keep_checkpoints: 1)


def test_a_killed_env_runner_actor_is_replaced_and_the_trial_completes(tmp_path):
    # the kill must leave iterations to run: RLlib notices a dead EnvRunner (and counts its restart) at the
    # next sample, so a kill during the last iteration's update would end the trial with no restart seen
    iterations, batch = 12, 200
    raw = {
        "env": {"name": "maintenance", "config": {"topology": "star"}},
        "algorithm": {"name": "a2c", "train_batch_size": batch},
        "model": TINY_MODEL,
        "training": {
            "iterations": iterations,
            "num_env_runners": 1,
            "env_runner_restart_delay_s": 0.5,
            "min_env_steps_per_iteration": batch,
            "output_dir": str(tmp_path / "results"),
            "name": "runner",
        },
    }
    cfg = tmp_path / "runner.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    log = tmp_path / "driver.log"
    driver = start("train", cfg, "--json", log=log)
    exp_dir = tmp_path / "results" / "runner"
    try:
        # the actor is found first (it exists before the first iteration), so nothing slow lies between
        # seeing iteration `kill_after` reported and the kill: on 2 busy cores the process scan took long
        # enough for the trial to reach its last iterations
        runners = wait_for(
            lambda: session_processes(driver.pid, "ray::MultiAgentEnvRunner"), 240, driver, log, "the EnvRunner actor"
        )
        assert len(runners) == 1
        kill_after = random.randint(1, iterations - 8)
        wait_for(
            lambda: any(len(trial_rows(p.parent)) >= kill_after for p in exp_dir.glob("*/params.json")),
            240,
            driver,
            log,
            f"iteration {kill_after}",
        )
        reported = max(len(trial_rows(p.parent)) for p in exp_dir.glob("*/params.json"))
        os.kill(runners[0], signal.SIGKILL)  # the actor's process dies without warning, mid-trial
        assert reported <= iterations - 2, f"killed after iteration {reported} of {iterations}: too late to test"
        deadline = time.time() + 300
        while driver.poll() is None and time.time() < deadline:
            time.sleep(0.5)
        assert driver.returncode == 0, log.read_text()[-3000:]
    finally:
        stop_session(driver)
    summary = json.loads([line for line in log.read_text().splitlines() if line.startswith("{")][-1])
    assert summary["failed_trials"] == 0
    rows = trial_rows(Path(summary["best_trial_dir"]))
    assert [r["training_iteration"] for r in rows] == list(range(1, iterations + 1))
    assert rows[-1]["fault_tolerance"]["num_remote_worker_restarts"] >= 1  # RLlib replaced the dead actor
    assert rows[-1]["fault_tolerance"]["num_healthy_workers"] == 1
    sampled = [r["env_runners"]["num_env_steps_sampled_lifetime"] for r in rows]
    assert sampled[-1] >= iterations * batch


def test_a_killed_trial_process_is_retried_from_its_checkpoint_by_default(tmp_path):
    """training.max_trial_failures defaults to 1: one lost trial process is survived."""
    iterations = 6
    raw = {
        "env": {"name": "maintenance", "config": {"topology": "star"}},
        "algorithm": {"name": "a2c", "train_batch_size": 200},
        "model": TINY_MODEL,
        "training": {
            "iterations": iterations,
            "checkpoint_every": 1,
            "output_dir": str(tmp_path / "results"),
            "name": "trial",
        },
    }
    cfg = tmp_path / "trial.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    log = tmp_path / "driver.log"
    driver = start("train", cfg, "--json", log=log)
    exp_dir = tmp_path / "results" / "trial"
    try:
        wait_for(
            lambda: any((p.parent / "checkpoint_000001").is_dir() for p in exp_dir.glob("*/params.json")),
            240,
            driver,
            log,
            "the second checkpoint",
        )
        trainables = wait_for(lambda: session_processes(driver.pid, "ray::A2C"), 60, driver, log, "the trial actor")
        os.kill(trainables[0], signal.SIGKILL)
        deadline = time.time() + 300
        while driver.poll() is None and time.time() < deadline:
            time.sleep(0.5)
        assert driver.returncode == 0, log.read_text()[-3000:]
    finally:
        stop_session(driver)
    summary = json.loads([line for line in log.read_text().splitlines() if line.startswith("{")][-1])
    assert summary["failed_trials"] == 0 and summary["metrics"]["training_iteration"] == iterations
    rows = trial_rows(Path(summary["best_trial_dir"]))
    assert {r["training_iteration"] for r in rows} == set(range(1, iterations + 1))
    restored = [r for r in rows if r["iterations_since_restore"] < r["training_iteration"]]
    assert restored and restored[0]["training_iteration"] >= 2  # continued from a checkpoint, not from scratch


def test_keep_checkpoints_keeps_the_best_by_the_metric_and_the_latest(tmp_path):
    """Tune looks its score attribute up among a result's top-level keys only: without the flat copy
    (training.add_checkpoint_score) a nested RLlib metric ranked nothing and the latest K were kept."""
    iterations = 6
    cfg = tmp_path / "keep.yaml"
    cfg.write_text(
        yaml.safe_dump(
            {
                "env": {"name": "maintenance", "config": {"topology": "star"}},
                "algorithm": {"name": "a2c", "train_batch_size": 100, "actor_lr": 0.01},
                "training": {
                    "iterations": iterations,
                    "checkpoint_every": 1,
                    "keep_checkpoints": 1,
                    "output_dir": str(tmp_path / "runs"),
                    "name": "keep",
                },
            }
        )
    )
    out = coopmarl("train", cfg, "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout)
    trial = Path(summary["best_trial_dir"])
    rows = trial_rows(trial)
    returns = [r["env_runners"]["episode_return_mean"] for r in rows]
    assert [r["checkpoint_score"] for r in rows] == returns  # the flat copy of training.checkpoint_metric
    best = max(range(iterations), key=lambda i: returns[i])
    assert best != iterations - 1, "seed 0's best iteration is the last: the test would prove nothing"
    kept = sorted(p.name for p in trial.glob("checkpoint_*"))
    assert kept == [f"checkpoint_{best:06d}", f"checkpoint_{iterations - 1:06d}"]
    # the summary names the best one for export/evaluate and the latest one for --resume
    assert Path(summary["best_checkpoint"]).name == f"checkpoint_{best:06d}"
    assert Path(summary["latest_checkpoint"]).name == f"checkpoint_{iterations - 1:06d}"


def test_a_file_uri_output_dir_is_tune_storage_not_a_local_file_colon_directory(tmp_path):
    root = tmp_path / "store"
    cfg = tmp_path / "uri.yaml"
    cfg.write_text(
        yaml.safe_dump(
            {
                "env": {"name": "maintenance", "config": {"topology": "star"}},
                "algorithm": {"name": "a2c", "train_batch_size": 100},
                "model": TINY_MODEL,
                "training": {"iterations": 1, "output_dir": root.as_uri(), "name": "uri"},
            }
        )
    )
    out = coopmarl("train", cfg, "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout)
    assert Path(summary["experiment_dir"]) == root / "uri"
    assert Path(summary["best_checkpoint"]).is_relative_to(root / "uri")
    assert (root / "uri" / "coopmarl_experiment.yaml").is_file() and list((root / "uri").glob("*/result.json"))
    assert not list(REPO.glob("file:*")) and not (REPO / "file:").exists()
    # the same experiment name under the URI is refused like a local one
    again = coopmarl("train", cfg, "--json")
    assert again.returncode == 2 and "training.name: 'uri' already holds an experiment" in again.stderr
