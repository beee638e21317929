"""Warehouse life cycle on real checkpoints: export -> Ray-free infer, evaluate --plot, coopmarl plot.

One tiny sweep (hsnac_tiny.yaml, 1 iteration, ``model.hierarchy`` in
{hsnac, snac}) gives an HSNAC and a SNAC checkpoint; the artefacts must hold
no critic tensor, act like the RLModules on the same observations of the
numpy view, and run under ``coopmarl infer`` in a Python where ``import ray``
fails.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from ray.rllib.core.columns import Columns

from envs.common.config import ConfigError, from_mapping
from envs.warehouse.core import WarehouseConfig
from envs.warehouse.hierarchy import WarehouseHierarchy, agent_type
from rllib_ext.checkpoints import load_experiment, load_module
from rllib_ext.deploy import read_metadata
from rllib_ext.export import export
from rllib_ext.warehouse.config import hierarchy_config, model_section
from rllib_ext.warehouse.deploy import ExportedWarehousePolicy, infer
from tests.rllib.test_lifecycle_export import BLOCK_RAY  # the CLI where `import ray` fails

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "tune_configs" / "warehouse" / "hsnac_tiny.yaml"


def coopmarl(*args, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "rllib_ext", *args], capture_output=True, text=True, timeout=timeout, cwd=REPO
    )


# The same guard as tests/rllib/test_lifecycle_export.py: ray cannot be imported, and must not have been.


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("warehouse_lifecycle")
    raw = yaml.safe_load(TINY.read_text())
    raw["training"] |= {"iterations": 1, "output_dir": str(tmp / "results"), "name": "wh"}
    raw["tune"] = {"grid": {"model.hierarchy": ["hsnac", "snac"]}}
    cfg = tmp / "wh.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    out = coopmarl("tune", str(cfg), "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    exp_dir = Path(json.loads(out.stdout.strip().splitlines()[-1])["experiment_dir"])
    found = {}
    for params in exp_dir.glob("*/params.json"):
        found[json.loads(params.read_text())["grid"]["model.hierarchy"]] = sorted(params.parent.glob("checkpoint_*"))[
            -1
        ]
    assert set(found) == {"hsnac", "snac"}
    return found, exp_dir, tmp


def greedy_agreement(checkpoint, artefact, episodes=2, max_env_steps=150) -> int:
    """Drive the numpy view with the RLModules' greedy actions; the artefact must give the same logits and actions.

    Each episode is cut after ``max_env_steps`` decision points (an untrained policy runs to the time limit).
    """
    experiment = load_experiment(checkpoint)
    view = WarehouseHierarchy(experiment.env.config, hierarchy_config(model_section(experiment)))
    exported = ExportedWarehousePolicy(artefact)
    modules = {mid: load_module(checkpoint, mid) for mid in exported.modules}
    decisions = 0
    for seed in range(episodes):
        obs, _ = view.reset(options={"episode_seed": 500 + seed})
        for _ in range(max_env_steps):
            mine = exported.logits(obs)
            actions = {}
            for mid, module in modules.items():
                agents = [a for a in obs if agent_type(a) == mid]
                if not agents:
                    continue
                batch = {k: torch.from_numpy(np.stack([obs[a][k] for a in agents])) for k in obs[agents[0]]}
                with torch.no_grad():
                    logits = module.forward_inference({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS].numpy()
                for a, row in zip(agents, logits):
                    np.testing.assert_allclose(mine[a], row, rtol=1e-5, atol=1e-5)
                    actions[a] = int(row.argmax())
                    assert int(mine[a].argmax()) == actions[a]
                    decisions += 1
            obs, _, term, trunc, _ = view.step(actions)
            if term["__all__"] or trunc["__all__"]:
                break
    return decisions


@pytest.mark.parametrize("hierarchy", ["hsnac", "snac"])
def test_artefact_is_actor_only_and_acts_like_the_rlmodules(sweep, hierarchy, tmp_path):
    found, _, _ = sweep
    art = tmp_path / "art"
    meta = export(found[hierarchy], art)
    expected = {"manager", "agv", "picker"} if hierarchy == "hsnac" else {"agv", "picker"}
    assert set(meta["modules"]) == expected
    # the TorchScript programs, and the same actors as plain tensors for --weights-only (npz: no safetensors here)
    assert sorted(p.name for p in art.iterdir()) == sorted(
        ["policy.json", *(f"{m}.pt" for m in expected), *(f"{m}.npz" for m in expected)]
    )
    assert meta["hierarchy"]["hierarchy"] == hierarchy
    assert set(meta["agent_to_module"].values()) == expected
    assert meta["agent_to_module"]["agv_1"] == "agv" and meta["agent_to_module"]["picker_0"] == "picker"
    written = json.loads((art / "policy.json").read_text())
    for mid, spec in written["modules"].items():
        full = load_module(found[hierarchy], mid)
        critic = sum(p.numel() for n, p in full.named_parameters() if n.startswith("critic"))
        assert critic > 0  # the checkpoint has a critic ...
        assert not [n for n in spec["parameter_names"] if "critic" in n or "value" in n]  # ... the artefact none
        assert spec["parameters"] == sum(p.numel() for p in full.parameters()) - critic
        program = torch.jit.load(str(art / spec["torchscript"]))
        assert sum(p.numel() for p in program.parameters()) == spec["parameters"]
        assert "elapsed" not in spec["inputs"] and spec["outputs"] == ["logits"]
    assert written["modules"]["agv"]["inputs"] == ["observations", "action_mask", "distance"]
    if hierarchy == "hsnac":
        assert written["modules"]["manager"]["inputs"] == ["observations", "worker", "action_mask"]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny forward passes: on 2 busy cores a second thread only contends
    try:
        assert greedy_agreement(found[hierarchy], art) > 100
    finally:
        torch.set_num_threads(threads)


def test_cli_export_then_infer_without_ray_matches_evaluate(sweep, tmp_path):
    found, _, tmp = sweep
    art = tmp_path / "art"
    out = coopmarl("export", str(found["hsnac"]), str(art), "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads(out.stdout)["modules"]["manager"]["torchscript"] == "manager.pt"
    res = subprocess.run(
        [
            sys.executable,
            "-c",
            BLOCK_RAY,
            "infer",
            str(art),
            "--env",
            str(tmp / "wh.yaml"),
            "--episodes",
            "2",
            "--json",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    inferred = json.loads(res.stdout)
    assert inferred["policy"] == "exported-greedy" and inferred["episodes"] == 2
    table = ("agv_pick_rate", "picker_pick_rate", "agv_distance_m", "picker_distance_m", "agv_idle_s", "picker_idle_s")
    assert set(table) <= set(inferred["metrics"])
    png = tmp_path / "similarity.png"
    ev = coopmarl("evaluate", str(found["hsnac"]), "--episodes", "2", "--json", "--quiet", "--plot", str(png))
    assert ev.returncode == 0, ev.stderr[-3000:]
    assert png.is_file() and png.stat().st_size > 1000
    evaluated = json.loads(ev.stdout)["metrics"]
    for name in table:
        assert inferred["metrics"][name]["mean"] == pytest.approx(evaluated[name]["mean"], abs=1e-9), name


def test_snac_artefact_infers_without_ray_and_refuses_another_layout(sweep, tmp_path):
    found, _, tmp = sweep
    art = tmp_path / "art"
    assert coopmarl("export", str(found["snac"]), str(art)).returncode == 0
    res = subprocess.run(
        [sys.executable, "-c", BLOCK_RAY, "infer", str(art), "--episodes", "1", "--json", "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert json.loads(res.stdout)["metrics"]["picker_pick_rate"]["n"] == 1
    # a warehouse with another number of AGVs changes every input: exit 2 naming the field
    bad = tmp_path / "bad.yaml"
    raw = yaml.safe_load((tmp / "wh.yaml").read_text())
    raw["env"]["config"]["num_agvs"] = 3
    bad.write_text(yaml.safe_dump(raw))
    res = subprocess.run(
        [sys.executable, "-c", BLOCK_RAY, "infer", str(art), "--env", str(bad), "--episodes", "1"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
    )
    assert res.returncode == 2 and "env.config.num_agvs" in res.stderr, res.stderr[-2000:]
    # in process: a warehouse of the same shape (fewer orders) runs; more sectors changes the inputs
    meta = read_metadata(art)
    config = from_mapping(WarehouseConfig, meta["env"]["config"])
    fewer = infer(meta, art, dataclasses.replace(config, num_orders=2), 1, 0)
    assert fewer["metrics"]["orders_delivered"]["mean"] <= 2
    with pytest.raises(ConfigError, match="env.config.num_sectors"):
        infer(meta, art, dataclasses.replace(config, num_sectors=4), 1, 0)


def test_plot_draws_the_warehouse_panels_with_the_heuristics(sweep, tmp_path):
    _, exp_dir, _ = sweep
    png = tmp_path / "curves.png"
    out = coopmarl("plot", str(exp_dir), "--out", str(png), "--heuristic-episodes", "2", "--json")
    assert out.returncode == 0, out.stderr[-3000:]
    assert png.is_file() and png.stat().st_size > 1000
    rows = {r["policy"]: r for r in json.loads(out.stdout)["rows"]}
    assert {"fm", "pdm"} <= set(rows) and len(rows) == 4  # two learned groups (hsnac, snac) and two heuristics
    for name in ("fm", "pdm"):
        assert rows[name]["picker_pick_rate"][0] > 0
        assert np.isfinite(rows[name]["episode_return"][0])
    assert "picker pick rate" in png.with_suffix(".md").read_text()
