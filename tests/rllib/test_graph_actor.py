"""Issue 19: the graph-aware decentralised maintenance actor (``model.actor: graph``).

Trained for real (one iteration on the vector sampler), exported, and run on networks of other sizes
and shapes: the artefact (TorchScript and weights-only) computes what the RLModule computes when it is
handed the same network's graph, and each asset's action depends on exactly its k-hop neighbourhood.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]


def coopmarl(*args, cwd=REPO):
    return subprocess.run(
        [sys.executable, "-m", "rllib_ext", *args], capture_output=True, text=True, timeout=900, cwd=cwd
    )


def write_config(path: Path, out: Path, **training) -> Path:
    raw = {
        "env": {"name": "maintenance", "config": {"topology": "star", "include_asset_id": False}},
        "algorithm": {"name": "a2c", "train_batch_size": 400},
        "model": {"actor": "graph", "graph_rounds": 1, "actor_hidden": [16, 16]},
        "training": {"iterations": 1, "checkpoint_every": 1, "output_dir": str(out), "name": "graph"} | training,
    }
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.fixture(scope="module")
def graph_checkpoint(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("graph_actor")
    cfg = write_config(tmp / "graph.yaml", tmp / "results", sampler="vector")
    out = coopmarl("train", str(cfg), "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    return Path(json.loads(out.stdout.strip().splitlines()[-1])["latest_checkpoint"])


def networks():
    """Sizes and shapes the actor never saw, with the thesis's crew ratio."""
    from envs.maintenance import MaintenanceConfig

    ring = [(2 + r, 2 + (r + 1) % 4) for r in range(4)]
    deps = [(2 + r, r % 2) for r in range(4)] + [(6 + b, 2 + b // 3) for b in range(12)]
    yield MaintenanceConfig(topology="star", include_asset_id=False, episode_length=5)
    yield MaintenanceConfig(topology="tree", num_assets=100, crew_limit=22, include_asset_id=False, episode_length=5)
    yield MaintenanceConfig(
        topology="custom",
        num_assets=18,
        crew_limit=4,
        dependencies=tuple(deps),
        network_edges=tuple(deps + ring + [(0, 1)]),
        include_asset_id=False,
        episode_length=5,
    )


def test_graph_actor_artefact_runs_on_any_network_as_the_module_does(graph_checkpoint, tmp_path):
    from ray.rllib.core.columns import Columns

    from envs.maintenance import MaintenanceCore
    from rllib_ext.checkpoints import load_experiment, load_module
    from rllib_ext.deploy import infer
    from rllib_ext.export import export
    from rllib_ext.maintenance.deploy import ExportedPolicy
    from rllib_ext.maintenance.evaluation import evaluate_maintenance

    art = tmp_path / "art"
    meta = export(graph_checkpoint, art)
    spec = meta["modules"]["shared"]
    assert spec["inputs"] == ["obs", "edge_index"] and spec["reads"] == ["obs", "graph"]
    assert spec["actor"] == "graph" and not [n for n in spec["parameter_names"] if n.startswith("critic")]
    assert any(n.startswith("graph_layers.0.") for n in spec["parameter_names"])
    module = load_module(graph_checkpoint)
    for config in networks():
        n = config.num_assets
        core = MaintenanceCore(config)
        core.reset(5)
        obs = torch.from_numpy(np.array(core.obs, dtype=np.float32))
        edges = torch.from_numpy(np.asarray(core.edge_index, dtype=np.int64))
        batch = {Columns.OBS: {"obs": obs.unsqueeze(0), "edge_index": edges, "_joint": True}}
        with torch.no_grad():
            expected = module.forward_inference(batch)[Columns.ACTION_DIST_INPUTS].reshape(n, -1).numpy()
        for weights_only in (False, True):
            policy = ExportedPolicy(art, weights_only=weights_only, num_assets=n)
            got = policy.logits(core.obs, core.edge_index)
            np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)
            with pytest.raises(ValueError, match="needs the network graph"):
                policy.logits(core.obs)
        result = infer(art, "maintenance", config, episodes=1, seed=3)
        assert (result["num_assets"], result["trained_num_assets"]) == (n, 9)
        # `coopmarl evaluate CHECKPOINT --env` (the RLModule, handed this network's graph) plays the same episode
        evaluated = evaluate_maintenance(
            graph_checkpoint, load_experiment(graph_checkpoint), episodes=1, seed=3, heuristics=(), env_config=config
        )
        for name in ("availability", "maintenance_frequency"):
            assert evaluated["metrics"][name]["mean"] == pytest.approx(result["metrics"][name]["mean"], rel=1e-12)


def test_each_asset_hears_exactly_its_k_hop_neighbourhood(graph_checkpoint, tmp_path):
    """Changing one asset's observation moves the logits of that asset and of its graph neighbours
    (1 round of messages) and of no asset farther away; with 2 rounds, also the 2-hop ones."""
    from envs.maintenance import MaintenanceConfig, MaintenanceCore
    from rllib_ext.export import export
    from rllib_ext.maintenance.deploy import ExportedPolicy
    from rllib_ext.maintenance.weights import WeightsActor

    art = tmp_path / "art"
    export(graph_checkpoint, art)
    config = MaintenanceConfig(topology="tree", num_assets=40, crew_limit=9, include_asset_id=False)
    core = MaintenanceCore(config)
    core.reset(11)
    edges = np.asarray(core.edge_index, dtype=np.int64)
    n = config.num_assets
    adjacency = np.eye(n, dtype=bool)
    adjacency[edges[1], edges[0]] = True
    two_hop = (adjacency.astype(int) @ adjacency.astype(int)) > 0
    obs = np.array(core.obs, dtype=np.float32)
    j = int(np.argmax(adjacency.sum(0)))  # the best-connected asset
    moved = obs.copy()
    moved[j] += 3.0

    policy = ExportedPolicy(art, num_assets=n)
    changed = np.abs(policy.logits(moved, edges) - policy.logits(obs, edges)).max(-1) > 1e-6
    assert changed[adjacency[:, j]].all() and not changed[~adjacency[:, j]].any()
    assert 2 < adjacency[:, j].sum() < n // 2  # the check is not vacuous

    torch.manual_seed(0)
    arch = json.loads((art / "policy.json").read_text())["modules"]["shared"]["weights"]["architecture"]
    actor = WeightsActor(arch | {"graph_rounds": 2})
    e = torch.from_numpy(edges)
    with torch.no_grad():
        diff = (actor(torch.from_numpy(moved), edge_index=e) - actor(torch.from_numpy(obs), edge_index=e)).abs()
    changed = diff.max(-1).values.numpy() > 1e-6
    assert changed[two_hop[:, j]].all() and not changed[~two_hop[:, j]].any()
    assert two_hop[:, j].sum() > adjacency[:, j].sum()


def test_graph_actor_is_refused_on_the_per_agent_view(tmp_path):
    cfg = write_config(tmp_path / "bad.yaml", tmp_path / "results")
    out = coopmarl("validate", str(cfg))
    assert out.returncode == 2
    assert "model.actor: 'graph'" in out.stderr and "training.sampler: 'vector'" in out.stderr
    assert "Traceback" not in out.stderr
    out = coopmarl("validate", str(cfg), "--set", "training.sampler=vector", "--set", "model.graph_rounds=5")
    assert out.returncode == 2 and "model.graph_rounds: 5" in out.stderr
    out = coopmarl("validate", str(cfg), "--set", "training.sampler=vector")
    assert out.returncode == 0, out.stderr


def test_graph_propagate_is_pyg_gcn_normalisation_with_self_loops():
    """The actor's message passing equals torch_geometric's gcn_norm propagation, for any batch shape,
    and a TorchScript trace of it made on one graph runs on another size (N and E stay dynamic)."""
    from torch_geometric.nn.conv.gcn_conv import gcn_norm

    from rllib_ext.layers import graph_propagate

    gen = torch.Generator().manual_seed(0)
    for n, e in ((7, 10), (30, 80)):
        edges = torch.randint(0, n, (2, e), generator=gen)
        edges = edges[:, edges[0] != edges[1]]
        x = torch.randn(3, n, 5, generator=gen)
        ei, w = gcn_norm(edges, None, num_nodes=n, add_self_loops=True)
        expected = torch.zeros_like(x).index_add(1, ei[1], x[:, ei[0]] * w[:, None])
        torch.testing.assert_close(graph_propagate(x, edges), expected)
        torch.testing.assert_close(graph_propagate(x[0], edges), expected[0])

    class Propagate(torch.nn.Module):
        def forward(self, x, edge_index):
            return graph_propagate(x, edge_index)

    small = torch.tensor([[0, 1, 1, 2], [1, 0, 2, 1]])
    traced = torch.jit.trace(Propagate(), (torch.randn(3, 4, generator=gen), small))
    x = torch.randn(30, 4, generator=gen)
    torch.testing.assert_close(traced(x, edges), graph_propagate(x, edges))
