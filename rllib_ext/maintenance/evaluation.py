"""Evaluate a trained maintenance policy beside the heuristics on the same episode seeds.

The actor is loaded from a checkpoint as a bare RLModule (no Algorithm, no
EnvRunners) and driven with each agent's local observation only: the batch
handed to it holds ``obs`` (and, for the communicating actor, the
neighbours' rows through ``state``), in the per-agent layout of
:func:`envs.maintenance.views.stacked_observations`.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from ray.rllib.core.columns import Columns

from envs.common.config import ConfigError
from envs.common.stats import episode_seeds, summarise
from envs.maintenance import HEURISTICS, MaintenanceCore, run_baseline, stacked_observations
from envs.maintenance.evaluation import run_episode
from envs.maintenance.plot import plot_trace
from rllib_ext.checkpoints import load_module


class ModulePolicy:
    """Maintenance policy ``core -> actions`` from a shared-parameter actor RLModule."""

    def __init__(self, module, explore: bool = False, seed: int = 0):
        self.module = module
        self.explore = explore
        self.use_lstm = bool(getattr(module, "use_lstm", False))
        self.comm = getattr(module, "actor_type", "local") == "comm"
        self.graph = getattr(module, "actor_type", "local") == "graph"
        self._edges: torch.Tensor | None = None
        self.generator = torch.Generator().manual_seed(seed)
        self._state = None

    def __call__(self, core: MaintenanceCore) -> np.ndarray:
        obs = torch.from_numpy(np.array(core.obs, dtype=np.float32))
        layout = stacked_observations(obs, torch.broadcast_to)
        if not self.comm:  # a local actor is handed its own row only
            layout = {"obs": layout["obs"]}
        n = layout["obs"].shape[0]
        batch: dict[str, Any] = {}
        if self.graph:  # the whole network as one joint row, with this network's (static) graph
            if core.t == 0 or self._edges is None:
                self._edges = torch.from_numpy(np.array(core.edge_index, dtype=np.int64))
            batch[Columns.OBS] = {"obs": obs.unsqueeze(0), "edge_index": self._edges, "_joint": True}
        elif self.use_lstm:
            if core.t == 0 or self._state is None:
                init = self.module.agent_initial_state()
                self._state = {k: torch.from_numpy(v).unsqueeze(0).repeat(n, 1, 1) for k, v in init.items()}
            batch[Columns.OBS] = {k: v.unsqueeze(1) for k, v in layout.items()}  # a time axis of length 1
            batch[Columns.STATE_IN] = self._state
        else:
            batch[Columns.OBS] = layout
        with torch.no_grad():
            out = self.module.forward_inference(batch)
        logits = out[Columns.ACTION_DIST_INPUTS].reshape(n, -1)
        if self.use_lstm:
            self._state = out[Columns.STATE_OUT]
        if self.explore:
            actions = torch.multinomial(torch.softmax(logits, -1), 1, generator=self.generator).squeeze(-1)
        else:
            actions = logits.argmax(-1)
        return actions.numpy().astype(np.int64)


NETWORK_FIELDS = ("topology", "num_assets", "dependencies", "network_edges")


def check_runs_on(module, trained, env_config) -> None:
    """ConfigError (naming ``--env``) unless the checkpoint's actor can act on ``env_config``'s network.

    The rule of the exported artefact (:func:`rllib_ext.maintenance.deploy.transferable_module`): on
    another network only a parameter-shared local or graph actor trained without the asset id; the attention actor's neighbour lists are the trained network's (the ``graph`` actor is
    handed each network's own graph). The observation width must match in every case.
    """
    from rllib_ext.maintenance.modules import MaintenanceActorCritic

    same_network = all(getattr(trained, f) == getattr(env_config, f) for f in NETWORK_FIELDS)
    if not same_network:
        why = None
        if not isinstance(module, MaintenanceActorCritic):
            why = f"it is a {type(module).__name__} (one module over the whole network), not a per-agent actor"
        elif getattr(module, "actor_type", "local") == "comm":
            why = f"its {module.actor_type!r} actor attends over the trained network's neighbours"
        elif trained.include_asset_id:
            why = "it was trained with env.config.include_asset_id: true (its observation holds a one-hot asset id)"
        if why:
            raise ConfigError(f"--env: the policy cannot run on another network than the one it trained on: {why}")
    want = int(module.actor_encoder[0].in_features) if hasattr(module, "actor_encoder") else None
    have = MaintenanceCore(env_config).obs_dim
    if want is not None and have != want:
        raise ConfigError(
            f"--env: observations have {have} features, the policy expects {want} "
            f"(check include_asset_id and the sensor settings)"
        )


def plot_learned_beside_heuristic(
    module,
    config,
    seed: int,
    path: str | Path,
    asset: int = 0,
    explore: bool = False,
    heuristic: str = "preventive",
    label: str = "learned",
) -> Path:
    """One episode (reset ``seed``) of the learned policy above the same episode seed under ``heuristic``.

    Each panel is :func:`envs.maintenance.plot.plot_trace` of asset ``asset``:
    true component condition (RUL / nominal), its maintenance requests (served
    filled, unserved hollow) and the steps it was unusable; the two are
    stacked into one PNG at ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if heuristic not in HEURISTICS:
        raise ValueError(f"heuristic {heuristic!r} is not one of {sorted(HEURISTICS)}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    panels = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, policy in (
            (label, ModulePolicy(module, explore=explore, seed=seed)),
            (heuristic, HEURISTICS[heuristic]),
        ):
            recorder = run_episode(MaintenanceCore(config), policy, seed, trace=True)
            m = recorder.metrics()
            title = (
                f"{name}, asset {asset}, seed {seed}: availability {m['availability']:.3f}, "
                f"{m['maintenance_frequency']:.2f} requests/step"
            )
            panels.append(plt.imread(plot_trace(recorder, asset, Path(tmp, f"{len(panels)}.png"), title)))
    plt.imsave(path, np.concatenate(panels, axis=0))
    return path


def evaluate_maintenance(
    checkpoint,
    experiment,
    episodes: int,
    seed: int,
    explore: bool = False,
    progress=None,
    heuristics: tuple[str, ...] = ("corrective", "preventive"),
    plot: str | Path | None = None,
    plot_asset: int = 0,
    env_config=None,
) -> dict[str, Any]:
    """Metrics of the checkpoint's policy and of the heuristics over the same ``episodes`` seeds.

    ``plot``: also draw the first evaluation episode of the policy beside the
    preventive heuristic (:func:`plot_learned_beside_heuristic`, asset
    ``plot_asset``) to that PNG; its path is returned as ``plot_png``.
    ``env_config`` (``--env``): run on that network instead (:func:`check_runs_on`).
    """
    module = load_module(checkpoint)
    config = experiment.env.config
    from rllib_ext.maintenance.deploy import require_one_network

    require_one_network(env_config or config, "evaluate", "--env ENV_CONFIG")
    if env_config is not None:
        check_runs_on(module, config, env_config)
        config = env_config
    if plot is not None and not 0 <= plot_asset < config.num_assets:
        raise ConfigError(f"--plot-asset: {plot_asset} is not an asset (0..{config.num_assets - 1})")
    seeds = episode_seeds(seed, episodes)
    policy = ModulePolicy(module, explore=explore, seed=seed)
    core = MaintenanceCore(config)
    per_episode = []
    for i, s in enumerate(seeds):
        per_episode.append(run_episode(core, policy, s).metrics())
        if progress:
            progress(i + 1, len(seeds))
    result = {
        "policy": "learned" + ("-sampled" if explore else "-greedy"),
        "episodes": episodes,
        "seed": seed,
        "checkpoint": str(checkpoint),
        "num_assets": config.num_assets,
        "trained_num_assets": experiment.env.config.layout_network().num_assets,  # a family: its largest
        "metrics": summarise(per_episode),
        "baselines": {name: summarise(run_baseline(config, name, seeds)) for name in heuristics},
    }
    if plot is not None:
        label = result["policy"]
        result["plot_png"] = str(
            plot_learned_beside_heuristic(module, config, seeds[0], plot, plot_asset, explore=explore, label=label)
        )
    return result
