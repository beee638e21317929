"""Issue 19: one trained maintenance actor on networks it never saw (the transfer table).

Takes finished sweeps of an id-free, parameter-shared actor, each labelled with
the network it was trained on and, optionally, a row tag (``star-9=`` for
``coopmarl tune tune_configs/maintenance/transfer_star.yaml``, ``tree-100=`` for
``transfer_tree100_whole.yaml``, ``star-9+graph=`` for the graph-aware actor of
``transfer_star_graph.yaml``). Sweeps with one label form one table row; when a label has
several training runs, one is chosen on validation episodes. Each trial's last checkpoint
is exported and the exported actor runs without Ray on every target network, beside the
preventive and corrective heuristics on the same episode seeds. Crews scale with the
network at the thesis's ratio (2 crews per 9 assets).

    .venv/bin/python benchmarks/maintenance_transfer.py run star-9=EXPERIMENT_DIR [tree-100=DIR star-9+graph=DIR ...] [--episodes 50]
    .venv/bin/python benchmarks/maintenance_transfer.py run --add family=EXPERIMENT_DIR star-9+iac=DIR --episodes 50
    .venv/bin/python benchmarks/maintenance_transfer.py run --add family+convmaac-800ep=EXPERIMENT_DIR@200 --episodes 50
    .venv/bin/python benchmarks/maintenance_transfer.py progress tree-1000=EXPERIMENT_DIR [--episodes 10]
    .venv/bin/python benchmarks/maintenance_transfer.py report [--check]

``run`` writes ``docs/results/maintenance_transfer/raw.json`` (every episode of
every policy on every target, per training network and seed) and the exported
actors under ``artefacts/<label>/seed<N>/``; ``run --add`` adds rows to it (new labels only, the same
test episodes; the rows and heuristics already there are kept as they are). ``family`` labels a sweep
trained on a family of networks (``env.config.family``, ``transfer_family.yaml``); ``DIR@ITERATION`` evaluates each
trial's checkpoint of that iteration rather than its latest (a sweep trained on in parts), ``DIR@val`` each trial's kept
checkpoint chosen on validation episodes of its training network or family
(:func:`checkpoint_on_validation`); ``progress`` runs every kept checkpoint of a
sweep greedily on its training network beside preventive (the training curve of the
policy that would be deployed; ``progress.json`` and ``progress.png``); ``report`` rewrites
the tables in ``docs/results/maintenance_transfer.md`` from them (``--check``: exit 1 when the
page disagrees with the raw data, used by tests/test_regenerate_results.py).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import shutil
import sys
import time
from pathlib import Path

from results_page import rewrite_between

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "results" / "maintenance_transfer"
RAW = DATA / "raw.json"
DOC = ROOT / "docs" / "results" / "maintenance_transfer.md"
BEGIN, END = "<!-- table:begin -->", "<!-- table:end -->"
PROGRESS = DATA / "progress.json"
PROGRESS_PNG = DATA / "progress.png"
PBEGIN, PEND = "<!-- progress:begin -->", "<!-- progress:end -->"
EVAL_SEED = 10_000  # test episodes (the table): seeds never used in training or validation
VAL_SEED = 20_000  # validation episodes: choosing between training runs of one network
VAL_EPISODES = 20
METRICS = ("availability", "maintenance_frequency")


def crews(num_assets: int) -> int:
    """The thesis's crew ratio, 2 crews per 9 assets, at least 1."""
    return max(1, round(2 * num_assets / 9))


def mesh50() -> dict:
    """A 50-asset access network of a shape no preset has: 2 cores, 8 aggregation routers (each behind
    one core, joined in a ring for message passing), 40 base stations (5 behind each router)."""
    deps = [(2 + r, r % 2) for r in range(8)] + [(10 + b, 2 + b // 5) for b in range(40)]
    ring = [(2 + r, 2 + (r + 1) % 8) for r in range(8)]
    edges = [(a, d) for a, d in deps] + ring + [(0, 1)]
    return {"topology": "custom", "num_assets": 50, "dependencies": deps, "network_edges": edges}


def targets() -> dict[str, dict]:
    out = {
        "star-9": {"topology": "star", "num_assets": 9},
        "complete-9": {"topology": "complete", "num_assets": 9},
        "tree-100": {"topology": "tree", "num_assets": 100},
        "tree-1000": {"topology": "tree", "num_assets": 1000},
        "mesh-50": mesh50(),
    }
    for spec in out.values():
        spec["crew_limit"] = crews(spec["num_assets"])
        spec["include_asset_id"] = False
    return out


#: The row label of a sweep trained on a family of networks (env.config.family), not on one target.
FAMILY = "family"


def run(sources: list[tuple[str, Path, int | str | None]], episodes: int, add: bool = False) -> None:
    import yaml

    from envs.common.config import ConfigError, from_mapping
    from envs.common.stats import episode_seeds
    from envs.maintenance import MaintenanceConfig, MaintenanceCore
    from envs.maintenance.evaluation import run_episode
    from envs.maintenance.heuristics import corrective, preventive
    from rllib_ext.checkpoints import checkpoint_of_iteration
    from rllib_ext.export import export
    from rllib_ext.guards import iteration_rows
    from rllib_ext.maintenance.deploy import ExportedPolicy

    old = json.loads(RAW.read_text()) if add else None
    if old is not None:
        if old["episodes_per_policy"] != episodes:
            raise SystemExit(f"--add: {RAW} has {old['episodes_per_policy']} episodes per policy, not {episodes}")
        present = sorted({t["row"] for t in old["trials"]} & {label for label, *_ in sources})
        if present:
            raise SystemExit(f"--add: {RAW} already has the rows {present}; rerun without --add to redo them")
    trials = []
    for label, exp_dir, at in sources:
        trained_on = network_of(label)
        found = sorted(exp_dir.glob("*/params.json"))
        if not found:
            raise SystemExit(f"{exp_dir}: no trials (params.json) found")
        setup = yaml.safe_load((exp_dir / "coopmarl_experiment.yaml").read_text())
        if at == "val":  # one set of validation episodes for every trial of the sweep
            val_episodes = validation_episodes(
                from_mapping(MaintenanceConfig, setup["env"]["config"], prefix="env.config")
            )
        for params in found:
            grid = json.loads(params.read_text())["grid"]
            seed = grid["training.seed"]
            knobs = {k: v for k, v in grid.items() if k != "training.seed"}
            # the checkpoint of iteration `at` (default: the latest) and the training rows up to it, one per
            # iteration (a resumed trial logs again the iterations after its checkpoint; the last row counts)
            chosen = None
            if at == "val":  # each trial's checkpoint chosen on validation episodes of its network or family
                checkpoint, iteration, chosen = checkpoint_on_validation(params.parent, val_episodes)
            else:
                try:
                    checkpoint, iteration = checkpoint_of_iteration(params.parent, at)
                except ConfigError as err:
                    raise SystemExit(str(err)) from None
            logged = iteration_rows(params.parent)
            rows = [logged[i] for i in sorted(logged) if i <= iteration]
            trials.append(
                {
                    "trained_on": trained_on,
                    "row": label,
                    "actor": (setup.get("model") or {}).get("actor", "local"),
                    "critic": (setup.get("model") or {}).get("critic", "convmaac"),
                    "sampler": (setup.get("training") or {}).get("sampler", "rllib"),
                    "experiment": exp_dir.name,
                    # one training run = an experiment and its grid point without the seed
                    "run": exp_dir.name + "".join(f" {k}={v}" for k, v in sorted(knobs.items())),
                    "seed": seed,
                    "checkpoint": checkpoint,
                    "iterations": iteration,
                    "train_time_s": rows[-1]["time_total_s"],
                    # the training curve (sampled, exploring episodes), one entry per iteration
                    "curve": [{k: r["env_runners"].get(k) for k in (*METRICS, "episode_return_mean")} for r in rows],
                    **({"checkpoint_validation": chosen} if chosen else {}),
                }
            )
    validation = choose_on_validation(trials)
    trials = [t for t in trials if t["chosen"]]
    seeds = episode_seeds(EVAL_SEED, episodes)
    records, timings = [], {}
    artefacts = {}
    if (DATA / "artefacts").exists() and old is None:
        shutil.rmtree(DATA / "artefacts")
    for trial in trials:  # committed beside the data: `coopmarl infer` runs them on any id-free network
        art = DATA / "artefacts" / trial["row"] / f"seed{trial['seed']}"
        export(trial["checkpoint"], art)
        artefacts[(trial["row"], trial["seed"])] = art
    for name, spec in targets().items():
        config = from_mapping(MaintenanceConfig, spec, prefix="env.config")
        core = MaintenanceCore(config)
        start = time.perf_counter()
        policies = (
            [] if old is not None else [("preventive", None, None, preventive), ("corrective", None, None, corrective)]
        )
        policies += [
            ("learned", row, s, ExportedPolicy(a, num_assets=config.num_assets)) for (row, s), a in artefacts.items()
        ]
        for label, row, train_seed, policy in policies:
            for episode_seed in seeds:
                m = run_episode(core, policy, episode_seed).metrics()
                records.append(
                    {
                        "target": name,
                        "policy": label,
                        "trained_on": network_of(row) if row else None,
                        "row": row,
                        "train_seed": train_seed,
                        "episode_seed": int(episode_seed),
                        **{k: float(m[k]) for k in METRICS},
                    }
                )
        timings[name] = time.perf_counter() - start
        print(f"{name}: {timings[name]:.1f} s", file=sys.stderr)
    DATA.mkdir(parents=True, exist_ok=True)
    new_trials = [{**t, "checkpoint": t["checkpoint"].name} for t in trials]
    if old is not None:  # the rows and heuristics already there, then the added rows
        if old["targets"] != json.loads(json.dumps(targets())) or old["eval_seed"] != EVAL_SEED:
            raise SystemExit(f"--add: {RAW} was made on other targets or test episodes; rerun without --add")
        old["validation"]["networks"].update(validation["networks"])
        validation = old["validation"]
        timings = {"first run": old["eval_seconds_per_target"], "added rows": timings}
        new_trials = old["trials"] + new_trials
        records = old["records"] + records
    RAW.write_text(
        json.dumps(
            {
                "episodes_per_policy": episodes,
                "eval_seed": EVAL_SEED,
                "targets": targets(),
                "trials": new_trials,
                "validation": validation,
                "eval_seconds_per_target": timings,
                "machine": f"{platform.machine()} {platform.node()}, 2 cores",
                "records": records,
            },
            indent=1,
        )
    )
    print(f"wrote {RAW} ({len(records)} episodes)", file=sys.stderr)


def network_of(label: str) -> str:
    """The network a row label names: ``star-9+graph`` -> ``star-9``."""
    return label.partition("+")[0]


def most_available_within(scores: dict, visits: str, bar: float) -> tuple:
    """The key of ``scores`` with the highest ``availability`` among those whose ``visits`` entry is at most
    ``bar`` (the validation rule: more availability at no more visits than preventive), else among all;
    and whether any was within the bar."""
    feasible = [k for k, v in scores.items() if v[visits] <= bar]
    return max(feasible or list(scores), key=lambda k: scores[k]["availability"]), bool(feasible)


def choose_on_validation(trials: list[dict]) -> dict:
    """Mark each trial ``chosen``: per row label, the run (all its seeds) with the best mean
    validation availability on its training network among runs at no more visits than preventive,
    else the best availability.

    A label with one run keeps it without validation. Validation episodes (``VAL_SEED``) are never
    used for the table.
    """
    import tempfile

    from envs.common.config import from_mapping
    from envs.common.stats import episode_seeds
    from envs.maintenance import MaintenanceConfig, MaintenanceCore
    from envs.maintenance.evaluation import run_episode
    from envs.maintenance.heuristics import preventive
    from rllib_ext.export import export
    from rllib_ext.maintenance.deploy import ExportedPolicy

    out: dict = {"episodes": VAL_EPISODES, "seed": VAL_SEED, "networks": {}}
    seeds = episode_seeds(VAL_SEED, VAL_EPISODES)
    for label in dict.fromkeys(t["row"] for t in trials):
        mine = [t for t in trials if t["row"] == label]
        runs = list(dict.fromkeys(t["run"] for t in mine))
        if len(runs) == 1:
            for t in mine:
                t["chosen"] = True
            continue
        if network_of(label) not in targets():
            raise SystemExit(f"{label}: several training runs, but no one network to choose between them on")
        config = from_mapping(MaintenanceConfig, targets()[network_of(label)], prefix="env.config")
        core = MaintenanceCore(config)
        prev = [run_episode(core, preventive, s).metrics() for s in seeds]
        result = {"preventive": {k: sum(m[k] for m in prev) / len(prev) for k in METRICS}, "runs": {}}
        with tempfile.TemporaryDirectory() as tmp:
            for i, t in enumerate(mine):
                art = Path(tmp) / str(i)
                export(t["checkpoint"], art)
                policy = ExportedPolicy(art, num_assets=config.num_assets)
                ms = [run_episode(core, policy, s).metrics() for s in seeds]
                per_seed = result["runs"].setdefault(t["run"], {"seeds": {}})["seeds"]
                per_seed[str(t["seed"])] = {k: sum(m[k] for m in ms) / len(ms) for k in METRICS}
        for run in result["runs"].values():
            for k in METRICS:
                run[k] = sum(v[k] for v in run["seeds"].values()) / len(run["seeds"])
        result["chosen"], feasible = most_available_within(
            result["runs"], "maintenance_frequency", result["preventive"]["maintenance_frequency"]
        )
        result["chosen_among"] = "runs at no more visits than preventive" if feasible else "all runs (none feasible)"
        for t in mine:
            t["chosen"] = t["run"] == result["chosen"]
        out["networks"][label] = result
        print(f"{label}: chose {result['chosen']!r} on validation", file=sys.stderr)
    return out


def validation_episodes(env_config) -> dict:
    """The validation episodes of a sweep (the same for every checkpoint of every trial) and preventive's
    score on them.

    Episode ``k`` of ``VAL_EPISODES`` runs with the episode seed ``episode_seeds(VAL_SEED, ...)[k]`` on a
    network drawn from ``env_config.family`` with ``numpy.random.default_rng(VAL_SEED + k)``, or, for a
    sweep trained on one network, on that network. The test episodes (``EVAL_SEED``) are never among them.
    """
    import numpy as np

    from envs.common.stats import episode_seeds
    from envs.maintenance import MaintenanceCore
    from envs.maintenance.heuristics import preventive

    family = env_config.family
    if family is None:
        networks = [env_config] * VAL_EPISODES
    else:
        networks = [family.draw(env_config, np.random.default_rng(VAL_SEED + k)) for k in range(VAL_EPISODES)]
    episodes = {
        "networks": networks,
        "seeds": episode_seeds(VAL_SEED, VAL_EPISODES),
        "cores": {net: MaintenanceCore(net) for net in networks},
    }
    episodes["preventive"] = _family_score(episodes, lambda net: preventive)
    return episodes


def _family_score(episodes: dict, policy_for) -> dict[str, float]:
    """Mean availability and visits per asset per step (the networks' sizes differ) of ``policy_for(network)``."""
    import numpy as np

    from envs.maintenance.evaluation import run_episode

    ms = [
        (net, run_episode(episodes["cores"][net], policy_for(net), s).metrics())
        for net, s in zip(episodes["networks"], episodes["seeds"])
    ]
    return {
        "availability": float(np.mean([m["availability"] for _, m in ms])),
        "visits_per_asset": float(np.mean([m["maintenance_frequency"] / net.num_assets for net, m in ms])),
    }


def checkpoint_on_validation(trial_dir: Path, episodes: dict) -> tuple[Path, int, dict]:
    """A trial's kept checkpoint chosen on its sweep's validation episodes
    (:func:`validation_episodes`): the highest mean availability among those at no more visits per
    asset than preventive, else the highest availability. Returns (checkpoint, iteration, the record)."""
    import tempfile

    from rllib_ext.checkpoints import checkpoints_by_iteration
    from rllib_ext.export import export
    from rllib_ext.maintenance.deploy import ExportedPolicy

    record: dict = {
        "episodes": VAL_EPISODES,
        "seed": VAL_SEED,
        "sizes": [net.num_assets for net in episodes["networks"]],
        "preventive": episodes["preventive"],
        "checkpoints": {},
    }
    kept = checkpoints_by_iteration(trial_dir)
    with tempfile.TemporaryDirectory() as tmp:
        for iteration, checkpoint in kept.items():
            art = Path(tmp) / str(iteration)
            export(checkpoint, art)
            policies: dict[int, ExportedPolicy] = {}

            def policy_for(net, art=art, policies=policies):
                if net.num_assets not in policies:
                    policies[net.num_assets] = ExportedPolicy(art, num_assets=net.num_assets)
                return policies[net.num_assets]

            record["checkpoints"][str(iteration)] = _family_score(episodes, policy_for)
    chosen, feasible = most_available_within(
        record["checkpoints"], "visits_per_asset", record["preventive"]["visits_per_asset"]
    )
    record["chosen"] = int(chosen)
    record["chosen_among"] = "checkpoints at no more visits than preventive" if feasible else "all (none feasible)"
    print(f"{trial_dir.name}: chose iteration {chosen} on validation episodes", file=sys.stderr)
    return kept[int(chosen)], int(chosen), record


def checkpoint_validation_table(raw: dict) -> str:
    """Per row chosen with ``@val``: each kept checkpoint's validation availability / visits per asset per seed."""
    lines: list[str] = []
    for label in dict.fromkeys(t["row"] for t in raw["trials"] if "checkpoint_validation" in t):
        mine = sorted((t for t in raw["trials"] if t["row"] == label), key=lambda t: t["seed"])
        first = mine[0]["checkpoint_validation"]
        its = sorted({int(i) for t in mine for i in t["checkpoint_validation"]["checkpoints"]})
        sizes = first["sizes"]
        if min(sizes) == max(sizes):  # a sweep trained on one network
            where = f"the training network (episode seeds from {first['seed']}, {sizes[0]} assets)"
        else:
            where = (
                f"the training family (networks drawn with seeds from {first['seed']}, sizes {min(sizes)}–{max(sizes)})"
            )
        lines += [
            "",
            f"Checkpoint chosen on validation for the row {row_title(raw, label)}: per seed, each kept checkpoint on "
            f"{first['episodes']} validation episodes of {where}, availability / visits per asset "
            "per step; chosen: the highest availability at no more visits than preventive (bold).",
            "",
            "| iteration | " + " | ".join(f"seed {t['seed']}" for t in mine) + " |",
            "|---|" + "---|" * len(mine),
            "| preventive | "
            + " | ".join(
                f"{t['checkpoint_validation']['preventive']['availability']:.4f} / "
                f"{t['checkpoint_validation']['preventive']['visits_per_asset']:.4f}"
                for t in mine
            )
            + " |",
        ]
        for it in its:
            cells = []
            for t in mine:
                v = t["checkpoint_validation"]["checkpoints"].get(str(it))
                cell = f"{v['availability']:.4f} / {v['visits_per_asset']:.4f}" if v else "–"
                cells.append(f"**{cell}**" if v and t["checkpoint_validation"]["chosen"] == it else cell)
            lines.append(f"| {it} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + ("\n" if lines else "")


def validation_table(raw: dict) -> str:
    lines = []
    for on, result in raw.get("validation", {}).get("networks", {}).items():
        v = raw["validation"]
        lines += [
            "",
            f"Validation on {network_of(on)} for the row trained on {on} ({v['episodes']} episodes, seeds from "
            f"{v['seed']}; chosen among "
            f"{result['chosen_among']}): mean of the seeds' availability / visits per step.",
            "",
            "| training run | availability | visits per step | per seed (availability) | chosen |",
            "|---|---|---|---|---|",
            f"| preventive | {result['preventive']['availability']:.4f} | "
            f"{result['preventive']['maintenance_frequency']:.2f} | | |",
        ]
        for run, r in result["runs"].items():
            per = ", ".join(f"{s}: {x['availability']:.4f}" for s, x in sorted(r["seeds"].items()))
            lines.append(
                f"| {run} | {r['availability']:.4f} | {r['maintenance_frequency']:.2f} | {per} | "
                f"{'yes' if run == result['chosen'] else ''} |"
            )
    return "\n".join(lines) + ("\n" if lines else "")


def _mean_ci(values: list[float]) -> tuple[float, float]:
    """Mean and the half-width of a normal 95 % interval of the mean (0 for one value)."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, 0.0
    var = sum((v - mean) ** 2 for v in values) / (n - 1)
    return mean, 1.96 * math.sqrt(var / n)


def row_title(raw: dict, label: str) -> str:
    """``trained on star-9`` / ``trained on star-9 (graph actor)`` for a row label."""
    actors = {t.get("actor", "local") for t in raw["trials"] if t["row"] == label}
    tag = label.partition("+")[2]
    if network_of(label) == FAMILY:
        return "trained on the family (trees and stars of 5-50 assets)" + (f" [{tag}]" if tag else "")
    if "graph" in actors:
        return f"trained on {network_of(label)} (graph actor)" + (f" [{tag}]" if tag != "graph" else "")
    return f"trained on {network_of(label)}" + (f" [{tag}]" if tag else "")


def pooled(raw: dict, label: str, target: str) -> tuple[list[float], list[float]]:
    """Per training seed of row ``label``: mean availability and visits per step on ``target``."""
    seeds = sorted({t["seed"] for t in raw["trials"] if t["row"] == label})
    avail, visits = [], []
    for seed in seeds:
        rows = [
            r
            for r in raw["records"]
            if r["target"] == target and r["policy"] == "learned" and r["row"] == label and r["train_seed"] == seed
        ]
        avail.append(_mean_ci([r["availability"] for r in rows])[0])
        visits.append(_mean_ci([r["maintenance_frequency"] for r in rows])[0])
    return avail, visits


def seed_mean(raw: dict, label: str, target: str) -> float:
    """Row ``label``'s mean over its training seeds of their mean availability on ``target``."""
    return _mean_ci(pooled(raw, label, target)[0])[0]


def table(raw: dict) -> str:
    records = raw["records"]
    names = list(raw["targets"])
    lines = [
        "| policy | " + " | ".join(f"{n} (crews {raw['targets'][n]['crew_limit']})" for n in names) + " |",
        "|---|" + "---|" * len(names),
    ]

    def cell(rows: list[dict]) -> str:
        a, a_ci = _mean_ci([r["availability"] for r in rows])
        f, _ = _mean_ci([r["maintenance_frequency"] for r in rows])
        return f"{a:.4f} ± {a_ci:.4f} / {f:.2f}"

    for label in ("preventive", "corrective"):
        cells = [cell([r for r in records if r["target"] == n and r["policy"] == label]) for n in names]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    labels = list(dict.fromkeys(t["row"] for t in raw["trials"]))
    for label in labels:
        title = row_title(raw, label)
        seeds = sorted({t["seed"] for t in raw["trials"] if t["row"] == label})
        chosen = raw.get("validation", {}).get("networks", {}).get(label, {}).get("chosen")
        run_note = f" [{chosen}, chosen on validation]" if chosen else ""

        def learned(n: str, seed: int, label: str = label) -> list[dict]:
            return [
                r
                for r in records
                if r["target"] == n and r["policy"] == "learned" and r["row"] == label and r["train_seed"] == seed
            ]

        for seed in seeds:
            lines.append(f"| {title}, seed {seed} | " + " | ".join(cell(learned(n, seed)) for n in names) + " |")
        cells, wins = [], []
        for n in names:
            per_seed, visits = pooled(raw, label, n)
            a, a_ci = _mean_ci(per_seed)
            prev = [r for r in records if r["target"] == n and r["policy"] == "preventive"]
            prev_a = _mean_ci([r["availability"] for r in prev])[0]
            prev_f = _mean_ci([r["maintenance_frequency"] for r in prev])[0]
            # the bar: more availability than preventive at no more maintenance than preventive's
            wins.append(sum(p > prev_a and f <= prev_f for p, f in zip(per_seed, visits)))
            cells.append(f"**{a:.4f} ± {a_ci:.4f}**" if n == label else f"{a:.4f} ± {a_ci:.4f}")
        lines.append(
            f"| {title}{run_note}: {len(seeds)} seeds (mean ± 95 % CI of seed means) | " + " | ".join(cells) + " |"
        )
        lines.append(
            f"| {title}: seeds beating preventive (availability, at no more visits) | "
            + " | ".join(f"{w}/{len(seeds)}" for w in wins)
            + " |"
        )
    lines += summary_rows(raw, labels, names)
    lines += family_rows(raw, labels, names)
    return "\n".join(lines) + "\n"


#: (family row, its control): the same actor, critic and budget, trained on the 9-asset star alone.
FAMILY_CONTROLS = (("family", "star-9+iac"), ("family+iac-3000ep", "star-9+iac-3000ep"))


def family_rows(raw: dict, labels: list[str], names: list[str]) -> list[str]:
    """For each family row and its control (:data:`FAMILY_CONTROLS`) present: the difference of their
    seed-mean availabilities per column, ``family - control``."""
    return [
        f"| {row_title(raw, family)} minus {row_title(raw, control)} (availability, seed means) | "
        + " | ".join(f"{seed_mean(raw, family, n) - seed_mean(raw, control, n):+.4f}" for n in names)
        + " |"
        for family, control in FAMILY_CONTROLS
        if family in labels and control in labels
    ]


def summary_rows(raw: dict, labels: list[str], names: list[str]) -> list[str]:
    """The target-trained reference per column (the row trained on that very network, when there is
    one), and for each graph-actor row the share of the gap between the local actor trained on the
    same network and that reference which the graph actor closes: ``(graph - local) / (target - local)``
    on seed-mean availability (- where there is no reference or no gap)."""
    # The references: the row trained on each network ("tree-100"), and where there is one its rerun
    # after the vector sampler stopped bootstrapping at the time limit ("tree-100+t", 2026-12-24).
    suffixes = [""] + (["+t"] if any(f"{n}+t" in labels for n in names) else [])
    lines = []
    for suffix in suffixes:
        what = "the target-trained reference" + (", rerun after the time-limit fix (+t)" if suffix else "")
        lines.append(
            f"| trained on the column's network ({what}) | "
            + " | ".join(f"{seed_mean(raw, n + suffix, n):.4f}" if n + suffix in labels else "–" for n in names)
            + " |"
        )
    for label in labels:
        if not any(t.get("actor") == "graph" for t in raw["trials"] if t["row"] == label):
            continue
        local = network_of(label)
        if local not in labels:
            continue
        for suffix in suffixes:
            cells = []
            for n in names:
                ref = n + suffix
                if ref not in labels or n == local:
                    cells.append("–")
                    continue
                gap = seed_mean(raw, ref, n) - seed_mean(raw, local, n)
                cells.append(
                    f"{(seed_mean(raw, label, n) - seed_mean(raw, local, n)) / gap:+.2f}" if gap > 0 else "– (no gap)"
                )
            what = "target-trained reference" + (" rerun after the time-limit fix" if suffix else "")
            lines.append(
                f"| {row_title(raw, label)}: share of the gap from the local actor trained on {local} to the "
                f"{what} that it closes | " + " | ".join(cells) + " |"
            )
    return lines


def progress(sources: list[tuple[str, Path]], episodes: int) -> None:
    """Every kept checkpoint of each trial, exported and run greedily on ``episodes`` test episodes of its
    training network, beside preventive on the same episodes; written to ``progress.json``."""
    import tempfile

    import yaml

    from envs.common.config import from_mapping
    from envs.common.stats import episode_seeds
    from envs.maintenance import MaintenanceConfig, MaintenanceCore
    from envs.maintenance.evaluation import run_episode
    from envs.maintenance.heuristics import preventive
    from rllib_ext.checkpoints import checkpoints_by_iteration
    from rllib_ext.export import export
    from rllib_ext.guards import iteration_rows
    from rllib_ext.maintenance.deploy import ExportedPolicy

    seeds = episode_seeds(EVAL_SEED, episodes)
    out: dict = {"episodes": episodes, "eval_seed": EVAL_SEED, "runs": {}}
    if PROGRESS.exists():
        out["runs"] = json.loads(PROGRESS.read_text())["runs"]
    for label, exp_dir in sources:
        setup = yaml.safe_load((exp_dir / "coopmarl_experiment.yaml").read_text())
        network = network_of(label)
        config = from_mapping(MaintenanceConfig, targets()[network], prefix="env.config")
        core = MaintenanceCore(config)
        prev = [run_episode(core, preventive, s).metrics() for s in seeds]
        run: dict = {
            "experiment": exp_dir.name,
            "network": network,
            # a family-trained sweep is run on the label's network, which it was not trained on
            **({"trained_on": "the family"} if (setup["env"].get("config") or {}).get("family") else {}),
            "preventive": {k: [float(m[k]) for m in prev] for k in METRICS},
            "trials": [],
        }
        for params in sorted(exp_dir.glob("*/params.json")):
            by_iteration = iteration_rows(params.parent)
            points = []
            for iteration, checkpoint in checkpoints_by_iteration(params.parent).items():
                row = by_iteration.get(iteration)
                if row is None:
                    raise SystemExit(f"{checkpoint}: no result row for iteration {iteration}")
                with tempfile.TemporaryDirectory() as tmp:
                    export(checkpoint, Path(tmp) / "art")
                    policy = ExportedPolicy(Path(tmp) / "art", num_assets=config.num_assets)
                    start = time.perf_counter()
                    ms = [run_episode(core, policy, s).metrics() for s in seeds]
                    eval_s = time.perf_counter() - start
                points.append(
                    {
                        "iteration": iteration,
                        "time_total_s": float(row["time_total_s"]),
                        "env_steps": int(row["num_env_steps_sampled_lifetime"]),
                        "sampled_availability": float(row["env_runners"]["availability"]),
                        "eval_seconds": eval_s,
                        **{k: [float(m[k]) for m in ms] for k in METRICS},
                    }
                )
                print(
                    f"{label} {params.parent.name[:24]} it {iteration}: {sum(points[-1]['availability']) / episodes:.4f}",
                    file=sys.stderr,
                )
            run["trials"].append(
                {
                    "trial": params.parent.name,
                    "seed": json.loads(params.read_text())["grid"].get("training.seed"),
                    "points": points,
                }
            )
        out["runs"][label] = run
    PROGRESS.write_text(json.dumps(out, indent=1))
    print(f"wrote {PROGRESS}", file=sys.stderr)


def progress_table(data: dict) -> str:
    """Per run and seed: greedy availability / visits at each kept checkpoint, and the first one that beats
    preventive on availability at no more visits (the issue's bar), with its training time."""
    n = data["episodes"]
    lines = [
        f"Greedy policy at each kept checkpoint, {n} test episodes (seeds from {data['eval_seed']}), "
        "availability / visits per step; **bold**: beats preventive on availability at no more visits.",
        "",
    ]
    names = [run["experiment"] for run in data["runs"].values()]
    for label, run in data["runs"].items():
        prev_a = sum(run["preventive"]["availability"]) / n
        prev_f = sum(run["preventive"]["maintenance_frequency"]) / n
        shared = names.count(run["experiment"]) > 1  # a rerun of a sweep: its row label tells them apart
        lines += [
            f"{run['experiment']}{f' ({label})' if shared else ''} (trained on {run.get('trained_on', run['network'])}"
            + (f", run on {run['network']}" if "trained_on" in run else "")
            + f"; preventive {prev_a:.4f} / {prev_f:.2f}):",
            "",
            "| seed | iteration | episodes trained (100 steps) | training time (s) | greedy availability / visits "
            "| sampled availability (training) |",
            "|---|---|---|---|---|---|",
        ]
        firsts = []
        for trial in run["trials"]:
            first = None
            for pt in trial["points"]:
                a = sum(pt["availability"]) / n
                f = sum(pt["maintenance_frequency"]) / n
                beats = a > prev_a and f <= prev_f
                if beats and first is None:
                    first = pt
                cell = f"{a:.4f} / {f:.2f}"
                lines.append(
                    f"| {trial['seed']} | {pt['iteration']} | {pt['env_steps'] // 100} | {pt['time_total_s']:.0f} | "
                    + (f"**{cell}**" if beats else cell)
                    + f" | {pt['sampled_availability']:.4f} |"
                )
            firsts.append((trial["seed"], first))
        lines.append("")
        for seed, first in firsts:
            lines.append(
                f"- seed {seed}: "
                + (
                    f"the first kept checkpoint that beats preventive is iteration {first['iteration']} "
                    f"({first['env_steps'] // 100} episodes, {first['time_total_s']:.0f} s of training)"
                    if first
                    else "no kept checkpoint beats preventive at no more visits"
                )
            )
        lines.append("")
    return "\n".join(lines)


def progress_figure(data: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = data["episodes"]
    runs = list(data["runs"].values())
    fig, axes = plt.subplots(1, len(runs), figsize=(5.5 * len(runs), 3.8), squeeze=False)
    for ax, run in zip(axes[0], runs):
        for trial in run["trials"]:
            xs = [pt["time_total_s"] for pt in trial["points"]]
            ax.plot(
                xs, [sum(pt["availability"]) / n for pt in trial["points"]], "o-", label=f"greedy, seed {trial['seed']}"
            )
            ax.plot(
                xs,
                [pt["sampled_availability"] for pt in trial["points"]],
                "x:",
                label=f"sampled (training), seed {trial['seed']}",
            )
        ax.axhline(sum(run["preventive"]["availability"]) / n, color="k", ls="--", label="preventive")
        ax.set_title(f"{run['experiment']} ({run['network']})")
        ax.set_xlim(left=0)
        ax.set_xlabel("training time (s, 2 cores)")
        ax.set_ylabel("availability")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100, metadata={"Software": None})
    plt.close(fig)


def report(check: bool) -> int:
    raw = json.loads(RAW.read_text())
    body = f"{table(raw)}{validation_table(raw)}{checkpoint_validation_table(raw)}"
    status = rewrite_between(DOC, BEGIN, END, body, check, "run benchmarks/maintenance_transfer.py report")
    if PROGRESS.exists():
        data = json.loads(PROGRESS.read_text())
        status |= rewrite_between(
            DOC, PBEGIN, PEND, progress_table(data), check, "run benchmarks/maintenance_transfer.py report"
        )
        if not check:
            progress_figure(data, PROGRESS_PNG)
    return status


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="export every trial of each sweep and run it on every target network")
    p.add_argument(
        "sources",
        nargs="+",
        metavar="TRAINED_ON[+TAG]=EXPERIMENT_DIR[@ITERATION]",
        help="a finished sweep labelled by the network it was trained on and an optional row tag, "
        "e.g. star-9=results/transfer_star star-9+graph=results/transfer_star_graph; @ITERATION runs "
        "each trial's checkpoint of that iteration instead of its latest; @val the one chosen on validation "
        "episodes of its training network (or family)",
    )
    p.add_argument("--episodes", type=int, default=20, help="evaluation episodes per policy and target")
    p.add_argument(
        "--add", action="store_true", help="add these rows to raw.json (new labels only) instead of redoing it"
    )
    p = sub.add_parser("progress", help="run every kept checkpoint of a sweep greedily beside preventive")
    p.add_argument("sources", nargs="+", metavar="TRAINED_ON[+TAG]=EXPERIMENT_DIR")
    p.add_argument("--episodes", type=int, default=10, help="test episodes per checkpoint")
    p = sub.add_parser("report", help="rewrite the table of docs/results/maintenance_transfer.md from raw.json")
    p.add_argument("--check", action="store_true", help="exit 1 if the page disagrees with the raw data")
    args = parser.parse_args()
    if args.command in ("run", "progress"):
        sources = []
        for item in args.sources:
            label, sep, path = item.partition("=")
            allowed = [*targets(), FAMILY] if args.command == "run" else list(targets())
            if not sep or network_of(label) not in allowed:
                parser.error(f"{item!r}: give TRAINED_ON[+TAG]=EXPERIMENT_DIR with TRAINED_ON one of {allowed}")
            head, at, iteration = path.rpartition("@")
            if at and not (iteration.isdigit() or iteration == "val"):
                parser.error(f"{item!r}: @{iteration} is not an iteration or 'val' (EXPERIMENT_DIR@ITERATION)")
            pick = (int(iteration) if iteration.isdigit() else iteration) if at else None
            sources.append((label, Path(head if at else path), pick))
        if args.command == "run":
            run(sources, args.episodes, add=args.add)
        else:
            progress([(label, path) for label, path, _ in sources], args.episodes)
        return 0
    return report(args.check)


if __name__ == "__main__":
    sys.exit(main())
