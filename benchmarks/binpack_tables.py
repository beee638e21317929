"""Issue 20: thesis Tables 3.2 and 3.3 at the thesis's budget (Table 3.1's settings, 5 seeds x 6,000 games).

AlphaZero with Ranked Reward trained with ``tune_configs/binpack/alphazero.yaml`` as it is: Table 3.1 and
the authors' code (200 self-play simulations per move, 10 epochs over each iteration's samples, buffer
100 at the 75th percentile, no root noise), 300 iterations x 20 games = 6,000 games per seed, seeds 0-4.

    .venv/bin/python benchmarks/binpack_tables.py run --work DIR        # train the seeds, 2 at a time, resumable
    .venv/bin/python benchmarks/binpack_tables.py collect --work DIR    # evaluate each seed -> raw data
    .venv/bin/python benchmarks/binpack_tables.py report [--check]

``run`` trains each seed in its own process (``DIR/seed<N>/``: checkpoints every 5 iterations, the
per-iteration history in ``history.jsonl``, the log in ``train.log``) and resumes a seed from its last
checkpoint when it is run again; ``DIR/seed<N>.done`` marks a finished seed and ``DIR/log.txt`` has one
line per finished process with its wall-clock and the load. ``collect`` evaluates every finished seed's
final network on the same instances under each evaluation protocol and writes every instance's result
to ``docs/results/binpack/alphazero/raw.json`` (the networks' weights beside it); ``report`` rewrites
the tables and figures of ``docs/results/binpack.md`` from those files (``--check``: exit 1 when the page
disagrees; tests/test_regenerate_results.py).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "tune_configs" / "binpack" / "alphazero.yaml"
SEEDS = (0, 1, 2, 3, 4)


def _log_line(work: Path, text: str) -> None:
    load = os.getloadavg()
    with (work / "log.txt").open("a") as f:
        f.write(f"{text}, load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}\n")


def _alive(pid_file: Path) -> bool:
    try:
        os.kill(int(pid_file.read_text()), 0)
    except (FileNotFoundError, ValueError, ProcessLookupError):
        return False
    except PermissionError:
        return True
    return True


def train_seed(work: Path, seed: int) -> int:
    """Train one seed to the config's iterations (resumed from ``checkpoint_latest`` when there is one);
    writes ``seed<N>.done`` and its ``log.txt`` line when it finishes."""
    from binpack_alphazero import train

    out = work / f"seed{seed}"
    out.mkdir(parents=True, exist_ok=True)
    (out / "pid").write_text(str(os.getpid()))
    latest = out / "checkpoint_latest"
    args = argparse.Namespace(
        config=str(CONFIG),
        set=[f"training.seed={seed}"],
        minutes=1e9,
        checkpoint_every=5,
        output_dir=str(out),
        resume=str(latest) if latest.exists() else None,
        reset_buffer=False,
    )
    started = time.time()
    train(args)
    _log_line(work, f"seed{seed}: {time.time() - started:.0f} s in this process")
    (work / f"seed{seed}.done").touch()
    return 0


def run(work: Path, seeds: list[int], parallel: int) -> int:
    """Train every seed not yet done, ``parallel`` at a time (counting seeds another ``run`` is training);
    returns the first failure's exit status."""
    work.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    mine: dict[int, subprocess.Popen] = {}
    while True:
        for seed, proc in list(mine.items()):
            if proc.poll() is not None:
                del mine[seed]
                if proc.returncode != 0:
                    _log_line(work, f"seed{seed}: rc {proc.returncode}")
                    return proc.returncode
        todo = [s for s in seeds if not (work / f"seed{s}.done").exists()]
        busy = [s for s in todo if s in mine or _alive(work / f"seed{s}" / "pid")]
        if not todo:
            return 0
        for seed in [s for s in todo if s not in busy][: max(0, parallel - len(busy))]:
            (work / f"seed{seed}").mkdir(exist_ok=True)
            log = (work / f"seed{seed}" / "train.log").open("a")
            cmd = [sys.executable, __file__, "train-seed", "--work", str(work), "--seed", str(seed)]
            print(f"[binpack_tables] seed {seed}: {' '.join(cmd)}", file=sys.stderr, flush=True)
            mine[seed] = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, env=env)
            (work / f"seed{seed}" / "pid").write_text(str(mine[seed].pid))
        time.sleep(5)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("run")
    p.add_argument("--work", type=Path, required=True)
    p.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    p.add_argument("--parallel", type=int, default=2)
    p = sub.add_parser("train-seed")
    p.add_argument("--work", type=Path, required=True)
    p.add_argument("--seed", type=int, required=True)
    args = parser.parse_args()
    if args.cmd == "run":
        return run(args.work.resolve(), args.seeds, args.parallel)
    if args.cmd == "train-seed":
        return train_seed(args.work.resolve(), args.seed)
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
