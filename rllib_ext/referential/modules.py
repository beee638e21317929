"""Speaker and listener RLModules for the referential game and the Communication Carousel.

Architecture (docs/architecture.md, facts from the author's code; thesis Fig. 5.3)::

    image [B, 1, H, W] -> trunk: Conv(1->32, k5) -> ReLU -> MaxPool2 -> Conv(32->64, k5) -> ReLU -> MaxPool2
                       -> flatten: features [B, F]
    head input = features (+ one-hot partner id [N]) (+ listener: one-hot message [|M|] and message_received [1])
    head: FC(in -> hidden) -> ReLU -> FC(hidden -> hidden) -> ReLU -> FC(hidden -> out)
    init: Kaiming-uniform (ReLU gain) on the conv and hidden linear weights (the author's code), PyTorch's default on the output layer

The trunk is sized for the dataset: 28x28 images use unpadded convolutions
(F = 64 * 4 * 4 = 1024, as in the author's code); images too small for that
(the 8x8 digits) use padding 2, so the two pools give F = 64 * 2 * 2 = 256.

Multi-headed variant (thesis 5.2.2): ``num_heads = N`` heads in an
``nn.ModuleList``, one per partner; a sample uses head
``(partner - self_index) mod N`` (head 0 is the original partner of the
carousel). Only head 0 back-propagates into the trunk: the other heads read
``features.detach()``, so the CNN is trained only with the first partner.
:meth:`CommModule.copy_primary_head` initialises heads 1..N-1 from head 0
(the "copy" variant, applied by the algorithm after the first pairing).

The listener's :meth:`_forward_train` also returns the message-free pass
(``no_message_logits``: the same network with the message input zeroed),
which the positive-listening bias needs.

One pass for playing and learning: a training round is played on the Learner's own
modules (one local Learner, in the algorithm's process), and REINFORCE on a one-shot game
trains on exactly the observations the round was played on, with the same weights. So the
player calls :meth:`CommModule.play_pass`: the training pass, with its graph, whose logits
the messages and answers are sampled from. The module keeps it, and the Learner's next
``forward_train`` returns it instead of computing the same pass again, when it is given
the very tensors the round was played on and no parameter has changed since (the
``(id, _version)`` of every parameter; an optimizer step or a weight load changes them).
Any other ``forward_train`` computes the pass. The losses and gradients are the same either
way (tests/rllib/test_comm_learner.py).

Shapes: observations are Dicts of ``[B, ...]`` tensors; logits ``[B, |M|]``
(speaker) or ``[B, 2C - 1]`` (listener).
"""

from __future__ import annotations

import torch
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.torch import TorchRLModule
from torch import nn

from rllib_ext.referential.config import CommModuleConfig

NO_MESSAGE_LOGITS = "no_message_logits"


def kaiming_init(module: nn.Module, skip_last: bool = False) -> nn.Module:
    """Kaiming-uniform (ReLU gain) weights on the conv and linear layers (the author's code).

    With PyTorch's default init the features shrink layer by layer until every
    image gets the same near-uniform message policy, a symmetric point the
    speaker's biases did not leave in our runs. ``skip_last`` keeps PyTorch's
    default on the output layer: with Kaiming there too (the author's, with one
    hidden layer fewer) our 2-hidden-layer listener started almost deterministic
    and never used the message.
    """
    layers = [m for m in module.modules() if isinstance(m, (nn.Conv2d, nn.Linear))]
    for layer in layers[:-1] if skip_last else layers:
        nn.init.kaiming_uniform_(layer.weight, nonlinearity="relu")
    return module


def conv_trunk(image_shape: tuple[int, int, int]) -> tuple[nn.Sequential, int]:
    """The CNN trunk for ``image_shape = (1, H, W)`` and its flat feature size."""
    _, h, w = image_shape
    padding = 0 if min(h, w) >= 16 else 2  # unpadded needs ((H - 4) // 2 - 4) // 2 >= 1
    trunk = kaiming_init(
        nn.Sequential(
            nn.Conv2d(1, 32, 5, padding=padding),
            nn.ReLU(),
            nn.MaxPool2d(2),
            nn.Conv2d(32, 64, 5, padding=padding),
            nn.ReLU(),
            nn.MaxPool2d(2),
            nn.Flatten(),
        )
    )
    with torch.no_grad():
        features = int(trunk(torch.zeros(1, *image_shape)).shape[-1])
    return trunk, features


def head(in_dim: int, hidden: int, out_dim: int) -> nn.Sequential:
    return kaiming_init(
        nn.Sequential(
            nn.Linear(in_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, out_dim)
        ),
        skip_last=True,
    )


class CommModule(TorchRLModule):
    """Shared trunk + per-partner heads; subclasses say what the head reads.

    ``model_config`` is read by :meth:`CommModuleConfig.from_model_config
    <rllib_ext.referential.config.CommModuleConfig.from_model_config>` (its
    fields and defaults: the builder's facts and the ``model`` section's).
    """

    def setup(self) -> None:
        self.settings = cfg = CommModuleConfig.from_model_config(self.model_config)
        self.image_shape = cfg.image_shape
        self.num_messages = cfg.num_messages
        self.num_partners = cfg.num_partners
        self.self_index = cfg.self_index
        self.multi_head = cfg.multi_head
        hidden = cfg.head_hidden
        self.trunk, self.num_features = conv_trunk(self.image_shape)
        in_dim = self.num_features + self.num_partners + self.extra_inputs()
        out_dim = int(self.action_space.n)
        num_heads = self.num_partners if self.multi_head else 1
        self.heads = nn.ModuleList(head(in_dim, hidden, out_dim) for _ in range(num_heads))
        self._kept_pass: tuple | None = None

    # -------------------------------------------------------------- hooks
    def extra_inputs(self) -> int:
        return 0

    def head_inputs(self, obs: dict, features: torch.Tensor, with_message: bool = True) -> list[torch.Tensor]:
        parts = [features]
        if self.num_partners:
            parts.append(obs["partner"].float())
        return parts

    # ------------------------------------------------------------ helpers
    def head_index(self, obs: dict) -> torch.Tensor:
        """``[B]`` head of each sample: ``(partner - self_index) mod N`` (0 without multi-head)."""
        batch = obs["image"].shape[0]
        if not self.multi_head:
            return torch.zeros(batch, dtype=torch.long, device=obs["image"].device)
        partner = obs["partner"].argmax(-1)
        return (partner - self.self_index) % self.num_partners

    def apply_heads(self, obs: dict, features: torch.Tensor, with_message: bool = True) -> torch.Tensor:
        index = self.head_index(obs)
        detached = features.detach()
        out = None
        for h in torch.unique(index).tolist():
            rows = index == h
            # thesis 5.2.2: only the primary head's gradients reach the trunk
            x = torch.cat(self.head_inputs(obs, features if h == 0 else detached, with_message), -1)
            logits = self.heads[h](x[rows])
            if out is None:
                out = logits.new_zeros(index.shape[0], logits.shape[-1])
            out = out.index_put((rows.nonzero(as_tuple=True)[0],), logits)
        return out

    @torch.no_grad()
    def copy_primary_head(self) -> int:
        """Initialise every non-primary head with the primary head's weights; returns how many were set."""
        primary = self.heads[0].state_dict()
        for h in self.heads[1:]:
            h.load_state_dict(primary)
        return len(self.heads) - 1

    # ------------------------------------------------------------ forward
    def _forward(self, batch, **kwargs):
        obs = batch[Columns.OBS]
        features = self.trunk(obs["image"].float())
        return {Columns.ACTION_DIST_INPUTS: self.apply_heads(obs, features)}

    def train_outputs(self, batch) -> dict:
        """What the loss reads: the logits (the listener adds its message-free logits)."""
        return self._forward(batch)

    def _forward_train(self, batch, **kwargs):
        kept, self._kept_pass = self._kept_pass, None  # used at most once
        if kept is not None:
            image, weights, out = kept
            if batch[Columns.OBS]["image"] is image and weights == self._weights_version():
                return out
        return self.train_outputs(batch)

    def play_pass(self, batch) -> torch.Tensor:
        """The training pass on ``batch``, kept (with its graph) for the next ``forward_train``; the logits, detached."""
        out = self.train_outputs(batch)
        self._kept_pass = (batch[Columns.OBS]["image"], self._weights_version(), out)
        return out[Columns.ACTION_DIST_INPUTS].detach()

    def _weights_version(self) -> tuple:
        return tuple((id(p), p._version) for p in self.parameters())


class SpeakerModule(CommModule):
    """The speaker: image (+ partner id) -> message logits ``[B, |M|]``."""


class ListenerModule(CommModule):
    """The listener: image, message (+ partner id) -> label-sum logits ``[B, 2C - 1]``."""

    def extra_inputs(self) -> int:
        return self.num_messages + 1

    def head_inputs(self, obs, features, with_message=True):
        parts = super().head_inputs(obs, features, with_message)
        message = obs["message"].float()
        received = obs["message_received"].float()
        if not with_message:  # the message-free pass pi_l(.|o, 0)
            message, received = torch.zeros_like(message), torch.zeros_like(received)
        return parts + [message, received]

    def train_outputs(self, batch) -> dict:
        obs = batch[Columns.OBS]
        features = self.trunk(obs["image"].float())
        return {
            Columns.ACTION_DIST_INPUTS: self.apply_heads(obs, features, with_message=True),
            NO_MESSAGE_LOGITS: self.apply_heads(obs, features, with_message=False),
        }
