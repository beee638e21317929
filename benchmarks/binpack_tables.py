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
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

from results_page import rewrite_between, seed_stats
from sweeps import log as log_line

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "tune_configs" / "binpack" / "alphazero.yaml"
SEEDS = (0, 1, 2, 3, 4)
DATA = ROOT / "docs" / "results" / "binpack" / "alphazero"
RAW = DATA / "raw.json"
CURVES = DATA / "curves.json"
FIGURE_CURVES = DATA / "self_play_curves.png"
FIGURE_PACKINGS = DATA / "packings_seed0.png"
DOC = ROOT / "docs" / "results" / "binpack.md"
BEGIN, END = "<!-- alphazero-tables:begin -->", "<!-- alphazero-tables:end -->"
#: The instance sets: name -> (experiment YAML of the instance family, episode_seeds(seed, count)). The
#: validation set chose every evaluation knob of ours (docs/results/binpack.md); the test sets were not used
#: to choose anything. The fixed-demand sites' first 20 instances are the thesis-sized sets of Table 3.3.
SETS = {
    "validation": ("synthetic.yaml", 1, 100),
    "test": ("synthetic.yaml", 0, 100),
    "du1": ("du1.yaml", 0, 100),
    "du2": ("du2.yaml", 0, 100),
}
#: The evaluation searches, as overrides of the checkpoint's algorithm section. "thesis search" is
#: alphazero.yaml's own (Table 3.1: 200 simulations, c_puct 1, finished packings valued by the Ranked-Reward
#: buffer, no playouts, the moves played). "our search" is the one alphazero_2core.yaml ships (chosen on the
#: validation set for the 2-core network): 2r - 1 terminal values, a random playout mixed into each leaf
#: value at 0.5, c_puct 2, and it returns the best packing it met; the packing its moves played is its own row.
SEARCHES = {
    "thesis search": {},
    "our search": {
        "eval_terminal_value": "reward",
        "eval_rollout_mix": 0.5,
        "eval_c_puct": 2.0,
        "eval_keep_best": True,
    },
}
LEARNED = ("thesis search", "our search, played", "our search, keep best", "network alone")
BASELINES = ("hvraa", "lego", "mcts", "mcts, keep best")
METRICS = ("mean_reward", "optimality_ratio", "utilisation", "used_height", "failed")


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
    log_line(work, f"seed{seed}", 0, time.time() - started)
    (work / f"seed{seed}.done").touch()
    return 0


def run(work: Path, seeds: list[int], parallel: int) -> int:
    """Train every seed not yet done, ``parallel`` at a time (counting seeds another ``run`` is training);
    returns the first failure's exit status."""
    work.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    mine: dict[int, subprocess.Popen] = {}
    started: dict[int, float] = {}
    while True:
        for seed, proc in list(mine.items()):
            if proc.poll() is not None:
                del mine[seed]
                if proc.returncode != 0:
                    log_line(work, f"seed{seed}", proc.returncode, time.time() - started[seed])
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
            started[seed] = time.time()
            mine[seed] = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, env=env)
            (work / f"seed{seed}" / "pid").write_text(str(mine[seed].pid))
        time.sleep(5)


def _experiment(name: str):
    from rllib_ext.experiment import load_experiment

    return load_experiment(ROOT / "tune_configs" / "binpack" / name)


def _records(policy: str, set_name: str, train_seed, seeds: list[int], episodes: list[dict]) -> list[dict]:
    return [
        {
            "set": set_name,
            "policy": policy,
            "train_seed": train_seed,
            "instance_seed": int(seed),
            **{k: round(float(ep[k]), 6) for k in METRICS},
        }
        for seed, ep in zip(seeds, episodes, strict=True)
    ]


def _baseline_records() -> list[dict]:
    from envs.binpack import run_baseline, with_keep_best
    from envs.common.stats import episode_seeds

    out = []
    for set_name, (yaml_name, seed, count) in SETS.items():
        config = _experiment(yaml_name).env.config
        seeds = episode_seeds(seed, count)
        for name in BASELINES:
            if name == "mcts, keep best":
                episodes = run_baseline(with_keep_best(config), "mcts", seeds)
            else:
                episodes = run_baseline(config, name, seeds)
            out += _records(name, set_name, None, seeds, episodes)
        print(f"[binpack_tables] baselines on {set_name}", file=sys.stderr, flush=True)
    return out


def _seed_records(checkpoint: Path, train_seed: int) -> tuple[list[dict], dict]:
    """Every instance of every set under every learned protocol, for one trained network; and seconds taken."""
    import torch

    from envs.common.config import from_mapping, to_mapping
    from envs.common.stats import episode_seeds
    from rllib_ext.binpack.algorithm import load_ranked_reward
    from rllib_ext.binpack.evaluation import load_policy_value, policy_head_episodes, search_episodes
    from rllib_ext.checkpoints import load_experiment

    torch.set_num_threads(1)
    base = load_experiment(checkpoint).sections["algorithm"]
    module = load_policy_value(checkpoint)
    ranked = load_ranked_reward(checkpoint, base)
    out, seconds = [], {}
    for set_name, (yaml_name, seed, count) in SETS.items():
        config = _experiment(yaml_name).env.config
        seeds = episode_seeds(seed, count)
        for search, overrides in SEARCHES.items():
            section = from_mapping(type(base), {**to_mapping(base), **overrides}, prefix="algorithm")
            played: list = []
            started = time.perf_counter()
            episodes = search_episodes(
                module, section, config, seeds, ranked, section.simulations_for_evaluation, played=played
            )
            seconds[f"{set_name}/{search}"] = round((time.perf_counter() - started) / len(seeds), 4)
            if section.eval_keep_best:
                out += _records(f"{search}, played", set_name, train_seed, seeds, played)
                out += _records(f"{search}, keep best", set_name, train_seed, seeds, episodes)
            else:
                out += _records(search, set_name, train_seed, seeds, episodes)
        out += _records("network alone", set_name, train_seed, seeds, policy_head_episodes(module, config, seeds))
        print(f"[binpack_tables] seed {train_seed} on {set_name}", file=sys.stderr, flush=True)
    return out, seconds


def _packing_figure(checkpoint: Path) -> None:
    """Thesis Fig. 3.3: seed 0's network with the thesis search on the first 3 test instances, beside
    HVRAA and the optimum."""
    from envs.common.stats import episode_seeds
    from rllib_ext.binpack import policy
    from rllib_ext.binpack.algorithm import load_ranked_reward
    from rllib_ext.binpack.evaluation import load_policy_value
    from rllib_ext.binpack.plots import PLOT_INSTANCES, plot_packings
    from rllib_ext.checkpoints import load_experiment

    section = load_experiment(checkpoint).sections["algorithm"]
    module = load_policy_value(checkpoint)
    search = policy.EvaluationSearch.from_section(section, load_ranked_reward(checkpoint, section))
    config = _experiment("synthetic.yaml").env.config
    seeds = episode_seeds(0, 100)[:PLOT_INSTANCES]
    cores = policy.search_games(module.net, search, config, seeds, greedy=True, seed=0)
    plot_packings(FIGURE_PACKINGS, cores, config, seeds, "alphazero (thesis search), seed 0")


def collect(work: Path, only: list[int] | None) -> int:
    """Export and evaluate every finished seed (or the ``only`` ones, keeping the others' records)."""
    from rllib_ext.export import export

    done = [s for s in SEEDS if (work / f"seed{s}.done").exists()]
    todo = [s for s in done if only is None or s in only]
    if not todo:
        print(f"[binpack_tables] no finished seed to collect in {work}", file=sys.stderr)
        return 1
    raw = json.loads(RAW.read_text()) if RAW.exists() else {"records": [], "seconds_per_instance": {}}
    raw["records"] = [r for r in raw["records"] if r["train_seed"] not in todo]
    if not any(r["train_seed"] is None for r in raw["records"]):
        raw["records"] += _baseline_records()
    raw["sets"] = {k: {"config": v[0], "episode_seeds": [v[1], v[2]]} for k, v in SETS.items()}
    raw["searches"] = SEARCHES
    raw["config"] = str(CONFIG.relative_to(ROOT))
    DATA.mkdir(parents=True, exist_ok=True)
    for seed in todo:
        checkpoint = work / f"seed{seed}" / "checkpoint_final"
        export(checkpoint, DATA / "artefacts" / f"seed{seed}", onnx=False)
        records, seconds = _seed_records(checkpoint, seed)
        raw["records"] += records
        raw["seconds_per_instance"][str(seed)] = seconds
        if seed == 0:
            _packing_figure(checkpoint)
    raw["records"].sort(key=lambda r: (r["set"], r["policy"], -1 if r["train_seed"] is None else r["train_seed"]))
    RAW.write_text(json.dumps(raw, indent=0))
    curves = {}
    for seed in done:
        rows = [json.loads(x) for x in (work / f"seed{seed}" / "history.jsonl").read_text().splitlines() if x]
        curves[str(seed)] = [{k: (round(v, 6) if isinstance(v, float) else v) for k, v in r.items()} for r in rows]
    log = (work / "log.txt").read_text().splitlines() if (work / "log.txt").exists() else []
    CURVES.write_text(json.dumps({"curves": curves, "log": log}, indent=0))
    return 0


# ------------------------------------------------------------------ report


def _mean(xs: list[float]) -> float:
    return sum(xs) / len(xs)


def _ci(xs: list[float]) -> float:
    return seed_stats(xs)[2]


def _per_seed(raw: dict, set_name: str, policy: str, metric: str, first: int | None = None) -> dict:
    """train seed (None for a baseline) -> mean of ``metric`` over the set's (first ``first``) instances."""
    by: dict = {}
    for r in raw["records"]:
        if r["set"] == set_name and r["policy"] == policy:
            by.setdefault(r["train_seed"], []).append(r[metric])
    return {k: _mean(v[:first] if first else v) for k, v in by.items()}


def _std_within(raw: dict, set_name: str, policy: str) -> float:
    """sigma_r over instances, averaged over the training seeds (the thesis's sigma_r is over instances)."""
    by: dict = {}
    for r in raw["records"]:
        if r["set"] == set_name and r["policy"] == policy:
            by.setdefault(r["train_seed"], []).append(r["mean_reward"])
    return _mean([math.sqrt(_mean([(x - _mean(v)) ** 2 for x in v])) for v in by.values()])


def _cell(values: dict, digits: int = 3) -> str:
    xs = list(values.values())
    if not xs:
        return "–"
    if len(xs) == 1 or None in values:
        return f"{xs[0]:.{digits}f}"
    return f"{_mean(xs):.{digits}f} ± {_ci(xs):.{digits}f}"


def tables(raw: dict, curves: dict) -> str:
    from binpack_alphazero import THESIS, THESIS_DU

    seeds = sorted({r["train_seed"] for r in raw["records"] if r["train_seed"] is not None})
    lines = [
        f"Trained seeds: {', '.join(map(str, seeds))} ({len(seeds)} of {len(SEEDS)}). Cells are means over the seeds "
        "± the 95 % confidence half-width (Student t, over the seeds); a baseline has one value. σ_r is the "
        "spread over instances, averaged over the seeds.",
        "",
        "**Table 3.2, 100 synthetic test instances** (`episode_seeds(0, 100)`):",
        "",
        "| policy | r̄ | r̄ thesis | σ_r | σ_r thesis | P(opt) | P(opt) thesis | U | failed |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    thesis_key = {"thesis search": "alphazero", "hvraa": "hvraa", "lego": "lego", "mcts": "mcts"}
    for policy in LEARNED + BASELINES:
        ref = THESIS.get(thesis_key.get(policy, ""))
        ref_txt = ("–", "–", "–") if ref is None else (f"{ref[0]:.3f}", f"{ref[1]:.3f}", f"{ref[2]:.2f}")
        r = _per_seed(raw, "test", policy, "mean_reward")
        if not r:
            continue
        lines.append(
            f"| {policy} | {_cell(r)} | {ref_txt[0]} | {_std_within(raw, 'test', policy):.3f} | {ref_txt[1]} | "
            f"{_cell(_per_seed(raw, 'test', policy, 'optimality_ratio'), 2)} | {ref_txt[2]} | "
            f"{_cell(_per_seed(raw, 'test', policy, 'utilisation'))} | "
            f"{_cell(_per_seed(raw, 'test', policy, 'failed'), 2)} |"
        )
    lines += [
        "",
        "**Per seed** (r̄ / P(opt) / share failed; validation `episode_seeds(1, 100)`, then test):",
        "",
        "| policy | " + " | ".join(f"seed {s}" for s in seeds) + " |",
        "|---|" + "---|" * len(seeds),
    ]
    for set_name in ("validation", "test"):
        for policy in LEARNED:
            r = _per_seed(raw, set_name, policy, "mean_reward")
            p = _per_seed(raw, set_name, policy, "optimality_ratio")
            f = _per_seed(raw, set_name, policy, "failed")
            cells = " | ".join(f"{r[s]:.3f} / {p[s]:.2f} / {f[s]:.2f}" for s in seeds)
            lines.append(f"| {policy} ({set_name}) | {cells} |")
    lines += [
        "",
        "**Table 3.3, fixed-demand sites, zero-shot** (the synthetic-trained networks, not trained on the sites; "
        "r̄ / U on the first 20 instances of `episode_seeds(0, 100)`, the thesis's set size, and on all 100):",
        "",
        "| policy | DU1 r̄ (20) | DU1 U (20) | DU1 r̄ / U (100) | DU2 r̄ (20) | DU2 U (20) | DU2 r̄ / U (100) |",
        "|---|---|---|---|---|---|---|",
    ]
    for policy in LEARNED + BASELINES:
        cells = []
        for du in ("du1", "du2"):
            r20 = _per_seed(raw, du, policy, "mean_reward", 20)
            u20 = _per_seed(raw, du, policy, "utilisation", 20)
            r100 = _per_seed(raw, du, policy, "mean_reward")
            u100 = _per_seed(raw, du, policy, "utilisation")
            cells += [_cell(r20), _cell(u20), f"{_cell(r100)} / {_cell(u100)}"]
        lines.append(f"| {policy} | " + " | ".join(cells) + " |")
    du1, du2 = THESIS_DU["du1"], THESIS_DU["du2"]
    best = {du: max((v for k, v in THESIS_DU[du].items() if k != "alphazero"), key=lambda t: t[0]) for du in THESIS_DU}
    lines.append(
        f"| thesis: alphazero (trained on the site) | {du1['alphazero'][0]:.3f} | {du1['alphazero'][1]:.3f} | – | "
        f"{du2['alphazero'][0]:.3f} | {du2['alphazero'][1]:.3f} | – |"
    )
    lines.append(
        f"| thesis: best baseline | {best['du1'][0]:.3f} | {best['du1'][1]:.3f} | – | "
        f"{best['du2'][0]:.3f} | {best['du2'][1]:.3f} | – |"
    )
    # training
    lines += [
        "",
        "**Self-play during training** (20 games per iteration, 200 simulations, moves sampled by visit counts "
        "until iteration 50, then the most visited), P(opt) averaged over blocks of 50 iterations, per seed; the wall-clock is the training time of each seed on the 2 cores (seeds 0-2 three at a time, seeds 3-4 two at a time; other jobs beside them, see the budget below):",
        "",
    ]
    runs = curves["curves"]
    blocks = [(a, a + 49) for a in range(1, 301, 50)]
    lines.append("| iterations | " + " | ".join(f"{a}–{b}" for a, b in blocks) + " | wall-clock s (300 it) |")
    lines.append("|---|" + "---|" * (len(blocks) + 1))
    for seed in sorted(runs, key=int):
        rows = runs[seed]
        cells = []
        for a, b in blocks:
            xs = [r["optimality_ratio"] for r in rows if a <= r["iteration"] <= b]
            cells.append(f"{_mean(xs):.2f}" if xs else "–")
        lines.append(f"| seed {seed} | " + " | ".join(cells) + f" | {rows[-1]['wall_s']:.0f} |")
    lines.append("")
    return "\n".join(lines) + "\n"


def figure_curves(curves: dict, path: Path) -> None:
    """Thesis Fig. 3.2: self-play reward and P(opt) per iteration, every seed and their mean."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    runs = curves["curves"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, metric, label in zip(axes, ("mean_reward", "optimality_ratio"), ("self-play r̄", "self-play P(opt)")):
        ys = []
        for seed in sorted(runs, key=int):
            rows = runs[seed]
            x = [r["iteration"] * 20 for r in rows]
            y = [r[metric] for r in rows]
            ax.plot(x, y, lw=0.6, alpha=0.35, label=f"seed {seed}")
            ys.append(y)
        n = min(len(y) for y in ys)
        mean = np.mean([y[:n] for y in ys], axis=0)
        k = 10  # a moving mean over 10 iterations (200 games)
        smooth = np.convolve(mean, np.ones(k) / k, mode="valid")
        ax.plot([20 * (i + k) for i in range(len(smooth))], smooth, color="black", lw=1.8, label="mean, 10-it window")
        ax.set_xlabel("self-play games")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7, loc="lower right")
    fig.suptitle("AlphaZero with Ranked Reward, Table 3.1 settings (thesis Fig. 3.2)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def report(check: bool) -> int:
    if not RAW.exists():
        print(f"{RAW}: no raw data; run `collect` first", file=sys.stderr)
        return 1
    raw = json.loads(RAW.read_text())
    curves = json.loads(CURVES.read_text())
    rc = rewrite_between(
        DOC, BEGIN, END, tables(raw, curves), check, "run `python benchmarks/binpack_tables.py report`"
    )
    if not check:
        figure_curves(curves, FIGURE_CURVES)
    return rc


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("run")
    p.add_argument("--work", type=Path, required=True)
    p.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    p.add_argument("--parallel", type=int, default=2)
    p = sub.add_parser("collect")
    p.add_argument("--work", type=Path, required=True)
    p.add_argument("--only", type=int, nargs="+", metavar="SEED", help="collect these seeds; keep the others' records")
    p = sub.add_parser("report")
    p.add_argument("--check", action="store_true")
    p = sub.add_parser("train-seed")
    p.add_argument("--work", type=Path, required=True)
    p.add_argument("--seed", type=int, required=True)
    args = parser.parse_args()
    if args.cmd == "run":
        return run(args.work.resolve(), args.seeds, args.parallel)
    if args.cmd == "train-seed":
        return train_seed(args.work.resolve(), args.seed)
    if args.cmd == "collect":
        return collect(args.work.resolve(), args.only)
    return report(args.check)


if __name__ == "__main__":
    raise SystemExit(main())
