"""HSNAC learns: a short run of the shipped small preset beats a floor that no non-learning policy here reaches.

The floor is 1.2 x the picker pick rate of uniformly random legal targets (``make_policy("random")``) on the
same evaluation episodes, as ``coopmarl evaluate`` reports it beside FM and PDM. Measured on
``episode_seeds(0, 20)``, random picks 79.6 lines/h (sd 8.5 per episode; 76.5 on the first 10), so over 10
episodes it sits about 6 standard errors below the floor. The test trains seed 0 for 15 iterations with the
vectorised sampler on 4 copies of the env (``training.sampler: vector``, about 1.4x faster than RLlib's own runner
here; docs/results/vector_sampling.md shows both learn the same on this preset).

Calibration with these settings (2026-12-21, seeds 0, 1, 2, ``--explore``, 10 episodes, the floor 91.8 on them):
after 15 iterations 109.5 / 120.1 / 113.4. The untrained network does not reach the floor either. With 4 copies
the first iteration's 1,000 steps may end no episode (seeds 0 and 1), so the test reads the first iteration that
reports a pick rate (after at most one update): 70.2 / 65.8 / 79.3. The same calibration with RLlib's runner and
one copy: after 10 iterations 97.3 / 110.6 / 96.2, after 15 iterations 113.4 / 110.6 / 104.1, after 20 iterations
126.9 / 115.7 / 114.0 (PDM 135.6, FM 152.8); its first iteration sampled 66.7-71.0.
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
        "training.sampler=vector",
        "--set",
        "training.num_envs_per_env_runner=4",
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
    # the first sampled episodes: of the initial network, or after one update when the first iteration ended none
    first = next(i for i, r in enumerate(rows) if "picker_pick_rate" in r["env_runners"])
    assert first <= 1, first
    untrained = rows[first]["env_runners"]["picker_pick_rate"]
    assert untrained < floor, (untrained, floor)
    assert learned > floor, (learned, floor, [round(r["env_runners"]["picker_pick_rate"], 1) for r in rows])
    assert result["metrics"]["completed"]["mean"] == 1.0  # every episode delivered every order
