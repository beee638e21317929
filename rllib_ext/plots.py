"""``coopmarl plot EXPERIMENT_DIR``: training curves of the domain metrics and a table against the heuristics.

Trials that differ only in ``training.seed`` form one curve: the mean across
seeds with a 95% band (mean +- t_{0.975, n-1} * std / sqrt(n); no band for
one seed), like thesis Fig. 3.7. Curves are read from each trial's
``result.json``; the heuristics (corrective, preventive) are run on the same
simulator config for ``heuristic_episodes`` seeded episodes and drawn as
dashed lines. The training-time metrics come from the exploring (sampling)
policy; ``coopmarl evaluate`` gives the greedy policy's numbers.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from rllib_ext import domains
from rllib_ext import experiment as exp_mod
from rllib_ext.lifecycle import Trial, load_trials, metric_value

# two-sided 95% Student-t quantiles for n-1 = 1..10 degrees of freedom (1.96 beyond)
_T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228}


def t975(dof: int) -> float:
    """The two-sided 95 % Student-t quantile for ``dof`` degrees of freedom (1.96 beyond 10)."""
    return _T975.get(dof, 1.96)


def group_label(trial: Trial) -> str:
    rest = {k: v for k, v in trial.grid.items() if k != "training.seed"}
    return ", ".join(f"{k}={v}" for k, v in sorted(rest.items())) or "all trials"


def curves(trials: list[Trial], key: str) -> dict[str, dict[str, np.ndarray]]:
    """label -> {"iteration", "mean", "low", "high", "n"} across the seeds of each group."""
    groups: dict[str, list[Trial]] = {}
    for t in trials:
        groups.setdefault(group_label(t), []).append(t)
    out = {}
    for label, members in groups.items():
        series = []
        for t in members:
            by_iter = {int(r["training_iteration"]): metric_value(r, key) for r in t.rows if "training_iteration" in r}
            series.append(by_iter)
        iters = sorted(set().union(*series)) if series else []
        values = np.array([[s.get(i, math.nan) for i in iters] for s in series], dtype=float)
        with np.errstate(all="ignore"):
            n = np.sum(~np.isnan(values), axis=0)
            mean = np.nanmean(values, axis=0) if len(iters) else np.array([])
            std = np.nanstd(values, axis=0, ddof=1) if len(series) > 1 else np.zeros_like(mean)
        t = np.array([t975(int(k) - 1) if k > 1 else 0.0 for k in n])
        half = np.where(n > 1, t * std / np.sqrt(np.maximum(n, 1)), 0.0)
        out[label] = {"iteration": np.array(iters), "mean": mean, "low": mean - half, "high": mean + half, "n": n}
    return out


def panels(trial: Trial) -> tuple[tuple[str, str, str], ...]:
    """(result key, panel title, metric name) of the trial's domain (:attr:`Domain.plot_panels`)."""
    env = (trial.raw.get("env") or {}).get("name")
    return domains.get_domain(env).plot_panels


def heuristic_metrics(trial: Trial, episodes: int, seed: int = 0) -> dict[str, dict[str, float]]:
    """Heuristic name -> metric -> mean, on the trial's simulator config (the domain's ``plot_heuristics``)."""
    experiment = exp_mod.validate(trial.resolved_raw())
    domain = domains.get_domain(experiment.env.name)
    if not domain.plot_heuristics:
        return {}
    return domain.hook("plot_heuristics")(experiment, episodes, seed)


def comparison_table(
    trials: list[Trial], heuristics: dict[str, dict[str, float]], panel_spec: tuple[tuple[str, str, str], ...]
) -> list[dict[str, Any]]:
    """Rows ``{"policy", "seeds", metric: (mean, std)}``: final iteration per group, then the heuristics."""
    rows = []
    for label in dict.fromkeys(group_label(t) for t in trials):
        members = [t for t in trials if group_label(t) == label]
        row: dict[str, Any] = {"policy": f"learned ({label})", "seeds": len(members)}
        for key, _, name in panel_spec:
            vals = np.array([metric_value(t.final(), key) for t in members], dtype=float)
            vals = vals[~np.isnan(vals)]
            row[name] = (float(vals.mean()), float(vals.std())) if len(vals) else (math.nan, math.nan)
        rows.append(row)
    for name, metrics in heuristics.items():
        rows.append({"policy": name, "seeds": 1, **{m: (metrics.get(m, math.nan), 0.0) for _, _, m in panel_spec}})
    return rows


def markdown(rows: list[dict[str, Any]]) -> str:
    names = [k for k in (rows[0] if rows else {}) if k not in ("policy", "seeds")]
    lines = [
        "| policy | seeds | " + " | ".join(n.replace("_", " ") for n in names) + " |",
        "|---|---|" + "---|" * len(names),
    ]
    for r in rows:
        cells = [f"{r[m][0]:.4f} ± {r[m][1]:.4f}" for m in names]
        lines.append(f"| {r['policy']} | {r['seeds']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_experiment(exp_dir: str | Path, out_png: str | Path, heuristic_episodes: int = 20) -> dict[str, Any]:
    """Write the curves PNG and ``<out>.md`` (the table); returns ``{"figure", "table", "rows"}``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    trials = load_trials(exp_dir)
    panel_spec = panels(trials[0])
    heuristics = heuristic_metrics(trials[0], heuristic_episodes) if heuristic_episodes > 0 else {}
    fig, axes = plt.subplots(1, len(panel_spec), figsize=(5 * len(panel_spec), 3.8), squeeze=False)
    axes = axes[0]
    for ax, (key, title, name) in zip(axes, panel_spec):
        for label, c in curves(trials, key).items():
            (line,) = ax.plot(c["iteration"], c["mean"], label=f"{label} (n={int(c['n'].max()) if len(c['n']) else 0})")
            ax.fill_between(c["iteration"], c["low"], c["high"], color=line.get_color(), alpha=0.25, linewidth=0)
        for h, style in zip(heuristics, ("--", ":")):
            if name not in heuristics[h]:
                continue
            ax.axhline(heuristics[h][name], color="black", linestyle=style, linewidth=1, label=h)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("training iteration")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{Path(exp_dir).name}: mean and 95% band across seeds", fontsize=10)
    fig.tight_layout()
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    rows = comparison_table(trials, heuristics, panel_spec)
    table = out.with_suffix(".md")
    table.write_text(markdown(rows) + "\n")
    return {"figure": str(out), "table": str(table), "rows": rows}
