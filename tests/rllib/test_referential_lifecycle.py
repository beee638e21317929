"""Referential wing life cycle: train -> export -> infer without Ray -> evaluate / plot, game and carousel.

Two real trainings through the CLI (the shipped ``eccles_digits.yaml`` and a
tiny multi-head carousel from ``eccles_multi_head.yaml``), then: the exported
programs give the RLModules' greedy messages and answers on the same images
(every head of the multi-head agents), hold only what inference uses, run in a
Python where ``import ray`` fails, and score exactly what ``coopmarl evaluate``
scores on the same games.
"""

import json
import math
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
MNIST = str((REPO / ".." / "shared" / "data" / "mnist").resolve())
EVAL_GAMES = 100  # env.config.eval_batch_size: games per pair per evaluate / infer episode

RUNS = {
    "referential": (
        "tune_configs/referential/eccles_digits.yaml",
        ["training.iterations=2", "algorithm.eval_games=100"],
    ),
    # E = 384: the run stops at episode 640, inside the rotation, so the current pairs are not the original ones
    "carousel": (
        "tune_configs/carousel/eccles_multi_head.yaml",
        [
            "training.iterations=2",
            "env.config.episodes_per_partner=384",
            "algorithm.updates_per_iteration=5",
            "algorithm.eval_games=100",
            "algorithm.pairwise_games=20",
        ],
    ),
}


CLI = [sys.executable, "-m", "rllib_ext"]
NO_RAY = [sys.executable, "-c", BLOCK_RAY]  # the CLI in a Python where `import ray` fails


def parallel(*commands, timeout=600):
    """Run the commands side by side (the machine has 2 cores; each spends most of its time importing)."""
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO) for c in commands]
    done = []
    for proc in procs:
        stdout, stderr = proc.communicate(timeout=timeout)
        done.append(subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr))
    return done


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Both trainings side by side (one process each), then one export of each."""
    from rllib_ext.export import export

    tmp = tmp_path_factory.mktemp("reflife")
    commands = []
    for kind, (config, overrides) in RUNS.items():
        cmd = [
            *CLI,
            "train",
            str(REPO / config),
            "--json",
            "--set",
            f"training.output_dir={tmp / 'results'}",
            "--set",
            f"training.name={kind}",
            "--set",
            "training.checkpoint_every=2",
            "--set",
            f"env.config.eval_batch_size={EVAL_GAMES}",
        ]
        for item in overrides:
            cmd += ["--set", item]
        commands.append(cmd)
    out = {}
    for kind, proc in zip(RUNS, parallel(*commands)):
        assert proc.returncode == 0, proc.stderr[-3000:]
        summary = json.loads(proc.stdout.strip().splitlines()[-1])
        art = tmp / f"art_{kind}"
        meta = export(summary["best_checkpoint"], art)
        out[kind] = {"summary": summary, "checkpoint": summary["best_checkpoint"], "art": art, "meta": meta, "tmp": tmp}
    return out


@pytest.fixture(scope="module")
def played(runs):
    """``infer`` (without Ray) and ``evaluate --plot`` of both artefacts / checkpoints, 2 episodes each."""
    kinds = list(runs)
    commands = []
    for kind in kinds:
        run = runs[kind]
        commands.append([*NO_RAY, "infer", str(run["art"]), "--episodes", "2", "--json", "--quiet"])
        commands.append(
            [
                *CLI,
                "evaluate",
                run["checkpoint"],
                "--episodes",
                "2",
                "--json",
                "--quiet",
                "--plot",
                str(run["tmp"] / f"protocol_{kind}.png"),
            ]
        )
    procs = parallel(*commands)
    for proc in procs:
        assert proc.returncode == 0, proc.stderr[-3000:]
    return {
        kind: {
            "infer": json.loads(procs[2 * i].stdout),
            "evaluate": json.loads(procs[2 * i + 1].stdout),
            "png": runs[kind]["tmp"] / f"protocol_{kind}.png",
        }
        for i, kind in enumerate(kinds)
    }


def modules_of(run):
    from rllib_ext.checkpoints import load_module

    meta = run["meta"]
    return {a: load_module(run["checkpoint"], a) for a in meta["speakers"] + meta["listeners"]}


def test_policy_json_records_roles_pairing_images_and_the_input_contract(runs):
    ref, car = runs["referential"]["meta"], runs["carousel"]["meta"]
    assert ref["roles"] == {"speaker": "speaker", "listener": "listener"}
    assert ref["modules"]["speaker"]["inputs"] == ["image"]
    assert ref["modules"]["listener"]["inputs"] == ["image", "message", "message_received"]
    assert ref["modules"]["speaker"]["action_space"] == {"type": "Discrete", "n": 20}
    assert ref["modules"]["listener"]["action_space"] == {"type": "Discrete", "n": 19}
    assert ref["num_messages"] == 20 and ref["image_shape"] == [1, 8, 8] and ref["num_actions"] == 19
    assert ref["image_preprocessing"]["max_value"] == 16.0 and ref["image_preprocessing"]["dataset"] == "digits"
    assert sorted(p.name for p in runs["referential"]["art"].iterdir()) == [
        "listener.npz",
        "listener.pt",
        "policy.json",
        "speaker.npz",
        "speaker.pt",
    ]
    # carousel: 4 pairs of multi-head agents; the pairs at the checkpoint (episode 640, E = 384) are the rotation's
    assert car["speakers"] == [f"speaker_{i}" for i in range(4)] and car["multi_head"] is True
    assert {car["roles"][a] for a in car["listeners"]} == {"listener"}
    pairing = car["pairing"]
    assert pairing["phase_pairings"] == [[0, 1, 2, 3], [1, 2, 3, 0], [0, 1, 2, 3]]
    assert pairing["checkpoint_episode"] == 640 and pairing["checkpoint_phase"] == 1
    assert pairing["at_checkpoint"] == [1, 2, 3, 0] and pairing["original"] == [0, 1, 2, 3]
    for agent, spec in car["modules"].items():
        assert spec["heads"] == 4 and spec["inputs"][-1] == "partner"
        assert spec["self_index"] == int(agent.rsplit("_", 1)[1])
        assert spec["observation_space"]["spaces"]["partner"]["shape"] == [4]


@pytest.mark.parametrize("kind", ["referential", "carousel"])
def test_artefact_holds_exactly_the_parameters_inference_uses(runs, kind):
    run = runs[kind]
    meta = run["meta"]
    assert set(meta["learner_only"]["left_out_tensors"]) == set(meta["agents"])
    assert "message-free" in meta["learner_only"]["reason"]
    text = json.dumps(meta["modules"])
    for word in ("no_message", "critic", "value", "optim", "target"):
        assert word not in text
    for agent, module in modules_of(run).items():
        spec = meta["modules"][agent]
        # every head is reached: each image with every partner id (carousel)
        obs = _obs_for_every_partner(module, 6)
        module.zero_grad()
        logits = module._forward({"obs": obs})["action_dist_inputs"]
        logits.pow(2).sum().backward()
        used = sorted(n for n, p in module.named_parameters() if p.grad is not None and torch.count_nonzero(p.grad))
        assert sorted(spec["parameter_names"]) == used  # nothing the greedy policy does not read, nothing missing
        assert meta["learner_only"]["left_out_tensors"][agent] == sorted(set(module.state_dict()) - set(used))
        program = torch.jit.load(str(run["art"] / spec["torchscript"]))
        names = sorted(n.removeprefix("module.") for n, _ in program.named_parameters())
        assert names == sorted(spec["parameter_names"])
        assert sum(p.numel() for p in program.parameters()) == spec["parameters"]


def _obs_for_every_partner(module, b):
    """``b`` test images, each repeated with every partner id (carousel) and a varied one-hot message."""
    from envs.referential.core import ReferentialConfig, load_split

    data, _ = load_split(ReferentialConfig(split="test"))
    images = torch.from_numpy(data.float_images(np.arange(b)))
    n = max(module.num_partners, 1)
    images = images.repeat_interleave(n, 0)
    obs = {"image": images}
    if "message" in module.observation_space.spaces:
        obs["message"] = torch.eye(module.num_messages)[torch.arange(b * n) % module.num_messages]
        obs["message_received"] = torch.ones(b * n, 1)
    if module.num_partners:
        obs["partner"] = torch.eye(n)[torch.arange(b * n) % n]
    return obs


@pytest.mark.parametrize("kind", ["referential", "carousel"])
def test_exported_programs_give_the_rlmodules_greedy_messages_and_answers(runs, kind):
    from ray.rllib.core.columns import Columns

    from envs.common.config import from_mapping
    from envs.referential.carousel import CarouselConfig
    from envs.referential.core import ReferentialConfig, ReferentialCore
    from rllib_ext.referential.deploy import ExportedAgents
    from rllib_ext.referential.games import play_round

    run = runs[kind]
    meta = run["meta"]
    modules = modules_of(run)
    agents = ExportedAgents(run["art"], meta)
    # 1. per agent, on the same images with every partner id: equal logits, equal argmax
    for agent, module in modules.items():
        obs = _obs_for_every_partner(module, 40)
        with torch.no_grad():
            want = module.forward_inference({Columns.OBS: obs})[Columns.ACTION_DIST_INPUTS].numpy()
        got = agents.programs[agent].logits_for({k: v.numpy() for k, v in obs.items()})
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
        assert np.array_equal(got.argmax(-1), want.argmax(-1))
        if module.multi_head:  # the heads really differ, so a wrong head would have been caught
            per_partner = want.reshape(40, module.num_partners, -1)
            assert not np.allclose(per_partner[:, 0], per_partner[:, 2])
    # 2. whole rounds: the same messages and answers as the RLModules, original and rotated pairs
    cls = CarouselConfig if kind == "carousel" else ReferentialConfig
    config = from_mapping(cls, {**meta["env"]["config"], "split": "test"})
    n = len(meta["speakers"])

    def greedy(mid, obs):
        batch = {Columns.OBS: {k: torch.from_numpy(v) for k, v in obs.items()}}
        with torch.no_grad():
            return modules[mid].forward_inference(batch)[Columns.ACTION_DIST_INPUTS].argmax(-1).numpy()

    pairings = [None] + ([np.array([1, 2, 3, 0]), np.array([2, 3, 0, 1])] if kind == "carousel" else [])
    for pairing in pairings:
        core_a, core_b = (ReferentialCore(config, num_games=50 * n) for _ in range(2))
        core_a.reset(7), core_b.reset(7)
        by_module = play_round(
            core_a,
            n,
            lambda s, o: greedy(meta["speakers"][s], o),
            lambda j, o: greedy(meta["listeners"][j], o),
            pairing,
            kind == "carousel",
        )
        by_program = agents.play(core_b, pairing)
        assert np.array_equal(by_program.messages, by_module.messages)
        assert np.array_equal(by_program.actions, by_module.actions)
        assert np.array_equal(by_program.rewards, by_module.rewards)


@pytest.mark.parametrize("kind", ["referential", "carousel"])
def test_infer_without_ray_scores_what_evaluate_scores_and_evaluate_plots(played, kind):
    inferred, evaluated, png = played[kind]["infer"], played[kind]["evaluate"], played[kind]["png"]
    assert inferred["policy"] == "exported-greedy" and inferred["split"] == evaluated["split"] == "test"
    assert set(inferred["metrics"]) >= {"accuracy", "effective_cardinality"}
    # same games, same greedy agents, same definitions: every per-batch metric is identical
    assert inferred["metrics"] == evaluated["metrics"]
    assert 0.0 <= inferred["metrics"]["accuracy"]["mean"] <= 1.0 and inferred["metrics"]["accuracy"]["n"] == 2
    # c(B) counts the distinct messages of a batch, H(M) (nats) their empirical entropy: per batch
    # H(M) <= log c(B), so mean c(B) >= exp(mean H(M)) (Jensen); c(B) is an integer per speaker and
    # batch (the carousel averages its 4 speakers) and at most |M|; I(M;D) <= H(M)
    m = inferred["metrics"]
    cardinality, entropy = m["effective_cardinality"], m["message_entropy"]["mean"]
    assert cardinality["mean"] >= np.exp(entropy) - 1e-6
    counts = cardinality["mean"] * cardinality["n"] * (4 if kind == "carousel" else 1)
    assert abs(counts - round(counts)) < 1e-6
    assert cardinality["mean"] <= 20  # |M| of both configs (checked against policy.json above)
    assert m["mutual_information"]["mean"] <= entropy + 1e-9
    # evaluate --plot: a real PNG, its path in the JSON
    assert evaluated["plot"] == str(png) and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 10_000
    if kind == "carousel":
        assert inferred["pairwise_reward"] == evaluated["pairwise_reward"]
        current = inferred["current_partners"]
        assert current["pairing"] == [1, 2, 3, 0]
        assert set(current["metrics"]) == set(inferred["metrics"]) and current["metrics"] != inferred["metrics"]
    else:
        assert "pairwise_reward" not in inferred and "current_partners" not in inferred


def test_infer_honours_an_env_config_and_refuses_a_different_observation_layout(runs, played, tmp_path):
    run = runs["referential"]
    cfg = dict(run["meta"]["env"]["config"], split="test")
    ok = tmp_path / "test_split.yaml"
    ok.write_text(yaml.safe_dump({"env": {"name": "referential", "config": cfg}}))
    bad_m = tmp_path / "ten_messages.yaml"
    bad_m.write_text(yaml.safe_dump({"env": {"name": "referential", "config": dict(cfg, num_messages=10)}}))
    bad_shape = tmp_path / "mnist.yaml"
    bad_shape.write_text(
        yaml.safe_dump({"env": {"name": "referential", "config": dict(cfg, dataset="mnist", data_dir=MNIST)}})
    )
    art = str(run["art"])
    given, wrong_m, wrong_shape = parallel(
        [*NO_RAY, "infer", art, "--env", str(ok), "--episodes", "2", "--json", "--quiet"],
        [*NO_RAY, "infer", art, "--env", str(bad_m), "--episodes", "1"],
        [*NO_RAY, "infer", art, "--env", str(bad_shape), "--episodes", "1"],
    )
    assert given.returncode == 0, given.stderr[-2000:]
    assert json.loads(given.stdout)["metrics"] == played["referential"]["infer"]["metrics"]
    assert wrong_m.returncode == 2 and "env.config.num_messages" in wrong_m.stderr, wrong_m.stderr[-2000:]
    assert wrong_shape.returncode == 2 and "env.config.dataset" in wrong_shape.stderr, wrong_shape.stderr[-2000:]


def test_plot_draws_the_comm_curves_from_result_json(runs, tmp_path):
    run = runs["referential"]
    exp_dir = run["summary"]["experiment_dir"]
    (out,) = parallel(
        [*CLI, "plot", exp_dir, "--out", str(tmp_path / "curves.png"), "--json", "--heuristic-episodes", "2"]
    )
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout)
    assert Path(result["figure"]).read_bytes()[:4] == b"\x89PNG"
    final = [
        json.loads(line)
        for line in Path(run["summary"]["best_trial_dir"], "result.json").read_text().splitlines()
        if line.strip()
    ][-1]["comm"]
    learned = result["rows"][0]
    # every panel's result key was found (a missing key would be NaN) and is the last row's value
    assert learned["accuracy"][0] == pytest.approx(final["validation_accuracy"])
    assert learned["effective_cardinality"][0] == pytest.approx(final["effective_cardinality"])
    assert learned["mean_reward"][0] == pytest.approx(final["train_reward"])
    heuristics = {r["policy"]: r for r in result["rows"][1:]}
    assert set(heuristics) == {"oracle", "no_communication"}
    assert (
        heuristics["oracle"]["accuracy"][0] == 1.0 and heuristics["no_communication"]["effective_cardinality"][0] == 1.0
    )
    assert all(not math.isnan(v[0]) for r in result["rows"] for k, v in r.items() if k not in ("policy", "seeds"))


def test_module_settings_have_one_reader_with_the_model_sections_defaults(runs):
    from envs.common.config import ConfigError
    from rllib_ext.referential.config import CommModelSection, CommModuleConfig

    section = CommModelSection()
    partial = CommModuleConfig.from_model_config({"image_shape": [1, 8, 8], "num_messages": 5, "fcnet_hiddens": [1]})
    assert (partial.head_hidden, partial.multi_head) == (section.head_hidden, section.multi_head)
    assert (partial.num_partners, partial.self_index, partial.image_shape) == (0, 0, (1, 8, 8))
    with pytest.raises(ConfigError, match="image_shape"):
        CommModuleConfig.from_model_config({"num_messages": 5})
    with pytest.raises(ConfigError, match="multi_head"):
        CommModuleConfig.from_model_config({"image_shape": [1, 8, 8], "num_messages": 5, "multi_head": True})
    # what the builder wrote into the checkpoint is what the module reads back
    for agent, module in modules_of(runs["carousel"]).items():
        assert module.settings == CommModuleConfig.from_model_config(module.model_config)
        assert module.settings.to_model_config() == dict(module.model_config)
        assert (module.settings.num_partners, module.settings.multi_head, module.settings.head_hidden) == (4, True, 256)
        assert module.settings.self_index == int(agent.rsplit("_", 1)[1])
