"""Every bad input is a clean exit 2 (issue 17): the culprit named, no traceback, strict JSON, nothing written.

Each case builds its inputs in a fresh directory, runs ``coopmarl`` as a user
would (a subprocess, ``--json`` where the command has it) and checks: exit
code 2; the message names the key, value, flag or path; no ``Traceback`` on
stderr; stdout empty or exactly one strict JSON object (no bare NaN); and the
directory holding the inputs (where a run's output would go) is unchanged,
file for file. None of these start Ray: each fails while validating.

The artefact cases (``policy.json`` edits, a failing TorchScript program,
``export`` onto a foreign path, ``evaluate --plot``) share one tiny trained
maintenance checkpoint and its export (slow tier).
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
STAR = "env: {name: maintenance, config: {topology: star}}\n"
BASELINE = ["--policy", "preventive", "--episodes", "1"]


def coopmarl(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONHASHSEED="0")
    return subprocess.run(
        [sys.executable, "-m", "rllib_ext", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=env,
        timeout=timeout,
    )


def snapshot(root: Path) -> dict[str, tuple[int, int] | None]:
    """Every path under ``root`` with its size and modification time (None for directories)."""
    return {
        str(p.relative_to(root)): (None if p.is_dir() else (p.stat().st_size, p.stat().st_mtime_ns))
        for p in sorted(root.rglob("*"))
    }


def strict_json(text: str) -> dict:
    def refuse(constant):
        raise ValueError(f"bare {constant} in --json output")

    return json.loads(text, parse_constant=refuse)


def assert_bad_input(res: subprocess.CompletedProcess, culprit: str) -> None:
    assert res.returncode == 2, f"exit {res.returncode}: {res.stderr[-2000:]}"
    assert culprit in res.stderr, f"{culprit!r} not named in: {res.stderr[-2000:]}"
    assert "Traceback" not in res.stderr, res.stderr[-3000:]
    lines = [line for line in res.stdout.splitlines() if line.strip()]
    assert len(lines) <= 1, res.stdout[-2000:]
    if lines:
        assert isinstance(strict_json(lines[0]), dict)


def write(tmp: Path, name: str, text: str | bytes) -> str:
    path = tmp / name
    path.write_bytes(text) if isinstance(text, bytes) else path.write_text(text)
    return str(path)


def binpack(tmp: Path, config: dict) -> str:
    return write(tmp, "binpack.yaml", yaml.safe_dump({"env": {"name": "binpack", "config": config}}))


def instance_file(tmp: Path, doc) -> str:
    path = write(tmp, "instances.json", json.dumps(doc) if not isinstance(doc, str) else doc)
    return binpack(tmp, {"generator": "file", "instance_file": path})


def empty_idx(tmp: Path) -> str:
    data = tmp / "idx"
    data.mkdir()
    (data / "t10k-images-idx3-ubyte").write_bytes(bytes([0, 0, 8, 3]) + struct.pack(">III", 0, 28, 28))
    (data / "t10k-labels-idx1-ubyte").write_bytes(bytes([0, 0, 8, 1]) + struct.pack(">I", 0))
    return write(
        tmp,
        "mnist.yaml",
        yaml.safe_dump({"env": {"name": "referential", "config": {"dataset": "mnist", "data_dir": str(data)}}}),
    )


def train_config(tmp: Path, extra: str) -> str:
    return write(tmp, "train.yaml", STAR + f"training: {{iterations: 1, output_dir: {tmp / 'runs'}}}\n" + extra)


@dataclass(frozen=True)
class Case:
    id: str
    argv: Callable[[Path], list[str]]
    culprit: str


HUGE = 10**30
CASES = [
    # --- the list
    Case("algorithm-bare-string", lambda t: ["train", write(t, "a.yaml", STAR + "algorithm: ppo\n")], "algorithm"),
    Case("seed-negative", lambda t: ["baseline", write(t, "m.yaml", STAR), *BASELINE, "--seed", "-1"], "--seed"),
    Case(
        "binpack-instances-missing",
        lambda t: [
            "baseline",
            binpack(t, {"generator": "file", "instance_file": str(t / "none.json")}),
            "--policy",
            "hvraa",
        ],
        "none.json",
    ),
    Case(
        "binpack-instances-a-directory",
        lambda t: ["baseline", binpack(t, {"generator": "file", "instance_file": str(t)}), "--policy", "hvraa"],
        "is a directory",
    ),
    Case(
        "binpack-instances-malformed",
        lambda t: ["baseline", instance_file(t, "{not json"), "--policy", "hvraa"],
        "instances.json' is not valid JSON",
    ),
    Case(
        "binpack-instances-impossible-item",
        lambda t: [
            "baseline",
            instance_file(t, {"instances": [{"heights": [99], "durations": [1]}]}),
            "--policy",
            "hvraa",
        ],
        "instances[0].heights[0]: 99 can never fit",
    ),
    Case(
        "binpack-heights-coerced",
        lambda t: [
            "baseline",
            instance_file(t, {"instances": [{"heights": [1.9, True, "3"], "durations": [1, 1, 1]}]}),
            "--policy",
            "hvraa",
        ],
        "heights[0]: expected an integer, got float 1.9",
    ),
    Case(
        "binpack-heights-bool",
        lambda t: [
            "baseline",
            instance_file(t, {"instances": [{"heights": [2, True], "durations": [1, 1]}]}),
            "--policy",
            "hvraa",
        ],
        "heights[1]: expected an integer, got bool True",
    ),
    Case(
        "binpack-instance-more-items-than-num-items",
        lambda t: [
            "baseline",
            write(
                t,
                "b.yaml",
                yaml.safe_dump(
                    {
                        "env": {
                            "name": "binpack",
                            "config": {
                                "num_items": 2,
                                "generator": "file",
                                "instance_file": write(
                                    t,
                                    "i.json",
                                    json.dumps({"instances": [{"heights": [1, 1, 1], "durations": [1, 1, 1]}]}),
                                ),
                            },
                        }
                    }
                ),
            ),
            "--policy",
            "hvraa",
        ],
        "more than num_items=2",
    ),
    Case(
        "binpack-fixed-demand-unreachable-fill",
        lambda t: [
            "baseline",
            binpack(t, {"generator": "fixed_demand", "heights": [1] * 10, "duration_high": 15, "max_fill": 0.0445}),
            "--policy",
            "hvraa",
        ],
        "env.config.max_fill",
    ),
    Case(
        "binpack-field-the-generator-ignores",
        lambda t: ["baseline", binpack(t, {"generator": "guillotine", "heights": [1, 2]}), "--policy", "hvraa"],
        "env.config.heights",
    ),
    Case(
        "binpack-file-generator-ignores-optimum",
        lambda t: [
            "baseline",
            binpack(t, {"generator": "fixed_demand", "heights": [3], "optimum_low": 4}),
            "--policy",
            "hvraa",
        ],
        "env.config.optimum_low",
    ),
    Case(
        "num-assets-astronomical",
        lambda t: ["baseline", write(t, "m.yaml", STAR), *BASELINE, "--set", f"env.config.num_assets={HUGE}"],
        "env.config.num_assets",
    ),
    Case(
        "num-assets-memory",
        lambda t: [
            "baseline",
            write(t, "m.yaml", "env: {name: maintenance}\n"),
            *BASELINE,
            "--set",
            "env.config.num_assets=10000",
        ],
        "GiB",
    ),
    Case(
        "dependency-node-id-astronomical",
        lambda t: [
            "baseline",
            write(
                t,
                "c.yaml",
                yaml.safe_dump(
                    {
                        "env": {
                            "name": "maintenance",
                            "config": {"topology": "custom", "num_assets": 3, "dependencies": [[1, HUGE]]},
                        }
                    }
                ),
            ),
            *BASELINE,
        ],
        "env.config.dependencies",
    ),
    Case(
        "network-edge-node-id-astronomical",
        lambda t: [
            "baseline",
            write(
                t,
                "e.yaml",
                yaml.safe_dump(
                    {
                        "env": {
                            "name": "maintenance",
                            "config": {"topology": "star", "num_assets": 3, "network_edges": [[HUGE, 0]]},
                        }
                    }
                ),
            ),
            *BASELINE,
        ],
        "env.config.network_edges",
    ),
    Case(
        "service-asset-astronomical",
        lambda t: [
            "baseline",
            write(
                t,
                "s.yaml",
                yaml.safe_dump(
                    {
                        "env": {
                            "name": "maintenance",
                            "config": {"topology": "star", "num_assets": 3, "service_assets": [HUGE]},
                        }
                    }
                ),
            ),
            *BASELINE,
        ],
        "env.config.service_assets",
    ),
    Case(
        "non-utf8-config",
        lambda t: [
            "baseline",
            write(t, "latin1.yaml", b'env:\n  name: maintenance\n  config: {topology: "\xe9toile"}\n'),
            *BASELINE,
        ],
        "latin1.yaml: not UTF-8",
    ),
    Case(
        "empty-idx-dataset",
        lambda t: ["baseline", empty_idx(t), "--policy", "random", "--episodes", "1"],
        "t10k-images-idx3-ubyte: holds no images",
    ),
    Case(
        "plot-asset-out-of-range",
        lambda t: ["baseline", write(t, "m.yaml", STAR), *BASELINE, "--plot", str(t / "x.png"), "--plot-asset", "99"],
        "--plot-asset",
    ),
    Case(
        "plot-asset-negative",
        lambda t: ["baseline", write(t, "m.yaml", STAR), *BASELINE, "--plot", str(t / "x.png"), "--plot-asset", "-1"],
        "--plot-asset",
    ),
    Case(
        "plot-asset-without-plot",
        lambda t: ["baseline", write(t, "m.yaml", STAR), *BASELINE, "--plot-asset", "1"],
        "--plot-asset",
    ),
    Case(
        "tune-metric-typo",
        lambda t: ["tune", train_config(t, "tune: {metric: env_runners/availabilty}\n")],
        "tune.metric: 'env_runners/availabilty'",
    ),
    Case(
        "checkpoint-metric-typo",
        lambda t: ["train", train_config(t, ""), "--set", "training.checkpoint_metric=env_runners/maintenance_freq"],
        "did you mean 'env_runners/maintenance_frequency'",
    ),
    Case(
        "tune-default-metric-not-reported",
        lambda t: [
            "tune",
            write(
                t,
                "r.yaml",
                yaml.safe_dump(
                    {
                        "env": {"name": "referential"},
                        "algorithm": {"name": "eccles"},
                        "training": {
                            "iterations": 1,
                            "checkpoint_metric": "comm/validation_accuracy",
                            "output_dir": str(t / "runs"),
                        },
                    }
                ),
            ),
        ],
        "tune.metric: 'env_runners/episode_return_mean'",
    ),
    # --- more of the same kind
    Case(
        "episodes-astronomical",
        lambda t: ["baseline", write(t, "m.yaml", STAR), "--policy", "preventive", "--episodes", str(HUGE)],
        "--episodes",
    ),
    Case(
        "plot-into-missing-directory",
        lambda t: ["baseline", write(t, "m.yaml", STAR), *BASELINE, "--plot", str(t / "nope" / "x.png")],
        "--plot",
    ),
    Case(
        "episode-length-astronomical",
        lambda t: ["baseline", write(t, "m.yaml", STAR), *BASELINE, "--set", f"env.config.episode_length={HUGE}"],
        "env.config.episode_length",
    ),
    Case(
        "branching-without-tree",
        lambda t: ["baseline", write(t, "m.yaml", STAR), *BASELINE, "--set", "env.config.branching=3"],
        "env.config.branching",
    ),
    Case(
        "warehouse-agvs-astronomical",
        lambda t: [
            "baseline",
            write(t, "w.yaml", "env: {name: warehouse}\n"),
            "--policy",
            "fm",
            "--set",
            f"env.config.num_agvs={HUGE}",
        ],
        "env.config.num_agvs",
    ),
    Case(
        "warehouse-layout-memory",
        lambda t: [
            "baseline",
            write(t, "w.yaml", "env: {name: warehouse}\n"),
            "--policy",
            "fm",
            "--set",
            "env.config.aisles=200",
            "--set",
            "env.config.bays_per_side=200",
        ],
        "GiB",
    ),
    Case(
        "referential-messages-astronomical",
        lambda t: [
            "baseline",
            write(t, "r.yaml", "env: {name: referential}\n"),
            "--policy",
            "random",
            "--set",
            f"env.config.num_messages={HUGE}",
        ],
        "env.config.num_messages",
    ),
    Case(
        "referential-eval-batch-astronomical",
        lambda t: [
            "baseline",
            write(t, "r.yaml", "env: {name: referential}\n"),
            "--policy",
            "random",
            "--set",
            f"env.config.eval_batch_size={HUGE}",
        ],
        "env.config.eval_batch_size",
    ),
    Case(
        "carousel-pairs-astronomical",
        lambda t: [
            "baseline",
            write(t, "c.yaml", "env: {name: carousel}\n"),
            "--policy",
            "random",
            "--set",
            f"env.config.num_pairs={HUGE}",
        ],
        "env.config.num_pairs",
    ),
    Case(
        "binpack-num-items-astronomical",
        lambda t: ["baseline", binpack(t, {"num_items": HUGE}), "--policy", "hvraa"],
        "env.config.num_items",
    ),
    Case(
        "binpack-instances-not-utf8",
        lambda t: [
            "baseline",
            binpack(t, {"generator": "file", "instance_file": write(t, "bad.json", b"\xff\xfe{")}),
            "--policy",
            "hvraa",
        ],
        "bad.json' is not UTF-8",
    ),
    Case(
        "binpack-instances-wrong-shape",
        lambda t: ["baseline", instance_file(t, {"instances": "abc"}), "--policy", "hvraa"],
        "has no 'instances' list",
    ),
    Case(
        "training-seed-negative", lambda t: ["train", train_config(t, ""), "--set", "training.seed=-5"], "training.seed"
    ),
    Case(
        "training-seed-beyond-32-bit",
        lambda t: ["train", train_config(t, ""), "--set", f"training.seed={2**40}"],
        "training.seed",
    ),
    Case(
        "output-dir-is-a-file",
        lambda t: ["train", train_config(t, ""), "--set", f"training.output_dir={write(t, 'afile', 'x')}"],
        "training.output_dir",
    ),
    Case(
        "output-dir-unknown-uri-scheme",
        lambda t: ["train", train_config(t, ""), "--set", "training.output_dir=ftp://host/runs"],
        "training.output_dir",
    ),
    Case(
        "output-dir-relative-file-uri",
        lambda t: ["train", train_config(t, ""), "--set", "training.output_dir=file://runs"],
        "training.output_dir",
    ),
    Case(
        "yaml-nested-too-deep",
        lambda t: [
            "baseline",
            write(t, "deep.yaml", STAR + "tune: {grid: {x: " + "[" * 5000 + "]" * 5000 + "}}\n"),
            *BASELINE,
        ],
        "deep.yaml: nested too deeply",
    ),
    Case(
        "set-python-object-tag",
        lambda t: [
            "baseline",
            write(t, "m.yaml", STAR),
            *BASELINE,
            "--set",
            "env.config.topology=!!python/object/apply:os.system [echo hi]",
        ],
        "--set",
    ),
    Case(
        "grid-value-nan",
        lambda t: ["validate", train_config(t, "tune: {grid: {algorithm.actor_lr: [.nan]}}\n"), "--sweep"],
        "algorithm.actor_lr: nan is not a finite number",
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_exits_2_naming_the_culprit_and_writes_nothing(case, tmp_path):
    argv = case.argv(tmp_path)
    before = snapshot(tmp_path)
    command = argv[0]
    json_flag = ["--json"] if command in ("baseline", "train", "tune", "validate", "evaluate", "infer") else []
    res = coopmarl(*argv, *json_flag)
    assert_bad_input(res, case.culprit)
    assert snapshot(tmp_path) == before


def test_every_case_fails_for_its_own_reason(tmp_path):
    """The cases' inputs are otherwise valid: the shared pieces run (exit 0, strict JSON)."""
    res = coopmarl(
        "baseline",
        write(tmp_path, "m.yaml", STAR),
        *BASELINE,
        "--json",
        "--plot",
        str(tmp_path / "ok.png"),
        "--plot-asset",
        "3",
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert strict_json(res.stdout)["metrics"]["availability"]["n"] == 1
    res = coopmarl(
        "validate", train_config(tmp_path, "tune: {metric: env_runners/availability}\n"), "--json", "--sweep"
    )
    assert res.returncode == 0 and strict_json(res.stdout) == {
        "config": str(tmp_path / "train.yaml"),
        "env": "maintenance",
        "valid": True,
        "trainable": True,
        "grid_points": 1,
    }, res.stderr
    ok_items = instance_file(tmp_path, {"instances": [{"heights": [1, 2, 3], "durations": [1, 1, 1]}]})
    res = coopmarl("baseline", ok_items, "--policy", "hvraa", "--episodes", "1", "--json")
    assert res.returncode == 0, res.stderr[-2000:]


def test_nan_metric_becomes_null_in_strict_json(capsys):
    """A NaN (an empty or diverged run's metric) is written as null, never as a bare NaN."""
    from rllib_ext.cli import emit_json

    emit_json({"metrics": {"x": {"mean": float("nan"), "std": float("inf"), "n": 0}}, "ok": 1.5})
    assert strict_json(capsys.readouterr().out) == {"metrics": {"x": {"mean": None, "std": None, "n": 0}}, "ok": 1.5}


# ------------------------------------------------------------------ artefacts and checkpoints (slow tier)
@pytest.fixture(scope="module")
def artefact(maintenance_checkpoints, tmp_path_factory):
    """A one-iteration maintenance checkpoint (tests/conftest.maintenance_checkpoints) and its export."""
    checkpoint = maintenance_checkpoints["fcn"]
    art = tmp_path_factory.mktemp("bad_artefacts") / "art"
    res = coopmarl("export", checkpoint, art, "--json", timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    return checkpoint, art


def _edited(art: Path, tmp: Path, edit) -> Path:
    copy = tmp / "edited"
    shutil.copytree(art, copy)
    meta = json.loads((copy / "policy.json").read_text())
    edit(meta, copy)
    (copy / "policy.json").write_text(json.dumps(meta))
    return copy


def _rehash(meta: dict, art: Path) -> None:
    from rllib_ext.export import file_hashes

    meta["files"] = file_hashes(art)


def _failing_program(meta: dict, art: Path) -> None:
    import torch

    class Boom(torch.nn.Module):
        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            if obs.sum() > -1e30:
                raise RuntimeError("this program refuses to run")
            return obs

    torch.jit.save(torch.jit.script(Boom()), str(art / "shared.pt"))
    _rehash(meta, art)


ARTEFACT_CASES = {
    "missing-agents-key": (lambda m, a: m.pop("agents"), "missing key 'agents'"),
    "missing-env": (lambda m, a: m.pop("env"), "'env'"),
    "missing-files": (lambda m, a: m.pop("files"), "'files'"),
    "torchscript-absolute-path": (
        lambda m, a: m["modules"]["shared"].update(torchscript="/etc/passwd"),
        "'/etc/passwd' is outside the artefact directory",
    ),
    "torchscript-parent-path": (
        lambda m, a: m["modules"]["shared"].update(torchscript="../art/shared.pt"),
        "'../art/shared.pt' is outside the artefact directory",
    ),
    "file-not-hashed": (lambda m, a: m["files"].pop("shared.pt"), "'shared.pt' has no SHA-256"),
    "weights-tampered": (lambda m, a: (a / "shared.npz").write_bytes(b"\0" * 64), "shared.npz: its SHA-256"),
    "program-tampered": (
        lambda m, a: (a / "shared.pt").write_bytes((a / "shared.pt").read_bytes()[:-7] + b"x" * 7),
        "shared.pt: its SHA-256 does not match",
    ),
    "program-fails-when-run": (_failing_program, "an exported program failed: "),
    "program-truncated-and-rehashed": (
        lambda m, a: ((a / "shared.pt").write_bytes(b"PK\x03\x04broken"), _rehash(m, a)),
        "cannot load the TorchScript policy",
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(ARTEFACT_CASES))
def test_bad_artefact_exits_2_naming_it(artefact, tmp_path, name):
    _, art = artefact
    edit, culprit = ARTEFACT_CASES[name]
    bad = _edited(art, tmp_path, edit)
    before = snapshot(tmp_path)
    assert_bad_input(coopmarl("infer", bad, "--episodes", "1", "--json", "--quiet"), culprit)
    assert snapshot(tmp_path) == before


@pytest.mark.slow
def test_bad_export_evaluate_and_infer_arguments(artefact, tmp_path):
    checkpoint, art = artefact
    foreign = tmp_path / "notes"
    foreign.mkdir()
    (foreign / "todo.txt").write_text("mine")
    afile = tmp_path / "afile"
    afile.write_text("mine too")
    before = snapshot(tmp_path)
    assert_bad_input(coopmarl("export", checkpoint, foreign, "--json"), "is not an exported policy")
    assert_bad_input(coopmarl("export", checkpoint, afile, "--json"), "is not an exported policy")
    assert_bad_input(coopmarl("evaluate", checkpoint, "--episodes", "1", "--seed", "-3", "--json"), "--seed")
    assert_bad_input(
        coopmarl("evaluate", checkpoint, "--episodes", "1", "--plot", tmp_path / "no" / "x.png", "--json"), "--plot"
    )
    assert_bad_input(coopmarl("infer", art, "--episodes", "0", "--json"), "--episodes")
    assert snapshot(tmp_path) == before
    # the TypeError: evaluate --plot on a maintenance checkpoint draws its figure
    png = tmp_path / "eval.png"
    res = coopmarl("evaluate", checkpoint, "--episodes", "1", "--plot", png, "--json", "--quiet", timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert png.read_bytes()[:4] == b"\x89PNG" and strict_json(res.stdout)["metrics"]
