"""RLlib adapters of the trained maintenance views (:mod:`envs.maintenance.views`).

The episode (observations, rewards, seeding, action validation, end-of-episode
metrics) belongs to the numpy views in ``envs``; the classes here only parse
RLlib's ``env_config`` (simulator fields plus the wrapper options of
:data:`WRAPPER_KEYS`) and speak RLlib's dialect:

:class:`MaintenanceMultiAgentEnv`
    the per-agent :class:`~envs.maintenance.views.MaintenanceAgentView` as a
    ``MultiAgentEnv`` (adds the ``"__all__"`` done flags). Each agent
    ``asset_i`` observes ``{"obs": [F] its own row, "state": [N, F]}``; the
    centralised critics (MAAC, convMAAC) read ``state`` on the Learner, IAC's
    critic and every actor read ``obs``.
:class:`MaintenanceJointEnv`
    the :class:`~envs.maintenance.views.MaintenanceJointView` (one RLlib agent,
    observation ``[N, F]``, action ``MultiDiscrete([7] * N)``).

The network graph (``edge_index``) is static and reaches the RLModule through
its model config (:func:`module_model_config`), not through the observation.
"""

from __future__ import annotations

import os
from typing import Any

from ray.rllib.env.multi_agent_env import MultiAgentEnv
from ray.tune.registry import register_env

from envs.common.config import from_mapping
from envs.maintenance.core import MaintenanceConfig, MaintenanceCore
from envs.maintenance.views import MaintenanceAgentView, MaintenanceJointView

ENV_NAME = "coopmarl_maintenance"
JOINT_ENV_NAME = "coopmarl_maintenance_joint"

#: Keys of the RLlib ``env_config`` that configure the adapter rather than the
#: simulator (everything else must be a MaintenanceConfig field).
WRAPPER_KEYS = (
    "reward_scale",
    "local_only",
    "family_state",
    "time_limit_terminates",
    "credit",
    "_fault_injection_step",
    "_fault_injection_marker",
)


def shared_credit_only(options: dict[str, Any], where: str) -> None:
    """ValueError unless the ``credit`` wrapper option is absent or ``shared``: only the vector view hands out
    per-asset rewards, and an adapter that cannot must not drop them silently."""
    credit = options.get("credit", "shared")
    if credit != "shared":
        raise ValueError(
            f"credit: {credit!r} needs per-asset rewards, which {where} cannot hand out (use the vector sampler)"
        )


def parse_env_config(config: dict[str, Any] | MaintenanceConfig | None) -> tuple[MaintenanceConfig, dict[str, Any]]:
    """RLlib's ``env_config`` -> (the simulator config, the wrapper options of :data:`WRAPPER_KEYS`)."""
    if isinstance(config, MaintenanceConfig):
        return config, {}
    fields = dict(config or {})  # RLlib passes an EnvContext (a dict subclass with worker info)
    options = {key: fields.pop(key) for key in WRAPPER_KEYS if key in fields}
    return from_mapping(MaintenanceConfig, fields), options


class MaintenanceMultiAgentEnv(MultiAgentEnv):
    """RLlib multi-agent adapter of :class:`MaintenanceAgentView` (one agent per asset).

    Wrapper options in the ``env_config``: ``reward_scale`` multiplies the
    reward handed to RLlib, for learning only (domain metrics are unaffected;
    default 1); ``local_only`` makes each observation the plain local Box
    ``[F]`` (no global state), for RLlib's stock modules, e.g. as a throughput
    reference; ``family_state`` (with ``family`` only) adds the drawn
    network's padded ``state`` and ``graph`` for the convMAAC critic on a family.

    ``_fault_injection_step`` / ``_fault_injection_marker`` (testing only; set
    from ``training.fault_injection_*``): the env of a remote EnvRunner
    (``worker_index >= 1``) raises :class:`InjectedEnvFault` at that step of its
    life, once per marker file, so that the EnvRunner dies and RLlib's fault
    tolerance has to restart it.
    """

    def __init__(self, config: dict[str, Any] | MaintenanceConfig | None = None):
        super().__init__()
        self.env_config, options = parse_env_config(config)
        shared_credit_only(options, "the per-agent view")
        self.view = MaintenanceAgentView(
            self.env_config,
            reward_scale=options.get("reward_scale", 1.0),
            local_only=options.get("local_only", False),
            family_state=options.get("family_state", False),
        )
        self.reward_scale = self.view.reward_scale
        self.local_only = self.view.local_only
        self._fault_step = options.get("_fault_injection_step")
        self._fault_marker = options.get("_fault_injection_marker")
        if getattr(config, "worker_index", 0) < 1:
            self._fault_step = None  # only remote EnvRunners fail
        self._life_steps = 0
        self.possible_agents = list(self.view.possible_agents)
        self.agents = list(self.possible_agents)
        self.observation_spaces = self.view.observation_spaces
        self.action_spaces = self.view.action_spaces

    @property
    def core(self) -> MaintenanceCore:
        return self.view.core

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, infos = self.view.reset(seed=seed, options=options)
        self.agents = list(self.view.agents)
        return obs, infos

    def step(self, action_dict: dict[str, Any]):
        if self._fault_step is not None:
            _inject_fault(self)
        obs, rewards, terminateds, truncateds, infos = self.view.step(action_dict)
        terminateds["__all__"] = False
        truncateds["__all__"] = self.view.core.done
        self.agents = list(self.view.agents)
        return obs, rewards, terminateds, truncateds, infos


class InjectedEnvFault(RuntimeError):
    """The deliberate env failure of ``training.fault_injection_step`` (fault-tolerance tests)."""


def _inject_fault(env: MaintenanceMultiAgentEnv) -> None:
    env._life_steps += 1
    if env._life_steps != env._fault_step:
        return
    try:  # exclusive create: exactly one env in the whole run raises
        fd = os.open(env._fault_marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return
    os.write(fd, f"pid {os.getpid()} step {env._life_steps}\n".encode())
    os.close(fd)
    raise InjectedEnvFault(f"injected env fault at step {env._life_steps} (training.fault_injection_step)")


class MaintenanceJointEnv(MaintenanceJointView):
    """RLlib adapter of :class:`MaintenanceJointView`: the whole network as ONE (single-agent) RLlib agent.

    The shared actor is applied row by row
    (:class:`rllib_ext.maintenance.modules.JointMaintenanceActorCritic`). With a
    shared reward and a centralised critic the A2C policy gradient of the joint
    policy (log-probability summed over assets) equals the per-agent one summed
    over agents; RLlib's per-sample overhead is paid once per network step
    instead of once per asset. Not for IAC (per-agent values). Of the wrapper
    options only ``reward_scale`` applies (fault injection is per-agent only).
    """

    def __init__(self, config: dict[str, Any] | MaintenanceConfig | None = None):
        env_config, options = parse_env_config(config)
        shared_credit_only(options, "the joint view through RLlib's runner")
        super().__init__(env_config, reward_scale=options.get("reward_scale", 1.0))
        self.env_config = env_config


def env_creator(config: dict[str, Any]) -> MaintenanceMultiAgentEnv:
    return MaintenanceMultiAgentEnv(config)


def joint_env_creator(config: dict[str, Any]) -> MaintenanceJointEnv:
    return MaintenanceJointEnv(config)


def register() -> str:
    """Register the per-agent env with Ray Tune's registry under :data:`ENV_NAME`; returns the name."""
    register_env(ENV_NAME, env_creator)
    return ENV_NAME


def register_joint() -> str:
    """Register the joint env under :data:`JOINT_ENV_NAME`; returns the name."""
    register_env(JOINT_ENV_NAME, joint_env_creator)
    return JOINT_ENV_NAME


def module_model_config(env_config: MaintenanceConfig) -> dict[str, Any]:
    """Static facts about the network that the RLModule needs (graph, sizes); with a family, its largest
    network's (the local actor and critic that train on a family read neither)."""
    env_config = env_config.layout_network()
    core = MaintenanceCore(env_config)
    return {
        "num_assets": env_config.num_assets,
        "obs_dim": core.obs_dim,
        "edge_index": core.edge_index.tolist(),
    }
