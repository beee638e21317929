"""Bin packing, ``coopmarl infer --weights-only`` (issue 17): the policy-value network rebuilt from plain tensors
and its JSON architecture plays the games the TorchScript program plays, loads no program and no pickle, and
refuses an edited architecture or tensor file with exit 2 naming the field.

The artefact is the one of the bin-packing lifecycle tests (their ``trained`` fixture: ``alphazero_tiny.yaml``,
2 iterations, a weak evaluation search so that equal metrics are not all-optimal packings).
"""

from __future__ import annotations

import json
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.rllib.artefact_edits import arch_edit
from tests.rllib.test_binpack_lifecycle import cli, trained  # noqa: F401  (the shared trained checkpoint)
from tests.rllib.test_lifecycle_export import BLOCK_RAY

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
MODULE = "default_policy"


def edited(art: Path, tmp: Path, edit) -> Path:
    """A copy of ``art`` changed by ``edit(meta, out)``, re-hashed as a forger would (the hashes are no signature)."""
    from rllib_ext.export import file_hashes

    out = tmp / "edited"
    shutil.copytree(art, out)
    meta = json.loads((out / "policy.json").read_text())
    edit(meta, out)
    meta["files"] = file_hashes(out)
    (out / "policy.json").write_text(json.dumps(meta))
    return out


def rewrite_tensors(out: Path, change) -> None:
    """Replace ``default_policy.npz`` by ``change(arrays)`` (a dict name -> array, edited in place)."""
    with np.load(out / f"{MODULE}.npz", allow_pickle=False) as archive:
        arrays = {k: archive[k] for k in archive.files}
    change(arrays)
    np.savez(out / f"{MODULE}.npz", **arrays)


def infer_json(capsys, art: Path, *args) -> dict:
    rc, stdout, err = cli(capsys, "infer", art, "--episodes", "6", "--seed", "5", "--json", "--quiet", *args)
    assert rc == 0, err[-3000:]
    return json.loads(stdout)


def inputs(env_config: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """States of real instances (a few moves in) and random planes with random legal masks."""
    from envs.binpack import BinPackConfig, BinPackCore
    from envs.common.config import from_mapping

    core = BinPackCore(from_mapping(BinPackConfig, env_config))
    obs, masks = [], []
    for s in range(8):
        core.reset(100 + s)
        for _ in range(s % 4):
            if core.done:
                break
            core.apply(core.legal_actions()[0])
        obs.append(core.observation())
        masks.append(core.action_mask().astype(np.float32))
    rng = np.random.default_rng(0)
    for _ in range(4):
        obs.append(rng.random(obs[0].shape, dtype=np.float32))
        mask = (rng.random(masks[0].shape) < 0.3).astype(np.float32)
        mask[rng.integers(mask.size)] = 1.0
        masks.append(mask)
    return torch.from_numpy(np.stack(obs)), torch.from_numpy(np.stack(masks))


def test_export_writes_the_networks_plain_tensors_and_architecture(trained):  # noqa: F811
    from rllib_ext.deploy import sha256

    _, _, art = trained
    meta = json.loads((art / "policy.json").read_text())
    spec = meta["modules"][MODULE]
    assert meta["weights_only"] is True
    weights = spec["weights"]
    assert weights["format"] == "npz" and weights["file"] == f"{MODULE}.npz"  # safetensors is not installed here
    assert meta["files"][weights["file"]]["sha256"] == sha256(art / weights["file"])
    # every parameter of the network, under its own name (the value head too: the search uses it)
    assert list(weights["tensors"]) == spec["parameter_names"]
    arch = weights["architecture"]
    env = meta["env"]["config"]
    assert arch["kind"] == "binpack-policy-value"
    assert (arch["in_planes"], arch["height"], arch["width"], arch["num_actions"]) == (
        env["num_items"] + 1,
        env["bin_height"],
        env["bin_width"],
        env["num_items"] * env["bin_width"],
    )
    assert {k: arch[k] for k in ("channels", "blocks_per_stage", "hidden")} == {
        k: spec["network"][k] for k in ("channels", "blocks_per_stage", "hidden")
    }
    with np.load(art / weights["file"], allow_pickle=False) as archive:
        assert {k: list(archive[k].shape) for k in archive.files} == weights["tensors"]
        assert all(archive[k].dtype == np.float32 for k in archive.files)


def test_rebuilt_network_computes_what_the_torchscript_program_computes(trained):  # noqa: F811
    from rllib_ext.binpack.deploy import ExportedPolicyValue
    from rllib_ext.binpack.weights import WeightsNetwork

    _, _, art = trained
    program, rebuilt = ExportedPolicyValue(art), ExportedPolicyValue(art, weights_only=True)
    assert isinstance(rebuilt.program, WeightsNetwork) and not isinstance(program.program, WeightsNetwork)
    assert (program.loaded_from, rebuilt.loaded_from) == ("torchscript", "weights")
    assert [n for n, _ in rebuilt.program.named_parameters()] == program.meta["modules"][MODULE]["parameter_names"]
    obs, masks = inputs(program.meta["env"]["config"])
    with torch.no_grad():
        for b in (1, 5, len(obs)):
            (lp, vp), (lw, vw) = program(obs[:b], masks[:b]), rebuilt(obs[:b], masks[:b])
            assert lw.shape == lp.shape and vw.shape == vp.shape == (b,)
            torch.testing.assert_close(lw, lp, rtol=1e-5, atol=1e-5)
            torch.testing.assert_close(vw, vp, rtol=1e-5, atol=1e-5)
    actions = rebuilt.actions(obs.numpy(), masks.numpy())
    np.testing.assert_array_equal(actions, program.actions(obs.numpy(), masks.numpy()))
    assert bool(masks[torch.arange(len(obs)), torch.from_numpy(actions)].all())  # always a legal move


@pytest.mark.parametrize("mode", ["search", "network"])
def test_weights_only_infer_plays_the_same_games_as_the_program(trained, capsys, mode):  # noqa: F811
    _, _, art = trained
    program = infer_json(capsys, art, "--mode", mode)
    weights = infer_json(capsys, art, "--mode", mode, "--weights-only")
    assert (program["loaded_from"], weights["loaded_from"]) == ("torchscript", "weights")
    assert program["metrics"]["mean_reward"]["n"] == 6
    assert weights["metrics"] == program["metrics"]  # the same games: identical numbers, no tolerance


def test_weights_only_infer_reads_the_tensors(trained, tmp_path, capsys):  # noqa: F811
    """Other tensors in the file, other games: --weights-only plays the file's weights, not the program's."""
    _, _, art = trained
    rng = np.random.default_rng(1)

    def randomise(meta, out):
        rewrite_tensors(out, lambda a: a.update({k: rng.normal(size=v.shape).astype(np.float32) for k, v in a.items()}))

    other = edited(art, tmp_path, randomise)
    program = infer_json(capsys, other, "--mode", "network")
    weights = infer_json(capsys, other, "--mode", "network", "--weights-only")
    assert weights["metrics"] != program["metrics"]
    assert program["metrics"] == infer_json(capsys, art, "--mode", "network")["metrics"]  # the same program


def test_weights_only_runs_with_no_program_and_no_pickle_loadable(trained, capsys, monkeypatch):  # noqa: F811
    _, _, art = trained
    expected = infer_json(capsys, art)

    def refuse(*args, **kwargs):
        raise RuntimeError("an artefact program or pickle was loaded")

    monkeypatch.setattr(torch.jit, "load", refuse)
    monkeypatch.setattr(torch, "load", refuse)
    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    assert infer_json(capsys, art, "--weights-only")["metrics"] == expected["metrics"]
    # the block does stop the TorchScript path: this test would notice a program being loaded
    rc, _, err = cli(capsys, "infer", art, "--episodes", "1", "--json", "--quiet")
    assert rc == 2 and "an artefact program or pickle was loaded" in err, err


def test_weights_only_infer_runs_without_ray(trained):  # noqa: F811
    _, _, art = trained
    res = subprocess.run(
        [sys.executable, "-c", BLOCK_RAY, "infer", str(art), "--episodes", "2", "--json", "--quiet", "--weights-only"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert json.loads(res.stdout)["loaded_from"] == "weights"


def _arch(field, value):
    return arch_edit(MODULE, field, value)


def _no_architecture(meta, out):
    del meta["modules"][MODULE]["weights"]["architecture"]


def _tensor(name, change):
    def edit(meta, out):
        rewrite_tensors(out, lambda a: change(a, name))

    return edit


WHERE = f"modules['{MODULE}'].weights"
BAD = {
    # a wrong width: the architecture builds, the file's tensors do not fit it
    "hidden-narrower": (_arch("hidden", 16), [f"{WHERE}.file", "'fc.weight'", "(32, 32)", "(16, 32)"]),
    "a-channel-wider": (_arch("channels", [8, 16]), [f"{WHERE}.file", "'trunk.3.weight'"]),
    # absurd widths are refused at the tensors, before anything that size is allocated
    "huge-channels": (_arch("channels", [16384, 16384]), [f"{WHERE}.file", "'trunk.0.weight'"]),
    "channels-not-a-list": (_arch("channels", "8"), [f"{WHERE}.architecture.channels"]),
    "hidden-a-bool": (_arch("hidden", True), [f"{WHERE}.architecture.hidden"]),
    "negative-blocks": (_arch("blocks_per_stage", -1), [f"{WHERE}.architecture.blocks_per_stage"]),
    "no-num-actions": (_arch("num_actions", KeyError), [f"{WHERE}.architecture.num_actions"]),
    "wrong-kind": (_arch("kind", "maintenance-actor"), [f"{WHERE}.architecture.kind"]),
    # consistent in itself, but not the artefact's bin
    "height-not-the-bin": (_arch("height", 7), [f"{WHERE}.architecture.height", "bin_height = 6"]),
    "no-architecture": (_no_architecture, [f"{WHERE}: missing"]),
    "tensor-wrong-shape": (
        _tensor("value.weight", lambda a, n: a.update({n: np.zeros((1, 31), np.float32)})),
        [f"{WHERE}.file", "'value.weight'", "(1, 31)", "(1, 32)"],
    ),
    "tensor-not-float": (
        _tensor("fc.bias", lambda a, n: a.update({n: a[n].astype(np.int64)})),
        [f"{WHERE}.file", "'fc.bias'", "int64"],
    ),
    "tensor-missing": (_tensor("policy.bias", lambda a, n: a.pop(n)), [f"{WHERE}.file", "missing ['policy.bias']"]),
    "tensor-extra": (
        _tensor("payload", lambda a, n: a.update({n: np.zeros(3, np.float32)})),
        [f"{WHERE}.file", "unexpected ['payload']"],
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_an_edited_architecture_or_tensor_file_is_exit_2_naming_the_field(trained, tmp_path, capsys, case):  # noqa: F811
    _, _, art = trained
    edit, needles = BAD[case]
    bad = edited(art, tmp_path, edit)
    rc, stdout, err = cli(capsys, "infer", bad, "--episodes", "1", "--json", "--quiet", "--weights-only")
    assert rc == 2 and stdout == "", err
    for needle in needles:
        assert needle in err, (needle, err)
    assert "Traceback" not in err, err
    # the TorchScript program is untouched by these edits and still runs
    rc, _, err = cli(capsys, "infer", bad, "--episodes", "1", "--json", "--quiet")
    assert rc == 0, err


def test_a_bad_architecture_is_a_clean_exit_2_from_the_command_line(trained, tmp_path):  # noqa: F811
    _, _, art = trained
    bad = edited(art, tmp_path, _arch("hidden", 16))
    res = subprocess.run(
        [sys.executable, "-m", "rllib_ext", "infer", str(bad), "--episodes", "1", "--json", "--weights-only"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
    )
    assert res.returncode == 2 and res.stdout == "", res.stderr[-3000:]
    assert "'fc.weight'" in res.stderr and "Traceback" not in res.stderr


def test_an_artefact_without_weights_is_refused_with_weights_only(trained, tmp_path, capsys):  # noqa: F811
    """What a binpack export before issue 17 wrote: no ``weights``, ``weights_only: false``."""
    _, _, art = trained

    def program_only(meta, out):
        (out / f"{MODULE}.npz").unlink()
        meta["modules"][MODULE].pop("weights")
        meta["weights_only"] = False

    old = edited(art, tmp_path, program_only)
    rc, _, err = cli(capsys, "infer", old, "--episodes", "1", "--json", "--quiet", "--weights-only")
    assert rc == 2 and "--weights-only" in err and "binpack" in err, err
    rc, _, err = cli(capsys, "infer", old, "--episodes", "1", "--json", "--quiet")
    assert rc == 0, err
