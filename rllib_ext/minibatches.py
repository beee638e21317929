"""RLlib's cyclic minibatches, gathered by index: the same minibatches without shuffling whole batches.

RLlib's ``MiniBatchCyclicIterator`` walks each module's batch in slices of
``minibatch_size`` rows and, every time it reaches the end of a module's batch,
permutes that whole batch in place (``SampleBatch.shuffle``: every column
copied) before concatenating the slices of the next minibatch (another copy).
For the warehouse, whose observations carry ``[1372, 8]`` per-target features,
those copies were the largest item of a learner update
(docs/results/vector_sampling.md).

:class:`IndexedMinibatches` walks the same way over a permutation of row
indices per module, composes it with ``np.random.permutation(len)`` drawn at
exactly the points where RLlib shuffles (so the global numpy generator gives
the same permutations), and gathers each minibatch's rows from the unshuffled
batch once. Every minibatch holds the same rows in the same order as RLlib's
(tested for equality); batches with sequence lengths (recurrent modules) are
left to RLlib's iterator.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch
from ray.rllib.utils.minibatch_utils import MiniBatchCyclicIterator


def _take(value: Any, idx: np.ndarray, idx_t: torch.Tensor) -> Any:
    if isinstance(value, dict):
        return {k: _take(v, idx, idx_t) for k, v in value.items()}
    if isinstance(value, torch.Tensor):
        return value[idx_t.to(value.device)]
    if isinstance(value, np.ndarray):
        return value[idx]
    return [value[i] for i in idx]


def gather(batch: SampleBatch, idx: np.ndarray) -> SampleBatch:
    """The rows ``idx`` of ``batch`` (every column, nested dicts included) as a new SampleBatch."""
    idx_t = torch.from_numpy(idx)
    data = {key: _take(value, idx, idx_t) for key, value in dict(batch).items()}
    return SampleBatch(
        data,
        _time_major=batch.time_major,
        _zero_padded=batch.zero_padded,
        _max_seq_len=batch.max_seq_len,
        _num_grad_updates=batch.num_grad_updates,
    )


def supports(batch: MultiAgentBatch) -> bool:
    """Whether :class:`IndexedMinibatches` serves this batch (no module batch has sequence lengths)."""
    return all(
        b.get(SampleBatch.SEQ_LENS) is None and not b._slice_seq_lens_in_B and Columns.INFOS not in b
        for b in batch.policy_batches.values()
    )


class IndexedMinibatches(MiniBatchCyclicIterator):
    """:class:`MiniBatchCyclicIterator`'s minibatches, gathered by index (module docstring)."""

    def __iter__(self):
        batches = self._batch.policy_batches
        order = {mid: np.arange(len(b)) for mid, b in batches.items()}
        while (self._num_total_minibatches == 0 and min(self._num_covered_epochs.values()) < self._num_epochs) or (
            self._num_total_minibatches > 0 and self._minibatch_count < self._num_total_minibatches
        ):
            minibatch = {}
            for mid, b in batches.items():
                n = len(b)
                if n == 0:
                    raise ValueError(f"The batch for module_id {mid} is empty")
                start, need, parts = self._start[mid], self._minibatch_size, []
                while start + need >= n:  # the end of this module's rows: wrap, and reshuffle like RLlib
                    parts.append(order[mid][start:])
                    need -= n - start
                    start = 0
                    self._num_covered_epochs[mid] += 1
                    if self._shuffle_batch_per_epoch:
                        order[mid] = order[mid][np.random.permutation(n)]
                end = start + need
                if end > start:
                    parts.append(order[mid][start:end])
                minibatch[mid] = gather(b, np.concatenate(parts))
                self._start[mid] = end
            yield MultiAgentBatch(minibatch, len(self._batch))
            self._minibatch_count += 1


class IndexedMinibatchesMixin:
    """A Learner whose cyclic minibatch iterator is :class:`IndexedMinibatches` (where it serves the batch)."""

    def _create_iterator_if_necessary(self, **kwargs):
        it = super()._create_iterator_if_necessary(**kwargs)  # type: ignore[misc]  # a mixin over a Learner
        if type(it) is MiniBatchCyclicIterator and supports(it._batch):
            it = IndexedMinibatches(
                it._batch,
                num_epochs=it._num_epochs,
                minibatch_size=it._minibatch_size,
                shuffle_batch_per_epoch=it._shuffle_batch_per_epoch,
                num_total_minibatches=it._num_total_minibatches,
            )
        return it
