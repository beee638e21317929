"""``training.init_from``: a run starts from the RLModule weights of a coopmarl checkpoint.

Every domain: one real training iteration is saved, and a fresh Algorithm of the same experiment with
another seed and ``init_from`` that checkpoint holds the checkpoint's weights in its Learner and in its
EnvRunner before its first iteration (without ``init_from`` it does not). The warehouse's curriculum case: a
layout-free HSNAC trained on the tiny preset starts the small preset's, its actors take every weight and the
critics' layout-sized first layers start fresh, or the run is refused naming the parameter. Through the CLI
a relative path works although Tune runs each trial in its own directory, and a path that is not a
checkpoint is exit 2 before Ray starts.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from envs.common.config import ConfigError
from rllib_ext.checkpoints import INIT_FROM_FILE, load_module, module_ids, modules_of
from rllib_ext.experiment import load_experiment
from rllib_ext.training import build_algorithm_config
from tests.rllib.inprocess import train_and_save

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
CONFIGS = REPO / "tune_configs"
#: (config, overrides that keep one iteration small) per domain
DOMAINS = {
    "maintenance": (CONFIGS / "maintenance" / "quickstart.yaml", []),
    "warehouse": (CONFIGS / "warehouse" / "hsnac_tiny.yaml", []),
    "binpack": (CONFIGS / "binpack" / "alphazero_tiny.yaml", []),
    "referential": (CONFIGS / "referential" / "eccles_digits.yaml", ["algorithm.eval_games=100"]),
    "carousel": (CONFIGS / "carousel" / "eccles_single_head.yaml", []),
}
LAYOUT_FREE = ["model.action_features=true", "model.layout_free=true", "model.target_layout=legal"]


def built(config: Path, overrides: list[str]):
    """A fresh Algorithm of ``config`` with ``overrides`` (not trained)."""
    return build_algorithm_config(load_experiment(config, overrides)).build_algo()


def learner_states(algo) -> dict[str, dict[str, torch.Tensor]]:
    return {mid: m.state_dict() for mid, m in modules_of(algo.learner_group._learner.module).items()}


def runner_states(algo) -> dict[str, dict[str, torch.Tensor]]:
    return {mid: m.state_dict() for mid, m in modules_of(algo.env_runner_group.local_env_runner.module).items()}


def equal(a: torch.Tensor, b: torch.Tensor) -> bool:
    return tuple(a.shape) == tuple(b.shape) and torch.equal(a, b)


@pytest.mark.parametrize("domain", sorted(DOMAINS))
def test_each_domain_starts_from_the_checkpoints_weights(domain, tmp_path):
    config, small = DOMAINS[domain]
    checkpoint = tmp_path / "checkpoint"
    train_and_save(config, ["training.iterations=1", "training.seed=0", *small], 1, checkpoint)
    saved = {mid: load_module(checkpoint, mid).state_dict() for mid in module_ids(checkpoint)}

    other_seed = ["training.iterations=1", "training.seed=5", *small]
    for init in (False, True):
        algo = built(config, other_seed + ([f"training.init_from={checkpoint}"] if init else []))
        try:
            learner, runner = learner_states(algo), runner_states(algo)
        finally:
            algo.stop()
        assert set(learner) == set(saved), domain
        same = [equal(v, saved[mid][k]) for mid, state in learner.items() for k, v in state.items()]
        if init:
            assert all(same), domain
            # what the EnvRunner samples with: every parameter it holds that the Learner's module also holds
            for mid, state in runner.items():
                for k, v in state.items():
                    if k in learner[mid] and not k.startswith(("critic", "vf", "value")):
                        assert equal(v, saved[mid][k]), (domain, mid, k)
        else:
            assert not all(same), f"{domain}: a fresh seed-5 run already equals the checkpoint"


def test_a_larger_warehouse_takes_the_actors_and_keeps_the_critics_first_layers_fresh(tmp_path):
    tiny, _ = DOMAINS["warehouse"]
    small = CONFIGS / "warehouse" / "hsnac_small.yaml"
    checkpoint = tmp_path / "tiny"
    train_and_save(tiny, ["training.iterations=1", *LAYOUT_FREE], 1, checkpoint)
    saved = {mid: load_module(checkpoint, mid).state_dict() for mid in module_ids(checkpoint)}

    base = ["training.iterations=1", "training.seed=3", *LAYOUT_FREE, f"training.init_from={checkpoint}"]
    with pytest.raises(ConfigError, match=r"training\.init_from: module .* critic\.0\.0\.weight .*init_from_mismatch"):
        built(small, base).stop()

    algo = built(small, [*base, "training.init_from_mismatch=fresh"])
    try:
        learner, runner = learner_states(algo), runner_states(algo)
    finally:
        algo.stop()
    for mid, state in learner.items():
        fresh = sorted(k for k, v in state.items() if not equal(v, saved[mid][k]))
        # only the critics' parameters whose shape grew with the layout (the manager's value head has one
        # output per worker) start fresh; every actor parameter is the tiny run's
        assert fresh and all(k.startswith("critic.") for k in fresh), (mid, fresh)
        assert all(tuple(state[k].shape) != tuple(saved[mid][k].shape) for k in fresh), (mid, fresh)
        actor = [k for k in state if not k.startswith("critic.")]
        assert actor and all(equal(runner[mid][k], saved[mid][k]) for k in actor), mid


def coopmarl(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "rllib_ext", *args], capture_output=True, text=True, timeout=600, cwd=cwd
    )


def test_the_cli_reads_a_relative_init_from_and_refuses_a_missing_one(tmp_path):
    config, small = DOMAINS["maintenance"]
    checkpoint = tmp_path / "start"
    train_and_save(config, ["training.iterations=1", *small], 1, checkpoint)

    missing = coopmarl("train", str(config), "--set", f"training.init_from={tmp_path / 'nothing'}")
    assert missing.returncode == 2 and "training.init_from" in missing.stderr, missing.stderr[-2000:]
    assert "Started a local Ray instance" not in missing.stderr  # refused before Ray starts

    # relative to the working directory of coopmarl, not of the trial (Tune runs it in its own directory);
    # rates of 1e-12: a step moves no weight by more than about 1e-12, so the trial's final weights are the
    # ones it started from (a fresh initialisation is 1e-2 away and more)
    sets = [f"training.output_dir={tmp_path / 'out'}", "training.name=ft", "training.iterations=1", *small]
    sets += ["algorithm.actor_lr=1e-12", "algorithm.critic_lr=1e-12", "training.init_from=start"]
    run = coopmarl("train", str(config), *[a for s in sets for a in ("--set", s)], "--json", cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    final = next((tmp_path / "out" / "ft").glob("*/checkpoint_*"))
    record = json.loads((final / INIT_FROM_FILE).read_text())  # what it loaded, in each checkpoint of the run
    assert record == {"init_from": str(checkpoint.resolve()), "kept_fresh": {"shared": []}}
    saved, trained = load_module(checkpoint).state_dict(), load_module(final).state_dict()
    assert saved.keys() == trained.keys()
    assert all(torch.allclose(trained[k], saved[k], rtol=0, atol=1e-9) for k in saved)
