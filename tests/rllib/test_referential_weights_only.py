"""Referential wing, ``coopmarl infer --weights-only``: speakers and listeners rebuilt from plain tensors and
their JSON architecture compute what the TorchScript programs compute, play the same games, load no program and
no pickle, and an edited, missing or corrupt weights file or architecture is exit 2 naming the file or key.

Two real trainings through the CLI, side by side as in the referential lifecycle tests, each one iteration of
two gradient steps with 32-wide heads: the two-agent game on the shared MNIST IDX files (28x28 images, unpadded
trunk, one head, no partner input) and a 3-pair multi-head carousel on the 8x8 digits (padded trunk, a partner
input, 3 heads chosen by the partner id). Both are exported with ``coopmarl export``.
"""

from __future__ import annotations

import json
import pickle
import resource
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.rllib.artefact_edits import arch_edit
from tests.rllib.test_referential_lifecycle import CLI, MNIST, NO_RAY, REPO, parallel

pytestmark = pytest.mark.slow

EVAL_GAMES = 50  # env.config.eval_batch_size: games per pair per infer episode
COMMON = [
    "training.iterations=1",
    "training.checkpoint_every=1",
    "algorithm.updates_per_iteration=2",
    "algorithm.eval_games=50",
    "model.head_hidden=32",
    f"env.config.eval_batch_size={EVAL_GAMES}",
]
RUNS = {
    "referential": ("tune_configs/referential/eccles_mnist_scheduled.yaml", [f"env.config.data_dir={MNIST}"]),
    "carousel": (
        "tune_configs/carousel/eccles_multi_head.yaml",
        ["env.config.num_pairs=3", "algorithm.pairwise_games=10"],
    ),
}


@pytest.fixture(scope="module")
def arts(tmp_path_factory):
    """``{kind: artefact directory}``: both trainings side by side, then both exports side by side."""
    tmp = tmp_path_factory.mktemp("refweights")
    commands = []
    for kind, (config, overrides) in RUNS.items():
        cmd = [*CLI, "train", str(REPO / config), "--json", "--set", f"training.output_dir={tmp / 'results'}"]
        for item in [f"training.name={kind}", *COMMON, *overrides]:
            cmd += ["--set", item]
        commands.append(cmd)
    checkpoints = {}
    for kind, proc in zip(RUNS, parallel(*commands)):
        assert proc.returncode == 0, proc.stderr[-3000:]
        checkpoints[kind] = json.loads(proc.stdout.strip().splitlines()[-1])["best_checkpoint"]
    exports = parallel(*([*CLI, "export", checkpoints[kind], str(tmp / f"art_{kind}"), "--json"] for kind in RUNS))
    for proc in exports:
        assert proc.returncode == 0, proc.stderr[-3000:]
    return {kind: tmp / f"art_{kind}" for kind in RUNS}


def meta_of(art: Path) -> dict:
    return json.loads((art / "policy.json").read_text())


def cli(capsys, *args):
    """``coopmarl ARGS`` in this process (infer is Ray-free): (exit code, stdout, stderr)."""
    from rllib_ext.cli import main

    capsys.readouterr()
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def edited(art: Path, tmp: Path, edit, rehash: bool = True) -> Path:
    """A copy of ``art`` changed by ``edit(meta, out)``; ``rehash``: re-hashed as a forger would (the hashes are
    no signature), else with the export's ``files`` (so a changed file fails its SHA-256 check)."""
    from rllib_ext.export import file_hashes

    out = tmp / "edited"
    shutil.copytree(art, out)
    meta = meta_of(out)
    edit(meta, out)
    if rehash:
        meta["files"] = file_hashes(out)
    (out / "policy.json").write_text(json.dumps(meta))
    return out


def rewrite_tensors(out: Path, agent: str, change) -> None:
    """Replace ``<agent>.npz`` by ``change(arrays)`` (a dict name -> array, edited in place)."""
    with np.load(out / f"{agent}.npz", allow_pickle=False) as archive:
        arrays = {k: archive[k] for k in archive.files}
    change(arrays)
    np.savez(out / f"{agent}.npz", **arrays)


def observations(meta: dict, agent: str, b: int) -> dict[str, np.ndarray]:
    """``b`` real test-split images (MNIST or digits), each with every partner id and a varied one-hot message."""
    from envs.referential.core import load_split
    from rllib_ext.referential.deploy import env_config_for

    data, _ = load_split(env_config_for(meta, None))
    spec = meta["modules"][agent]
    n = len(meta["speakers"]) if "partner" in spec["inputs"] else 1
    rows = b * n
    obs = {"image": np.repeat(data.float_images(np.arange(b)), n, axis=0)}
    if "message" in spec["inputs"]:
        obs["message"] = np.eye(meta["num_messages"], dtype=np.float32)[np.arange(rows) % meta["num_messages"]]
        obs["message_received"] = np.ones((rows, 1), np.float32)
    if "partner" in spec["inputs"]:
        obs["partner"] = np.eye(n, dtype=np.float32)[np.arange(rows) % n]
    return obs


def test_export_writes_every_agents_plain_tensors_and_architecture(arts):
    from rllib_ext.deploy import sha256

    for kind, art in arts.items():
        meta = meta_of(art)
        assert meta["weights_only"] is True
        assert sorted(p.name for p in art.iterdir() if p.suffix == ".npz") == sorted(f"{a}.npz" for a in meta["agents"])
        for agent, spec in meta["modules"].items():
            weights = spec["weights"]
            assert weights["format"] == "npz" and weights["file"] == f"{agent}.npz"  # no safetensors installed here
            assert meta["files"][weights["file"]]["sha256"] == sha256(art / weights["file"])
            assert list(weights["tensors"]) == spec["parameter_names"]  # every actor parameter, nothing else
            arch = weights["architecture"]
            assert arch["kind"] == "referential-agent" and arch["role"] == spec["role"]
            assert arch["inputs"] == spec["inputs"] and arch["image_shape"] == meta["image_shape"]
            assert arch["trunk"]["channels"] == [32, 64] and arch["head_hidden"] == [32, 32]
            assert arch["num_actions"] == spec["action_space"]["n"]
            assert arch["heads"] == spec["heads"] and arch["self_index"] == spec["self_index"]
            if kind == "referential":  # 28x28 MNIST: unpadded convolutions, 64 x 4 x 4 features, one head
                assert meta["image_shape"] == [1, 28, 28] and arch["trunk"]["padding"] == 0
                assert arch["num_features"] == 1024 and arch["num_partners"] == 0
                assert (arch["heads"], arch["head_select"]) == (1, "single")
            else:  # 8x8 digits: padding 2, 64 x 2 x 2 features; one head per partner
                assert meta["image_shape"] == [1, 8, 8] and arch["trunk"]["padding"] == 2
                assert arch["num_features"] == 256 and arch["num_partners"] == 3
                assert (arch["heads"], arch["head_select"]) == (3, "partner_offset")
                assert arch["head_input"][:2] == ["features", "partner"]
            with np.load(art / weights["file"], allow_pickle=False) as archive:
                assert {k: list(archive[k].shape) for k in archive.files} == weights["tensors"]
                assert all(archive[k].dtype == np.float32 for k in archive.files)


@pytest.mark.parametrize("kind", ["referential", "carousel"])
def test_rebuilt_agents_compute_what_the_torchscript_programs_compute(arts, kind):
    from envs.referential.core import ReferentialCore
    from rllib_ext.referential.deploy import ExportedAgents, env_config_for
    from rllib_ext.referential.weights import WeightsAgent

    art = arts[kind]
    meta = meta_of(art)
    programs, rebuilt = ExportedAgents(art, meta), ExportedAgents(art, meta, weights_only=True)
    for agent in meta["agents"]:
        program, weights = programs.programs[agent], rebuilt.programs[agent]
        assert isinstance(weights.program, WeightsAgent) and not isinstance(program.program, WeightsAgent)
        assert (program.loaded_from, weights.loaded_from) == ("torchscript", "weights")
        assert [n for n, _ in weights.program.named_parameters()] == meta["modules"][agent]["parameter_names"]
        obs = observations(meta, agent, 40)
        for b in (1, 7, len(obs["image"])):
            part = {k: v[:b] for k, v in obs.items()}
            want, got = program.logits_for(part), weights.logits_for(part)
            assert got.shape == want.shape == (b, meta["modules"][agent]["action_space"]["n"])
            np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
            assert np.array_equal(got.argmax(-1), want.argmax(-1))
        if kind == "carousel":  # the heads really differ, so a wrong head rule would have been caught
            per_partner = want.reshape(40, 3, -1)
            assert not np.allclose(per_partner[:, 0], per_partner[:, 1])
    # whole rounds on the test split: the same messages, answers and rewards (original and rotated pairs)
    config = env_config_for(meta, None)
    n = len(meta["speakers"])
    for pairing in [None] + ([np.array([1, 2, 0]), np.array([2, 0, 1])] if kind == "carousel" else []):
        core_a, core_b = (ReferentialCore(config, num_games=40 * n) for _ in range(2))
        core_a.reset(11), core_b.reset(11)
        by_program, by_weights = programs.play(core_a, pairing), rebuilt.play(core_b, pairing)
        assert np.array_equal(by_weights.messages, by_program.messages)
        assert np.array_equal(by_weights.actions, by_program.actions)
        assert np.array_equal(by_weights.rewards, by_program.rewards)


def test_weights_only_infer_reports_weights_and_the_same_accuracy_from_the_command_line(arts, tmp_path, capsys):
    """``coopmarl infer OUT --weights-only --json`` (in a Python where ``import ray`` fails) scores what the
    programs score on the same seeds; a corrupt weights file is a clean exit 2 from the command line."""
    bad = edited(arts["referential"], tmp_path, lambda meta, out: (out / "listener.npz").write_bytes(b"PK\x03\x04"))
    infer = ["infer", "--episodes", "2", "--seed", "3", "--json", "--quiet"]
    commands = [[*NO_RAY, *infer, str(art), "--weights-only"] for art in arts.values()]
    commands.append([*CLI, "infer", str(bad), "--episodes", "1", "--json", "--weights-only"])
    *procs, corrupt = parallel(*commands)
    for kind, proc in zip(arts, procs):
        assert proc.returncode == 0, proc.stderr[-3000:]
        weights = json.loads(proc.stdout)
        rc, out, err = cli(capsys, *infer, arts[kind])  # the TorchScript programs, same seeds
        assert rc == 0, err
        program = json.loads(out)
        assert (program["loaded_from"], weights["loaded_from"]) == ("torchscript", "weights")
        assert weights["metrics"]["accuracy"]["n"] == 2 and "effective_cardinality" in weights["metrics"]
        assert weights["metrics"] == program["metrics"]  # the same games: identical numbers, accuracy included
        if kind == "carousel":
            assert weights["pairwise_reward"] == program["pairwise_reward"]
    assert corrupt.returncode == 2 and corrupt.stdout == "", corrupt.stderr[-3000:]
    assert "listener.npz: cannot read the weights" in corrupt.stderr and "Traceback" not in corrupt.stderr


def test_weights_only_plays_the_files_tensors_and_loads_no_program_or_pickle(arts, tmp_path, capsys, monkeypatch):
    art = arts["carousel"]
    rng = np.random.default_rng(1)

    def randomise(meta, out):
        for agent in meta["agents"]:
            rewrite_tensors(
                out, agent, lambda a: a.update({k: rng.normal(size=v.shape).astype(np.float32) for k, v in a.items()})
            )

    other = edited(art, tmp_path, randomise)
    infer = ["infer", "--episodes", "2", "--seed", "3", "--json", "--quiet"]
    rc, out, err = cli(capsys, *infer, other)
    assert rc == 0, err
    program = json.loads(out)
    rc, out, err = cli(capsys, *infer, art, "--weights-only")
    assert rc == 0, err
    expected = json.loads(out)

    def refuse(*args, **kwargs):
        raise RuntimeError("an artefact program or pickle was loaded")

    monkeypatch.setattr(torch.jit, "load", refuse)
    monkeypatch.setattr(torch, "load", refuse)
    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    rc, out, err = cli(capsys, *infer, art, "--weights-only")
    assert rc == 0, err
    assert json.loads(out)["metrics"] == expected["metrics"]
    # other tensors in the files, other games (the programs are the original ones): the weights are what runs
    rc, out, err = cli(capsys, *infer, other, "--weights-only")
    assert rc == 0, err
    assert json.loads(out)["metrics"] != program["metrics"]
    # the block does stop the TorchScript path: this test would notice a program being loaded
    rc, _, err = cli(capsys, "infer", art, "--episodes", "1", "--json", "--quiet")
    assert rc == 2 and "an artefact program or pickle was loaded" in err, err


_arch = arch_edit


def _trunk(agent, field, value):
    def edit(meta, out):
        meta["modules"][agent]["weights"]["architecture"]["trunk"][field] = value

    return edit


def _no_architecture(agent):
    def edit(meta, out):
        del meta["modules"][agent]["weights"]["architecture"]

    return edit


def _tensor(agent, name, change):
    def edit(meta, out):
        rewrite_tensors(out, agent, lambda a: change(a, name))

    return edit


def _file(agent, action):
    def edit(meta, out):
        path = out / f"{agent}.npz"
        if action == "delete":
            path.unlink()
        else:  # a truncated file
            path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])

    return edit


def where(agent):
    return f"modules['{agent}'].weights"


S, L = "speaker", "listener"  # the referential game's agents
CS, CL = "speaker_1", "listener_2"  # carousel agents
# case: (artefact, edit, re-hashed, the needles stderr must hold, whether the TorchScript path still runs)
BAD = {
    # the weights file itself
    "file-deleted": ("referential", _file(S, "delete"), False, ["missing speaker.npz (listed in policy.json)"], False),
    "file-deleted-rehashed": (
        "referential",
        _file(S, "delete"),
        True,
        [f"{where(S)}.file: 'speaker.npz' has no SHA-256 in 'files'"],
        False,
    ),
    "file-truncated": ("referential", _file(L, "truncate"), False, ["listener.npz: its SHA-256 does not match"], False),
    "file-truncated-rehashed": (
        "referential",
        _file(L, "truncate"),
        True,
        ["listener.npz: cannot read the weights"],
        True,
    ),
    # tensors that do not fit the architecture
    "tensor-wrong-shape": (
        "referential",
        _tensor(L, "heads.0.4.weight", lambda a, n: a.update({n: np.zeros((18, 32), np.float32)})),
        True,
        [f"{where(L)}.file", "'heads.0.4.weight'", "(18, 32)", "(19, 32)"],
        True,
    ),
    "tensor-renamed": (
        "carousel",
        _tensor(CS, "heads.2.0.bias", lambda a, n: a.update({"heads.3.0.bias": a.pop(n)})),
        True,
        [f"{where(CS)}.file", "missing ['heads.2.0.bias']", "unexpected ['heads.3.0.bias']"],
        True,
    ),
    "tensor-not-float": (
        "referential",
        _tensor(S, "trunk.0.bias", lambda a, n: a.update({n: a[n].astype(np.int64)})),
        True,
        [f"{where(S)}.file", "'trunk.0.bias'", "int64"],
        True,
    ),
    # architectures edited: in bounds but not the tensors' sizes (absurd ones allocate nothing), out of bounds,
    # inconsistent in themselves, not what the games feed, of an unknown kind, or missing
    "head-wider": (
        "referential",
        _arch(S, "head_hidden", [64, 32]),
        True,
        [f"{where(S)}.file", "'heads.0.0.weight'"],
        True,
    ),
    "head-huge": (
        "carousel",
        _arch(CL, "head_hidden", [16384, 16384]),
        True,
        [f"{where(CL)}.file", "'heads.0.0.weight'", "(16384, 280)"],
        True,
    ),
    "channels-huge": (
        "referential",
        _trunk(S, "channels", [16384, 16384]),
        True,
        [f"{where(S)}.architecture.num_features", "16384 x 4 x 4"],
        True,
    ),
    "head-beyond-bounds": (
        "referential",
        _arch(S, "head_hidden", [10**9]),
        True,
        [f"{where(S)}.architecture.head_hidden", "[1, 16384]"],
        True,
    ),
    "image-beyond-bounds": (
        "referential",
        _arch(L, "image_shape", [1, 10**6, 10**6]),
        True,
        [f"{where(L)}.architecture.image_shape"],
        True,
    ),
    "kernel-shrinks-the-image": (
        "referential",
        _trunk(S, "kernel", 40),
        True,
        [f"{where(S)}.architecture.trunk"],
        True,
    ),
    "image-not-the-datasets": (  # 9x9 gives the same 256 features, so only the layout check can tell
        "carousel",
        _arch(CS, "image_shape", [1, 9, 9]),
        True,
        [f"{where(CS)}.architecture.image_shape", "[1, 8, 8]"],
        True,
    ),
    "partners-not-the-carousels": (
        "carousel",
        _arch(CL, "num_partners", 4),
        True,
        [f"{where(CL)}.architecture.heads", "num_partners 4"],
        True,
    ),
    "actions-not-the-messages": (
        "referential",
        _arch(S, "num_actions", 19),
        True,
        [f"{where(S)}.architecture.num_actions", "num_messages = 20"],
        True,
    ),
    "inputs-reordered": (
        "referential",
        _arch(L, "inputs", ["image", "message_received", "message"]),
        True,
        [f"{where(L)}.architecture.inputs", "modules.<id>.inputs"],
        True,
    ),
    "head-input-unknown": (
        "carousel",
        _arch(CS, "head_input", ["features", "partner", "payload"]),
        True,
        [f"{where(CS)}.architecture.head_input", "'payload'"],
        True,
    ),
    "unknown-head-rule": (
        "carousel",
        _arch(CL, "head_select", "round_robin"),
        True,
        [f"{where(CL)}.architecture.head_select", "'round_robin'"],
        True,
    ),
    "unknown-kind": (
        "referential",
        _arch(S, "kind", "binpack-policy-value"),
        True,
        [f"{where(S)}.architecture.kind"],
        True,
    ),
    "no-num-features": (
        "referential",
        _arch(L, "num_features", KeyError),
        True,
        [f"{where(L)}.architecture.num_features"],
        True,
    ),
    "no-architecture": ("carousel", _no_architecture(CL), True, [f"{where(CL)}: missing"], True),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_weights_file_or_architecture_is_exit_2_naming_it(arts, tmp_path, capsys, case):
    kind, edit, rehash, needles, program_runs = BAD[case]
    bad = edited(arts[kind], tmp_path, edit, rehash)
    rc, stdout, err = cli(capsys, "infer", bad, "--episodes", "1", "--json", "--quiet", "--weights-only")
    assert rc == 2 and stdout == "", err
    for needle in needles:
        assert needle in err, (needle, err)
    assert "Traceback" not in err, err
    # the edits leave the TorchScript programs (and, re-hashed, their hashes) intact: without the flag it runs
    rc, _, err = cli(capsys, "infer", bad, "--episodes", "1", "--json", "--quiet")
    assert (rc == 0) == program_runs, err


def test_an_absurd_architecture_allocates_nothing(arts, tmp_path):
    """Heads 16,384 wide (1 GiB of float32 for the middle layer) are refused at the tensors, before any is made."""
    from envs.common.config import ConfigError
    from rllib_ext.referential.weights import load_agent

    bad = edited(arts["referential"], tmp_path, _arch(S, "head_hidden", [16384, 16384]))
    meta = meta_of(bad)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    with pytest.raises(ConfigError, match=r"'heads\.0\.0\.weight'"):
        load_agent(bad, meta["modules"][S], S, meta)
    grown_mib = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mib < 256, f"loading the edited architecture raised the peak memory by {grown_mib:.0f} MiB"


def test_an_artefact_without_weights_is_refused_with_weights_only(arts, tmp_path, capsys):
    """What a referential export before ``--weights-only`` wrote: no ``weights``, ``weights_only: false``."""

    def program_only(meta, out):
        for agent in meta["agents"]:
            (out / f"{agent}.npz").unlink()
            meta["modules"][agent].pop("weights")
        meta["weights_only"] = False

    old = edited(arts["referential"], tmp_path, program_only)
    rc, _, err = cli(capsys, "infer", old, "--episodes", "1", "--json", "--quiet", "--weights-only")
    assert rc == 2 and "--weights-only" in err and "referential" in err, err
    rc, out, err = cli(capsys, "infer", old, "--episodes", "1", "--json", "--quiet")
    assert rc == 0 and json.loads(out)["loaded_from"] == "torchscript", err
