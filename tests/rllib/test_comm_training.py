"""Real RLlib/Tune runs of the Eccles learner through the CLI: referential train + evaluate, carousel, bad input.

The fixture's short run (the author's weights, 160 gradient steps) checks a
learning signal only: greedy accuracy beats chance (1/19), the training reward
rises and the listener's entropy falls. Communication itself is checked with
the shipped tuned digits preset, which must beat the no-communication floor
(docs/results/referential.md).
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
MNIST = str((REPO / ".." / "shared" / "data" / "mnist").resolve())


def coopmarl(*args, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "rllib_ext", *args], capture_output=True, text=True, timeout=timeout, cwd=REPO
    )


def write(tmp_path, env_name="referential", env=None, algorithm=None, model=None, iterations=4, name="run"):
    raw = {
        "env": {"name": env_name, "config": {"dataset": "digits", **(env or {})}},
        "algorithm": {"name": "eccles", "updates_per_iteration": 40, "eval_games": 300, **(algorithm or {})},
        "model": {"head_hidden": 64, **(model or {})},
        "training": {
            "iterations": iterations,
            "checkpoint_every": iterations,
            "output_dir": str(tmp_path / "results"),
            "name": name,
            "checkpoint_metric": "comm/validation_accuracy",
        },
    }
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def rows(trial_dir):
    return [json.loads(line) for line in Path(trial_dir, "result.json").read_text().splitlines()]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("comm")
    out = coopmarl(
        "train", str(write(tmp, algorithm={"entropy_schedule": "linear", "entropy_schedule_epochs": 2.0})), "--json"
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_train_reports_losses_accuracy_and_protocol_metrics(trained):
    assert trained["trials"] == 1 and trained["failed_trials"] == 0
    history = rows(trained["best_trial_dir"])
    assert len(history) == 4
    for r in history:
        for mid in ("speaker", "listener"):
            assert math.isfinite(r["learners"][mid]["total_loss"])
        comm = r["comm"]
        for split in ("train", "validation", "test"):
            assert 0.0 <= comm[f"{split}_accuracy"] <= 1.0
        assert comm["effective_cardinality"] in range(1, 21)  # distinct messages among |M| = 20
        assert comm["mutual_information"] <= comm["message_entropy"] + 1e-9
        assert comm["conditional_message_entropy"] <= comm["message_entropy"] + 1e-9
    # 40 gradient steps of 32 games per iteration; the linear schedule reaches 0 after 2 epochs
    assert [r["comm"]["updates"] for r in history] == [40, 80, 120, 160]
    epochs = [r["comm"]["epoch"] for r in history]
    assert [r["comm"]["entropy_weight"] for r in history] == pytest.approx([32.0 * max(1 - e / 2.0, 0) for e in epochs])
    assert history[-1]["learners"]["speaker"]["entropy_weight"] == pytest.approx(
        32.0 * max(1 - (history[-1]["comm"]["updates"] - 1) * 32 / 1412 / 2.0, 0), abs=1e-6
    )
    # learning signal: greedy play beats chance, the sampled training reward rises and the
    # listener's policy sharpens (from near-uniform over 19 sums, entropy log 19 = 2.94)
    assert history[-1]["comm"]["validation_accuracy"] > 1 / 19 + 0.02
    assert history[-1]["comm"]["train_reward"] > history[0]["comm"]["train_reward"]
    assert history[-1]["learners"]["listener"]["entropy"] < history[0]["learners"]["listener"]["entropy"] < 2.94
    assert trained["metrics"]["validation_accuracy"] == pytest.approx(history[-1]["comm"]["validation_accuracy"])


def test_evaluate_checkpoint_beside_the_scripted_baselines(trained):
    out = coopmarl("evaluate", trained["best_checkpoint"], "--episodes", "3", "--json", "--quiet")
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout)
    assert result["split"] == "test" and result["episodes"] == 3
    assert set(result["baselines"]) == {"random", "oracle", "no_communication"}
    for block in [result["metrics"], *result["baselines"].values()]:
        assert block["accuracy"]["n"] == 3 and "effective_cardinality" in block
    assert result["baselines"]["oracle"]["accuracy"]["mean"] == 1.0
    # same seeds as a direct library run of the heuristics on the test split
    from envs.common.stats import episode_seeds, summarise
    from envs.referential import ReferentialConfig, run_baseline

    direct = summarise(run_baseline(ReferentialConfig(split="test"), "no_communication", episode_seeds(0, 3)))
    assert result["baselines"]["no_communication"]["accuracy"]["mean"] == pytest.approx(direct["accuracy"]["mean"])
    text = coopmarl("evaluate", trained["best_checkpoint"], "--episodes", "1", "--quiet")
    assert text.returncode == 0 and "effective_cardinality" in text.stdout and "oracle" in text.stdout


def test_the_shipped_mnist_preset_trains_from_the_shared_idx_files(tmp_path):
    # the preset's data_dir is relative to the repository root, where Tune's trial runs elsewhere
    out = coopmarl(
        "train",
        "tune_configs/referential/eccles_mnist_scheduled.yaml",
        "--json",
        "--set",
        "training.iterations=1",
        "--set",
        "algorithm.updates_per_iteration=5",
        "--set",
        "algorithm.eval_games=100",
        "--set",
        "model.head_hidden=64",
        "--set",
        f"training.output_dir={tmp_path / 'results'}",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    state = json.loads(Path(summary["best_checkpoint"], "comm_state.json").read_text())
    assert state["dataset"]["test_file_only"] is True and state["dataset"]["image_shape"] == [28, 28]
    assert state["dataset"]["data_dir"] == MNIST
    assert math.isfinite(rows(summary["best_trial_dir"])[0]["learners"]["listener"]["total_loss"])


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--set", "algorithm.entropy_schedule=cosine"], "algorithm.entropy_schedule"),
        (["--set", "algorithm.batch_sizee=3"], "algorithm.batch_sizee"),
        (["--set", "model.multi_head=true"], "model.multi_head"),
        (["--set", "model.head_init=copy"], "model.head_init"),
        (["--set", "training.num_env_runners=1"], "training.num_env_runners"),
        (["--set", "algorithm.lr=0"], "algorithm.lr"),
        (
            ["--set", "env.config.data_dir=/nonexistent/mnist", "--set", "env.config.dataset=mnist"],
            "/nonexistent/mnist",
        ),
    ],
)
def test_bad_configs_exit_2_naming_the_key(tmp_path, capsys, extra, match):
    from rllib_ext.cli import main  # in-process: these fail before Ray starts

    assert main(["train", str(write(tmp_path)), *extra]) == 2
    assert match in capsys.readouterr().err


def test_tuned_preset_learns_to_communicate_on_digits(tmp_path):
    """The shipped digits preset (our tuned learner) makes the listener use the messages.

    Above the no-communication floor (~0.10 on this split: the listener's own label
    plus the most likely partner digit) only a listener that decodes the speaker's
    messages can score; I(M;D) > 1 nat says the speaker's messages name its digit.

    Budget: seed 0's listener starts to use the messages at about iteration 60 and passes
    2.5 x the floor at about 91 (validation 0.30 at 91, 0.39 at 101, 0.53 at 111, measured
    when the sampling stream became the trainer's own generator); 110 iterations leave margin.
    """
    out = coopmarl(
        "train",
        "tune_configs/referential/eccles_digits.yaml",
        "--json",
        "--set",
        "training.iterations=110",
        "--set",
        "training.checkpoint_every=110",
        "--set",
        "algorithm.eval_games=500",
        "--set",
        f"training.output_dir={tmp_path}",
        "--set",
        "training.name=tuned",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    history = rows(json.loads(out.stdout.strip().splitlines()[-1])["best_trial_dir"])
    last = history[-1]["comm"]
    floor = 0.11
    assert last["validation_accuracy"] > 2.5 * floor, [r["comm"]["validation_accuracy"] for r in history[::10]]
    assert last["test_accuracy"] > 2.5 * floor
    assert last["mutual_information"] > 1.0
    assert history[-1]["comm"]["train_reward"] > history[0]["comm"]["train_reward"] + 0.3
