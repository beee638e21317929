"""The ``coopmarl`` command line.

Exit codes: 0 success, 2 bad input (config, arguments, checkpoint), 1 other
failure. Every metrics-reporting command accepts ``--json`` and then prints
exactly one JSON object on stdout (progress goes to stderr). That object is
strict JSON: a NaN or infinite number (a metric of an empty or diverged run)
is written as ``null``. While a ``--json`` command runs, file descriptor 1
itself points at stderr, so nothing else (a library, a TorchScript program's
``print``) can reach stdout.

Ray and torch are imported only by the commands that need them (none of
the modules imported at the top loads them), so ``coopmarl baseline``
starts quickly and ``coopmarl infer`` runs where Ray is not installed.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import rllib_ext.training as tr  # also registers the training sections with the experiment parser
from envs.common.config import ConfigError
from envs.common.stats import episode_seeds, summarise
from envs.registry import get_env_package
from rllib_ext import domains
from rllib_ext.deploy import infer
from rllib_ext.evaluate import evaluate
from rllib_ext.experiment import load_experiment
from rllib_ext.lifecycle import replay_experiment
from rllib_ext.plots import markdown, plot_experiment
from rllib_ext.run import check_loggers, grid_points, print_summary, run

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2

#: Upper bound of ``--episodes`` / ``--heuristic-episodes`` (seeds are drawn as one array).
MAX_EPISODES = 10_000_000
#: Upper bound of ``baseline --seeds``.
MAX_SEEDS = 10_000

#: Subcommands of the command-line contract (docs/architecture.md) that are not built yet -> the issue that builds them.
NOT_BUILT: dict[str, str] = {}


class BadInput(Exception):
    """A user error: exits with code 2 and the message."""


# ---------------------------------------------------------------- progress
class Progress:
    """A minimal progress bar on stderr (a line per 10% when stderr is not a terminal)."""

    def __init__(self, label: str, enabled: bool = True):
        self.label = label
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.start = time.perf_counter()
        self._last_decile = -1

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        frac = done / total
        elapsed = time.perf_counter() - self.start
        if self.tty:
            bar = "#" * int(30 * frac)
            sys.stderr.write(f"\r{self.label} [{bar:<30}] {done}/{total} {elapsed:6.1f}s")
            if done == total:
                sys.stderr.write("\n")
            sys.stderr.flush()
        else:
            decile = int(10 * frac)
            if decile != self._last_decile:
                self._last_decile = decile
                print(f"{self.label}: {done}/{total} episodes ({elapsed:.1f}s)", file=sys.stderr, flush=True)


# ----------------------------------------------------------------- helpers
def _metrics_table(title: str, metrics: dict[str, dict[str, float]], seed_std: dict[str, float] | None) -> str:
    lines = [title, f"{'metric':<24}{'mean':>12}{'std':>12}{'n':>7}" + (f"{'std(seeds)':>12}" if seed_std else "")]
    for name, m in metrics.items():
        row = f"{name:<24}{m['mean']:>12.4f}{m['std']:>12.4f}{m['n']:>7d}"
        if seed_std:
            row += f"{seed_std[name]:>12.4f}"
        lines.append(row)
    return "\n".join(lines)


def _positive(name: str, value: int, minimum: int = 1, maximum: int | None = None) -> int:
    if value < minimum:
        raise BadInput(f"{name}: {value} must be >= {minimum}")
    if maximum is not None and value > maximum:
        raise BadInput(f"{name}: {value} must be <= {maximum}")
    return value


def _seed(value: int) -> int:
    return _positive("--seed", value, minimum=0, maximum=2**63 - 1)


def _output_file(flag: str, path: str | None) -> None:
    """BadInput naming ``flag`` unless ``path`` can be written as a file (checked before any work)."""
    if not path:
        return
    p = Path(path)
    if p.is_dir():
        raise BadInput(f"{flag}: {path!r} is a directory; give a file name such as out.png")
    if not p.parent.is_dir():
        raise BadInput(f"{flag}: {path!r}: the directory {str(p.parent)!r} does not exist")


def _strict(value: Any) -> Any:
    """``value`` as strict JSON data: NaN/inf -> None, numpy scalars/arrays and tuples -> plain Python."""
    if isinstance(value, dict):
        return {str(k): _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    if isinstance(value, np.ndarray):
        return _strict(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    return value


#: Where the one ``--json`` object goes (the real stdout while fd 1 points at stderr); None: sys.stdout.
_JSON_OUT: Any = None


def emit_json(obj: Any) -> None:
    """Print the command's one JSON object: strict (no bare NaN), on the real stdout."""
    text = json.dumps(_strict(obj), allow_nan=False)
    out = _JSON_OUT if _JSON_OUT is not None else sys.stdout
    out.write(text + "\n")
    out.flush()


@contextlib.contextmanager
def json_stdout(enabled: bool):
    """With ``--json``: everything printed while the command runs goes to stderr, at the OS level too
    (fd 1 is pointed at fd 2 when sys.stdout is fd 1), and :func:`emit_json` writes to the real stdout."""
    global _JSON_OUT
    if not enabled:
        yield
        return
    target = sys.stdout
    target.flush()
    try:
        fd = target.fileno()
    except (AttributeError, OSError, ValueError):  # replaced by a capture object (pytest's capsys)
        fd = None
    saved = None
    if fd == 1:
        saved = os.dup(1)
        os.dup2(2, 1)
        _JSON_OUT = os.fdopen(saved, "w", closefd=False)
    else:
        _JSON_OUT = target
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stderr.flush()
        if saved is not None:
            _JSON_OUT.flush()
            os.dup2(saved, 1)
            os.close(saved)
        _JSON_OUT = None


# ---------------------------------------------------------------- baseline
def cmd_baseline(args: argparse.Namespace) -> int:
    _positive("--episodes", args.episodes, maximum=MAX_EPISODES)
    _positive("--seeds", args.seeds, maximum=MAX_SEEDS)
    _seed(args.seed)
    _positive("--seed + --seeds", args.seed + args.seeds - 1, minimum=0, maximum=2**63 - 1)
    _output_file("--plot", args.plot)
    if args.plot_asset is not None and not args.plot:
        raise BadInput("--plot-asset: only used with --plot OUT.png")
    exp = load_experiment(args.config, args.set)
    package = get_env_package(exp.env.name)
    if args.policy not in package.BASELINES:
        raise BadInput(
            f"--policy: {args.policy!r} is not a {exp.env.name} heuristic; choose from {list(package.BASELINES)}"
        )
    if args.plot:  # checked before any episode runs
        if not hasattr(package, "plot_baseline"):
            raise BadInput(f"--plot: the {exp.env.name} simulator has no baseline plot")
        if args.plot_asset is not None:
            n = getattr(exp.env.config, "num_assets", None)
            if n is None:
                raise BadInput(f"--plot-asset: not supported by the {exp.env.name} plot (it has no assets)")
            if not 0 <= args.plot_asset < n:
                raise BadInput(
                    f"--plot-asset: {args.plot_asset} is not an asset of env.config.num_assets={n} (0..{n - 1})"
                )

    run_seeds = [args.seed + k for k in range(args.seeds)]
    per_episode: list[dict[str, float]] = []
    seed_means: list[dict[str, float]] = []
    progress = Progress(f"{exp.env.name}/{args.policy}", enabled=not args.quiet)
    total = args.episodes * args.seeds
    for k, run_seed in enumerate(run_seeds):
        offset = k * args.episodes

        def report(done: int, _n: int, offset: int = offset) -> None:
            progress(offset + done, total)

        episodes = package.run_baseline(exp.env.config, args.policy, episode_seeds(run_seed, args.episodes), report)
        per_episode.extend(episodes)
        seed_means.append({name: m["mean"] for name, m in summarise(episodes).items()})

    metrics = summarise(per_episode)
    seed_std = None
    if args.seeds > 1:
        seed_std = {name: float(np.std([s[name] for s in seed_means])) for name in metrics}

    if args.plot:
        kwargs: dict[str, Any] = {} if args.plot_asset is None else {"asset": args.plot_asset}
        try:
            package.plot_baseline(exp.env.config, args.policy, episode_seeds(args.seed, 1)[0], args.plot, **kwargs)
        except TypeError as err:
            raise BadInput(f"--plot-asset: not supported by the {exp.env.name} plot ({err})") from None
        if not args.json:
            print(f"figure written to {args.plot}", file=sys.stderr)

    if args.json:
        out = {
            "policy": args.policy,
            "episodes": total,
            "seed": args.seed,
            "metrics": metrics,
            "env": exp.env.name,
            "seeds": run_seeds,
        }
        if args.seeds > 1:
            out["seed_means"] = seed_means
        emit_json(out)
    else:
        title = (
            f"{exp.env.name} / {args.policy}: {args.episodes} episodes x {args.seeds} seed(s) "
            f"(seeds {run_seeds[0]}..{run_seeds[-1]})"
        )
        print(_metrics_table(title, metrics, seed_std))
    return EXIT_OK


def _load_training_experiment(args: argparse.Namespace):
    return load_experiment(args.config, args.set)


def cmd_train(args: argparse.Namespace, sweep: bool = False) -> int:
    if getattr(args, "address", None):
        # Ray 2.60 heads use token auth and a client sends ~/.ray/auth_token only in
        # token mode; Ray reads the mode when it is first imported, so set it first.
        os.environ.setdefault("RAY_AUTH_MODE", "token")
    experiment = _load_training_experiment(args)
    resume = getattr(args, "resume", None)
    # a typo in a metric name would otherwise surface only after the whole sweep
    tr.check_metric_names(experiment, domains.get_domain(experiment.env.name), sweep=sweep)
    # With --json, stdout carries exactly one JSON object: Tune's own tables go to stderr (json_stdout).
    summary = run(experiment, sweep=sweep, address=getattr(args, "address", None), resume=resume, quiet=args.json)
    _print_summary(summary, args.json)
    return EXIT_OK if not summary.get("failed_trials") else EXIT_FAILURE


def _print_summary(summary: dict[str, Any], as_json: bool) -> None:
    if as_json:
        emit_json(summary)
    else:
        print_summary(summary, False)


def cmd_tune(args: argparse.Namespace) -> int:
    return cmd_train(args, sweep=True)


def cmd_validate(args: argparse.Namespace) -> int:
    """Everything ``train``/``tune`` checks before Ray starts, and nothing else (no Ray, no files written)."""
    experiment = _load_training_experiment(args)
    out: dict[str, Any] = {"config": str(args.config), "env": experiment.env.name, "valid": True}
    if experiment.env.name not in domains.trainable_envs() or set(experiment.raw) <= {"env"}:
        out |= {"trainable": False}  # an env-only config: baseline and infer read it
    else:
        domain = domains.get_domain(experiment.env.name)
        tr.check_metric_names(experiment, domain, sweep=args.sweep)
        # every grid point built by the domain's builder, as `tune` does before Ray starts
        points = grid_points(experiment) if args.sweep else [{}]
        if not args.sweep:
            tr.build_algorithm_config(experiment)
        check_loggers(tr.sections(experiment)[2])
        out |= {"trainable": True, "grid_points": len(points)}
    if args.json:
        emit_json(out)
    else:
        print(
            f"{args.config}: valid {experiment.env.name} config"
            + (f", {out['grid_points']} grid point(s)" if out.get("trainable") else " (env only)")
        )
    return EXIT_OK


def cmd_evaluate(args: argparse.Namespace) -> int:
    _positive("--episodes", args.episodes, maximum=MAX_EPISODES)
    _seed(args.seed)
    _output_file("--plot", args.plot)
    progress = Progress("evaluate", enabled=not args.quiet)
    options: dict[str, Any] = {"plot": args.plot} if getattr(args, "plot", None) else {}
    if args.env:
        options["env"] = load_experiment(args.env, []).env
    result = evaluate(args.checkpoint, args.episodes, args.seed, explore=args.explore, progress=progress, **options)
    if args.json:
        emit_json(result)
        return EXIT_OK
    print(
        _metrics_table(
            f"{result['policy']} policy from {args.checkpoint}: {args.episodes} episodes (seed {args.seed})",
            result["metrics"],
            None,
        )
    )
    for name, metrics in result["baselines"].items():
        print()
        print(_metrics_table(f"{name} heuristic, same episodes", metrics, None))
    if result.get("similarity_png"):
        print(f"\npicker similarity heatmap: {result['similarity_png']}")
    return EXIT_OK


def cmd_export(args: argparse.Namespace) -> int:
    from rllib_ext.export import export  # loads torch: only this command needs it at import

    meta = export(args.checkpoint, args.out_dir, onnx=True if args.onnx else None)
    if args.json:
        emit_json(
            {
                "out_dir": str(args.out_dir),
                "checkpoint": args.checkpoint,
                "modules": meta["modules"],
                "agent_to_module": meta.get("agent_to_module", {}),
                "files": meta.get("files", {}),
                "weights_only": meta.get("weights_only"),
            }
        )
    else:
        for mid, spec in meta["modules"].items():
            files = [spec["torchscript"]] + ([spec["onnx"]] if spec.get("onnx") else [])
            print(
                f"exported actor {mid!r} ({spec['parameters']} parameters, inputs {spec['inputs']}) to "
                f"{args.out_dir}: {', '.join(files)}" + ("" if spec.get("onnx") else " (no ONNX)")
            )
        print(f"metadata: {Path(args.out_dir) / 'policy.json'}")
    return EXIT_OK


def cmd_infer(args: argparse.Namespace) -> int:
    # Ray-free on purpose: rllib_ext.deploy imports torch, numpy and envs only.
    _positive("--episodes", args.episodes, maximum=MAX_EPISODES)
    _seed(args.seed)
    if args.config and args.env and args.config != args.env:
        raise BadInput("give the config once: either CONFIG.yaml or --env ENV_CONFIG")
    config_path = args.config or args.env
    env_name = env_config = None
    if config_path:
        args.config = config_path
        experiment = _load_training_experiment(args)
        env_name, env_config = experiment.env.name, experiment.env.config
    elif args.set:
        raise BadInput("--set needs a CONFIG.yaml (or --env ENV_CONFIG) to override")
    progress = Progress("infer", enabled=not args.quiet)
    result = infer(
        args.out_dir,
        env_name,
        env_config,
        args.episodes,
        args.seed,
        progress=progress,
        mode=args.mode,
        weights_only=args.weights_only,
    )
    if args.json:
        emit_json(result)
    else:
        print(
            _metrics_table(
                f"exported policy {args.out_dir}: {args.episodes} episodes (seed {args.seed})", result["metrics"], None
            )
        )
    return EXIT_OK


def cmd_replay(args: argparse.Namespace) -> int:
    if args.address:
        os.environ.setdefault("RAY_AUTH_MODE", "token")
    trial, experiment = replay_experiment(args.experiment_dir, args.trial, args.out, args.set)
    if not args.json:
        print(f"replaying trial {trial.trial_id} ({trial.name}) grid {trial.grid}", file=sys.stderr)
    summary = run(experiment, sweep=False, address=args.address, quiet=args.json)
    summary["replayed_trial"] = trial.trial_id
    summary["replayed_trial_dir"] = str(trial.path)
    summary["replayed_grid"] = trial.grid
    _print_summary(summary, args.json)
    return EXIT_OK if not summary.get("failed_trials") else EXIT_FAILURE


def cmd_plot(args: argparse.Namespace) -> int:
    _positive("--heuristic-episodes", args.heuristic_episodes, minimum=0, maximum=MAX_EPISODES)
    _output_file("--out", args.out)
    out = args.out or str(Path(args.experiment_dir) / "curves.png")
    result = plot_experiment(args.experiment_dir, out, args.heuristic_episodes)
    if args.json:
        emit_json({"figure": result["figure"], "table": result["table"], "rows": result["rows"]})
    else:
        print(markdown(result["rows"]))
        print(f"figure written to {result['figure']}, table to {result['table']}", file=sys.stderr)
    return EXIT_OK


# ------------------------------------------------------------------ parser
def version() -> str:
    """The installed distribution's version (pyproject's ``version`` at install time)."""
    try:
        return importlib.metadata.version("coopmarl")
    except importlib.metadata.PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="coopmarl",
        description="Cooperative multi-agent RL for industrial domains on Ray RLlib and Tune.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def add_set(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="dotted.key=value",
            help="override a YAML field (value parsed as YAML); repeatable",
        )

    p = sub.add_parser("baseline", help="run a heuristic and print the domain metrics table")
    p.add_argument("config", metavar="CONFIG.yaml", help="experiment YAML with an env section")
    p.add_argument("--policy", required=True, help="heuristic name (e.g. corrective, preventive)")
    p.add_argument("--episodes", type=int, default=100, help="episodes per seed (default 100)")
    p.add_argument("--seeds", type=int, default=1, help="number of seeds, starting at --seed (default 1)")
    p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plot", metavar="OUT.png", help="draw one episode of the heuristic to a PNG")
    p.add_argument("--plot-asset", type=int, default=None, help="asset to draw with --plot (maintenance)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    add_set(p)
    p.set_defaults(func=cmd_baseline)

    def add_run_command(name: str, help_text: str, func) -> argparse.ArgumentParser:
        """``train`` and ``tune`` share their arguments, ``--resume`` included."""
        p = sub.add_parser(name, help=help_text)
        p.add_argument("config", metavar="CONFIG.yaml")
        p.add_argument(
            "--address", default=None, help="Ray cluster to use (auto|HOST:PORT); default: start a local one"
        )
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        p.add_argument(
            "--resume",
            metavar="EXPERIMENT_DIR",
            nargs="?",
            const="",
            default=None,
            help=f"continue an interrupted {'sweep' if name == 'tune' else 'run'}, or train it on to a raised "
            "training.iterations (default directory: the config's training.output_dir/name)",
        )
        add_set(p)
        p.set_defaults(func=func)
        return p

    add_run_command("train", "one training run (one seed, no sweep), through Ray Tune", cmd_train)
    add_run_command("tune", "a Ray Tune sweep over the config's tune.grid", cmd_tune)

    p = sub.add_parser("validate", help="check a config as train/tune do before Ray starts (no run, no files)")
    p.add_argument("config", metavar="CONFIG.yaml")
    p.add_argument("--sweep", action="store_true", help="also build every tune.grid point, as coopmarl tune does")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_set(p)
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("evaluate", help="domain metrics of a trained policy next to the heuristics")
    p.add_argument("checkpoint", metavar="CHECKPOINT")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--explore", action="store_true", help="sample actions instead of taking the most likely")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument(
        "--plot",
        metavar="OUT.png",
        default=None,
        help="where to write the evaluation figure (warehouse: picker similarity heatmap)",
    )
    p.add_argument(
        "--env",
        metavar="ENV_CONFIG",
        default=None,
        help="evaluate on this YAML's env section instead of the one the policy trained on (maintenance: "
        "any network, for an id-free parameter-shared local actor)",
    )
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("export", help="write an actor-only artefact (TorchScript, no critic, no Ray needed to load)")
    p.add_argument("checkpoint", metavar="CHECKPOINT")
    p.add_argument("out_dir", metavar="OUT_DIR")
    p.add_argument("--onnx", action="store_true", help="require the ONNX copy too (needs the onnx package)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("infer", help="run an exported artefact in the simulator with local observations only (no Ray)")
    p.add_argument("out_dir", metavar="OUT_DIR", help="directory written by coopmarl export")
    p.add_argument(
        "config",
        metavar="CONFIG.yaml",
        nargs="?",
        default=None,
        help="experiment YAML whose env section to run (default: the env the policy was trained on)",
    )
    p.add_argument("--env", metavar="ENV_CONFIG", default=None, help="same as CONFIG.yaml")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--mode",
        metavar="NAME",
        default=None,
        help="how the policy acts, where its domain offers several (policy.json infer_modes; "
        "binpack: search | network); default: policy.json action_selection",
    )
    p.add_argument(
        "--weights-only",
        action="store_true",
        help="rebuild the actor from plain tensors + the JSON architecture instead of loading the "
        "TorchScript program (no code from the artefact runs; every domain's artefacts)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    add_set(p)
    p.set_defaults(func=cmd_infer)

    p = sub.add_parser("replay", help="re-run the best (or named) trial's exact config and seed as a fresh run")
    p.add_argument("experiment_dir", metavar="EXPERIMENT_DIR")
    p.add_argument("--trial", default="best", help="best (by the sweep's tune.metric) or a trial id / directory name")
    p.add_argument("--out", default=None, metavar="DIR", help="where the replay goes (default: beside EXPERIMENT_DIR)")
    p.add_argument("--address", default=None, help="Ray cluster to use (auto|HOST:PORT); default: start a local one")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_set(p)
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("plot", help="PNG training curves (mean, 95%% band across seeds) and a table vs the heuristics")
    p.add_argument("experiment_dir", metavar="EXPERIMENT_DIR")
    p.add_argument(
        "--out",
        default=None,
        metavar="OUT.png",
        help="figure path (default EXPERIMENT_DIR/curves.png); the table goes beside it as OUT.md",
    )
    p.add_argument("--heuristic-episodes", type=int, default=20, help="episodes per heuristic (0: none)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=cmd_plot)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with json_stdout(bool(getattr(args, "json", False))):
            return int(args.func(args))
    except (BadInput, ConfigError) as err:
        print(f"coopmarl {args.command}: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"coopmarl {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # anything else: a clean one-line message, exit 1
        if "COOPMARL_DEBUG" in os.environ:
            raise
        print(f"coopmarl {args.command}: failed: {type(err).__name__}: {err}", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
