"""Shared pytest fixtures for coopmarl."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]

# One torch thread in the test process and the CLI drivers it starts, as Ray gives every trial (one CPU,
# OMP_NUM_THREADS=1): in-process trainings otherwise take a thread per core, which on 2 cores shared with
# Ray's processes made an AlphaZero self-play iteration 13x slower (tests/rllib/test_alphazero_runners.py).
os.environ.setdefault("OMP_NUM_THREADS", "1")

#: The actors of :func:`maintenance_checkpoints`, by label: the model section each trial trains.
_FCN = {"critic": "convmaac", "actor_hidden": [32, 32], "critic_hidden": [32, 32], "gcn_hidden": 16, "use_lstm": False}
MAINTENANCE_ACTORS = {"fcn": _FCN, "lstm": {**_FCN, "use_lstm": True, "lstm_cell_size": 16, "max_seq_len": 10}}


@pytest.fixture
def repo() -> Path:
    return REPO


@pytest.fixture(scope="session")
def maintenance_checkpoints(tmp_path_factory) -> dict[str, Path]:
    """Real checkpoints of one tiny maintenance sweep (``coopmarl tune``, one iteration per trial), shared by
    the export, artefact-trust and bad-input tests so that the suite starts Ray and Tune once for them, not
    three times. One trial per :data:`MAINTENANCE_ACTORS` label; the star network without the asset id in
    the observation, so both actors can run on networks of other sizes. Also ``"config"``: the sweep's
    YAML (an env section ``infer --env`` accepts). Tests read these checkpoints; they never edit them."""
    tmp = tmp_path_factory.mktemp("maintenance_checkpoints")
    raw = {
        "env": {"name": "maintenance", "config": {"topology": "star", "include_asset_id": False}},
        "algorithm": {"name": "a2c", "train_batch_size": 400},
        "training": {"iterations": 1, "checkpoint_every": 1, "output_dir": str(tmp / "results"), "name": "exp"},
        "tune": {"grid": {"model": list(MAINTENANCE_ACTORS.values())}},
    }
    cfg = tmp / "exp.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    out = subprocess.run(
        [sys.executable, "-m", "rllib_ext", "tune", str(cfg), "--json"],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=REPO,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    exp_dir = Path(json.loads(out.stdout.strip().splitlines()[-1])["experiment_dir"])
    found: dict[str, Path] = {"config": cfg}
    for params in exp_dir.glob("*/params.json"):
        model = json.loads(params.read_text())["grid"]["model"]
        label = next(k for k, v in MAINTENANCE_ACTORS.items() if v == model)
        found[label] = sorted(params.parent.glob("checkpoint_*"))[-1]
    assert set(found) == {"config", *MAINTENANCE_ACTORS}
    return found
