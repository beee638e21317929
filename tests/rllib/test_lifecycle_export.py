"""Export -> infer: the actor-only artefact acts like the checkpoint's RLModule, and runs without Ray."""

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]


def coopmarl(*args, timeout=600, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "rllib_ext", *args], capture_output=True, text=True, timeout=timeout, cwd=cwd
    )


@pytest.fixture(scope="module")
def checkpoints(maintenance_checkpoints):
    """An FCN actor and an LSTM actor, one iteration each (tests/conftest.maintenance_checkpoints).

    Observations carry no asset id, so both actors can run on networks of other sizes."""
    found = {kind: maintenance_checkpoints[kind] for kind in ("fcn", "lstm")}
    return found, maintenance_checkpoints["config"].parent


def greedy_rollout_agreement(checkpoint, artefact, episodes=2):
    """Step the simulator with the RLModule's greedy actions; compare the artefact's on every step."""
    from ray.rllib.core.columns import Columns

    from envs.maintenance import MaintenanceCore
    from rllib_ext.checkpoints import load_experiment, load_module
    from rllib_ext.maintenance.deploy import ExportedPolicy

    module, experiment = load_module(checkpoint), load_experiment(checkpoint)
    exported = ExportedPolicy(artefact)
    core = MaintenanceCore(experiment.env.config)
    n = experiment.env.config.num_assets
    steps = 0
    for seed in range(episodes):
        core.reset(100 + seed)
        exported.reset()
        state = None
        if module.use_lstm:
            state = {k: torch.from_numpy(v).unsqueeze(0).repeat(n, 1, 1) for k, v in module.get_initial_state().items()}
        while not core.done:
            obs = torch.from_numpy(np.array(core.obs, dtype=np.float32))
            batch = {Columns.OBS: {"obs": obs.unsqueeze(1) if module.use_lstm else obs}}
            if state is not None:
                batch[Columns.STATE_IN] = state
            with torch.no_grad():
                out = module.forward_inference(batch)
            logits = out[Columns.ACTION_DIST_INPUTS].reshape(n, -1).numpy()
            if state is not None:
                state = out[Columns.STATE_OUT]
            exported_logits = exported.logits(core.obs)  # carries its own LSTM state
            np.testing.assert_allclose(exported_logits, logits, rtol=1e-5, atol=1e-5)
            actions = logits.argmax(-1)
            assert np.array_equal(exported_logits.argmax(-1), actions)
            core.step(actions)
            steps += 1
    return steps


@pytest.mark.parametrize("kind", ["fcn", "lstm"])
def test_artefact_has_no_critic_and_matches_forward_inference(checkpoints, kind, tmp_path):
    from rllib_ext.checkpoints import load_module
    from rllib_ext.export import export

    found, _ = checkpoints
    meta = export(found[kind], tmp_path / "art")
    spec = meta["modules"]["shared"]
    files = sorted(p.name for p in (tmp_path / "art").iterdir())
    # onnx is not installed here; the plain-tensor copy for --weights-only is .npz without safetensors
    assert files == ["policy.json", "shared.npz", "shared.pt"]
    assert meta["agent_to_module"] == {f"asset_{i}": "shared" for i in range(9)}
    assert meta["modules"]["shared"]["action_space"] == {"type": "Discrete", "n": 7}
    assert meta["observation_preprocessing"]["type"] == "none"
    assert {"torch", "ray", "coopmarl"} <= set(meta["versions"])
    # actor only: the full module has critic parameters, the artefact none of them
    full = load_module(found[kind])
    critic = sum(p.numel() for n, p in full.named_parameters() if n.startswith("critic"))
    assert critic > 0
    assert not [n for n in spec["parameter_names"] if n.startswith("critic")]
    assert spec["parameters"] == sum(p.numel() for p in full.parameters()) - critic
    program = torch.jit.load(str(tmp_path / "art" / "shared.pt"))
    assert sum(p.numel() for p in program.parameters()) == spec["parameters"]
    # the model section the actor was built from, as the typed section reads it back
    assert spec["model_config"]["critic"] == "convmaac" and spec["model_config"]["gcn_impl"] == "sparse"
    assert spec["model_config"]["use_lstm"] is (kind == "lstm") and spec["model_config"]["actor_hidden"] == [32, 32]
    if kind == "lstm":
        assert spec["inputs"] == ["obs", "h", "c"] and spec["recurrent"]["cell_size"] == 16
    else:
        assert spec["inputs"] == ["obs"] and spec["recurrent"] is None
    # every step of two episodes (the LSTM state carried inside the artefact across steps)
    assert greedy_rollout_agreement(found[kind], tmp_path / "art") == 200


def test_lstm_artefact_state_matters(checkpoints, tmp_path):
    """Feeding the same observation twice gives different logits once the state has moved (it is used)."""
    from rllib_ext.export import export
    from rllib_ext.maintenance.deploy import ExportedPolicy

    found, _ = checkpoints
    export(found["lstm"], tmp_path / "art")
    policy = ExportedPolicy(tmp_path / "art")
    obs = np.random.default_rng(0).normal(size=(9, policy.meta["observation"]["shape"][0])).astype(np.float32)
    policy.reset()
    first = policy.logits(obs)
    second = policy.logits(obs)
    assert not np.allclose(first, second)
    policy.reset()
    np.testing.assert_allclose(policy.logits(obs), first, rtol=1e-6)


TRANSFER_TARGETS = [  # (topology, assets, crews): sizes and shapes the actor never saw
    ("star", 9, 2),
    ("complete", 9, 2),
    ("star", 20, 4),
    ("tree", 100, 22),
    ("tree", 1000, 222),
]


@pytest.mark.parametrize("kind", ["fcn", "lstm"])
def test_an_id_free_actor_runs_on_networks_of_any_size_and_shape(checkpoints, kind, tmp_path):
    """Issue 19: the parameter-shared local actor trained on the 9-asset star runs on every asset of
    any network; on each one it computes what the RLModule computes for that asset's observation."""
    from ray.rllib.core.columns import Columns

    from envs.maintenance import MaintenanceConfig, MaintenanceCore
    from rllib_ext.checkpoints import load_module
    from rllib_ext.deploy import infer
    from rllib_ext.export import export
    from rllib_ext.maintenance.deploy import ExportedPolicy

    found, _ = checkpoints
    art = tmp_path / "art"
    export(found[kind], art)
    module = load_module(found[kind])
    for topology, n, crews in TRANSFER_TARGETS:
        config = MaintenanceConfig(
            topology=topology, num_assets=n, crew_limit=crews, include_asset_id=False, episode_length=5
        )
        core = MaintenanceCore(config)
        core.reset(7)
        policy = ExportedPolicy(art, num_assets=n)
        policy.reset()
        assert policy.agents == [f"asset_{i}" for i in range(n)]
        obs = torch.from_numpy(np.array(core.obs, dtype=np.float32))
        batch = {Columns.OBS: {"obs": obs.unsqueeze(1) if module.use_lstm else obs}}
        if module.use_lstm:
            batch[Columns.STATE_IN] = {
                k: torch.from_numpy(v).unsqueeze(0).repeat(n, 1, 1) for k, v in module.get_initial_state().items()
            }
        with torch.no_grad():
            expected = module.forward_inference(batch)[Columns.ACTION_DIST_INPUTS].reshape(n, -1).numpy()
        np.testing.assert_allclose(policy.logits(core.obs), expected, rtol=1e-5, atol=1e-5)
        result = infer(art, "maintenance", config, episodes=1, seed=3)
        assert (result["num_assets"], result["trained_num_assets"]) == (n, 9)
        assert result["metrics"]["availability"]["n"] == 1
    # a policy whose observations held the asset id has no meaning on other sizes: refused, naming why
    meta = json.loads((art / "policy.json").read_text())
    meta["env"]["config"]["include_asset_id"] = True
    (art / "policy.json").write_text(json.dumps(meta))
    from envs.common.config import ConfigError

    with pytest.raises(ConfigError, match="num_assets: 20 .*include_asset_id: true"):
        ExportedPolicy(art, num_assets=20)


BLOCK_RAY = textwrap.dedent("""
    import sys

    class BlockRay:
        def find_spec(self, name, path=None, target=None):
            if name == "ray" or name.startswith("ray."):
                raise ImportError("import of ray blocked by the test")
            return None

    sys.meta_path.insert(0, BlockRay())
    try:
        import ray  # noqa: F401
    except ImportError:
        pass
    else:
        raise SystemExit("the ray block does not work")
    from rllib_ext.cli import main
    rc = main(sys.argv[1:])
    assert not [m for m in sys.modules if m == "ray" or m.startswith("ray.")], "ray got imported"
    sys.exit(rc)
""")


def test_cli_export_then_infer_without_ray_matches_evaluate(checkpoints, tmp_path):
    found, tmp = checkpoints
    art = tmp_path / "art"
    out = coopmarl("export", str(found["lstm"]), str(art), "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads(out.stdout)["modules"]["shared"]["torchscript"] == "shared.pt"
    config = tmp / "exp.yaml"
    runs = {}
    for form in (["--env", str(config)], [str(config)], []):
        res = subprocess.run(
            [sys.executable, "-c", BLOCK_RAY, "infer", str(art), *form, "--episodes", "3", "--json", "--quiet"],
            capture_output=True,
            text=True,
            timeout=300,
            cwd=REPO,
        )
        assert res.returncode == 0, res.stderr[-3000:]
        runs[len(form)] = json.loads(res.stdout)
    assert runs[2]["metrics"] == runs[1]["metrics"] == runs[0]["metrics"]
    inferred = runs[2]
    assert inferred["episodes"] == 3 and set(inferred["metrics"]) >= {
        "availability",
        "maintenance_frequency",
        "episode_return",
    }
    ev = coopmarl("evaluate", str(found["lstm"]), "--episodes", "3", "--json", "--quiet")
    assert ev.returncode == 0, ev.stderr[-3000:]
    evaluated = json.loads(ev.stdout)["metrics"]
    for name in ("availability", "maintenance_frequency", "episode_return"):
        assert inferred["metrics"][name]["mean"] == pytest.approx(evaluated[name]["mean"], abs=1e-9)


def test_evaluate_runs_an_id_free_checkpoint_on_another_network_as_its_export_does(checkpoints, tmp_path):
    """``coopmarl evaluate CHECKPOINT --env`` (issue 19): the RLModule on a 30-asset tree, the same greedy
    episodes as the exported artefact on it; an env whose observations do not fit is exit 2 naming --env."""
    found, _ = checkpoints
    tree = tmp_path / "tree.yaml"
    tree.write_text(
        yaml.safe_dump(
            {
                "env": {
                    "name": "maintenance",
                    "config": {"topology": "tree", "num_assets": 30, "crew_limit": 7, "include_asset_id": False},
                }
            }
        )
    )
    ev = coopmarl("evaluate", str(found["lstm"]), "--env", str(tree), "--episodes", "2", "--json", "--quiet")
    assert ev.returncode == 0, ev.stderr[-3000:]
    evaluated = json.loads(ev.stdout)
    assert evaluated["num_assets"] == 30 and evaluated["trained_num_assets"] == 9
    # the heuristics beside it ran on the tree too: its preventive schedule is not star-9's
    star = coopmarl("evaluate", str(found["lstm"]), "--episodes", "2", "--json", "--quiet")
    assert star.returncode == 0, star.stderr[-3000:]
    prev = "preventive"
    assert evaluated["baselines"][prev] != json.loads(star.stdout)["baselines"][prev]
    art = tmp_path / "art"
    assert coopmarl("export", str(found["lstm"]), str(art)).returncode == 0
    res = coopmarl("infer", str(art), "--env", str(tree), "--episodes", "2", "--json", "--quiet")
    assert res.returncode == 0, res.stderr[-3000:]
    inferred = json.loads(res.stdout)["metrics"]
    for name in ("availability", "maintenance_frequency", "episode_return"):
        assert inferred[name]["mean"] == pytest.approx(evaluated["metrics"][name]["mean"], abs=1e-9)
    with_ids = tmp_path / "ids.yaml"  # one-hot asset ids make the observation wider than the trained one
    with_ids.write_text(tree.read_text().replace("include_asset_id: false", "include_asset_id: true"))
    bad = coopmarl("evaluate", str(found["fcn"]), "--env", str(with_ids), "--episodes", "1", "--json")
    assert bad.returncode == 2 and "--env: observations have 39 features" in bad.stderr, bad.stderr[-2000:]
    assert "Traceback" not in bad.stderr and bad.stdout.strip() == ""


def test_bad_checkpoints_and_artefacts_exit_2(checkpoints, tmp_path):
    found, _ = checkpoints
    # missing
    out = coopmarl("export", str(tmp_path / "nope"), str(tmp_path / "a"))
    assert out.returncode == 2 and "nope" in out.stderr
    # foreign: a directory that is not a coopmarl checkpoint
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "rllib_checkpoint.json").write_text("{}")
    out = coopmarl("export", str(foreign), str(tmp_path / "b"))
    assert out.returncode == 2 and "not a coopmarl checkpoint" in out.stderr
    # truncated: the module's weights file cut short
    truncated = tmp_path / "truncated"
    shutil.copytree(found["fcn"], truncated)
    weights = sorted((truncated / "learner_group/learner/rl_module/shared").glob("module_state*"))
    assert weights, "no module state file in the checkpoint"
    weights[0].write_bytes(weights[0].read_bytes()[:50])
    out = coopmarl("export", str(truncated), str(tmp_path / "c"))
    assert out.returncode == 2 and "shared" in out.stderr, out.stderr[-2000:]
    # artefacts: missing, corrupt metadata, truncated TorchScript, mismatched env
    out = coopmarl("infer", str(tmp_path / "noart"), "--episodes", "1")
    assert out.returncode == 2 and "noart" in out.stderr
    from rllib_ext.export import export

    art = tmp_path / "art"
    export(found["fcn"], art)
    bad_env = tmp_path / "five.yaml"  # observations with a one-hot asset id: wider than the trained ones
    bad_env.write_text(
        yaml.safe_dump({"env": {"name": "maintenance", "config": {"topology": "star", "num_assets": 5}}})
    )
    out = coopmarl("infer", str(art), "--env", str(bad_env), "--episodes", "1")
    assert out.returncode == 2 and "include_asset_id" in out.stderr, out.stderr[-2000:]
    (art / "shared.pt").write_bytes((art / "shared.pt").read_bytes()[:100])
    out = coopmarl("infer", str(art), "--episodes", "1")
    assert out.returncode == 2 and "shared.pt" in out.stderr
    (art / "policy.json").write_text("{oops")
    out = coopmarl("infer", str(art), "--episodes", "1")
    assert out.returncode == 2 and "corrupt" in out.stderr
