"""Every generic ``training`` / ``algorithm`` field reaches the built RLlib config in every domain, or is rejected.

For each shipped short config of each domain and each generic field, a
non-default value either shows up in the AlgorithmConfig (or Tune's RunConfig)
that the spine builds, or validation fails with a message naming the key.
Which of the two is decided by the domain's capability flags, and the test
checks that decision against the flags (so a flag that lies fails here).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from envs.common.config import ConfigError
from rllib_ext import domains
from rllib_ext import training as tr
from rllib_ext.experiment import load_experiment
from rllib_ext.run import tune_run_config

REPO = Path(__file__).resolve().parents[2]
CONFIGS = {
    "maintenance": "tune_configs/maintenance/quickstart.yaml",
    "warehouse": "tune_configs/warehouse/hsnac_tiny.yaml",
    "binpack": "tune_configs/binpack/alphazero_tiny.yaml",
    "referential": "tune_configs/referential/eccles_digits.yaml",
    "carousel": "tune_configs/carousel/eccles_single_head.yaml",
}
MARKER = "/tmp/coopmarl-never-written-marker"

#: override -> (capability that decides, or None: every domain; check on the AlgorithmConfig)
FIELDS = {
    "training.seed=123": (None, lambda c: c.seed == 123),
    "training.num_cpus_for_main_process=2": (None, lambda c: c.num_cpus_for_main_process == 2),
    "training.num_env_runners=1": ("remote_env_runners", lambda c: c.num_env_runners == 1),
    "training.num_envs_per_env_runner=3": ("vector_envs", lambda c: c.num_envs_per_env_runner == 3),
    "training.restart_failed_env_runners=false": (None, lambda c: c.restart_failed_env_runners is False),
    "training.max_env_runner_restarts=7": (None, lambda c: c.max_num_env_runner_restarts == 7),
    "training.env_runner_restart_delay_s=3.5": (None, lambda c: c.delay_between_env_runner_restarts_s == 3.5),
    "training.restart_failed_sub_environments=true": (None, lambda c: c.restart_failed_sub_environments is True),
    "training.min_env_steps_per_iteration=11": (None, lambda c: c.min_sample_timesteps_per_iteration == 11),
    "training.fault_injection_step=5": ("fault_injection", lambda c: c.env_config.get("_fault_injection_step") == 5),
    "training.agent_view=joint": ("agent_views", lambda c: "joint" in str(c.env)),
    # Tune ranks checkpoints by its top-level copy (tr.add_checkpoint_score; run.tune_run_config)
    "training.checkpoint_metric=num_env_steps_sampled_lifetime": (
        None,
        lambda c: c.callbacks_on_train_result.keywords["metric"] == "num_env_steps_sampled_lifetime",
    ),
    "training.sampler=vector": (
        "vector_env",
        lambda c: getattr(c.env_runner_cls, "__name__", "") in ("VectorEnvRunner", "MultiAgentVectorEnvRunner"),
    ),
    "algorithm.reward_scale=0.5": ("reward_scale", lambda c: c.env_config.get("reward_scale") == 0.5),
}
#: Fields that only Tune reads: checked on the RunConfig (same code for every domain).
RUN_FIELDS = {
    "training.iterations=9": lambda r: r.stop == {"training_iteration": 9},
    "training.checkpoint_every=4": lambda r: r.checkpoint_config.checkpoint_frequency == 4,
    "training.keep_checkpoints=5": lambda r: r.checkpoint_config.num_to_keep == 5,
    "training.max_trial_failures=2": lambda r: r.failure_config.max_failures == 2,
    "training.loggers=[json, csv]": lambda r: (
        [type(c).__name__ for c in r.callbacks] == ["JsonLoggerCallback", "CSVLoggerCallback"]
    ),
}


def _supported(env: str, capability: str | None) -> bool:
    if capability is None:
        return True
    caps = domains.get_domain(env).capabilities
    if capability == "vector_env":
        domain = domains.get_domain(env)
        return bool(domain.vector_env or domain.vector_runner)
    if capability == "agent_views":
        return "joint" in caps.agent_views
    return bool(getattr(caps, capability))


def _overrides(env: str, override: str) -> list[str]:
    extra = [override]
    if override.startswith("training.fault_injection_step"):
        extra.append(f"training.fault_injection_marker={MARKER}")
    if override.startswith("algorithm.reward_scale") and env in ("binpack", "referential", "carousel"):
        return []  # their algorithm sections have no reward_scale key at all (unknown key: rejected by name)
    return extra


@pytest.mark.parametrize("env", sorted(CONFIGS))
@pytest.mark.parametrize("override", sorted(FIELDS))
def test_generic_field_reaches_the_algorithm_config_or_is_rejected_naming_it(env, override):
    capability, check = FIELDS[override]
    overrides = _overrides(env, override)
    key = override.split("=")[0]
    if not overrides:
        with pytest.raises(ConfigError, match=key.split(".")[1]):
            load_experiment(REPO / CONFIGS[env], [override])
        return
    experiment = load_experiment(REPO / CONFIGS[env], overrides)
    if _supported(env, capability):
        config = tr.build_algorithm_config(experiment)
        assert check(config), (env, override)
        baseline = tr.build_algorithm_config(load_experiment(REPO / CONFIGS[env]))
        assert not check(baseline), f"{override} is already the default for {env}: the test proves nothing"
    else:
        with pytest.raises(ConfigError, match=rf"^{key}: .*{env}"):
            tr.build_algorithm_config(experiment)


@pytest.mark.parametrize("env", sorted(CONFIGS))
@pytest.mark.parametrize("override", sorted(RUN_FIELDS))
def test_tune_level_fields_reach_the_run_config(env, override, tmp_path):
    experiment = load_experiment(REPO / CONFIGS[env], [override])
    assert RUN_FIELDS[override](tune_run_config(experiment, "x", tmp_path))
    assert not RUN_FIELDS[override](tune_run_config(load_experiment(REPO / CONFIGS[env]), "x", tmp_path))


def test_every_training_field_is_covered_by_this_test():
    import dataclasses

    covered = {o.split("=")[0].split(".")[1] for o in [*FIELDS, *RUN_FIELDS] if o.startswith("training.")}
    # read by run.py only (paths, Tune's state period) or only meaningful beside fault_injection_step;
    # init_from and init_from_mismatch act on the set-up Algorithm: tests/rllib/test_init_from.py, every domain
    elsewhere = {"output_dir", "name", "experiment_state_every_s", "fault_injection_marker"}
    elsewhere |= {"init_from", "init_from_mismatch"}
    fields = {f.name for f in dataclasses.fields(tr.TrainingSection)}
    assert fields - covered - elsewhere == set()
