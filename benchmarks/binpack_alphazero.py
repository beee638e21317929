"""AlphaZero + Ranked Reward on bin packing: train for a wall-clock budget, then compare (thesis Tables 3.2-3.3).

Trains the RLlib AlphaZero algorithm of ``rllib_ext.binpack`` from an
experiment YAML until ``--minutes`` of training wall-clock (or the YAML's
``training.iterations``) are used, checkpointing every ``--checkpoint-every``
iterations (checkpoints carry ``coopmarl_experiment.json``, so
``coopmarl evaluate CHECKPOINT`` works on them too). It then evaluates the
last checkpoint on the fixed-seed instances of ``episode_seeds(seed, episodes)``
(the same ones as ``benchmarks/binpack_baselines.py`` and ``coopmarl baseline``)
and prints r-bar / sigma_r / P(opt) / utilisation of network-guided search,
of the network alone, and of HVRAA, Lego and plain MCTS measured in the same
run, beside the thesis's Table 3.2; then the fixed-demand DU1/DU2 instances
(thesis Table 3.3) with the same network; then the time per instance when one
instance is solved alone (no batching across instances) against plain MCTS.

    nohup .venv/bin/python benchmarks/binpack_alphazero.py --minutes 40 > results/binpack_alphazero.log 2>&1 &
    .venv/bin/python benchmarks/binpack_alphazero.py --evaluate-only results/binpack_alphazero/checkpoint_final \
        [--eval-set eval_terminal_value=reward]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from envs.binpack import summary_row, with_keep_best
from envs.common.stats import episode_seeds

REPO = Path(__file__).resolve().parents[1]
#: Thesis Table 3.2: (r-bar, sigma_r, P(opt)).
THESIS = {
    "hvraa": (0.896, 0.239, 0.65),
    "lego": (0.737, 0.349, 0.44),
    "mcts": (0.936, 0.097, 0.62),
    "alphazero": (0.964, 0.160, 0.94),
}
#: Thesis Table 3.3: (r-bar, U) per DU.
THESIS_DU = {
    "du1": {"hvraa": (0.879, 0.809), "lego": (0.841, 0.774), "mcts": (0.847, 0.781), "alphazero": (0.943, 0.869)},
    "du2": {"hvraa": (0.938, 0.810), "lego": (0.811, 0.700), "mcts": (0.847, 0.732), "alphazero": (1.000, 0.864)},
}
#: Authors' seconds per instance (docs/architecture.md).
THESIS_TIME = {"hvraa": 0.012, "lego": 0.024, "mcts": 9.84, "alphazero": 1.90}


def log(msg: str) -> None:
    print(msg, flush=True)


def save_atomically(algo, path: Path) -> None:
    """Save into a sibling folder, then swap it in: a run killed mid-save keeps the previous checkpoint."""
    import shutil

    tmp = path.with_name(path.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    algo.save(str(tmp))
    old = path.with_name(path.name + ".old")
    if path.exists():
        path.rename(old)
    tmp.rename(path)
    shutil.rmtree(old, ignore_errors=True)


def train(args) -> Path:
    import ray

    from rllib_ext import training as tr
    from rllib_ext.experiment import load_experiment

    experiment = load_experiment(args.config, args.set)
    config = tr.build_algorithm_config(experiment)
    iterations = tr.sections(experiment)[2].iterations
    out = Path(args.output_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    ray.init(num_cpus=tr.local_cpus(), include_dashboard=False, log_to_driver=False)
    algo = config.build_algo()
    if args.resume:
        algo.restore(str(Path(args.resume).resolve()))
        log(f"resumed from {args.resume} at iteration {algo.iteration}")
        if args.reset_buffer:  # e.g. fine-tuning on another instance distribution
            from rllib_ext.binpack.ranked_reward import RankedReward

            section = experiment.sections["algorithm"]
            algo.ranked_reward = RankedReward(section.buffer_size, section.alpha, section.buffer_eviction)
            log("Ranked-Reward buffer emptied")
    # the per-iteration history is appended as it goes (history.jsonl), so an interrupted run keeps it;
    # a resumed run keeps the rows up to the iteration it restored and continues the wall-clock count
    log_path = out / "history.jsonl"
    history = []
    if args.resume and log_path.exists():
        rows = [json.loads(line) for line in log_path.read_text().splitlines() if line.strip()]
        history = [r for r in rows if r["iteration"] <= algo.iteration]
    log_path.write_text("".join(json.dumps(r) + "\n" for r in history))
    offset = history[-1]["wall_s"] if history else 0.0
    start = time.perf_counter() - offset
    while algo.iteration < iterations and time.perf_counter() - start < 60 * args.minutes:
        result = algo.train()
        runners, az = result["env_runners"], result.get("alphazero", {})
        learner = result.get("learners", {}).get("default_policy", {})
        row = {
            "iteration": algo.iteration,
            "wall_s": round(time.perf_counter() - start, 1),
            "iter_s": round(result["time_this_iter_s"], 1),
            "mean_reward": float(runners.get("mean_reward", float("nan"))),
            "optimality_ratio": float(runners.get("optimality_ratio", float("nan"))),
            "r2_threshold": float(az.get("ranked_reward_threshold", float("nan"))),
            "z_positive": float(az.get("ranked_reward_positive_fraction", float("nan"))),
            "vf_loss": float(learner.get("vf_loss", float("nan"))),
            "policy_loss": float(learner.get("policy_loss", float("nan"))),
        }
        history.append(row)
        with log_path.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
        log(json.dumps(row))
        if algo.iteration % args.checkpoint_every == 0:
            save_atomically(algo, out / "checkpoint_latest")
    final = out / "checkpoint_final"
    algo.save(str(final))
    (out / "training_history.json").write_text(json.dumps(history, indent=1))
    log(f"trained {algo.iteration} iterations in {time.perf_counter() - start:.0f} s; checkpoint {final}")
    algo.stop()
    ray.shutdown()
    return final


def table(rows: dict, thesis: dict) -> None:
    log("| policy | r̄ | r̄ thesis | σ_r | σ_r thesis | P(opt) | P(opt) thesis | U | failed |")
    log("|---|---|---|---|---|---|---|---|---|")
    for name, row in rows.items():
        ref = thesis.get(name)
        ref_txt = ("–", "–", "–") if ref is None else (f"{ref[0]:.3f}", f"{ref[1]:.3f}", f"{ref[2]:.2f}")
        log(
            f"| {name} | {row['mean_reward']:.3f} | {ref_txt[0]} | {row['reward_std']:.3f} | {ref_txt[1]} | "
            f"{row['optimality_ratio']:.2f} | {ref_txt[2]} | {row['utilisation']:.3f} | {row['failed']:.2f} |"
        )


MCTS_KEEP_BEST = "mcts, keep best"
PLAYED = "alphazero, played packing"


def search_rows(module, section, config, seeds, ranked, sims) -> dict:
    """The search's row and, with ``eval_keep_best``, its played packings as their own row (the
    thesis's protocol), both from one search."""
    from rllib_ext.binpack.evaluation import search_episodes

    played: list = []
    rows = {"alphazero": summary_row(search_episodes(module, section, config, seeds, ranked, sims, played=played))}
    if section.eval_keep_best:
        rows[PLAYED] = summary_row(played)
    return rows


def evaluate(checkpoint: Path, args) -> None:
    import torch

    from envs.binpack import run_baseline
    from rllib_ext.binpack.algorithm import load_ranked_reward
    from rllib_ext.binpack.evaluation import load_policy_value, policy_head_episodes, search_episodes
    from rllib_ext.checkpoints import load_experiment
    from rllib_ext.experiment import load_experiment as load_yaml_experiment

    torch.set_num_threads(1)
    experiment = load_experiment(checkpoint)
    section = experiment.sections["algorithm"]
    if args.eval_set:
        import yaml

        from envs.common.config import from_mapping, to_mapping

        overrides = {k: yaml.safe_load(v) for k, _, v in (item.partition("=") for item in args.eval_set)}
        section = from_mapping(type(section), {**to_mapping(section), **overrides}, prefix="algorithm")
    module = load_policy_value(checkpoint)
    ranked = load_ranked_reward(checkpoint, section)
    sims = section.simulations_for_evaluation
    seeds = episode_seeds(args.seed, args.episodes)
    log(
        f"\n{args.episodes} synthetic instances (episode_seeds({args.seed}, {args.episodes})), checkpoint {checkpoint}, "
        f"{sims} simulations/move, R2 threshold {ranked.threshold}, terminal value {section.eval_terminal_value}"
    )
    rows, seconds = {}, {}
    config = experiment.env.config
    start = time.perf_counter()
    rows.update(search_rows(module, section, config, seeds, ranked, sims))
    seconds["alphazero (lockstep)"] = (time.perf_counter() - start) / len(seeds)
    rows["network alone"] = summary_row(policy_head_episodes(module, config, seeds))
    for name in ("hvraa", "lego", "mcts"):
        start = time.perf_counter()
        rows[name] = summary_row(run_baseline(config, name, seeds))
        seconds[name] = (time.perf_counter() - start) / len(seeds)
    rows[MCTS_KEEP_BEST] = summary_row(run_baseline(with_keep_best(config), "mcts", seeds))
    table(rows, THESIS)

    for du in ("du1", "du2"):
        du_exp = load_yaml_experiment(REPO / "tune_configs" / "binpack" / f"{du}.yaml")
        du_config = du_exp.env.config
        du_seeds = episode_seeds(args.seed, args.du_episodes)
        du_rows = {
            **search_rows(module, section, du_config, du_seeds, ranked, sims),
            "network alone": summary_row(policy_head_episodes(module, du_config, du_seeds)),
        }
        for name in ("hvraa", "lego", "mcts"):
            du_rows[name] = summary_row(run_baseline(du_config, name, du_seeds))
        du_rows[MCTS_KEEP_BEST] = summary_row(run_baseline(with_keep_best(du_config), "mcts", du_seeds))
        log(
            f"\n{du.upper()} fixed-demand instances ({args.du_episodes}, episode_seeds({args.seed}, {args.du_episodes})), "
            f"network trained on synthetic instances"
        )
        log("| policy | r̄ | r̄ thesis | U | U thesis | P(H̃ = H*) | failed |")
        log("|---|---|---|---|---|---|---|")
        for name, row in du_rows.items():
            ref = THESIS_DU[du].get(name)
            ref_txt = ("–", "–") if ref is None else (f"{ref[0]:.3f}", f"{ref[1]:.3f}")
            log(
                f"| {name} | {row['mean_reward']:.3f} | {ref_txt[0]} | {row['utilisation']:.3f} | {ref_txt[1]} | "
                f"{row['optimality_ratio']:.2f} | {row['failed']:.2f} |"
            )

    alone = seeds[: args.timing_instances]
    start = time.perf_counter()
    for s in alone:
        search_episodes(module, section, config, [s], ranked, sims)
    seconds["alphazero (one instance at a time)"] = (time.perf_counter() - start) / len(alone)
    log(f"\nseconds per instance on one core (torch threads 1; authors: {THESIS_TIME}):")
    for name, value in seconds.items():
        log(f"  {name:<38}{value:.3f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(REPO / "tune_configs" / "binpack" / "alphazero.yaml"))
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="dotted.key=value",
        help="override a YAML field, e.g. algorithm.num_simulations=100",
    )
    parser.add_argument("--minutes", type=float, default=40.0, help="training wall-clock budget")
    parser.add_argument("--checkpoint-every", type=int, default=5)
    parser.add_argument("--output-dir", default=str(REPO / "results" / "binpack_alphazero"))
    parser.add_argument("--resume", default=None, metavar="CHECKPOINT", help="continue training from a checkpoint")
    parser.add_argument(
        "--reset-buffer",
        action="store_true",
        help="with --resume: start from an empty Ranked-Reward buffer (new instance distribution)",
    )
    parser.add_argument("--evaluate-only", default=None, metavar="CHECKPOINT")
    parser.add_argument(
        "--eval-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override an algorithm-section field for the evaluation, e.g. eval_terminal_value=reward",
    )
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--du-episodes", type=int, default=20)
    parser.add_argument("--timing-instances", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    checkpoint = Path(args.evaluate_only) if args.evaluate_only else train(args)
    evaluate(checkpoint, args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
