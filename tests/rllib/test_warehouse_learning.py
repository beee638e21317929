"""HSNAC learns: a short run of the shipped small preset beats a floor that no non-learning policy here reaches.

The floor is 1.2 x the picker pick rate of uniformly random legal targets (``make_policy("random")``) on the
same evaluation episodes, as ``coopmarl evaluate`` reports it beside FM and PDM. Measured on
``episode_seeds(0, 20)``, random picks 79.6 lines/h (sd 8.5 per episode; 76.5 on the first 10), so over 10
episodes it sits about 6 standard errors below the floor. The untrained network does not reach it either: its
first iteration samples 66.7-71.0 lines/h (seeds 0-2). Calibration (seeds 0, 1, 2, ``--explore``, 10 episodes):
after 10 iterations 97.3 / 110.6 / 96.2, after 15 iterations 113.4 / 110.6 / 104.1, after 20 iterations
126.9 / 115.7 / 114.0 (PDM 135.6, FM 152.8). The test trains seed 0 for 15 iterations.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
PRESET = REPO / "tune_configs" / "warehouse" / "hsnac_small.yaml"
ITERATIONS = 15
FLOOR = 1.2  # x the random policy's picker pick rate


def coopmarl(*args, timeout=900):
    return subprocess.run(
        [sys.executable, "-m", "rllib_ext", *args], capture_output=True, text=True, timeout=timeout, cwd=REPO
    )


def test_a_short_hsnac_run_beats_the_random_floor_its_first_iteration_does_not(tmp_path):
    out = coopmarl(
        "train",
        str(PRESET),
        "--json",
        "--set",
        f"training.iterations={ITERATIONS}",
        "--set",
        f"training.checkpoint_every={ITERATIONS}",
        "--set",
        "training.seed=0",
        "--set",
        f"training.output_dir={tmp_path}",
        "--set",
        "training.name=learning",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    rows = [json.loads(line) for line in Path(summary["best_trial_dir"], "result.json").read_text().splitlines()]
    assert len(rows) == ITERATIONS
    evaluated = coopmarl("evaluate", summary["latest_checkpoint"], "--episodes", "10", "--explore", "--json")
    assert evaluated.returncode == 0, evaluated.stderr[-3000:]
    result = json.loads(evaluated.stdout.strip().splitlines()[-1])
    floor = FLOOR * result["baselines"]["random"]["picker_pick_rate"]["mean"]
    learned = result["metrics"]["picker_pick_rate"]["mean"]
    untrained = rows[0]["env_runners"]["picker_pick_rate"]  # the initial network's own sampled episodes
    assert untrained < floor, (untrained, floor)
    assert learned > floor, (learned, floor, [round(r["env_runners"]["picker_pick_rate"], 1) for r in rows])
    assert result["metrics"]["completed"]["mean"] == 1.0  # every episode delivered every order
