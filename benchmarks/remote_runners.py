"""1 against 2 remote EnvRunner actors feeding the driver's learner, on a running Ray cluster (issue 16).

For each runner count N, one ``coopmarl train CONFIG --address ADDRESS`` with
``training.num_env_runners=N`` (each runner its own Ray actor with
``num_envs_per_env_runner`` copies; the learner in the trial's process), then
per iteration from its ``result.json``: env steps sampled, wall-clock, and
RLlib's own timers (``env_runner_sampling_timer``, ``learner_update_timer``,
``synch_weights``, ``synch_env_connectors``), the first iteration dropped as
warm-up. Prints the rows and the N=2 / N=1 ratio of env steps per second as
JSON (``--out`` writes it too).

    export COOPMARL_CLUSTER_DIR=/tmp/coopmarl-bench
    cluster/start_head.sh --port 6390 --num-cpus 2 && cluster/join_node.sh --num-cpus 1
    .venv/bin/python benchmarks/remote_runners.py --address "$(cat $COOPMARL_CLUSTER_DIR/address)" \
        --config tune_configs/maintenance/quickstart.yaml --set training.sampler=vector --iterations 8
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TIMERS = ("env_runner_sampling_timer", "learner_update_timer", "synch_weights", "synch_env_connectors")


def run(config: str, address: str, runners: int, iterations: int, overrides: list[str]) -> dict:
    with tempfile.TemporaryDirectory(prefix="coopmarl-remote-") as tmp:
        sets = [
            f"training.num_env_runners={runners}",
            f"training.iterations={iterations}",
            f"training.checkpoint_every={iterations}",
            f"training.output_dir={tmp}",
            "training.name=remote-runners",
            *overrides,
        ]
        cmd = [sys.executable, "-m", "rllib_ext", "train", config, "--address", address, "--json"]
        for s in sets:
            cmd += ["--set", s]
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"coopmarl train failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
        (result,) = Path(tmp).glob("remote-runners/*/result.json")
        rows = [json.loads(line) for line in result.read_text().splitlines() if line.strip()]
    rows = rows[1:]  # warm-up
    steps = [r["env_runners"]["num_env_steps_sampled"] for r in rows]
    times = [r["time_this_iter_s"] for r in rows]
    out = {
        "runners": runners,
        "iterations_measured": len(rows),
        "env_steps_per_iteration": statistics.mean(steps),
        "seconds_per_iteration": statistics.mean(times),
        "env_steps_per_s": sum(steps) / sum(times),
        "timers_s": {t: statistics.mean(r["timers"].get(t, 0.0) for r in rows) for t in TIMERS},
        "per_iteration": [{"env_steps": s, "seconds": t} for s, t in zip(steps, times)],
    }
    return out


def main() -> None:
    from results_page import emit  # benchmarks/ is on sys.path when run as a script

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--address", required=True, help="HOST:PORT of a running cluster (cluster/start_head.sh)")
    parser.add_argument("--config", default="tune_configs/maintenance/quickstart.yaml")
    parser.add_argument("--runners", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--iterations", type=int, default=8)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="dotted.key=value")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    results = {
        "command": "benchmarks/remote_runners.py "
        + " ".join(
            [f"--config {args.config}", f"--iterations {args.iterations}"]
            + [f"--runners {' '.join(map(str, args.runners))}"]
            + [f"--set {s}" for s in args.overrides]
        ),
        "cpus": os.cpu_count(),
        "load_at_start": os.getloadavg()[0],
        "rows": [run(args.config, args.address, n, args.iterations, args.overrides) for n in args.runners],
    }
    by_n = {row["runners"]: row for row in results["rows"]}
    if 1 in by_n and 2 in by_n:
        results["ratio_2_over_1"] = by_n[2]["env_steps_per_s"] / by_n[1]["env_steps_per_s"]
    emit(results, args.out)


if __name__ == "__main__":
    main()
