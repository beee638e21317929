"""The warehouse variant of the ``model`` section (HSNAC / SNAC, thesis 4.5.2).

Registered with :func:`rllib_ext.training.register_model_section` for
``env.name: warehouse``, so a warehouse experiment's ``model`` section maps
onto :class:`WarehouseModelSection` (and the maintenance one onto
``ModelSection``). Pure dataclass: importing it loads neither Ray nor torch.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, Literal

from envs.common.config import from_mapping, require
from envs.warehouse.hierarchy import HierarchyConfig
from rllib_ext.sizes import require_width, require_widths


@dataclass(frozen=True)
class WarehouseModelSection:
    """The ``model`` section of a warehouse experiment: hierarchy, networks and masking."""

    hierarchy: Literal["hsnac", "snac"] = "hsnac"
    """``hsnac``: a manager assigns each worker that needs a target a sector, then the
    worker picks a target inside it (thesis 4.5.2). ``snac``: the same worker networks
    with no manager, choosing over the whole warehouse."""
    manager_hidden: tuple[int, ...] = (128, 128, 128)
    """Widths of the manager's shared FC trunk (thesis: 3 x 128, ReLU)."""
    worker_hidden: tuple[int, ...] = (64, 64)
    """Widths of a worker actor's FC layers (thesis: 2 x 64, ReLU); one network per worker type."""
    critic_hidden: tuple[int, ...] = (64, 64)
    """Widths of a worker critic's FC layers (thesis: 2 x 64, a separate network)."""
    mask_manager: bool = True
    """The manager may only assign a worker a sector that holds at least one of the
    worker's legal targets (its own location always counts). Off: any sector, and the
    worker falls back to its whole-warehouse mask when the sector holds no legal target."""
    manager_reward: Literal["sum", "worker"] = "sum"
    """Reward of the manager's head for worker ``i``: the sum of all workers' rewards
    (``sum``, the default of the issue) or worker ``i``'s own reward (``worker``)."""
    distance_bias: bool = True
    """Add ``w_d * distance(here, target) + w_w * [target == here]`` to each worker's
    logits, with learnable scalars ``w_d, w_w`` (ours, not the thesis's: gives the
    MLP a per-action feature it otherwise has to learn per output unit)."""
    action_features: bool = False
    """Give each worker per-target features (distance, waiting at an open line, requests by AGVs,
    meeting time, other workers heading there; :meth:`envs.warehouse.features.WarehouseFeatures.action_features`)
    and add a small shared scorer of them to its logits (ours, not the thesis's)."""
    smdp_discount: bool = False
    """Discount ``gamma ** k`` per decision lasting ``k`` warehouse steps (semi-MDP GAE,
    :mod:`rllib_ext.smdp`; ``algorithm.gamma`` is then per 5 s step). Off: one ``gamma`` per
    decision, whatever its length. Adds an ``elapsed`` entry (warehouse steps since the agent's
    previous observation) to every observation."""
    reward_offset: float = 0.0
    """Added to every worker's reward in every warehouse step (ours; 0 = thesis eq. 4.3-4.4).
    ``0.05`` cancels the step penalty, leaving only the pick and delivery rewards: with a
    per-step discount the agents still gain by picking sooner, while a critic that starts
    at 0 no longer makes long walks look worse than waiting (docs/results/warehouse.md)."""
    target_layout: Literal["dense", "legal"] = "dense"
    """How a worker sees its targets (:class:`envs.warehouse.hierarchy.HierarchyConfig`). ``dense``: one
    entry per location (1,284 for an AGV, 1,276 for a picker at the thesis preset). ``legal``: one slot per legal target (a few dozen),
    with their location ids in a ``targets`` entry; the worker networks and their parameters are the
    same (the policy head's row of each slot's target is gathered), so a worker gives every legal target
    the probability the dense layout gives it, while the worker rows of the batches are ~40-100x smaller."""
    action_scorer_hidden: int = 32
    """Width of the hidden layer of that per-target scorer."""
    distance_scale_m: float = 0.0
    """What the observations' distances are divided by (:class:`envs.warehouse.hierarchy.HierarchyConfig`):
    ``0``, the layout's largest shortest path; or a fixed length in metres, the same on every layout (for a
    ``layout_free`` policy meant to run on other warehouses)."""
    layout_free: bool = False
    """The actors read no layout-sized input (ours, issue 19): a worker's logits are its per-target
    scorer of ``action_features`` (plus the distance bias), the manager's its per-sector scorer of
    ``sector_features``; the FC trunks over ``observations`` (whose width is set by the numbers of
    workers, AGVs and order lines) feed the critics only. The exported policy then runs on any layout,
    number of workers or sectors (``coopmarl infer ARTEFACT OTHER.yaml``). Requires ``action_features``."""
    distance_bias_init: float = 0.0
    """Initial ``w_d`` (per normalised distance; 0 = the thesis's network at initialisation)."""
    wait_bias_init: float = 0.0
    """Initial ``w_w`` (the logit bonus of waiting in place)."""

    def __post_init__(self) -> None:
        for name in ("manager_hidden", "worker_hidden", "critic_hidden"):
            value = getattr(self, name)
            require_widths(name, value)
        hierarchy_config(self)  # the env half is validated where it is used (errors name the field)
        require_width("action_scorer_hidden", self.action_scorer_hidden)
        require(isinstance(self.layout_free, bool), "layout_free", self.layout_free, "must be true or false")
        require(
            not self.layout_free or self.action_features,
            "layout_free",
            self.layout_free,
            "requires action_features: true (the per-target and per-sector features are all its actors read)",
        )
        for name in ("distance_bias_init", "wait_bias_init"):
            value = getattr(self, name)
            require(abs(value) < 1e3, name, value, "must be a finite number of magnitude < 1000")

    @classmethod
    def from_model_config(cls, model_config: Mapping[str, Any] | None) -> "WarehouseModelSection":
        """The section back from an RLModule's ``model_config``.

        The builder passes :func:`envs.common.config.to_mapping` of the section
        (plus extras such as the manager's ``num_workers``); RLlib may merge its
        own keys in. Keys that are fields of this section are parsed strictly
        (types checked, errors name ``model.<key>``); other keys are ignored;
        missing fields take the section's defaults (checkpoints written before
        the section was passed whole carry only the network keys).
        """
        names = {f.name for f in fields(cls)}
        return from_mapping(cls, {k: v for k, v in (model_config or {}).items() if k in names}, prefix="model")


def model_section(experiment) -> WarehouseModelSection:
    """The experiment's ``model`` section (the defaults when it has none)."""
    model = experiment.sections.get("model")
    return model if isinstance(model, WarehouseModelSection) else WarehouseModelSection()


def hierarchy_config(model: WarehouseModelSection) -> HierarchyConfig:
    """The env half of the section: how :class:`envs.warehouse.hierarchy.WarehouseHierarchy` cuts decisions."""
    return HierarchyConfig(**{f.name: getattr(model, f.name) for f in fields(HierarchyConfig)})
