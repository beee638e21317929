"""CPU and wall-clock cost of one tiny ``coopmarl train``, with and without Ray's idle prestarted workers.

A local Ray started by ray.init prestarts one Python worker per CPU for its first driver.
They run without the job's runtime env (``rllib_ext.run.worker_runtime_env``), so no trial or
EnvRunner of ours can use them; ``rllib_ext.run.start_ray`` turns them off
(``prestart_worker_first_driver: False``). This benchmark runs the same one-iteration IAC
training (maintenance star, batch 200) both ways, alternating, and sums the user + system CPU
seconds of every process in the run's session (driver, Ray's daemons, workers), sampled from
``/proc`` every 0.1 s (a process's last 0.1 s before it exits can be missed). The reference
runs the same CLI with ``ray.init``'s ``_system_config`` dropped, so Ray's default applies.

    python benchmarks/cli_startup.py --repeats 3 [--out docs/results/cli_startup/run0.json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from results_page import emit

REPO = Path(__file__).resolve().parents[1]
HZ = os.sysconf("SC_CLK_TCK")

REFERENCE = """
import sys, ray
init = ray.init
ray.init = lambda *a, **k: init(*a, **{key: v for key, v in k.items() if key != "_system_config"})
from rllib_ext.cli import main
sys.exit(main(sys.argv[1:]))
"""
OURS = "import sys\nfrom rllib_ext.cli import main\nsys.exit(main(sys.argv[1:]))\n"


def session_cpu(cmd: list[str]) -> tuple[float, float, int]:
    """(wall s, CPU s of every process in the command's session, idle Ray workers seen) for ``cmd``."""
    start = time.time()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True, cwd=REPO)
    seen: dict[int, tuple[str, float]] = {}
    while proc.poll() is None:
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit():
                continue
            try:
                stat = (entry / "stat").read_text()
                title = (entry / "cmdline").read_bytes().split(b"\0")[0].decode(errors="replace")
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2 :].split()
            if int(fields[3]) == proc.pid:  # field 6 of stat: the session id
                seen[int(entry.name)] = (
                    title or seen.get(int(entry.name), ("", 0.0))[0],
                    (int(fields[11]) + int(fields[12])) / HZ,
                )
        time.sleep(0.1)
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    if proc.returncode != 0:
        raise SystemExit(f"{cmd} failed ({proc.returncode}): {err[-2000:]}")
    idle = sum(1 for title, _ in seen.values() if title.startswith("ray::IDLE"))
    return time.time() - start, sum(cpu for _, cpu in seen.values()), idle


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", help="write the JSON results here (raw data)")
    a = p.parse_args()
    runs: dict[str, list[dict]] = {"ours": [], "ray_default": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(a.repeats):
            for label, code in (("ours", OURS), ("ray_default", REFERENCE)):
                cfg = Path(tmp, f"{label}{r}.yaml")
                cfg.write_text(
                    yaml.safe_dump(
                        {
                            "env": {"name": "maintenance", "config": {"topology": "star"}},
                            "algorithm": {"name": "a2c", "train_batch_size": 200},
                            "model": {"critic": "iac", "actor_hidden": [16, 16], "critic_hidden": [16, 16]},
                            "training": {"iterations": 1, "output_dir": str(Path(tmp, "results")), "name": cfg.stem},
                        }
                    )
                )
                wall, cpu, idle = session_cpu([sys.executable, "-c", code, "train", str(cfg), "--json"])
                runs[label].append({"wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "idle_workers_seen": idle})
                print(f"repeat {r + 1} {label}: wall {wall:.1f} s, CPU {cpu:.1f} s, idle workers {idle}", flush=True)
    med = {k: {m: statistics.median(x[m] for x in v) for m in ("wall_s", "cpu_s")} for k, v in runs.items()}
    emit(
        {
            "command": "python benchmarks/cli_startup.py " + " ".join(sys.argv[1:]),
            "runs": runs,
            "median": med,
            "cpu_ratio_default_over_ours": round(med["ray_default"]["cpu_s"] / med["ours"]["cpu_s"], 3),
            "wall_ratio_default_over_ours": round(med["ray_default"]["wall_s"] / med["ours"]["wall_s"], 3),
        },
        a.out,
    )


if __name__ == "__main__":
    main()
