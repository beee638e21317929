"""``algorithm.entropy_floor``: decisions whose policy entropy fell below the floor are pushed back up.

The penalty ``mean_i max(0, floor - H_i)`` is checked against hand-computed values (loss mask and
per-agent division included); in real training it is checked against the learner's own entropy
metric, and shown to change the learned policy, on both domains the A2C / PPO learners train
(maintenance per agent and on the vector sampler's joint samples, the warehouse's HSNAC on PPO).
Domains with their own update rules reject the key, naming it.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
from ray.rllib.core.columns import Columns

from envs.common.config import ConfigError
from rllib_ext.experiment import load_experiment
from rllib_ext.learners import ENTROPY_FLOOR_KEY, entropy_floor_penalty, masked_mean
from tests.rllib.inprocess import train_in_process

REPO = Path(__file__).resolve().parents[2]
MAINTENANCE = REPO / "tune_configs/maintenance/quickstart.yaml"
WAREHOUSE = REPO / "tune_configs/warehouse/hsnac_tiny.yaml"
#: (config, overrides, modules): A2C per agent, A2C on joint samples with per-agent semantics, HSNAC on PPO
CASES = {
    "maintenance": (MAINTENANCE, [], ["shared"]),
    "maintenance-vector": (
        MAINTENANCE,
        ["training.sampler=vector", "training.num_envs_per_env_runner=2"],
        ["default_policy"],
    ),
    "warehouse-ppo": (
        WAREHOUSE,
        ["algorithm.name=ppo", "algorithm.num_epochs=2", "algorithm.minibatch_size=100"],
        ["manager", "agv", "picker"],
    ),
}


def _config(extra: dict) -> SimpleNamespace:
    return SimpleNamespace(learner_config_dict=extra)


def test_the_penalty_is_the_mean_shortfall_below_the_floor_over_the_counted_decisions():
    entropy = torch.tensor([0.0, 0.1, 0.5, 2.0])
    got = entropy_floor_penalty(entropy, torch.mean, _config({"entropy_floor": 0.3}))
    assert got.item() == pytest.approx((0.3 + 0.2 + 0 + 0) / 4)
    mask = masked_mean({Columns.LOSS_MASK: torch.tensor([False, True, True, True])})
    assert entropy_floor_penalty(entropy, mask, _config({"entropy_floor": 0.3})).item() == pytest.approx(0.2 / 3)
    # joint samples of 4 agents: the floor is per agent's decision, so the sum over agents is divided by 4
    per_agent = _config({"entropy_floor": 0.3, "per_agent_mean": 4})
    assert entropy_floor_penalty(entropy, torch.mean, per_agent).item() == pytest.approx((0.3 + 0.275 + 0.175 + 0) / 4)
    assert entropy_floor_penalty(entropy, torch.mean, _config({})) is None


def test_the_penalty_pushes_low_entropy_decisions_up_and_leaves_the_others():
    logits = torch.tensor([[4.0, 0.0, 0.0], [0.0, 0.0, 0.0]], requires_grad=True)
    entropy = torch.distributions.Categorical(logits=logits).entropy()  # [0.21, 1.10] nats
    entropy_floor_penalty(entropy, torch.mean, _config({"entropy_floor": 0.5})).backward()
    assert logits.grad[0, 0] > 0  # descending the penalty lowers the dominant logit: entropy up
    assert torch.count_nonzero(logits.grad[1]) == 0  # above the floor: no gradient


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("algorithm.entropy_floor=0", "entropy_floor"),
        ("algorithm.entropy_floor=-0.1", "entropy_floor"),
        ("algorithm.entropy_floor_coeff=2.0", "entropy_floor_coeff"),
    ],
)
def test_bad_entropy_floor_settings_are_rejected_naming_the_key(override, message):
    with pytest.raises(ConfigError, match=message):
        load_experiment(MAINTENANCE, [override])


@pytest.mark.parametrize(
    "config", ["tune_configs/binpack/alphazero_tiny.yaml", "tune_configs/referential/eccles_digits.yaml"]
)
def test_domains_with_their_own_update_rule_reject_the_floor(config):
    with pytest.raises(ConfigError, match="entropy_floor"):
        load_experiment(REPO / config, ["algorithm.entropy_floor=0.1"])


@pytest.mark.parametrize("case", list(CASES))
def test_training_pays_the_floors_shortfall_and_keeps_a_higher_entropy(case):
    path, overrides, modules = CASES[case]
    common = [*overrides, "algorithm.entropy_coeff=0.0", "algorithm.actor_lr=0.01", "training.seed=3"]
    floor = 5.0  # above every decision's entropy (at most ln 7 = 1.95 for an asset): the penalty is 5 - H
    (plain,) = train_in_process(path, 1, common)
    (floored,) = train_in_process(
        path, 1, [*common, f"algorithm.entropy_floor={floor}", "algorithm.entropy_floor_coeff=1.0"]
    )
    for mid in modules:
        row = floored["learners"][mid]
        # the penalty is logged next to the learner's entropy of the same (last) minibatch
        assert row[ENTROPY_FLOOR_KEY] == pytest.approx(floor - row["entropy"], abs=1e-4)
        assert ENTROPY_FLOOR_KEY not in plain["learners"][mid]
    # One iteration: the same seed samples the same batch and cuts it into the same minibatches, so the
    # last minibatch's entropy is measured on the same decisions after the earlier gradient steps of the
    # iteration (several minibatches in every case). With the floor those steps made the policy more random.
    last_plain = sum(plain["learners"][mid]["entropy"] for mid in modules)
    last_floored = sum(floored["learners"][mid]["entropy"] for mid in modules)
    assert math.isfinite(last_plain) and last_floored > last_plain + 1e-3, (last_plain, last_floored)
