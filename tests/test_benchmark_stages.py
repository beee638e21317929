"""A run continued from another run's checkpoint (``training.init_from``) is read by
``benchmarks/warehouse_thesis_table.py`` as the second stage of one training: real ``coopmarl train``
runs on the tiny warehouse, real checkpoints, the benchmark run as a script."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from rllib_ext.guards import iteration_rows

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "tune_configs/warehouse/hsnac_tiny.yaml"


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=REPO, timeout=600)


def _train(out: Path, name: str, iterations: int, *extra: str) -> Path:
    res = _run(
        "-m", "rllib_ext", "train", str(TINY),
        "--set", f"training.iterations={iterations}", "--set", "training.checkpoint_every=1",
        "--set", "training.keep_checkpoints=10", "--set", f"training.output_dir={out}",
        "--set", f"training.name={name}", *extra,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    return out / name


def test_a_second_stage_counts_on_from_the_first_stages_checkpoint(tmp_path):
    first = _train(tmp_path, "first", 3)
    checkpoint = sorted(first.glob("*/checkpoint_*"))[1]  # iteration 2: the first stage trained on past it
    second = _train(
        tmp_path, "second", 2, "--set", "algorithm.entropy_floor=0.05", "--set", "algorithm.entropy_floor_coeff=0.5",
        "--set", f"training.init_from={checkpoint}",
    )  # fmt: skip
    out = tmp_path / "raw"
    bench = str(REPO / "benchmarks/warehouse_thesis_table.py")
    # RUN@ITERATION counts from the first stage's start: iteration 3 is the second stage's first checkpoint
    res = _run(bench, "collect", f"{second}@3", "--episodes", "1", "--modes", "greedy", "--out", str(out))
    assert res.returncode == 0, res.stderr[-3000:]
    record = json.loads((out / "second_it3.json").read_text())
    assert record["checkpoint_iteration"] == 3 and record["first_stage"] == {"run": "first", "until_iteration": 2}
    assert record["method"] == "HSNAC + entropy floor 0.05 x 0.5 from it. 2"
    curve = record["curve"]
    assert curve["iteration"] == [1, 2, 3]
    # the first stage's two rows (not its third), then the second stage's, whose counters start again at 0
    first_rows = iteration_rows(next(first.glob("*/result.json")).parent)
    steps = [first_rows[i]["env_runners"]["num_env_steps_sampled_lifetime"] for i in (1, 2)]
    assert curve["env_steps"][:2] == steps and curve["env_steps"][2] == steps[1] + steps[0]
    assert curve["time_s"][2] > curve["time_s"][1] == first_rows[2]["time_total_s"]
    assert curve["episodes"] == sorted(curve["episodes"])
    # only the second stage has a floor: its penalty is logged from its first row on
    assert curve["entropy_floor_penalty/picker"][:2] == [None, None] and curve["entropy_floor_penalty/picker"][2] > 0
    # validation keys the second stage's checkpoints by the same count (3 and 4), and --every filters on it
    res = _run(bench, "validate", str(second), "--episodes", "1", "--every", "2", "--out", str(out))
    assert res.returncode == 0, res.stderr[-3000:]
    validation = json.loads((out / "validation.json").read_text())
    assert list(validation["runs"]["second"]["checkpoints"]) == ["4"]
    # an iteration before the second stage's first checkpoint is not one of its checkpoints
    res = _run(bench, "collect", f"{second}@2", "--episodes", "1", "--modes", "greedy", "--out", str(out))
    assert res.returncode != 0 and "iteration 2 is in this run's first stage" in res.stderr, res.stderr[-2000:]
