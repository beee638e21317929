"""One fused nan/inf check over a Learner's gradients instead of RLlib's two per tensor.

RLlib 2.60's ``TorchLearner.apply_gradients`` calls ``torch.isfinite(grad).all()`` on every
gradient tensor before setting it, and again on every parameter's gradient before each
optimizer step: two reductions and two Python round trips per tensor, per update. For the
Eccles learner (20 parameter tensors, one small batch per update) that was about 3.3 ms of a
21 ms per-step gap to a plain torch loop (docs/results/referential.md).

:class:`FusedFiniteCheckMixin` norms all gradients in one fused call
(``torch._foreach_norm``) and checks the norms. A norm is finite only when every entry of
its tensor is (one too large to square, above about 1e19 in float32, also gives ``inf``,
which is conservative). When every norm is finite the gradients are set and the optimizers
stepped exactly as RLlib does for finite gradients. Otherwise, and whenever RLlib's
grad scalers or lr scheduler classes are in use, RLlib's own method runs, with its warnings,
its zeroing of nan gradients and its ``torch_skip_nan_gradients`` rule.
"""

from __future__ import annotations

from typing import Any

import torch


def all_finite(grads: list[torch.Tensor]) -> bool:
    """Whether every entry of every tensor in ``grads`` is finite (one fused norm over them)."""
    if not grads:
        return True
    return bool(torch.stack(torch._foreach_norm(grads)).isfinite().all())


class FusedFiniteCheckMixin:
    """``apply_gradients`` with one fused finite check (module docstring); put it before ``TorchLearner`` in the MRO."""

    def apply_gradients(self, gradients_dict: dict[Any, torch.Tensor]) -> None:
        learner: Any = self  # a mixin: the TorchLearner attributes are further down the MRO
        grads = [g for g in gradients_dict.values() if g is not None]
        if learner._grad_scalers is not None or learner._lr_scheduler_classes is not None or not all_finite(grads):
            super().apply_gradients(gradients_dict)  # type: ignore[misc]
            return
        for pid, grad in gradients_dict.items():
            learner._params[pid].grad = grad
        for module_id, optimizer_names in learner._module_optimizers.items():
            for optimizer_name in optimizer_names:
                learner.get_optimizer(module_id, optimizer_name).step()
