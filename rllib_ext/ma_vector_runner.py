"""Vectorised multi-agent sampling: K copies of a MultiAgentEnv, one forward pass per module per step.

``training.sampler: vector`` for a domain whose env is an RLlib ``MultiAgentEnv``
with asynchronous agents (only the agents that must act are in an observation
dict; the warehouse's decision points). RLlib's stock ``MultiAgentEnvRunner``
pays, per env step and copy, for its env-to-module and module-to-env connector
pipelines and for ``MultiAgentEpisode.add_env_step`` (with a validation of
every agent's episode). :class:`MultiAgentVectorEnvRunner` keeps the module,
the weight sync, remote actors, metrics, checkpoints and Tune, and replaces
the loop:

* the copies are the sub-envs RLlib builds (``num_envs_per_env_runner``), stepped
  directly through their dict API, or all at once where their class offers
  ``step_many(envs, actions)`` (a static method returning each copy's ``step``
  tuple; the warehouse's builds every copy's observations in one pass);
* each step, the observations of every acting agent of every copy are stacked
  per module (leaf by leaf for ``Dict`` observations) and run through that
  module's ``forward_exploration`` / ``forward_inference`` once; actions are
  drawn from its action distribution as RLlib's ``GetActions`` does (the
  deterministic one without exploration), and every module output is kept as
  the step's extra model outputs, with ``weights_seq_no``;
* per agent, the steps are appended to plain lists, and the episode chunks are
  built in bulk as ``MultiAgentEpisode`` objects when an episode or the
  fragment ends.

The episodes follow ``MultiAgentEpisode.add_env_step``'s rules (checked against
the stock runner step for step in ``tests/rllib/test_ma_vector_runner.py``):
an agent's reward is the sum of the rewards it gets from the step it acts up to
and including the step of its next observation; rewards before an agent's first
observation are not part of its episode; an agent whose first observation is
the final one has no episode; an agent that is terminated while its action is
pending gets its last observation repeated, and one that is truncated then is an
error (no observation to bootstrap from). A chunk cut at the end of a fragment
ends, for every agent, at its last observation; an action that is still pending
starts the agent's next chunk, with the rewards it has gathered so far.

Seeding follows the stock runner: copy ``k`` is reset with ``seed + k`` once
(``config.debugging(seed=...)``), then draws its next episodes from its own
generator. Callbacks: ``on_episode_start`` and ``on_episode_end`` are called
with each copy's episode, as built at that point; a callback that overrides
``on_episode_step`` is refused (there is no per-step episode object here).
Stateful (recurrent) modules are refused. Metrics: RLlib's own (episode
returns and lengths per agent and module, steps sampled, lifetime counters),
from the same bookkeeping as the stock runner. Not done here: the stock
runner's pull of weights from an ``EnvRunnerStateServer`` (not configured by
coopmarl; weights are pushed by the Algorithm) and its reset-and-continue
after a failing sub-env step (an exception in ``env.step`` fails the runner;
with ``training.fault_tolerance`` a remote runner is restarted by RLlib).
"""

from __future__ import annotations

import time
import uuid
from collections import defaultdict
from typing import Any

import numpy as np
import torch
from ray.rllib.callbacks.callbacks import RLlibCallback
from ray.rllib.callbacks.utils import make_callback
from ray.rllib.core.columns import Columns
from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner
from ray.rllib.env.multi_agent_episode import MultiAgentEpisode
from ray.rllib.env.single_agent_episode import SingleAgentEpisode
from ray.rllib.env.utils.infinite_lookback_buffer import InfiniteLookbackBuffer
from ray.rllib.utils.error import MultiAgentEnvError
from ray.rllib.utils.metrics import (
    NUM_AGENT_STEPS_SAMPLED,
    NUM_AGENT_STEPS_SAMPLED_LIFETIME,
    NUM_ENV_STEPS_SAMPLED,
    NUM_ENV_STEPS_SAMPLED_LIFETIME,
    NUM_EPISODES,
    NUM_EPISODES_LIFETIME,
    NUM_MODULE_STEPS_SAMPLED,
    NUM_MODULE_STEPS_SAMPLED_LIFETIME,
    SAMPLE_TIMER,
    WEIGHTS_SEQ_NO,
)
from ray.rllib.utils.spaces.space_utils import batch as batch_structs

SKIP = MultiAgentEpisode.SKIP_ENV_TS_TAG
#: Module outputs never stored with a step (the env's action is the one kept under ``actions``).
_NOT_STORED = (Columns.ACTIONS, Columns.ACTIONS_FOR_ENV, Columns.STATE_OUT)


class _Stream:
    """One agent's steps in the current chunk of one copy's episode."""

    __slots__ = (
        "id_",
        "obs",
        "infos",
        "actions",
        "extra",
        "rewards",
        "env_index",
        "t_started",
        "pending",
        "gathered",
        "ended",
    )

    def __init__(self, obs: Any, info: dict, env_index: int, id_: str | None = None, t_started: int = 0):
        self.id_ = id_ or uuid.uuid4().hex
        self.obs, self.infos, self.env_index = [obs], [info], [env_index]
        self.actions: list[Any] = []
        self.extra: list[dict[str, Any]] = []
        self.rewards: list[float] = []
        self.t_started = t_started
        self.pending = False  # acted, next observation not yet in
        self.gathered = 0.0  # rewards since the pending action
        self.ended: tuple[bool, bool] | None = None  # (terminated, truncated) of an agent done before the episode

    def continuation(self) -> _Stream:
        """The agent's next chunk: from its last observation, its pending action (if any) carried over."""
        done = len(self.rewards)
        nxt = _Stream(self.obs[-1], self.infos[-1], 0, id_=self.id_, t_started=self.t_started + done)
        if self.pending:
            nxt.actions.append(self.actions[-1])
            nxt.extra.append(self.extra[-1])
            nxt.pending, nxt.gathered = True, self.gathered
        return nxt


class _Chunk:
    """One copy's current episode chunk: its agents' streams and the env steps it spans."""

    __slots__ = ("id_", "env_t_started", "env_t", "streams", "modules", "to_act", "start", "last")

    def __init__(self, id_: str | None = None, env_t_started: int = 0, start: float | None = None):
        self.id_ = id_ or uuid.uuid4().hex
        self.env_t_started = self.env_t = env_t_started
        self.streams: dict[Any, _Stream] = {}
        self.modules: dict[Any, str] = {}
        self.to_act: dict[Any, Any] = {}
        self.start = time.perf_counter() if start is None else start
        self.last = self.start

    @property
    def steps(self) -> int:
        return self.env_t - self.env_t_started


def _stack(items: list[Any]) -> Any:
    """Stack per-agent observations into one batch: leaf by leaf for a flat dict, RLlib's ``batch`` otherwise."""
    first = items[0]
    if isinstance(first, dict) and all(isinstance(v, np.ndarray) for v in first.values()):
        return {key: np.stack([o[key] for o in items]) for key in first}
    if isinstance(first, np.ndarray):
        return np.stack(items)
    return batch_structs(items)


def _to_tensor(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _to_tensor(v) for k, v in x.items()}
    return torch.from_numpy(np.asarray(x))


class MultiAgentVectorEnvRunner(MultiAgentEnvRunner):
    """MultiAgentEnvRunner whose ``sample()`` steps its sub-envs with batched forward passes (module docstring)."""

    def make_env(self) -> None:
        super().make_env()
        for callback in self._callbacks:
            if type(callback).on_episode_step is not RLlibCallback.on_episode_step:
                raise ValueError(
                    f"training.sampler: 'vector' does not call on_episode_step ({type(callback).__name__} "
                    "overrides it); use training.sampler: rllib"
                )
        self._copies = [env.unwrapped for env in self.env.unwrapped.envs]
        first = self._copies[0]
        self._step_many = getattr(type(first), "step_many", None)
        if any(type(env) is not type(first) for env in self._copies):
            self._step_many = None
        self._obs_spaces = {a: first.get_observation_space(a) for a in first.possible_agents}
        self._act_spaces = {a: first.get_action_space(a) for a in first.possible_agents}
        self._episode_start_wanted = bool(self.config.callbacks_on_episode_start) or any(
            type(cb).on_episode_start is not RLlibCallback.on_episode_start for cb in self._callbacks
        )
        self._chunks: list[_Chunk] = [_Chunk() for _ in self._copies]  # replaced at the first reset
        self._needs_initial_reset = True
        if self.worker_index:  # a remote actor owns one CPU; more torch threads only contend
            torch.set_num_threads(1)

    # ------------------------------------------------------------------ api
    def sample(
        self,
        *,
        num_timesteps: int | None = None,
        num_episodes: int | None = None,
        explore: bool | None = None,
        random_actions: bool = False,
        force_reset: bool = False,
    ) -> list[MultiAgentEpisode]:
        if random_actions:
            raise ValueError("training.sampler: 'vector' does not sample random actions; use training.sampler: rllib")
        if num_timesteps is not None and num_episodes is not None:
            raise ValueError("sample(): give num_timesteps or num_episodes, not both")
        if self.module is not None and any(m.is_stateful() for m in self.module._rl_modules.values()):
            raise ValueError("training.sampler: 'vector' does not run stateful (recurrent) modules; use rllib")
        if explore is None:
            explore = self.config.explore
        if num_timesteps is None and num_episodes is None:
            if self.config.batch_mode == "truncate_episodes":
                num_timesteps = self.config.get_rollout_fragment_length(self.worker_index) * self.num_envs
            else:
                num_episodes = self.num_envs
        self.metrics.log_value(WEIGHTS_SEQ_NO, self._weights_seq_no, window=1)
        with self.metrics.log_time(SAMPLE_TIMER):
            if force_reset or num_episodes is not None or self._needs_initial_reset:
                self._reset_all()
            samples = self._run(num_timesteps, num_episodes, explore)
            make_callback(
                "on_sample_end",
                callbacks_objects=self._callbacks,
                callbacks_functions=self.config.callbacks_on_sample_end,
                kwargs=dict(env_runner=self, metrics_logger=self.metrics, samples=samples),
            )
        return samples

    # ------------------------------------------------------------- internals
    def _reset_copy(self, k: int, seed: int | None) -> None:
        obs, infos = self._copies[k].reset(seed=seed)
        chunk = _Chunk()
        for agent, o in obs.items():
            chunk.streams[agent] = _Stream(o, infos.get(agent, {}), 0)
            chunk.modules[agent] = self.config.policy_mapping_fn(agent, None)
        chunk.to_act = dict(obs)
        self._chunks[k] = chunk
        if self._episode_start_wanted:  # the episode object is built only for a callback that reads it
            self._episode_callback("on_episode_start", k, self._episode(chunk, final=False))

    def _reset_all(self) -> None:
        self._ongoing_episodes_for_metrics.clear()
        for k in range(len(self._copies)):
            seed = None
            if self._needs_initial_reset and self._seed is not None:
                seed = self._seed + k  # what the stock runner's vector env does with reset(seed=s)
            self._reset_copy(k, seed)
        self._needs_initial_reset = False

    def _act(self, explore: bool) -> list[dict[Any, Any]]:
        """Actions of every acting agent of every copy, one forward pass per module; records them in the streams."""
        groups: dict[str, list[tuple[int, Any]]] = defaultdict(list)
        for k, chunk in enumerate(self._chunks):
            for agent in chunk.to_act:
                groups[chunk.modules[agent]].append((k, agent))
        actions: list[dict[Any, Any]] = [{} for _ in self._chunks]
        for module_id, members in groups.items():
            module = self.module[module_id]
            obs = _stack([self._chunks[k].to_act[agent] for k, agent in members])
            batch = {Columns.OBS: _to_tensor(obs)}
            with torch.no_grad():
                out = module.forward_exploration(batch) if explore else module.forward_inference(batch)
                if Columns.ACTIONS in out:
                    chosen = out[Columns.ACTIONS]
                    logp = out.get(Columns.ACTION_LOGP)
                else:
                    dist_cls = (
                        module.get_exploration_action_dist_cls() if explore else module.get_inference_action_dist_cls()
                    )
                    dist = dist_cls.from_logits(out[Columns.ACTION_DIST_INPUTS])
                    if not explore:
                        dist = dist.to_deterministic()
                    chosen = dist.sample()
                    logp = out[Columns.ACTION_LOGP] if Columns.ACTION_LOGP in out else dist.logp(chosen)
            columns = {key: value.numpy() for key, value in out.items() if key not in _NOT_STORED}
            if logp is not None:
                columns[Columns.ACTION_LOGP] = logp.numpy()
            chosen = chosen.numpy()
            for row, (k, agent) in enumerate(members):
                action = chosen[row]
                actions[k][agent] = action
                stream = self._chunks[k].streams[agent]
                stream.actions.append(action)
                extra = {key: value[row] for key, value in columns.items()}
                extra[WEIGHTS_SEQ_NO] = self._weights_seq_no
                stream.extra.append(extra)
                stream.pending, stream.gathered = True, 0.0
        return actions

    def _record(self, k: int, obs, rewards, terminateds, truncateds, infos) -> bool:
        """Adds one env step of copy ``k`` to its streams (``add_env_step``'s rules); True when the episode ended."""
        chunk = self._chunks[k]
        chunk.env_t += 1
        chunk.last = time.perf_counter()
        e = chunk.steps
        streams = chunk.streams
        for agent, r in rewards.items():
            stream = streams.get(agent)
            if stream is not None and stream.pending:
                stream.gathered += float(r)
        all_terminated, all_truncated = bool(terminateds.get("__all__")), bool(truncateds.get("__all__"))
        done = all_terminated or all_truncated
        for agent, o in obs.items():
            stream = streams.get(agent)
            info = infos.get(agent, {})
            if stream is None:
                if done or terminateds.get(agent) or truncateds.get(agent):
                    continue  # first observation is a final one: the agent has no episode
                streams[agent] = _Stream(o, info, e)
                chunk.modules[agent] = self.config.policy_mapping_fn(agent, None)
                continue
            if not stream.pending:
                raise MultiAgentEnvError(f"agent {agent!r} got an observation without acting on its previous one")
            stream.rewards.append(stream.gathered)
            stream.obs.append(o)
            stream.infos.append(info)
            stream.env_index.append(e)
            stream.pending, stream.gathered = False, 0.0
            if not done and (terminateds.get(agent) or truncateds.get(agent)):
                stream.ended = (bool(terminateds.get(agent)), bool(truncateds.get(agent)))
        if done:
            for agent, stream in streams.items():
                if not stream.pending:
                    continue
                if all_truncated or truncateds.get(agent):
                    raise MultiAgentEnvError(
                        f"agent {agent!r} acted and was truncated without a last observation to bootstrap from"
                    )
                stream.rewards.append(stream.gathered)  # terminated: its last observation repeated, as RLlib does
                stream.obs.append(stream.obs[-1])
                stream.infos.append(stream.infos[-1])
                stream.env_index.append(e)
                stream.pending = False
        chunk.to_act = {
            agent: o
            for agent, o in obs.items()
            if agent in streams and not (done or terminateds.get(agent) or truncateds.get(agent))
        }
        return done

    def _episode(
        self, chunk: _Chunk, *, final: bool, terminated: bool = False, truncated: bool = False
    ) -> MultiAgentEpisode:
        """The chunk as a ``MultiAgentEpisode`` (every agent with at least one completed step; at reset: first obs)."""
        episode = MultiAgentEpisode(
            id_=chunk.id_,
            observation_space=self._obs_spaces,
            action_space=self._act_spaces,
            agent_to_module_mapping_fn=self.config.policy_mapping_fn,
            env_t_started=chunk.env_t_started,
        )
        episode.env_t = chunk.env_t
        episode.is_terminated, episode.is_truncated = terminated, truncated
        episode._start_time, episode._last_step_time = chunk.start, chunk.last
        n = chunk.steps + 1
        for agent, stream in chunk.streams.items():
            done_steps = len(stream.rewards)
            if final and done_steps == 0 and chunk.steps > 0:
                continue
            module_id = chunk.modules[agent]
            episode._agent_to_module_mapping[agent] = module_id
            extra: dict[str, list[Any]] = defaultdict(list)
            for row in stream.extra[:done_steps]:
                for key, value in row.items():
                    extra[key].append(value)
            agent_done = (final and done_steps > 0) or stream.ended is not None
            if stream.ended is not None:
                agent_terminated, agent_truncated = stream.ended
            else:
                agent_terminated, agent_truncated = terminated, truncated
            sa = SingleAgentEpisode(
                id_=stream.id_,
                agent_id=agent,
                module_id=module_id,
                multi_agent_episode_id=chunk.id_,
                observations=list(stream.obs),
                infos=list(stream.infos),
                actions=stream.actions[:done_steps],
                rewards=list(stream.rewards),
                extra_model_outputs=dict(extra),
                terminated=agent_done and agent_terminated,
                truncated=agent_done and agent_truncated,
                t_started=stream.t_started,
                len_lookback_buffer=0,
                observation_space=episode.observation_space[agent],
                action_space=episode.action_space[agent],
            )
            episode.agent_episodes[agent] = sa
            episode.agent_t_started[agent] = stream.t_started
            mapping = [SKIP] * n
            for j, e in enumerate(stream.env_index):
                mapping[e] = stream.t_started + j
            episode.env_t_to_agent_t[agent] = InfiniteLookbackBuffer(data=mapping, lookback=0)
            if stream.pending and not final:  # RLlib keeps a pending action in the episode's caches
                episode._hanging_actions_end[agent] = stream.actions[-1]
                episode._hanging_extra_model_outputs_end[agent] = stream.extra[-1]
                episode._hanging_rewards_end[agent] = stream.gathered
        return episode

    @staticmethod
    def _end_flags(chunk: _Chunk, terminateds: dict, truncateds: dict) -> tuple[bool, bool]:
        """The episode's (terminated, truncated), as ``MultiAgentEpisode.add_env_step`` sets them.

        RLlib marks an episode *terminated* as soon as every agent in it is done,
        truncated or not, so a time-limit end where every agent is truncated comes
        out terminated and truncated (and is then not bootstrapped by GAE). Kept
        as is: this sampler must hand the learner what the stock one does.
        """
        terminated, truncated = bool(terminateds.get("__all__")), bool(truncateds.get("__all__"))
        done_now = {a for a, v in terminateds.items() if v} | {a for a, v in truncateds.items() if v}
        if all(a in done_now or s.ended is not None for a, s in chunk.streams.items()):
            terminated = True
        return terminated, truncated

    def _episode_callback(self, which: str, k: int, episode: MultiAgentEpisode) -> None:
        kwargs = dict(
            episode=episode,
            env_runner=self,
            metrics_logger=self.metrics,
            env=self.env.unwrapped,
            rl_module=self.module,
            env_index=k,
        )
        if which == "on_episode_end":
            kwargs["prev_episode_chunks"] = self._ongoing_episodes_for_metrics[episode.id_]
        make_callback(
            which,
            callbacks_objects=self._callbacks,
            callbacks_functions=getattr(self.config, f"callbacks_{which}"),
            kwargs=kwargs,
        )

    def _log_counts(self, env_steps: int, episodes: int, agent_steps: dict[Any, int], module_steps: dict[str, int]):
        """The stock runner's step and episode counters, logged once per call with this call's totals (sums)."""
        m = self.metrics
        m.log_value(NUM_ENV_STEPS_SAMPLED, env_steps, reduce="sum")
        m.log_value(NUM_ENV_STEPS_SAMPLED_LIFETIME, env_steps, reduce="lifetime_sum", with_throughput=True)
        if episodes:
            m.log_value(NUM_EPISODES, episodes, reduce="sum")
            m.log_value(NUM_EPISODES_LIFETIME, episodes, reduce="lifetime_sum")
        for agent, n in agent_steps.items():
            m.log_value((NUM_AGENT_STEPS_SAMPLED, str(agent)), n, reduce="sum")
            m.log_value((NUM_AGENT_STEPS_SAMPLED_LIFETIME, str(agent)), n, reduce="lifetime_sum")
        for module_id, n in module_steps.items():
            m.log_value((NUM_MODULE_STEPS_SAMPLED, module_id), n, reduce="sum")
            m.log_value((NUM_MODULE_STEPS_SAMPLED_LIFETIME, module_id), n, reduce="lifetime_sum")

    def _run(self, num_timesteps: int | None, num_episodes: int | None, explore: bool) -> list[MultiAgentEpisode]:
        done: list[MultiAgentEpisode] = []
        env_steps = agent_steps = episodes = 0
        per_agent: dict[Any, int] = defaultdict(int)
        per_module: dict[str, int] = defaultdict(int)
        by_agent = self.config.count_steps_by != "env_steps"
        max_episodes = num_episodes if num_episodes is not None else float("inf")

        def enough() -> bool:
            if num_timesteps is None:
                return episodes >= max_episodes
            return (agent_steps if by_agent else env_steps) >= num_timesteps

        step_many = self._step_many
        while not enough():
            actions = self._act(explore)
            # A sub-env class may step all its copies in one call (``step_many(envs, actions)``, the same
            # tuples as each copy's step); copies past an episode budget reached mid-loop are then stepped
            # but not recorded (they are all reset before the next sample, as num_episodes requires).
            results = step_many(self._copies, actions) if step_many is not None else None
            for k, env in enumerate(self._copies):
                if episodes >= max_episodes:
                    break
                result = results[k] if results is not None else env.step(actions[k])
                modules = self._chunks[k].modules
                ended = self._record(k, *result)
                for agent in result[0]:
                    per_agent[agent] += 1
                    per_module[modules.get(agent) or self.config.policy_mapping_fn(agent, None)] += 1
                env_steps += 1
                agent_steps += len(result[0])
                if ended:
                    episodes += 1
                    chunk = self._chunks[k]
                    terminated, truncated = self._end_flags(chunk, result[2], result[3])
                    episode = self._episode(chunk, final=True, terminated=terminated, truncated=truncated)
                    self._episode_callback("on_episode_end", k, episode)
                    if self.episodes_to_numpy:
                        episode.to_numpy()
                    done.append(episode)
                    self._reset_copy(k, None)
        self._log_counts(env_steps, episodes, per_agent, per_module)
        self._done_episodes_for_metrics.extend(done)
        ongoing: list[MultiAgentEpisode] = []
        if num_timesteps is not None:  # cut the ongoing episodes; they continue in the next call
            for k, chunk in enumerate(self._chunks):
                if chunk.steps == 0:
                    continue
                episode = self._episode(chunk, final=False)
                for agent, sa in list(episode.agent_episodes.items()):
                    if len(sa) == 0:
                        del episode.agent_episodes[agent]
                self._ongoing_episodes_for_metrics[episode.id_].append(episode)
                ongoing.append(episode.to_numpy() if self.episodes_to_numpy else episode)
                nxt = _Chunk(id_=chunk.id_, env_t_started=chunk.env_t, start=chunk.last)
                nxt.modules = chunk.modules
                nxt.streams = {agent: stream.continuation() for agent, stream in chunk.streams.items()}
                nxt.to_act = chunk.to_act
                self._chunks[k] = nxt
        else:
            self._needs_initial_reset = True
        return done + ongoing
