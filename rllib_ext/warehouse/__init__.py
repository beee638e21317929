"""The warehouse wing (thesis 4): HSNAC (a manager over masked workers) and SNAC on ``envs.warehouse``.

=================  ==========================================================
``config``         the ``model`` section (pure dataclass)
``env``            the RLlib ``MultiAgentEnv``: a thin adapter over the numpy view
                   :class:`envs.warehouse.hierarchy.WarehouseHierarchy` (decision points, masks, features)
``modules``        worker and manager actor-critics with action masking
``builder``        the AlgorithmConfig (A2C / PPO learners of :mod:`rllib_ext.learners`)
``callbacks``      Table 4.1 metrics per iteration
``evaluation``     ``coopmarl evaluate``: the learned policy beside FM and PDM, similarity heatmaps
``export``         the actor-only TorchScript / ONNX artefact (manager, agv, picker) + plain tensors
``weights``        the Ray-free rebuild of those actors from plain tensors (``coopmarl infer --weights-only``)
``deploy``         the Ray-free ``coopmarl infer`` of that artefact in the numpy view
``plots``          the heuristics drawn by ``coopmarl plot``
=================  ==========================================================

Importing this package imports neither ray nor torch.
"""

from rllib_ext.domains import Capabilities, Domain
from rllib_ext.training import ENV_RUNNER_RESULT_KEYS, GENERIC_ALGORITHM_CLASSES, GENERIC_ALGORITHMS
from rllib_ext.warehouse.config import WarehouseModelSection

DOMAIN = Domain(
    name="warehouse",
    envs=("warehouse",),
    algorithms=GENERIC_ALGORITHMS,
    algorithm_classes=GENERIC_ALGORITHM_CLASSES,
    model_section=WarehouseModelSection,
    build="rllib_ext.warehouse.builder:build_warehouse_config",
    evaluate="rllib_ext.warehouse.evaluation:evaluate_warehouse",
    export="rllib_ext.warehouse.export:export",
    infer="rllib_ext.warehouse.deploy:infer",
    plot_heuristics="rllib_ext.warehouse.plots:plot_heuristics",
    vector_runner="rllib_ext.ma_vector_runner:MultiAgentVectorEnvRunner",
    plot_panels=(
        ("env_runners/picker_pick_rate", "picker pick rate (order-lines / h)", "picker_pick_rate"),
        ("env_runners/agv_pick_rate", "AGV pick rate (order-lines / h)", "agv_pick_rate"),
        ("env_runners/episode_return_mean", "episode return", "episode_return"),
    ),
    summary_metrics=(
        "env_runners/episode_return_mean",
        "env_runners/num_env_steps_sampled_lifetime",
        "env_runners/picker_pick_rate",
        "env_runners/agv_pick_rate",
    ),
    metric_keys=ENV_RUNNER_RESULT_KEYS
    + tuple(
        f"env_runners/{k}"
        for k in (
            "agv_pick_rate",
            "picker_pick_rate",
            "agv_distance_m",
            "picker_distance_m",
            "agv_idle_s",
            "picker_idle_s",
            "episode_time_s",
            "orders_delivered",
            "completed",
            "warehouse_steps",
            "sector_fallbacks",
            "warehouse_steps_sampled",
        )
    ),
    capabilities=Capabilities(exportable=True),
)
