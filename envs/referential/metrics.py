"""Protocol metrics of the referential game, pure numpy (thesis 5.3).

All functions take plain integer arrays of samples: ``messages[k]`` is the
message sent in game ``k`` and ``labels[k]`` the speaker's label D (the
concept the message should name). Probabilities are the empirical
frequencies of the batch; entropies are in nats (natural log), with
``0 log 0 = 0``.

* ``effective_cardinality``: c(B) = sum_m 1[m in B], the number of distinct
  messages used on batch B (thesis eq. 5.5).
* ``message_entropy``: H(M).
* ``conditional_message_entropy``: H(M|D) = sum_d p(d) H(M | D = d).
* ``conditional_label_entropy``: H(D|M) = sum_m p(m) H(D | M = m).
* ``mutual_information``: I(M; D) = H(M) - H(M|D).
* ``accuracy``: fraction of games whose listener action equals the target.
"""

from __future__ import annotations

import numpy as np


def _ints(x: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(x)
    if a.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array of samples, got shape {a.shape}")
    if a.size and not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"{name}: expected integer ids, got dtype {a.dtype}")
    if a.size and a.min() < 0:
        raise ValueError(f"{name}: ids must be >= 0, got {int(a.min())}")
    return a.astype(np.int64, copy=False)


def _pair(messages: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m, d = _ints(messages, "messages"), _ints(labels, "labels")
    if m.shape != d.shape:
        raise ValueError(f"messages and labels: shapes differ ({m.shape} vs {d.shape})")
    if m.size == 0:
        raise ValueError("messages: the batch is empty")
    return m, d


def _entropy_of_counts(counts: np.ndarray, axis: int | None = None) -> np.ndarray:
    """Entropy (nats) of the distribution(s) proportional to ``counts`` along ``axis``."""
    counts = np.asarray(counts, dtype=np.float64)
    total = counts.sum(axis=axis, keepdims=True)
    p = np.divide(counts, total, out=np.zeros_like(counts), where=total > 0)
    logp = np.log(p, out=np.zeros_like(p), where=p > 0)
    return -(p * logp).sum(axis=axis)


def joint_counts(messages: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """``[max message + 1, max label + 1]`` contingency table of the samples."""
    m, d = _pair(messages, labels)
    n_m, n_d = int(m.max()) + 1, int(d.max()) + 1
    return np.bincount(m * n_d + d, minlength=n_m * n_d).reshape(n_m, n_d)


def effective_cardinality(messages: np.ndarray) -> int:
    """c(B): the number of distinct messages in the batch (eq. 5.5)."""
    m = _ints(messages, "messages")
    return int(np.unique(m).size)


def message_counts(messages: np.ndarray, num_messages: int) -> np.ndarray:
    """How often each of the ``num_messages`` messages was sent (``[num_messages]``)."""
    m = _ints(messages, "messages")
    if m.size and m.max() >= num_messages:
        raise ValueError(f"messages: id {int(m.max())} >= num_messages {num_messages}")
    return np.bincount(m, minlength=num_messages)


def message_entropy(messages: np.ndarray) -> float:
    """H(M) of the batch's empirical message distribution, in nats."""
    m = _ints(messages, "messages")
    if m.size == 0:
        raise ValueError("messages: the batch is empty")
    return float(_entropy_of_counts(np.bincount(m)))


def conditional_message_entropy(messages: np.ndarray, labels: np.ndarray) -> float:
    """H(M|D): expected entropy of the message given the speaker's label."""
    table = joint_counts(messages, labels)  # [M, D]
    p_d = table.sum(axis=0) / table.sum()
    return float((p_d * _entropy_of_counts(table, axis=0)).sum())


def conditional_label_entropy(messages: np.ndarray, labels: np.ndarray) -> float:
    """H(D|M): expected entropy of the speaker's label given the message."""
    table = joint_counts(messages, labels)
    p_m = table.sum(axis=1) / table.sum()
    return float((p_m * _entropy_of_counts(table, axis=1)).sum())


def mutual_information(messages: np.ndarray, labels: np.ndarray) -> float:
    """I(M; D) = H(M) - H(M|D), in nats (clipped at 0 against rounding)."""
    return max(message_entropy(messages) - conditional_message_entropy(messages, labels), 0.0)


def accuracy(actions: np.ndarray, targets: np.ndarray) -> float:
    """Fraction of games in which the listener's action equals the target."""
    a, t = np.asarray(actions), np.asarray(targets)
    if a.shape != t.shape:
        raise ValueError(f"actions and targets: shapes differ ({a.shape} vs {t.shape})")
    if a.size == 0:
        raise ValueError("actions: the batch is empty")
    return float(np.mean(a == t))


def protocol_metrics(messages: np.ndarray, labels: np.ndarray) -> dict[str, float]:
    """All message statistics of one batch, keyed by their metric names."""
    return {
        "effective_cardinality": float(effective_cardinality(messages)),
        "message_entropy": message_entropy(messages),
        "conditional_message_entropy": conditional_message_entropy(messages, labels),
        "conditional_label_entropy": conditional_label_entropy(messages, labels),
        "mutual_information": mutual_information(messages, labels),
    }
