"""The domain registry: which wing of ``rllib_ext`` trains, evaluates and exports each env.

``rllib_ext`` is a spine (this module, the generic sections, the learners,
``run``, ``lifecycle``, ``evaluate``, ``export``/``deploy``, ``plots``,
``cli``) and one *wing* per domain, mirroring ``envs/``::

    rllib_ext/maintenance/   rllib_ext/warehouse/   rllib_ext/binpack/   rllib_ext/referential/

Each wing's ``__init__`` defines one :class:`Domain` named ``DOMAIN``: its
section dataclasses (cheap, no Ray or torch) and its hooks, given as
``"module:attribute"`` strings that the spine imports only when it calls
them. The spine never imports a wing by name: it asks :func:`get_domain`
for the env of an experiment, as ``envs.registry`` does for simulators.
A new domain is one new wing plus one :func:`register_domain` call (or the
``COOPMARL_DOMAINS`` environment variable), beside its simulator's
``envs.registry.register_env_package``; no spine file changes.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from envs.common.config import ConfigError
from envs.registry import add_package_to_env, packages_from_env

#: ``env.name`` -> the package whose ``DOMAIN`` trains it (imported lazily).
DOMAIN_PACKAGES: dict[str, str] = {
    "maintenance": "rllib_ext.maintenance",
    "warehouse": "rllib_ext.warehouse",
    "binpack": "rllib_ext.binpack",
    "referential": "rllib_ext.referential",
    "carousel": "rllib_ext.referential",
}

#: Environment variable naming extra domain packages, ``env=package[,env=package...]``;
#: :func:`register_domain` sets it so that Ray workers (Tune trials, EnvRunners) started
#: later resolve the same domains.
EXTRA_DOMAINS_VAR = "COOPMARL_DOMAINS"


DOMAIN_PACKAGES.update(packages_from_env(EXTRA_DOMAINS_VAR))

#: Domains registered as objects in this process only (they do not reach Ray workers).
_REGISTERED: dict[str, "Domain"] = {}


@dataclass(frozen=True)
class Capabilities:
    """What a domain's training path honours. A generic setting outside these is an error naming the key."""

    agent_views: tuple[str, ...] = ("per_agent",)
    """Values of ``training.agent_view`` the domain builds (``joint``: all agents as one RLlib agent)."""
    remote_env_runners: bool = True
    """``training.num_env_runners >= 1`` (sampling in remote Ray actors) is supported."""
    vector_envs: bool = True
    """``training.num_envs_per_env_runner > 1`` (several sub-envs per EnvRunner) is supported."""
    fault_injection: bool = False
    """The RLlib env adapter honours ``training.fault_injection_step`` (tests of EnvRunner restarts)."""
    reward_scale: bool = False
    """``algorithm.reward_scale`` (learner-side reward scaling) is applied by the env adapter."""
    exportable: bool = False
    """``coopmarl export`` writes an actor-only artefact for this domain."""


@dataclass(frozen=True)
class Domain:
    """One wing: the sections it parses, the hooks the spine calls, and its capability flags.

    Hooks are ``"package.module:attribute"`` strings (see :meth:`hook`) so that
    looking a domain up imports no Ray or torch; signatures:

    * ``build(experiment) -> AlgorithmConfig`` with the domain's env, modules,
      learner and callbacks. The spine then applies every generic field
      (:func:`rllib_ext.training.apply_generic`).
    * ``evaluate(checkpoint, experiment, episodes, seed, explore, progress, **options) -> dict``
      (the ``--json`` object of ``coopmarl evaluate``; ``options`` may hold ``plot``).
    * ``export(checkpoint, experiment, out_dir, onnx) -> dict`` writes the
      artefact's files into ``out_dir`` (an empty staging directory) and returns
      the domain part of ``policy.json``.
    * ``infer(meta, out_dir, env_config, episodes, seed, progress) -> dict``,
      Ray-free: runs the artefact in the simulator.
    * ``plot_heuristics(experiment, episodes, seed) -> {name: {metric: mean}}``
      for ``coopmarl plot``.
    """

    name: str
    """The wing's name (its package under ``rllib_ext``)."""
    envs: tuple[str, ...]
    """``env.name`` values this wing trains."""
    algorithms: Mapping[str, type]
    """``algorithm.name`` -> its section dataclass (the first one is the default)."""
    algorithm_classes: Mapping[str, str]
    """``algorithm.name`` -> ``"module:Class"`` of the RLlib Algorithm that Tune runs."""
    build: str
    """Hook: the AlgorithmConfig builder."""
    model_section: type | None = None
    """The ``model`` section dataclass (``None``: the domain has no ``model`` section)."""
    model_section_hint: str = ""
    """Why there is no ``model`` section and where the network is set instead."""
    evaluate: str | None = None
    export: str | None = None
    infer: str | None = None
    plot_heuristics: str | None = None
    vector_env: str | None = None
    """Hook of ``training.sampler: vector``: ``factory(env_config: dict, num_envs) -> view``, the
    domain's numpy vector view (protocol in :mod:`rllib_ext.vector_runner`)."""
    vector_runner: str | None = None
    """``"module:Class"`` of the EnvRunner of ``training.sampler: vector`` when the domain has no
    ``vector_env`` view: a runner that steps the domain's own env (e.g.
    :class:`rllib_ext.ma_vector_runner.MultiAgentVectorEnvRunner` for asynchronous multi-agent envs)."""
    plot_panels: tuple[tuple[str, str, str], ...] = (
        ("env_runners/episode_return_mean", "episode return", "episode_return"),
    )
    """``coopmarl plot`` panels: (result key, title, the heuristic metric drawn beside it)."""
    summary_metrics: tuple[str, ...] = ()
    """Result keys (``/``-separated) printed by ``train``/``tune``; ``prefix/*``: every number under it."""
    metric_keys: tuple[str, ...] = ()
    """Result keys a ``training.checkpoint_metric`` or ``tune.metric`` may name besides RLlib's own
    (``prefix/*`` matches anything under the prefix); empty: not checked."""
    capabilities: Capabilities = field(default_factory=Capabilities)

    def hook(self, name: str) -> Callable[..., Any]:
        """Import and return hook ``name`` (ConfigError when the domain has none)."""
        target = getattr(self, name)
        if not target:
            raise ConfigError(f"env {self.envs[0]!r}: {name} is not supported by this domain")
        return resolve(target)

    def algorithm_section(self, algo_name: str) -> type:
        if algo_name not in self.algorithms:
            raise ConfigError(
                f"algorithm.name: {algo_name!r} does not train env {self.envs[0]!r}; "
                f"choose from {list(self.algorithms)}"
            )
        return self.algorithms[algo_name]

    def algorithm_class(self, algo_name: str) -> type:
        return resolve(self.algorithm_classes[algo_name])


def resolve(target: str) -> Any:
    """``"package.module:attr"`` -> the attribute (imports the module)."""
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def register_domain(env_name: str, domain: "Domain | str") -> None:
    """Register a domain for ``env_name``: a package path exposing ``DOMAIN`` (also seen by Ray
    workers started afterwards), or a :class:`Domain` object (this process only)."""
    if isinstance(domain, str):
        DOMAIN_PACKAGES[env_name] = domain
        _REGISTERED.pop(env_name, None)
        add_package_to_env(EXTRA_DOMAINS_VAR, env_name, domain)
    else:
        _REGISTERED[env_name] = domain


def unregister_domain(env_name: str) -> None:
    _REGISTERED.pop(env_name, None)


def get_domain(env_name: str) -> Domain:
    """The domain that trains ``env_name``; ConfigError listing the trainable envs otherwise."""
    if env_name in _REGISTERED:
        return _REGISTERED[env_name]
    package = DOMAIN_PACKAGES.get(env_name)
    if package is None:
        raise ConfigError(
            f"env.name: no training is implemented for {env_name!r} "
            f"(trainable envs: {sorted(set(DOMAIN_PACKAGES) | set(_REGISTERED))})"
        )
    domain = importlib.import_module(package).DOMAIN
    if env_name not in domain.envs:
        raise ConfigError(f"env.name: {package}.DOMAIN does not list {env_name!r} in its envs")
    return domain


def trainable_envs() -> list[str]:
    return sorted(set(DOMAIN_PACKAGES) | set(_REGISTERED))
