"""Networks: MLP, the Nature DQN CNN, and actors and critics for vectors and pixels.

Frames enter as uint8 ``(batch, k, 84, 84)`` (Atari) or ``(batch, k, 64, 64)``
(CarRacing) and are scaled to [0, 1] inside
the network, so replay buffers keep them as uint8 (4x less memory than float32).
Every ``forward`` checks its input shape and says what it expected.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from contextlib import contextmanager
from itertools import pairwise

import numpy as np
import torch
from torch import nn
from torch.optim.optimizer import register_optimizer_step_post_hook

from rl_course.envs import CarRacingPreprocessing


def mlp(sizes: Sequence[int], activation=nn.ReLU, output_activation=None) -> nn.Sequential:
    """Linear layers ``sizes[0] -> sizes[1] -> ... -> sizes[-1]`` with ``activation`` between them."""
    if len(sizes) < 2:
        raise ValueError(f"an MLP needs at least input and output sizes, got {list(sizes)}")
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(pairwise(sizes)):
        layers.append(nn.Linear(n_in, n_out))
        last = i == len(sizes) - 2
        if not last:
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
_last_encoded: weakref.WeakKeyDictionary | None = None
_converted: list[tuple[torch.Tensor, int, torch.Tensor]] | None = None
_sharing = True  # nothing_remembered() turns it off
# an optimiser's step inside a learning step forgets the encodings: fused Adam counts no new version
register_optimizer_step_post_hook(lambda optimizer, args, kwargs: _last_encoded is not None and _last_encoded.clear())


@contextmanager
def one_learning_step():
    """Inside the block the networks of one learning step share what they computed on the same input with the
    same weights (:class:`PixelInput`, :func:`frames_to_unit_range`); leaving it forgets all of it.

    Within a step the weights change only through the optimisers' steps, which forget too; whatever writes
    the weights between steps (a soft update, ``load_state_dict``, a write through ``.data``) cannot meet a
    remembered encoding, since none outlives its step.
    """
    global _last_encoded, _converted
    if not _sharing or _last_encoded is not None:  # turned off, or inside a step already
        yield
        return
    _last_encoded, _converted = weakref.WeakKeyDictionary(), []
    try:
        yield
    finally:
        _last_encoded, _converted = None, None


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


class QNetwork(nn.Module):
    """An MLP Q-network: ``(batch, obs_dim)`` -> ``(batch, n_actions)``."""

    def __init__(self, obs_dim: int, n_actions: int, hidden=(128, 128)):
        super().__init__()
        self.input_shape, self.n_actions = (obs_dim,), n_actions
        self.body = mlp([obs_dim, *hidden, n_actions])

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        check_input(observations, self.input_shape, type(self).__name__)
        return self.body(observations.float())


class NatureCNN(nn.Module):
    """The Q-network of Mnih et al. (2015), with the layer names of the DQN handout.

    ``(batch, k, 84, 84)`` uint8 -> conv1 32 8x8 stride 4 -> conv2 64 4x4 stride 2 ->
    conv3 64 3x3 stride 1 -> flatten 64*7*7 = 3136 -> fc1 512 -> fc2 ``(batch, n_actions)``, ReLU between.
    Notebook 03's solution, statement for statement (a test compares them).
    """

    def __init__(self, n_actions, stack_size=4):
        super().__init__()
        self.n_actions = n_actions
        self.input_shape = (stack_size, 84, 84)
        self.conv1 = nn.Conv2d(stack_size, 32, kernel_size=8, stride=4)
        self.conv2 = nn.Conv2d(32, 64, kernel_size=4, stride=2)
        self.conv3 = nn.Conv2d(64, 64, kernel_size=3, stride=1)
        self.fc1 = nn.Linear(3136, 512)
        self.fc2 = nn.Linear(512, n_actions)

    def forward(self, frames):
        check_input(frames, self.input_shape, "NatureCNN")
        x = frames.float() / 255.0
        x = torch.relu(self.conv1(x))
        x = torch.relu(self.conv2(x))
        x = torch.relu(self.conv3(x))
        x = torch.relu(self.fc1(x.flatten(start_dim=1)))
        return self.fc2(x)


def squash_to_bounds(raw: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """tanh squashes the actor's raw output to [-1, 1]; an affine map then fits it onto [low, high]."""
    return low + (torch.tanh(raw) + 1) * (high - low) / 2


def critic_value(critic_body: nn.Module, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Q(s, a): the state and the action enter together, as one row ``(batch, obs_dim + action_dim)``."""
    return critic_body(torch.cat([observations, actions], dim=1)).squeeze(1)


class Actor(nn.Module):
    """Deterministic policy mu(s): ``(batch, obs_dim)`` -> actions ``(batch, action_dim)`` within [low, high].

    The body's raw output goes through :func:`squash_to_bounds`, so e.g.
    CarRacing's gas and brake land in [0, 1] and its steering in [-1, 1].
    """

    def __init__(self, obs_dim: int, action_low: np.ndarray, action_high: np.ndarray, hidden=(400, 300)):
        super().__init__()
        low, high = (torch.as_tensor(np.asarray(b, dtype=np.float32)) for b in (action_low, action_high))
        self.register_buffer("action_low", low)
        self.register_buffer("action_high", high)
        self.input_shape = (obs_dim,)
        self.body = mlp([obs_dim, *hidden, len(low)])

    def encode(self, observations: torch.Tensor) -> torch.Tensor:
        check_input(observations, self.input_shape, type(self).__name__)
        return observations.float()

    def raw(self, observations: torch.Tensor) -> torch.Tensor:
        """The body's output before the squash ``(batch, action_dim)``: where tanh saturates, it is large."""
        return self.body(self.encode(observations))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return squash_to_bounds(self.raw(observations), self.action_low, self.action_high)


class Critic(nn.Module):
    """Action value Q(s, a): ``(batch, obs_dim)``, ``(batch, action_dim)`` -> ``(batch,)``."""

    def __init__(self, obs_dim: int, action_dim: int, hidden=(400, 300)):
        super().__init__()
        self.input_shape, self.action_dim = (obs_dim,), action_dim
        self.body = mlp([obs_dim + action_dim, *hidden, 1])

    def encode(self, observations: torch.Tensor) -> torch.Tensor:
        check_input(observations, self.input_shape, type(self).__name__)
        return observations.float()

    def forward(self, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        check_input(actions, (self.action_dim,), f"{type(self).__name__} (actions)")
        return critic_value(self.body, self.encode(observations), actions.float())


PIXEL_FRAME = CarRacingPreprocessing.FRAME_SIZE  # the pixel networks see CarRacing's frames, 64x64
PIXEL_SIDE = ((PIXEL_FRAME - 8) // 4 + 1 - 4) // 2 + 1  # after conv1 (8x8, stride 4) and conv2 (4x4, stride 2): 6
PIXEL_FEATURES = 50  # the trunk's width: what the MLP after the encoder sees


def pixel_encoder(stack_size: int) -> nn.Sequential:
    """The first DQN's convolutions (Mnih et al. 2013) and a normalised trunk: ``(batch, k, 64, 64)`` in [0, 1] ->
    conv 16 8x8 stride 4 -> conv 32 4x4 stride 2 -> flatten 32*6*6 = 1152 -> linear 50 -> LayerNorm -> tanh
    ``(batch, 50)``, ReLU between the convolutions.

    Smaller than the Nature CNN because TD3 runs an encoder in each of six
    networks (actor, two critics, a target of each) at every learning step, and
    64x64 frames with fewer filters cost a fraction of the Nature CNN's 84x84 ones
    (and its 512 units after them). The trunk (Yarats et al.'s
    SAC-AE and DrQ) bounds and normalises the features, so the critic's 3 action
    inputs join 50 features of a known scale rather than 1,152 unbounded ones.
    """
    return nn.Sequential(nn.Conv2d(stack_size, 16, kernel_size=8, stride=4), nn.ReLU(),
                         nn.Conv2d(16, 32, kernel_size=4, stride=2), nn.ReLU(), nn.Flatten(),
                         nn.Linear(32 * PIXEL_SIDE * PIXEL_SIDE, PIXEL_FEATURES), nn.LayerNorm(PIXEL_FEATURES),
                         nn.Tanh())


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


def _forgetting(encoder: nn.Module):
    """A gradient hook that forgets ``encoder``'s last features (and changes no gradient)."""
    reference = weakref.ref(encoder)  # the features must not keep their encoder alive

    def forget(gradient: torch.Tensor) -> None:
        alive = reference()
        if alive is not None and _last_encoded is not None:
            _last_encoded.pop(alive, None)
    return forget


class PixelInput:
    """For the pixel actor and critic: frames go through ``pixel_encoder`` before the MLP.

    Within :func:`one_learning_step`, an encoder remembers its last input and features: the
    actor, which reads critic 1's encoder, and critic 1 itself encode the same observations with
    the same weights in TD3's actor step (three times, with the saturation penalty), so they are
    encoded once. A change of the frames or of a weight (their ``_version``; any optimiser's
    step), of gradient mode or of train/eval mode, or a backward pass through the features,
    encodes afresh; outside a learning step nothing is remembered.
    """

    def encode(self, frames: torch.Tensor) -> torch.Tensor:
        check_input(frames, self.input_shape, type(self).__name__)
        if _last_encoded is None:
            return self.encoder(frames_to_unit_range(frames))
        state = (frames._version, tuple(p._version for p in self.encoder.parameters()), torch.is_grad_enabled(),
                 self.encoder.training)
        last = _last_encoded.get(self.encoder)
        if last is not None and last[0] is frames and last[1] == state:
            return last[2]
        features = self.encoder(frames_to_unit_range(frames))
        _last_encoded[self.encoder] = (frames, state, features)
        if features.requires_grad:  # a backward pass through them frees their graph: encode afresh after it
            features.register_hook(_forgetting(self.encoder))
        return features


class PixelActor(PixelInput, Actor):
    """``Actor`` on frames: ``(batch, k, 64, 64)`` uint8 -> actions ``(batch, action_dim)``.

    With ``encoder`` (a critic's), the actor reads the critic's features and leaves
    them to the critic to learn: the features come out detached, and the agent's
    actor optimiser skips them. An actor with its own encoder learns it from
    dQ/da alone, too weak a signal to learn what a track looks like (Yarats et
    al. 2019, SAC-AE): on CarRacing it ended up ignoring the frames.
    """

    def __init__(self, action_low, action_high, stack_size: int = 4, hidden=(256,), encoder: nn.Module | None = None):
        super().__init__(PIXEL_FEATURES, action_low, action_high, hidden)
        self.input_shape = (stack_size, PIXEL_FRAME, PIXEL_FRAME)
        self.shares_encoder = encoder is not None
        self.encoder = encoder if encoder is not None else pixel_encoder(stack_size)

    def encode(self, frames: torch.Tensor) -> torch.Tensor:
        features = super().encode(frames)
        return features.detach() if self.shares_encoder else features


class PixelCritic(PixelInput, Critic):
    """``Critic`` on frames: ``(batch, k, 64, 64)`` uint8 and ``(batch, action_dim)`` -> ``(batch,)``."""

    def __init__(self, action_dim: int, stack_size: int = 4, hidden=(256,)):
        super().__init__(PIXEL_FEATURES, action_dim, hidden)
        self.input_shape = (stack_size, PIXEL_FRAME, PIXEL_FRAME)
        self.encoder = pixel_encoder(stack_size)
