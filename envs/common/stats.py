"""Episode seeds and metric summaries shared by baselines, evaluation and inference.

Every command that compares policies (``baseline``, ``evaluate``, ``infer``)
draws its episode seeds from :func:`episode_seeds`, so a heuristic and a
learned policy evaluated with the same ``--seed`` and ``--episodes`` see the
same episodes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np


def episode_seeds(seed: int, episodes: int) -> list[int]:
    """Deterministic, well-separated reset seeds for ``episodes`` episodes of run ``seed``."""
    if episodes < 0:
        raise ValueError(f"episodes: {episodes!r} must be >= 0")
    states = np.random.SeedSequence(int(seed)).generate_state(max(episodes, 1), dtype=np.uint32)
    return [int(s) for s in states[:episodes]]


def summarise(per_episode: Sequence[Mapping[str, float]]) -> dict[str, dict[str, float]]:
    """``{metric: {"mean", "std", "n"}}`` over episodes (population std, as numpy's default)."""
    if not per_episode:
        return {}
    names = list(per_episode[0])
    out = {}
    for name in names:
        values = np.asarray([float(ep[name]) for ep in per_episode], dtype=np.float64)
        out[name] = {"mean": float(values.mean()), "std": float(values.std()), "n": int(values.size)}
    return out
