"""The self-play EnvRunners inside a real Algorithm: weights broadcast after each update, valid samples."""

import numpy as np
import pytest

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def ray_session():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def build(num_env_runners):
    from pathlib import Path

    from rllib_ext import training as tr
    from rllib_ext.experiment import load_experiment

    path = Path(__file__).resolve().parents[2] / "tune_configs" / "binpack" / "alphazero_tiny.yaml"
    experiment = load_experiment(path, [f"training.num_env_runners={num_env_runners}"])
    return tr.build_algorithm_config(experiment).build_algo()


def runner_weights(algo, local):
    states = algo.env_runner_group.foreach_env_runner(
        lambda r: {k: np.array(v) for k, v in r.module.get_state().items()}, local_env_runner=local)
    assert len(states) == 1
    return states[0]


@pytest.mark.parametrize("num_env_runners", [0, 1])
def test_weights_reach_the_runner_and_samples_are_valid(ray_session, num_env_runners):
    from ray.rllib.core import DEFAULT_MODULE_ID

    algo = build(num_env_runners)
    local = num_env_runners == 0
    try:
        before = runner_weights(algo, local)
        algo.train()
        after = runner_weights(algo, local)
        learner = algo.learner_group.get_state(components="learner/rl_module")["learner"]["rl_module"][DEFAULT_MODULE_ID]
        changed = [k for k in before if not np.allclose(before[k], after[k])]
        assert changed, "no runner weight changed after an update"
        for k, v in learner.items():
            np.testing.assert_allclose(after[k], np.array(v), rtol=0, atol=0)

        samples = algo.env_runner_group.foreach_env_runner(
            lambda r: r.self_play(3, [0.5, 0.8, 1.0], False), local_env_runner=local)[0]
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
