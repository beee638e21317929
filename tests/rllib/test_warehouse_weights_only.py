"""Warehouse, ``coopmarl infer --weights-only``: the HSNAC manager and the AGV / picker actors rebuilt from plain
tensors and their JSON architectures act as the TorchScript programs act, load no program and no pickle, and an
edited architecture or weights file is exit 2 naming the file or key.

Two real trainings of ``hsnac_tiny.yaml`` (one iteration each, in this process, as
:func:`tests.rllib.inprocess.train_in_process` does) cover every branch of the rebuilt networks: HSNAC with the
per-target features (the manager's sector scorer, the workers' action scorer and distance bias), and SNAC with
neither, no distance bias and SMDP discounting (an ``elapsed`` entry the actors must not read).
"""

from __future__ import annotations

import json
import pickle
import resource
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from envs.common.config import ConfigError, from_mapping
from envs.warehouse.core import WarehouseConfig
from envs.warehouse.hierarchy import HierarchyConfig, WarehouseHierarchy, agent_type
from rllib_ext.checkpoints import write_experiment
from rllib_ext.experiment import load_experiment
from rllib_ext.export import export, file_hashes
from rllib_ext.warehouse.deploy import ExportedWarehousePolicy
from rllib_ext.warehouse.weights import MANAGER_KIND, MAX_DIM, WORKER_KIND, WeightsModule
from tests.rllib.artefact_edits import arch_edit
from tests.rllib.test_lifecycle_export import BLOCK_RAY  # the CLI where `import ray` fails

#: Prepended to BLOCK_RAY: a CLI in which loading a TorchScript program or a pickle fails too.
BLOCK_PROGRAMS = textwrap.dedent("""
    import pickle
    import torch

    def refuse(*args, **kwargs):
        raise RuntimeError("an artefact program or pickle was loaded")

    torch.jit.load = torch.load = pickle.load = pickle.loads = refuse
""")

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "tune_configs" / "warehouse" / "hsnac_tiny.yaml"
RUNS = {
    "hsnac": ["model.action_features=true"],
    "snac": ["model.hierarchy=snac", "model.distance_bias=false", "model.smdp_discount=true"],
    "legal": ["model.action_features=true", "model.target_layout=legal"],  # HSNAC, workers over slots
    "legal-snac": ["model.hierarchy=snac", "model.action_features=true", "model.target_layout=legal"],
}
MODULES = {
    "hsnac": {"manager", "agv", "picker"},
    "snac": {"agv", "picker"},
    "legal": {"manager", "agv", "picker"},
    "legal-snac": {"agv", "picker"},
}


@pytest.fixture(scope="module")
def artefacts(tmp_path_factory) -> dict[str, Path]:
    """``{hierarchy: artefact directory}`` exported from one real training iteration each."""
    import ray

    from rllib_ext.training import build_algorithm_config

    tmp = tmp_path_factory.mktemp("warehouse_weights")
    ours = not ray.is_initialized()
    out = {}
    try:
        for name, overrides in RUNS.items():
            experiment = load_experiment(TINY, ["training.iterations=1", *overrides])
            algo = build_algorithm_config(experiment).build_algo()
            try:
                result = algo.train()
                checkpoint = tmp / name / "checkpoint"
                algo.save_to_path(str(checkpoint))
            finally:
                algo.stop()
            assert set(result["learners"]) >= MODULES[name]  # every module was trained
            write_experiment(checkpoint, experiment.raw)
            export(checkpoint, tmp / name / "art")
            out[name] = tmp / name / "art"
    finally:
        if ours:
            ray.shutdown()
    return out


def cli(capsys, *args):
    """``coopmarl ARGS`` in this process: (exit code, stdout, stderr)."""
    from rllib_ext.cli import main

    capsys.readouterr()
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def edited(art: Path, tmp: Path, edit, rehash: bool = True) -> Path:
    """A copy of ``art`` changed by ``edit(meta, out)``; re-hashed as a forger would (the hashes are no signature)."""
    out = tmp / "edited"
    shutil.copytree(art, out)
    meta = json.loads((out / "policy.json").read_text())
    edit(meta, out)
    if rehash:
        meta["files"] = file_hashes(out)
    (out / "policy.json").write_text(json.dumps(meta))
    return out


def rewrite_tensors(out: Path, module: str, change) -> None:
    """Replace ``<module>.npz`` by ``change(arrays)`` (a dict name -> array, edited in place)."""
    with np.load(out / f"{module}.npz", allow_pickle=False) as archive:
        arrays = {k: archive[k] for k in archive.files}
    change(arrays)
    np.savez(out / f"{module}.npz", **arrays)


def real_observations(art: Path, policy: ExportedWarehousePolicy, episodes: int = 2, max_env_steps: int = 120):
    """The observation dicts of real episodes of the numpy view ``infer`` runs, driven by ``policy``'s greedy
    actions (each episode cut after ``max_env_steps`` decision points: an untrained policy runs to the time limit)."""
    meta = json.loads((art / "policy.json").read_text())
    view = WarehouseHierarchy(
        from_mapping(WarehouseConfig, meta["env"]["config"]), from_mapping(HierarchyConfig, meta["hierarchy"])
    )
    for episode in range(episodes):
        obs, _ = view.reset(options={"episode_seed": 700 + episode})
        for _ in range(max_env_steps):
            yield obs
            obs, _, term, trunc, _ = view.step(policy(obs))
            if term["__all__"] or trunc["__all__"]:
                break


@pytest.mark.parametrize("hierarchy", ["hsnac", "snac", "legal", "legal-snac"])
def test_export_writes_every_module_as_plain_tensors_with_its_architecture(artefacts, hierarchy):
    from rllib_ext.deploy import sha256

    art = artefacts[hierarchy]
    meta = json.loads((art / "policy.json").read_text())
    assert meta["weights_only"] is True  # every module has weights: the spine offers --weights-only
    assert set(meta["modules"]) == MODULES[hierarchy]
    for mid, spec in meta["modules"].items():
        weights, spaces = spec["weights"], spec["observation_space"]["spaces"]
        assert weights["format"] == "npz" and weights["file"] == f"{mid}.npz"  # safetensors is not installed here
        assert meta["files"][weights["file"]]["sha256"] == sha256(art / weights["file"])
        # every actor parameter under its own name, and nothing of the critic
        assert list(weights["tensors"]) == spec["parameter_names"]
        assert not [n for n in weights["tensors"] if n.startswith("critic")]
        with np.load(art / weights["file"], allow_pickle=False) as archive:
            assert {k: list(archive[k].shape) for k in archive.files} == weights["tensors"]
            assert all(archive[k].dtype == np.float32 for k in archive.files)
        arch = weights["architecture"]
        assert arch["obs_dim"] == spaces["observations"]["shape"][0]
        assert arch["hidden"] == ([32, 32, 32] if mid == "manager" else [16, 16])
        if mid == "manager":
            assert arch["kind"] == MANAGER_KIND
            assert (arch["num_workers"], arch["num_sectors"], arch["sector_features"]) == (3, 2, 18)
            assert arch["num_sectors"] == spec["action_space"]["n"] == spaces["action_mask"]["shape"][0]
        else:
            assert arch["kind"] == WORKER_KIND
            if hierarchy.startswith("legal"):  # slots index the policy head's rows of every target
                assert arch["num_slots"] == spec["action_space"]["n"] == spaces["targets"]["shape"][0]
                assert arch["num_actions"] == spaces["targets"]["high"] + 1 > arch["num_slots"]
                assert spec["inputs"][:2] == ["observations", "targets"]
            else:
                assert arch["num_actions"] == spec["action_space"]["n"] and "num_slots" not in arch
            hsnac = hierarchy != "snac"  # trained with the distance bias and the per-target features
            assert arch["distance_bias"] is hsnac and ("distance_weight" in weights["tensors"]) is hsnac
            assert arch["action_features"] == (8 if hsnac else None)
            assert arch["action_scorer_hidden"] == (32 if hsnac else None)
            assert ("action_scorer.0.weight" in weights["tensors"]) is hsnac
    if hierarchy == "snac":
        assert "elapsed" in meta["modules"]["agv"]["observation_space"]["spaces"]  # SMDP: present, not read


@pytest.mark.parametrize("hierarchy", ["hsnac", "snac", "legal", "legal-snac"])
def test_rebuilt_networks_compute_what_the_programs_compute_on_real_episodes(artefacts, hierarchy):
    art = artefacts[hierarchy]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny forward passes: on 2 busy cores a second thread only contends
    try:
        program, rebuilt = ExportedWarehousePolicy(art), ExportedWarehousePolicy(art, weights_only=True)
        assert (program.loaded_from, rebuilt.loaded_from) == ("torchscript", "weights")
        assert all(isinstance(m, WeightsModule) for m in rebuilt.modules.values())
        assert not any(isinstance(m, WeightsModule) for m in program.modules.values())
        spec = program.meta["modules"]
        for mid, module in rebuilt.modules.items():
            assert [n for n, _ in module.network.named_parameters()] == spec[mid]["parameter_names"]
            assert not [n for n, p in module.network.named_parameters() if p.device.type != "cpu"]
        decisions = dict.fromkeys(MODULES[hierarchy], 0)
        for obs in real_observations(art, program):
            mine, theirs = rebuilt.logits(obs), program.logits(obs)
            assert set(mine) == set(theirs) == set(obs)
            for agent, row in theirs.items():
                np.testing.assert_allclose(mine[agent], row, rtol=1e-6, atol=1e-6)
                assert int(mine[agent].argmax()) == int(row.argmax())
                assert obs[agent]["action_mask"][int(row.argmax())] == 1  # a legal action
                decisions[agent_type(agent)] += 1
            # one agent at a time too (the batch of one module is whoever acts in this step)
            agent = next(iter(obs))
            np.testing.assert_allclose(rebuilt.logits({agent: obs[agent]})[agent], theirs[agent], rtol=1e-6, atol=1e-6)
        assert min(decisions.values()) >= 20, decisions
    finally:
        torch.set_num_threads(threads)


@pytest.mark.parametrize("hierarchy", ["hsnac", "snac", "legal", "legal-snac"])
def test_cli_infer_weights_only_reports_weights_and_the_same_episodes(artefacts, hierarchy):
    """The real ``coopmarl`` command; the weights-only run in a Python where ``import ray``, loading a TorchScript
    program and unpickling fail."""
    art = artefacts[hierarchy]
    args = ["infer", str(art), "--episodes", "2", "--seed", "3", "--json", "--quiet"]
    runs = {}
    for label, prefix, extra in (
        ("program", ["-m", "rllib_ext"], []),
        ("weights", ["-c", BLOCK_PROGRAMS + BLOCK_RAY], ["--weights-only"]),
    ):
        res = subprocess.run(
            [sys.executable, *prefix, *args, *extra], capture_output=True, text=True, timeout=300, cwd=REPO
        )
        assert res.returncode == 0, res.stderr[-3000:]
        runs[label] = json.loads(res.stdout)
    assert (runs["program"]["loaded_from"], runs["weights"]["loaded_from"]) == ("torchscript", "weights")
    assert runs["program"]["metrics"]["picker_pick_rate"]["n"] == 2
    assert runs["weights"]["metrics"] == runs["program"]["metrics"]  # the same episodes: equal numbers, no tolerance
    assert runs["weights"]["hierarchy"] == {"legal": "hsnac", "legal-snac": "snac"}.get(hierarchy, hierarchy)


def test_weights_only_acts_with_the_files_tensors(artefacts, tmp_path):
    """Other tensors in a file, other logits: --weights-only runs the file's weights, not the program's."""
    art = artefacts["snac"]
    rng = np.random.default_rng(1)

    def randomise(meta, out):
        rewrite_tensors(
            out, "picker", lambda a: a.update({k: rng.normal(size=v.shape).astype(np.float32) for k, v in a.items()})
        )

    other = edited(art, tmp_path, randomise)
    original, program, rebuilt = (
        ExportedWarehousePolicy(art),
        ExportedWarehousePolicy(other),
        ExportedWarehousePolicy(other, weights_only=True),
    )
    changed = 0
    for obs in real_observations(art, original, episodes=1, max_env_steps=40):
        unchanged, before, mine = original.logits(obs), program.logits(obs), rebuilt.logits(obs)
        for agent in obs:
            np.testing.assert_array_equal(before[agent], unchanged[agent])  # the program was not touched
            if agent_type(agent) == "agv":  # nor the AGV's tensors: the same function
                np.testing.assert_allclose(mine[agent], before[agent], rtol=1e-6, atol=1e-6)
            else:
                legal = obs[agent]["action_mask"] == 1
                changed += not np.allclose(mine[agent][legal], before[agent][legal])
    assert changed > 0


def test_weights_only_loads_no_program_and_no_pickle(artefacts, monkeypatch):
    from rllib_ext.deploy import infer

    art = artefacts["hsnac"]
    expected = infer(art, None, None, 1, 4)

    def refuse(*args, **kwargs):
        raise RuntimeError("an artefact program or pickle was loaded")

    monkeypatch.setattr(torch.jit, "load", refuse)
    monkeypatch.setattr(torch, "load", refuse)
    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    result = infer(art, None, None, 1, 4, weights_only=True)
    assert result["loaded_from"] == "weights" and result["metrics"] == expected["metrics"]
    # the block does stop the TorchScript path: this test would notice a program being loaded
    with pytest.raises(ConfigError, match="an artefact program or pickle was loaded"):
        infer(art, None, None, 1, 4)


def test_an_absurd_architecture_is_refused_before_anything_is_allocated(artefacts, tmp_path, capsys):
    """16,384-wide manager layers (about 2 GiB of float32 if built) are refused at the tensors, from shapes alone."""
    art = artefacts["hsnac"]

    def huge(meta, out):
        meta["modules"]["manager"]["weights"]["architecture"]["hidden"] = [16384, 16384, 16384]

    bad = edited(art, tmp_path, huge)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    rc, stdout, err = cli(capsys, "infer", bad, "--episodes", "1", "--json", "--quiet", "--weights-only")
    grown_mib = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - peak) / 1024
    assert rc == 2 and stdout == "", err
    assert "modules['manager'].weights.file" in err and "'trunk.0.weight'" in err and "(16384, 42)" in err, err
    assert grown_mib < 256, f"the peak memory grew by {grown_mib:.0f} MiB"


_arch = arch_edit


def _tensor(module, name, change):
    def edit(meta, out):
        rewrite_tensors(out, module, lambda a: change(a, name))

    return edit


def _no_architecture(meta, out):
    del meta["modules"]["picker"]["weights"]["architecture"]


def _delete_file(meta, out):
    (out / "agv.npz").unlink()


def _truncate_file(meta, out):
    path = out / "manager.npz"
    path.write_bytes(path.read_bytes()[:200])


def W(mid):
    return f"modules['{mid}'].weights"


BAD = {
    # the files: the hash check names a file changed behind policy.json's back; a re-hashed one is read or refused
    "file-missing": (_delete_file, False, ["agv.npz", "listed in policy.json"]),
    "file-missing-rehashed": (_delete_file, True, [f"{W('agv')}.file", "'agv.npz' has no SHA-256"]),
    "file-truncated": (_truncate_file, False, ["manager.npz: its SHA-256 does not match"]),
    "file-truncated-rehashed": (_truncate_file, True, ["manager.npz: cannot read the weights"]),
    # tensors that do not fit the architecture
    "tensor-wrong-shape": (
        _tensor("picker", "pi.weight", lambda a, n: a.update({n: np.zeros((16, 15), np.float32)})),
        True,
        [f"{W('picker')}.file", "'pi.weight'", "(16, 15)", "(16, 16)"],
    ),
    "tensor-renamed": (
        _tensor("manager", "trunk.0.weight", lambda a, n: a.update({"encoder.0.weight": a.pop(n)})),
        True,
        [f"{W('manager')}.file", "missing ['trunk.0.weight']", "unexpected ['encoder.0.weight']"],
    ),
    "critic-tensor-added": (
        _tensor("agv", "critic.0.weight", lambda a, n: a.update({n: np.zeros((16, 32), np.float32)})),
        True,
        [f"{W('agv')}.file", "unexpected ['critic.0.weight']"],
    ),
    "tensor-not-float": (
        _tensor("agv", "pi.bias", lambda a, n: a.update({n: a[n].astype(np.int64)})),
        True,
        [f"{W('agv')}.file", "'pi.bias'", "int64"],
    ),
    # architectures that build, but not the file's tensors or not the module's spaces
    "hidden-narrower": (_arch("agv", "hidden", [16, 8]), True, [f"{W('agv')}.file", "'actor_encoder.2.weight'"]),
    "num-actions-not-the-layout": (
        _arch("picker", "num_actions", 17),
        True,
        [f"{W('picker')}.architecture.num_actions: 17", "'action_mask' has shape [16]"],
    ),
    "obs-dim-absurd": (_arch("manager", "obs_dim", MAX_DIM), True, [f"{W('manager')}.architecture.obs_dim"]),
    "scorer-dropped": (
        lambda meta, out: meta["modules"]["agv"]["weights"]["architecture"].update(
            action_features=None, action_scorer_hidden=None
        ),
        True,
        [f"{W('agv')}.architecture", "'action_features'", "no scorer"],
    ),
    # malformed architectures
    "unknown-kind": (
        _arch("agv", "kind", "warehouse-forklift"),
        True,
        [f"{W('agv')}.architecture.kind", "known kinds"],
    ),
    "worker-kind-on-the-manager": (
        _arch("manager", "kind", WORKER_KIND),
        True,
        [f"{W('manager')}.architecture.kind", f"needs one of ['{MANAGER_KIND}'"],
    ),
    "unknown-key": (_arch("picker", "dropout", 0.1), True, [f"{W('picker')}.architecture.dropout: unknown key"]),
    "missing-key": (
        _arch("manager", "num_workers", KeyError),
        True,
        [f"{W('manager')}.architecture.num_workers: missing"],
    ),
    "hidden-not-a-list": (_arch("agv", "hidden", "16"), True, [f"{W('agv')}.architecture.hidden"]),
    "width-a-bool": (_arch("manager", "num_sectors", True), True, [f"{W('manager')}.architecture.num_sectors"]),
    "distance-bias-not-a-bool": (_arch("agv", "distance_bias", 1), True, [f"{W('agv')}.architecture.distance_bias"]),
    "no-architecture": (_no_architecture, True, [f"{W('picker')}: missing"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_weights_file_or_architecture_is_exit_2_naming_it(artefacts, tmp_path, capsys, case):
    art = artefacts["hsnac"]
    edit, rehash, needles = BAD[case]
    bad = edited(art, tmp_path, edit, rehash=rehash)
    rc, stdout, err = cli(capsys, "infer", bad, "--episodes", "1", "--json", "--quiet", "--weights-only")
    assert rc == 2 and stdout == "", err
    for needle in needles:
        assert needle in err, (needle, err)
    assert "Traceback" not in err, err


def test_the_program_still_runs_where_only_the_weights_were_edited(artefacts, tmp_path, capsys):
    """The edits above leave the TorchScript path alone: a bad architecture costs --weights-only only."""
    art = artefacts["snac"]
    bad = edited(art, tmp_path, _arch("agv", "hidden", [16, 8]))
    rc, _, err = cli(capsys, "infer", bad, "--episodes", "1", "--json", "--quiet", "--weights-only")
    assert rc == 2 and "'actor_encoder.2.weight'" in err, err
    rc, stdout, err = cli(capsys, "infer", bad, "--episodes", "1", "--json", "--quiet")
    assert rc == 0 and json.loads(stdout)["loaded_from"] == "torchscript", err


#: Edits of the slot layout's architecture (``target_layout: legal``): each is exit 2 naming the field.
BAD_SLOTS = {
    "num-slots-not-the-layout": (_arch("picker", "num_slots", 2), ["architecture.num_slots: 2", "'targets'"]),
    "num-slots-dropped": (_arch("agv", "num_slots", KeyError), ["architecture.num_actions", "'action_mask'"]),
    "num-slots-not-an-int": (_arch("agv", "num_slots", "7"), [f"{W('agv')}.architecture.num_slots"]),
    "num-actions-not-the-targets": (
        lambda meta, out: meta["modules"]["agv"]["weights"]["architecture"].update(
            num_actions=meta["modules"]["agv"]["weights"]["architecture"]["num_actions"] + 1
        ),
        [f"{W('agv')}.architecture.num_actions", "location ids up to"],
    ),
}


@pytest.mark.parametrize("case", list(BAD_SLOTS))
def test_a_bad_slot_architecture_is_exit_2_naming_it(artefacts, tmp_path, capsys, case):
    edit, needles = BAD_SLOTS[case]
    bad = edited(artefacts["legal"], tmp_path, edit)
    rc, stdout, err = cli(capsys, "infer", bad, "--episodes", "1", "--json", "--quiet", "--weights-only")
    assert rc == 2 and stdout == "", err
    for needle in needles:
        assert needle in err, (needle, err)
    assert "Traceback" not in err, err
