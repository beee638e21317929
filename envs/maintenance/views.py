"""The views of :class:`envs.maintenance.core.MaintenanceCore` that are trained (pure numpy, dict APIs).

``rllib_ext.maintenance.env`` adapts these to RLlib and adds nothing to the
episode: what is tested here is what is trained.

Per-agent view, :class:`MaintenanceAgentView` (a PettingZoo ``ParallelEnv``):

=====================  ======================================================
Agents                 ``asset_0`` ... ``asset_{N-1}`` (:func:`agent_ids`), all
                       act every step
Action space           ``Discrete(7)`` per agent (thesis Table 3.4)
Observation space      ``Dict(obs=Box(F), state=Box(N, F))`` float32: ``obs``
                       is the agent's own row (all an actor may read),
                       ``state`` every asset's row, for centralised critics
                       (:func:`agent_observations`); ``local_only=True``: the
                       plain ``Box(F)`` row
Reward                 the shared global reward (eq. 3.11) times
                       ``reward_scale``, the same for every agent
Start state            ``reset(seed)`` seeds a stream of episode seeds; every
                       reset draws the core's seed from it (reset without a
                       seed continues the stream: successive episodes differ)
Episode end            all agents truncated after ``episode_length`` steps;
                       never terminated
Infos                  ``{}`` per agent; on the last step every agent's info
                       holds the episode metrics of
                       :class:`envs.maintenance.evaluation.EpisodeRecorder`
A family of networks   with ``config.family`` (:class:`~envs.maintenance.core.NetworkFamily`)
                       each reset draws the episode's network from the seed
                       stream (then the core's seed); ``possible_agents`` are
                       the family's largest network's, ``agents`` the drawn
                       one's; observations are ``Dict(obs=Box(F))`` or the
                       plain row with ``local_only``. With
                       ``family_state=True`` they are ``Dict(obs=Box(F),
                       state=Box(M, F), graph=Box(M, M))``, ``M`` the
                       family's ``max_assets``: ``state`` the drawn network's
                       rows zero-padded to ``M``, ``graph`` its normalised
                       adjacency (:func:`~envs.maintenance.core.normalised_adjacency`,
                       zero-padded: its diagonal is
                       positive exactly on the drawn assets), for a graph
                       critic over each sample's own network. The reward is
                       also divided by the drawn network's size, so every
                       size weighs alike
=====================  ======================================================

Joint view, :class:`MaintenanceJointView` (a gymnasium ``Env``): the whole
network as one agent. Observation ``Box(N, F)`` (row ``i``: asset ``i``'s
local observation, so the array is also the global state); action
``MultiDiscrete([7] * N)``; the same reward, seeding, truncation and
end-of-episode metrics (in the info) as the per-agent view. With
``credit="difference"`` (or ``"crew_difference"``) it also keeps
:attr:`~MaintenanceJointView.agent_rewards` after each step: every asset's difference reward
(:meth:`~envs.maintenance.core.MaintenanceCore.difference_rewards`, crew-aware for the second) times
``reward_scale * N`` (so with the learner's default scale of ``1 / N`` they are
unscaled); the shared reward it returns is unchanged.

Both views validate actions: a non-integer or out-of-range action, an unknown
agent or a missing one is a ``ValueError`` naming the agent and the value;
nothing is truncated, wrapped or reused silently.

Version history: v0, first release (the layout of the RLlib env it replaces).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from envs.common.config import from_mapping
from envs.maintenance.core import NUM_ACTIONS, MaintenanceConfig, MaintenanceCore, normalised_adjacency
from envs.maintenance.env import _as_action
from envs.maintenance.evaluation import EpisodeRecorder

#: Episode seeds are drawn below this bound from the view's seed stream.
_SEED_BOUND = 2**31

#: ``credit`` of the joint view: ``shared`` (eq. 3.11 only), ``difference`` (also per-asset rewards) or
#: ``crew_difference`` (per-asset rewards that also charge a served request for the crew it took).
CREDITS = ("shared", "difference", "crew_difference")


def agent_ids(num_assets: int) -> list[str]:
    """``["asset_0", ..., "asset_{N-1}"]``: agent ``i`` owns row ``i`` of the observation matrix."""
    return [f"asset_{i}" for i in range(num_assets)]


def agent_observations(state: np.ndarray, agents: Sequence[str]) -> dict[str, dict[str, np.ndarray]]:
    """The per-agent observation layout: ``{agent_i: {"obs": state[i], "state": state}}``.

    ``state`` is the ``[N, F]`` matrix of every asset's local observation (the
    caller passes its own copy: every agent's dict shares it).
    """
    return {a: {"obs": state[i], "state": state} for i, a in enumerate(agents)}


def stacked_observations(state: Any, broadcast: Callable[[Any, tuple], Any] = np.broadcast_to) -> dict[str, Any]:
    """:func:`agent_observations` of all agents stacked along a leading agent axis (an actor's batch).

    ``{"obs": [N, F], "state": [N, N, F]}``: entry ``i`` of each is agent ``i``'s
    observation. ``state`` is not copied: it is broadcast (numpy
    ``np.broadcast_to``, read-only). Pass ``broadcast=torch.broadcast_to`` to
    build the same layout from a tensor without leaving torch.
    """
    n = state.shape[0]
    return {"obs": state, "state": broadcast(state[None], (n, *state.shape))}


def episode_metrics(recorder: EpisodeRecorder) -> dict[str, float]:
    """The metrics a view's last info carries (:data:`envs.maintenance.evaluation.METRICS`)."""
    return recorder.metrics()


class MaintenanceAgentView(ParallelEnv):
    """The per-agent view that is trained: Dict observations with the global state, scaled shared reward."""

    metadata = {"name": "maintenance_agents_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        config: MaintenanceConfig | None = None,
        reward_scale: float = 1.0,
        local_only: bool = False,
        family_state: bool = False,
    ):
        self.config = config or MaintenanceConfig()
        self.reward_scale = float(reward_scale)
        """Multiplies the reward handed out (learning only; the metrics are unscaled)."""
        self.local_only = bool(local_only)
        """Observations are the plain local row ``[F]`` (no global state), e.g. for stock RLlib modules."""
        self.family = self.config.family
        """The :class:`NetworkFamily` each episode's network is drawn from (None: the one network of ``config``)."""
        self.family_state = bool(family_state)
        """On a family: observations also carry the padded ``state`` and ``graph`` of the drawn network."""
        if self.family_state and (self.family is None or self.local_only):
            why = "local_only observations carry no state" if self.local_only else "config.family is not set"
            raise ValueError(f"family_state: needs a family of networks and Dict observations ({why})")
        self.network = self.config.layout_network()
        """The current episode's network (with a family: the one drawn at the last reset, the largest before)."""
        self.core = MaintenanceCore(self.network)
        self._cores: dict[MaintenanceConfig, MaintenanceCore] = {self.network: self.core}
        self._graphs: dict[MaintenanceConfig, np.ndarray] = {}
        n, f = self.network.num_assets, self.core.obs_dim
        self.possible_agents = agent_ids(n)
        self.agents: list[str] = []
        self._live = self.possible_agents
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        local = spaces.Box(-np.inf, np.inf, (f,), np.float32)
        if self.local_only:
            space: spaces.Space = local
        elif self.family_state:  # implies a family (checked above)
            space = spaces.Dict(
                {
                    "obs": local,
                    "state": spaces.Box(-np.inf, np.inf, (n, f), np.float32),
                    "graph": spaces.Box(0.0, 1.0, (n, n), np.float32),
                }
            )
        elif self.family is not None:
            space = spaces.Dict({"obs": local})
        else:
            space = spaces.Dict({"obs": local, "state": spaces.Box(-np.inf, np.inf, (n, f), np.float32)})
        self.observation_spaces = {a: space for a in self.possible_agents}
        act = spaces.Discrete(NUM_ACTIONS)
        self.action_spaces = {a: act for a in self.possible_agents}
        self.state_space = spaces.Box(-np.inf, np.inf, (n, f), np.float32)
        self._actions = np.zeros(n, dtype=np.int64)
        self._seed_rng = np.random.default_rng()
        self.episode_seed: int | None = None
        """The core's seed of the current episode (drawn from the seed stream at reset)."""
        self.recorder: EpisodeRecorder | None = None

    def observation_space(self, agent: str) -> spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    # --------------------------------------------------------------- episode
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._seed_rng = np.random.default_rng(seed)
        if self.family is not None:
            self._draw_network(int(self._seed_rng.integers(_SEED_BOUND)))
        self.episode_seed = int(self._seed_rng.integers(_SEED_BOUND))
        self.core.reset(self.episode_seed)
        self.recorder = EpisodeRecorder(self.core)
        self.agents = list(self._live)
        return self._observations(), {a: {} for a in self.agents}

    #: Simulators kept for the family's networks drawn so far (the oldest is dropped beyond this).
    MAX_CACHED_NETWORKS = 64

    def _draw_network(self, network_seed: int) -> None:
        assert self.family is not None
        self.network = self.family.draw(self.config, np.random.default_rng(network_seed))
        core = self._cores.pop(self.network, None) or MaintenanceCore(self.network)
        self._cores[self.network] = core  # most recently used last
        if len(self._cores) > self.MAX_CACHED_NETWORKS:
            self._graphs.pop(self._cores.pop(next(iter(self._cores))).config, None)
        self.core = core
        self._live = self.possible_agents[: core.num_assets]
        self._actions = np.zeros(core.num_assets, dtype=np.int64)

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("the episode is over; call reset()")
        buf, index = self._actions, self._index
        for agent, action in actions.items():
            i = index.get(agent) if isinstance(agent, str) else None
            if i is None or i >= len(self._live):
                raise ValueError(
                    f"actions: unknown agent {agent!r} (this episode's agents are asset_0..asset_{len(self._live) - 1})"
                )
            buf[i] = _as_action(agent, action)
        if len(actions) != len(self.agents):
            missing = next(a for a in self.agents if a not in actions)
            raise ValueError(f"actions: no action for agent {missing!r}; every live agent must act each step")
        core = self.core
        raw = core.step(buf)
        self.recorder.record(buf, raw)
        reward = raw * self.reward_scale
        agents = self._live
        if self.family is not None:
            reward /= len(agents)
        done = core.done
        obs = self._observations()
        rewards = {a: reward for a in agents}
        terminations = {a: False for a in agents}
        truncations = {a: done for a in agents}
        if done:
            metrics = episode_metrics(self.recorder)
            infos = {a: dict(metrics) for a in agents}
            self.agents = []
        else:
            infos = {a: {} for a in agents}
        return obs, rewards, terminations, truncations, infos

    def _observations(self):
        if self.family_state:  # one copy of the rows, zero-padded; each agent's own row is a view of it
            padded = np.zeros((len(self.possible_agents), self.core.obs_dim), dtype=np.float32)
            padded[: self.core.num_assets] = self.core.obs
            graph = self.padded_graph()
            return {a: {"obs": padded[i], "state": padded, "graph": graph} for i, a in enumerate(self._live)}
        state = self.core.obs.copy()
        if self.local_only:
            return {a: state[i] for i, a in enumerate(self._live)}
        if self.family is not None:
            return {a: {"obs": state[i]} for i, a in enumerate(self._live)}
        return agent_observations(state, self._live)

    def padded_graph(self) -> np.ndarray:
        """The drawn network's normalised adjacency, zero-padded to the family's largest (read-only, cached)."""
        graph = self._graphs.get(self.network)
        if graph is None:
            graph = normalised_adjacency(self.core.edge_index, self.core.num_assets, len(self.possible_agents))
            graph.flags.writeable = False
            self._graphs[self.network] = graph
        return graph

    # ------------------------------------------------------------- interface
    def state(self) -> np.ndarray:
        """Global state ``[N, F]`` (a copy)."""
        return self.core.global_state()

    @property
    def edge_index(self) -> np.ndarray:
        """``[2, E]`` network graph for message passing (both directions)."""
        return self.core.edge_index

    def render(self) -> None:  # no render modes
        return None

    def close(self) -> None:
        return None


class MaintenanceJointView(gym.Env):
    """The joint view that is trained: the whole network as one agent (``[N, F]`` in, ``[N]`` actions out)."""

    metadata = {"render_modes": []}

    def __init__(self, config: MaintenanceConfig | None = None, reward_scale: float = 1.0, credit: str = "shared"):
        if credit not in CREDITS:
            raise ValueError(f"credit: {credit!r} is not one of {list(CREDITS)}")
        self.config = config or MaintenanceConfig()
        self.reward_scale = float(reward_scale)
        self.credit = credit
        self.core = MaintenanceCore(self.config)
        self.agent_rewards: np.ndarray | None = None
        """``credit`` other than ``shared``: each asset's scaled difference reward of the last step, ``[N]``."""
        self._agent_scale = self.reward_scale * self.config.num_assets
        n, f = self.config.num_assets, self.core.obs_dim
        self.possible_agents = agent_ids(n)
        self.observation_space = spaces.Box(-np.inf, np.inf, (n, f), np.float32)
        self.action_space = spaces.MultiDiscrete([NUM_ACTIONS] * n)
        self._seed_rng = np.random.default_rng()
        self.episode_seed: int | None = None
        self.recorder: EpisodeRecorder | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._seed_rng = np.random.default_rng(seed)
        self.episode_seed = int(self._seed_rng.integers(_SEED_BOUND))
        self.core.reset(self.episode_seed)
        self.recorder = EpisodeRecorder(self.core)
        return self.core.obs.copy(), {}

    def step(self, action):
        core = self.core
        if core.done:
            raise RuntimeError("the episode is over; call reset()")
        a = self.check_actions(action)
        raw = core.step(a)
        self.recorder.record(a, raw)
        if self.credit != "shared":
            self.agent_rewards = core.difference_rewards(crews=self.credit == "crew_difference") * self._agent_scale
        done = core.done
        info = episode_metrics(self.recorder) if done else {}
        return core.obs.copy(), raw * self.reward_scale, False, done, info

    def check_actions(self, action: Any) -> np.ndarray:
        """``action`` as an ``[N]`` int64 array; ValueError naming the agent and the value otherwise."""
        a = np.asarray(action)
        n = self.config.num_assets
        if a.shape != (n,):
            raise ValueError(f"action: expected one action per asset, shape ({n},), got shape {a.shape} ({action!r})")
        if a.dtype.kind not in "iu":
            i = next((j for j in range(n) if not float(a[j]).is_integer()), 0) if a.dtype.kind == "f" else 0
            raise ValueError(
                f"action[{self.possible_agents[i]!r}]: expected an integer action id, got {a.dtype} {a[i]!r}"
            )
        bad = (a < 0) | (a >= NUM_ACTIONS)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"action[{self.possible_agents[i]!r}]: action {int(a[i])} is out of range 0..{NUM_ACTIONS - 1}"
            )
        return a.astype(np.int64, copy=False)


def agent_view(**config: Any) -> MaintenanceAgentView:
    """A :class:`MaintenanceAgentView` from :class:`MaintenanceConfig` fields (validated strictly)."""
    return MaintenanceAgentView(from_mapping(MaintenanceConfig, config))


def joint_view(**config: Any) -> MaintenanceJointView:
    """A :class:`MaintenanceJointView` from :class:`MaintenanceConfig` fields (validated strictly)."""
    return MaintenanceJointView(from_mapping(MaintenanceConfig, config))
