"""The Table 4.1 metrics of every finished warehouse episode, reported per iteration as ``env_runners/<metric>``."""

from __future__ import annotations

from ray.rllib.callbacks.callbacks import RLlibCallback

from rllib_ext.warehouse.env import EPISODE_METRICS


class WarehouseMetrics(RLlibCallback):
    """Logs the Table 4.1 metrics (and warehouse steps) of every finished episode."""

    def on_episode_end(self, *, episode, metrics_logger=None, **kwargs) -> None:
        if metrics_logger is None:
            return
        infos = episode.get_infos(-1)
        info = infos.get("agv_0") if isinstance(infos, dict) else None
        if not info:
            return
        for name in EPISODE_METRICS:
            if name in info:
                metrics_logger.log_value(name, float(info[name]), reduce="mean")
        if "warehouse_steps" in info:
            metrics_logger.log_value("warehouse_steps_sampled", float(info["warehouse_steps"]), reduce="sum")
