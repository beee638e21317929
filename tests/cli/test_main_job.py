"""The README's first command: ``scripts/main_job.sh`` sweeps the quickstart config and evaluates the best policy.

It is also the maintenance learning test. The learned policy must clear a floor that no non-learning policy
here reaches: availability at least 0.1 above the corrective heuristic's *and* a maintenance frequency below
0.6 x the preventive heuristic's. Corrective fails the first part (0.792), preventive the second (1.187 visits
per step), and the untrained actor both (greedy availability 0.15-0.20 after 10 and 20 iterations). Measured
with the shipped config (2 seeds x 40 iterations, 115 s on the 2 idle cores): the best checkpoint (seed 0,
iteration 40) gives 0.9518 availability at 0.532 on 100 episodes, against corrective 0.7920 and preventive
0.9415 at 1.187. Seed 1's last checkpoint gives 0.943 at 0.517. At 40 iterations the learned policy
beats preventive's availability only narrowly (+0.010 and +0.0015), so this test does not ask for that.
"""

import json
import subprocess
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
QUICKSTART = REPO / "tune_configs" / "maintenance" / "quickstart.yaml"


def tables(stdout: str) -> dict[str, dict[str, float]]:
    """The evaluation tables the job prints, by title: ``{title: {metric: mean}}``."""
    out: dict[str, dict[str, float]] = {}
    for block in stdout.split("\n\n"):
        lines = [line for line in block.strip().splitlines() if line.strip()]
        heads = [i for i, line in enumerate(lines) if line.split()[:2] == ["metric", "mean"]]
        if heads and heads[0] >= 1:
            out[lines[heads[0] - 1]] = {row.split()[0]: float(row.split()[1]) for row in lines[heads[0] + 1 :]}
    return out


def test_the_main_job_sweeps_two_seeds_and_its_best_policy_clears_the_learning_floor(tmp_path):
    if not (REPO / ".venv" / "bin" / "coopmarl").is_file():
        pytest.skip("scripts/main_job.sh runs .venv/bin/coopmarl; run scripts/setup.sh first")
    config = tmp_path / "quickstart.yaml"
    config.write_text(yaml.safe_dump({"base": str(QUICKSTART), "training": {"output_dir": str(tmp_path / "out")}}))
    job = subprocess.run(
        ["bash", str(REPO / "scripts" / "main_job.sh"), str(config)],
        capture_output=True,
        text=True,
        timeout=1500,
        cwd=tmp_path,
    )
    assert job.returncode == 0, job.stderr[-3000:]
    summary = json.loads(job.stdout.splitlines()[0])
    assert summary["trials"] == 2 and summary["failed_trials"] == 0
    assert Path(summary["best_checkpoint"]).is_relative_to(tmp_path / "out")
    assert not (REPO / "results" / Path(summary["experiment_dir"]).name).exists()  # nothing written into the repo
    found = tables(job.stdout)
    learned = next(v for k, v in found.items() if k.startswith("learned-greedy policy from"))
    assert "100 episodes" in next(k for k in found if k.startswith("learned-greedy"))
    corrective = found["corrective heuristic, same episodes"]
    preventive = found["preventive heuristic, same episodes"]
    assert learned["availability"] > corrective["availability"] + 0.1, (learned, corrective)
    assert learned["maintenance_frequency"] < 0.6 * preventive["maintenance_frequency"], (learned, preventive)
