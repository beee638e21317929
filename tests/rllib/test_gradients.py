"""FusedFiniteCheckMixin: RLlib's optimizer steps for finite gradients, RLlib's own path for nan/inf ones."""

from __future__ import annotations

import copy
import math

import pytest
import torch
from ray.rllib.core.learner.torch.torch_learner import TorchLearner

import rllib_ext.training as tr
from rllib_ext.experiment import validate
from rllib_ext.gradients import all_finite
from rllib_ext.maintenance.env import MaintenanceMultiAgentEnv


def a2c_learner():
    raw = {
        "env": {"name": "maintenance", "config": {"topology": "star"}},
        "algorithm": {"name": "a2c"},
        "model": {"critic": "iac", "actor_hidden": [8], "critic_hidden": [8]},
    }
    learner = tr.build_algorithm_config(validate(raw)).build_learner(env=MaintenanceMultiAgentEnv({"topology": "star"}))
    learner.build()
    return learner


def random_grads(learner, seed: int, poison: float | None = None) -> dict:
    g = torch.Generator().manual_seed(seed)
    grads = {pid: torch.randn(p.shape, generator=g) for pid, p in learner._params.items()}
    if poison is not None:
        first = next(iter(grads))
        grads[first].view(-1)[3] = poison
    return grads


def state(learner) -> tuple[dict, list]:
    params = {i: p.detach().clone() for i, p in enumerate(learner._params.values())}  # pids differ per learner
    optim = [copy.deepcopy(o.state_dict()) for _, o in learner._named_optimizers.items()]
    return params, optim


def assert_same(a, b):
    (pa, oa), (pb, ob) = a, b
    assert pa.keys() == pb.keys()
    for pid in pa:
        torch.testing.assert_close(pa[pid], pb[pid], rtol=0, atol=0)
    assert len(oa) == len(ob)
    for x, y in zip(oa, ob):
        assert x["state"].keys() == y["state"].keys()
        for k in x["state"]:  # optimizer state is keyed by position
            for name in x["state"][k]:
                torch.testing.assert_close(x["state"][k][name], y["state"][k][name], rtol=0, atol=0)


def test_all_finite_finds_one_bad_entry_anywhere():
    grads = [torch.ones(3, 4), torch.zeros(7)]
    assert all_finite(grads) and all_finite([])
    for bad in (math.nan, math.inf, -math.inf):
        poisoned = [g.clone() for g in grads]
        poisoned[1][5] = bad
        assert not all_finite(poisoned)


@pytest.mark.parametrize("poison", [None, math.nan, math.inf])
def test_apply_gradients_steps_as_rllibs_method(poison, caplog):
    ours, theirs = a2c_learner(), a2c_learner()
    theirs.set_state(ours.get_state())  # the same weights and optimizer states
    assert_same(state(ours), state(theirs))
    for step in range(3):  # several steps, so Adam's moments matter
        bad = poison if step == 1 else None
        ours.apply_gradients(random_grads(ours, step, bad))
        TorchLearner.apply_gradients(theirs, random_grads(theirs, step, bad))
        assert_same(state(ours), state(theirs))
    if poison is not None:  # RLlib's own path ran: it zeroed the nan/inf entry and said so
        assert "contain `nan/inf` values" in caplog.text
    for p in ours._params.values():
        assert torch.isfinite(p).all()
