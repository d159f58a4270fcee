"""Network building blocks below every lesson: the MLP, input checks, frames scaled for a network,
and what the networks of one learning step share.

Frames enter as uint8 ``(batch, k, 84, 84)`` (Atari) or ``(batch, k, 64, 64)`` (CarRacing) and are
scaled to [0, 1] inside the network, so replay buffers keep them as uint8 (4x less memory than
float32). Every ``forward`` checks its input shape and says what it expected.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from contextlib import contextmanager
from itertools import pairwise

import torch
from torch import nn
from torch.optim.optimizer import register_optimizer_step_post_hook


def mlp(sizes: Sequence[int], activation=nn.ReLU, output_activation=None, layer_norm: bool = False) -> nn.Sequential:
    """Linear layers ``sizes[0] -> sizes[1] -> ... -> sizes[-1]`` with ``activation`` between them
    (``layer_norm``: a LayerNorm before each of those activations)."""
    if len(sizes) < 2:
        raise ValueError(f"an MLP needs at least input and output sizes, got {list(sizes)}")
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(pairwise(sizes)):
        layers.append(nn.Linear(n_in, n_out))
        last = i == len(sizes) - 2
        if not last:
            if layer_norm:
                layers.append(nn.LayerNorm(n_out))
            layers.append(activation())
        elif output_activation is not None:
            layers.append(output_activation())
    return nn.Sequential(*layers)


def check_input(x: torch.Tensor, shape: tuple, who: str) -> None:
    """Raise a ValueError unless ``x`` is ``(batch, *shape)``."""
    if x.dim() != len(shape) + 1 or tuple(x.shape[1:]) != tuple(shape):
        raise ValueError(f"{who} expects input of shape (batch, {', '.join(map(str, shape))}), got "
                         f"{tuple(x.shape)}; add the batch dimension with x.unsqueeze(0) for a single input")


# What the networks of one learning step share (one_learning_step): each encoder's last frames, their state and
# its features, and the uint8 stacks last converted with their version and the result (a TD3 learning step hands
# one batch's observations and next observations to five to eight encoders). None outside a learning step, so
# acting, evaluating and every write of the weights between steps meet networks that encode their input afresh.
last_encoded: weakref.WeakKeyDictionary | None = None
_converted: list[tuple[torch.Tensor, int, torch.Tensor]] | None = None
_sharing = True  # nothing_remembered() turns it off
_optimizer_hook = None  # registered at the first learning step, not when the library is imported


def _forget_encodings(optimizer, args, kwargs) -> None:
    """An optimiser's step inside a learning step forgets the encodings: fused Adam counts no new version."""
    if last_encoded is not None:
        last_encoded.clear()


@contextmanager
def one_learning_step():
    """Inside the block the networks of one learning step share what they computed on the same input with the
    same weights (:class:`rl_course.networks.PixelInput`, :func:`frames_to_unit_range`); leaving it forgets all of it.

    Within a step the weights change only through the optimisers' steps, which forget too; whatever writes
    the weights between steps (a soft update, ``load_state_dict``, a write through ``.data``) cannot meet a
    remembered encoding, since none outlives its step.
    """
    global last_encoded, _converted, _optimizer_hook
    if not _sharing or last_encoded is not None:  # turned off, or inside a step already
        yield
        return
    if _optimizer_hook is None:
        _optimizer_hook = register_optimizer_step_post_hook(_forget_encodings)
    last_encoded, _converted = weakref.WeakKeyDictionary(), []
    try:
        yield
    finally:
        last_encoded, _converted = None, None


def batch_layout(stacks: torch.Tensor) -> torch.Tensor:
    """A batch of float stacks ``(batch, k, height, width)``, laid out in memory as ``(batch, height, width, k)``.

    Shape and values are unchanged; only the order in memory differs. A CPU's convolutions (oneDNN)
    run on this layout without reordering: a whole DQN or TD3 learning step on pixels takes 15-20%
    less time (``bench runs --layouts``), most of it saved in the backward pass. The float batch is
    reordered, not the sampled uint8 frames: a transpose whose innermost axis is k bytes long is
    slow, one of k floats is not. A single observation (acting) stays as it is.
    """
    if stacks.dim() == 4 and stacks.shape[0] > 1:
        return stacks.contiguous(memory_format=torch.channels_last)
    return stacks


def frames_to_unit_range(frames: torch.Tensor) -> torch.Tensor:
    """uint8 frames 0..255 -> float32 in [0, 1], a batch in :func:`batch_layout`; float frames must be in [0, 1].

    Within :func:`one_learning_step`, the same uint8 tensor, unchanged since (its ``_version``), gets the same
    result back without a new conversion: one of the last two converted is held, so its identity cannot pass to
    another tensor.
    """
    if frames.dtype == torch.uint8 and _converted is None:
        return batch_layout(frames.float() / 255.0)
    if frames.dtype == torch.uint8:
        for source, version, converted in _converted:
            if source is frames and version == frames._version:
                return converted
        converted = batch_layout(frames.float() / 255.0)
        _converted[:] = [(frames, frames._version, converted), *_converted[:1]]
        return converted
    if frames.is_floating_point() and frames.numel() and frames.max() > 1.0:
        raise ValueError("float frames must be scaled to [0, 1]; pass the uint8 frames and the network scales them")
    return frames.float()


@contextmanager
def nothing_remembered():
    """Inside the block every encoder encodes, and every conversion converts, its input itself, learning steps
    included: the way to time what :func:`one_learning_step` shares, or to show that it changes no value."""
    global _sharing
    sharing, _sharing = _sharing, False
    try:
        yield
    finally:
        _sharing = sharing
