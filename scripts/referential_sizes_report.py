"""The message-set-size table and figure of docs/results/referential.md (thesis Figs. 5.8-5.9), from the
per-iteration rows of the runs in docs/results/referential_sizes/runs/.

    .venv/bin/python scripts/referential_sizes_report.py            # rewrite the table and the figure
    .venv/bin/python scripts/referential_sizes_report.py --check    # exit 1 when the page disagrees

The runs are `benchmarks/comm_referential.py --variants baseline --messages ...` (digits, constant
entropy weight); ``referential_baseline_s<seed>.jsonl`` is |M| = 20 and
``referential_baseline_M<m>_s<seed>.jsonl`` any other size. Every size with at least one complete run
is in the table; the figure (``message_set_size_test.png``: final test accuracy against |M|, mean and
95 % CI over the seeds, as thesis Fig. 5.9 plots it) is not compared by ``--check``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
from results_page import rewrite_between, seed_stats  # noqa: E402  (benchmarks/ is not a package)

RUNS = REPO / "docs" / "results" / "referential_sizes" / "runs"
PAGE = REPO / "docs" / "results" / "referential.md"
FIGURE = REPO / "docs" / "results" / "referential_sizes" / "message_set_size_test.png"
BEGIN, END = "<!-- sizes:begin -->", "<!-- sizes:end -->"
ITERATIONS = 200
NAME = re.compile(r"referential_baseline(?:_M(\d+))?_s(\d+)\.jsonl")


def load_runs(runs: Path = RUNS) -> dict[int, dict[int, list[dict]]]:
    """``{|M|: {seed: rows}}`` of every complete run (all ``ITERATIONS`` rows)."""
    out: dict[int, dict[int, list[dict]]] = {}
    for path in sorted(runs.glob("referential_baseline*_s*.jsonl")):
        match = NAME.fullmatch(path.name)
        if match is None:
            continue
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        if len(rows) < ITERATIONS:
            print(f"{path.name}: {len(rows)} of {ITERATIONS} iterations, left out", file=sys.stderr)
            continue
        size = int(match.group(1) or 20)
        out.setdefault(size, {})[int(match.group(2))] = rows[:ITERATIONS]
    return dict(sorted(out.items()))


def first_epoch(rows: list[dict], level: float) -> str:
    """The epoch of the first row whose greedy validation accuracy reaches ``level`` ("never" if none)."""
    for r in rows:
        if r["validation_accuracy"] >= level:
            return f"{r['epoch']:.0f}"
    return "never"


def ci95(values: list[float]) -> float:
    """Half-width of the 95 % Student-t interval of the mean (nan for one value)."""
    return seed_stats(values)[2]


def table(runs: dict[int, dict[int, list[dict]]]) -> str:
    lines = [
        "Final values are at iteration 200 (208 epochs); accuracies are greedy, on 1,000 fixed games per split; "
        "mean ± 95 % CI over the seeds (Student t), with each seed's value after it.",
        "",
        "| \\|M\\| | seeds | epochs to val. 0.5 | epochs to val. 0.8 | val. acc. at it. 50 / 100 (mean) | "
        "final test acc. | per seed | final c(B) (mean; per seed) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for size, by_seed in runs.items():
        seeds = sorted(by_seed)
        rows = [by_seed[s] for s in seeds]
        test = [r[-1]["test_accuracy"] for r in rows]
        card = [r[-1]["effective_cardinality"] for r in rows]
        at = [float(np.mean([r[i - 1]["validation_accuracy"] for r in rows])) for i in (50, 100)]
        lines.append(
            f"| {size} | {', '.join(map(str, seeds))} | {', '.join(first_epoch(r, 0.5) for r in rows)} | "
            f"{', '.join(first_epoch(r, 0.8) for r in rows)} | {at[0]:.3f} / {at[1]:.3f} | "
            f"{np.mean(test):.3f}{f' ± {ci95(test):.3f}' if len(test) > 1 else ''} | "
            f"{', '.join(f'{v:.3f}' for v in test)} | "
            f"{np.mean(card):.1f}; {', '.join(f'{v:.0f}' for v in card)} |"
        )
    return "\n".join(lines) + "\n"


def figure(runs: dict[int, dict[int, list[dict]]], path: Path = FIGURE) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    sizes = list(runs)
    tests = [[rows[-1]["test_accuracy"] for rows in runs[m].values()] for m in sizes]
    cards = [[rows[-1]["effective_cardinality"] for rows in runs[m].values()] for m in sizes]
    fig = Figure(figsize=(10, 4), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    for ax, values, label in ((axes[0], tests, "final test accuracy"), (axes[1], cards, "final c(B)")):
        means = [float(np.mean(v)) for v in values]
        ax.errorbar(sizes, means, yerr=[ci95(v) if len(v) > 1 else 0 for v in values], marker="o", capsize=3)
        for m, v in zip(sizes, values):
            ax.scatter([m] * len(v), v, color="grey", s=8, zorder=3)
        ax.set_xlabel("|M|")
        ax.set_ylabel(label)
        ax.set_xticks(sizes)
    axes[1].plot(sizes, sizes, color="grey", linestyle=":", linewidth=1, label="c(B) = |M|")
    axes[1].legend(fontsize=8)
    fig.suptitle("Digits, constant entropy weight, 200 iterations: mean and 95 % CI over seeds (thesis Fig. 5.9)")
    fig.tight_layout()
    fig.savefig(path)
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 when the page disagrees with the runs")
    args = parser.parse_args()
    runs = load_runs()
    rc = rewrite_between(PAGE, BEGIN, END, table(runs), args.check, "run scripts/referential_sizes_report.py")
    if not args.check:
        print(f"wrote {PAGE}")
        print(f"wrote {figure(runs)}")
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
