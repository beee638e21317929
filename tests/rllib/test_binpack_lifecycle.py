"""Bin packing, train -> export -> infer without Ray: the artefact plays what ``coopmarl evaluate`` plays.

One tiny AlphaZero run (``alphazero_tiny.yaml``, 2 iterations). Its evaluation
search is made weak on purpose (``eval_simulations: 3`` and a playout mix of
0.5, both read only by ``coopmarl evaluate``/``infer``, never by training): with
the default 16 simulations every 6 x 6 instance is packed optimally and equal
metrics would prove nothing; with random playouts in the leaf values the
comparison also covers the seeded randomness of the search.
"""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from tests.rllib.test_lifecycle_export import BLOCK_RAY

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "tune_configs" / "binpack" / "alphazero_tiny.yaml"
EVAL_SETTINGS = ["--set", "algorithm.eval_simulations=3", "--set", "algorithm.eval_rollout_mix=0.5"]


def coopmarl(*args, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "rllib_ext", *args], capture_output=True, text=True, timeout=timeout, cwd=REPO
    )


def cli(capsys, *args):
    """``coopmarl ARGS`` in this process (torch and ray are loaded already): (exit code, stdout, stderr)."""
    from rllib_ext.cli import main

    capsys.readouterr()
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def infer_without_ray(*args):
    res = subprocess.run(
        [sys.executable, "-c", BLOCK_RAY, "infer", *map(str, args), "--json", "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
    )
    return res


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bp")
    out = coopmarl(
        "train",
        str(TINY),
        "--json",
        "--set",
        f"training.output_dir={tmp}",
        "--set",
        "training.name=run",
        *EVAL_SETTINGS,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    art = tmp / "art"
    from rllib_ext.cli import main

    assert main(["export", summary["best_checkpoint"], str(art), "--json"]) == 0
    return Path(summary["best_checkpoint"]), Path(summary["experiment_dir"]), art


def test_artefact_is_the_whole_network_with_the_evaluation_search(trained):
    from rllib_ext.binpack.deploy import ExportedPolicyValue
    from rllib_ext.checkpoints import load_experiment, load_module

    checkpoint, _, art = trained
    # onnx is not installed here; the plain tensors for --weights-only are .npz without safetensors
    assert sorted(p.name for p in art.iterdir()) == ["default_policy.npz", "default_policy.pt", "policy.json"]
    meta = json.loads((art / "policy.json").read_text())
    spec = meta["modules"]["default_policy"]
    module = load_module(checkpoint, "default_policy")
    # no learner-only part: the value head is exported, every parameter of the module is in the artefact
    assert spec["parameter_names"] == [n for n, _ in module.net.named_parameters()]
    assert "value.weight" in spec["parameter_names"] and meta["learner_only"]["parts"] == []
    assert spec["parameters"] == sum(p.numel() for p in module.parameters())
    assert spec["network"]["channels"] == [8, 8] and spec["network"]["hidden"] == 32
    assert spec["inputs"] == ["observations", "action_mask"] and spec["outputs"] == ["logits", "value"]
    # the evaluation search and the checkpoint's Ranked-Reward buffer
    section = load_experiment(checkpoint).sections["algorithm"]
    search = meta["action_selection"]["search"]
    assert meta["action_selection"]["mode"] == "search" and meta["infer_modes"] == ["search", "network"]
    assert (search["num_simulations"], search["rollout_mix"], search["c_puct"], search["keep_best"]) == (
        3,
        0.5,
        section.c_puct_for_evaluation,
        section.eval_keep_best,
    )
    assert search["terminal_value"] == "ranked"
    saved = json.loads((checkpoint / "alphazero_state.json").read_text())["ranked_reward"]
    assert search["ranked_reward"]["values"] == saved["values"] and len(saved["values"]) == 16
    # the program computes the module's logits and value bit for bit, at any batch size
    from envs.binpack import BinPackCore

    program = ExportedPolicyValue(art)
    obs, masks = [], []
    for s in range(9):
        core = BinPackCore(load_experiment(checkpoint).env.config)
        core.reset(s)
        for _ in range(s % 3):  # a few different states
            core.apply(core.legal_actions()[-1])
        obs.append(core.observation())
        masks.append(core.action_mask().astype(np.float32))
    obs_t, masks_t = torch.from_numpy(np.stack(obs)), torch.from_numpy(np.stack(masks))
    with torch.no_grad():
        for b in (1, 4, 9):
            for got, want in zip(program(obs_t[:b], masks_t[:b]), module.net(obs_t[:b], masks_t[:b])):
                assert torch.equal(got, want)


def test_network_mode_acts_like_the_rlmodule_greedy_policy(trained):
    """Step instances with the RLModule's greedy actions (forward_inference); the artefact's agree at every state."""
    from ray.rllib.core.columns import Columns

    from envs.binpack import BinPackCore
    from rllib_ext.binpack.deploy import ExportedPolicyValue
    from rllib_ext.checkpoints import load_experiment, load_module

    checkpoint, _, art = trained
    module, config = load_module(checkpoint, "default_policy"), load_experiment(checkpoint).env.config
    exported = ExportedPolicyValue(art)
    states = 0
    for seed in range(30):
        core = BinPackCore(config)
        core.reset(1000 + seed)
        while not core.done:
            obs = core.observation()[None]
            mask = core.action_mask().astype(np.float32)[None]
            with torch.no_grad():
                out = module.forward_inference(
                    {Columns.OBS: torch.from_numpy(obs), "action_mask": torch.from_numpy(mask)}
                )
            action = int(torch.argmax(out[Columns.ACTION_DIST_INPUTS], -1)[0])
            assert int(exported.actions(obs, mask)[0]) == action
            assert core.action_mask()[action] == 1
            core.apply(action)
            states += 1
    assert states >= 90  # 30 instances of up to 4 items


def test_infer_without_ray_reproduces_evaluate_exactly(trained, tmp_path, capsys):
    """``evaluate`` here, ``infer`` in a process where ``import ray`` fails: the same numbers."""
    checkpoint, _, art = trained
    rc, stdout, err = cli(capsys, "evaluate", checkpoint, "--episodes", "20", "--seed", "3", "--json", "--quiet")
    assert rc == 0, err[-3000:]
    evaluated = json.loads(stdout)
    search = infer_without_ray(art, "--episodes", "20", "--seed", "3")
    assert search.returncode == 0, search.stderr[-3000:]
    network = infer_without_ray(art, "--episodes", "20", "--seed", "3", "--mode", "network")
    assert network.returncode == 0, network.stderr[-3000:]
    search, network = json.loads(search.stdout), json.loads(network.stdout)
    assert search["mode"] == "search" and search["policy"] == "exported-alphazero-3sims-greedy"
    assert set(search["metrics"]) >= {"mean_reward", "optimality_ratio", "utilisation"}
    # deterministic given the seed: the same games, so identical numbers (no tolerance)
    assert search["metrics"] == evaluated["metrics"]
    assert network["metrics"] == evaluated["policy_head"]
    # and the stored settings matter: valuing packings by 2r - 1 instead of the buffer plays other games
    other = tmp_path / "art"
    shutil.copytree(art, other)
    meta = json.loads((other / "policy.json").read_text())
    meta["action_selection"]["search"]["terminal_value"] = "reward"
    (other / "policy.json").write_text(json.dumps(meta))
    rc, stdout, err = cli(capsys, "infer", other, "--episodes", "20", "--seed", "3", "--json", "--quiet")
    assert rc == 0, err[-3000:]
    assert json.loads(stdout)["metrics"] != evaluated["metrics"]


def test_bad_artefacts_modes_and_envs_exit_2(trained, tmp_path, capsys):
    _, _, art = trained
    bad = tmp_path / "art"
    shutil.copytree(art, bad)
    rc, _, err = cli(capsys, "infer", str(bad), "--episodes", "1", "--mode", "tree")
    assert rc == 2 and "--mode" in err and "'search', 'network'" in err, err
    small = tmp_path / "five.yaml"
    small.write_text(
        yaml.safe_dump(
            {
                "env": {
                    "name": "binpack",
                    "config": {"bin_height": 6, "bin_width": 6, "num_items": 5, "optimum_low": 2, "optimum_high": 6},
                }
            }
        )
    )
    rc, _, err = cli(capsys, "infer", str(bad), "--env", str(small), "--episodes", "1")
    assert rc == 2 and "env.config.num_items" in err, err
    (bad / "default_policy.pt").write_bytes((art / "default_policy.pt").read_bytes()[:100])
    rc, _, err = cli(capsys, "infer", str(bad), "--episodes", "1")
    assert rc == 2 and str(bad / "default_policy.pt") in err, err
    (bad / "default_policy.pt").unlink()
    rc, _, err = cli(capsys, "infer", str(bad), "--episodes", "1")
    assert rc == 2 and str(bad) in err and "default_policy.pt" in err, err
    # a domain artefact that offers no modes: --mode is refused, naming it
    meta = json.loads((art / "policy.json").read_text())
    del meta["infer_modes"]
    shutil.copy(art / "default_policy.pt", bad / "default_policy.pt")
    (bad / "policy.json").write_text(json.dumps(meta))
    rc, _, err = cli(capsys, "infer", str(bad), "--episodes", "1", "--mode", "network")
    assert rc == 2 and "--mode" in err and "no modes" in err, err


def test_evaluate_plot_and_coopmarl_plot(trained, tmp_path, capsys):
    checkpoint, exp_dir, _ = trained
    png = tmp_path / "packings.png"
    rc, stdout, err = cli(capsys, "evaluate", checkpoint, "--episodes", "2", "--json", "--quiet", "--plot", png)
    assert rc == 0, err[-3000:]
    assert json.loads(stdout)["packings_png"] == str(png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    curves = tmp_path / "curves.png"
    rc, stdout, err = cli(capsys, "plot", exp_dir, "--out", curves, "--heuristic-episodes", "10", "--json")
    assert rc == 0, err[-3000:]
    result = json.loads(stdout)
    assert curves.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and Path(result["table"]).is_file()
    rows = {r["policy"]: r for r in result["rows"]}
    assert {"hvraa", "lego"} <= set(rows)
    from envs.binpack import run_baseline
    from envs.common.stats import episode_seeds, summarise
    from rllib_ext.checkpoints import load_experiment

    config = load_experiment(checkpoint).env.config
    direct = summarise(run_baseline(config, "lego", episode_seeds(0, 10)))
    assert rows["lego"]["optimality_ratio"][0] == pytest.approx(direct["optimality_ratio"]["mean"])
    learned = [r for name, r in rows.items() if name.startswith("learned")]
    assert len(learned) == 1 and 0.0 <= learned[0]["mean_reward"][0] <= 1.0


def test_certificate_state_is_a_valid_optimal_packing():
    """The optimum column of the plot: the generator's pieces as a core state (every item, height C*)."""
    from envs.binpack import BinPackConfig, BinPackCore, certificate_state

    core = BinPackCore(BinPackConfig())
    for seed in range(20):
        core.reset(seed)
        core.set_state(certificate_state(core))
        grid = core.item_grid()
        assert core.metrics()["optimality_ratio"] == 1.0 and core.height == core.optimum
        for i in range(core.n):  # every item covers exactly its c x d cells
            assert int((grid == i).sum()) == core.heights[i] * core.durations[i]
        assert int((grid >= 0).sum()) == sum(bin(c).count("1") for c in core.cols)  # the bin holds nothing else


def test_evaluation_search_settings_round_trip_through_policy_json():
    from envs.common.config import ConfigError
    from rllib_ext.binpack.config import AlphaZeroSection
    from rllib_ext.binpack.policy import EvaluationSearch
    from rllib_ext.binpack.ranked_reward import RankedReward

    section = AlphaZeroSection(
        c_puct=1.5,
        eval_c_puct=2.5,
        eval_simulations=7,
        eval_keep_best=True,
        eval_rollout_mix=0.25,
        first_play_value=-0.5,
        reuse_tree=False,
    )
    ranked = RankedReward(5, 0.5, "oldest", [0.2, 0.9, 0.4, 1.0, 0.7, 0.3])  # one evicted on the way in
    search = EvaluationSearch.from_section(section, ranked)
    back = EvaluationSearch.from_json(json.loads(json.dumps(search.to_json())), "policy.json")
    assert back.mcts == search.mcts and back.mcts.exploration == 2.5 and back.mcts.keep_best
    assert (back.num_simulations, back.rollout_mix, back.terminal_value) == (7, 0.25, "ranked")
    assert back.ranked_reward.values == ranked.values == [0.9, 0.4, 1.0, 0.7, 0.3]
    assert [back.value_of_packing()(r) for r in (0.3, 0.7, 0.8, 1.0)] == [
        ranked.expected(r) for r in (0.3, 0.7, 0.8, 1.0)
    ]
    reward = EvaluationSearch.from_section(AlphaZeroSection(eval_terminal_value="reward"), ranked)
    assert reward.to_json()["ranked_reward"] is None  # not needed, not stored
    broken = search.to_json()
    del broken["c_puct"]
    with pytest.raises(ConfigError, match="policy.json: missing key 'c_puct'"):
        EvaluationSearch.from_json(broken, "policy.json")
