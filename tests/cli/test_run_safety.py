"""Runs never overwrite, mix or race each other, and grid points fail before Ray starts (issue 17)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from envs.common.config import ConfigError

REPO = Path(__file__).resolve().parents[2]
QUICK = [
    "--set",
    "training.iterations=1",
    "--set",
    "algorithm.train_batch_size=100",
    "--set",
    "algorithm.minibatch_size=100",
    "--set",
    "training.num_envs_per_env_runner=1",
]


def _cli(*args, timeout=600):
    env = dict(os.environ, PYTHONHASHSEED="0")
    return subprocess.run(
        [sys.executable, "-m", "rllib_ext", *args], capture_output=True, text=True, cwd=REPO, env=env, timeout=timeout
    )


def _config(tmp_path: Path, **training) -> Path:
    raw = yaml.safe_load((REPO / "tune_configs/maintenance/quickstart.yaml").read_text())
    raw["training"].pop("name", None)
    raw["training"] |= {"output_dir": str(tmp_path / "runs")} | training
    raw.pop("tune")
    path = tmp_path / "quick.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.mark.slow
def test_a_second_run_with_the_same_name_is_refused_and_the_first_is_untouched(tmp_path):
    cfg = _config(tmp_path, name="same")
    first = _cli("train", str(cfg), "--json", *QUICK)
    assert first.returncode == 0, first.stderr[-2000:]
    stored = tmp_path / "runs" / "same" / "coopmarl_experiment.yaml"
    before = stored.read_text()
    listing = sorted(p.relative_to(tmp_path) for p in (tmp_path / "runs").rglob("*"))
    second = _cli("train", str(cfg), "--json", *QUICK, "--set", "training.seed=7")
    assert second.returncode == 2
    assert "training.name: 'same' already holds an experiment" in second.stderr and "Traceback" not in second.stderr
    assert stored.read_text() == before
    assert sorted(p.relative_to(tmp_path) for p in (tmp_path / "runs").rglob("*")) == listing

    # --resume with an edit names the edited key instead of silently ignoring it
    resumed = _cli("tune", str(cfg), "--resume", "--json", *QUICK, "--set", "algorithm.actor_lr=0.5")
    assert resumed.returncode == 2
    assert "algorithm.actor_lr (0.001 -> 0.5)" in resumed.stderr and "Traceback" not in resumed.stderr


def test_a_locked_experiment_directory_is_refused(tmp_path):
    from rllib_ext.guards import lock_experiment

    cfg = _config(tmp_path, name="busy")
    handle = lock_experiment(tmp_path / "runs" / "busy")
    try:
        res = _cli("train", str(cfg), "--json", *QUICK, timeout=300)
    finally:
        handle.close()
    assert res.returncode == 2, res.stderr[-2000:]
    assert f"another coopmarl driver (pid {os.getpid()})" in res.stderr


@pytest.mark.parametrize("name", ["../../escape", "a/b", ".hidden"])
def test_a_name_that_leaves_output_dir_is_bad_input(tmp_path, name):
    res = _cli("train", str(_config(tmp_path)), "--set", f"training.name={name}", timeout=120)
    assert res.returncode == 2 and "training.name" in res.stderr
    assert not (tmp_path / "escape").exists() and not (tmp_path / "runs").exists()


@pytest.mark.parametrize(
    "sets, point, culprit",
    [
        (
            ["model.critic=iac", "tune.grid={training.agent_view: [per_agent, joint]}"],
            "'training.agent_view': 'joint'",
            "iac",
        ),
        # the attention actor needs the asset ids: this one used to fail inside the trial's RLModule
        (
            ["env.config.include_asset_id=false", "model.critic=maac", "tune.grid={model.actor: [local, comm]}"],
            "'model.actor': 'comm'",
            "env.config.include_asset_id: true",
        ),
    ],
    ids=["joint-view-iac", "comm-actor-without-ids"],
)
def test_a_grid_point_only_the_builder_rejects_fails_before_ray_starts(tmp_path, sets, point, culprit):
    cfg = _config(tmp_path, name="grid")
    start = time.perf_counter()
    res = _cli("tune", str(cfg), *[arg for s in sets for arg in ("--set", s)], timeout=120)
    assert res.returncode == 2, res.stderr[-2000:]
    assert f"tune.grid point {{{point}}}" in res.stderr and culprit in res.stderr
    assert "Traceback" not in res.stderr and not (tmp_path / "runs").exists()
    assert time.perf_counter() - start < 60


def test_an_unschedulable_grid_point_fails_fast_naming_it(tmp_path):
    res = _cli(
        "tune",
        str(_config(tmp_path, name="cpus")),
        "--set",
        "tune.grid={training.num_env_runners: [0, 5]}",
        timeout=180,
    )
    assert res.returncode == 2, res.stderr[-2000:]
    assert (
        "tune.grid point {'training.num_env_runners': 5}: training.num_env_runners: a trial needs 6 CPUs" in res.stderr
    )


def test_resume_without_a_name_never_picks_a_replay_directory(tmp_path):
    from rllib_ext.experiment import load_experiment
    from rllib_ext.run import resume_dir

    storage = tmp_path / "runs"
    (storage / "quick-20260101-000000").mkdir(parents=True)
    time.sleep(0.01)
    (storage / "quick-20260101-000000-replay-abc").mkdir()
    cfg = _config(tmp_path)
    experiment = load_experiment(cfg)
    with pytest.raises(ConfigError, match=r"quick-20260101-000000'"):
        resume_dir(experiment, "")


def test_resume_refuses_more_iterations_under_a_scheduler_that_laid_out_the_old_count(tmp_path):
    """ASHA's rungs (and PBT's perturbations) were placed over the original training.iterations: raising it on
    resume is refused naming the key and the scheduler; under fifo it is the only edit allowed (lowered, only to
    what the trials have not passed yet), and any other edit beside it is still named."""
    import rllib_ext.training  # noqa: F401  (registers the training sections)
    from rllib_ext.experiment import load_experiment
    from rllib_ext.guards import check_resume_config

    exp_dir = tmp_path / "exp"
    exp_dir.mkdir()
    asha = REPO / "tune_configs/maintenance/asha_lr_entropy.yaml"
    (exp_dir / "coopmarl_experiment.yaml").write_text(yaml.safe_dump(load_experiment(asha, []).raw))
    assert check_resume_config(exp_dir, load_experiment(asha, [])) is None
    with pytest.raises(ConfigError, match=r"training.iterations \(\d+ -> 500\) with tune.scheduler 'asha'"):
        check_resume_config(exp_dir, load_experiment(asha, ["training.iterations=500"]))

    fifo = _config(tmp_path, name="fifo", iterations=3)
    (exp_dir / "coopmarl_experiment.yaml").write_text(yaml.safe_dump(load_experiment(fifo, []).raw))
    assert check_resume_config(exp_dir, load_experiment(fifo, ["training.iterations=9"])) == 9
    # lowered: allowed down to the most iterations a trial has logged (a planned end brought forward)
    trial = exp_dir / "A2C_x_00000"
    trial.mkdir()
    trial.joinpath("result.json").write_text("".join(json.dumps({"training_iteration": i}) + "\n" for i in (1, 2)))
    assert check_resume_config(exp_dir, load_experiment(fifo, ["training.iterations=2"])) == 2
    with pytest.raises(ConfigError, match=r"training.iterations \(3 -> 1\): trial A2C_x_00000 has already trained 2"):
        check_resume_config(exp_dir, load_experiment(fifo, ["training.iterations=1"]))
    with pytest.raises(ConfigError, match=r"algorithm.actor_lr \(0.001 -> 0.5\)"):
        check_resume_config(exp_dir, load_experiment(fifo, ["training.iterations=9", "algorithm.actor_lr=0.5"]))
