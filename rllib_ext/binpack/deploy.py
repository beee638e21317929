"""Run an exported bin-packing policy without Ray (``coopmarl infer``; :mod:`rllib_ext.deploy` is the loader).

Two modes (``policy.json``'s ``action_selection.mode`` is the default,
``coopmarl infer --mode NAME`` or ``infer(..., mode=NAME)`` picks one):

``search``   the network-guided search ``coopmarl evaluate`` runs, with the
             evaluation settings and Ranked-Reward buffer stored at export:
             on the same seeds it reproduces ``evaluate``'s ``metrics``
             exactly (same code, :mod:`rllib_ext.binpack.policy`; the traced
             program computes bit-identical logits and values);
``network``  the network alone, argmax of the masked logits (``evaluate``'s
             ``policy_head``).

``weights_only`` (``coopmarl infer --weights-only``): the network is rebuilt
from its plain tensors and JSON architecture (:mod:`rllib_ext.binpack.weights`)
instead of loading the TorchScript program; the same games, no code from the
artefact runs.

Imports only the standard library, numpy, torch, ``envs``, :mod:`rllib_ext.deploy`
and this wing's Ray-free modules.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from envs.binpack import BinPackConfig
from envs.common.config import ConfigError, from_mapping
from envs.common.stats import episode_seeds, summarise
from rllib_ext.binpack.policy import MODES, EvaluationSearch, greedy_actions, network_games, search_games
from rllib_ext.binpack.weights import load_network
from rllib_ext.deploy import ARTEFACT_FILE, ExportedModule, read_metadata

MODULE_ID = "default_policy"
#: Fields of the simulator config that fix the observation ``[N + 1, C', D']`` and the ``N * D'`` actions.
LAYOUT_FIELDS = ("num_items", "bin_height", "bin_width")


class ExportedPolicyValue:
    """The exported network as a callable ``(observations, action_mask) -> (logits, value)`` (torch tensors).

    ``program``: the TorchScript program, or with ``weights_only`` the network rebuilt from the
    plain tensors (:func:`rllib_ext.binpack.weights.load_network`); ``loaded_from`` says which."""

    def __init__(self, out_dir: str | Path, meta: dict[str, Any] | None = None, weights_only: bool = False):
        self.out_dir = Path(out_dir)
        self.meta = read_metadata(self.out_dir) if meta is None else meta
        spec = self.meta.get("modules", {}).get(MODULE_ID)
        if not isinstance(spec, dict):
            raise ConfigError(f"{self.out_dir / ARTEFACT_FILE}: no module {MODULE_ID!r} in modules")
        if spec.get("inputs") != ["observations", "action_mask"] or spec.get("outputs") != ["logits", "value"]:
            raise ConfigError(
                f"{self.out_dir / ARTEFACT_FILE}: modules.{MODULE_ID} is not a policy-value network "
                f"(inputs {spec.get('inputs')}, outputs {spec.get('outputs')})"
            )
        self.loaded_from = "weights" if weights_only else "torchscript"
        self.program: Any
        if weights_only:
            self.program = load_network(self.out_dir, spec, MODULE_ID, self.meta["env"]["config"])
        else:
            self.program = ExportedModule(self.out_dir, MODULE_ID, spec).program

    def __call__(self, observations: torch.Tensor, action_mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.program(observations, action_mask)

    def actions(self, observations: np.ndarray, action_mask: np.ndarray) -> np.ndarray:
        """``[B]`` greedy actions of the network alone (argmax of the masked logits)."""
        return greedy_actions(
            self, np.asarray(observations, dtype=np.float32), np.asarray(action_mask, dtype=np.float32)
        )


def check_env_matches(meta: dict[str, Any], env_config: BinPackConfig) -> None:
    """ConfigError naming the field when ``env_config`` changes the observation or action layout."""
    exported = meta["env"]["config"]
    for name in LAYOUT_FIELDS:
        if getattr(env_config, name) != exported.get(name):
            raise ConfigError(
                f"env.config.{name}: {getattr(env_config, name)} but the policy was exported for "
                f"{exported.get(name)} (it fixes the observation [num_items + 1, bin_height, "
                f"bin_width] and the num_items * bin_width actions)"
            )


def infer(
    meta: dict[str, Any],
    out_dir: Path,
    env_config,
    episodes: int,
    seed: int,
    progress=None,
    mode: str | None = None,
    weights_only: bool = False,
) -> dict[str, Any]:
    """The ``infer`` hook: play ``episodes`` seeded instances with the artefact (no Ray; with
    ``weights_only`` no TorchScript either)."""
    where = Path(out_dir) / ARTEFACT_FILE
    selection = meta.get("action_selection")
    if not isinstance(selection, dict):
        raise ConfigError(f"{where}: action_selection is missing (re-export with this coopmarl)")
    mode = mode if mode is not None else selection.get("mode")
    if mode not in MODES:
        raise ConfigError(f"{where}: action_selection.mode: {mode!r} is not one of {list(MODES)}")
    net = ExportedPolicyValue(out_dir, meta, weights_only=weights_only)
    if env_config is None:
        env_config = from_mapping(BinPackConfig, meta["env"]["config"], prefix="env.config")
    check_env_matches(meta, env_config)
    seeds = episode_seeds(seed, episodes)
    if mode == "search":
        search = EvaluationSearch.from_json(selection.get("search"), f"{where}: action_selection.search")
        cores = search_games(net, search, env_config, seeds, greedy=True, seed=seed, progress=progress)
        label = f"exported-alphazero-{search.num_simulations}sims-greedy"
    else:
        cores = network_games(net, env_config, seeds, progress=progress)
        label = "exported-policy-head"
    return {
        "policy": label,
        "mode": mode,
        "loaded_from": net.loaded_from,
        "episodes": episodes,
        "seed": seed,
        "artefact": str(Path(out_dir)),
        "metrics": summarise([core.metrics() for core in cores]),
    }
