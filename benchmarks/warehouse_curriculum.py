"""Train small, fine-tune large: the layout-free HSNAC on the thesis preset, started from the weights it
learned on the small preset (``training.init_from``) against the same networks trained there from scratch;
per seed, per episode, raw data committed.

Three steps, each one command (``RUN`` is a ``coopmarl train`` experiment directory, one seed each)::

    # 1. every 20th checkpoint of each run, sampled, on 20 validation episodes of the thesis preset
    .venv/bin/python benchmarks/warehouse_curriculum.py validate RUN [RUN ...] --out docs/results/warehouse/from_small
    # 2. each run's checkpoint chosen on validation and its last (RUN@100), on the 50 test episodes,
    #    sampled and greedy (warehouse_thesis_table.py's collect: one JSON per run and iteration, actors exported)
    .venv/bin/python benchmarks/warehouse_curriculum.py collect RUN@60 RUN@100 ... --out docs/results/warehouse/from_small
    # 3. docs/results/warehouse_transfer.md's block between <!-- from_small:begin --> and <!-- from_small:end -->
    #    and OUT/curves.png from those files (--check: exit 1 when the page disagrees)
    .venv/bin/python benchmarks/warehouse_curriculum.py report docs/results/warehouse/from_small [--check]

The runs are ``tune_configs/warehouse/hsnac_thesis_from_small_m20.yaml`` (``GROUPS["from_small"]``, its start
the checkpoints in ``OUT/init/``) and ``hsnac_thesis_layout_free_m20.yaml`` (``GROUPS["scratch"]``). Test
episodes are ``episode_seeds(0, 50)`` of the thesis preset, those of ``warehouse_thesis_table.py``: PDM, FM and
issue 20's HSNAC (trained on the thesis preset with the layout-sized actor) are read from
``docs/results/warehouse/thesis_fast``, and the starting actors' own test numbers (iteration 0 here) from
``docs/results/warehouse/transfer_m20``, where issue 19 measured them without retraining.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np
import warehouse_thesis_table as table  # benchmarks/ is on sys.path when run as a script
from results_page import rewrite_between
from warehouse_table import ci95
from warehouse_transfer import _rate, _seed_row

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "results" / "warehouse_transfer.md"
BEGIN, END = "<!-- from_small:begin -->", "<!-- from_small:end -->"
THESIS_FAST = REPO / "docs" / "results" / "warehouse" / "thesis_fast"
TRANSFER = REPO / "docs" / "results" / "warehouse" / "transfer_m20"
#: group -> (run-name prefix, how the tables name it)
GROUPS = {
    "from_small": ("hsnac_thesis_from_small_m20", "layout-free HSNAC, started from the small preset's weights"),
    "scratch": ("hsnac_thesis_layout_free_m20", "layout-free HSNAC, from scratch"),
}
MODES = ("sampled", "greedy")
EVERY = 20
#: training budgets (iterations on the thesis preset) at which each group's checkpoint is chosen on validation
BUDGETS = (100, 200)
#: training iterations at which the curves are compared (mean of the 5 iterations ending there)
CURVE_AT = (10, 20, 50, 100, 150, 200)


def group_of(run: str) -> str:
    for group, (prefix, _) in GROUPS.items():
        if run.startswith(prefix + "_s"):
            return group
    raise SystemExit(f"{run}: not a run of {[p for p, _ in GROUPS.values()]}")


def cmd_validate(args) -> None:
    table.validate_checkpoints(args.runs, Path(args.out) / table.VALIDATION_FILE, args.seed, args.episodes, every=EVERY)


def cmd_collect(args) -> None:
    table.cmd_collect(
        argparse.Namespace(runs=args.runs, episodes=args.episodes, seed=args.seed, modes=list(MODES), out=args.out)
    )


def _chosen_up_to(entry: dict, budget: int) -> str:
    """The iteration (a key of ``entry["checkpoints"]``) with the highest validation rate among those <= ``budget``."""
    its = [it for it in entry["checkpoints"] if int(it) <= budget]
    return max(its, key=lambda it: _rate(entry["checkpoints"][it]["sampled"]))


def _record(by_name: dict, run: str, iteration: str) -> dict:
    if f"{run}_it{iteration}" not in by_name:
        raise SystemExit(f"{run}@{iteration} has no test record: collect it")
    return by_name[f"{run}_it{iteration}"]


def _windowed(curve: dict, at: int, width: int = 5) -> float:
    """The mean training (sampled) picker pick rate over the ``width`` iterations ending at ``at`` (nan if none)."""
    values = [v for i, v in zip(curve["iteration"], curve["picker_pick_rate"]) if at - width < i <= at]
    values = [v for v in values if v is not None and np.isfinite(v)]  # none or nan: no episode ended then
    return float(np.mean(values)) if values else float("nan")


def _load(raw: Path) -> dict:
    runs = [json.loads(p.read_text()) for p in sorted(raw.glob("*_it*.json"))]
    runs.sort(key=lambda r: (group_of(r["run"]), r["training_seed"], r["checkpoint_iteration"]))
    _, thesis_all = table._load(THESIS_FAST)
    thesis_runs = [r for r in thesis_all if r["method"] == "HSNAC"]
    starts = {}
    for seed_dir in sorted((raw / "init").iterdir()):
        seed, it = seed_dir.name.removeprefix("seed").split("_it")
        starts[int(seed)] = json.loads((TRANSFER / f"seed{seed}_it{it}.json").read_text())
    return {
        "runs": runs,
        "validation": json.loads((raw / table.VALIDATION_FILE).read_text()),
        "base": json.loads((THESIS_FAST / "baselines.json").read_text()),
        "thesis_runs": thesis_runs,
        "thesis_chosen": table._chosen_runs(json.loads((THESIS_FAST / table.VALIDATION_FILE).read_text()), thesis_all)[
            "HSNAC"
        ],
        "starts": starts,
    }


def _longest_curves(records: list[dict]) -> dict[int, dict]:
    """Training seed -> the longest training curve among its records."""
    out: dict[int, dict] = {}
    for r in records:
        seed = r["training_seed"]
        if seed not in out or len(r["curve"]["iteration"]) > len(out[seed]["iteration"]):
            out[seed] = r["curve"]
    return out


def _curves(data: dict) -> dict[str, dict[int, dict]]:
    """Group (and ``thesis``: issue 20's HSNAC runs) -> training seed -> its longest training curve."""
    out = {g: _longest_curves([r for r in data["runs"] if group_of(r["run"]) == g]) for g in GROUPS}
    out["thesis"] = _longest_curves(data["thesis_runs"])
    return out


def tables(data: dict) -> str:
    runs, base, validation = data["runs"], data["base"], data["validation"]
    pdm, fm = _rate(base["pdm"]), _rate(base["fm"])
    chosen = table.chosen_on_validation(validation)  # among every checkpoint: the bold cells below
    by_name = {r["run"]: r for r in runs}  # a budget's choice without a test record: _record names it
    n = len(base["pdm"])
    lines = [
        f"Test episodes: `episode_seeds({base['evaluation_seed']}, {n})` of the thesis preset, the same for every "
        "row and for issue 20's. Per run: picker pick rate (order lines per picker-hour), mean ± 95 % CI over the "
        "episodes. Raw data: `warehouse/from_small/`.",
        "",
        "| run | seed | iteration | chosen on validation among iterations | sampled | greedy | sampled: orders completed | "
        "sampled: picker distance (m) | training wall-clock (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        cells = [f"{_rate(r[m]):.2f} ± {ci95([e['picker_pick_rate'] for e in r[m]]):.2f}" for m in MODES]
        done, walk = (float(np.mean([e[k] for e in r["sampled"]])) for k in ("completed", "picker_distance_m"))
        entry = validation["runs"][r["run"].rsplit("_it", 1)[0]]
        trained = max(int(it) for it in entry["checkpoints"])
        mark = ", ".join(
            f"<= {b}" for b in BUDGETS if b <= trained and _chosen_up_to(entry, b) == str(r["checkpoint_iteration"])
        )
        lines.append(
            f"| {GROUPS[group_of(r['run'])][1]} | {r['training_seed']} | {r['checkpoint_iteration']} | {mark} | "
            f"{' | '.join(cells)} | {done:.2f} | {walk:.0f} | {r['training_wall_s']:.0f} |"
        )
    lines += [
        "",
        f"Mean of the seeds' means ± std over seeds; PDM {pdm:.2f}, FM {fm:.2f} (same episodes).",
        "",
        "| policy | picker pick rate | vs PDM | vs FM | iterations on the thesis preset (per seed) |",
        "|---|---|---|---|---|",
    ]
    starts = [data["starts"][s] for s in sorted(data["starts"])]
    for mode in MODES:
        rates = [_rate(r["layouts"]["thesis"][mode]) for r in starts]
        label = f"the starting actors (trained on small, chosen on small validation), no retraining, {mode}"
        lines.append(_seed_row(label, rates, pdm, fm, ", ".join("0" for _ in starts)))
    for group, (_, name) in GROUPS.items():
        mine = [r for r in runs if group_of(r["run"]) == group]
        trained = max(
            int(it) for run, e in validation["runs"].items() if group_of(run) == group for it in e["checkpoints"]
        )
        for budget in [b for b in BUDGETS if b <= trained]:
            picks = [
                _record(by_name, run, _chosen_up_to(entry, budget))
                for run, entry in validation["runs"].items()
                if group_of(run) == group
            ]
            last = [r for r in mine if r["checkpoint_iteration"] == budget]
            rows = [(f"checkpoint chosen on validation among iterations <= {budget}", picks)]
            rows.append((f"iteration {budget}", last))
            for label, group_runs in rows:
                group_runs = sorted(group_runs, key=lambda r: r["training_seed"])
                for mode in MODES:
                    its = ", ".join(str(r["checkpoint_iteration"]) for r in group_runs)
                    rates = [_rate(r[mode]) for r in group_runs]
                    lines.append(_seed_row(f"{name}, {label}, {mode}", rates, pdm, fm, its))
    for mode in MODES:
        rates = [_rate(r[mode]) for r in data["thesis_chosen"]]
        its = ", ".join(str(table._iteration(r)) for r in data["thesis_chosen"])
        label = f"issue 20's HSNAC (layout-sized actor, thesis preset only), chosen on validation, {mode}"
        lines.append(_seed_row(label, rates, pdm, fm, its))

    curves = _curves(data)
    names = {**{g: GROUPS[g][1] for g in GROUPS}, "thesis": "issue 20's HSNAC (layout-sized actor), from scratch"}
    lines += [
        "",
        "Training curves (sampled actions, the episodes that ended in each iteration): the mean over the 5 "
        "iterations ending at each iteration, mean of the seeds (each seed's value after it).",
        "",
        "| run | " + " | ".join(f"iteration {i}" for i in CURVE_AT) + " |",
        "|---|" + "---|" * len(CURVE_AT),
    ]
    for group, by_seed in curves.items():
        cells = []
        for at in CURVE_AT:
            values = [_windowed(by_seed[s], at) for s in sorted(by_seed)]
            if not np.isfinite(values).any():  # not trained that far
                cells.append("–")
                continue
            cells.append(f"{np.nanmean(values):.1f} ({', '.join(f'{v:.1f}' for v in values)})")
        lines.append(f"| {names[group]} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"Validation: every {EVERY}th checkpoint of each run, sampled, on "
        f"`episode_seeds({validation['seed']}, {validation['episodes']})` of the thesis preset; the highest mean "
        "picker pick rate is chosen (in bold).",
        "",
        "| run | chosen | validation picker pick rate per iteration |",
        "|---|---|---|",
    ]
    for run, entry in sorted(validation["runs"].items()):
        cells = []
        for it in sorted(entry["checkpoints"], key=int):
            cell = f"{it}: {_rate(entry['checkpoints'][it]['sampled']):.1f}"
            cells.append(f"**{cell}**" if it == chosen[run] else cell)
        lines.append(f"| {run} | {chosen[run]} | {', '.join(cells)} |")
    return "\n".join(lines) + "\n"


def save_figure(raw: Path, data: dict) -> Path:
    """``raw/curves.png``: each run's training curve (5-iteration mean, sampled) with issue 20's thesis-preset runs
    for the same iterations, and each run's validation rate per checkpoint; PDM and FM (test) as lines."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 4.5), dpi=110)
    FigureCanvasAgg(fig)
    left, right = fig.subplots(1, 2, sharey=True)
    colours = {"from_small": "C0", "scratch": "C1", "thesis": "grey"}
    last = max(r["checkpoint_iteration"] for r in data["runs"])
    groups = _curves(data)
    labels = {**{g: GROUPS[g][1] for g in GROUPS}, "thesis": "issue 20's HSNAC, from scratch"}
    for group, by_seed in groups.items():
        for k, seed in enumerate(sorted(by_seed)):
            xs = [i for i in by_seed[seed]["iteration"] if i <= last]
            ys = [_windowed(by_seed[seed], i) for i in xs]
            left.plot(xs, ys, color=colours[group], linewidth=1, label=labels[group] if k == 0 else None)
    for run, entry in data["validation"]["runs"].items():
        its = sorted(entry["checkpoints"], key=int)
        right.plot(
            [int(i) for i in its],
            [_rate(entry["checkpoints"][i]["sampled"]) for i in its],
            marker="o",
            markersize=3,
            color=colours[group_of(run)],
        )
    for ax in (left, right):
        for name, colour in (("pdm", "black"), ("fm", "dimgrey")):
            level = _rate(data["base"][name])
            ax.axhline(level, color=colour, linestyle="--", linewidth=1, label=f"{name.upper()} ({level:.1f}, test)")
        ax.set_xlabel("training iteration on the thesis preset (2,000 env steps each)")
    left.set_ylabel("picker pick rate (lines/h)")
    left.set_title("training (sampled), 5-iteration mean")
    right.set_title(f"validation ({data['validation']['episodes']} episodes, sampled), every {EVERY}th checkpoint")
    left.legend(fontsize=7, loc="lower right")
    fig.suptitle("Thesis preset: layout-free HSNAC started from the small preset's weights vs from scratch")
    fig.tight_layout()
    path = raw / "curves.png"
    fig.savefig(path)
    return path


def cmd_report(args) -> int:
    raw = Path(args.raw)
    data = _load(raw)
    rc = rewrite_between(
        PAGE, BEGIN, END, tables(data), args.check, f"run benchmarks/warehouse_curriculum.py report {raw}"
    )
    if not args.check:
        print(f"wrote {PAGE}")
        print(f"wrote {save_figure(raw, data)}")
    return rc


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    v = sub.add_parser("validate")
    v.add_argument("runs", nargs="+")
    v.add_argument("--episodes", type=int, default=20)
    v.add_argument("--seed", type=int, default=table.VALIDATION_SEED)
    v.add_argument("--out", required=True)
    c = sub.add_parser("collect")
    c.add_argument("runs", nargs="+", help="RUN or RUN@ITERATION")
    c.add_argument("--episodes", type=int, default=50)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--out", required=True)
    r = sub.add_parser("report")
    r.add_argument("raw")
    r.add_argument("--check", action="store_true")
    args = parser.parse_args()
    os.chdir(REPO)
    if args.cmd == "report":
        return cmd_report(args)
    {"validate": cmd_validate, "collect": cmd_collect}[args.cmd](args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
