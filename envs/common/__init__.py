"""Shared helpers for the simulators: strict config parsing, seeds and statistics."""

from envs.common.config import ConfigError, from_mapping, require, to_mapping
from envs.common.stats import episode_seeds, summarise

__all__ = ["ConfigError", "from_mapping", "require", "to_mapping", "episode_seeds", "summarise"]
