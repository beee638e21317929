"""Regenerate docs/results/vector_sampling.md's tables from the raw JSON beside it.

    .venv/bin/python scripts/vector_sampling_report.py            # rewrite the tables in place
    .venv/bin/python scripts/vector_sampling_report.py --check    # exit 1 if the doc disagrees with the data

Raw data (docs/results/vector_sampling/):
  throughput_run*.json   benchmarks/vector_sampling.py --json (one run each)
  scaling_run*.json      benchmarks/vector_scaling.py --json
  agreement.json         final iteration of every trial of tune_configs/maintenance/sampler_agreement.yaml
                         (written by --collect EXPERIMENT_DIR; agreement_iac.json: sampler_agreement_iac.yaml,
                         the file named after the experiment's name; --tag _terminated: the reruns after the
                         vector sampler's per-agent semantics ended episodes terminated at the time limit)
  warehouse_run*.json    benchmarks/warehouse_sampling.py --out (one run each)
  minibatches_run*.json  benchmarks/minibatch_iterator.py --out (RLlib's minibatch iterator against ours)
  remote_*_run*.json     benchmarks/remote_runners.py --out (1 against 2 remote runners on a local two-node cluster)
  warehouse_agreement.json  every trial of tune_configs/warehouse/sampler_agreement.yaml: its pick-rate curve
                         and a sampled evaluation of its last checkpoint (--collect-warehouse EXPERIMENT_DIR)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from results_page import rewrite_between  # noqa: E402  (benchmarks/ is not a package)

DATA = ROOT / "docs" / "results" / "vector_sampling"
DOC = ROOT / "docs" / "results" / "vector_sampling.md"
BEGIN, END = "<!-- tables:begin -->", "<!-- tables:end -->"


EVAL_EPISODES = 50


def _evaluate(checkpoint: Path, episodes: int, *extra: str) -> dict:
    """``coopmarl evaluate CHECKPOINT --episodes N --seed 1000 [extra] --json``: its JSON object."""
    import subprocess

    cmd = [sys.executable, "-m", "rllib_ext", "evaluate", str(checkpoint), "--episodes", str(episodes)]
    cmd += ["--seed", "1000", *extra, "--json", "--quiet"]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=True)
    return json.loads(out.stdout)


def _evaluate_final(trial_dir: Path) -> dict:
    """``coopmarl evaluate`` (greedy, 50 episodes, seed 1000) of the trial's last checkpoint: per-episode means."""
    checkpoint = sorted(trial_dir.glob("checkpoint_*"))[-1]
    result = _evaluate(checkpoint, EVAL_EPISODES)
    return {
        "checkpoint": checkpoint.name,
        "episodes": EVAL_EPISODES,
        "seed": 1000,
        "metrics": {k: result["metrics"][k] for k in ("availability", "maintenance_frequency")},
        "preventive": {k: result["baselines"]["preventive"][k] for k in ("availability", "maintenance_frequency")},
    }


def collect(exp_dir: Path, tag: str = "") -> None:
    """agreement.json from a finished sampler-agreement sweep: per trial, its grid point and final metrics.

    ``tag`` is appended to the file name (``agreement_iac_terminated.json``). The file records the vector
    sampler's time-limit end as this code makes it (terminated since f2a783a); files without that field
    were made while it bootstrapped.
    """
    trials = []
    for params in sorted(exp_dir.glob("*/params.json")):
        grid = json.loads(params.read_text()).get("grid", {})
        rows = [json.loads(line) for line in (params.parent / "result.json").read_text().splitlines() if line.strip()]
        last = rows[-1]
        runners = last["env_runners"]
        evaluation = _evaluate_final(params.parent)
        trials.append(
            {
                "sampler": grid["training.sampler"],
                "seed": grid["training.seed"],
                "greedy_eval": evaluation,
                "iterations": last["training_iteration"],
                "time_total_s": last["time_total_s"],
                "availability": runners.get("availability"),
                "maintenance_frequency": runners.get("maintenance_frequency"),
                "availability_curve": [r["env_runners"].get("availability") for r in rows],
            }
        )
    # sampler-agreement -> agreement.json, sampler-agreement-iac -> agreement_iac.json
    suffix = exp_dir.name.removeprefix("sampler-agreement").replace("-", "_")
    record = {"experiment": exp_dir.name, "config": f"tune_configs/maintenance/sampler_agreement{suffix}.yaml"}
    record["vector_time_limit"] = "terminated"  # per-agent semantics end there since f2a783a (the builder)
    (DATA / f"agreement{suffix}{tag}.json").write_text(json.dumps(record | {"trials": trials}, indent=1))


WAREHOUSE_EVAL_EPISODES = 10


def collect_warehouse(exp_dir: Path) -> None:
    """warehouse_agreement.json: per trial of the warehouse sampler-agreement sweep, its curve and an evaluation.

    The evaluation is ``coopmarl evaluate CKPT --episodes 10 --explore --seed 1000`` (sampled actions: the
    greedy policy of a 30-iteration run deadlocks, see tests/rllib/test_warehouse_learning.py), the same
    episodes for every trial, with FM, PDM and random on them.
    """
    trials = []
    for params in sorted(exp_dir.glob("*/params.json")):
        grid = json.loads(params.read_text()).get("grid", {})
        rows = [json.loads(line) for line in (params.parent / "result.json").read_text().splitlines() if line.strip()]
        checkpoint = sorted(params.parent.glob("checkpoint_*"))[-1]
        result = _evaluate(checkpoint, WAREHOUSE_EVAL_EPISODES, "--explore")
        trials.append(
            {
                "sampler": grid["training.sampler"],
                "seed": grid["training.seed"],
                "iterations": rows[-1]["training_iteration"],
                "time_total_s": rows[-1]["time_total_s"],
                "picker_pick_rate_curve": [r["env_runners"].get("picker_pick_rate") for r in rows],
                "env_steps_sampled": rows[-1]["env_runners"].get("num_env_steps_sampled_lifetime"),
                "checkpoint": checkpoint.name,
                "evaluation": result,
            }
        )
    (DATA / "warehouse_agreement.json").write_text(json.dumps({"experiment": exp_dir.name, "trials": trials}, indent=1))


def _mean_std(values: list[float]) -> tuple[float, float]:
    values = [v for v in values if v is not None and not math.isnan(v)]
    mean = sum(values) / len(values)
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1)) if len(values) > 1 else 0.0
    return mean, std


def tables() -> str:
    out = []
    for path in sorted(DATA.glob("throughput_run*.json")):
        d = json.loads(path.read_text())
        a = d["args"]
        critic = a.get("critic", "convmaac")  # runs before --critic existed are convMAAC
        extra = f" --critic {critic} --rows {' '.join(a['rows'])}" if critic != "convmaac" else ""
        if "torch_threads" in a:  # runs before the switch ran at torch's default, 2 threads here
            extra += f" --torch-threads {a['torch_threads']}"
        if "seconds" in a and {"simulator", "vector_view"} & set(a["rows"]):
            extra += f" --seconds {a['seconds']:g} --rows {' '.join(a['rows'])}"
        out += [
            f"**{path.name}** (`benchmarks/vector_sampling.py --iterations {a['iterations']} --batch {a['batch']} "
            f"--num-envs {a['num_envs']} --minibatch {a['minibatch']}{extra}`)",
            "",
            "| path | env steps sampled and trained / s |",
            "|---|---|",
        ]
        out += [
            f"| {k}{' (stepped with random actions, no policy)' if k in ('simulator', 'vector_view') else ''} | {v:.1f} |"
            for k, v in d["env_steps_per_s"].items()
        ]
        out += ["", "| ratio | value |", "|---|---|"] + [f"| {k} | {v:.2f}x |" for k, v in d["ratios"].items()] + [""]
    for path in sorted(DATA.glob("scaling_run*.json")):
        d = json.loads(path.read_text())
        a = d["args"]
        out += [
            f"**{path.name}** (`benchmarks/vector_scaling.py --sizes {' '.join(map(str, a['sizes']))} "
            f"--iterations {a['iterations']} --batch {a['batch']} --num-envs {a['num_envs']}`)",
            "",
            "| N | env steps / s | asset-steps / s | us per asset-step | vs smallest | peak RSS (MB) |",
            "|---|---|---|---|---|---|",
        ]
        out += [
            f"| {r['num_assets']} | {r['env_steps_per_s']:.1f} | {r['asset_steps_per_s']:.0f} | "
            f"{r['us_per_asset_step']:.1f} | {r['cost_ratio_to_smallest']:.2f}x | {r['peak_rss_mb']:.0f} |"
            for r in d["rows"]
        ]
        out.append("")
    for agreement in sorted(DATA.glob("agreement*.json")):
        data = json.loads(agreement.read_text())
        trials = data["trials"]
        config = data.get("config", "tune_configs/maintenance/sampler_agreement.yaml")  # the first had none
        ending = {
            "bootstrap": "the vector sampler bootstrapped the last step at the time limit (before f2a783a)",
            "terminated": "the vector sampler's episodes end terminated at the time limit, as the per-agent view's",
        }[data.get("vector_time_limit", "bootstrap")]
        out += [
            f"**{agreement.name}** (`coopmarl tune {config}`, final iteration; {ending})",
            "",
            "| sampler | seed | availability | maintenance frequency | wall-clock (s) |",
            "|---|---|---|---|---|",
        ]
        for t in sorted(trials, key=lambda t: (t["sampler"], t["seed"])):
            out.append(
                f"| {t['sampler']} | {t['seed']} | {t['availability']:.4f} | {t['maintenance_frequency']:.3f} | "
                f"{t['time_total_s']:.0f} |"
            )
        out += [
            "",
            f"Greedy evaluation of each trial's last checkpoint (`coopmarl evaluate --episodes "
            f"{EVAL_EPISODES} --seed 1000`, the same episodes for every trial):",
            "",
            "| sampler | seed | availability | maintenance frequency |",
            "|---|---|---|---|",
        ]
        for t in sorted(trials, key=lambda t: (t["sampler"], t["seed"])):
            m = t["greedy_eval"]["metrics"]
            out.append(
                f"| {t['sampler']} | {t['seed']} | {m['availability']['mean']:.4f} | "
                f"{m['maintenance_frequency']['mean']:.3f} |"
            )
        prev = trials[0]["greedy_eval"]["preventive"]
        out.append(
            f"| preventive (same episodes) | | {prev['availability']['mean']:.4f} | "
            f"{prev['maintenance_frequency']['mean']:.3f} |"
        )
        out += [
            "",
            "| sampler | greedy availability, mean ± std over seeds | greedy maintenance frequency | "
            "training-time availability (last iteration) | wall-clock per trial (s) |",
            "|---|---|---|---|---|",
        ]
        for sampler in ("rllib", "vector"):
            group = [t for t in trials if t["sampler"] == sampler]
            ga = _mean_std([t["greedy_eval"]["metrics"]["availability"]["mean"] for t in group])
            gm = _mean_std([t["greedy_eval"]["metrics"]["maintenance_frequency"]["mean"] for t in group])
            av, wc = (_mean_std([t[k] for t in group]) for k in ("availability", "time_total_s"))
            out.append(
                f"| {sampler} | {ga[0]:.4f} ± {ga[1]:.4f} | {gm[0]:.3f} ± {gm[1]:.3f} | "
                f"{av[0]:.4f} ± {av[1]:.4f} | {wc[0]:.0f} |"
            )
        out.append("")
    out += _warehouse_tables()
    return "\n".join(out).rstrip() + "\n"


def _run_table(path: Path, d: dict, columns: list[str]) -> list[str]:
    """A benchmark run's table up to its rows: the line naming file, command, load (and the code it ran where
    recorded), then the column header."""
    code = f"; code: {d['code']}" if d.get("code") else ""
    return [
        f"**{path.name}** (`{d['command']}`; load average {d['load_at_start']:.2f} at the start, "
        f"{d['load_at_end']:.2f} at the end){code}",
        "",
        "| " + " | ".join(columns) + " |",
        "|" + "---|" * len(columns),
    ]


def _warehouse_tables() -> list[str]:
    out: list[str] = []
    for path in sorted(DATA.glob("warehouse_run*.json")):
        d = json.loads(path.read_text())
        rows = d["rows"]
        columns = ["row", "warehouse steps / s", "env steps / s", "s per training iteration"]
        shares = any("policy_share" in row for row in rows.values())
        out += _run_table(path, d, columns + (["random policy's share of the time"] if shares else []))
        for key, row in rows.items():
            env = row.get("env_steps_per_s")
            per_it = row.get("seconds_per_iteration")
            share = row.get("policy_share")
            line = (
                f"| {key} | {row['warehouse_steps_per_s']:.1f} | {'' if env is None else f'{env:.1f}'} | "
                f"{'' if per_it is None else f'{per_it:.1f}'} |"
            )
            if shares:
                line += f" {'' if share is None else f'{share:.0%}'} |"
            out.append(line)
        out += ["", "| ratio | value |", "|---|---|"] + [f"| {k} | {v:.2f}x |" for k, v in d["ratios"].items()] + [""]
    for path in sorted(DATA.glob("minibatches_run*.json")):
        d = json.loads(path.read_text())
        columns = ["config", "rows per module", "minibatch, epochs", "minibatches", "RLlib s per pass"]
        out += _run_table(path, d, [*columns, "ours s per pass", "RLlib / ours"])
        for r in d["rows"]:
            rows = ", ".join(f"{k} {v}" for k, v in r["module_rows"].items())
            cfg = r["config"] + "".join(f" {o}" for o in r["overrides"])
            out.append(
                f"| `{cfg}` | {rows} | {r['minibatch_size']}, {r['num_epochs']} | {r['minibatches_per_pass']} | "
                f"{r['rllib_s_per_pass']:.3f} | {r['indexed_s_per_pass']:.3f} | {r['ratio_rllib_over_indexed']:.2f}x |"
            )
        out.append("")
    for path in sorted(DATA.glob("remote_*_run*.json")):
        d = json.loads(path.read_text())
        columns = ["remote runners", "env steps / s", "s per iteration", "sampling (s)", "learner update (s)"]
        out += _run_table(path, d, [*columns, "weight sync (s)"])
        for r in d["rows"]:
            t = r["timers_s"]
            out.append(
                f"| {r['runners']} | {r['env_steps_per_s']:.1f} | {r['seconds_per_iteration']:.3f} | "
                f"{t['env_runner_sampling_timer']:.3f} | {t['learner_update_timer']:.3f} | {t['synch_weights']:.3f} |"
            )
        if "ratio_2_over_1" in d:
            out += ["", f"2 runners / 1 runner: {d['ratio_2_over_1']:.2f}x env steps per second"]
        out.append("")
    path = DATA / "warehouse_agreement.json"
    if path.is_file():
        trials = sorted(json.loads(path.read_text())["trials"], key=lambda t: (t["sampler"], t["seed"]))
        out += [
            "**warehouse_agreement.json** (`coopmarl tune tune_configs/warehouse/sampler_agreement.yaml`; "
            f"evaluation: `coopmarl evaluate CKPT --episodes {WAREHOUSE_EVAL_EPISODES} --seed 1000 --explore`)",
            "",
            "| sampler | seed | iterations | picker pick rate, last iteration (training) | "
            "picker pick rate, evaluation | completed | wall-clock (s) |",
            "|---|---|---|---|---|---|---|",
        ]
        for t in trials:
            m = t["evaluation"]["metrics"]
            out.append(
                f"| {t['sampler']} | {t['seed']} | {t['iterations']} | {t['picker_pick_rate_curve'][-1]:.1f} | "
                f"{m['picker_pick_rate']['mean']:.1f} | {m['completed']['mean']:.2f} | {t['time_total_s']:.0f} |"
            )
        base = trials[0]["evaluation"]["baselines"]
        for name in ("fm", "pdm", "random"):
            if name in base:
                out.append(f"| {name} (same episodes) | | | | {base[name]['picker_pick_rate']['mean']:.1f} | | |")
        out += [
            "",
            "| sampler | evaluation pick rate, mean ± std over seeds | last training iteration | wall-clock per trial (s) |",
            "|---|---|---|---|",
        ]
        for sampler in ("rllib", "vector"):
            group = [t for t in trials if t["sampler"] == sampler]
            ev = _mean_std([t["evaluation"]["metrics"]["picker_pick_rate"]["mean"] for t in group])
            tr_ = _mean_std([t["picker_pick_rate_curve"][-1] for t in group])
            wc = _mean_std([t["time_total_s"] for t in group])
            out.append(f"| {sampler} | {ev[0]:.1f} ± {ev[1]:.1f} | {tr_[0]:.1f} ± {tr_[1]:.1f} | {wc[0]:.0f} |")
        out.append("")
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true")
    parser.add_argument("--collect", metavar="EXPERIMENT_DIR")
    parser.add_argument(
        "--tag", default="", help="with --collect: appended to the file name, e.g. _terminated (see collect)"
    )
    parser.add_argument("--collect-warehouse", metavar="EXPERIMENT_DIR")
    args = parser.parse_args()
    if args.collect:
        collect(Path(args.collect), args.tag)
    if args.collect_warehouse:
        collect_warehouse(Path(args.collect_warehouse))
    return rewrite_between(DOC, BEGIN, END, tables(), args.check, f"run scripts/{Path(__file__).name}")


if __name__ == "__main__":
    raise SystemExit(main())
