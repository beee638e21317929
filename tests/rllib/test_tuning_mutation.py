"""What population-based training does when it exploits, done by hand: a trial built from a
mutated param space restores a donor's checkpoint.

Tune's PBT pauses the weaker trial, sets its config to the donor's config with some values
mutated, starts a new Algorithm from that config and restores the donor's checkpoint into it.
These tests do exactly that in-process: train a tiny donor, save, build an Algorithm from the
mutated coopmarl param space, restore, and check that it holds the donor's weights and Adam
moments but runs with the new learning rates, entropy coefficient (A2C/PPO) and the new Eccles
lambda / beta / entropy target / listener entropy weight.
"""

import pytest
import torch

import rllib_ext.training as tr
from rllib_ext.experiment import validate

pytestmark = pytest.mark.slow

MAINTENANCE = {
    "env": {"name": "maintenance", "config": {"topology": "star"}},
    "model": {"critic": "convmaac", "actor_hidden": [16, 16], "critic_hidden": [16, 16], "gcn_hidden": 8},
    "training": {"num_envs_per_env_runner": 1},
}
REFERENTIAL = {
    "env": {"name": "referential", "config": {"dataset": "digits"}},
    "algorithm": {"name": "eccles", "updates_per_iteration": 3, "eval_games": 50, "batch_size": 16},
    "model": {"head_hidden": 16},
}


def param_space(raw, grid):
    return {"coopmarl_experiment": raw, "grid": grid}


def learner_of(algo):
    learner = algo.learner_group._learner  # the local learner (num_learners = 0)
    assert learner is not None
    return learner


def weights(learner):
    return {
        mid: {k: v.detach().clone() for k, v in learner.module[mid].state_dict().items()}
        for mid in learner.module.keys()
    }


def adam_moments(learner):
    """Per optimizer name: the exp_avg / exp_avg_sq / step tensors, in parameter order."""
    out = {}
    for name, optimizer in learner._named_optimizers.items():
        out[name] = [
            (s["exp_avg"].clone(), s["exp_avg_sq"].clone(), float(s["step"]))
            for s in (optimizer.state[p] for g in optimizer.param_groups for p in g["params"])
        ]
    return out


def assert_same(a, b):
    """Equal nested dicts / lists / tuples of tensors and numbers."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            assert_same(a[key], b[key])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_same(x, y)
    else:
        assert torch.equal(torch.as_tensor(a), torch.as_tensor(b))


def donor_and_exploiter(raw, old, new, tmp_path):
    algo_class = tr.algorithm_class(validate(raw))
    donor = algo_class(config=param_space(raw, old))
    donor.train()
    saved = donor.save(str(tmp_path / "donor"))
    before = weights(learner_of(donor)), adam_moments(learner_of(donor))
    exploiter = algo_class(config=param_space(raw, new))
    exploiter.restore(saved)
    return donor, exploiter, before


@pytest.mark.parametrize("algorithm", ["a2c", "ppo"])
def test_a2c_ppo_restore_keeps_donor_weights_and_adam_state_with_the_new_lrs_and_entropy(algorithm, tmp_path):
    raw = {**MAINTENANCE, "algorithm": {"name": algorithm, "train_batch_size": 100}}
    old = {"algorithm.actor_lr": 1e-3, "algorithm.critic_lr": 2e-3, "algorithm.entropy_coeff": 0.01}
    new = {"algorithm.actor_lr": 3e-4, "algorithm.critic_lr": 5e-3, "algorithm.entropy_coeff": 0.05}
    donor, exploiter, (donor_weights, donor_moments) = donor_and_exploiter(raw, old, new, tmp_path)
    try:
        learner = learner_of(exploiter)
        assert_same(weights(learner), donor_weights)
        moments = adam_moments(learner)
        assert_same(moments, donor_moments)
        assert all(step >= 1 for steps in moments.values() for _, _, step in steps)  # the donor had stepped
        optimizers = dict(learner.get_optimizers_for_module("shared"))
        # the lr the next update will use: the new config's, not the one the checkpoint was saved with
        assert [g["lr"] for g in optimizers["actor"].param_groups] == [pytest.approx(3e-4)]
        assert [g["lr"] for g in optimizers["critic"].param_groups] == [pytest.approx(5e-3)]
        entropy = learner.entropy_coeff_schedulers_per_module["shared"].get_current_value()
        assert float(entropy) == pytest.approx(0.05)
        assert exploiter.iteration == donor.iteration == 1  # Tune's iteration count continues from the donor's

        # the next update runs with them and moves the donor's weights
        result = exploiter.train()
        assert result["training_iteration"] == 2
        after = weights(learner)
        assert any(not torch.equal(after["shared"][k], donor_weights["shared"][k]) for k in after["shared"])
        assert [g["lr"] for g in optimizers["actor"].param_groups] == [pytest.approx(3e-4)]
        logged = result["learners"]["shared"]  # what the learner used in that update
        assert logged["actor_learning_rate"] == pytest.approx(3e-4)
        assert logged["critic_learning_rate"] == pytest.approx(5e-3)
        assert logged["curr_entropy_coeff"] == pytest.approx(0.05)
        # the checkpoint it writes records the new values (a later exploit of it starts from them)
        assert exploiter.config.coopmarl_experiment["algorithm"]["actor_lr"] == pytest.approx(3e-4)
    finally:
        donor.stop()
        exploiter.stop()


def test_eccles_restore_keeps_donor_state_with_the_new_lr_lambda_beta_and_targets(tmp_path):
    raw = REFERENTIAL
    old = {
        "algorithm.lr": 3e-4,
        "algorithm.entropy_weight": 32.0,
        "algorithm.entropy_target_weight": 0.3,
        "algorithm.entropy_target": 1.0,
        "algorithm.listener_entropy_coeff": 0.03,
    }
    new = {
        "algorithm.lr": 1e-3,
        "algorithm.entropy_weight": 8.0,
        "algorithm.entropy_target_weight": 0.1,
        "algorithm.entropy_target": 0.5,
        "algorithm.listener_entropy_coeff": 0.01,
    }
    donor, exploiter, (donor_weights, donor_moments) = donor_and_exploiter(raw, old, new, tmp_path)
    try:
        learner = learner_of(exploiter)
        assert_same(weights(learner), donor_weights)
        assert_same(adam_moments(learner), donor_moments)
        for name, optimizer in learner._named_optimizers.items():
            assert [g["lr"] for g in optimizer.param_groups] == [pytest.approx(1e-3)], name
        c = learner.config.learner_config_dict
        assert (c["entropy_weight"], c["entropy_target_weight"], c["entropy_target"], c["listener_entropy_coeff"]) == (
            8.0,
            0.1,
            0.5,
            0.01,
        )
        assert learner.current_entropy_weight() == pytest.approx(8.0)  # lambda (constant schedule)
        assert learner.current_entropy_target_weight() == pytest.approx(0.1)  # beta
        # the driver's schedule state (episodes played -> epochs of the entropy schedule) is the donor's
        assert exploiter.episodes == donor.episodes > 0

        result = exploiter.train()
        speaker = next(mid for mid in result["learners"] if mid.startswith("speaker"))
        assert result["learners"][speaker]["entropy_weight"] == pytest.approx(8.0)
        assert result["learners"][speaker]["entropy_target_weight"] == pytest.approx(0.1)
        assert exploiter.episodes == 2 * donor.episodes
    finally:
        donor.stop()
        exploiter.stop()


def test_an_eccles_trial_restored_mid_run_trains_exactly_as_the_uninterrupted_one(tmp_path):
    """Tune pauses and resumes trials (PBT, a population larger than the CPUs), PBT restores donors
    and a replay restores at each config switch: every restore must continue the games and the
    sampled messages and answers where the checkpoint left them, or the replay trains on other
    samples and cannot reproduce its trial. Same process, so both runs share torch's global RNG:
    only a stream the checkpoint carries can make the two agree."""
    raw = REFERENTIAL
    grid = {"algorithm.entropy_weight": 16.0}
    algo_class = tr.algorithm_class(validate(raw))
    uninterrupted = algo_class(config=param_space(raw, grid))
    restored = None
    try:
        uninterrupted.train()
        saved = uninterrupted.save(str(tmp_path / "after_1"))
        torch.rand(7)  # the global generator moves on, as it does in another process
        expected = [uninterrupted.train() for _ in range(2)]
        expected_weights = weights(learner_of(uninterrupted))

        restored = algo_class(config=param_space(raw, grid))
        restored.restore(saved)
        got = [restored.train() for _ in range(2)]
        assert_same(weights(learner_of(restored)), expected_weights)
        keys = ("train_reward", "validation_accuracy", "episodes")
        assert [[r["comm"][k] for k in keys] for r in got] == [[r["comm"][k] for k in keys] for r in expected]
        assert [r["training_iteration"] for r in got] == [2, 3]
    finally:
        uninterrupted.stop()
        if restored is not None:
            restored.stop()


@pytest.mark.parametrize("env", ["referential", "carousel"])
def test_eccles_trains_on_the_plays_own_pass_exactly_as_on_a_recomputed_one(env, monkeypatch):
    """The learner reuses each training round's forward pass (rllib_ext.referential.modules): the same weights,
    the same Adam moments and the same metrics as recomputing the pass, and the pass really is reused."""
    from rllib_ext.referential.modules import CommModule, ListenerModule, SpeakerModule

    raw = dict(REFERENTIAL)
    if env == "carousel":
        raw = {**raw, "env": {"name": "carousel", "config": {"dataset": "digits", "num_pairs": 2}}}
    algo_class = tr.algorithm_class(validate(raw))
    calls = {"train_outputs": 0, "play_pass": 0}

    def counting(name, original):
        def counted(self, batch):
            calls[name] += 1
            return original(self, batch)

        return counted

    for cls, name in ((SpeakerModule, "train_outputs"), (ListenerModule, "train_outputs"), (CommModule, "play_pass")):
        monkeypatch.setattr(cls, name, counting(name, getattr(cls, name)))
    runs = {}
    for reuse in (True, False):
        algo = algo_class(config=param_space(raw, {}))
        try:
            algo.reuse_play_pass = reuse
            calls.update(train_outputs=0, play_pass=0)
            results = [algo.train() for _ in range(2)]
            learner = learner_of(algo)
            passes = 2 * algo.updates_per_iteration * len(list(learner.module.keys()))  # one per module per update
            # reused: every training pass is the play's; recomputed: the play runs forward_inference, the learner trains
            assert calls == (
                {"train_outputs": passes, "play_pass": passes} if reuse else {"train_outputs": passes, "play_pass": 0}
            )
            keys = ("train_reward", "validation_accuracy", "episodes")
            runs[reuse] = (
                weights(learner),
                adam_moments(learner),
                [[r["comm"][k] for k in keys] for r in results],
                [r["learners"][mid]["total_loss"] for r in results for mid in sorted(learner.module.keys())],
            )
        finally:
            algo.stop()
    assert_same(runs[True][0], runs[False][0])
    assert runs[True][2] == runs[False][2]
    assert runs[True][3] == runs[False][3]
    for name in runs[True][1]:
        for (m1, v1, s1), (m2, v2, s2) in zip(runs[True][1][name], runs[False][1][name]):
            assert torch.equal(m1, m2) and torch.equal(v1, v2) and s1 == s2
