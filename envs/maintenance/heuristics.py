"""Maintenance heuristics of thesis 3.3.6, acting on the simulator's true state.

* ``corrective``: replace whatever has failed (both components: the joint
  replacement, action 4).
* ``preventive``: a distributed oracle. Each asset reads its components' true
  RUL and requests replacement of every component whose RUL is below
  ``threshold`` (default 20), failed ones included.

Both are vectorised over assets: a policy maps a :class:`MaintenanceCore` to an
``[N]`` action array.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from envs.maintenance.core import REPLACE_ACTION, MaintenanceCore

Policy = Callable[[MaintenanceCore], np.ndarray]

PREVENTIVE_THRESHOLD = 20.0


def corrective(core: MaintenanceCore) -> np.ndarray:
    """Replace failed components."""
    f = core.failed
    return REPLACE_ACTION[f[:, 0].astype(np.int64), f[:, 1].astype(np.int64)]


def preventive(core: MaintenanceCore, threshold: float = PREVENTIVE_THRESHOLD) -> np.ndarray:
    """Replace components whose true RUL is below ``threshold``."""
    low = core.rul < threshold
    return REPLACE_ACTION[low[:, 0].astype(np.int64), low[:, 1].astype(np.int64)]


def do_nothing(core: MaintenanceCore) -> np.ndarray:
    """Never maintain (a floor for comparisons)."""
    return np.zeros(core.num_assets, dtype=np.int64)


def random_policy(core: MaintenanceCore) -> np.ndarray:
    """Uniformly random actions, drawn from the env's own generator."""
    return core.rng.integers(0, 7, size=core.num_assets)


HEURISTICS: dict[str, Policy] = {
    "corrective": corrective,
    "preventive": preventive,
    "do_nothing": do_nothing,
    "random": random_policy,
}
