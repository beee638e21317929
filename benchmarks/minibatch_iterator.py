"""RLlib's MiniBatchCyclicIterator against rllib_ext.minibatches.IndexedMinibatches on a real learner batch.

For each config: one sampled train batch turned into the learner's batch by
its own connector pipeline, then every minibatch of ``num_epochs`` epochs
produced by each iterator (the same rows; tested in tests/rllib/test_minibatches.py),
``--repeats`` passes each, alternating, timed in this process. Prints seconds
per pass and the ratio RLlib / ours per config as JSON (``--out`` writes it).

    .venv/bin/python benchmarks/minibatch_iterator.py --out docs/results/vector_sampling/minibatches_run0.json
"""

from __future__ import annotations

import argparse
import os
import time

CONFIGS = (
    ("tune_configs/maintenance/quickstart.yaml", []),
    ("tune_configs/warehouse/hsnac_small.yaml", []),
    ("tune_configs/warehouse/hsnac_thesis.yaml", ["training.sampler=vector", "training.num_envs_per_env_runner=8"]),
)


def measure(config: str, overrides: list[str], repeats: int) -> dict:
    from ray.rllib.core.learner.training_data import TrainingData
    from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch
    from ray.rllib.utils.minibatch_utils import MiniBatchCyclicIterator

    import rllib_ext.training as tr
    from rllib_ext.experiment import load_experiment
    from rllib_ext.minibatches import IndexedMinibatches

    experiment = load_experiment(config, overrides)
    algo = tr.build_algorithm_config(experiment).build_algo()
    try:
        learner = algo.learner_group._learner
        episodes = algo.env_runner_group.local_env_runner.sample(num_timesteps=algo.config.train_batch_size)
        batch = learner._learner_connector(
            rl_module=learner.module, batch={}, episodes=episodes, shared_data={}, metrics=None
        )
        data = TrainingData(batch=MultiAgentBatch({k: SampleBatch(v) for k, v in batch.items()}, env_steps=1))
        ma_batch = learner._make_batch_if_necessary(training_data=data)
        size = algo.config.minibatch_size or algo.config.train_batch_size
        epochs = algo.config.num_epochs
        times: dict[str, list[float]] = {"rllib": [], "indexed": []}
        for _ in range(repeats):
            for name, cls in (("rllib", MiniBatchCyclicIterator), ("indexed", IndexedMinibatches)):
                t0 = time.perf_counter()
                n = sum(
                    1 for _ in cls(ma_batch, num_epochs=epochs, minibatch_size=size, shuffle_batch_per_epoch=epochs > 1)
                )
                times[name].append(time.perf_counter() - t0)
    finally:
        algo.stop()
    rllib, indexed = (sum(times[k]) / repeats for k in ("rllib", "indexed"))
    return {
        "config": config,
        "overrides": overrides,
        "module_rows": {k: len(v) for k, v in ma_batch.policy_batches.items()},
        "minibatch_size": size,
        "num_epochs": epochs,
        "minibatches_per_pass": n,
        "rllib_s_per_pass": rllib,
        "indexed_s_per_pass": indexed,
        "ratio_rllib_over_indexed": rllib / indexed,
    }


def main() -> None:
    from results_page import emit  # benchmarks/ is on sys.path when run as a script

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    results = {
        "command": f"benchmarks/minibatch_iterator.py --repeats {args.repeats}",
        "load_at_start": os.getloadavg()[0],
        "rows": [measure(c, o, args.repeats) for c, o in CONFIGS],
    }
    emit(results, args.out)


if __name__ == "__main__":
    main()
