"""Callbacks that report domain metrics per training iteration (Tune metrics and TensorBoard)."""

from __future__ import annotations

from ray.rllib.callbacks.callbacks import RLlibCallback

#: Episode metrics the maintenance env puts in its last info; reported as
#: ``env_runners/<name>`` (mean over the iteration's episodes).
MAINTENANCE_METRICS = ("availability", "maintenance_frequency", "completed_operations")


class MaintenanceMetrics(RLlibCallback):
    """Logs network availability and maintenance frequency of every finished episode."""

    def on_episode_end(self, *, episode, metrics_logger=None, **kwargs) -> None:
        if metrics_logger is None:
            return
        infos = episode.get_infos(-1)
        if not isinstance(infos, dict):
            return
        # multi-agent view: {agent: info}, metrics on asset_0; joint view: the info itself
        info = infos if "availability" in infos else infos.get("asset_0")
        if not info:
            return
        for name in MAINTENANCE_METRICS:
            if name in info:
                metrics_logger.log_value(name, float(info[name]), reduce="mean")
