"""HSNAC vs SNAC vs FM/PDM on the warehouse (thesis 4.6), and sampling throughput through RLlib.

Four modes:

``report RUN_DIR [RUN_DIR ...]``
    Reads each ``coopmarl train`` trial's ``result.json`` (HSNAC and SNAC runs),
    draws the learning curves (picker pick rate per iteration against warehouse
    steps sampled and wall time, FM and PDM as horizontal lines measured in this
    run on the evaluation seeds) and evaluates each run's latest checkpoint
    beside FM and PDM on the same seeds (greedy and sampled actions), printing a
    Markdown table of the Table 4.1 columns.

``probe [--config CONFIG.yaml]``
    A fixed, hand-set linear score over the per-target features of
    ``model.action_features`` (no network, no learning) beside FM and PDM: how
    much of the heuristics' quality the features alone carry.

``throughput --config CONFIG.yaml``
    At that preset: the simulator's raw speed (``WarehouseCore.step`` driven by
    FM, and the HSNAC/SNAC env with random masked actions, no RLlib) and
    sampling through RLlib's EnvRunner (the config's modules, random init),
    in warehouse steps/s and RLlib env steps/s, all in one process.

The training runs themselves are plain ``coopmarl train`` calls (see
docs/results/warehouse.md for the exact commands).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

TABLE = ("agv_distance_m", "agv_idle_s", "agv_pick_rate", "picker_distance_m", "picker_idle_s", "picker_pick_rate")


def trial_dir(run: Path) -> Path:
    """The trial directory (with result.json) of a ``coopmarl train`` experiment directory or trial dir."""
    run = Path(run)
    if (run / "result.json").is_file():
        return run
    found = sorted(run.glob("*/result.json"))
    if not found:
        raise SystemExit(f"{run}: no result.json under it")
    return found[0].parent


def read_curve(trial: Path) -> dict[str, np.ndarray]:
    rows = [json.loads(line) for line in (trial / "result.json").read_text().splitlines() if line.strip()]
    # a sum over the episodes that ended in the iteration: missing (or nan) where none did
    ws = np.nancumsum([r["env_runners"].get("warehouse_steps_sampled", np.nan) for r in rows], dtype=float)
    return {
        "iteration": np.array([r["training_iteration"] for r in rows]),
        "time_s": np.array([r["time_total_s"] for r in rows]),
        "warehouse_steps": ws,
        "env_steps": np.array([r["env_runners"].get("num_env_steps_sampled_lifetime", 0.0) for r in rows]),
        "picker_pick_rate": np.array([r["env_runners"].get("picker_pick_rate", np.nan) for r in rows]),
    }


def ci95(block: dict) -> str:
    return f"{block['mean']:.2f} ± {1.96 * block['std'] / max(np.sqrt(block['n']), 1):.2f}"


def cmd_report(args) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    import rllib_ext.training  # noqa: F401
    from envs.common.stats import episode_seeds, summarise
    from envs.warehouse import run_baseline
    from rllib_ext.checkpoints import load_experiment
    from rllib_ext.warehouse.evaluation import evaluate_warehouse

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = []
    for run in args.runs:
        if Path(run).name.startswith("checkpoint_"):  # a trial's checkpoint: evaluate that one
            trial, chosen = trial_dir(Path(run).parent), Path(run)
        else:  # a run: evaluate its latest checkpoint
            trial = trial_dir(Path(run))
            ckpts = sorted(trial.glob("checkpoint_*"), key=lambda p: p.name)
            if not ckpts:
                raise SystemExit(f"{run}: no checkpoint_* in {trial}")
            chosen = ckpts[-1]
        runs.append((trial, read_curve(trial), chosen))
    experiment = load_experiment(runs[0][2])
    config = experiment.env.config
    seeds = episode_seeds(args.seed, args.episodes)
    base = {h: summarise(run_baseline(config, h, seeds)) for h in ("pdm", "fm")}

    fig = Figure(figsize=(12, 4.5), dpi=110)
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(1, 2, k + 1) for k in range(2)]
    rows = []
    for trial, curve, ckpt in runs:
        exp = load_experiment(ckpt)
        name = exp.sections["model"].hierarchy.upper()
        run_name = trial.parent.name  # the experiment directory (coopmarl's training.name)
        # keep the curve's numbers beside the figure (run directories are not kept in the repo)
        (out / f"curve_{run_name}_{args.tag}.json").write_text(
            json.dumps({"run": str(trial), **{key: np.asarray(v).tolist() for key, v in curve.items()}}) + "\n"
        )
        k = max(1, args.smooth)
        smooth = np.convolve(curve["picker_pick_rate"], np.ones(k) / k, mode="valid")
        for ax, x in zip(axes, (curve["warehouse_steps"], curve["time_s"] / 60.0)):
            ax.plot(x, curve["picker_pick_rate"], alpha=0.25)
            ax.plot(x[k - 1 :], smooth, label=f"{name} {run_name} ({k}-iter mean)", color=ax.lines[-1].get_color())
        for explore in (False, True):
            res = evaluate_warehouse(
                ckpt,
                exp,
                args.episodes,
                args.seed,
                explore=explore,
                plot=str(out / f"similarity_{name.lower()}_{args.tag}.png"),
            )
            rows.append(
                (
                    f"{name} ({'sampled' if explore else 'greedy'}, {ckpt.name} of {curve['iteration'][-1]} iterations)",
                    res["metrics"],
                    res["picker_similarity"],
                )
            )
    for ax, xlabel in zip(axes, ("warehouse steps sampled", "training wall time (min)")):
        for h, style in (("pdm", "--"), ("fm", ":")):
            ax.axhline(base[h]["picker_pick_rate"]["mean"], linestyle=style, color="k", label=h.upper())
        ax.set_xlabel(xlabel)
        ax.set_ylabel("picker pick rate (order-lines / h)")
        ax.legend(fontsize=8)
    fig.suptitle(f"{args.tag}: picker pick rate per training iteration (sampled actions)")
    fig.tight_layout()
    fig.savefig(out / f"curves_{args.tag}.png")

    print(f"| | {' | '.join(TABLE)} | completed |")
    print("|---" * (len(TABLE) + 2) + "|")
    for name, metrics, _ in rows + [(h.upper(), base[h], None) for h in ("pdm", "fm")]:
        print(f"| {name} | " + " | ".join(ci95(metrics[m]) for m in TABLE) + f" | {metrics['completed']['mean']:.2f} |")
    pdm = base["pdm"]["picker_pick_rate"]["mean"]
    fm = base["fm"]["picker_pick_rate"]["mean"]
    for name, metrics, sim in rows:
        rate = metrics["picker_pick_rate"]["mean"]
        print(
            f"{name}: picker pick rate {rate / pdm - 1:+.1%} vs PDM, {rate / fm - 1:+.1%} vs FM; "
            f"mean off-diagonal picker similarity {sim}"
        )
    print(f"curves: {out / f'curves_{args.tag}.png'} (numbers: {out}/curve_*_{args.tag}.json)")


def core_fm_steps_per_s(config, seconds: float) -> float:
    """The raw simulator's speed: ``WarehouseCore.step`` with FM deciding, for ``seconds`` of wall-clock."""
    from envs.warehouse import WarehouseCore, make_policy

    core, fm = WarehouseCore(config), make_policy("fm")
    steps, t0, seed = 0, time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        core.reset(seed)
        fm.reset(core)
        while not core.done and time.perf_counter() - t0 < seconds:
            core.step(fm(core))
            steps += 1
        seed += 1
    return steps / (time.perf_counter() - t0)


def view_random_steps_per_s(config, model, seconds: float) -> tuple[float, float]:
    """(env steps/s, warehouse steps/s) of the RLlib-facing HSNAC/SNAC env alone, random legal actions."""
    from rllib_ext.warehouse.env import WarehouseMultiAgentEnv

    env = WarehouseMultiAgentEnv(warehouse=config, model=model)
    rng = np.random.default_rng(0)
    env_steps, t0 = 0, time.perf_counter()
    obs, _ = env.reset(seed=0)
    while time.perf_counter() - t0 < seconds:
        obs, _, term, trunc, _ = env.step(
            {a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in obs.items()}
        )
        env_steps += 1
        if term["__all__"] or trunc["__all__"]:
            obs, _ = env.reset()
    dt = time.perf_counter() - t0
    return env_steps / dt, env.total_warehouse_steps / dt


def vector_view_steps_per_s(config, model, seconds: float, num_envs: int, api: str) -> dict[str, float]:
    """Warehouse steps/s of ``num_envs`` copies in lockstep (``envs.warehouse.vector``, no RLlib), random legal
    actions, and the share of the wall-clock the random policy took.

    ``api="arrays"``: :meth:`step_arrays`, the policy drawn per agent kind in one array operation (as a vector
    sampler's module acts on all agents of all copies at once); ``api="dicts"``: :meth:`step` with one dict per
    copy and the per-agent draw of :func:`view_random_steps_per_s`. Needs ``model.target_layout: legal``.
    """
    from envs.warehouse.vector import WarehouseVectorHierarchy
    from rllib_ext.warehouse.config import hierarchy_config

    vec = WarehouseVectorHierarchy(config, hierarchy_config(model), num_envs)
    rng = np.random.default_rng(0)
    policy_s = 0.0
    if api == "arrays":
        batch = vec.reset_arrays(list(range(num_envs)))
        w0, t0 = vec.total_warehouse_steps, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            p0 = time.perf_counter()
            actions = np.zeros(batch.size, dtype=np.int64)
            for kind in batch.kinds.values():
                mask = kind["obs"]["action_mask"]
                actions[kind["rows"]] = np.argmax(rng.random(mask.shape) * mask, axis=1)
            policy_s += time.perf_counter() - p0
            batch = vec.step_arrays(actions)
    elif api == "dicts":
        obs = [vec.reset(k, seed=k)[0] for k in range(num_envs)]
        w0, t0 = vec.total_warehouse_steps, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            p0 = time.perf_counter()
            actions = [{a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in ob.items()} for ob in obs]
            policy_s += time.perf_counter() - p0
            for k, (o, _, term, trunc, _) in enumerate(vec.step(actions)):
                obs[k] = vec.reset(k)[0] if term["__all__"] or trunc["__all__"] else o
    else:
        raise ValueError(f"api: {api!r} is not 'arrays' or 'dicts'")
    dt = time.perf_counter() - t0
    return {"warehouse_steps_per_s": (vec.total_warehouse_steps - w0) / dt, "policy_share": policy_s / dt}


def cmd_throughput(args) -> None:
    import rllib_ext.training as tr
    from rllib_ext.experiment import load_experiment

    experiment = load_experiment(args.config)
    config = experiment.env.config
    model = experiment.sections["model"]
    results = {}

    # 1. Raw simulator (FM deciding); 2. the RLlib-facing env alone, random masked actions.
    results["core_fm_steps_per_s"] = core_fm_steps_per_s(config, args.seconds)
    env_steps, warehouse_steps = view_random_steps_per_s(config, model, args.seconds)
    results["env_random_env_steps_per_s"] = env_steps
    results["env_random_warehouse_steps_per_s"] = warehouse_steps

    # 3. Through RLlib's local EnvRunner (module inference + connectors + episodes).
    algo = tr.build_algorithm_config(experiment).build_algo()
    try:
        runner = algo.env_runner_group.local_env_runner
        inner = runner.env.unwrapped.envs[0].unwrapped  # SyncVectorMultiAgentEnv of one sub-env
        runner.sample(num_timesteps=200, random_actions=False)  # warm-up
        w0, t0, sampled = inner.total_warehouse_steps, time.perf_counter(), 0
        while time.perf_counter() - t0 < args.seconds:
            episodes = runner.sample(num_timesteps=500, random_actions=False)
            sampled += sum(e.env_steps() for e in episodes)
        dt = time.perf_counter() - t0
        results["rllib_env_steps_per_s"] = sampled / dt
        results["rllib_warehouse_steps_per_s"] = (inner.total_warehouse_steps - w0) / dt
        if args.train_iteration:
            t0 = time.perf_counter()
            algo.train()
            results["one_iteration_s"] = time.perf_counter() - t0
            results["train_batch_size"] = experiment.sections["algorithm"].train_batch_size
    finally:
        algo.stop()
    results["rllib_vs_core_warehouse_steps"] = results["rllib_warehouse_steps_per_s"] / results["core_fm_steps_per_s"]
    results["config"] = str(args.config)
    print(json.dumps(results, indent=2))


#: Hand-set weights of the feature probe (columns of ``WarehouseFeatures.action_features``).
PROBE_AGV = (-3.0, 20.0, -20.0, 0.0, 5.0, 0.0, -2.0, -2.0)
PROBE_PICKER = (-3.0, 0.0, 20.0, 5.0, 3.0, -6.0, -8.0, 2.0)


def cmd_probe(args) -> None:
    """A fixed linear score over the per-target features (no learning, no network), beside FM and PDM."""
    import dataclasses

    import rllib_ext.training  # noqa: F401
    from envs.common.stats import episode_seeds, summarise
    from envs.warehouse import run_baseline
    from rllib_ext.experiment import load_experiment
    from rllib_ext.warehouse.builder import model_section
    from rllib_ext.warehouse.env import WarehouseMultiAgentEnv

    experiment = load_experiment(args.config, [])
    model = dataclasses.replace(model_section(experiment), hierarchy="snac", action_features=True)
    env = WarehouseMultiAgentEnv(warehouse=experiment.env.config, model=model)
    weights = {"agv": np.asarray(PROBE_AGV), "picker": np.asarray(PROBE_PICKER)}
    seeds = episode_seeds(args.seed, args.episodes)
    episodes = []
    for s in seeds:
        obs, _ = env.reset(options={"episode_seed": s})
        while True:
            acts = {}
            for agent, o in obs.items():
                score = o["action_features"] @ weights["agv" if agent.startswith("agv") else "picker"]
                acts[agent] = int(np.argmax(np.where(o["action_mask"] > 0, score, -np.inf)))
            obs, _, term, trunc, _ = env.step(acts)
            if term["__all__"] or trunc["__all__"]:
                break
        episodes.append(env.core.metrics())
    rows = {"feature probe": summarise(episodes)}
    rows.update({h.upper(): summarise(run_baseline(experiment.env.config, h, seeds)) for h in ("pdm", "fm")})
    print(f"| {args.config}, {args.episodes} episodes | picker pick rate | AGV pick rate | completed |")
    print("|---|---|---|---|")
    for name, m in rows.items():
        print(f"| {name} | {ci95(m['picker_pick_rate'])} | {ci95(m['agv_pick_rate'])} | {m['completed']['mean']:.2f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="mode", required=True)
    p = sub.add_parser("report")
    p.add_argument(
        "runs",
        nargs="+",
        help="coopmarl train experiment (or trial) directories (their latest "
        "checkpoint is evaluated), or a trial's checkpoint_* directory",
    )
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--smooth", type=int, default=5)
    p.add_argument("--tag", default="small")
    p.add_argument("--out", default="docs/results/warehouse")
    p.set_defaults(func=cmd_report)
    p = sub.add_parser("probe", help="hand-set linear policy over the per-target features")
    p.add_argument("--config", default="tune_configs/warehouse/snac_small.yaml")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_probe)
    p = sub.add_parser("throughput")
    p.add_argument("--config", default="tune_configs/warehouse/hsnac_thesis.yaml")
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--train-iteration", action="store_true", help="also time one full training iteration")
    p.set_defaults(func=cmd_throughput)
    args = parser.parse_args()
    args.func(args)


if __name__ == "__main__":
    main()
