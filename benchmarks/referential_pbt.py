"""Issue 21: population-based training of the Eccles entropy terms against the hand schedule (thesis Fig. 5.11).

The referential game on the 8x8 digits, |M| = 20, 200 iterations (208 epochs) per trial, the tuned
learner of docs/results/referential.md. Five sweeps, each one ``coopmarl tune`` run:

* ``constant``: lambda = 32 fixed (Eccles et al.), seeds 0-2 (``eccles_digits.yaml``);
* ``schedules``: the thesis's linear decay lambda(t) = 32 max(1 - t/c, 0), c in {100, 120, 150}
  epochs, seeds 0-2 (``eccles_digits_schedules.yaml``); c = 120 keeps the author's ratio (300 of
  500) and is "the hand schedule", the c with the best mean final *validation* accuracy is "our
  tuned schedule";
* ``pbt0``-``pbt2``: PBT over lambda, beta (the per-sample entropy target weight) and the listener's
  entropy bonus, a population of 4 (seeds 4k..4k+3, search seed k), every 20 iterations the bottom
  quarter by validation accuracy copies a top-quarter trial (``eccles_digits_pbt.yaml``);

and ``replay``: ``coopmarl replay`` of pbt0's best trial (Tune's PBT replay of its schedule).

    .venv/bin/python benchmarks/referential_pbt.py run --work DIR       # every sweep not yet finished, then the replay
    .venv/bin/python benchmarks/referential_pbt.py collect --work DIR   # raw rows -> docs/results/referential_pbt/*.json
    .venv/bin/python benchmarks/referential_pbt.py report [--check]

``collect`` keeps every reported row of every trial (a PBT trial's rows before an exploit too, in the
order Tune wrote them) and every exploit of every PBT log; ``report`` rewrites the tables of
docs/results/referential_pbt.md and its figure from those files (``--check``: exit 1 when the page
disagrees, used by tests/test_regenerate_results.py). Choices are made on validation accuracy only.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from results_page import rewrite_between
from sweeps import coopmarl, log, run_sweeps

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "results" / "referential_pbt"
DOC = ROOT / "docs" / "results" / "referential_pbt.md"
FIGURE = DATA / "schedules.png"
BEGIN, END = "<!-- tables:begin -->", "<!-- tables:end -->"
CONFIGS = ROOT / "tune_configs" / "referential"
HAND_C = 120  # epochs: the author's 300 of 500, at our 200 iterations
GRID = "tune.grid={{env.config.num_messages: [20], training.seed: [{seeds}]}}"
SWEEPS: dict[str, tuple[str, list[str]]] = {
    "constant": ("eccles_digits.yaml", ["--set", GRID.format(seeds="0, 1, 2")]),
    "schedules": ("eccles_digits_schedules.yaml", []),
    **{
        f"pbt{k}": (
            "eccles_digits_pbt.yaml",
            ["--set", GRID.format(seeds=", ".join(str(4 * k + i) for i in range(4))), "--set", f"tune.search.seed={k}"],
        )
        for k in range(3)
    },
}
# pbt0's command again, after restores became exact and the PBT log's switch steps correct
# (rllib_ext/referential/algorithm.py, rllib_ext/tuning.py): its best trial is replayed as
# ``replay_exact``. Not pooled with pbt0-pbt2 (the same seeds as pbt0, other code).
EXACT = "pbt0_exact"
SWEEPS[EXACT] = SWEEPS["pbt0"]
REPLAYED = "pbt0"
SCHEDULE_FORMATS = (("lambda", ".1f"), ("beta", ".2f"), ("listener", ".3f"))
COMM_KEYS = (
    "epoch",
    "train_reward",
    "train_accuracy",
    "validation_accuracy",
    "test_accuracy",
    "effective_cardinality",
    "mutual_information",
    "entropy_weight",
)
MUTABLE = ("algorithm.entropy_weight", "algorithm.entropy_target_weight", "algorithm.listener_entropy_coeff")
SHORT = {
    "algorithm.entropy_weight": "lambda",
    "algorithm.entropy_target_weight": "beta",
    "algorithm.listener_entropy_coeff": "listener",
}


# ----------------------------------------------------------------------------------------------- run
def run(work: Path) -> int:
    """Each sweep not yet finished (``<name>.done`` beside it), resumed when its directory exists,
    then the replay of each replayed sweep's best trial."""
    rc = run_sweeps(work, {n: (CONFIGS / c, sets) for n, (c, sets) in SWEEPS.items()}, "referential_pbt")
    if rc != 0:
        return rc
    for name, sweep in (("replay", REPLAYED), ("replay_exact", EXACT)):
        if (work / f"{name}.done").exists():
            continue
        rc, took = coopmarl("replay", str(work / "res" / sweep), "--trial", "best", "--out", str(work / name), "--json")
        log(work, name, rc, took)
        if rc != 0:
            return rc
        (work / f"{name}.done").touch()
    return 0


def _wall_clock(work: Path) -> list[str]:
    """``log.txt`` lines, ``name: rc R, N s, load ...``; a log of start/end stamps
    (``== name start EPOCH load A B C`` / ``== name end EPOCH rc R load A B C``) is turned into those."""
    path = work / "log.txt"
    lines = path.read_text().splitlines() if path.exists() else []
    out, starts = [], {}
    for line in lines:
        parts = line.split()
        if parts[:1] == ["=="] and len(parts) >= 4 and parts[2] == "start":
            starts[parts[1]] = (float(parts[3]), " ".join(parts[5:8]))
        elif parts[:1] == ["=="] and len(parts) >= 6 and parts[2] == "end" and parts[1] in starts:
            t0, load0 = starts.pop(parts[1])
            load1 = " ".join(parts[7:10]) if "load" in parts else "?"
            out.append(
                f"{parts[1]}: rc {parts[5]}, {float(parts[3]) - t0:.0f} s, load {load0} at start, {load1} at end"
            )
        elif parts[:1] != ["=="]:
            out.append(line)
    return out


# ------------------------------------------------------------------------------------------- collect
def _default(key: str) -> float:
    """The ``algorithm`` section's default for ``key`` (a config that does not set it trains with it)."""
    from rllib_ext.referential.config import EcclesSection

    return EcclesSection.__dataclass_fields__[key].default


def _trial(trial_dir: Path) -> dict:
    params = json.loads((trial_dir / "params.json").read_text())
    rows = []
    for line in (trial_dir / "result.json").read_text().splitlines():
        r = json.loads(line)
        # the experiment this row was trained under (PBT changes it at an exploit)
        applied = r["config"]["coopmarl_experiment"]
        rows.append(
            {
                "iteration": r["training_iteration"],
                "since_restore": r["iterations_since_restore"],
                "time_total_s": round(r["time_total_s"], 3),
                **{k: r["comm"][k] for k in COMM_KEYS},
                "beta": applied["algorithm"].get("entropy_target_weight", _default("entropy_target_weight")),
                "listener": applied["algorithm"].get("listener_entropy_coeff", _default("listener_entropy_coeff")),
                "seed": applied["training"]["seed"],
            }
        )
    return {
        "dir": trial_dir.name,
        "grid": params["grid"],
        "rows": rows,
    }


def _policy(path: Path) -> list[dict]:
    out = []
    for line in path.read_text().splitlines():
        target, donor, target_it, donor_it, donor_cfg, new_cfg = json.loads(line)
        out.append(
            {
                "trial": target,
                "donor": donor,
                "trial_iteration": target_it,
                "donor_iteration": donor_it,
                "donor_grid": {k: donor_cfg["grid"][k] for k in (*MUTABLE, "training.seed")},
                "new_grid": {k: new_cfg["grid"][k] for k in (*MUTABLE, "training.seed")},
            }
        )
    return out


def collect(work: Path) -> int:
    DATA.mkdir(parents=True, exist_ok=True)
    log = _wall_clock(work)
    for name in SWEEPS:
        exp = work / "res" / name
        if not (work / f"{name}.done").exists():
            print(f"[referential_pbt] {name}: not finished, skipped", file=sys.stderr)
            continue
        trials = sorted((_trial(p.parent) for p in exp.glob("*/result.json")), key=lambda t: t["dir"])
        policies = {p.stem.removeprefix("pbt_policy_"): _policy(p) for p in sorted(exp.glob("pbt_policy_*.txt"))}
        exploits = _policy(exp / "pbt_global.txt") if (exp / "pbt_global.txt").exists() else []
        out = {
            "sweep": name,
            "command": _command(name),
            "wall_clock": [line for line in log if line.startswith(f"{name}:")],
            "trials": trials,
            "policies": policies,
            "exploits": exploits,
        }
        (DATA / f"{name}.json").write_text(json.dumps(out, indent=0) + "\n")
    # replay_stopped: the first replay, which Tune's replay ended at its first checkpoint after a switch
    # (fixed in rllib_ext.tuning.pbt_replay_scheduler); replay: the one after the fix (replay2 in the log)
    for name, replayed, done, tag in (
        ("replay_stopped", REPLAYED, "replay.done", "replay:"),
        ("replay", REPLAYED, "replay2.done", "replay2:"),
        ("replay_exact", EXACT, "replay_exact.done", "replay_exact:"),
    ):
        if (work / done).exists() and (work / name).is_dir():
            rows = sorted((work / name).glob("*/*/result.json"))
            out = {
                "replayed": replayed,
                "command": f"coopmarl replay results/{replayed} --trial best",
                "wall_clock": [line for line in log if line.startswith(tag)],
                "trials": [_trial(p.parent) for p in rows],
            }
            (DATA / f"{name}.json").write_text(json.dumps(out, indent=0) + "\n")
    return 0


def _command(name: str) -> str:
    config, sets = SWEEPS[name]
    quoted = " ".join(f"'{s}'" if " " in s else s for s in sets)
    return f"coopmarl tune tune_configs/referential/{config} {quoted} --set training.name={name}".replace("  ", " ")


# -------------------------------------------------------------------------------------------- report
def _load() -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in sorted(DATA.glob("*.json"))}


def final(trial: dict) -> dict:
    """The trial's last reported row (a PBT trial's last row is at the last iteration of its lineage)."""
    return trial["rows"][-1]


def mean_sd(values: list[float]) -> tuple[float, float]:
    n = len(values)
    m = sum(values) / n
    return m, (math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0)


def best(trials: list[dict]) -> dict:
    """Tune's best trial: the highest last validation accuracy (ties: the first by directory name)."""
    return max(sorted(trials, key=lambda t: t["dir"]), key=lambda t: final(t)["validation_accuracy"])


def groups(raw: dict[str, dict]) -> dict[str, list[dict]]:
    """Variant label -> the trials it is made of."""
    out: dict[str, list[dict]] = {}
    if "constant" in raw:
        out["constant lambda = 32"] = raw["constant"]["trials"]
    if "schedules" in raw:
        for c in sorted({t["grid"]["algorithm.entropy_schedule_epochs"] for t in raw["schedules"]["trials"]}):
            out[f"linear, c = {c}"] = [
                t for t in raw["schedules"]["trials"] if t["grid"]["algorithm.entropy_schedule_epochs"] == c
            ]
    return out


def tuned_c(raw: dict[str, dict]) -> int | None:
    """The schedule length with the best mean final validation accuracy over its seeds."""
    if "schedules" not in raw:
        return None
    by_c = {
        int(label.split("= ")[1]): mean_sd([final(t)["validation_accuracy"] for t in trials])[0]
        for label, trials in groups(raw).items()
        if label.startswith("linear")
    }
    return max(by_c, key=lambda c: (by_c[c], -c))


def _fmt(values: list[float], digits: int = 3) -> str:
    m, sd = mean_sd(values)
    return f"{m:.{digits}f} ± {sd:.{digits}f}"


def _row(label: str, trials: list[dict], epochs: str) -> str:
    f = [final(t) for t in trials]
    per = ", ".join(f"{r['test_accuracy']:.3f}" for r in f)
    return (
        f"| {label} | {len(trials)} | {_fmt([r['test_accuracy'] for r in f])} ({per}) | "
        f"{_fmt([r['validation_accuracy'] for r in f])} | {_fmt([r['effective_cardinality'] for r in f], 1)} | "
        f"{_fmt([r['mutual_information'] for r in f], 2)} | {epochs} |"
    )


def pbt_runs(raw: dict[str, dict]) -> list[str]:
    """The populations pooled in the tables (pbt0-pbt2)."""
    return [k for k in SWEEPS if k.startswith("pbt") and k in raw and k != EXACT]


def main_table(raw: dict[str, dict]) -> str:
    lines = [
        "| variant | runs | final test acc. (per run) | final val. acc. | c(B) | I(M;D) (nats) | epochs trained per result |",
        "|---|---|---|---|---|---|---|",
    ]
    epochs = f"{final(next(iter(groups(raw).values()))[0])['epoch']:.0f}" if groups(raw) else "208"
    chosen = tuned_c(raw)
    for label, trials in groups(raw).items():
        mark = ""
        if label == f"linear, c = {HAND_C}":
            mark += " (the hand schedule)"
        if chosen is not None and label == f"linear, c = {chosen}":
            mark += " (our tuned schedule: best mean val. acc.)"
        lines.append(_row(label + mark, trials, epochs))
    runs = pbt_runs(raw)
    if runs:
        bests = [best(raw[r]["trials"]) for r in runs]
        lines.append(_row("PBT: best trial of each population (by final val. acc.)", bests, f"4 x {epochs}"))
        pop = [t for r in runs for t in raw[r]["trials"]]
        lines.append(_row("PBT: every trial of the populations", pop, f"4 x {epochs}"))
    return "\n".join(lines) + "\n"


def trial_table(raw: dict[str, dict]) -> str:
    lines = [
        "| sweep | trial | initial seed -> final seed | exploits in its lineage | final val. acc. | final test acc. | c(B) | I(M;D) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in ("constant", "schedules", *pbt_runs(raw), EXACT):
        if name not in raw:
            continue
        for t in raw[name]["trials"]:
            f = final(t)
            tid = t["dir"].split("_")[2]
            label = tid
            if name == "schedules":
                label += f" (c = {t['grid']['algorithm.entropy_schedule_epochs']})"
            if name.startswith("pbt") and t is best(raw[name]["trials"]):
                label += " **best**"
            lineage = lineage_of(raw[name], t)
            seed0 = t["grid"]["training.seed"] if t["rows"][0]["seed"] is None else t["rows"][0]["seed"]
            seed1 = seed0 if f["seed"] is None else f["seed"]
            lines.append(
                f"| {name} | {label} | {seed0} -> {seed1} | {len(lineage)} | {f['validation_accuracy']:.3f} | "
                f"{f['test_accuracy']:.3f} | {f['effective_cardinality']:.0f} | {f['mutual_information']:.2f} |"
            )
    return "\n".join(lines) + "\n"


def restored_steps(raw_sweep: dict) -> dict[tuple[str, int, str], int]:
    """(recipient tag, its logged iteration, donor tag) -> the iteration its donor's weights were from,
    read from the recipients' rows (:func:`rllib_ext.tuning.match_restores`). Tune 2.60 logged the
    donor's latest iteration instead, which differs when the donor trained on past its checkpoint;
    the logs of ``pbt0_exact`` (after the fix) already hold the checkpoint's."""
    from rllib_ext.tuning import match_restores

    rows = {
        int(t["dir"].split("_")[3]): [(r["iteration"], r["since_restore"]) for r in t["rows"]]
        for t in raw_sweep["trials"]
    }
    return match_restores([(e["trial"], e["donor"], e["trial_iteration"]) for e in raw_sweep["exploits"]], rows)


def switch_step(restored: dict[tuple[str, int, str], int], step: dict) -> int:
    """The iteration after which ``step``'s new config trained (the donor checkpoint's iteration; the
    logged one where the rows do not say)."""
    return restored.get((step["trial"], step["trial_iteration"], step["donor"]), step["donor_iteration"])


def schedule(
    trial: dict, lineage: list[dict], iterations: int, raw_sweep: dict | None = None
) -> dict[str, list[float]]:
    """Each mutable key per iteration 1..iterations along the trial's lineage (the first logged donor
    config until the first exploit's switch step, then each new config); switch steps are the donors'
    checkpointed iterations (:func:`switch_step`) when ``raw_sweep`` is given, else the logged ones."""
    if not lineage:
        start = {k: trial["grid"][k] for k in MUTABLE}
        return {SHORT[k]: [start[k]] * iterations for k in MUTABLE}
    restored = restored_steps(raw_sweep) if raw_sweep else {}
    steps = [switch_step(restored, e) for e in lineage]
    out: dict[str, list[float]] = {SHORT[k]: [] for k in MUTABLE}
    for it in range(1, iterations + 1):
        cfg = lineage[0]["donor_grid"]
        for at, step in zip(steps, lineage):
            if it > at:
                cfg = step["new_grid"]
        for k in MUTABLE:
            out[SHORT[k]].append(cfg[k])
    return out


def lineage_of(raw_sweep: dict, trial: dict) -> list[dict]:
    tag = "_".join(trial["dir"].split("_")[1:3])
    return raw_sweep["policies"].get(tag, [])


def schedule_table(raw: dict[str, dict]) -> str:
    runs = pbt_runs(raw)
    if not runs:
        return ""
    marks = (1, 50, 100, 150, 200)
    lines = [
        "| population | best trial | config switches after iteration (Tune's logged step where it differs) | lambda at iteration "
        + " / ".join(map(str, marks))
        + " | beta | listener bonus |",
        "|---|---|---|---|---|---|",
    ]
    for r in [*runs, *([EXACT] if EXACT in raw else [])]:
        t = best(raw[r]["trials"])
        lin = lineage_of(raw[r], t)
        s = schedule(t, lin, len({row["iteration"] for row in t["rows"]}) or 200, raw[r])
        n = len(s["lambda"])
        pick = [m for m in marks if m <= n]
        cells = [" / ".join(f"{s[key][m - 1]:{fmt}}" for m in pick) for key, fmt in SCHEDULE_FORMATS]
        restored = restored_steps(raw[r])
        steps = []
        for e in lin:
            at = switch_step(restored, e)
            steps.append(str(at) if at == e["donor_iteration"] else f"{at} ({e['donor_iteration']})")
        lines.append(f"| {r} | {t['dir'].split('_')[2]} | {', '.join(steps) or 'none'} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def replay_table(raw: dict[str, dict]) -> str:
    if "replay" not in raw or REPLAYED not in raw:
        return ""
    orig = final(best(raw[REPLAYED]["trials"]))
    rep = final(raw["replay"]["trials"][0])
    diff = rep["validation_accuracy"] - orig["validation_accuracy"]
    lines = [
        "| | final val. acc. | final test acc. | c(B) |",
        "|---|---|---|---|",
        f"| {REPLAYED} best trial (original) | {orig['validation_accuracy']:.3f} | {orig['test_accuracy']:.3f} | "
        f"{orig['effective_cardinality']:.0f} |",
        f"| its replay (`coopmarl replay`) | {rep['validation_accuracy']:.3f} | {rep['test_accuracy']:.3f} | "
        f"{rep['effective_cardinality']:.0f} |",
        "",
        f"Difference in final validation accuracy (replay - original): {diff:+.3f}. Seed noise, the standard "
        "deviation of the final validation accuracy over seeds 0-2 of one fixed config:",
        "",
    ]
    for label, trials in groups(raw).items():
        sd = mean_sd([final(t)["validation_accuracy"] for t in trials])[1]
        if sd > 0:
            lines.append(f"* {label}: {sd:.3f} (|difference| = {abs(diff) / sd:.1f} of it)")
    return "\n".join(lines) + "\n"


def twins(replay_rows: list[dict], population: list[dict]) -> int:
    """Replay rows equal, on every metric of :data:`TWIN_KEYS`, to a row of the same iteration in the population."""
    seen = {(r["iteration"], *(r[k] for k in TWIN_KEYS)) for t in population for r in t["rows"]}
    return sum((r["iteration"], *(r[k] for k in TWIN_KEYS)) in seen for r in replay_rows)


TWIN_KEYS = ("train_reward", "validation_accuracy", "test_accuracy", "effective_cardinality", "mutual_information")


def exact_replay_table(raw: dict[str, dict]) -> str:
    if "replay_exact" not in raw or EXACT not in raw:
        return ""
    target = best(raw[EXACT]["trials"])
    orig, rows = final(target), raw["replay_exact"]["trials"][0]["rows"]
    rep = rows[-1]
    lines = [
        "| | final val. acc. | final test acc. | c(B) | I(M;D) | train reward |",
        "|---|---|---|---|---|---|",
        f"| {EXACT} best trial (original) | {orig['validation_accuracy']:.3f} | {orig['test_accuracy']:.3f} | "
        f"{orig['effective_cardinality']:.0f} | {orig['mutual_information']:.4f} | {orig['train_reward']:.6f} |",
        f"| its replay (`coopmarl replay`) | {rep['validation_accuracy']:.3f} | {rep['test_accuracy']:.3f} | "
        f"{rep['effective_cardinality']:.0f} | {rep['mutual_information']:.4f} | {rep['train_reward']:.6f} |",
        "",
        f"Final row identical on {', '.join(TWIN_KEYS)}: {all(rep[k] == orig[k] for k in TWIN_KEYS)}. "
        f"Replay rows equal on all of them to a row of the same iteration in the original population: "
        f"{twins(rows, raw[EXACT]['trials'])} of {len(rows)}.",
    ]
    return "\n".join(lines) + "\n"


def figure(raw: dict[str, dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(19, 4.2))
    ax_l, ax_b, ax_e, ax_s = axes
    chosen = tuned_c(raw)
    for label, trials in groups(raw).items():
        rows = trials[0]["rows"]
        style = "--" if "constant" in label else "-"
        width = 2.5 if (f"= {HAND_C}" in label or (chosen and f"= {chosen}" in label)) else 1.2
        ax_l.plot([r["epoch"] for r in rows], [r["entropy_weight"] for r in rows], style, lw=width, label=label)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, r in enumerate(pbt_runs(raw)):
        t = best(raw[r]["trials"])
        rows = t["rows"]
        per_it = rows[-1]["epoch"] / rows[-1]["iteration"]
        s = schedule(t, lineage_of(raw[r], t), rows[-1]["iteration"], raw[r])
        x = [per_it * (k + 1) for k in range(len(s["lambda"]))]
        c = colours[(4 + i) % len(colours)]
        ax_l.step(x, s["lambda"], where="post", color=c, lw=2, label=f"PBT {r} best trial")
        ax_b.step(x, s["beta"], where="post", color=c, lw=2, label=f"PBT {r}")
        ax_e.step(x, s["listener"], where="post", color=c, lw=2, label=f"PBT {r}")
    ax_b.axhline(0.3, color="k", ls="--", lw=1, label="hand / constant (0.3)")
    ax_e.axhline(0.2, color="k", ls="--", lw=1, label="hand / constant (0.2)")
    ax_l.set(title="positive-signalling weight lambda(t)", xlabel="epoch", ylabel="lambda")
    ax_b.set(title="entropy-target weight beta(t)", xlabel="epoch")
    ax_e.set(title="listener entropy bonus", xlabel="epoch", yscale="log")
    for label, trials in groups(raw).items():
        f = [final(t) for t in trials]
        ax_s.scatter(
            [r["effective_cardinality"] for r in f], [r["test_accuracy"] for r in f], label=label, marker="o", s=30
        )
    for i, r in enumerate(pbt_runs(raw)):
        f = [final(t) for t in raw[r]["trials"]]
        ax_s.scatter(
            [x["effective_cardinality"] for x in f],
            [x["test_accuracy"] for x in f],
            color=colours[(4 + i) % len(colours)],
            marker="^",
            s=30,
            label=f"PBT {r} (every trial)",
        )
    ax_s.set(title="final test accuracy against c(B)", xlabel="effective cardinality c(B)", ylabel="test accuracy")
    for ax in axes:
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def tables(raw: dict[str, dict]) -> str:
    parts = [
        "### Final results (208 epochs; mean ± standard deviation over runs)\n\n",
        main_table(raw),
        "\n### Every trial\n\n",
        trial_table(raw),
    ]
    if pbt_runs(raw):
        parts += ["\n### The schedules PBT found (best trial of each population)\n\n", schedule_table(raw)]
    if "replay" in raw:
        parts += ["\n### Replay of the best PBT trial (before restores were exact)\n\n", replay_table(raw)]
    if "replay_exact" in raw:
        parts += [f"\n### Replay of {EXACT}'s best trial (exact restores)\n\n", exact_replay_table(raw)]
    if "replay_stopped" in raw:
        stopped = final(raw["replay_stopped"]["trials"][0])
        parts += [
            f"\nA first replay stopped at iteration {stopped['iteration']} of 200 (no error, TERMINATED): "
            "Tune's replay ends a trial at its first periodic checkpoint after a config switch; fixed in "
            "`rllib_ext.tuning.pbt_replay_scheduler` and rerun. Its rows are `replay_stopped.json`.\n"
        ]
    walls = [line for r in raw.values() for line in r.get("wall_clock", [])]
    if walls:
        parts += ["\n### Wall-clock (2 cores, `log.txt` of the run)\n\n", "\n".join(f"* {w}" for w in walls) + "\n"]
    return "".join(parts)


def report(check: bool) -> int:
    raw = _load()
    rc = rewrite_between(DOC, BEGIN, END, tables(raw), check, "run benchmarks/referential_pbt.py report")
    if not check:
        figure(raw, FIGURE)
    return rc


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, text in (("run", "run every unfinished sweep, then the replay"), ("collect", "raw rows -> JSON")):
        p = sub.add_parser(name, help=text)
        p.add_argument("--work", type=Path, required=True, help="working directory (experiments under res/)")
    p = sub.add_parser("report", help="rewrite the tables and the figure from the committed JSON")
    p.add_argument("--check", action="store_true", help="exit 1 if the page disagrees with the raw data")
    args = parser.parse_args()
    if args.command == "run":
        return run(args.work)
    if args.command == "collect":
        return collect(args.work)
    return report(args.check)


if __name__ == "__main__":
    sys.exit(main())
