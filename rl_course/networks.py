"""Actors and critics, for vectors and for pixels: what notebooks 04 to 06 build their agents from.

They compose notebook 04's lessons (``squash_to_bounds``, ``critic_value``) with the building blocks
of :mod:`rl_course.network_blocks`; the pixel versions encode frame stacks with a small CNN first.
"""

from __future__ import annotations

import weakref

import numpy as np
import torch
from torch import nn

from rl_course import network_blocks
from rl_course.envs import CarRacingPreprocessing
from rl_course.lessons.ddpg import critic_value, squash_to_bounds
from rl_course.network_blocks import check_input, frames_to_unit_range, mlp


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


def _forgetting(encoder: nn.Module):
    """A gradient hook that forgets ``encoder``'s last features (and changes no gradient)."""
    reference = weakref.ref(encoder)  # the features must not keep their encoder alive

    def forget(gradient: torch.Tensor) -> None:
        alive = reference()
        if alive is not None and network_blocks.last_encoded is not None:
            network_blocks.last_encoded.pop(alive, None)
    return forget


class PixelInput:
    """For the pixel actor and critic: frames go through ``pixel_encoder`` before the MLP.

    Within :func:`~rl_course.network_blocks.one_learning_step`, an encoder remembers its last input and features: the
    actor, which reads critic 1's encoder, and critic 1 itself encode the same observations with
    the same weights in TD3's actor step (three times, with the saturation penalty), so they are
    encoded once. A change of the frames or of a weight (their ``_version``; any optimiser's
    step), of gradient mode or of train/eval mode, or a backward pass through the features,
    encodes afresh; outside a learning step nothing is remembered.
    """

    def encode(self, frames: torch.Tensor) -> torch.Tensor:
        check_input(frames, self.input_shape, type(self).__name__)
        remembered = network_blocks.last_encoded
        if remembered is None:
            return self.encoder(frames_to_unit_range(frames))
        state = (frames._version, tuple(p._version for p in self.encoder.parameters()), torch.is_grad_enabled(),
                 self.encoder.training)
        last = remembered.get(self.encoder)
        if last is not None and last[0] is frames and last[1] == state:
            return last[2]
        features = self.encoder(frames_to_unit_range(frames))
        remembered[self.encoder] = (frames, state, features)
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


def tanh_saturation(actor: nn.Module, observations: torch.Tensor) -> torch.Tensor:
    """mean(raw^2) of the actor's outputs before tanh, a scalar: small while the actor stays off tanh's flat ends.

    Added to the actor's loss with a small weight, it keeps the actions where
    the critic's gradient still reaches the actor: once tanh saturates, the
    actor stops hearing dQ/da and keeps its corner of the action box even where
    the critic has learnt better (the action penalty of Andrychowicz et al.'s
    HER, on the raw outputs).
    """
    return actor.raw(observations).pow(2).mean()
