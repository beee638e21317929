"""IndexedMinibatches: RLlib's cyclic minibatches, row for row, without shuffling whole batches."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch
from ray.rllib.utils.minibatch_utils import MiniBatchCyclicIterator

from rllib_ext.minibatches import IndexedMinibatches, supports


def _batch(seed: int = 0) -> MultiAgentBatch:
    rng = np.random.default_rng(seed)

    def module(n: int) -> SampleBatch:
        return SampleBatch(
            {
                "obs": {
                    "observations": torch.from_numpy(rng.normal(size=(n, 5)).astype(np.float32)),
                    "action_features": torch.from_numpy(rng.normal(size=(n, 7, 3)).astype(np.float32)),
                },
                "actions": torch.from_numpy(rng.integers(0, 7, size=n)),
                "advantages": torch.from_numpy(rng.normal(size=n).astype(np.float32)),
                "row": np.arange(n),
            }
        )

    return MultiAgentBatch({"agv": module(37), "picker": module(23), "manager": module(60)}, env_steps=60)


def _rows(minibatch: MultiAgentBatch) -> dict:
    out = {}
    for mid, b in minibatch.policy_batches.items():
        out[mid] = (
            b["obs"]["observations"].numpy().copy(),
            b["obs"]["action_features"].numpy().copy(),
            b["actions"].numpy().copy(),
            b["advantages"].numpy().copy(),
            np.asarray(b["row"]).copy(),
        )
    return out


@pytest.mark.parametrize("shuffle", [True, False])
@pytest.mark.parametrize(("epochs", "size", "total"), [(3, 16, 0), (2, 50, 0), (1, 5, 0), (2, 16, 11)])
def test_same_minibatches_as_rllib_row_for_row(shuffle, epochs, size, total):
    kwargs = dict(num_epochs=epochs, minibatch_size=size, shuffle_batch_per_epoch=shuffle, num_total_minibatches=total)
    np.random.seed(7)
    ours = [_rows(mb) for mb in IndexedMinibatches(_batch(), **kwargs)]
    np.random.seed(7)
    theirs = [_rows(mb) for mb in MiniBatchCyclicIterator(_batch(), **kwargs)]
    assert len(ours) == len(theirs) > 0
    for a, b in zip(ours, theirs):
        assert set(a) == set(b)
        for mid in a:
            for x, y in zip(a[mid], b[mid]):
                np.testing.assert_array_equal(x, y)
    # and the order really was reshuffled between epochs when asked
    rows = np.concatenate([mb["agv"][4] for mb in ours])
    if len(rows) >= 74:
        assert np.array_equal(rows[:37], rows[37:74]) != shuffle


def test_batches_with_sequence_lengths_are_left_to_rllib():
    batch = _batch()
    assert supports(batch)
    batch.policy_batches["agv"][SampleBatch.SEQ_LENS] = np.ones(37, dtype=np.int64)
    assert not supports(batch)


def test_the_coopmarl_learners_use_it():
    from rllib_ext.learners import A2CTorchLearner, CoopPPOTorchLearner
    from rllib_ext.minibatches import IndexedMinibatchesMixin

    assert issubclass(CoopPPOTorchLearner, IndexedMinibatchesMixin)
    assert issubclass(A2CTorchLearner, IndexedMinibatchesMixin)
