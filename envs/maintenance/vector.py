"""K copies of the joint maintenance view stepped in lockstep, for vectorised sampling.

=============  ==============================================================
Copies         ``num_envs`` independent networks, each a :class:`MaintenanceJointView`
Observation    ``[K, N, F]`` float32: copy ``k``'s network state, row ``i`` = asset ``i``'s
               local observation (so the global state is stored once per env step)
Action         ``[K, N]`` integer action ids (validated per copy, errors name the copy and agent)
Reward         ``[K]``: each copy's shared reward times ``reward_scale``; with
               ``credit="difference"`` or ``"crew_difference"`` also :attr:`agent_rewards` ``[K, N]``, every
               asset's difference reward of the step (see ``MaintenanceJointView``)
Episode end    a copy is truncated after ``episode_length`` steps (terminated instead with
               ``time_limit_terminates=True``: what RLlib's multi-agent episode makes of the
               per-agent view's all-truncated end); it is NOT reset by :meth:`step` — call
               :meth:`reset_one` (the sampler decides when)
Seeding        ``reset_one(k, seed)`` reseeds copy ``k``'s episode-seed stream exactly as
               ``MaintenanceJointView.reset(seed=...)`` does; ``seed=None`` draws the next
               episode from that stream (so copy ``k`` replays a single view seeded alike)
=============  ==============================================================

Pure numpy; the RLlib side is ``rllib_ext.vector_runner``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from envs.maintenance.core import MaintenanceConfig
from envs.maintenance.views import MaintenanceJointView


class MaintenanceVectorEnv:
    """``num_envs`` joint views; arrays in, arrays out (see the module table)."""

    def __init__(
        self,
        config: MaintenanceConfig,
        num_envs: int,
        reward_scale: float = 1.0,
        time_limit_terminates: bool = False,
        credit: str = "shared",
    ):
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs: {num_envs!r} must be an integer >= 1")
        if not isinstance(time_limit_terminates, (bool, np.bool_)):
            raise ValueError(f"time_limit_terminates: {time_limit_terminates!r} must be true or false")
        self.config = config
        self.num_envs = int(num_envs)
        self.time_limit_terminates = bool(time_limit_terminates)
        self.views = [
            MaintenanceJointView(config, reward_scale=reward_scale, credit=credit) for _ in range(self.num_envs)
        ]
        self.single_observation_space: spaces.Box = self.views[0].observation_space
        self.single_action_space: spaces.MultiDiscrete = self.views[0].action_space
        n, f = self.single_observation_space.shape
        self.obs = np.zeros((self.num_envs, n, f), dtype=np.float32)
        self.agent_rewards: np.ndarray | None = (
            np.zeros((self.num_envs, n), dtype=np.float32) if credit != "shared" else None
        )
        """``credit`` other than ``shared``: the last step's per-asset rewards of every copy, ``[K, N]`` (else None)."""

    def reset_one(self, k: int, seed: int | None = None) -> np.ndarray:
        """Start copy ``k``'s next episode; returns its observation ``[N, F]`` (also written to :attr:`obs`)."""
        obs, _ = self.views[k].reset(seed=seed)
        self.obs[k] = obs
        return self.obs[k]

    def reset(self, seeds: list[int | None]) -> np.ndarray:
        """Reset every copy (``seeds[k]`` for copy ``k``); returns :attr:`obs` ``[K, N, F]``."""
        if len(seeds) != self.num_envs:
            raise ValueError(f"seeds: expected {self.num_envs} seeds, got {len(seeds)}")
        for k, seed in enumerate(seeds):
            self.reset_one(k, seed)
        return self.obs

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """One step of every copy: ``(obs [K,N,F], rewards [K], terminated [K], truncated [K], infos [K])``.

        The returned ``obs`` is the next observation of each copy (for a copy
        that just ended, its final observation); infos of a copy that ended
        carry its episode metrics.
        """
        a = np.asarray(actions)
        if a.shape[:1] != (self.num_envs,):
            raise ValueError(f"actions: expected {self.num_envs} rows (one per copy), got shape {a.shape}")
        rewards = np.zeros(self.num_envs, dtype=np.float64)
        truncated = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict[str, Any]] = []
        for k, view in enumerate(self.views):
            try:
                obs, reward, _, trunc, info = view.step(a[k])
            except ValueError as err:
                raise ValueError(f"copy {k}: {err}") from None
            self.obs[k] = obs
            rewards[k] = reward
            if self.agent_rewards is not None:
                self.agent_rewards[k] = view.agent_rewards
            truncated[k] = trunc
            infos.append(info)
        if self.time_limit_terminates:
            return self.obs, rewards, truncated, np.zeros(self.num_envs, dtype=bool), infos
        return self.obs, rewards, np.zeros(self.num_envs, dtype=bool), truncated, infos
