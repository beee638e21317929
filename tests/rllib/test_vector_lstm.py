"""``model.use_lstm`` on the vector sampler: the joint LSTM actor samples, trains and exports as the per-agent one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from rllib_ext import training as tr
from rllib_ext.experiment import load_experiment

REPO = Path(__file__).resolve().parents[2]
QUICKSTART = REPO / "tune_configs/maintenance/quickstart.yaml"
LSTM = [
    "training.sampler=vector",
    "training.num_envs_per_env_runner=3",
    "model.use_lstm=true",
    "model.critic_lstm=true",
    "model.lstm_cell_size=8",
    "model.actor_hidden=[16, 16]",
    "model.critic_hidden=[16, 16]",
    "model.gcn_hidden=8",
    "model.max_seq_len=7",
    "algorithm.minibatch_size=null",
]


def _tensor(x):
    return torch.as_tensor(np.asarray(x))


@pytest.mark.slow
def test_the_learner_recomputes_the_sampled_logits_across_cut_chunks_and_episode_ends():
    """The runner carries every copy's LSTM state step by step; RLlib's learner connector cuts the episodes into
    ``max_seq_len`` sequences and starts each from the state stored with the step before it. With the same
    weights, the learner's forward over the sequences must give the logits the runner sampled with: across
    fragments (a continued chunk starts from the previous chunk's last state, its one-step lookback) and
    across episode ends (the state goes back to zeros)."""
    from ray.rllib.core import DEFAULT_MODULE_ID
    from ray.rllib.core.columns import Columns

    # episodes of 20 steps, fragments of 30 steps per copy: every sample cuts some episode mid-way
    experiment = load_experiment(QUICKSTART, [*LSTM, "algorithm.train_batch_size=90", "env.config.episode_length=20"])
    algo = tr.build_algorithm_config(experiment).build_algo()
    try:
        runner, learner = algo.env_runner, algo.learner_group._learner
        episodes = runner.sample(num_timesteps=90, explore=True) + runner.sample(num_timesteps=90, explore=True)
        continued = [e for e in episodes if e.t_started > 0]
        assert continued and any(e.is_done for e in episodes)
        assert all(e.t_started % 20 == 10 for e in continued)  # the second sample continues the cut episodes
        module = learner.module[DEFAULT_MODULE_ID]
        module.load_state_dict(runner.module.state_dict(), strict=False)  # the critic is the learner's own
        batch = learner._learner_connector(
            rl_module=learner.module, batch={}, episodes=episodes, shared_data={}, metrics=learner.metrics
        )[DEFAULT_MODULE_ID]
    finally:
        algo.stop()
    obs, state_in = _tensor(batch[Columns.OBS]), {k: _tensor(v) for k, v in batch[Columns.STATE_IN].items()}
    assert obs.shape[1:] == (7, 9, 18) and state_in["h"].shape[1:] == (9, 2, 8)
    mask = np.asarray(batch[Columns.LOSS_MASK]).astype(bool)
    sampled = np.asarray(batch[Columns.ACTION_DIST_INPUTS])[mask]
    assert mask.sum() == 180
    with torch.no_grad():
        logits = module.forward_train({Columns.OBS: obs, Columns.STATE_IN: state_in})[Columns.ACTION_DIST_INPUTS]
        zeros = {k: torch.zeros_like(v) for k, v in state_in.items()}
        from_zeros = module.forward_train({Columns.OBS: obs, Columns.STATE_IN: zeros})[Columns.ACTION_DIST_INPUTS]
    np.testing.assert_allclose(logits.numpy()[mask], sampled, rtol=1e-5, atol=1e-5)
    # the states matter: started from zeros, the sequences that begin mid-episode give other logits
    assert np.abs(from_zeros.numpy()[mask] - sampled).max() > 1e-3
    # and a sequence begins from zeros exactly where an episode begins
    starts = np.abs(state_in["h"].numpy()).reshape(len(mask), -1).sum(1) == 0
    assert 0 < starts.sum() < len(mask)


@pytest.mark.slow
def test_a_vector_trained_lstm_actor_trains_exports_and_acts_as_its_module(tmp_path):
    """Two updates on the vector sampler, then the artefact (TorchScript and weights-only) run step by step
    with its own state gives, on a whole episode, the logits the joint module gives the whole sequence
    at once; ``coopmarl evaluate`` drives the checkpoint to the same greedy actions."""
    from ray.rllib.core.columns import Columns

    from envs.maintenance import MaintenanceCore
    from rllib_ext.checkpoints import load_module, write_experiment
    from rllib_ext.export import export
    from rllib_ext.maintenance.deploy import ExportedPolicy
    from rllib_ext.maintenance.evaluation import ModulePolicy

    experiment = load_experiment(QUICKSTART, [*LSTM, "algorithm.train_batch_size=120"])
    algo = tr.build_algorithm_config(experiment).build_algo()
    try:
        for _ in range(2):
            result = algo.train()
        checkpoint = tmp_path / "checkpoint"
        algo.save_to_path(str(checkpoint))
    finally:
        algo.stop()
    learner = result["learners"]["default_policy"]
    assert np.isfinite(learner["policy_loss"]) and np.isfinite(learner["vf_loss"])
    assert result["num_env_steps_sampled_lifetime"] == 240

    write_experiment(checkpoint, experiment.raw)
    meta = export(checkpoint, tmp_path / "art")
    spec = meta["modules"]["shared"]
    assert spec["inputs"] == ["obs", "h", "c"] and spec["recurrent"]["layout"] == "[batch, layers, cell]"
    module = load_module(checkpoint)
    core = MaintenanceCore(experiment.env.config)
    core.reset(3)
    policies = {
        "torchscript": ExportedPolicy(tmp_path / "art"),
        "weights-only": ExportedPolicy(tmp_path / "art", weights_only=True),
    }
    evaluation = ModulePolicy(module)
    steps, observations, per_step = 25, [], {name: [] for name in policies}
    for _ in range(steps):
        observations.append(np.array(core.obs, dtype=np.float32))
        for name, policy in policies.items():
            if core.t == 0:
                policy.reset()
            per_step[name].append(policy.logits(core.obs))
        actions = evaluation(core)
        np.testing.assert_array_equal(actions, per_step["torchscript"][-1].argmax(-1))
        core.step(actions)
    sequence = torch.from_numpy(np.stack(observations))[None]  # [1, T, N, F]
    state = {k: torch.from_numpy(v)[None] for k, v in module.get_initial_state().items()}
    with torch.no_grad():
        whole = module.forward_inference({Columns.OBS: sequence, Columns.STATE_IN: state})[Columns.ACTION_DIST_INPUTS]
    for name in policies:
        np.testing.assert_allclose(np.stack(per_step[name]), whole[0].numpy(), rtol=1e-4, atol=1e-5, err_msg=name)


def test_the_lstm_is_rejected_where_it_is_not_built():
    from envs.common.config import ConfigError

    with pytest.raises(ConfigError, match="training.agent_view: 'joint' does not support model.use_lstm"):
        tr.build_algorithm_config(load_experiment(QUICKSTART, ["training.agent_view=joint", "model.use_lstm=true"]))
    graph = ["training.sampler=vector", "model.use_lstm=true", "model.actor=graph", "env.config.include_asset_id=false"]
    with pytest.raises(ConfigError, match="model.use_lstm: not supported with model.actor: 'graph'"):
        tr.build_algorithm_config(load_experiment(QUICKSTART, graph))
