"""The warehouse actors (HSNAC manager, AGV and picker workers) rebuilt from plain tensors and a JSON
architecture (``coopmarl infer --weights-only``).

Ray-free (standard library, numpy, torch, ``envs`` and :mod:`rllib_ext.layers` / :mod:`rllib_ext.deploy` /
:mod:`rllib_ext.sizes`): no TorchScript program and no pickle from the artefact is loaded, only the tensors
of ``modules.<id>.weights.file`` (safetensors, or an ``.npz`` read with ``allow_pickle=False``) into the
network described by ``modules.<id>.weights.architecture``. The two networks are the actor halves of
:mod:`rllib_ext.warehouse.modules` written again without their RLModules (those import Ray), with the same
parameter names and the same function (the weights-only tests compare them with the TorchScript programs
on the numpy view's observations):

``warehouse-worker`` (modules ``agv``, ``picker``; :class:`WeightsWorker`)::

    logits = mask(pi(actor_encoder(observations))
                  [+ distance_weight * distance + wait_weight * (distance == 0)]   # distance_bias
                  [+ action_scorer(action_features)],                              # action_features
                  action_mask)

``warehouse-manager`` (module ``manager``; :class:`WeightsManager`)::

    logits = mask(pi(trunk(observations)).reshape(W, S)[argmax(worker)]
                  [+ sector_scorer(sector_features)],                              # sector_features
                  action_mask)

``warehouse-worker-layout-free`` / ``warehouse-manager-layout-free`` (``model.layout_free``;
:class:`WeightsFreeWorker`, :class:`WeightsFreeManager`): the same without the ``pi(...)`` term, so over
any number of targets or sectors::

    logits = mask([distance bias] + action_scorer(action_features), action_mask)      # worker
    logits = mask(sector_scorer(sector_features), action_mask)                         # manager

(``actor_encoder`` / ``trunk``: :func:`rllib_ext.layers.mlp` of ``hidden``; a scorer is ``Linear(K,
action_scorer_hidden) -> ReLU -> Linear(., 1)`` applied per target; ``mask``: :func:`rllib_ext.layers.mask_logits`.)

The architecture, one JSON object per module (every key required, an unknown key refused)::

    worker:  {kind, obs_dim, hidden, num_actions, distance_bias, action_features, action_scorer_hidden}
    manager: {kind, obs_dim, hidden, num_workers, num_sectors, sector_features, action_scorer_hidden}
    layout-free worker:  {kind, distance_bias, action_features, action_scorer_hidden}
    layout-free manager: {kind, sector_features, action_scorer_hidden}

``action_features`` / ``sector_features``: the per-target feature count ``K`` the scorer reads, or ``null``
(no scorer; then ``action_scorer_hidden`` is ``null`` too). A worker trained with ``target_layout: legal``
has one more key, ``num_slots`` (``L``): its entries are over ``L`` slots, a ``targets [B, L]`` entry names
each slot's location id (``< num_actions``), and ``pi``'s row of that id scores the slot (artefacts written
before the key existed are dense).

Shapes: worker ``observations [B, F]``, ``action_mask [B, A]``, ``distance [B, A]``, ``action_features
[B, A, K]``; manager ``observations [B, G]``, ``worker [B, W]`` (one-hot), ``action_mask [B, S]``,
``sector_features [B, S, K]`` -> ``logits [B, A]`` (``[B, S]``), as the TorchScript artefact.

:class:`WeightsModule` builds the network on torch's ``meta`` device, checks the architecture against
the module's observation and action spaces in ``policy.json`` and every tensor's name, shape and dtype
against the network (:func:`rllib_ext.deploy.fit_tensors`), and only then takes the file's tensors as its
parameters, so an architecture edited to absurd sizes allocates nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn

from envs.common.config import ConfigError
from rllib_ext.deploy import ARTEFACT_FILE, arch_int, check_rebuilt, fit_tensors, load_tensors
from rllib_ext.layers import mask_logits, mlp
from rllib_ext.sizes import MAX_LAYERS, MAX_WIDTH

#: ``weights.architecture.kind`` of the AGV and picker actors.
WORKER_KIND = "warehouse-worker"
#: ``weights.architecture.kind`` of the HSNAC manager's actor.
MANAGER_KIND = "warehouse-manager"
#: The kinds of a ``layout_free`` worker and manager: only the per-target / per-sector scorer.
FREE_WORKER_KIND = "warehouse-worker-layout-free"
FREE_MANAGER_KIND = "warehouse-manager-layout-free"
#: Largest input width, action, worker or sector count an architecture may name: far above any layout
#: :class:`envs.warehouse.core.WarehouseConfig` accepts (its shortest-path tables are capped at 2 GiB),
#: and only ever a shape on the ``meta`` device until the file's tensors have been checked against it.
MAX_DIM = 1 << 24
#: The keys of each kind's architecture.
FIELDS = {
    WORKER_KIND: (
        "kind",
        "obs_dim",
        "hidden",
        "num_actions",
        "distance_bias",
        "action_features",
        "action_scorer_hidden",
    ),  # + "num_slots" (OPTIONAL)
    MANAGER_KIND: (
        "kind",
        "obs_dim",
        "hidden",
        "num_workers",
        "num_sectors",
        "sector_features",
        "action_scorer_hidden",
    ),
    FREE_WORKER_KIND: ("kind", "distance_bias", "action_features", "action_scorer_hidden"),
    FREE_MANAGER_KIND: ("kind", "sector_features", "action_scorer_hidden"),
}


#: Keys a kind's architecture may leave out (written only where they are not the default).
OPTIONAL = {WORKER_KIND: ("num_slots",), MANAGER_KIND: (), FREE_WORKER_KIND: (), FREE_MANAGER_KIND: ()}


def kind_of(module_id: str, layout_free: bool = False) -> str:
    """The architecture kind module ``module_id`` of a warehouse artefact must have."""
    if module_id == "manager":
        return FREE_MANAGER_KIND if layout_free else MANAGER_KIND
    return FREE_WORKER_KIND if layout_free else WORKER_KIND


def kinds_of(module_id: str) -> tuple[str, str]:
    """The kinds module ``module_id`` may have: its full actor's, and its ``layout_free`` one's."""
    return kind_of(module_id), kind_of(module_id, layout_free=True)


def _widths(sequential: nn.Sequential) -> list[int]:
    return [int(m.out_features) for m in sequential if isinstance(m, nn.Linear)]


def _scorer_fields(scorer: nn.Sequential | None) -> tuple[int | None, int | None]:
    if scorer is None:
        return None, None
    return int(scorer[0].in_features), int(scorer[0].out_features)


def architecture(actor: nn.Module, module_id: str) -> dict[str, Any]:
    """The JSON architecture of the inference-only warehouse RLModule ``actor`` serving ``module_id``.

    RuntimeError when the network rebuilt from it would not hold exactly the actor's tensors (checked at
    export, not first at infer)."""
    arch: dict[str, Any]
    if getattr(actor, "layout_free", False):
        if kind_of(module_id) == MANAGER_KIND:
            features, width = _scorer_fields(actor.sector_scorer)
            arch = {"kind": FREE_MANAGER_KIND, "sector_features": features, "action_scorer_hidden": width}
        else:
            features, width = _scorer_fields(actor.action_scorer)
            arch = {
                "kind": FREE_WORKER_KIND,
                "distance_bias": bool(actor.use_distance_bias),
                "action_features": features,
                "action_scorer_hidden": width,
            }
    elif kind_of(module_id) == MANAGER_KIND:
        features, width = _scorer_fields(actor.sector_scorer if actor.use_sector_features else None)
        arch = {
            "kind": MANAGER_KIND,
            "obs_dim": int(actor.trunk[0].in_features),
            "hidden": _widths(actor.trunk),
            "num_workers": int(actor.num_workers),
            "num_sectors": int(actor.num_sectors),
            "sector_features": features,
            "action_scorer_hidden": width,
        }
    else:
        features, width = _scorer_fields(actor.action_scorer if actor.use_action_features else None)
        arch = {
            "kind": WORKER_KIND,
            "obs_dim": int(actor.actor_encoder[0].in_features),
            "hidden": _widths(actor.actor_encoder),
            "num_actions": int(actor.pi.out_features),
            "distance_bias": bool(actor.use_distance_bias),
            "action_features": features,
            "action_scorer_hidden": width,
        }
        if actor.slotted:
            arch["num_slots"] = int(actor.action_space.n)
    with torch.device("meta"):
        rebuilt = build_network(arch, module_id, "architecture")
    check_rebuilt(actor, rebuilt, f"{module_id} network")
    return arch


def _check_keys(arch: Any, kind: str, where: str) -> None:
    """ConfigError unless ``arch`` is a mapping of ``kind`` with exactly that kind's keys."""
    if not isinstance(arch, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {type(arch).__name__}")
    if arch.get("kind") != kind:
        raise ConfigError(f"{where}.kind: {arch.get('kind')!r} is not {kind!r}")
    unknown = sorted(set(arch) - set(FIELDS[kind]) - set(OPTIONAL[kind]))
    if unknown:
        keys = list(FIELDS[kind]) + list(OPTIONAL[kind])
        raise ConfigError(f"{where}.{unknown[0]}: unknown key (a {kind} architecture has {keys})")
    missing = [k for k in FIELDS[kind] if k not in arch]
    if missing:
        raise ConfigError(f"{where}.{missing[0]}: missing")


def _int(arch: Mapping[str, Any], key: str, where: str, maximum: int = MAX_DIM) -> int:
    return arch_int(arch, key, where, 1, maximum)


def _hidden(arch: Mapping[str, Any], where: str) -> list[int]:
    hidden = arch.get("hidden")
    if (
        not isinstance(hidden, list)
        or not 1 <= len(hidden) <= MAX_LAYERS
        or not all(isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= MAX_WIDTH for w in hidden)
    ):
        raise ConfigError(
            f"{where}.hidden: expected a list of 1 to {MAX_LAYERS} widths in [1, {MAX_WIDTH}], got {hidden!r}"
        )
    return hidden


def _scorer(arch: Mapping[str, Any], key: str, where: str) -> nn.Sequential | None:
    """The per-target scorer ``Linear(K, width) -> ReLU -> Linear(width, 1)``, or None when ``key`` is null."""
    if arch.get(key) is None:
        if arch.get("action_scorer_hidden") is not None:
            raise ConfigError(f"{where}.action_scorer_hidden: must be null when {key} is null (no scorer)")
        return None
    k = _int(arch, key, where, MAX_WIDTH)
    width = _int(arch, "action_scorer_hidden", where, MAX_WIDTH)
    return nn.Sequential(nn.Linear(k, width), nn.ReLU(), nn.Linear(width, 1))


class WeightsWorker(nn.Module):
    """An AGV or picker actor built from a ``warehouse-worker`` architecture alone (no RLlib, no TorchScript).

    Every field is checked; a bad one is a ConfigError naming ``where.<field>``."""

    def __init__(self, arch: Mapping[str, Any], where: str = "weights.architecture"):
        super().__init__()
        _check_keys(arch, WORKER_KIND, where)
        obs_dim = _int(arch, "obs_dim", where)
        hidden = _hidden(arch, where)
        self.num_actions = _int(arch, "num_actions", where)
        self.use_distance_bias = arch["distance_bias"]
        if not isinstance(self.use_distance_bias, bool):
            raise ConfigError(f"{where}.distance_bias: expected true or false, got {self.use_distance_bias!r}")
        self.actor_encoder = mlp([obs_dim, *hidden])
        self.pi = nn.Linear(hidden[-1], self.num_actions)
        self.slotted = "num_slots" in arch
        #: the entries' length: the targets (dense), or the slots (legal layout)
        width = ("num_slots", _int(arch, "num_slots", where)) if self.slotted else ("num_actions", self.num_actions)
        if self.slotted:
            self.num_actions = width[1]  # the action count the module's action space must have
            self.num_targets = int(self.pi.out_features)
        if self.use_distance_bias:
            self.distance_weight = nn.Parameter(torch.zeros(()))
            self.wait_weight = nn.Parameter(torch.zeros(()))
        scorer = _scorer(arch, "action_features", where)
        self.use_action_features = scorer is not None
        if scorer is not None:
            self.action_scorer = scorer
        # observation entry -> its shape, each axis with the architecture field that sets it
        self.layout: dict[str, list[tuple[str, int]]] = {"observations": [("obs_dim", obs_dim)]}
        if self.slotted:
            self.layout["targets"] = [width]
        self.layout["action_mask"] = [width]
        if self.use_distance_bias:
            self.layout["distance"] = [width]
        if scorer is not None:
            self.layout["action_features"] = [width, ("action_features", arch["action_features"])]

    def forward(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        h = self.actor_encoder(obs["observations"])
        if self.slotted:  # the ids' range is checked against the artefact (check_layout, check_env_matches)
            idx = obs["targets"].long()
            x = torch.einsum("blh,bh->bl", self.pi.weight[idx], h) + self.pi.bias[idx]
        else:
            x = self.pi(h)
        if self.use_distance_bias:
            d = obs["distance"]
            x = x + self.distance_weight * d + self.wait_weight * (d == 0).to(x.dtype)
        if self.use_action_features:
            x = x + self.action_scorer(obs["action_features"]).squeeze(-1)
        return mask_logits(x, obs["action_mask"])


class WeightsManager(nn.Module):
    """The HSNAC manager's actor built from a ``warehouse-manager`` architecture alone (no RLlib, no TorchScript).

    Every field is checked; a bad one is a ConfigError naming ``where.<field>``."""

    def __init__(self, arch: Mapping[str, Any], where: str = "weights.architecture"):
        super().__init__()
        _check_keys(arch, MANAGER_KIND, where)
        obs_dim = _int(arch, "obs_dim", where)
        hidden = _hidden(arch, where)
        self.num_workers = _int(arch, "num_workers", where)
        self.num_sectors = _int(arch, "num_sectors", where)
        self.num_actions = self.num_sectors
        self.trunk = mlp([obs_dim, *hidden])
        self.pi = nn.Linear(hidden[-1], self.num_workers * self.num_sectors)
        scorer = _scorer(arch, "sector_features", where)
        self.use_sector_features = scorer is not None
        if scorer is not None:
            self.sector_scorer = scorer
        self.layout: dict[str, list[tuple[str, int]]] = {
            "observations": [("obs_dim", obs_dim)],
            "worker": [("num_workers", self.num_workers)],
            "action_mask": [("num_sectors", self.num_sectors)],
        }
        if scorer is not None:
            self.layout["sector_features"] = [
                ("num_sectors", self.num_sectors),
                ("sector_features", arch["sector_features"]),
            ]

    def forward(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        h = self.trunk(obs["observations"])
        worker = obs["worker"].argmax(-1)
        all_heads = self.pi(h).reshape(*h.shape[:-1], self.num_workers, self.num_sectors)
        idx = worker[..., None, None].expand(*worker.shape, 1, self.num_sectors)
        mine = torch.gather(all_heads, -2, idx).squeeze(-2)
        if self.use_sector_features:
            mine = mine + self.sector_scorer(obs["sector_features"]).squeeze(-1)
        return mask_logits(mine, obs["action_mask"])


class WeightsFreeWorker(nn.Module):
    """A ``layout_free`` AGV or picker actor from a ``warehouse-worker-layout-free`` architecture::

        logits = mask([distance_weight * distance + wait_weight * (distance == 0)] + action_scorer(action_features),
                      action_mask)

    over any number ``A`` of targets (the entries' axis 1)."""

    def __init__(self, arch: Mapping[str, Any], where: str = "weights.architecture"):
        super().__init__()
        _check_keys(arch, FREE_WORKER_KIND, where)
        self.num_actions = None  # any
        self.slotted = False
        self.use_distance_bias = arch["distance_bias"]
        if not isinstance(self.use_distance_bias, bool):
            raise ConfigError(f"{where}.distance_bias: expected true or false, got {self.use_distance_bias!r}")
        if self.use_distance_bias:
            self.distance_weight = nn.Parameter(torch.zeros(()))
            self.wait_weight = nn.Parameter(torch.zeros(()))
        scorer = _scorer(arch, "action_features", where)
        if scorer is None:
            raise ConfigError(f"{where}.action_features: a layout-free worker needs its scorer (got null)")
        self.action_scorer = scorer
        targets = ("targets", None)  # any length
        self.layout: dict[str, list[tuple[str, int | None]]] = {"action_mask": [targets]}
        if self.use_distance_bias:
            self.layout["distance"] = [targets]
        self.layout["action_features"] = [targets, ("action_features", arch["action_features"])]

    def forward(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        x = self.action_scorer(obs["action_features"]).squeeze(-1)
        if self.use_distance_bias:
            d = obs["distance"]
            x = x + self.distance_weight * d + self.wait_weight * (d == 0).to(x.dtype)
        return mask_logits(x, obs["action_mask"])


class WeightsFreeManager(nn.Module):
    """A ``layout_free`` manager from a ``warehouse-manager-layout-free`` architecture::

        logits = mask(sector_scorer(sector_features), action_mask)

    over any number ``S`` of sectors (and any number of workers: nothing reads which head it is)."""

    def __init__(self, arch: Mapping[str, Any], where: str = "weights.architecture"):
        super().__init__()
        _check_keys(arch, FREE_MANAGER_KIND, where)
        self.num_actions = None
        scorer = _scorer(arch, "sector_features", where)
        if scorer is None:
            raise ConfigError(f"{where}.sector_features: a layout-free manager needs its scorer (got null)")
        self.sector_scorer = scorer
        sectors = ("sectors", None)
        self.layout: dict[str, list[tuple[str, int | None]]] = {
            "action_mask": [sectors],
            "sector_features": [sectors, ("sector_features", arch["sector_features"])],
        }

    def forward(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        return mask_logits(self.sector_scorer(obs["sector_features"]).squeeze(-1), obs["action_mask"])


Network = WeightsWorker | WeightsManager | WeightsFreeWorker | WeightsFreeManager
BUILDERS: dict[str, Callable[[Mapping[str, Any], str], Network]] = {
    WORKER_KIND: WeightsWorker,
    MANAGER_KIND: WeightsManager,
    FREE_WORKER_KIND: WeightsFreeWorker,
    FREE_MANAGER_KIND: WeightsFreeManager,
}


def build_network(arch: Any, module_id: str, where: str) -> Network:
    """The network of ``arch`` for module ``module_id`` (built on the current default device).

    ConfigError naming ``where.kind`` unless the kind is one that module may have."""
    kinds = kinds_of(module_id)
    got = arch.get("kind") if isinstance(arch, Mapping) else None
    if got not in kinds:
        known = sorted(FIELDS)
        detail = f"the {module_id!r} module needs one of {list(kinds)}" if got in known else f"known kinds: {known}"
        raise ConfigError(f"{where}.kind: {got!r} is not a warehouse architecture for this module ({detail})")
    return BUILDERS[got](arch, where)


def _space_shapes(spec: Mapping[str, Any], where: str) -> tuple[dict[str, tuple[int, ...]], int]:
    """``{entry: shape}`` of a module's ``observation_space`` in ``policy.json`` and its action count."""
    obs = spec.get("observation_space")
    act = spec.get("action_space")
    entries = obs.get("spaces") if isinstance(obs, Mapping) else None
    n = act.get("n") if isinstance(act, Mapping) else None
    if not isinstance(entries, Mapping) or isinstance(n, bool) or not isinstance(n, int):
        raise ConfigError(f"{where}: malformed observation_space / action_space (expected a Dict and a Discrete)")
    shapes = {}
    for name, entry in entries.items():
        shape = entry.get("shape") if isinstance(entry, Mapping) else None
        if not isinstance(shape, list) or not all(isinstance(s, int) for s in shape):
            raise ConfigError(f"{where}: observation_space.spaces[{name!r}].shape: malformed ({shape!r})")
        shapes[name] = tuple(shape)
    return shapes, n


def check_layout(network: Network, spec: Mapping[str, Any], where: str) -> None:
    """ConfigError naming the architecture field that does not fit the module's observation or action space
    (``where``: the module in ``policy.json``), or an observation entry the trained actor read but the
    architecture leaves out."""
    shapes, n = _space_shapes(spec, where)
    inputs = spec.get("inputs")
    for name, axes in network.layout.items():
        # what the TorchScript program reads, and what infer checks against the simulator's spaces
        if not isinstance(inputs, list) or name not in inputs:
            raise ConfigError(f"{where}.inputs: {inputs!r} lacks {name!r}, which the architecture reads")
        if name not in shapes:
            raise ConfigError(f"{where}.weights.architecture: reads {name!r}, which the module's observations lack")
        if len(shapes[name]) != len(axes):
            raise ConfigError(
                f"{where}.weights.architecture: {name!r} has shape {list(shapes[name])} in the module's observations"
            )
        for (field, value), have in zip(axes, shapes[name]):
            if value is not None and value != have:  # None: a layout-free axis, any length
                raise ConfigError(
                    f"{where}.weights.architecture.{field}: {value}, but the module's observation {name!r} "
                    f"has shape {list(shapes[name])}"
                )
    if isinstance(network, WeightsWorker) and network.slotted:
        high = spec["observation_space"]["spaces"]["targets"].get("high")
        if high is None or int(high) + 1 != network.num_targets:
            raise ConfigError(
                f"{where}.weights.architecture.num_actions: {network.num_targets}, but the module's 'targets' "
                f"name location ids up to {high}"
            )
    if network.num_actions is not None and network.num_actions != n:
        field = "num_sectors" if isinstance(network, WeightsManager) else "num_actions"
        raise ConfigError(
            f"{where}.weights.architecture.{field}: {network.num_actions}, but the module has {n} actions"
        )
    # the trained actor scores the per-target features whenever its observations hold them
    for name in ("action_features", "sector_features"):
        if name in shapes and name not in network.layout:
            raise ConfigError(
                f"{where}.weights.architecture: the module's observations hold {name!r}, which the trained "
                f"actor scores, but the architecture has no scorer for them"
            )


class WeightsModule:
    """One warehouse module for ``--weights-only``: ``program(*inputs) -> logits`` over the observation
    entries named in ``inputs`` (the interface :class:`rllib_ext.warehouse.deploy.ExportedWarehousePolicy`
    uses of :class:`rllib_ext.deploy.ExportedModule`)."""

    def __init__(self, out_dir: str | Path, module_id: str, spec: Mapping[str, Any]):
        module = f"{Path(out_dir) / ARTEFACT_FILE}: modules[{module_id!r}]"
        where = f"{module}.weights"
        weights = spec.get("weights")
        if not isinstance(weights, dict) or not isinstance(weights.get("architecture"), dict):
            raise ConfigError(f"{where}: missing (this artefact has no plain-tensor weights)")
        self.module_id = module_id
        with torch.device("meta"):  # shapes only: nothing is allocated before the tensors are checked
            network = build_network(weights["architecture"], module_id, f"{where}.architecture")
        check_layout(network, spec, module)
        tensors = load_tensors(out_dir, weights, where)
        state = fit_tensors(tensors, network.state_dict(), where)
        network.load_state_dict(state, strict=True, assign=True)
        network.requires_grad_(False)
        self.network = network.eval()
        #: the observation entries the network reads, in a fixed order
        self.inputs = list(network.layout)

    def program(self, *inputs: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return self.network(dict(zip(self.inputs, inputs)))
