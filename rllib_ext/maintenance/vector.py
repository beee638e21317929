"""The maintenance wing's ``vector_env`` hook (``training.sampler: vector``): K joint views in lockstep."""

from __future__ import annotations

from typing import Any

from envs.maintenance.vector import MaintenanceVectorEnv
from rllib_ext.maintenance.env import parse_env_config


def make_vector_env(env_config: dict[str, Any], num_envs: int) -> MaintenanceVectorEnv:
    """``num_envs`` copies of the network described by RLlib's ``env_config``.

    Wrapper options: ``reward_scale``; ``credit`` (set by the builder from ``model.credit``: with
    ``difference`` the view also keeps per-asset rewards); ``time_limit_terminates`` (set by the
    builder for per-agent semantics) ends an episode terminated at the time limit, as the per-agent
    view's ``MultiAgentEpisode`` does, so that neither sampler bootstraps the last step.
    """
    config, options = parse_env_config(env_config)
    return MaintenanceVectorEnv(
        config,
        num_envs,
        reward_scale=float(options.get("reward_scale", 1.0)),
        time_limit_terminates=bool(options.get("time_limit_terminates", False)),
        credit=str(options.get("credit", "shared")),
    )
