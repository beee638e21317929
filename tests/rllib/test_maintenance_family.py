"""Issue 19: one maintenance actor trained on a family of networks (``env.config.family``), for real.

The per-agent view draws each episode's network; RLlib trains the shared local actor and the IAC critic
on the episodes of every size, or the convMAAC critic over each sample's own network; the exported actor
runs on networks of any size, and what is laid out over one network (MAAC's critic, joint samples, graph
and attention actors) is refused naming the key.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from envs.common.config import ConfigError

REPO = Path(__file__).resolve().parents[2]
FAMILY = {"topologies": ["tree", "star"], "min_assets": 5, "max_assets": 14, "branching": [2, 4]}


def raw_config(out: Path, **model) -> dict:
    return {
        "env": {"name": "maintenance", "config": {"include_asset_id": False, "episode_length": 50, "family": FAMILY}},
        "algorithm": {"name": "a2c", "train_batch_size": 200, "minibatch_size": None},
        "model": {"critic": "iac", "actor_hidden": [16, 16], "critic_hidden": [16, 16]} | model,
        "training": {"iterations": 3, "checkpoint_every": 3, "output_dir": str(out), "name": "family"},
    }


def coopmarl(*args):
    return subprocess.run(
        [sys.executable, "-m", "rllib_ext", *args], capture_output=True, text=True, timeout=900, cwd=REPO
    )


@pytest.mark.slow
def test_an_actor_trained_on_a_family_saw_every_size_and_runs_on_networks_outside_it(tmp_path):
    cfg = tmp_path / "family.yaml"
    cfg.write_text(yaml.safe_dump(raw_config(tmp_path / "results")))
    out = coopmarl("train", str(cfg), "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    rows = [json.loads(x) for x in (Path(summary["best_trial_dir"]) / "result.json").read_text().splitlines()]
    steps: dict[str, int] = {}
    for row in rows:
        for agent, n in row["env_runners"]["num_agent_steps_sampled"].items():
            steps[agent] = steps.get(agent, 0) + n
    # asset_0..asset_4 are in every drawn network, the larger ids only in the larger ones
    assert {f"asset_{i}" for i in range(5)} <= set(steps) <= {f"asset_{i}" for i in range(14)}
    assert len(set(steps) - {f"asset_{i}" for i in range(9)}) >= 1
    assert steps["asset_0"] == rows[-1]["env_runners"]["num_env_steps_sampled_lifetime"]
    assert min(steps.values()) < steps["asset_0"]
    assert 0.0 <= rows[-1]["env_runners"]["availability"] <= 1.0

    art = tmp_path / "art"
    exported = coopmarl("export", summary["latest_checkpoint"], str(art), "--json")
    assert exported.returncode == 0, exported.stderr[-3000:]
    meta = json.loads((art / "policy.json").read_text())
    assert meta["agents"] == [f"asset_{i}" for i in range(14)] and meta["env"]["config"]["family"]["max_assets"] == 14

    # one network is named to run on; sizes inside and outside the family, both artefact loaders agree
    results = {}
    for n, topology in ((9, "star"), (30, "tree")):
        env = tmp_path / f"{topology}{n}.yaml"
        env.write_text(
            yaml.safe_dump(
                {
                    "env": {
                        "name": "maintenance",
                        "config": {
                            "topology": topology,
                            "num_assets": n,
                            "crew_limit": max(1, round(2 * n / 9)),
                            "include_asset_id": False,
                            "episode_length": 50,
                        },
                    }
                }
            )
        )
        for loader in ((), ("--weights-only",)):
            run = coopmarl("infer", str(art), str(env), "--episodes", "2", "--json", *loader)
            assert run.returncode == 0, run.stderr[-3000:]
            result = json.loads(run.stdout.strip().splitlines()[-1])
            assert result["num_assets"] == n and result["trained_num_assets"] == 14
            results.setdefault(n, []).append(result["metrics"])
        assert results[n][0] == results[n][1]
        evaluated = coopmarl("evaluate", summary["latest_checkpoint"], "--env", str(env), "--episodes", "2", "--json")
        assert evaluated.returncode == 0, evaluated.stderr[-3000:]
        report = json.loads(evaluated.stdout.strip().splitlines()[-1])
        assert report["num_assets"] == n and report["trained_num_assets"] == 14  # as infer says it

    # without a network there is nothing to run on: exit 2 naming the key
    for cmd in (("infer", str(art)), ("evaluate", summary["latest_checkpoint"])):
        refused = coopmarl(*cmd, "--episodes", "1", "--json")
        assert refused.returncode == 2 and "env.config.family" in refused.stderr, refused.stderr[-2000:]
        assert "Traceback" not in refused.stderr


@pytest.mark.parametrize(
    "model, training, match",
    [
        ({"critic": "maac"}, {}, r"model.critic: 'maac' reads the state by asset position"),
        ({"critic": "convmaac"}, {"sampler": "vector"}, r"training.sampler: 'vector': env.config.family"),
        ({"critic": "convmaac"}, {"agent_view": "joint"}, r"training.agent_view: 'joint': env.config.family"),
        ({"actor": "graph"}, {}, r"model.actor: 'graph' is laid out over one network"),
    ],
)
def test_what_is_laid_out_over_one_network_is_refused_on_a_family(tmp_path, model, training, match):
    import rllib_ext.training as tr
    from rllib_ext.experiment import validate

    raw = raw_config(tmp_path)
    raw["model"] |= model
    raw["training"] |= training
    with pytest.raises(ConfigError, match=match):
        tr.build_algorithm_config(validate(raw))


def test_the_reward_scale_defaults_to_one_on_a_family_whose_view_divides_by_each_draws_size(tmp_path):
    import rllib_ext.training as tr
    from rllib_ext.experiment import validate

    family = tr.build_algorithm_config(validate(raw_config(tmp_path)))
    assert family.env_config["reward_scale"] == 1.0
    one = raw_config(tmp_path)
    one["env"]["config"] = {"topology": "star", "include_asset_id": False}
    assert tr.build_algorithm_config(validate(one)).env_config["reward_scale"] == pytest.approx(1 / 9)


def test_a_family_above_the_graph_critics_size_is_refused_naming_the_key(tmp_path):
    import rllib_ext.training as tr
    from rllib_ext.experiment import validate

    raw = raw_config(tmp_path, critic="convmaac")
    raw["env"]["config"]["family"] = FAMILY | {"max_assets": 65}
    with pytest.raises(ConfigError, match=r"env.config.family.max_assets: 65 is above 64"):
        tr.build_algorithm_config(validate(raw))
    raw["model"]["critic"] = "iac"  # the local critic reads no state: any size
    tr.build_algorithm_config(validate(raw))


@pytest.mark.slow
def test_the_convmaac_critic_trains_on_a_family_reading_each_samples_own_network(tmp_path):
    """RLlib trains the family with the GCN critic; on the learner each sample's value is the convMAAC critic of
    the network that sample was drawn on (its unpadded graph and state), and the graph changes the value."""
    import numpy as np
    import torch
    from ray.rllib.core.columns import Columns

    import rllib_ext.training as tr
    from rllib_ext.experiment import validate
    from rllib_ext.maintenance.modules import GraphEncoder

    raw = raw_config(tmp_path, critic="convmaac", gcn_hidden=8)
    algo = tr.build_algorithm_config(validate(raw)).build_algo()
    try:
        results = [algo.train() for _ in range(2)]
        runner, learner = algo.env_runner, algo.learner_group._learner
        episodes = runner.sample(num_timesteps=200, explore=True)
        batch = learner._learner_connector(
            rl_module=learner.module, batch={}, episodes=episodes, shared_data={}, metrics=learner.metrics
        )["shared"]
        module = learner.module["shared"]
    finally:
        algo.stop()
    stats = results[-1]["learners"]["shared"]
    assert np.isfinite(stats["vf_loss"]) and np.isfinite(stats["policy_loss"])
    obs = {k: torch.as_tensor(np.asarray(v)) for k, v in batch[Columns.OBS].items()}
    assert set(obs) == {"obs", "state", "graph"} and obs["graph"].shape[1:] == (14, 14)
    sizes = (torch.diagonal(obs["graph"], dim1=1, dim2=2) > 0).sum(1)
    rows = [int(torch.nonzero(sizes == n)[0]) for n in sizes.unique()]
    assert len(rows) >= 2  # samples from networks of different sizes in one batch
    with torch.no_grad():
        values = module.compute_values({Columns.OBS: obs})
        encoder, head = module.critic["body"]
        for i in rows:
            n = int(sizes[i])
            graph = obs["graph"][i, :n, :n]
            edge_index = torch.nonzero((graph > 0) & ~torch.eye(n, dtype=torch.bool)).flip(1).T
            one = GraphEncoder(9, n, edge_index, encoder.encoder[0].out_features, 8)
            one.load_state_dict(encoder.state_dict())
            alone = module.critic["value"](head(one(obs["state"][i : i + 1, :n, :9]))).reshape(())
            assert torch.allclose(values[i], alone, atol=1e-5), (n, values[i], alone)
        other = dict(obs, graph=obs["graph"][rows[1]].expand_as(obs["graph"]).contiguous())
        assert not torch.allclose(module.compute_values({Columns.OBS: other})[rows[0]], values[rows[0]])
    # the GCN runs once per env step (every agent of a step holds the same state): same values, same gradients
    assert len(torch.unique(obs["state"].reshape(len(sizes), -1), dim=0)) < len(sizes) / 4
    params = list(module.critic.parameters())
    once = torch.autograd.grad(module.compute_values({Columns.OBS: obs}).square().mean(), params)
    encoder, head = module.critic["body"]
    every = module.critic["value"](head(encoder.graph_forward(obs["state"][..., :9], obs["graph"]))).reshape(-1)
    assert torch.allclose(every, values, atol=1e-6)
    for a, b in zip(once, torch.autograd.grad(every.square().mean(), params)):
        assert torch.allclose(a, b, atol=1e-6)
