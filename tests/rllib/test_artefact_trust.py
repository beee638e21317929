"""Untrusted artefacts (issue 17): hashes checked before loading, a weights-only path that runs no artefact
code, and ``infer --json`` keeping stdout to one JSON object whatever the artefact prints.

Two maintenance actors, one iteration each: the FCN actor of the sweep the export tests share
(tests/conftest.maintenance_checkpoints) and commMAAC attention with the LSTM; every test exports from
those checkpoints.
"""

from __future__ import annotations

import json
import os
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
MODEL = {
    "critic": "maac",
    "actor": "comm",
    "use_lstm": True,
    "actor_hidden": [16, 16],
    "critic_hidden": [16, 16],
    "lstm_cell_size": 8,
    "max_seq_len": 5,
    "attention_heads": 2,
    "attention_dim": 4,
}


def coopmarl(*args, timeout=300, python_prefix: str | None = None):
    env = dict(os.environ, PYTHONHASHSEED="0")
    if python_prefix is None:
        cmd = [sys.executable, "-m", "rllib_ext", *map(str, args)]
    else:
        cmd = [sys.executable, "-c", python_prefix, *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=REPO, env=env)


@pytest.fixture(scope="module")
def checkpoints(maintenance_checkpoints, tmp_path_factory):
    """The plain FCN actor of the shared sweep (tests/conftest.maintenance_checkpoints) and commMAAC attention
    with the LSTM (every layer kind; it needs the asset ids, so it trains here, one iteration)."""
    tmp = tmp_path_factory.mktemp("trust")
    raw = {
        "env": {"name": "maintenance", "config": {"topology": "star"}},
        "algorithm": {"name": "a2c", "train_batch_size": 100},
        "model": MODEL,
        "training": {"iterations": 1, "output_dir": str(tmp / "runs"), "name": "trust"},
    }
    cfg = tmp / "trust.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    out = coopmarl("train", cfg, "--json", timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    return {"local": maintenance_checkpoints["fcn"], "comm-lstm": Path(json.loads(out.stdout)["best_checkpoint"])}


@pytest.fixture(scope="module")
def artefacts(checkpoints, tmp_path_factory):
    from rllib_ext.export import export

    tmp = tmp_path_factory.mktemp("trust_art")
    return {kind: (export(ckpt, tmp / kind), tmp / kind) for kind, ckpt in checkpoints.items()}


def test_policy_json_hashes_every_file(artefacts):
    from rllib_ext.deploy import sha256

    meta, art = artefacts["local"]
    files = sorted(p.name for p in art.iterdir() if p.name != "policy.json")
    assert sorted(meta["files"]) == files == ["shared.npz", "shared.pt"]
    for name, entry in meta["files"].items():
        assert entry == {"sha256": sha256(art / name), "bytes": (art / name).stat().st_size}
    weights = meta["modules"]["shared"]["weights"]
    assert weights["format"] == "npz" and weights["file"] == "shared.npz"  # safetensors is not installed here
    assert meta["weights_only"] is True
    # the plain tensors are exactly the actor's parameters: no critic
    assert sorted(weights["tensors"]) == sorted(meta["modules"]["shared"]["parameter_names"])
    with np.load(art / "shared.npz", allow_pickle=False) as archive:
        assert all(archive[k].dtype == np.float32 for k in archive.files)


@pytest.mark.parametrize("kind", ["local", "comm-lstm"])
def test_weights_only_actor_computes_what_the_torchscript_program_computes(artefacts, kind):
    """Same logits step for step (LSTM state carried) and the same greedy episodes as the program."""
    from envs.common.config import from_mapping
    from envs.maintenance import MaintenanceConfig, MaintenanceCore
    from rllib_ext.maintenance.deploy import ExportedPolicy

    meta, art = artefacts[kind]
    program, weights = ExportedPolicy(art), ExportedPolicy(art, weights_only=True)
    assert type(weights.modules["shared"]).__name__ == "WeightsModule"
    core = MaintenanceCore(from_mapping(MaintenanceConfig, meta["env"]["config"]))
    core.reset(7)
    program.reset(), weights.reset()
    rng = np.random.default_rng(0)
    for _ in range(25):
        a, b = program.logits(core.obs), weights.logits(core.obs)
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5)
        core.step(rng.integers(0, 7, size=core.num_assets))  # random actions: states the greedy policy avoids
    res_program = coopmarl("infer", art, "--episodes", "2", "--json", "--quiet")
    res_weights = coopmarl("infer", art, "--episodes", "2", "--json", "--quiet", "--weights-only")
    assert res_program.returncode == 0 and res_weights.returncode == 0, res_weights.stderr[-2000:]
    assert json.loads(res_weights.stdout)["metrics"] == json.loads(res_program.stdout)["metrics"]
    assert json.loads(res_weights.stdout)["loaded_from"] == "weights"


NO_PROGRAMS = textwrap.dedent("""
    import sys, torch, pickle
    def refuse(*a, **k):
        raise SystemExit("an artefact program or pickle was loaded")
    torch.jit.load = refuse
    torch.load = refuse
    pickle.load = pickle.loads = refuse
    from rllib_ext.cli import main
    sys.exit(main(sys.argv[1:]))
""")


def test_weights_only_infer_loads_no_program_and_no_pickle(artefacts):
    _, art = artefacts["comm-lstm"]
    res = coopmarl("infer", art, "--episodes", "1", "--json", "--quiet", "--weights-only", python_prefix=NO_PROGRAMS)
    assert res.returncode == 0, res.stderr[-3000:]
    assert json.loads(res.stdout)["metrics"]["availability"]["n"] == 1
    # the same block stops the TorchScript path: the test would notice a program being loaded
    res = coopmarl("infer", art, "--episodes", "1", "--json", "--quiet", python_prefix=NO_PROGRAMS)
    assert res.returncode != 0 and "an artefact program or pickle was loaded" in res.stderr


def _copy_with(art: Path, tmp: Path, edit) -> Path:
    import shutil

    from rllib_ext.export import file_hashes

    out = tmp / "copy"
    shutil.copytree(art, out)
    meta = json.loads((out / "policy.json").read_text())
    edit(meta, out)
    meta["files"] = file_hashes(out)  # as a forger would: the hashes alone are no signature
    (out / "policy.json").write_text(json.dumps(meta))
    return out


def test_a_pickled_weights_file_is_refused(artefacts, tmp_path):
    _, art = artefacts["local"]

    def pickled(meta, out):
        with np.load(out / "shared.npz") as archive:
            arrays = {k: archive[k] for k in archive.files}
        arrays["payload"] = np.array([{"not": "a tensor"}], dtype=object)
        np.savez(out / "shared.npz", **arrays)

    bad = _copy_with(art, tmp_path, pickled)
    res = coopmarl("infer", bad, "--episodes", "1", "--json", "--weights-only")
    assert res.returncode == 2 and "shared.npz: cannot read the weights" in res.stderr and "pickle" in res.stderr
    assert "Traceback" not in res.stderr and res.stdout == ""


def test_weights_only_is_refused_where_the_artefact_has_no_weights(artefacts, tmp_path):
    """What an artefact exported before the plain-tensor weights were written looks like: no ``weights``."""
    _, art = artefacts["local"]

    def program_only(meta, out):
        (out / "shared.npz").unlink()
        meta["modules"]["shared"].pop("weights")
        meta["weights_only"] = False

    bad = _copy_with(art, tmp_path, program_only)
    res = coopmarl("infer", bad, "--episodes", "1", "--json", "--weights-only")
    assert res.returncode == 2 and "--weights-only" in res.stderr and "Traceback" not in res.stderr
    assert coopmarl("infer", bad, "--episodes", "1", "--json").returncode == 0


def test_infer_json_stdout_is_one_object_whatever_the_program_prints(artefacts, tmp_path):
    _, art = artefacts["local"]

    def loud(meta, out):
        inner = torch.jit.load(str(out / "shared.pt"))

        class Loud(torch.nn.Module):
            def __init__(self):
                super().__init__()
                self.inner = inner

            def forward(self, obs: torch.Tensor) -> torch.Tensor:
                print("the artefact prints on stdout")
                return self.inner(obs)

        torch.jit.save(torch.jit.script(Loud()), str(out / "shared.pt"))

    noisy = _copy_with(art, tmp_path, loud)
    res = coopmarl("infer", noisy, "--episodes", "1", "--json", "--quiet")
    assert res.returncode == 0, res.stderr[-2000:]
    assert "the artefact prints on stdout" in res.stderr  # it ran and printed ...
    lines = res.stdout.splitlines()
    assert len(lines) == 1 and json.loads(lines[0])["metrics"]  # ... but not on stdout


def test_evaluate_refuses_an_attention_actor_on_another_network(checkpoints, tmp_path):
    """``coopmarl evaluate --env`` (issue 19): commMAAC's neighbour lists are the trained network's."""
    other = tmp_path / "complete.yaml"
    other.write_text(yaml.safe_dump({"env": {"name": "maintenance", "config": {"topology": "complete"}}}))
    res = coopmarl("evaluate", checkpoints["comm-lstm"], "--env", other, "--episodes", "1", "--json")
    assert res.returncode == 2, res.stderr[-2000:]
    assert "--env: the policy cannot run on another network" in res.stderr and "'comm' actor" in res.stderr
    assert "Traceback" not in res.stderr and res.stdout.strip() == ""
