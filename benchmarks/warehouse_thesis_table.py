"""Thesis Table 4.1 for the learned warehouse policies: per seed, per episode, raw data committed (issue 20).

Three steps, each one command::

    # 1. every run (one training seed each) evaluated on the same episodes, sampled and greedy;
    #    one JSON per run: its training curve per iteration and its metrics per evaluation episode
    .venv/bin/python benchmarks/warehouse_thesis_table.py collect RUN_DIR [RUN_DIR ...] \\
        --episodes 50 --out docs/results/warehouse/thesis_fast
    # 2. FM and PDM on the same episodes (per episode)
    .venv/bin/python benchmarks/warehouse_thesis_table.py baselines tune_configs/warehouse/thesis.yaml \\
        --episodes 50 --out docs/results/warehouse/thesis_fast
    # 3. the tables of docs/results/warehouse.md (between its thesis-fast markers) from those files, and
    #    the picker-similarity heatmaps (thesis Fig. 4.7-4.8) as OUT/similarity.png and the training
    #    curves (thesis Fig. 4.6) as OUT/curves.png
    .venv/bin/python benchmarks/warehouse_thesis_table.py report docs/results/warehouse/thesis_fast [--check]

``RUN_DIR`` is a ``coopmarl train`` experiment directory (its latest checkpoint is evaluated and exported,
actor-only, to ``OUT/artefacts/<run>/``). Evaluation
episodes are ``episode_seeds(--seed, --episodes)``, the seeds of ``coopmarl evaluate`` and ``coopmarl
baseline``. ``sampled`` draws each action from the policy (one torch generator seeded by ``--seed``),
``greedy`` takes the argmax. A run's file is written when its evaluation ends, so an interrupted collect
keeps the runs already done. Each evaluation episode also records each picker's order lines per sector
(``<mode>_picker_sector_counts``, ``[pickers][sectors]`` per episode), which the similarity heatmaps sum.
``report --check`` exits 1 when the page disagrees with the files (the PNG is not compared).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from warehouse_table import ci95  # benchmarks/ is on sys.path when run as a script

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "results" / "warehouse.md"
BEGIN, END = "<!-- thesis-fast:begin -->", "<!-- thesis-fast:end -->"
COLUMNS = ("agv_distance_m", "agv_idle_s", "agv_pick_rate", "picker_distance_m", "picker_idle_s", "picker_pick_rate")
HEADER = ("AGV dist (m)", "AGV idle (s)", "AGV pick rate", "picker dist (m)", "picker idle (s)", "picker pick rate")
#: Thesis Table 4.1 (means; the thesis gives 8 seeds x 8,000 episodes for the learned rows).
THESIS = {
    "HSNAC": (1887, 779.5, 69.99, 2299, 688.4, 139.98),
    "SNAC": (1975, 952.6, 63.80, 3678, 586.0, 127.59),
    "PDM": (1529, 1028.6, 56.80, 1104, 1084.5, 113.61),
    "FM": (1970, 514.1, 78.78, 1620, 582.5, 157.57),
}


def _curve(trial: Path) -> dict[str, list]:
    """The training curve, one entry per iteration. A resumed run (``tune --resume``) continues from its
    latest checkpoint and logs again the iterations after it: the last row of each iteration is kept (the
    one its later checkpoints descend from)."""
    from rllib_ext.guards import iteration_rows

    by_iteration = iteration_rows(trial)
    rows = [by_iteration[i] for i in sorted(by_iteration)]
    runners = [r.get("env_runners", {}) for r in rows]
    learners = [r.get("learners", {}) for r in rows]
    modules = sorted({m for row in learners for m in row if m != "__all_modules__"})
    # each module's mean policy entropy per decision (nats) and, with algorithm.entropy_floor, its penalty
    per_module = {
        f"{key}/{m}": [row.get(m, {}).get(key) for row in learners]
        for key in ("entropy", "entropy_floor_penalty")
        for m in modules
        if any(key in row.get(m, {}) for row in learners)
    }
    return per_module | {
        "iteration": [r["training_iteration"] for r in rows],
        "time_s": [r["time_total_s"] for r in rows],
        # the metric is a sum over the episodes that ended in the iteration (missing or nan where none did)
        "warehouse_steps_of_finished_episodes": np.nancumsum(
            [np.nan if e.get("warehouse_steps_sampled") is None else e["warehouse_steps_sampled"] for e in runners]
        ).tolist(),
        "env_steps": [e.get("num_env_steps_sampled_lifetime", 0.0) for e in runners],
        "episodes": [e.get("num_episodes_lifetime", 0.0) for e in runners],
        "picker_pick_rate": [e.get("picker_pick_rate") for e in runners],  # None where no episode ended
    }


def _first_stage(experiment) -> tuple[Path, int] | None:
    """(the trial, the iteration) of the checkpoint a run started from (``training.init_from``), or None.

    A run continued that way (say, with a setting switched on late) is the second stage of one training:
    its curve and iterations count on from that checkpoint's (:func:`_stitched_curve`)."""
    from rllib_ext.checkpoints import saved_iteration

    init = experiment.sections["training"].init_from
    if init is None:
        return None
    checkpoint = Path(init)
    if not (checkpoint.parent / "result.json").is_file():
        raise SystemExit(f"{checkpoint}: this run's training.init_from, not in a trial directory with result.json")
    return checkpoint.parent, saved_iteration(checkpoint)


#: Curve entries that count from a run's start: a second stage adds the first stage's last value.
_CUMULATIVE = ("time_s", "warehouse_steps_of_finished_episodes", "env_steps", "episodes")


def _first_stage_of(trial: Path) -> tuple[Path, int] | None:
    """:func:`_first_stage` of the experiment of the trial's latest checkpoint."""
    from rllib_ext.checkpoints import load_experiment

    return _first_stage(load_experiment(_checkpoint(trial, None)[0]))


def _stitched_curve(trial: Path, stage: tuple[Path, int] | None) -> dict[str, list]:
    """The run's curve with its first stage's (``stage``: :func:`_first_stage_of`; up to the checkpoint it
    started from) in front."""
    curve = _curve(trial)
    if stage is None:
        return curve
    parent, start = stage
    first = _curve(parent)
    keep = sum(i <= start for i in first["iteration"])
    if not keep or first["iteration"][keep - 1] != start:
        raise SystemExit(f"{parent}: result.json has no row of iteration {start}, the checkpoint this run started from")
    first = {k: v[:keep] for k, v in first.items()}
    shift = {k: first[k][-1] for k in _CUMULATIVE} | {"iteration": start}
    stitched = {}
    for key in dict.fromkeys([*first, *curve]):
        own = curve.get(key, [None] * len(curve["iteration"]))
        if key in shift:
            own = [v + shift[key] for v in own]
        stitched[key] = first.get(key, [None] * keep) + own
    return stitched


def _run_spec(run: str) -> tuple[Path, int | None]:
    """``RUN_DIR`` or ``RUN_DIR@ITERATION`` -> (the run directory, the checkpoint's iteration or None: the latest).

    The iteration of a second stage (a run started with ``training.init_from``) counts from the first stage's start."""
    head, at, iteration = run.rpartition("@")
    if not at:
        return Path(run), None
    if not iteration.isdigit():
        raise SystemExit(f"{run!r}: @{iteration} is not an iteration (RUN_DIR@ITERATION)")
    return Path(head), int(iteration)


def _checkpoint(trial: Path, iteration: int | None) -> tuple[Path, int]:
    """:func:`rllib_ext.checkpoints.checkpoint_of_iteration`, its error as the exit message."""
    from envs.common.config import ConfigError
    from rllib_ext.checkpoints import checkpoint_of_iteration

    try:
        return checkpoint_of_iteration(trial, iteration)
    except ConfigError as err:
        raise SystemExit(str(err)) from None


def _policy_of(checkpoint: Path):
    """(experiment, model section, the hierarchy env, the modules) of a warehouse checkpoint."""
    import rllib_ext.training  # noqa: F401  (registers the domains)
    from envs.warehouse.hierarchy import WarehouseHierarchy
    from rllib_ext.checkpoints import load_experiment, load_module
    from rllib_ext.warehouse.config import hierarchy_config, model_section

    experiment = load_experiment(checkpoint)
    model = model_section(experiment)
    env = WarehouseHierarchy(experiment.env.config, hierarchy_config(model))
    needed = ("manager", "agv", "picker") if env.hierarchical else ("agv", "picker")
    return experiment, model, env, {mid: load_module(checkpoint, mid) for mid in needed}


def _play(env, modules, seeds: list[int], mode: str, seed: int, label: str) -> tuple[list[dict], list, float]:
    """Per-episode metrics, per-episode picker sector counts and the wall-clock of ``modules`` on ``seeds``."""
    from envs.warehouse import sector_vectors
    from rllib_ext.warehouse.deploy import run_episode
    from rllib_ext.warehouse.evaluation import ModulesPolicy

    policy = ModulesPolicy(modules, explore=mode == "sampled", seed=seed)
    t0, per_episode, counts = time.perf_counter(), [], []
    for k, s in enumerate(seeds):
        run_episode(env, policy, s)
        per_episode.append(env.core.metrics())
        counts.append(sector_vectors(env.core, env.core.completion_counts()).astype(int).tolist())
        print(f"{label} {mode}: episode {k + 1}/{len(seeds)}", file=sys.stderr, flush=True)
    return per_episode, counts, time.perf_counter() - t0


def cmd_collect(args) -> None:
    import torch
    from warehouse_hsnac import trial_dir  # benchmarks/ is on sys.path when run as a script

    from envs.common.stats import episode_seeds
    from rllib_ext.export import export

    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = episode_seeds(args.seed, args.episodes)
    for spec in args.runs:
        run, at = _run_spec(spec)
        trial = trial_dir(run)
        stage = _first_stage_of(trial)
        offset = 0 if stage is None else stage[1]  # iterations count from the first stage's start
        full = _stitched_curve(trial, stage)
        if at is not None and at <= offset:
            raise SystemExit(
                f"{spec}: iteration {at} is in this run's first stage (its checkpoints start after {offset})"
            )
        checkpoint, saved_at = _checkpoint(trial, None if at is None else at - offset)
        saved_at += offset
        experiment, model, env, modules = _policy_of(checkpoint)
        # the training curve up to the evaluated checkpoint (a run trained on past it keeps its later rows)
        keep = sum(i <= saved_at for i in full["iteration"])
        curve = {k: v[:keep] for k, v in full.items()}
        algorithm = experiment.sections["algorithm"]
        floor, weight = algorithm.entropy_floor, algorithm.entropy_floor_coeff
        method = model.hierarchy.upper()
        if floor is not None:
            method += f" + entropy floor {floor:g}" + ("" if weight in (None, 1.0) else f" x {weight:g}")
        record = {
            # one file per run and evaluated iteration: a run trained on in parts is evaluated at each
            "run": f"{run.name}_it{saved_at}",
            "method": method + (f" from it. {offset}" if offset else ""),
            "training_seed": experiment.sections["training"].seed,
            "target_layout": model.target_layout,
            "checkpoint": checkpoint.name,
            "iterations": curve["iteration"][-1],
            "checkpoint_iteration": saved_at,
            "training_wall_s": curve["time_s"][-1],
            "env_steps": curve["env_steps"][-1],
            "warehouse_steps_of_finished_episodes": curve["warehouse_steps_of_finished_episodes"][-1],
            "episodes_trained": curve["episodes"][-1],
            "evaluation_seed": args.seed,
            "curve": curve,
        }
        if stage is not None:
            record["first_stage"] = {"run": stage[0].parent.name, "until_iteration": offset}  # the experiment dir
        for mode in args.modes:
            per_episode, counts, wall = _play(env, modules, seeds, mode, args.seed, record["run"])
            record[mode] = per_episode
            record[f"{mode}_picker_sector_counts"] = counts
            record[f"{mode}_wall_s"] = wall
        # the evaluated actors, actor-only (a test replays greedy episodes from them without Ray)
        art = out / "artefacts" / record["run"]
        if art.exists():
            shutil.rmtree(art)
        export(checkpoint, art)
        record["artefact"] = str(art.relative_to(out))
        path = out / f"{record['run']}.json"
        path.write_text(json.dumps(record, indent=1) + "\n")
        print(f"wrote {path}", flush=True)


#: Validation episodes (choosing a run's checkpoint): ``episode_seeds(VALIDATION_SEED, n)``, not the test seeds.
VALIDATION_SEED = 20_000
VALIDATION_FILE = "validation.json"


def cmd_validate(args) -> None:
    """Every kept checkpoint of each run, sampled, on the validation episodes; ``OUT/validation.json``.

    Written after each checkpoint, so an interrupted run keeps what is done; checkpoints already in
    the file are skipped. The report chooses each run's checkpoint by its validation picker pick rate.
    """
    validate_checkpoints(args.runs, Path(args.out) / VALIDATION_FILE, args.seed, args.episodes, every=args.every)


def validate_checkpoints(runs, path: Path, seed: int, episodes: int, env_config=None, every: int = 1, tag=None):
    """:func:`cmd_validate` into ``path``: each run's kept checkpoints of iterations divisible by ``every``,
    sampled, on ``episode_seeds(seed, episodes)``, in the env of its own experiment or, with ``env_config``,
    on that layout (one view per hierarchy config, built once). ``tag`` (a dict) is stored with the record."""
    import torch
    from warehouse_hsnac import trial_dir  # benchmarks/ is on sys.path when run as a script

    from envs.common.stats import episode_seeds
    from envs.warehouse.hierarchy import WarehouseHierarchy
    from rllib_ext.checkpoints import checkpoints_by_iteration
    from rllib_ext.warehouse.config import hierarchy_config

    torch.set_num_threads(1)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = json.loads(path.read_text()) if path.exists() else {}
    if data and (data["seed"], data["episodes"]) != (seed, episodes):
        raise SystemExit(f"{path}: made with --seed {data['seed']} --episodes {data['episodes']}; use those")
    data |= {"seed": seed, "episodes": episodes, "mode": "sampled", **(tag or {})}
    records = data.setdefault("runs", {})
    seeds = episode_seeds(seed, episodes)
    views: dict = {}
    for run in map(Path, runs):
        trial = trial_dir(run)
        entry = records.setdefault(run.name, {"checkpoints": {}})
        stage = _first_stage_of(trial)  # a second stage counts its iterations on from the first stage's
        offset = 0 if stage is None else stage[1]
        for own, checkpoint in checkpoints_by_iteration(trial).items():
            iteration = own + offset
            if str(iteration) in entry["checkpoints"] or iteration % every:
                continue
            _, model, env, modules = _policy_of(checkpoint)
            if env_config is not None:
                hierarchy = hierarchy_config(model)
                if hierarchy not in views:
                    views[hierarchy] = WarehouseHierarchy(env_config, hierarchy)
                env = views[hierarchy]
            per_episode, _, wall = _play(env, modules, seeds, "sampled", seed, f"{run.name}@{iteration}")
            entry["checkpoints"][str(iteration)] = {
                "checkpoint": checkpoint.name,
                "sampled": per_episode,
                "wall_s": wall,
            }
            path.write_text(json.dumps(data, indent=1) + "\n")
            print(f"{run.name}@{iteration}: {np.mean([m['picker_pick_rate'] for m in per_episode]):.2f}", flush=True)
    print(f"wrote {path}", flush=True)


def chosen_on_validation(validation: dict) -> dict[str, int]:
    """Run name -> the iteration of its kept checkpoint with the highest mean validation picker pick rate."""
    return {
        run: max(
            entry["checkpoints"],
            key=lambda it: np.mean([m["picker_pick_rate"] for m in entry["checkpoints"][it]["sampled"]]),
        )
        for run, entry in validation.get("runs", {}).items()
    }


def cmd_baselines(args) -> None:
    import yaml

    from envs.common.config import from_mapping
    from envs.common.stats import episode_seeds
    from envs.warehouse import WarehouseConfig, completion_vectors, run_baseline

    data = yaml.safe_load(Path(args.config).read_text())
    config = from_mapping(WarehouseConfig, data["env"]["config"], prefix="env.config")
    seeds = episode_seeds(args.seed, args.episodes)
    record = {"config": args.config, "evaluation_seed": args.seed}
    for h in ("pdm", "fm"):
        record[h] = run_baseline(config, h, seeds)
        record[f"{h}_picker_sector_counts"] = [completion_vectors(config, h, [s]).tolist() for s in seeds]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "baselines.json").write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {out / 'baselines.json'}")


def _cells(per_episode: list[dict]) -> list[str]:
    return [f"{np.mean([m[c] for m in per_episode]):.2f} ± {ci95([m[c] for m in per_episode]):.2f}" for c in COLUMNS]


def _load(raw: Path) -> tuple[dict, list[dict]]:
    base = json.loads((raw / "baselines.json").read_text())
    runs = [
        json.loads(p.read_text())
        for p in sorted(raw.glob("*.json"))
        if p.name not in ("baselines.json", VALIDATION_FILE)
    ]
    runs.sort(key=lambda r: (r["method"], _iteration(r), r["training_seed"]))
    return base, runs


def _iteration(r: dict) -> int:
    """The iteration of the run's evaluated checkpoint."""
    return int(r.get("checkpoint_iteration", r["iterations"]))


def _name(r: dict) -> str:
    return f"{r['method']} seed {r['training_seed']} ({_iteration(r)} it.)"


def similarities(base: dict, runs: list[dict], mode: str = "sampled") -> dict[str, np.ndarray]:
    """Name -> the pickers' pairwise cosine similarity of their order lines per sector, summed over the
    evaluation episodes (thesis Fig. 4.7-4.8), for every run in ``mode`` that recorded them, then PDM and FM."""
    from envs.warehouse import cosine_similarity

    key = f"{mode}_picker_sector_counts"
    sims = {f"{_name(r)} ({mode})": cosine_similarity(np.sum(r[key], axis=0)) for r in runs if key in r}
    for h in ("pdm", "fm"):
        if f"{h}_picker_sector_counts" in base:
            sims[h.upper()] = cosine_similarity(np.sum(base[f"{h}_picker_sector_counts"], axis=0))
    return sims


def _similarity_table(base: dict, runs: list[dict]) -> list[str]:
    from rllib_ext.warehouse.evaluation import mean_off_diagonal

    rows = {}
    for mode in ("sampled", "greedy"):
        for name, sim in similarities(base, runs, mode).items():
            rows.setdefault(name.replace(f" ({mode})", ""), {})[mode] = mean_off_diagonal(sim)
    if not rows:
        return []
    lines = [
        "",
        "Picker similarity (thesis Fig. 4.7-4.8): the mean off-diagonal cosine similarity of the pickers' order "
        "lines per sector over the evaluation episodes; 0 is disjoint zones, 1 is every picker everywhere alike. "
        "Heatmaps: `warehouse/thesis_fast/similarity.png`.",
        "",
        "| policy | sampled | greedy |",
        "|---|---|---|",
    ]
    for name, by_mode in rows.items():
        cells = [f"{by_mode[m]:.3f}" if m in by_mode else "" for m in ("sampled", "greedy")]
        if name in ("PDM", "FM"):
            cells = [cells[0], "(same)"]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def save_figure(raw: Path, base: dict, runs: list[dict]) -> Path | None:
    """``raw/similarity.png``: the sampled runs' heatmaps beside PDM's and FM's (None: nothing recorded)."""
    from envs.warehouse.render import save_similarity_figure

    sims = similarities(base, runs)
    if len(sims) <= 2:
        return None
    path = raw / "similarity.png"
    save_similarity_figure(sims, str(path), columns=4)
    return path


def save_curves(raw: Path, base: dict, runs: list[dict], window: int = 5) -> Path | None:
    """``raw/curves.png`` (thesis Fig. 4.6): each run's training picker pick rate (sampled episodes, the
    mean of the last ``window`` iterations that finished one) against warehouse steps and against wall-clock,
    with PDM's and FM's evaluation means as lines."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    longest = {(r["method"], r["training_seed"]): r for r in runs}  # sorted by iteration: the last is the longest
    runs = list(longest.values())
    if not runs:
        return None
    fig = Figure(figsize=(12, 4.5), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2, sharey=True)
    palette = iter(("tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan"))
    colours = {m: next(palette, "tab:gray") for m in dict.fromkeys(r["method"] for r in runs)}
    for r in runs:
        c = r["curve"]
        rate = np.array([np.nan if v is None else v for v in c["picker_pick_rate"]], dtype=float)
        with warnings.catch_warnings():  # a window where no episode finished stays nan
            warnings.simplefilter("ignore", RuntimeWarning)
            smooth = np.array([np.nanmean(rate[max(0, i - window + 1) : i + 1]) for i in range(len(rate))])
        x_steps = np.asarray(c["warehouse_steps_of_finished_episodes"]) / 1e3
        x_time = np.asarray(c["time_s"]) / 3600
        label = f"{r['method']} seed {r['training_seed']}"
        for ax, x in zip(axes, (x_steps, x_time)):
            ax.plot(
                x,
                smooth,
                color=colours[r["method"]],
                alpha=0.55 + 0.15 * r["training_seed"],
                label=label,
            )
    for name, colour in (("pdm", "tab:green"), ("fm", "tab:red")):
        level = float(np.mean([m["picker_pick_rate"] for m in base[name]]))
        for ax in axes:
            ax.axhline(level, color=colour, linestyle="--", linewidth=1, label=f"{name.upper()} ({level:.1f})")
    axes[0].set_xlabel("warehouse steps of finished training episodes (thousands)")
    axes[1].set_xlabel("training wall-clock (hours, 3 runs sharing 2 cores)")
    axes[0].set_ylabel(f"picker pick rate (lines/h), sampled, {window}-iteration mean")
    axes[1].legend(fontsize=7, loc="lower right")
    fig.suptitle("Thesis preset: training curves of the fast-path runs (thesis Fig. 4.6)")
    fig.tight_layout()
    path = raw / "curves.png"
    fig.savefig(path)
    return path


def save_entropy(raw: Path, runs: list[dict]) -> Path | None:
    """``raw/entropy.png``: each module's mean policy entropy per decision over training, for every run whose
    curve recorded it (the runs collected before the curves kept it did not); None when none did."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    longest = {(r["method"], r["training_seed"]): r for r in runs if any(k.startswith("entropy/") for k in r["curve"])}
    if not longest:
        return None
    modules = sorted({k.split("/", 1)[1] for r in longest.values() for k in r["curve"] if k.startswith("entropy/")})
    fig = Figure(figsize=(4.2 * len(modules), 4), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(modules), squeeze=False)[0]
    for ax, m in zip(axes, modules):
        for r in longest.values():
            values = r["curve"].get(f"entropy/{m}")
            if values is None:
                continue
            y = np.array([np.nan if v is None else v for v in values], dtype=float)
            ax.plot(r["curve"]["iteration"], y, label=f"{r['method']} seed {r['training_seed']}", linewidth=1)
        ax.set_yscale("log")
        ax.set_title(m)
        ax.set_xlabel("training iteration")
    axes[0].set_ylabel("mean policy entropy per decision (nats, last minibatch)")
    axes[-1].legend(fontsize=7)
    fig.suptitle("Thesis preset: the learners' policy entropy over training")
    fig.tight_layout()
    path = raw / "entropy.png"
    fig.savefig(path)
    return path


def _group_row(label: str, group: list[dict], mode: str, pdm: float, fm: float) -> str | None:
    """One row of the seed-mean table: ``group``'s runs (one per seed) in ``mode``."""
    means = [float(np.mean([m["picker_pick_rate"] for m in r[mode]])) for r in group if mode in r]
    if not means:
        return None
    mean, std = float(np.mean(means)), float(np.std(means, ddof=1)) if len(means) > 1 else float("nan")
    return (
        f"| {label}, {mode} | {', '.join(str(r['training_seed']) for r in group)} | "
        f"{mean:.2f} ± {std:.2f} | "
        f"{mean / pdm - 1:+.1%} | {mean / fm - 1:+.1%} | "
        f"{', '.join(str(r.get('checkpoint_iteration', r['iterations'])) for r in group)} | "
        f"{', '.join(format(r['episodes_trained'], '.0f') for r in group)} | "
        f"{', '.join(format(r['training_wall_s'], '.0f') for r in group)} |"
    )


def _chosen_runs(validation: dict, runs: list[dict]) -> dict[str, list[dict]]:
    """Method -> the test records of each run's checkpoint chosen on validation (SystemExit: one is missing)."""
    by_name = {r["run"]: r for r in runs}
    out: dict[str, list[dict]] = {}
    for run, iteration in chosen_on_validation(validation).items():
        record = by_name.get(f"{run}_it{iteration}")
        if record is None:
            raise SystemExit(
                f"{run}: its checkpoint chosen on validation (iteration {iteration}) has no test record; "
                f"run `collect RUN_DIR@{iteration}`"
            )
        out.setdefault(record["method"], []).append(record)
    return {m: sorted(g, key=lambda r: r["training_seed"]) for m, g in out.items()}


def _validation_table(validation: dict) -> list[str]:
    if not validation:
        return []
    chosen = chosen_on_validation(validation)
    lines = [
        "",
        f"Checkpoint choice on validation episodes (`episode_seeds({validation['seed']}, {validation['episodes']})`, "
        "not the test episodes), sampled: each checkpoint of each run that was validated (Part 3: every one Tune "
        "kept, the best few by the training metric and the latest; Parts 4-5: every 100th iteration, and for "
        "Part 4's seed 0 every 50th up to 350). The chosen one has the highest mean picker pick rate; mean ± "
        "95 % CI over the episodes.",
        "",
        "| run | iteration | validation picker pick rate | completed | chosen |",
        "|---|---|---|---|---|",
    ]
    for run, entry in validation["runs"].items():
        for it in sorted(entry["checkpoints"], key=int):
            eps = entry["checkpoints"][it]["sampled"]
            rates = [m["picker_pick_rate"] for m in eps]
            done = float(np.mean([m["completed"] for m in eps]))
            mark = "**chosen**" if chosen[run] == it else ""
            lines.append(f"| {run} | {it} | {np.mean(rates):.2f} ± {ci95(rates):.2f} | {done:.2f} | {mark} |")
    return lines


def tables(base: dict, runs: list[dict], validation: dict | None = None) -> str:
    pdm = float(np.mean([m["picker_pick_rate"] for m in base["pdm"]]))
    fm = float(np.mean([m["picker_pick_rate"] for m in base["fm"]]))
    n_eval = len(base["pdm"])
    lines = [
        f"Evaluation: {n_eval} episodes per run, `episode_seeds({base['evaluation_seed']}, {n_eval})`, the "
        "same for every row; mean ± 95 % CI over the episodes (raw data: `warehouse/thesis_fast/`).",
        "",
        "| policy | " + " | ".join(HEADER) + " | completed | vs PDM | vs FM |",
        "|---" * (len(HEADER) + 4) + "|",
    ]
    for r in runs:
        for mode in ("sampled", "greedy"):
            if mode not in r:
                continue
            eps = r[mode]
            rate = float(np.mean([m["picker_pick_rate"] for m in eps]))
            done = float(np.mean([m["completed"] for m in eps]))
            lines.append(
                f"| {_name(r)}, {mode} | "
                + " | ".join(_cells(eps))
                + f" | {done:.2f} | {rate / pdm - 1:+.1%} | {rate / fm - 1:+.1%} |"
            )
    for h in ("pdm", "fm"):
        eps = base[h]
        lines.append(
            f"| {h.upper()} | " + " | ".join(_cells(eps)) + f" | {np.mean([m['completed'] for m in eps]):.2f} | | |"
        )
    for name, row in THESIS.items():
        lines.append(
            f"| {name} (thesis) | "
            + " | ".join(f"{v:g}" for v in row)
            + " | | "
            + (
                f"{row[5] / THESIS['PDM'][5] - 1:+.1%} | {row[5] / THESIS['FM'][5] - 1:+.1%} |"
                if name in ("HSNAC", "SNAC")
                else " | |"
            )
        )
    lines += [
        "",
        "| method, mode | seeds | picker pick rate: mean of the seeds' means ± std over seeds | vs PDM | vs FM | "
        "iterations (of the evaluated checkpoint) | episodes trained per seed | training wall-clock per seed (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    groups = [
        (f"{method} ({iteration} it.)", [r for r in runs if (r["method"], _iteration(r)) == (method, iteration)])
        for method, iteration in dict.fromkeys((r["method"], _iteration(r)) for r in runs)
    ]
    groups += [(f"{m} (checkpoint chosen on validation)", g) for m, g in _chosen_runs(validation or {}, runs).items()]
    for label, group in groups:
        for mode in ("sampled", "greedy"):
            row = _group_row(label, group, mode, pdm, fm)
            if row is not None:
                lines.append(row)
    lines += _validation_table(validation or {})
    lines += _similarity_table(base, runs)
    return "\n".join(lines) + "\n"


def cmd_report(args) -> int:
    page = PAGE.read_text()
    if BEGIN not in page or END not in page:
        raise SystemExit(f"{PAGE}: no {BEGIN} ... {END} block")
    head, rest = page.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    raw = Path(args.raw)
    base, runs = _load(raw)  # once: the tables and both figures read the same files
    validation = json.loads((raw / VALIDATION_FILE).read_text()) if (raw / VALIDATION_FILE).exists() else None
    new = head + BEGIN + "\n" + tables(base, runs, validation) + END + tail
    if args.check:
        if new != page:
            print(f"{PAGE} disagrees with {args.raw}: rerun without --check", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(new)
    print(f"wrote {PAGE}")
    for figure in (save_figure(raw, base, runs), save_curves(raw, base, runs), save_entropy(raw, runs)):
        if figure is not None:
            print(f"wrote {figure}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect")
    c.add_argument("runs", nargs="+")
    c.add_argument("--episodes", type=int, default=50)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--modes", nargs="+", default=["sampled", "greedy"], choices=["sampled", "greedy"])
    c.add_argument("--out", required=True)
    v = sub.add_parser("validate")
    v.add_argument("runs", nargs="+")
    v.add_argument("--episodes", type=int, default=20)
    v.add_argument("--seed", type=int, default=VALIDATION_SEED)
    v.add_argument("--every", type=int, default=1, help="only the kept checkpoints of iterations divisible by this")
    v.add_argument("--out", required=True)
    b = sub.add_parser("baselines")
    b.add_argument("config")
    b.add_argument("--episodes", type=int, default=50)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--out", required=True)
    r = sub.add_parser("report")
    r.add_argument("raw")
    r.add_argument("--check", action="store_true")
    args = parser.parse_args()
    os.chdir(REPO)
    if args.cmd == "collect":
        cmd_collect(args)
    elif args.cmd == "validate":
        cmd_validate(args)
    elif args.cmd == "baselines":
        cmd_baselines(args)
    else:
        return cmd_report(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
