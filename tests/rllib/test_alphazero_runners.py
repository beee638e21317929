"""The self-play EnvRunners inside a real Algorithm: weights broadcast after each update, valid samples."""

import numpy as np
import pytest

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def ray_session():
    import ray
    import torch

    # With num_env_runners: 0 the self-play runner and the learner run in this process, which (unlike a
    # Ray trial, given OMP_NUM_THREADS=1 for its one CPU) would use a torch thread per core: on a busy
    # 2-core machine that made 3 iterations 13x slower (39 s against 3 s, measured here).
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()
    torch.set_num_threads(threads)


def tiny_experiment(num_env_runners, overrides=()):
    from pathlib import Path

    import rllib_ext.training  # noqa: F401  (registers the algorithm/training sections)
    from rllib_ext.experiment import load_experiment

    path = Path(__file__).resolve().parents[2] / "tune_configs" / "binpack" / "alphazero_tiny.yaml"
    return load_experiment(path, [f"training.num_env_runners={num_env_runners}", *overrides])


def build(experiment):
    from rllib_ext import training as tr

    return tr.build_algorithm_config(experiment).build_algo()


def runner_weights(algo, local):
    states = algo.env_runner_group.foreach_env_runner(
        lambda r: {k: np.array(v) for k, v in r.module.get_state().items()}, local_env_runner=local
    )
    assert len(states) == 1
    return states[0]


@pytest.mark.parametrize("num_env_runners", [0, 1])
def test_weights_reach_the_runner_and_samples_are_valid(ray_session, num_env_runners):
    from ray.rllib.core import DEFAULT_MODULE_ID

    algo = build(tiny_experiment(num_env_runners))
    local = num_env_runners == 0
    try:
        before = runner_weights(algo, local)
        algo.train()
        after = runner_weights(algo, local)
        learner = algo.learner_group.get_state(components="learner/rl_module")["learner"]["rl_module"][
            DEFAULT_MODULE_ID
        ]
        changed = [k for k in before if not np.allclose(before[k], after[k])]
        assert changed, "no runner weight changed after an update"
        for k, v in learner.items():
            np.testing.assert_allclose(after[k], np.array(v), rtol=0, atol=0)

        samples = algo.env_runner_group.foreach_env_runner(
            lambda r: r.self_play(3, [0.5, 0.8, 1.0], False), local_env_runner=local
        )[0]
        n = len(samples["ranked_reward"])
        assert n >= 3 and len(samples["episode_rewards"]) == 3
        assert samples["obs"].shape == (n, 5, 6, 6)
        pi, mask = samples["mcts_policy"], samples["action_mask"]
        assert pi.shape == mask.shape == (n, 24)
        np.testing.assert_allclose(pi.sum(-1), 1.0, atol=1e-5)
        assert np.all(pi >= 0) and np.all(pi[mask == 0] == 0)
        assert set(np.unique(samples["ranked_reward"])) <= {-1.0, 1.0}
        assert all(0.0 <= r <= 1.0 for r in samples["episode_rewards"])
    finally:
        algo.stop()


# An 8 x 8 bin with 6 items: hard enough that the untrained network packs badly
# (P(opt) 0.13-0.20 over seeds 0-3), small enough for ~15 s of self-play.
SMALL_BIN = [
    "env.config.bin_height=8",
    "env.config.bin_width=8",
    "env.config.num_items=6",
    "env.config.optimum_high=8",
    "algorithm.num_simulations=32",
    "algorithm.episodes_per_iteration=16",
    "algorithm.sample_window=4",
    "algorithm.num_epochs=4",
]


def test_training_improves_the_network_alone_over_the_untrained_one(ray_session):
    """Thesis 3.1.2's claim in miniature: the policy head, playing with no search, packs
    better after self-play training than at initialisation, on instances it never trained on."""
    from envs.common.stats import episode_seeds, summarise
    from rllib_ext.binpack.evaluation import policy_head_episodes

    experiment = tiny_experiment(0, SMALL_BIN)
    algo = build(experiment)
    seeds = episode_seeds(123, 100)  # self-play draws from the training seed's stream, not these

    def head():
        m = summarise(policy_head_episodes(algo.env_runner_group.local_env_runner.module, experiment.env.config, seeds))
        return m["mean_reward"]["mean"], m["optimality_ratio"]["mean"]

    try:
        reward0, optimal0 = head()
        for _ in range(20):
            result = algo.train()
        reward1, optimal1 = head()
    finally:
        algo.stop()
    # measured over training seeds 0-3: reward +0.08..+0.14, P(opt) +0.27..+0.34
    assert np.isfinite(result["learners"]["default_policy"]["total_loss"])
    assert reward1 >= reward0 + 0.04, (reward0, reward1)
    assert optimal1 >= optimal0 + 0.15, (optimal0, optimal1)
