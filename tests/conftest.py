"""Shared pytest fixtures for coopmarl."""

import json
import math
import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]

# One torch thread in the test process and the CLI drivers it starts, as Ray gives every trial (one CPU,
# OMP_NUM_THREADS=1): in-process trainings otherwise take a thread per core, which on 2 cores shared with
# Ray's processes made an AlphaZero self-play iteration 13x slower (tests/rllib/test_alphazero_runners.py).
os.environ.setdefault("OMP_NUM_THREADS", "1")

#: Seconds each test file took in a recorded run of the suite, used only to schedule files under ``pytest -n 2`` (what
#: ``.ci/run`` runs): the longest start first, so that no long file is left to run alone at the end. Refresh with
#: ``COOPMARL_RECORD_DURATIONS=tests/durations.json pytest tests``; a file missing from it is scheduled first.
DURATIONS = REPO / "tests" / "durations.json"

#: Files that share one xdist work unit, because they share a session fixture that is costly to build (each
#: worker that runs one of them would build it again).
SHARED_UNITS = {
    "maintenance_checkpoints": (
        "tests/cli/test_bad_inputs.py",
        "tests/rllib/test_artefact_trust.py",
        "tests/rllib/test_lifecycle_export.py",
    ),
}


def _test_file(nodeid: str) -> str:
    return nodeid.split("::", 1)[0]


def pytest_collection_modifyitems(config, items):
    """Order files by their recorded cost, longest first (a stable sort: tests keep their order inside a file),
    and make each file one xdist work unit (``--dist loadgroup``), merged where :data:`SHARED_UNITS` says."""
    seconds = json.loads(DURATIONS.read_text()) if DURATIONS.is_file() else {}
    unit_of = {path: unit for unit, paths in SHARED_UNITS.items() for path in paths}
    files = {item: _test_file(item.nodeid) for item in items}
    cost: dict[str, float] = defaultdict(float)
    for path in set(files.values()):
        cost[unit_of.get(path, path)] += seconds.get(path, math.inf)
    units = {item: unit_of.get(path, path) for item, path in files.items()}
    for item, unit in units.items():
        item.add_marker(pytest.mark.xdist_group(unit))
    items.sort(key=lambda item: -cost[units[item]])


_RECORD = os.environ.get("COOPMARL_RECORD_DURATIONS")
_seconds: dict[str, float] = defaultdict(float)


def pytest_runtest_logreport(report):
    if _RECORD:
        _seconds[_test_file(report.nodeid)] += report.duration  # setup, call and teardown


def pytest_sessionfinish(session, exitstatus):
    if _RECORD and not hasattr(session.config, "workerinput"):  # the controller (or a run without xdist)
        Path(_RECORD).write_text(json.dumps({k: round(v, 1) for k, v in sorted(_seconds.items())}, indent=1) + "\n")


@pytest.fixture(autouse=True, scope="module")
def _ray_does_not_outlive_its_module():
    """A test file that leaves a local Ray running (an Algorithm built in the process) does not hand it to the
    next file on the same worker: a file that starts its own Ray with ``ray.init`` would fail on it."""
    yield
    ray = sys.modules.get("ray")
    if ray is not None and ray.is_initialized():
        ray.shutdown()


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
