"""Vectorised sampling: an RLlib EnvRunner that steps K numpy env copies in lockstep (``training.sampler: vector``).

RLlib's stock ``SingleAgentEnvRunner`` pays, per env step, for its
env-to-module and module-to-env connector pipelines, per-sub-env episode
bookkeeping and a gymnasium vector wrapper. :class:`VectorEnvRunner` keeps
everything else RLlib gives (module building, weight sync from the
LearnerGroup, remote actors and their restarts, metrics, checkpoints, Tune)
and replaces the loop:

* the domain's numpy vector view (``Domain.vector_env`` hook:
  ``factory(env_config, num_envs) -> view`` with ``view.obs [K, ...]``,
  ``view.step(actions [K, ...]) -> (obs, rewards [K], terminated [K],
  truncated [K], infos)``, ``view.reset_one(k, seed)``) holds every copy's
  observation in one array; a view whose ``agent_rewards`` is an array
  (``[K, N]`` after each step: a reward per agent of the joint sample) has it
  stored with each step as the ``agent_rewards`` extra model output, which
  :class:`rllib_ext.smdp.SMDPAdvantageEstimation` uses in place of the shared
  reward;
* one forward pass of the inference-only RLModule per step on all K copies,
  actions sampled from the module's exploration distribution in one call;
* per copy, the step's arrays are appended to a segment (one append per copy
  and step, never per agent), and a segment becomes one
  ``SingleAgentEpisode`` in bulk when its episode ends or the fragment ends
  (continued, with the same episode id, in the next call).

A stateful module (an LSTM actor) is run with a time axis of length 1 and every
copy's state; each step's ``STATE_OUT`` is stored with the step, the state of a
copy goes back to the module's initial state when its episode ends, and a chunk
that continues an episode keeps the previous chunk's last step as a one-step
lookback, so RLlib's learner connectors start its sequences from the right state.

Each copy is one RLlib agent stream (the domain's joint view: the whole
network of one copy is one observation), so the state is stored once per env
step. Seeding follows the stock runner: copy ``k`` of the runner is reset
with ``seed + k`` once, then draws its next episodes from its own stream.

Episode metrics: every number in the final-step info of an episode (e.g.
``availability``) is logged as ``env_runners/<name>``, the mean over the
iteration's episodes, exactly as the domains' callbacks report them on the
stock path (RLlib's own ``episode_return_mean`` keeps its smoothing window).
"""

from __future__ import annotations

import math
import time
import uuid
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from ray.rllib.core import DEFAULT_MODULE_ID
from ray.rllib.core.columns import Columns
from ray.rllib.env import INPUT_ENV_SINGLE_SPACES, INPUT_ENV_SPACES
from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner
from ray.rllib.env.single_agent_episode import SingleAgentEpisode
from ray.rllib.utils.metrics import SAMPLE_TIMER, WEIGHTS_SEQ_NO

from rllib_ext import domains
from rllib_ext.smdp import AGENT_REWARDS


class _Segment:
    """One copy's current episode chunk, as lists of per-step arrays."""

    __slots__ = (
        "id_",
        "t_started",
        "obs",
        "actions",
        "rewards",
        "logp",
        "dist_inputs",
        "state_out",
        "agent_rewards",
        "lookback",
        "ret",
        "length",
        "start",
    )

    def __init__(
        self,
        obs: np.ndarray,
        id_: str | None = None,
        t_started: int = 0,
        ret: float = 0.0,
        length: int = 0,
        start: float | None = None,
        lookback: tuple | None = None,
    ):
        self.id_ = id_ or uuid.uuid4().hex
        self.t_started = t_started
        self.obs = [obs]
        self.actions: list[np.ndarray] = []
        self.rewards: list[float] = []
        self.logp: list[float] = []
        self.dist_inputs: list[np.ndarray] = []
        self.state_out: list[dict[str, np.ndarray]] = []  # a stateful module's STATE_OUT after each step
        self.agent_rewards: list[np.ndarray] = []  # a view with per-agent rewards: each step's [N]
        # a continued chunk of a stateful module's episode: the previous chunk's last step, kept as
        # a one-step lookback so RLlib's learner connector finds the state the chunk starts from
        self.lookback = lookback
        self.ret, self.length = ret, length
        self.start = time.perf_counter() if start is None else start

    def continuation(self) -> _Segment:
        """The next chunk of this episode (same id), starting from its last observation."""
        lookback = None
        if self.state_out:
            lookback = (
                self.obs[-2],
                self.actions[-1],
                self.rewards[-1],
                self.logp[-1],
                self.dist_inputs[-1],
                self.state_out[-1],
                self.agent_rewards[-1] if self.agent_rewards else None,
            )
        return _Segment(
            self.obs[-1],
            id_=self.id_,
            t_started=self.t_started + len(self.actions),
            ret=self.ret,
            length=self.length,
            start=self.start,
            lookback=lookback,
        )

    def episode(
        self, spaces: tuple[gym.Space, gym.Space], *, terminated: bool, truncated: bool, weights_seq_no: int
    ) -> SingleAgentEpisode:
        obs, actions, rewards, logp, dist_inputs, state_out, agent_rewards = (
            self.obs,
            self.actions,
            self.rewards,
            self.logp,
            self.dist_inputs,
            self.state_out,
            self.agent_rewards,
        )
        if self.lookback is not None:
            lb = self.lookback
            obs, actions, rewards, logp = [lb[0]] + obs, [lb[1]] + actions, [lb[2]] + rewards, [lb[3]] + logp
            dist_inputs, state_out = [lb[4]] + dist_inputs, [lb[5]] + state_out
            if agent_rewards:
                agent_rewards = [lb[6]] + agent_rewards
        extra = {
            Columns.ACTION_LOGP: logp,
            Columns.ACTION_DIST_INPUTS: dist_inputs,
            WEIGHTS_SEQ_NO: [weights_seq_no] * len(actions),
        }
        if state_out:
            extra[Columns.STATE_OUT] = state_out
        if agent_rewards:
            extra[AGENT_REWARDS] = agent_rewards
        episode = SingleAgentEpisode(
            id_=self.id_,
            observations=obs,
            actions=actions,
            rewards=rewards,
            extra_model_outputs=extra,
            terminated=terminated,
            truncated=truncated,
            t_started=self.t_started,
            len_lookback_buffer=0 if self.lookback is None else 1,
            observation_space=spaces[0],
            action_space=spaces[1],
        )
        return episode.to_numpy()


class _ViewAsVectorEnv:
    """The attributes of a gymnasium VectorEnv that RLlib's runner and connectors read."""

    def __init__(self, view: Any):
        self.view = view
        self.num_envs = view.num_envs
        self.single_observation_space = view.single_observation_space
        self.single_action_space = view.single_action_space
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.unwrapped = view

    def close(self) -> None:
        close = getattr(self.view, "close", None)
        if close:
            close()


def vector_env_factory(config) -> Any:
    """The domain's ``vector_env`` hook for an AlgorithmConfig built by the spine."""
    raw = getattr(config, "coopmarl_experiment", None) or {}
    env_name = (raw.get("env") or {}).get("name")
    if not env_name:
        raise ValueError(
            "VectorEnvRunner needs an AlgorithmConfig built by rllib_ext.training "
            "(config.coopmarl_experiment names the env)"
        )
    return domains.get_domain(env_name).hook("vector_env")


class VectorEnvRunner(SingleAgentEnvRunner):
    """SingleAgentEnvRunner whose ``sample()`` steps a numpy vector view in lockstep (module docstring)."""

    def make_env(self) -> None:
        if getattr(self, "env", None) is not None:
            self.env.close()
        factory = vector_env_factory(self.config)
        view = factory(dict(self.config.env_config), self.config.num_envs_per_env_runner)
        self.env = _ViewAsVectorEnv(view)
        self.venv = view
        self.num_envs = view.num_envs
        self._needs_initial_reset = True
        self._segments: list[_Segment | None] = [None] * self.num_envs
        self._states: dict[str, np.ndarray] | None = None  # a stateful module's state, per copy
        self._spaces = (view.single_observation_space, view.single_action_space)
        if self.worker_index:  # a remote actor owns one CPU; more torch threads only contend
            torch.set_num_threads(1)

    def get_spaces(self):
        if self.env is None:
            return self.spaces
        return {
            INPUT_ENV_SPACES: (self.env.observation_space, self.env.action_space),
            INPUT_ENV_SINGLE_SPACES: self._spaces,
            DEFAULT_MODULE_ID: self._spaces,
        }

    def _reset_all(self) -> None:
        for k in range(self.num_envs):
            seed = None
            if self._needs_initial_reset and self._seed is not None:
                seed = self._seed + k  # what gymnasium's vector envs do with reset(seed=s)
            self._segments[k] = _Segment(self.venv.reset_one(k, seed).copy())
        self._needs_initial_reset = False
        initial = self.module.get_initial_state() if self.module.is_stateful() else None
        self._states = (
            None
            if initial is None
            else {key: np.repeat(np.asarray(v)[None], self.num_envs, axis=0) for key, v in initial.items()}
        )

    def sample(
        self,
        *,
        num_timesteps: int | None = None,
        num_episodes: int | None = None,
        explore: bool | None = None,
        random_actions: bool = False,
        force_reset: bool = False,
    ):
        if random_actions:
            raise ValueError("VectorEnvRunner does not sample random actions; use training.sampler: rllib")
        if explore is None:
            explore = self.config.explore
        if num_timesteps is None and num_episodes is None:
            num_timesteps = self.config.get_rollout_fragment_length(self.worker_index) * self.num_envs
        with self.metrics.log_time(SAMPLE_TIMER):
            if force_reset or num_episodes is not None or self._needs_initial_reset:
                self._reset_all()
            episodes = self._sample(num_timesteps, num_episodes, explore)
        return episodes

    def _actions(self, explore: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(actions, logp, dist inputs) for every copy, from one forward pass.

        A stateful module gets a time axis of length 1 and every copy's state (``self._states``, a
        tree of ``[K, ...]`` arrays), which its ``STATE_OUT`` replaces.
        """
        obs = torch.from_numpy(self.venv.obs)
        stateful = self._states is not None
        batch: dict[str, Any] = {Columns.OBS: obs.unsqueeze(1) if stateful else obs}
        if stateful:
            batch[Columns.STATE_IN] = {key: torch.from_numpy(value) for key, value in self._states.items()}
        with torch.no_grad():
            out = self.module.forward_exploration(batch) if explore else self.module.forward_inference(batch)
            logits = out[Columns.ACTION_DIST_INPUTS]
            if stateful:
                logits = logits.squeeze(1)
                self._states = {key: value.numpy() for key, value in out[Columns.STATE_OUT].items()}
            if explore:
                dist = self.module.get_exploration_action_dist_cls().from_logits(logits)
            else:
                dist = self.module.get_inference_action_dist_cls().from_logits(logits).to_deterministic()
            actions = dist.sample()
            logp = dist.logp(actions).reshape(self.num_envs, -1).sum(-1)  # deterministic: per-component zeros
        return actions.numpy(), logp.numpy(), logits.numpy()

    def _reset_state(self, k: int) -> None:
        """Copy ``k`` starts an episode: its recurrent state goes back to the module's initial state."""
        if self._states is not None:
            for key, value in self.module.get_initial_state().items():
                self._states[key][k] = np.asarray(value)

    def _sample(self, num_timesteps: int | None, num_episodes: int | None, explore: bool) -> list[SingleAgentEpisode]:
        view, k_envs = self.venv, self.num_envs
        done: list[SingleAgentEpisode] = []
        steps = episodes_done = 0
        info_sums: dict[str, list[float]] = {}
        target_steps = num_timesteps if num_timesteps is not None else math.inf
        target_episodes = num_episodes if num_episodes is not None else math.inf
        while steps < target_steps and episodes_done < target_episodes:
            actions, logp, dist_inputs = self._actions(explore)
            obs, rewards, terminated, truncated, infos = view.step(actions)
            agent_rewards = getattr(view, "agent_rewards", None)
            for k in range(k_envs):
                seg = self._segments[k]
                seg.actions.append(actions[k])
                seg.rewards.append(float(rewards[k]))
                if agent_rewards is not None:
                    seg.agent_rewards.append(agent_rewards[k].copy())
                seg.logp.append(float(logp[k]))
                seg.dist_inputs.append(dist_inputs[k])
                if self._states is not None:
                    seg.state_out.append({key: value[k].copy() for key, value in self._states.items()})
                seg.obs.append(obs[k].copy())
                seg.ret += float(rewards[k])
                seg.length += 1
                if terminated[k] or truncated[k]:
                    done.append(
                        seg.episode(
                            self._spaces,
                            terminated=bool(terminated[k]),
                            truncated=bool(truncated[k]),
                            weights_seq_no=self._weights_seq_no,
                        )
                    )
                    self._log_episode_metrics(seg.length, seg.ret, time.perf_counter() - seg.start)
                    for name, value in (infos[k] or {}).items():
                        if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
                            info_sums.setdefault(name, []).append(float(value))
                    episodes_done += 1
                    self._segments[k] = _Segment(view.reset_one(k).copy())
                    self._reset_state(k)
            steps += k_envs
        chunks = []
        if num_timesteps is not None:  # cut the ongoing episodes; they continue in the next call
            for k, seg in enumerate(self._segments):
                if not seg.actions:
                    continue
                chunks.append(
                    seg.episode(self._spaces, terminated=False, truncated=False, weights_seq_no=self._weights_seq_no)
                )
                self._segments[k] = seg.continuation()
        else:
            self._needs_initial_reset = False
        # the mean over this iteration's episodes, as the domains' callbacks report them on the stock path
        for name, values in info_sums.items():
            for value in values:
                self.metrics.log_value(name, value, reduce="mean")
        self.metrics.log_value(WEIGHTS_SEQ_NO, self._weights_seq_no, window=1)
        self._increase_sampled_metrics(steps, episodes_done)
        self.num_env_steps_sampled_lifetime += steps
        return done + chunks
