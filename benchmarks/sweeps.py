"""Running a study's ``coopmarl`` sweeps one after another, resumable, with a wall-clock log.

Used by the ``run`` commands of the benchmark scripts (``python benchmarks/X.py`` puts this
directory on ``sys.path``). ``WORK/log.txt`` gets one line per command, ``name: rc R, N s, load A B C``;
``WORK/<name>.done`` marks a finished one.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def coopmarl(*args: str) -> tuple[int, float]:
    """Run ``coopmarl ARGS`` (this interpreter, the repository as working directory): (exit status, seconds)."""
    start = time.time()
    proc = subprocess.run([sys.executable, "-m", "rllib_ext", *args], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    return proc.returncode, time.time() - start


def log(work: Path, name: str, rc: int, took: float) -> None:
    """Append ``name``'s line to ``WORK/log.txt``."""
    load = os.getloadavg()
    with (work / "log.txt").open("a") as f:
        f.write(f"{name}: rc {rc}, {took:.0f} s, load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}\n")


def run_sweeps(work: Path, sweeps: dict[str, tuple[Path, list[str]]], tag: str) -> int:
    """``coopmarl tune CONFIG SETS`` for each sweep not yet done, into ``WORK/res/<name>``, resumed when
    that directory exists. Stops at the first failure and returns its exit status (0 when all are done)."""
    work.mkdir(parents=True, exist_ok=True)
    for name, (config, sets) in sweeps.items():
        if (work / f"{name}.done").exists():
            continue
        resume = ["--resume", str(work / "res" / name)] if (work / "res" / name).exists() else []
        args = ["tune", str(config), "--json", *sets]
        args += ["--set", f"training.output_dir={work / 'res'}", "--set", f"training.name={name}", *resume]
        print(f"[{tag}] {name}: coopmarl {' '.join(args)}", file=sys.stderr, flush=True)
        rc, took = coopmarl(*args)
        log(work, name, rc, took)
        if rc != 0:
            return rc
        (work / f"{name}.done").touch()
    return 0
