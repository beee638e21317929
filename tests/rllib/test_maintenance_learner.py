"""The A2C learner: loss against a hand computation, optimizer split, and the TD advantage."""

import numpy as np
import pytest
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.evaluation.postprocessing import Postprocessing
from ray.rllib.utils.postprocessing.value_predictions import compute_value_targets

import rllib_ext.training as tr
from rllib_ext.experiment import validate
from rllib_ext.maintenance.env import MaintenanceMultiAgentEnv


@pytest.fixture(scope="module")
def learner_and_config():
    raw = {
        "env": {"name": "maintenance", "config": {"topology": "star"}},
        "algorithm": {
            "name": "a2c",
            "train_batch_size": 40,
            "entropy_coeff": 0.05,
            "vf_loss_coeff": 0.5,
            "actor_lr": 2e-4,
            "critic_lr": 7e-4,
        },
        "model": {"critic": "maac"},
    }
    config = tr.build_algorithm_config(validate(raw))
    learner = config.build_learner(env=MaintenanceMultiAgentEnv({"topology": "star"}))
    learner.build()
    return learner, config


def test_a2c_loss_matches_hand_computation(learner_and_config):
    learner, config = learner_and_config
    module = learner.module["shared"]
    torch.manual_seed(0)
    b = 6
    batch = {
        Columns.OBS: {"obs": torch.randn(b, 18), "state": torch.randn(b, 9, 18)},
        Columns.ACTIONS: torch.randint(0, 7, (b,)),
        Postprocessing.ADVANTAGES: torch.randn(b),
        Postprocessing.VALUE_TARGETS: torch.randn(b),
    }
    fwd = module.forward_train(batch)
    loss = learner.compute_loss_for_module(module_id="shared", config=config, batch=batch, fwd_out=fwd)
    logp = torch.log_softmax(fwd[Columns.ACTION_DIST_INPUTS], -1)
    chosen = logp.gather(1, batch[Columns.ACTIONS][:, None]).squeeze(1)
    entropy = -(logp.exp() * logp).sum(-1)
    values = module.compute_values(batch)
    expected = (
        (-chosen * batch[Postprocessing.ADVANTAGES]).mean()
        + 0.5 * ((values - batch[Postprocessing.VALUE_TARGETS]) ** 2).mean()
        - 0.05 * entropy.mean()
    )
    assert float(loss) == pytest.approx(float(expected), rel=1e-5)
    # a PPO-style clipped ratio would be the same here only at ratio 1; the entropy
    # sign matters: flipping it changes the loss
    assert float(loss) != pytest.approx(float(expected + 0.1 * entropy.mean()), rel=1e-5)


def test_actor_and_critic_have_separate_optimizers_and_learning_rates(learner_and_config):
    learner, _ = learner_and_config
    module = learner.module["shared"]
    optimizers = dict(learner.get_optimizers_for_module("shared"))
    assert set(optimizers) == {"actor", "critic"}
    critic_ids = {id(p) for p in module.critic.parameters()}
    actor_params = [p for g in optimizers["actor"].param_groups for p in g["params"]]
    critic_params = [p for g in optimizers["critic"].param_groups for p in g["params"]]
    assert critic_ids == {id(p) for p in critic_params}
    assert not critic_ids & {id(p) for p in actor_params}
    assert len(actor_params) + len(critic_params) == len(list(module.parameters()))
    assert optimizers["actor"].param_groups[0]["lr"] == pytest.approx(2e-4)
    assert optimizers["critic"].param_groups[0]["lr"] == pytest.approx(7e-4)
    assert all(g["fused"] for o in optimizers.values() for g in o.param_groups)  # learners.adam: one kernel a step


def test_lambda_zero_gives_the_one_step_td_advantage():
    """A(O, r) = r + gamma V(O') - V(O) (thesis eq. 3.8), bootstrapping at a truncation."""
    gamma = 0.9
    values = np.array([1.0, 2.0, -1.0, 0.5, 3.0])  # the last entry is V of the state after truncation
    rewards = np.array([0.5, -1.0, 2.0, 1.0, 0.0])
    terminateds = np.zeros(5)
    truncateds = np.array([0, 0, 0, 1, 0], dtype=float)  # t = 3 ends the chunk; t = 4 is the bootstrap slot
    targets = compute_value_targets(values, rewards, terminateds, truncateds, gamma=gamma, lambda_=0.0)
    advantages = targets - values
    expected = rewards[:4] + gamma * values[1:] - values[:4]
    assert np.allclose(advantages[:4], expected)
    # lambda > 0 differs (multi-step), so the choice is visible
    gae = compute_value_targets(values, rewards, terminateds, truncateds, gamma=gamma, lambda_=0.95) - values
    assert not np.allclose(gae[:4], expected)
    assert tr.AlgorithmSection(name="a2c").lambda_ == 0.0


def test_joint_fast_path_gives_the_per_agent_gradient():
    """Shared reward + centralised critic: joint-view actor gradient = N x per-agent gradient, critic's equal."""
    from rllib_ext.maintenance.env import MaintenanceJointEnv

    raw = {
        "env": {"name": "maintenance", "config": {"topology": "star"}},
        "algorithm": {"name": "a2c", "train_batch_size": 40, "entropy_coeff": 0.05},
        "model": {"critic": "convmaac", "actor_hidden": [16, 16], "critic_hidden": [16, 16], "gcn_hidden": 8},
    }
    per_cfg = tr.build_algorithm_config(validate(raw))
    joint_raw = dict(raw, training={"agent_view": "joint"})
    joint_cfg = tr.build_algorithm_config(validate(joint_raw))
    per = per_cfg.build_learner(env=MaintenanceMultiAgentEnv({"topology": "star"}))
    per.build()
    joint = joint_cfg.build_learner(env=MaintenanceJointEnv({"topology": "star"}))
    joint.build()
    m_per, m_joint = per.module["shared"], joint.module["default_policy"]
    m_joint.load_state_dict(m_per.state_dict())

    torch.manual_seed(3)
    b, n = 5, 9
    states = torch.randn(b, n, 18)
    actions = torch.randint(0, 7, (b, n))
    adv, targets = torch.randn(b), torch.randn(b)
    per_batch = {
        Columns.OBS: {"obs": states.reshape(b * n, 18), "state": states.repeat_interleave(n, dim=0)},
        Columns.ACTIONS: actions.reshape(-1),
        Postprocessing.ADVANTAGES: adv.repeat_interleave(n),
        Postprocessing.VALUE_TARGETS: targets.repeat_interleave(n),
    }
    joint_batch = {
        Columns.OBS: states,
        Columns.ACTIONS: actions,
        Postprocessing.ADVANTAGES: adv,
        Postprocessing.VALUE_TARGETS: targets,
    }

    def grads(learner, module, module_id, config, batch):
        module.zero_grad()
        loss = learner.compute_loss_for_module(
            module_id=module_id, config=config, batch=batch, fwd_out=module.forward_train(batch)
        )
        loss.backward()
        return {k: p.grad.clone() for k, p in module.named_parameters()}

    g_per = grads(per, m_per, "shared", per_cfg, per_batch)
    g_joint = grads(joint, m_joint, "default_policy", joint_cfg, joint_batch)
    for name, g in g_per.items():
        expected = g if name.startswith("critic") else n * g
        assert torch.allclose(g_joint[name], expected, atol=1e-5, rtol=1e-4), name
