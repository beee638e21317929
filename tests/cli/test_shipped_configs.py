"""Every experiment YAML shipped under ``tune_configs/`` validates against the config dataclasses."""

from pathlib import Path

import pytest

import rllib_ext.training  # noqa: F401  (registers the algorithm/model/training sections)
from rllib_ext.experiment import load_experiment

REPO = Path(__file__).resolve().parents[2]
SHIPPED = sorted((REPO / "tune_configs").rglob("*.yaml"))


def test_there_are_shipped_configs_for_every_domain():
    domains = {p.relative_to(REPO / "tune_configs").parts[0] for p in SHIPPED}
    assert {"maintenance", "binpack", "warehouse", "referential", "carousel"} <= domains


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(REPO / "tune_configs")))
def test_shipped_config_validates(path, monkeypatch):
    monkeypatch.chdir(REPO)  # data_dir entries are relative to the repository root
    load_experiment(path)  # raises ConfigError naming the bad key


def test_the_scheduled_mnist_preset_decays_both_entropy_terms(monkeypatch):
    monkeypatch.chdir(REPO)
    section = load_experiment(REPO / "tune_configs/referential/eccles_mnist_scheduled.yaml").sections["algorithm"]
    assert section.entropy_schedule == "linear" and section.schedule_entropy_target
