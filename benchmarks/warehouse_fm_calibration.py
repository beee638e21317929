"""Follow-Me calibration: which reading of thesis 4.3.2's FM reproduces its Table 4.1 row?

Usage::

    nice -n 19 .venv/bin/python benchmarks/warehouse_fm_calibration.py --episodes 50 \
        [--config tune_configs/warehouse/thesis.yaml] [--pick-seconds 15 5 0] \
        [--out docs/results/warehouse/fm_calibration.json]

For every pick time in ``--pick-seconds`` (15 s is the preset's calibration; 5 s is one
step; 0 is the thesis's "instantaneous" loading) it plays today's FM, the ``FollowMe``
variants of :data:`VARIANTS` (constructor options of ``envs.warehouse.heuristics.FollowMe``)
and today's PDM on the same episodes (``episode_seeds(seed, N)``), and prints

* the Table 4.1 columns (mean ± 95% CI) beside the thesis's FM and PDM rows, the FM / PDM
  picker pick-rate ratio against the PDM of the same pick time (thesis 1.387) and the
  largest relative deviation of the six columns from the thesis's FM row;
* each worker class's time budget: moving, the step of a pick or delivery ("act"), held
  after it ("hold", ``pick_seconds``), and idle as the core counts it, split into waiting
  at a location where a pick is due (for the partner to come) and other idle, with two other
  idle definitions: idle + hold (only the pick step itself is work) and whole idle steps
  only (the rest of an arrival step is not idle).

The thesis's rows imply (distances at full scale = 3 x simulated metres, 1.66 m/s, 50 lines
per picker): FM picker 325 s moving, 582 s idle, 235 s neither in 1142 s; PDM picker 222 s
moving, 1085 s idle, 277 s neither in 1584 s.

Per-episode metrics go to ``--out`` as JSON: one entry per (pick time, policy) in ``runs``, with
``per_episode`` = {metric: [one value per episode, in ``episode_seeds`` order]}.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time

import numpy as np
import yaml

from envs.common.config import from_mapping
from envs.common.stats import episode_seeds
from envs.warehouse import WarehouseConfig, WarehouseCore
from envs.warehouse.heuristics import FollowMe, PickDontMove

COLUMNS = ("agv_distance_m", "agv_idle_s", "agv_pick_rate", "picker_distance_m", "picker_idle_s", "picker_pick_rate")
THESIS = {  # Table 4.1, mean ± 95% CI, columns as COLUMNS
    "PDM": ((1529, 4), (1028.55, 7.11), (56.80, 0.21), (1104, 5), (1084.53, 7.36), (113.61, 0.42)),
    "FM": ((1970, 5), (514.13, 2.33), (78.78, 0.25), (1620, 6), (582.49, 2.40), (157.57, 0.49)),
}
THESIS_RATIO = 157.57 / 113.61
#: FollowMe variants (label -> constructor options); each is one reading of thesis 4.3.2, chosen
#: before measuring. The two combinations pair AGVs that trail the picker (the literal "follow")
#: with the other two literal readings (concatenated orders appended to the route; one AGV at a time).
VARIANTS = {
    "FM": {},
    "FM follow=position": {"follow": "position"},
    "FM wait=convoy": {"wait": "convoy"},
    "FM wait=wave": {"wait": "wave"},
    "FM serve=one": {"serve": "one"},
    "FM assign=least_loaded": {"assign": "least_loaded"},
    "FM assign=nearest": {"assign": "nearest"},
    "FM replan=append": {"replan": "append"},
    "FM follow=position replan=append": {"follow": "position", "replan": "append"},
    "FM follow=position serve=one": {"follow": "position", "serve": "one"},
}
#: Time-budget parts per worker class, seconds per worker (summing to the episode time).
BUDGET = ("move_s", "act_s", "hold_s", "wait_s", "other_idle_s")


def rounded(obj):
    """``obj`` with floats rounded to 4 decimals (keeps the JSON small)."""
    if isinstance(obj, float):
        return round(obj, 4)
    if isinstance(obj, dict):
        return {k: rounded(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [rounded(v) for v in obj]
    return obj


def ci95(values: np.ndarray) -> float:
    return 1.96 * float(np.std(values, ddof=1)) / math.sqrt(len(values)) if len(values) > 1 else float("nan")


def play(core: WarehouseCore, policy, seed: int) -> dict[str, float]:
    """One episode with ``policy``; ``core.metrics()`` plus each worker class's time budget."""
    core.reset(seed)
    policy.reset(core)
    V, W, dt = core.V, core.W, core.dt
    parts = {k: np.zeros(W) for k in BUDGET}
    whole_idle = np.zeros(W)
    while not core.done:
        targets = policy(core)
        free = core.hold == 0
        before = core.distance_cm.copy()
        core.step(targets)
        moved = core.distance_cm - before
        move_s = moved / core.speed_cm_s
        rest_s = np.maximum(dt - move_s, 0.0)
        acted = core.last_picked.copy()
        acted[:V] |= core.last_delivered
        idle = free & ~acted
        # Waiting for a partner: idle at a location where a pick is due (a picker: some AGV's open line; an
        # AGV: one of its own open lines), wherever the partner is.
        node = core.node
        due = np.zeros(core.layout.num_nodes, dtype=bool)
        due[core.order_items[core.need]] = True
        wait = np.zeros(W, dtype=bool)
        wait[V:] = due[node[V:]]
        wait[:V] = ((core.order_items == node[:V, None]) & core.need).any(axis=1)
        wait &= idle & (core.target < 0)
        parts["move_s"] += move_s
        parts["act_s"] += np.where(acted, rest_s, 0.0)
        parts["hold_s"] += np.where(~free & ~acted, rest_s, 0.0)
        parts["wait_s"] += np.where(wait, rest_s, 0.0)
        parts["other_idle_s"] += np.where(idle & ~wait, rest_s, 0.0)
        whole_idle += np.where(idle & (moved == 0), dt, 0.0)
    out = core.metrics()
    idle_total = parts["wait_s"] + parts["other_idle_s"]
    assert np.allclose(idle_total, core.idle_s), "time budget disagrees with the core's idle accounting"
    for who, sl in (("agv", slice(0, V)), ("picker", slice(V, W))):
        for k in BUDGET:
            out[f"{who}_{k}"] = float(parts[k][sl].mean())
        out[f"{who}_idle_plus_hold_s"] = float((idle_total + parts["hold_s"])[sl].mean())
        out[f"{who}_idle_whole_steps_s"] = float(whole_idle[sl].mean())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--config", default="tune_configs/warehouse/thesis.yaml")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pick-seconds", type=float, nargs="+", default=[15.0, 5.0, 0.0])
    parser.add_argument("--out", default="docs/results/warehouse/fm_calibration.json")
    args = parser.parse_args()

    with open(args.config) as fh:
        data = yaml.safe_load(fh)
    base = from_mapping(WarehouseConfig, data["env"]["config"], prefix="env.config")
    thesis_layout = base.aisles * base.bays_per_side * 2 == 1276
    seeds = episode_seeds(args.seed, args.episodes)
    start = time.process_time()
    runs = []
    for pick in args.pick_seconds:
        config = dataclasses.replace(base, pick_seconds=pick)
        core = WarehouseCore(config)
        print(f"\n## pick_seconds = {pick:g} ({args.episodes} episodes, {args.config})\n")
        print(
            "| | AGV dist (m) | AGV idle (s) | AGV pick rate | picker dist (m) | picker idle (s) | picker pick rate "
            "| FM/PDM | max dev vs thesis FM | episode (s) |"
        )
        print("|---" * 10 + "|")
        if thesis_layout:
            for label in ("PDM", "FM"):
                cells = " | ".join(f"{m} ± {c}" for m, c in THESIS[label])
                ratio = f"{THESIS_RATIO:.3f}" if label == "FM" else ""
                length = 400 / 8 / THESIS[label][5][0] * 3600
                print(f"| {label} (thesis) | {cells} | {ratio} | | {length:.0f} |")
        policies = [("PDM", PickDontMove(), "pdm", {})]
        policies += [(label, FollowMe(**opts), "fm", opts) for label, opts in VARIANTS.items()]
        pdm_rate = None
        budgets = []
        for label, policy, name, opts in policies:
            per_episode = [play(core, policy, s) for s in seeds]
            means = {k: float(np.mean([m[k] for m in per_episode])) for k in per_episode[0]}
            cells = " | ".join(f"{means[c]:.2f} ± {ci95(np.array([m[c] for m in per_episode])):.2f}" for c in COLUMNS)
            if pdm_rate is None:
                pdm_rate = means["picker_pick_rate"]
            ratio = means["picker_pick_rate"] / pdm_rate
            dev = max(abs(means[c] / THESIS["FM"][i][0] - 1.0) for i, c in enumerate(COLUMNS))
            done = np.mean([m["completed"] for m in per_episode])
            flag = "" if done == 1.0 else f" ({100 * done:.0f}% complete)"
            print(f"| {label}{flag} | {cells} | {ratio:.3f} | {100 * dev:.0f} % | {means['episode_time_s']:.0f} |")
            budgets.append((label, means))
            runs.append(
                {
                    "pick_seconds": pick,
                    "label": label,
                    "policy": name,
                    "options": opts,
                    "fm_pdm_ratio": ratio,
                    "max_relative_deviation_from_thesis_fm": dev,
                    "per_episode": {k: [m[k] for m in per_episode] for k in per_episode[0]},
                }
            )
        print("\nTime budget per worker (s, means): moving | pick/delivery step | held after it | idle = waiting")
        print("at a due pick location + other; alternatives: idle + hold, whole idle steps only.\n")
        print("| | who | moving | act step | hold | idle (core) | of it waiting | idle + hold | whole idle steps |")
        print("|---" * 9 + "|")
        if thesis_layout:
            for label, move, idle, length in (("PDM", 222, 1085, 1584), ("FM", 325, 582, 1142)):
                print(f"| {label} (thesis) | picker | {move} | {length - move - idle} (neither) | | {idle} | | | |")
        for label, m in budgets:
            for who in ("picker", "agv"):
                idle = m[f"{who}_wait_s"] + m[f"{who}_other_idle_s"]
                print(
                    f"| {label} | {who} | {m[f'{who}_move_s']:.0f} | {m[f'{who}_act_s']:.0f} | {m[f'{who}_hold_s']:.0f} "
                    f"| {idle:.0f} | {m[f'{who}_wait_s']:.0f} | {m[f'{who}_idle_plus_hold_s']:.0f} "
                    f"| {m[f'{who}_idle_whole_steps_s']:.0f} |"
                )
    cpu = time.process_time() - start
    print(f"\n{len(runs)} runs x {args.episodes} episodes in {cpu:.0f} s of CPU")
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(
            rounded(
                {
                    "command": " ".join(["benchmarks/warehouse_fm_calibration.py", *sys.argv[1:]]),
                    "config": args.config,
                    "episodes": args.episodes,
                    "seed": args.seed,
                    "episode_seeds": seeds,
                    "pick_seconds": args.pick_seconds,
                    "thesis": {k: dict(zip(COLUMNS, (m for m, _ in v))) for k, v in THESIS.items()},
                    "thesis_fm_pdm_ratio": THESIS_RATIO,
                    "runs": runs,
                }
            ),
            fh,
            separators=(",", ":"),
        )
    print(f"per-episode metrics written to {args.out}")


if __name__ == "__main__":
    main()
