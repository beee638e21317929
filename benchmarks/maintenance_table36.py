"""Issue 20: thesis Table 3.6 at the thesis's budget (3,000 episodes, 3 seeds), from committed raw data.

MAAC, convMAAC, commMAAC and IAC on both topologies, each trained for 750 iterations of 400 env
steps (3,000 episodes of 100 steps), seeds 0-2, A2C updates at our tuned rates with the LSTM off
(``tune_configs/maintenance/table36_3000*.yaml``). The centralised critics train on the vector
sampler (per-agent semantics); IAC, whose critic is local, on RLlib's stock EnvRunner.

    .venv/bin/python benchmarks/maintenance_table36.py run --work DIR       # the sweeps (resumed when interrupted)
    .venv/bin/python benchmarks/maintenance_table36.py collect --work DIR   # export, evaluate -> raw data
    .venv/bin/python benchmarks/maintenance_table36.py report [--check]

``collect`` exports each trial's last checkpoint as an actor-only artefact
(``docs/results/maintenance/table36_3000/artefacts/<method>-<topology>/seed<N>/``) and runs it without
Ray, greedily, on 100 test episodes (episode seeds from 10,000: never used in training), beside the
corrective and preventive heuristics on the same episodes. It writes every episode to ``raw.json``
and every trial's training curve (sampled, exploring episodes, one entry per iteration) to
``curves.json``. The other runs made for the table (``SWEEPS`` entries outside it: a first attempt and
diagnostics) are evaluated on the same test episodes and on 20 validation episodes and reported
beside it. ``report`` rewrites the tables of ``docs/results/maintenance_table36.md`` and its figures
from those files (``--check``: exit 1 when the page disagrees, used by
tests/test_regenerate_results.py). No trial of the table's sweeps is chosen or left out.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

from maintenance_learning import THESIS  # Table 3.6: (availability, maintenance frequency); no commMAAC row
from results_page import rewrite_between, seed_stats
from sweeps import run_sweeps

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "results" / "maintenance" / "table36_3000"
RAW = DATA / "raw.json"
CURVES = DATA / "curves.json"
FIGURE = DATA / "curves.png"
FIGURE_OTHER = DATA / "curves_other_runs.png"
FIGURE_THESIS = DATA / "curves_thesis_setup.png"
FIGURE_OURS_T = DATA / "curves_terminated.png"
FIGURE_THESIS_T = DATA / "curves_thesis_setup_terminated.png"
FIGURE_TRACE = DATA / "trajectory_star_router.png"
DOC = ROOT / "docs" / "results" / "maintenance_table36.md"
BEGIN, END = "<!-- tables:begin -->", "<!-- tables:end -->"
CONFIGS = ROOT / "tune_configs" / "maintenance"
ONE = "tune.grid={model.critic: [convmaac], env.config.topology: [star], training.seed: [0]}"
# name -> (config, --set overrides, the table row it fills or None). The table's sweeps first: our tuned
# row (three sweeps) and the thesis's row (its architecture with the LSTMs and Table 3.5's rates; two
# sweeps, no IAC: its local critic trains only on the stock per-agent EnvRunner). Then every other
# run made for this table, reported beside it: the first attempt (9 minibatches of 400 agent steps per
# batch, as the 1,000-episode runs had; stopped after its convMAAC trials collapsed), the three
# single-trial diagnostics run on convMAAC / star / seed 0 to choose the table's setting, and IAC at
# the thesis's IAC rates (star, seed 0).
SWEEPS: dict[str, tuple[str, list[str], str | None]] = {
    "table36_3000": ("table36_3000.yaml", [], "ours"),
    "table36_3000_comm": ("table36_3000_comm.yaml", [], "ours"),
    "table36_3000_iac": ("table36_3000_iac.yaml", [], "ours"),
    "table36_3000_thesis": ("table36_3000_thesis.yaml", [], "thesis"),
    "table36_3000_thesis_comm": ("table36_3000_thesis_comm.yaml", [], "thesis"),
    "table36_3000_thesis_iac": ("table36_3000_thesis_iac.yaml", [], "thesis"),
    "first_mb400": ("table36_3000.yaml", ["--set", "algorithm.minibatch_size=400"], None),
    "diag_whole_batch": ("table36_3000.yaml", ["--set", ONE], None),
    "diag_thesis_rates": (
        "table36_3000.yaml",
        ["--set", "algorithm.minibatch_size=400", "--set", "algorithm.actor_lr=1e-4"]
        + ["--set", "algorithm.critic_lr=5e-4", "--set", ONE],
        None,
    ),
    "diag_iac_thesis_rates": (
        "table36_3000_iac.yaml",
        ["--set", "algorithm.actor_lr=5e-5", "--set", "algorithm.critic_lr=5e-4", "--set", "algorithm.grad_clip=0.5"]
        + ["--set", ONE.replace("convmaac", "iac")],
        None,
    ),
    "diag_per_agent": (
        "table36_3000.yaml",
        ["--set", "algorithm.minibatch_size=400", "--set", "training.sampler=rllib", "--set", ONE],
        None,
    ),
    # After the vector sampler's per-agent semantics ended an episode terminated at the time limit, as the
    # per-agent view does (commit f2a783a; every vector sweep above bootstrapped there: BOOTSTRAPPED).
    # first_mb400's two trials again, then the table's vector sweeps again, as two rows of their own (IAC
    # trained on the stock EnvRunner, which the change does not touch, so it is not rerun)
    "mb400_terminated": (
        "table36_3000.yaml",
        ["--set", "algorithm.minibatch_size=400", "--set", ONE.replace("[star]", "[complete, star]")],
        None,
    ),
    "table36_3000_thesis_t": ("table36_3000_thesis.yaml", [], "thesis_t"),
    "table36_3000_t": ("table36_3000.yaml", [], "ours_t"),
    "table36_3000_comm_t": ("table36_3000_comm.yaml", [], "ours_t"),
    "table36_3000_thesis_comm_t": ("table36_3000_thesis_comm.yaml", [], "thesis_t"),
    # The thesis setup on the star at twice the thesis's budget (6,000 episodes; 2026-12-24): its 3,000-episode
    # star curves were still rising (convMAAC and MAAC, the critics that fell short there)
    "thesis_star_6000_t": (
        "table36_3000_thesis.yaml",
        ["--set", "training.iterations=1500"]
        + [
            "--set",
            "tune.grid={model.critic: [convmaac, maac], env.config.topology: [star], training.seed: [0, 1, 2]}",
        ],
        None,
    ),
    "thesis_comm_star_6000_t": (
        "table36_3000_thesis_comm.yaml",
        ["--set", "training.iterations=1500"]
        + ["--set", "tune.grid={model.critic: [maac], env.config.topology: [star], training.seed: [0, 1, 2]}"],
        None,
    ),
}
#: The vector-sampler sweeps run before commit f2a783a: their episodes bootstrapped the last step from the
#: critic at the time limit, where the per-agent view's (and later sweeps') end terminated.
BOOTSTRAPPED = frozenset(
    {
        "table36_3000",
        "table36_3000_comm",
        "table36_3000_thesis",
        "table36_3000_thesis_comm",
        "first_mb400",
        "diag_whole_batch",
        "diag_thesis_rates",
    }
)
# the table's rows: (label, what differs), in SWEEPS' order
ROWS = {
    "ours": "ours",
    "thesis": "ours, thesis setup",
    "ours_t": "ours, ends terminated",
    "thesis_t": "ours, thesis setup, ends terminated",
}
EVAL_SEED = 10_000  # test episodes: seeds never used in training
VAL_SEED = 20_000  # validation episodes (the diagnostics' choice), never used for the table
VAL_EPISODES = 20
EPISODES = 100
METRICS = ("availability", "maintenance_frequency", "completed_operations", "episode_return", "component_failures")
CURVE_KEYS = ("availability", "maintenance_frequency", "episode_return_mean")
METHODS = ("convMAAC", "MAAC", "commMAAC", "IAC")
HEURISTICS = ("Preventive", "Corrective")
TOPOLOGIES = ("complete", "star")


# ----------------------------------------------------------------------------------------------- run
def run(work: Path, only: list[str] | None = None) -> int:
    """Each sweep not yet finished (``<name>.done`` in WORK), resumed when its directory exists;
    ``only``: those sweeps alone."""
    _check_sweeps(only)
    chosen = {n: (CONFIGS / c, sets) for n, (c, sets, _) in SWEEPS.items() if not only or n in only}
    return run_sweeps(work, chosen, "maintenance_table36")


def _check_sweeps(only: list[str] | None) -> None:
    unknown = sorted(set(only or ()) - set(SWEEPS))
    if unknown:
        raise SystemExit(f"--only: unknown sweep(s) {unknown}; choose from {list(SWEEPS)}")


# ------------------------------------------------------------------------------------------- collect
def _trials(work: Path) -> list[dict]:
    trials = []
    for name, (_, _, row) in SWEEPS.items():
        in_table = row is not None
        exp_dir = work / "res" / name
        if not (work / f"{name}.done").exists():  # `run` marks each sweep it finished
            print(f"{name}: not finished (no {work / name}.done), left out; resume it with `run`", file=sys.stderr)
            continue
        found = sorted(exp_dir.glob("*/params.json"))
        if not found:
            raise SystemExit(f"{exp_dir}: no trials (params.json) found; run `run --work {work}` first")
        for params in found:
            p = json.loads(params.read_text())
            raw, grid = p["coopmarl_experiment"], p.get("grid", {})
            model = raw.get("model", {})
            critic = grid.get("model.critic", model.get("critic", "convmaac"))
            actor = grid.get("model.actor", model.get("actor", "local"))
            method = "commMAAC" if actor == "comm" else {"maac": "MAAC", "convmaac": "convMAAC", "iac": "IAC"}[critic]
            result = params.parent / "result.json"
            text = result.read_text() if result.exists() else ""
            rows = [json.loads(line) for line in text.splitlines() if line.strip()]
            checkpoints = sorted(params.parent.glob("checkpoint_*"))
            algo = raw.get("algorithm", {})
            if in_table and (
                not rows or not checkpoints or rows[-1]["training_iteration"] < raw["training"]["iterations"]
            ):
                raise SystemExit(f"{params.parent}: unfinished trial of a table sweep; resume it with `run`")
            if not rows or not checkpoints:
                print(f"{params.parent.name}: stopped before its first checkpoint, left out", file=sys.stderr)
                continue
            trials.append(
                {
                    "sweep": name,
                    "in_table": in_table,
                    "row": row,
                    "planned_iterations": raw["training"]["iterations"],
                    "minibatch_size": grid.get("algorithm.minibatch_size", algo.get("minibatch_size")),
                    # `--set algorithm.actor_lr=5e-5` is YAML 1.1's string "5e-5" in params.json (the config coerces it)
                    "actor_lr": float(grid.get("algorithm.actor_lr", algo.get("actor_lr"))),
                    "critic_lr": float(grid.get("algorithm.critic_lr", algo.get("critic_lr"))),
                    "trial": params.parent.name.split("_")[2],
                    "method": method,
                    "topology": grid["env.config.topology"],
                    "seed": int(grid["training.seed"]),
                    "sampler": raw.get("training", {}).get("sampler", "rllib"),
                    "iterations": rows[-1]["training_iteration"],
                    "env_steps": int(rows[-1]["env_runners"]["num_env_steps_sampled_lifetime"]),
                    "train_time_s": rows[-1]["time_total_s"],
                    "checkpoint": checkpoints[-1],
                    "rows": rows,
                }
            )
    return trials


def collect(work: Path, episodes: int, only: list[str] | None = None) -> int:
    """Export and evaluate every trial of every sweep in WORK; write ``raw.json`` and ``curves.json``.

    ``only``: export and evaluate those sweeps' trials alone, and keep every other trial's records,
    curve and committed artefact from the existing ``raw.json`` / ``curves.json`` (the heuristics are
    evaluated again; they are deterministic)."""
    import rllib_ext.training  # noqa: F401  (registers the envs and modules)

    keep = None
    if only:
        _check_sweeps(only)
        if not RAW.exists() or not CURVES.exists():
            raise SystemExit(f"--only needs the raw data of a previous collect ({RAW}, {CURVES})")
        keep = {"raw": json.loads(RAW.read_text()), "curves": json.loads(CURVES.read_text()), "only": set(only)}
        if keep["raw"]["episodes"] != episodes:
            raise SystemExit(f"--only: the kept raw data has {keep['raw']['episodes']} test episodes, not {episodes}")
    trials = [t for t in _trials(work) if keep is None or t["sweep"] in keep["only"]]
    with tempfile.TemporaryDirectory() as tmp:
        return _collect(trials, Path(tmp), episodes, work, keep)


def _collect(trials: list[dict], scratch: Path, episodes: int, work: Path, keep: dict | None = None) -> int:
    from envs.common.config import from_mapping, to_mapping
    from envs.common.stats import episode_seeds
    from envs.maintenance import MaintenanceConfig, MaintenanceCore
    from envs.maintenance.evaluation import run_episode
    from envs.maintenance.heuristics import corrective, preventive
    from rllib_ext.checkpoints import load_experiment
    from rllib_ext.export import export
    from rllib_ext.maintenance.deploy import ExportedPolicy

    splits = {"test": episode_seeds(EVAL_SEED, episodes), "validation": episode_seeds(VAL_SEED, VAL_EPISODES)}
    records, curves, meta = [], [], []
    configs: dict[str, MaintenanceConfig] = {}
    if keep is None:
        if (DATA / "artefacts").exists():
            shutil.rmtree(DATA / "artefacts")
    else:  # every other sweep's trials as the last collect left them
        old = keep["raw"]
        records = [r for r in old["records"] if r["sweep"] != "heuristic" and r["sweep"] not in keep["only"]]
        curves = [c for c in keep["curves"] if c["sweep"] not in keep["only"]]
        meta = [t for t in old["trials"] if t["sweep"] not in keep["only"]]
        configs = {x: from_mapping(MaintenanceConfig, c, prefix="env.config") for x, c in old["env_configs"].items()}
        for t in trials:
            if t["in_table"] and (DATA / artefact_dir(t["row"], t["method"], t["topology"], t["seed"])).exists():
                shutil.rmtree(DATA / artefact_dir(t["row"], t["method"], t["topology"], t["seed"]))
    for t in trials:
        env_config = load_experiment(t["checkpoint"]).env.config
        configs.setdefault(t["topology"], env_config)
        if env_config != configs[t["topology"]]:
            raise SystemExit(f"{t['checkpoint']}: env.config differs from the other {t['topology']} trials")
        if t["in_table"]:  # committed: `coopmarl infer` runs them, the regenerate test replays them
            art = DATA / artefact_dir(t["row"], t["method"], t["topology"], t["seed"])
            t["artefact"] = str(art.relative_to(DATA))
        else:
            art = scratch / f"{t['sweep']}-{t['trial']}"
        export(t["checkpoint"], art)
        policy = ExportedPolicy(art)
        core = MaintenanceCore(env_config)
        start = time.perf_counter()
        for split, seeds in splits.items():
            if split == "validation" and t["in_table"]:
                continue  # the table's trials are not chosen between
            for s in seeds:
                m = run_episode(core, policy, s).metrics()
                records.append(_record(t["sweep"], t["method"], t["topology"], t["seed"], split, s, m))
        print(
            f"{t['sweep']} {t['method']} {t['topology']} seed {t['seed']}: {time.perf_counter() - start:.1f} s",
            file=sys.stderr,
        )
        curves.append(
            {
                **{k: t[k] for k in ("sweep", "method", "topology", "seed")},
                "iteration": [r["training_iteration"] for r in t["rows"]],
                "time_total_s": [round(r["time_total_s"], 3) for r in t["rows"]],
                "env_steps": [int(r["env_runners"]["num_env_steps_sampled_lifetime"]) for r in t["rows"]],
                **{k: [_round(r["env_runners"].get(k)) for r in t["rows"]] for k in CURVE_KEYS},
            }
        )
        meta.append(
            {k: v for k, v in t.items() if k not in ("rows", "checkpoint")} | {"checkpoint": t["checkpoint"].name}
        )
    for topology, env_config in configs.items():
        core = MaintenanceCore(env_config)
        for label, policy in (("Preventive", preventive), ("Corrective", corrective)):
            for split, seeds in splits.items():
                for s in seeds:
                    m = run_episode(core, policy, s).metrics()
                    records.append(_record("heuristic", label, topology, None, split, s, m))
    DATA.mkdir(parents=True, exist_ok=True)
    wall = (work / "log.txt").read_text().splitlines() if (work / "log.txt").exists() else []
    if keep is not None:  # the other sweeps' lines as the last collect recorded them, then this work dir's
        kept = [line for line in keep["raw"].get("wall_clock", []) if line.split(":")[0] not in keep["only"]]
        wall = kept + [line for line in wall if line.split(":")[0] in keep["only"]]
    header = json.dumps(
        {
            "episodes": episodes,
            "eval_seed": EVAL_SEED,
            "validation": {"episodes": VAL_EPISODES, "seed": VAL_SEED},
            "policy": "exported actor, greedy (argmax), no Ray",
            "env_configs": {k: to_mapping(v) for k, v in configs.items()},
            "trials": meta,
            "wall_clock": wall,
            "machine": f"{platform.machine()}, {os.cpu_count()} cores",
            "records": [],
        },
        indent=1,
    )
    # one episode per line: the file stays readable and its diffs small
    body = ",\n".join(json.dumps(r) for r in records)
    RAW.write_text(header.replace('"records": []', f'"records": [\n{body}\n]') + "\n")
    CURVES.write_text(json.dumps(curves, separators=(",", ":")))
    print(f"wrote {RAW} ({len(records)} episodes) and {CURVES}", file=sys.stderr)
    return 0


def _record(sweep: str, method: str, topology: str, train_seed, split: str, episode_seed: int, m: dict) -> dict:
    return {
        "sweep": sweep,
        "split": split,
        "method": method,
        "topology": topology,
        "train_seed": train_seed,
        "episode_seed": int(episode_seed),
        **{k: float(m[k]) for k in METRICS},
    }


def _round(value: float | None) -> float | None:
    """Six significant digits (a sampled iteration mean; the curves file stays small)."""
    return None if value is None else float(f"{value:.6g}")


# -------------------------------------------------------------------------------------------- report
def _mean(xs: list[float]) -> float:
    return sum(xs) / len(xs)


def artefact_dir(row: str, method: str, topology: str, seed: int) -> Path:
    """Where a table trial's exported actor is committed, relative to ``DATA``."""
    base = Path("artefacts") if row == "ours" else Path("artefacts") / row
    return base / f"{method}-{topology}" / f"seed{seed}"


def _table_sweeps(row: str | None = None) -> set[str]:
    """The sweeps of the table (of one of its rows)."""
    return {name for name, (_, _, r) in SWEEPS.items() if r is not None and (row is None or r == row)}


def _means(recs: list[dict], metric: str, **match) -> dict:
    """Per training seed, the mean of ``metric`` over the records that match (``None``: a heuristic)."""
    out: dict = {}
    for r in recs:
        if all(r[k] == v for k, v in match.items()):
            out.setdefault(r["train_seed"], []).append(r[metric])
    return {s: _mean(v) for s, v in sorted(out.items(), key=lambda kv: -1 if kv[0] is None else kv[0])}


def tables(raw: dict, curves: list[dict]) -> str:
    test = [r for r in raw["records"] if r["split"] == "test"]
    # (row, its label, its test records) for each row with data
    rows = [(row, label, [r for r in test if r["sweep"] in _table_sweeps(row)]) for row, label in ROWS.items()]
    rows = [(row, label, recs) for row, label, recs in rows if recs]

    def heuristic(name: str, topology: str, metric: str, split: str = "test") -> float:
        vals = [
            r[metric] for r in raw["records"] if (r["method"], r["topology"], r["split"]) == (name, topology, split)
        ]
        return _mean(vals)

    cols = (("availability", 4), ("maintenance_frequency", 3), ("episode_return", 1))
    lines = [
        f"Greedy evaluation of each trial's exported actor on the same {raw['episodes']} test episodes "
        f"(episode seeds from {raw['eval_seed']}); mean ± std over training seeds, [95 % CI] (Student t "
        "over the seeds' means). Heuristics: mean ± std over the episodes.",
        "",
        "| model | seeds | " + " | ".join(f"{x} avail. | {x} maint. freq. | {x} return" for x in TOPOLOGIES) + " |",
        "|---|---|" + "---|" * (3 * len(TOPOLOGIES)),
    ]
    for _, label, mine in rows:
        for method in METHODS:
            cells, n = [], 0
            for x in TOPOLOGIES:
                for metric, d in cols:
                    vals = list(_means(mine, metric, method=method, topology=x).values())
                    n = max(n, len(vals))
                    if not vals:
                        cells.append("–")
                        continue
                    mu, sd, ci = seed_stats(vals)
                    cells.append(f"{mu:.{d}f} ± {sd:.{d}f} [±{ci:.{d}f}]")
            if n:
                lines.append(f"| {method} ({label}) | {n} | " + " | ".join(cells) + " |")
    for name in HEURISTICS:
        cells = []
        for x in TOPOLOGIES:
            for metric, d in cols:
                vals = [r[metric] for r in test if (r["method"], r["topology"]) == (name, x)]
                mu = _mean(vals)
                cells.append(f"{mu:.{d}f} ± {math.sqrt(_mean([(v - mu) ** 2 for v in vals])):.{d}f}")
        lines.append(f"| {name} (ours) | – | " + " | ".join(cells) + " |")
    for name in (*METHODS, *HEURISTICS):
        if (name, TOPOLOGIES[0]) in THESIS:
            cells = [c for x in TOPOLOGIES for c in (f"{THESIS[(name, x)][0]:.4f}", f"{THESIS[(name, x)][1]:.3f}", "–")]
            lines.append(f"| {name} (thesis) | 3 | " + " | ".join(cells) + " |")

    lines += ["", "Availability against the preventive heuristic, in absolute points and relative:", ""]
    lines += ["| model | " + " | ".join(f"{x} ours | {x} thesis" for x in TOPOLOGIES) + " |"]
    lines += ["|---|" + "---|" * (2 * len(TOPOLOGIES))]
    for _, label, mine in rows:
        for method in METHODS:
            cells = []
            for x in TOPOLOGIES:
                prev = heuristic("Preventive", x, "availability")
                vals = list(_means(mine, "availability", method=method, topology=x).values())
                if not vals:
                    break
                ours = _mean(vals)
                cells.append(f"{100 * (ours - prev):+.2f} pts ({100 * (ours - prev) / prev:+.2f} %)")
                if (method, x) in THESIS:
                    ta, pa = THESIS[(method, x)][0], THESIS[("Preventive", x)][0]
                    cells.append(f"{100 * (ta - pa):+.2f} pts ({100 * (ta - pa) / pa:+.2f} %)")
                else:
                    cells.append("–")
            if cells:
                lines.append(f"| {method} ({label}) | " + " | ".join(cells) + " |")

    lines += ["", "Training time until the sampled (exploring) availability first exceeds preventive's:", ""]
    lines += ["| model | topology | " + " | ".join(f"seed {s}" for s in (0, 1, 2)) + " |", "|---|---|---|---|---|"]
    for row, label, _ in rows:
        sweeps = _table_sweeps(row)
        for method in METHODS:
            for x in TOPOLOGIES:
                prev = heuristic("Preventive", x, "availability")
                cells = []
                ours = [c for c in curves if c["sweep"] in sweeps and (c["method"], c["topology"]) == (method, x)]
                for c in sorted(ours, key=lambda c: c["seed"]):
                    hit = next((i for i, a in enumerate(c["availability"]) if a is not None and a > prev), None)
                    cells.append(
                        "not reached"
                        if hit is None
                        else f"{c['time_total_s'][hit]:.0f} s, {c['env_steps'][hit] // 100} episodes"
                    )
                if cells:
                    lines.append(f"| {method} ({label}) | {x} | " + " | ".join(cells) + " |")

    lines += [
        "",
        "Every trial of every run, the table's and the others (test-episode means; validation: "
        f"{raw['validation']['episodes']} episodes from seed {raw['validation']['seed']}, run for the "
        'trials outside the table only). Sampler "vector, bootstrap": run before the vector sampler\'s '
        "per-agent semantics ended episodes terminated at the time limit (commit f2a783a), so the last step "
        "of each episode bootstrapped from the critic; on every other row it did not:",
        "",
    ]
    lines += [
        "| run | model | topology | seed | sampler | minibatch | lr (actor / critic) | episodes | train s | "
        "avail. | maint. freq. | return | validation avail. / freq. |"
    ]
    lines += ["|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    order = list(SWEEPS)
    for t in sorted(
        raw["trials"], key=lambda t: (order.index(t["sweep"]), METHODS.index(t["method"]), t["topology"], t["seed"])
    ):
        key = {"sweep": t["sweep"], "method": t["method"], "topology": t["topology"]}
        m = {k: _means(test, k, **key)[t["seed"]] for k, _ in cols}
        val = [r for r in raw["records"] if r["split"] == "validation" and r["sweep"] == t["sweep"]]
        v = "–"
        if val:
            va = _means(val, "availability", **key)[t["seed"]]
            vf = _means(val, "maintenance_frequency", **key)[t["seed"]]
            v = f"{va:.4f} / {vf:.3f}"
        stopped = "" if t["iterations"] >= t["planned_iterations"] else f" (stopped at {t['iterations']})"
        sampler = t["sampler"] + (", bootstrap" if t["sampler"] == "vector" and t["sweep"] in BOOTSTRAPPED else "")
        mb = "batch" if t["minibatch_size"] is None else str(t["minibatch_size"])
        lines.append(
            f"| {t['sweep']} | {t['method']} | {t['topology']} | {t['seed']} | {sampler} | {mb} | "
            f"{t['actor_lr']:g} / {t['critic_lr']:g} | {t['env_steps'] // 100:,}{stopped} | {t['train_time_s']:.0f} | "
            f"{m['availability']:.4f} | {m['maintenance_frequency']:.3f} | {m['episode_return']:.1f} | {v} |"
        )
    vals = [r for r in raw["records"] if r["split"] == "validation" and r["method"] == "Preventive"]
    for x in sorted({r["topology"] for r in vals}):
        lines.append(
            f"\nPreventive on the validation episodes, {x}: availability {heuristic('Preventive', x, 'availability', 'validation'):.4f}, "
            f"maint. freq. {heuristic('Preventive', x, 'maintenance_frequency', 'validation'):.3f}."
        )
    if raw.get("wall_clock"):
        lines += ["", "Wall-clock of each sweep (`coopmarl tune`, 2 trials at a time unless said):", ""]
        lines += [f"- `{line}`" for line in raw["wall_clock"]]
    return "\n".join(lines) + "\n"


def figure(raw: dict, curves: list[dict], path: Path, sweeps: set[str], title: str, low: float = 0.2) -> None:
    """Thesis Fig. 3.7 for our runs: sampled availability and maintenance frequency against training
    episodes (10-iteration moving average), mean and min-max band over seeds, per topology, with the
    preventive heuristic's test-episode mean dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    colours = ["tab:blue", "tab:orange", "tab:purple", "tab:green", "tab:red", "tab:brown", "tab:gray"]
    groups: dict = {}
    by_method = sweeps <= _table_sweeps()  # the table's runs by method; the other runs by run and method
    for c in curves:
        if c["sweep"] in sweeps:
            groups.setdefault(c["method"] if by_method else f"{c['sweep']} {c['method']}", []).append(c)
    fig, axes = plt.subplots(2, len(TOPOLOGIES), figsize=(12, 7), squeeze=False)
    for col, x in enumerate(TOPOLOGIES):
        for row, (key, label) in enumerate(
            (("availability", "availability"), ("maintenance_frequency", "maint. freq."))
        ):
            ax = axes[row][col]
            for i, (name, group) in enumerate(groups.items()):
                mine = [c for c in group if c["topology"] == x]
                if not mine:
                    continue
                n = min(len(c[key]) for c in mine)
                if n < 10:
                    continue
                ys = np.array([[np.nan if v is None else v for v in c[key][:n]] for c in mine], dtype=float)
                ys = np.array([np.convolve(y, np.ones(10) / 10, mode="valid") for y in ys])
                eps = np.array(mine[0]["env_steps"][9:n]) / 100
                ax.plot(eps, np.nanmean(ys, 0), color=colours[i % len(colours)], label=name, lw=1.2)
                ax.fill_between(eps, np.nanmin(ys, 0), np.nanmax(ys, 0), color=colours[i % len(colours)], alpha=0.2)
            prev = _mean(
                [
                    r[key]
                    for r in raw["records"]
                    if (r["method"], r["topology"], r["split"]) == ("Preventive", x, "test")
                ]
            )
            ax.axhline(prev, color="k", ls="--", lw=1, label="preventive")
            ax.set_title(f"{title}, {x}: {label} (sampled)")
            ax.set_xlabel("training episodes")
            ax.set_ylim(*((low, 1.0) if key == "availability" else (0, 9.2)))
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def figure_trajectory(raw: dict, path: Path, method: str = "convMAAC", topology: str = "star", asset: int = 0) -> None:
    """Thesis Fig. 3.8 for our runs: the first test episode of seed 0's committed ``method`` actor on
    ``topology``, asset ``asset`` (the star's router), above the same episode under preventive."""
    import tempfile as tmpdirs

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from envs.common.config import from_mapping
    from envs.maintenance import MaintenanceConfig
    from envs.maintenance.heuristics import preventive
    from envs.maintenance.plot import plot_policy_episode
    from rllib_ext.maintenance.deploy import ExportedPolicy

    config = from_mapping(MaintenanceConfig, raw["env_configs"][topology], prefix="env.config")
    seed = next(r["episode_seed"] for r in raw["records"] if r["split"] == "test" and r["method"] == method)
    policies = (
        (f"{method} (training seed 0)", ExportedPolicy(DATA / "artefacts" / f"{method}-{topology}" / "seed0")),
        ("preventive", preventive),
    )
    with tmpdirs.TemporaryDirectory() as tmp:
        panels = []
        for i, (name, policy) in enumerate(policies):
            title = f"{name}, {topology}, asset {asset}, first test episode (seed {seed})"
            png = plot_policy_episode(config, policy, seed, Path(tmp, f"{i}.png"), asset, title=title)
            panels.append(plt.imread(png))
    plt.imsave(path, np.concatenate(panels, axis=0))


def report(check: bool) -> int:
    if not RAW.exists():
        print(f"{RAW}: no raw data; run `collect` first", file=sys.stderr)
        return 1
    raw = json.loads(RAW.read_text())
    curves = json.loads(CURVES.read_text())
    rc = rewrite_between(
        DOC, BEGIN, END, tables(raw, curves), check, "run `python benchmarks/maintenance_table36.py report`"
    )
    if not check:
        table = _table_sweeps()
        for row, path, title, low in (
            ("ours", FIGURE, "Table 3.6, our row", 0.6),
            ("thesis", FIGURE_THESIS, "Table 3.6, thesis setup", 0.2),
            ("ours_t", FIGURE_OURS_T, "our row, ends terminated", 0.6),
            ("thesis_t", FIGURE_THESIS_T, "thesis setup, ends terminated", 0.2),
        ):
            if any(c["sweep"] in _table_sweeps(row) for c in curves):
                figure(raw, curves, path, _table_sweeps(row), title, low=low)
        figure(raw, curves, FIGURE_OTHER, set(SWEEPS) - table, "other runs")
        figure_trajectory(raw, FIGURE_TRACE)
    return rc


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("run")
    p.add_argument("--work", type=Path, required=True)
    p.add_argument("--only", nargs="+", metavar="SWEEP", help="run these sweeps alone")
    p = sub.add_parser("collect")
    p.add_argument("--work", type=Path, required=True)
    p.add_argument("--episodes", type=int, default=EPISODES)
    p.add_argument("--only", nargs="+", metavar="SWEEP", help="collect these sweeps; keep the others' raw data")
    p = sub.add_parser("report")
    p.add_argument("--check", action="store_true")
    args = parser.parse_args()
    if args.cmd == "run":
        return run(args.work, args.only)
    if args.cmd == "collect":
        return collect(args.work, args.episodes, args.only)
    return report(args.check)


if __name__ == "__main__":
    sys.exit(main())
