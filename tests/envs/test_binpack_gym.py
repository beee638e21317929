"""Bin-packing gymnasium env: API checks, agreement with the core, masks, invalid actions."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs.binpack as bp
from envs.binpack import BinPackCore, BinPackInstance
from envs.common.config import ConfigError


def test_check_env_passes():
    env = bp.gym_env()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no spec" render-mode notice
        check_env(env, skip_render_check=True)


def test_spaces_and_mask_layout():
    env = bp.gym_env(num_items=4, bin_height=6, bin_width=5)
    obs, info = env.reset(seed=0)
    assert env.action_space.n == 20
    assert obs["observations"].shape == (5, 6, 5)
    assert obs["action_mask"].shape == (20,) and obs["action_mask"].dtype == np.float32
    assert (obs["action_mask"] == info["action_mask"]).all()
    assert env.observation_space.contains(obs)
    assert env.observation_space is env.observation_space  # built once


def test_gym_env_and_core_agree_step_for_step():
    env = bp.gym_env()
    core = BinPackCore(env.config)
    rng = np.random.default_rng(1)
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        core.reset(seed=seed)
        assert env.core.instance == core.instance
        done = False
        while not done:
            assert (obs["action_mask"] == core.action_mask()).all()
            assert (obs["observations"] == core.observation()).all()
            a = int(rng.choice(np.flatnonzero(obs["action_mask"])))
            obs, r, done, trunc, info = env.step(a)
            assert r == core.step(a) and not trunc
        assert core.done
        assert info["mean_reward"] == pytest.approx(core.metrics()["mean_reward"])


def test_reset_with_given_instance_and_state_round_trip():
    env = bp.gym_env()
    inst = {"heights": [2, 2], "durations": [15, 15], "optimum": 4}
    obs, _ = env.reset(seed=0, options={"instance": inst})
    assert env.core.instance == BinPackInstance(heights=(2, 2), durations=(15, 15), optimum=4)
    snap = env.get_state()
    _, r0, d0, _, _ = env.step(0)
    assert not d0
    _, r1, d1, _, info = env.step(15)
    assert d1 and r1 == 1.0 and info["optimality_ratio"] == 1.0
    env.set_state(snap)
    obs2, r, d, _, _ = env.step(0)
    assert not d and obs2["observations"][0].sum() == 30


def test_out_of_space_action_raises_naming_it():
    env = bp.gym_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action: 150"):
        env.step(150)
    with pytest.raises(ValueError, match="action"):
        env.step(-1)
    with pytest.raises(ValueError, match="action: True"):
        env.step(True)
    _, _, done, _, _ = env.step(np.int64(0))  # numpy integers (action_space.sample()) are fine
    assert not done


def test_masked_action_terminates_with_zero_or_raises():
    env = bp.gym_env()
    obs, _ = env.reset(seed=0)
    illegal = int(np.flatnonzero(obs["action_mask"] == 0)[0])
    _, r, done, _, info = env.step(illegal)
    assert done and r == 0.0 and info["illegal_action"] and info["mean_reward"] == 0.0
    with pytest.raises(ValueError, match="reset"):
        env.step(0)
    strict = bp.gym_env(illegal_action="raise")
    obs, _ = strict.reset(seed=0)
    with pytest.raises(ValueError, match=f"action: {illegal}"):
        strict.step(illegal)


def test_gym_env_validates_kwargs():
    with pytest.raises(ConfigError, match="bin_height"):
        bp.gym_env(bin_height=0)
    with pytest.raises(ConfigError, match="colour"):
        bp.gym_env(colour="red")
    with pytest.raises(ConfigError, match=r"heights\[0\]"):
        bp.gym_env(generator="fixed_demand", heights=[20, 1])
