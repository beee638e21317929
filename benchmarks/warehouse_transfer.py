"""One HSNAC for any warehouse (issue 19's stretch): layout-free actors trained on the small preset, run
without retraining on the thesis preset, against PDM and FM there; per seed, per episode, raw data committed.

Four steps, each one command (``RUN`` is a trial directory of ``hsnac_small_layout_free.yaml``, one per seed)::

    # 1. every kept checkpoint of each run on validation episodes of the layout it was trained on
    .venv/bin/python benchmarks/warehouse_transfer.py validate RUN [RUN ...] --out docs/results/warehouse/transfer
    # 2. PDM and FM on the test episodes of every layout
    .venv/bin/python benchmarks/warehouse_transfer.py baselines --out docs/results/warehouse/transfer
    # 3. each run's checkpoint chosen on validation (RUN) and any RUN@ITERATION, on every layout's test episodes
    .venv/bin/python benchmarks/warehouse_transfer.py collect RUN [RUN@300 ...] --out docs/results/warehouse/transfer
    # 4. docs/results/warehouse_transfer.md's tables from those files (--check: does the page agree?); the
    #    page's block for OUT is the one between <!-- NAME:begin --> and <!-- NAME:end -->, NAME = OUT's name
    .venv/bin/python benchmarks/warehouse_transfer.py report docs/results/warehouse/transfer [--check]

Layouts (``LAYOUTS``): ``small`` (``tune_configs/warehouse/small.yaml``, trained on) and ``thesis``
(``thesis.yaml``: 22 aisles, 16 AGVs, 8 pickers, 22 sectors). Test episodes are ``episode_seeds(0, 50)`` of
each layout, the seeds of ``warehouse_thesis_table.py`` (so the thesis-preset HSNAC trained there, read
from ``docs/results/warehouse/thesis_fast``, is on the same episodes); validation episodes are
``episode_seeds(20000, 20)`` of the training layout only: nothing of the thesis preset is looked at to
choose a checkpoint. ``sampled`` draws each action from the policy, ``greedy`` takes the argmax (what
``coopmarl infer`` runs). Each run's actors are exported, actor-only, to ``OUT/artefacts/<run>_it<N>/``;
``coopmarl infer ARTEFACT tune_configs/warehouse/thesis.yaml`` plays them on the thesis preset.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import warehouse_thesis_table as table  # benchmarks/ is on sys.path when run as a script
from results_page import rewrite_between
from warehouse_table import ci95

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "results" / "warehouse_transfer.md"
LAYOUTS = {"small": "tune_configs/warehouse/small.yaml", "thesis": "tune_configs/warehouse/thesis.yaml"}
TRAINED_ON = "small"
#: HSNAC trained at the thesis preset itself (issue 20's runs): the reference the transferred actor is read against
THESIS_TRAINED = REPO / "docs" / "results" / "warehouse" / "thesis_fast"
MODES = ("sampled", "greedy")


def _env_config(layout: str):
    import yaml

    from envs.common.config import from_mapping
    from envs.warehouse import WarehouseConfig

    data = yaml.safe_load((REPO / LAYOUTS[layout]).read_text())
    return from_mapping(WarehouseConfig, data["env"]["config"], prefix="env.config")


def validation_file(layout: str) -> str:
    """The validation record of ``layout``: ``validation.json`` for the training layout (the checkpoint
    choice), ``validation_<layout>.json`` for another (a deployment-time choice on the target itself)."""
    return table.VALIDATION_FILE if layout == TRAINED_ON else f"validation_{layout}.json"


def cmd_validate(args) -> None:
    """Every kept checkpoint of each run (``--every K``: those of iterations divisible by K), sampled, on
    ``layout``'s validation episodes; ``OUT/<validation_file(layout)>``, written after each checkpoint
    (checkpoints already in the file are skipped): :func:`warehouse_thesis_table.validate_checkpoints`."""
    path = Path(args.out) / validation_file(args.layout)
    config = _env_config(args.layout)
    table.validate_checkpoints(args.runs, path, args.seed, args.episodes, config, args.every, {"layout": args.layout})


def cmd_baselines(args) -> None:
    from envs.common.stats import episode_seeds
    from envs.warehouse import run_baseline

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = episode_seeds(args.seed, args.episodes)
    record = {"evaluation_seed": args.seed, "layouts": {}}
    for layout in LAYOUTS:
        config = _env_config(layout)
        record["layouts"][layout] = {"config": LAYOUTS[layout]}
        for h in ("pdm", "fm"):
            record["layouts"][layout][h] = run_baseline(config, h, seeds)
            print(f"{layout} {h}: done", file=sys.stderr, flush=True)
    (out / "baselines.json").write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {out / 'baselines.json'}")


def cmd_collect(args) -> None:
    import torch
    from warehouse_hsnac import trial_dir

    from envs.common.stats import episode_seeds
    from envs.warehouse.hierarchy import WarehouseHierarchy
    from rllib_ext.export import export
    from rllib_ext.warehouse.config import hierarchy_config

    torch.set_num_threads(1)
    out = Path(args.out)
    validation_path = out / table.VALIDATION_FILE
    chosen = table.chosen_on_validation(json.loads(validation_path.read_text())) if validation_path.exists() else {}
    seeds = episode_seeds(args.seed, args.episodes)
    views: dict = {}
    for spec in args.runs:
        run, at = table._run_spec(spec)
        if at is None:
            if run.name not in chosen:
                raise SystemExit(f"{run}: not in {validation_path}; run `validate` first or name RUN@ITERATION")
            at = int(chosen[run.name])
        trial = trial_dir(run)
        checkpoint, saved_at = table._checkpoint(trial, at)
        experiment, model, _, modules = table._policy_of(checkpoint)
        if not model.layout_free:
            raise SystemExit(f"{run}: trained without model.layout_free; its actors read the layout-sized observation")
        full = table._curve(trial)
        keep = sum(i <= saved_at for i in full["iteration"])
        curve = {k: v[:keep] for k, v in full.items()}
        record = {
            "run": f"{run.name}_it{saved_at}",
            "training_seed": experiment.sections["training"].seed,
            "checkpoint_iteration": saved_at,
            # chosen on the small preset's validation episodes when collected (the report reads the choice
            # from the validation files themselves)
            "chosen_on_validation": chosen.get(run.name) == str(saved_at),
            "training_wall_s": curve["time_s"][-1],
            "episodes_trained": curve["episodes"][-1],
            "evaluation_seed": args.seed,
            "curve": curve,
            "layouts": {},
        }
        for layout in LAYOUTS:
            key = (layout, hierarchy_config(model))
            if key not in views:  # the thesis preset's shortest-path tables take a while: build each view once
                views[key] = WarehouseHierarchy(_env_config(layout), key[1])
            env = views[key]
            record["layouts"][layout] = {}
            for mode in MODES:
                per_episode, _, wall = table._play(env, modules, seeds, mode, args.seed, f"{record['run']} {layout}")
                record["layouts"][layout][mode] = per_episode
                record["layouts"][layout][f"{mode}_wall_s"] = wall
        art = out / "artefacts" / record["run"]
        if art.exists():
            shutil.rmtree(art)
        export(checkpoint, art)
        record["artefact"] = str(art.relative_to(out))
        path = out / f"{record['run']}.json"
        path.write_text(json.dumps(record, indent=1) + "\n")
        print(f"wrote {path}", flush=True)


# ------------------------------------------------------------------------------------------------ report
def _rate(episodes: list[dict]) -> float:
    return float(np.mean([m["picker_pick_rate"] for m in episodes]))


def _load(raw: Path) -> tuple[dict, list[dict], dict[str, dict]]:
    """The baselines, every collected record and ``{layout: validation record}`` of ``raw``."""
    base = json.loads((raw / "baselines.json").read_text())
    runs = [json.loads(p.read_text()) for p in sorted(raw.glob("*_it*.json"))]
    runs.sort(key=lambda r: (r["checkpoint_iteration"], r["training_seed"]))
    validations = {
        layout: json.loads((raw / validation_file(layout)).read_text())
        for layout in LAYOUTS
        if (raw / validation_file(layout)).exists()
    }
    return base, runs, validations


def _chosen(validation: dict, runs: list[dict], what: str) -> list[dict]:
    """The records of each run's checkpoint chosen on ``validation`` (SystemExit naming the one to collect)."""
    by_name = {r["run"]: r for r in runs}
    out = []
    for run, iteration in table.chosen_on_validation(validation).items():
        if f"{run}_it{iteration}" not in by_name:
            raise SystemExit(
                f"{run}: the {what} (iteration {iteration}) has no test record; run `collect RUN@{iteration}`"
            )
        out.append(by_name[f"{run}_it{iteration}"])
    return sorted(out, key=lambda r: r["training_seed"])


def _thesis_trained() -> list[dict]:
    """The thesis-preset HSNAC runs' records of their checkpoints chosen on validation (issue 20's table)."""
    _, runs = table._load(THESIS_TRAINED)
    validation = json.loads((THESIS_TRAINED / table.VALIDATION_FILE).read_text())
    return table._chosen_runs(validation, runs)["HSNAC"]


def _seed_row(label: str, rates: list[float], pdm: float, fm: float, extra: str) -> str:
    mean = float(np.mean(rates))
    std = float(np.std(rates, ddof=1)) if len(rates) > 1 else float("nan")
    return f"| {label} | {mean:.2f} ± {std:.2f} | {mean / pdm - 1:+.1%} | {mean / fm - 1:+.1%} | {extra} |"


#: How each validation record's choice is named in the tables.
CHOICE = {
    "small": "checkpoint chosen on validation (small preset)",
    "thesis": "checkpoint chosen on the thesis preset's validation episodes",
}


def tables(base: dict, runs: list[dict], validations: dict[str, dict], reference: list[dict], name: str) -> str:
    n = len(base["layouts"]["thesis"]["pdm"])
    chosen = {layout: _chosen(v, runs, CHOICE[layout]) for layout, v in validations.items()}
    marks = {layout: {r["run"] for r in group} for layout, group in chosen.items()}
    lines = [
        f"Test episodes: `episode_seeds({base['evaluation_seed']}, {n})` of each layout, the same for every row. "
        "Per run: picker pick rate (order lines per picker-hour), mean ± 95 % CI over the episodes. Raw data: "
        f"`warehouse/{name}/`.",
        "",
        "| run (trained on small) | iteration | chosen on validation of | small, sampled | small, greedy | "
        "thesis preset, sampled | thesis preset, greedy | thesis preset, sampled: orders completed | "
        "thesis preset, sampled: picker distance (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        cells = []
        for layout in LAYOUTS:
            for mode in MODES:
                rates = [m["picker_pick_rate"] for m in r["layouts"][layout][mode]]
                cells.append(f"{np.mean(rates):.2f} ± {ci95(rates):.2f}")
        eps = r["layouts"]["thesis"]["sampled"]
        done, walk = (float(np.mean([m[k] for m in eps])) for k in ("completed", "picker_distance_m"))
        mark = ", ".join(layout for layout in marks if r["run"] in marks[layout])
        lines.append(
            f"| seed {r['training_seed']} | {r['checkpoint_iteration']} | {mark} | "
            + " | ".join(cells)
            + f" | {done:.2f} | {walk:.0f} |"
        )
    for h in ("pdm", "fm"):
        cells = []
        for layout in LAYOUTS:
            rates = [m["picker_pick_rate"] for m in base["layouts"][layout][h]]
            cells.append(f"{np.mean(rates):.2f} ± {ci95(rates):.2f}")
        eps = base["layouts"]["thesis"][h]
        done, walk = (float(np.mean([m[k] for m in eps])) for k in ("completed", "picker_distance_m"))
        lines.append(f"| {h.upper()} | | | {cells[0]} | | {cells[1]} | | {done:.2f} | {walk:.0f} |")
    groups = {CHOICE[layout]: group for layout, group in chosen.items()}
    seeds = {r["training_seed"] for r in runs}
    for it in sorted({r["checkpoint_iteration"] for r in runs}):
        group = [r for r in runs if r["checkpoint_iteration"] == it]
        # a row is a mean over every seed; an iteration only some seeds were collected at (a choice) is in
        # the table above
        if {r["training_seed"] for r in group} == seeds:
            groups[f"iteration {it}"] = group
    for layout in LAYOUTS:
        pdm, fm = _rate(base["layouts"][layout]["pdm"]), _rate(base["layouts"][layout]["fm"])
        lines += [
            "",
            f"**{layout}** ({LAYOUTS[layout]}): mean of the seeds' means ± std over seeds; PDM {pdm:.2f}, FM {fm:.2f}.",
            "",
            "| policy | picker pick rate | vs PDM | vs FM | iterations (per seed) |",
            "|---|---|---|---|---|",
        ]
        for label, group in groups.items():
            for mode in MODES:
                rates = [_rate(r["layouts"][layout][mode]) for r in group]
                its = ", ".join(str(r["checkpoint_iteration"]) for r in group)
                lines.append(_seed_row(f"layout-free HSNAC trained on small, {label}, {mode}", rates, pdm, fm, its))
        if layout == "thesis":
            for mode in MODES:
                rates = [_rate(r[mode]) for r in reference]
                its = ", ".join(str(table._iteration(r)) for r in reference)
                label = f"HSNAC trained on the thesis preset (issue 20), chosen on validation, {mode}"
                lines.append(_seed_row(label, rates, pdm, fm, its))
    for layout, validation in validations.items():
        picks = table.chosen_on_validation(validation)
        lines += [
            "",
            f"Validation on {layout} ({CHOICE[layout]}): checkpoints of each run, sampled, on "
            f"`episode_seeds({validation['seed']}, {validation['episodes']})` of {LAYOUTS[layout]}; the highest "
            "mean picker pick rate is chosen.",
            "",
            "| run | chosen | validation picker pick rate per iteration (the chosen one in bold) |",
            "|---|---|---|",
        ]
        for run, entry in validation["runs"].items():
            cells = []
            for it in sorted(entry["checkpoints"], key=int):
                cell = f"{it}: {_rate(entry['checkpoints'][it]['sampled']):.1f}"
                cells.append(f"**{cell}**" if it == picks[run] else cell)
            lines.append(f"| {run} | {picks[run]} | {', '.join(cells)} |")
    return "\n".join(lines) + "\n"


def save_figure(raw: Path, base: dict, validations: dict[str, dict]) -> Path:
    """``raw/validation.png``: each run's validation picker pick rate against the iteration of its checkpoint,
    one panel per layout validated (small: the layout trained on; thesis: run there without retraining), with
    PDM's and FM's test means on that layout as lines."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6 * len(validations), 4.5), dpi=110)
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(1, len(validations), sharey=True))
    for ax, (layout, validation) in zip(axes, validations.items()):
        for k, (run, entry) in enumerate(validation["runs"].items()):
            its = sorted(entry["checkpoints"], key=int)
            rates = [_rate(entry["checkpoints"][it]["sampled"]) for it in its]
            ax.plot([int(it) for it in its], rates, marker="o", markersize=3, color=f"C{k}", label=run)
        for name, colour in (("pdm", "black"), ("fm", "grey")):
            level = _rate(base["layouts"][layout][name])
            ax.axhline(level, color=colour, linestyle="--", linewidth=1, label=f"{name.upper()} ({level:.1f}, test)")
        ax.set_title(f"validation on {layout} ({validation['episodes']} episodes, sampled)")
        ax.set_xlabel("training iteration of the checkpoint (trained on small)")
    axes[0].set_ylabel("picker pick rate (lines/h)")
    axes[-1].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"Layout-free HSNAC trained on the small preset ({raw.name})")
    fig.tight_layout()
    path = raw / "validation.png"
    fig.savefig(path)
    return path


def markers(raw: Path) -> tuple[str, str]:
    """The page's block for the raw data in ``raw``: ``<!-- NAME:begin -->`` ... ``<!-- NAME:end -->``."""
    return f"<!-- {raw.name}:begin -->", f"<!-- {raw.name}:end -->"


def cmd_report(args) -> int:
    raw = Path(args.raw)
    begin, end = markers(raw)
    base, runs, validations = _load(raw)
    body = tables(base, runs, validations, _thesis_trained(), raw.name)
    rc = rewrite_between(PAGE, begin, end, body, args.check, f"run benchmarks/warehouse_transfer.py report {raw}")
    if not args.check:
        print(f"wrote {PAGE}")
        print(f"wrote {save_figure(raw, base, validations)}")
    return rc


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    v = sub.add_parser("validate")
    v.add_argument("runs", nargs="+")
    v.add_argument("--episodes", type=int, default=20)
    v.add_argument("--seed", type=int, default=table.VALIDATION_SEED)
    v.add_argument("--out", required=True)
    v.add_argument("--layout", choices=list(LAYOUTS), default=TRAINED_ON, help="whose validation episodes")
    v.add_argument("--every", type=int, default=1, help="only the checkpoints of iterations divisible by this")
    b = sub.add_parser("baselines")
    b.add_argument("--episodes", type=int, default=50)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--out", required=True)
    c = sub.add_parser("collect")
    c.add_argument("runs", nargs="+")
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
    {"validate": cmd_validate, "baselines": cmd_baselines, "collect": cmd_collect}[args.cmd](args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
