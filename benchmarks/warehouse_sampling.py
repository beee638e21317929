"""Warehouse sampling and training throughput: RLlib's stock runner against ``training.sampler: vector`` (issue 16).

One process, one config (default: the thesis preset's HSNAC config), rows
measured one after the other:

* ``core_fm``: the raw simulator, ``WarehouseCore.step`` with FM deciding;
* ``view_random``: the HSNAC/SNAC decision view (``WarehouseHierarchy``:
  features, masks, decision points) with random legal actions, no RLlib;
* ``sample/<sampler>_k<K>``: ``EnvRunner.sample`` alone (random-init modules,
  exploration on) with ``K`` env copies in the local runner;
* ``train/<sampler>_k<K>``: whole ``Algorithm.train()`` iterations (sampling
  and the config's learner update);
* ``vector_view_<api>_k<K>`` (with ``--vector-view K``): ``K`` views in lockstep
  (``envs.warehouse.vector``, workers over slots), random legal actions, no
  RLlib: ``arrays`` steps them with ``step_arrays`` and draws the actions of
  each agent kind in one array operation, ``dicts`` with one action dict per
  copy and ``view_random``'s per-agent draw; ``policy_share`` is the share of
  the row's time spent drawing the random actions;
* a row name ending in ``_percopy`` (``vector_k8_legal_percopy``) is the vector
  sampler stepping each copy through its own dict API, without the env's
  ``step_many`` (the warehouse path before ``envs.warehouse.vector``);
* a row name ending in ``_legal`` (``vector_k8_legal``) runs with
  ``model.target_layout=legal`` (workers over slots of legal targets), and
  ``view_random_legal`` is the view row with it.

Every row is in warehouse steps per second (the sub-envs'
``total_warehouse_steps``), the sampling rows also in RLlib env steps per
second; ratios are against ``rllib_k1`` (today's default path) and, for the
view, against the raw simulator, all measured in this run. The JSON goes to
stdout and, with ``--out``, to a file (raw data of docs/results/vector_sampling.md).

    .venv/bin/python benchmarks/warehouse_sampling.py --seconds 20 --iterations 3 \
        --out docs/results/vector_sampling/warehouse_run0.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

ROWS = (("rllib", 1), ("rllib", 4), ("vector", 4), ("vector", 8))


def _subenvs(algo):
    runner = algo.env_runner_group.local_env_runner
    return [env.unwrapped for env in runner.env.unwrapped.envs]


def _warehouse_steps(algo) -> int:
    return sum(env.total_warehouse_steps for env in _subenvs(algo))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default="tune_configs/warehouse/hsnac_thesis.yaml")
    parser.add_argument("--seconds", type=float, default=20.0, help="wall-clock per sampling row")
    parser.add_argument(
        "--iterations", type=int, default=3, help="train() iterations per training row (after one warm-up)"
    )
    parser.add_argument("--rows", nargs="*", default=[f"{s}_k{k}" for s, k in ROWS], help="e.g. rllib_k1 vector_k8")
    parser.add_argument(
        "--vector-view",
        type=int,
        nargs="*",
        default=[],
        metavar="K",
        help="also time K warehouse views in lockstep (envs.warehouse.vector, slots), array and dict API",
    )
    parser.add_argument("--out", default=None)
    args = parser.parse_args()

    from results_page import emit  # benchmarks/ is on sys.path when run as a script
    from warehouse_hsnac import core_fm_steps_per_s, vector_view_steps_per_s, view_random_steps_per_s

    import rllib_ext.training as tr
    from rllib_ext.experiment import load_experiment

    experiment = load_experiment(args.config)
    results: dict = {
        "config": args.config,
        "command": "benchmarks/warehouse_sampling.py "
        + f"--config {args.config} --seconds {args.seconds:g} --iterations {args.iterations} --rows {' '.join(args.rows)}"
        + (f" --vector-view {' '.join(map(str, args.vector_view))}" if args.vector_view else ""),
        "cpus": os.cpu_count(),
        "machine": platform.machine(),
        "load_at_start": os.getloadavg()[0],
        "rows": {},
    }
    rows = results["rows"]

    rows["core_fm"] = {"warehouse_steps_per_s": core_fm_steps_per_s(experiment.env.config, args.seconds)}
    _, warehouse_steps = view_random_steps_per_s(experiment.env.config, experiment.sections["model"], args.seconds)
    rows["view_random"] = {"warehouse_steps_per_s": warehouse_steps}
    if args.vector_view or any("_legal" in name for name in args.rows):
        from dataclasses import replace

        legal = replace(experiment.sections["model"], target_layout="legal")
        _, warehouse_steps = view_random_steps_per_s(experiment.env.config, legal, args.seconds)
        rows["view_random_legal"] = {"warehouse_steps_per_s": warehouse_steps}
    if args.vector_view:
        from dataclasses import replace

        legal = replace(experiment.sections["model"], target_layout="legal")
        for k in args.vector_view:
            for api in ("arrays", "dicts"):
                rows[f"vector_view_{api}_k{k}"] = vector_view_steps_per_s(
                    experiment.env.config, legal, args.seconds, k, api
                )
    print(json.dumps({k: rows[k] for k in rows if k.startswith(("core_fm", "view_random", "vector_view"))}), flush=True)

    for name in args.rows:
        per_copy = name.endswith("_percopy")  # the vector sampler stepping each copy alone (no step_many)
        base = name[: -len("_percopy")] if per_copy else name
        base, layout = (
            (base[: -len("_legal")], ["model.target_layout=legal"]) if base.endswith("_legal") else (base, [])
        )
        sampler, k = base.rsplit("_k", 1)
        exp = load_experiment(
            args.config, [f"training.sampler={sampler}", f"training.num_envs_per_env_runner={int(k)}", *layout]
        )
        algo = tr.build_algorithm_config(exp).build_algo()
        try:
            runner = algo.env_runner_group.local_env_runner
            if per_copy:
                runner._step_many = None
            runner.sample(num_timesteps=200)  # warm-up
            w0, n, t0 = _warehouse_steps(algo), 0, time.perf_counter()
            while time.perf_counter() - t0 < args.seconds:
                n += sum(e.env_steps() for e in runner.sample(num_timesteps=500))
            dt = time.perf_counter() - t0
            rows[f"sample/{name}"] = {
                "warehouse_steps_per_s": (_warehouse_steps(algo) - w0) / dt,
                "env_steps_per_s": n / dt,
            }
            algo.train()  # warm-up iteration
            w0, t0 = _warehouse_steps(algo), time.perf_counter()
            for _ in range(args.iterations):
                algo.train()
            dt = time.perf_counter() - t0
            rows[f"train/{name}"] = {
                "warehouse_steps_per_s": (_warehouse_steps(algo) - w0) / dt,
                "seconds_per_iteration": dt / args.iterations,
            }
        finally:
            algo.stop()
        print(json.dumps({key: rows[key] for key in (f"sample/{name}", f"train/{name}")}), flush=True)

    ratios = {
        f"{view}/core_fm": rows[view]["warehouse_steps_per_s"] / rows["core_fm"]["warehouse_steps_per_s"]
        for view in rows
        if view.startswith(("view_random", "vector_view"))
    }
    for kind in ("sample", "train"):
        ref = rows.get(f"{kind}/rllib_k1")
        for key, row in rows.items():
            if ref and key.startswith(kind + "/") and key != f"{kind}/rllib_k1":
                ratios[f"{key}/rllib_k1"] = row["warehouse_steps_per_s"] / ref["warehouse_steps_per_s"]
    results["ratios"] = ratios
    emit(results, args.out)


if __name__ == "__main__":
    main()
