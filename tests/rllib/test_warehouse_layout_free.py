"""Warehouse, ``model.layout_free`` (issue 19's warehouse stretch): HSNAC actors that read only per-target and
per-sector features, exported once and run on a larger warehouse (more aisles, AGVs, pickers and sectors)
without retraining.

One real training of ``hsnac_tiny.yaml`` (2 aisles, 2 AGVs, 1 picker, 2 sectors; two iterations in this
process) is exported and run on ``small.yaml`` (4 aisles, 4 AGVs, 2 pickers, 4 sectors): the TorchScript
programs, the plain-tensor rebuild and the trained RLModules give the same logits there, and ``coopmarl
infer`` plays whole episodes of it. A full (not layout-free) artefact of the same run is still refused on the
larger layout, and so is a layout-free one whose feature width does not match.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from ray.rllib.core.columns import Columns

from envs.common.config import ConfigError, from_mapping
from envs.warehouse.core import WarehouseConfig
from envs.warehouse.hierarchy import HierarchyConfig, WarehouseHierarchy, agent_type
from rllib_ext.checkpoints import load_module
from rllib_ext.experiment import load_experiment
from rllib_ext.export import export, file_hashes
from rllib_ext.warehouse.deploy import ExportedWarehousePolicy
from rllib_ext.warehouse.weights import FREE_MANAGER_KIND, FREE_WORKER_KIND
from tests.rllib.inprocess import train_and_save

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "tune_configs" / "warehouse" / "hsnac_tiny.yaml"
SMALL = REPO / "tune_configs" / "warehouse" / "small.yaml"
LAYOUT_FREE = ["model.action_features=true", "model.layout_free=true", "model.target_layout=legal"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> dict[str, Path]:
    """The checkpoint of two real training iterations (layout-free HSNAC on the tiny preset) and its artefact."""
    tmp = tmp_path_factory.mktemp("warehouse_layout_free")
    checkpoint = tmp / "checkpoint"
    results = train_and_save(TINY, ["training.iterations=2", *LAYOUT_FREE], 2, checkpoint)
    assert set(results[-1]["learners"]) >= {"manager", "agv", "picker"}  # every module was trained
    export(checkpoint, tmp / "art")
    return {"checkpoint": checkpoint, "art": tmp / "art"}


def small_view(art: Path) -> WarehouseHierarchy:
    """The numpy view of the small preset, cut into decisions as the artefact was trained."""
    meta = json.loads((art / "policy.json").read_text())
    config = load_experiment(SMALL, []).env.config
    return WarehouseHierarchy(config, from_mapping(HierarchyConfig, meta["hierarchy"]))


def observations(view: WarehouseHierarchy, policy, max_env_steps: int = 80):
    """Observation dicts of one real episode of ``view`` driven by ``policy``'s greedy actions (cut short)."""
    obs, _ = view.reset(options={"episode_seed": 5})
    for _ in range(max_env_steps):
        yield obs
        obs, _, term, trunc, _ = view.step(policy(obs))
        if term["__all__"] or trunc["__all__"]:
            return


def test_the_artefact_reads_no_layout_sized_input(trained):
    meta = json.loads((trained["art"] / "policy.json").read_text())
    assert set(meta["modules"]) == {"manager", "agv", "picker"}
    for mid, spec in meta["modules"].items():
        assert spec["layout_free"] is True
        assert not {"observations", "targets", "worker"} & set(spec["inputs"])
        arch = spec["weights"]["architecture"]
        assert arch["kind"] == (FREE_MANAGER_KIND if mid == "manager" else FREE_WORKER_KIND)
        assert not [n for n in spec["parameter_names"] if n.split(".")[0] in ("trunk", "actor_encoder", "pi")]
    assert meta["modules"]["manager"]["inputs"] == ["action_mask", "sector_features"]
    assert meta["modules"]["agv"]["inputs"] == ["action_mask", "distance", "action_features"]


def test_the_learner_module_acts_without_the_observation_but_values_with_it(trained):
    """The actor's logits ignore ``observations``; the critic (learner only) reads it."""
    meta = json.loads((trained["art"] / "policy.json").read_text())
    tiny = WarehouseHierarchy(
        from_mapping(WarehouseConfig, meta["env"]["config"]), from_mapping(HierarchyConfig, meta["hierarchy"])
    )
    obs, _ = tiny.reset(options={"episode_seed": 3})
    for mid in ("manager", "agv", "picker"):
        rows = [o for a, o in obs.items() if agent_type(a) == mid]
        while not rows:
            obs, _, _, _, _ = tiny.step({a: int(np.flatnonzero(o["action_mask"])[0]) for a, o in obs.items()})
            rows = [o for a, o in obs.items() if agent_type(a) == mid]
        module = load_module(trained["checkpoint"], mid)
        batch = {k: torch.from_numpy(np.stack([r[k] for r in rows])) for k in rows[0]}
        noisy = dict(batch, observations=batch["observations"] + torch.randn_like(batch["observations"]))
        with torch.no_grad():
            a = module._forward({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS]
            b = module._forward({Columns.OBS: noisy})[Columns.ACTION_DIST_INPUTS]
            va = module.compute_values({Columns.OBS: batch})
            vb = module.compute_values({Columns.OBS: noisy})
        assert torch.equal(a, b), mid
        assert not torch.allclose(va, vb), mid  # the critic's trunk reads the observation


def test_programs_weights_and_modules_agree_on_a_larger_layout(trained):
    art = trained["art"]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny forward passes: on 2 busy cores a second thread only contends
    try:
        _agree_on_the_small_preset(trained, art)
    finally:
        torch.set_num_threads(threads)


def _agree_on_the_small_preset(trained, art: Path) -> None:
    program, rebuilt = ExportedWarehousePolicy(art), ExportedWarehousePolicy(art, weights_only=True)
    modules = {mid: load_module(trained["checkpoint"], mid) for mid in ("manager", "agv", "picker")}
    view = small_view(art)
    assert (view.core.V, view.core.P, view.core.config.num_sectors) == (4, 2, 4)  # tiny: 2, 1, 2
    seen = dict.fromkeys(modules, 0)
    for obs in observations(view, program):
        mine, theirs = rebuilt.logits(obs), program.logits(obs)
        assert set(mine) == set(obs)  # every acting agent of the larger layout got its type's module
        for agent, row in obs.items():
            mid = agent_type(agent)
            batch = {k: torch.from_numpy(v[None]) for k, v in row.items()}
            with torch.no_grad():
                direct = modules[mid]._forward({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS][0].numpy()
            assert direct.shape == row["action_mask"].shape
            np.testing.assert_allclose(theirs[agent], direct, rtol=1e-5, atol=1e-5)
            np.testing.assert_allclose(mine[agent], direct, rtol=1e-5, atol=1e-5)
            legal = row["action_mask"] > 0
            assert legal[int(np.argmax(theirs[agent]))]  # a masked action never wins
            seen[mid] += 1
    assert min(seen.values()) > 0, seen


def test_cli_infer_plays_the_larger_layout_and_refuses_a_feature_width_change(trained, tmp_path, capsys):
    from rllib_ext.cli import main

    art = trained["art"]
    capsys.readouterr()
    assert main(["infer", str(art), str(SMALL), "--episodes", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["episodes"] == 1 and out["metrics"]["episode_time_s"]["mean"] > 0
    # a layout-free artefact whose per-target features were 9 wide cannot read the 8 this env gives
    edited = tmp_path / "edited"
    shutil.copytree(art, edited)
    meta = json.loads((edited / "policy.json").read_text())
    meta["modules"]["agv"]["observation_space"]["spaces"]["action_features"]["shape"][-1] = 9
    meta["files"] = file_hashes(edited)
    (edited / "policy.json").write_text(json.dumps(meta))
    capsys.readouterr()
    assert main(["infer", str(edited), str(SMALL), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "modules['agv']: 'action_features' has shape" in err and "a layout-free actor fixes" in err


def test_a_full_actor_is_still_refused_on_another_layout(tmp_path, capsys):
    """The same run without ``layout_free``: its actors read the layout-sized observation."""
    from rllib_ext.cli import main

    train_and_save(TINY, ["training.iterations=1", "model.action_features=true"], 1, tmp_path / "checkpoint")
    export(tmp_path / "checkpoint", tmp_path / "art")
    assert not any(
        s["layout_free"] for s in json.loads((tmp_path / "art" / "policy.json").read_text())["modules"].values()
    )
    capsys.readouterr()
    assert main(["infer", str(tmp_path / "art"), str(SMALL), "--episodes", "1"]) == 2
    assert "env.config.aisles: 4 changes the observation/action layout" in capsys.readouterr().err


def test_layout_free_needs_the_per_target_features():
    with pytest.raises(ConfigError, match="layout_free.*requires action_features: true"):
        load_experiment(TINY, ["model.layout_free=true", "model.action_features=false"])
