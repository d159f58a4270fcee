"""Every network the library's agents are built from: DQN's MLP Q-network (notebook 02), the actors and
critics of DDPG and TD3 for vectors and for pixels (notebooks 04 to 06), and PPO's policy and value networks
(notebook 07). A network that is itself a TODO (notebook 03's ``NatureCNN``) lives in its lesson.

The actors and critics compose notebook 04's lessons (``squash_to_bounds``, ``critic_value``), loaded when
one is first built, so notebook 02's Q-network loads no later lesson; the pixel networks encode frame stacks
with a small CNN first (:func:`pixel_encoder`).
"""

from __future__ import annotations

import weakref

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rl_course import network_blocks
from rl_course.distributions import BoundedBeta, CategoricalActions
from rl_course.network_blocks import check_input, frames_to_unit_range, mlp


class QNetwork(nn.Module):
    """An MLP Q-network: ``(batch, obs_dim)`` -> ``(batch, n_actions)``."""

    def __init__(self, obs_dim: int, n_actions: int, hidden=(128, 128)):
        super().__init__()
        self.input_shape, self.n_actions = (obs_dim,), n_actions
        self.body = mlp([obs_dim, *hidden, n_actions])

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        check_input(observations, self.input_shape, type(self).__name__)
        return self.body(observations.float())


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
        from rl_course.lessons.ddpg import squash_to_bounds  # notebook 04's lesson, loaded where an actor is built
        self.squash = squash_to_bounds

    def encode(self, observations: torch.Tensor) -> torch.Tensor:
        check_input(observations, self.input_shape, type(self).__name__)
        return observations.float()

    def raw(self, observations: torch.Tensor) -> torch.Tensor:
        """The body's output before the squash ``(batch, action_dim)``: where tanh saturates, it is large."""
        return self.body(self.encode(observations))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.squash(self.raw(observations), self.action_low, self.action_high)


class Critic(nn.Module):
    """Action value Q(s, a): ``(batch, obs_dim)``, ``(batch, action_dim)`` -> ``(batch,)``."""

    def __init__(self, obs_dim: int, action_dim: int, hidden=(400, 300), layer_norm: bool = False):
        super().__init__()
        self.input_shape, self.action_dim = (obs_dim,), action_dim
        self.body = mlp([obs_dim + action_dim, *hidden, 1], layer_norm=layer_norm)
        from rl_course.lessons.ddpg import critic_value  # notebook 04's lesson, loaded where a critic is built
        self.critic_value = critic_value

    def encode(self, observations: torch.Tensor) -> torch.Tensor:
        check_input(observations, self.input_shape, type(self).__name__)
        return observations.float()

    def forward(self, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        check_input(actions, (self.action_dim,), f"{type(self).__name__} (actions)")
        return self.critic_value(self.body, self.encode(observations), actions.float())


PIXEL_FRAME = 64  # the side of the frames the pixel networks see by default: notebook 05's CarRacing frames
PIXEL_FEATURES = 50  # the trunk's width: what the MLP after the encoder sees


def encoded_side(frame_size: int) -> int:
    """The side of the feature maps after conv1 (8x8, stride 4) and conv2 (4x4, stride 2): 6 for 64x64 frames."""
    side = ((frame_size - 8) // 4 + 1 - 4) // 2 + 1
    if side < 1:
        raise ValueError(f"frames of side {frame_size} are too small for the pixel encoder's convolutions: "
                         "give frames of at least 20x20")
    return side


def pixel_encoder(stack_size: int, frame_size: int = PIXEL_FRAME) -> nn.Sequential:
    """The first DQN's convolutions (Mnih et al. 2013) and a normalised trunk: ``(batch, k, 64, 64)`` in [0, 1] ->
    conv 16 8x8 stride 4 -> conv 32 4x4 stride 2 -> flatten 32*6*6 = 1152 -> linear 50 -> LayerNorm -> tanh
    ``(batch, 50)``, ReLU between the convolutions (other ``frame_size``s flatten 32 * side * side).

    Smaller than the Nature CNN because TD3 runs an encoder in each of six
    networks (actor, two critics, a target of each) at every learning step, and
    64x64 frames with fewer filters cost a fraction of the Nature CNN's 84x84 ones
    (and its 512 units after them). The trunk (Yarats et al.'s
    SAC-AE and DrQ) bounds and normalises the features, so the critic's 3 action
    inputs join 50 features of a known scale rather than 1,152 unbounded ones.
    """
    side = encoded_side(frame_size)
    return nn.Sequential(nn.Conv2d(stack_size, 16, kernel_size=8, stride=4), nn.ReLU(),
                         nn.Conv2d(16, 32, kernel_size=4, stride=2), nn.ReLU(), nn.Flatten(),
                         nn.Linear(32 * side * side, PIXEL_FEATURES), nn.LayerNorm(PIXEL_FEATURES),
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

    def __init__(self, action_low, action_high, stack_size: int = 4, hidden=(256,), encoder: nn.Module | None = None,
                 frame_size: int = PIXEL_FRAME):
        super().__init__(PIXEL_FEATURES, action_low, action_high, hidden)
        self.input_shape = (stack_size, frame_size, frame_size)
        self.shares_encoder = encoder is not None
        self.encoder = encoder if encoder is not None else pixel_encoder(stack_size, frame_size)

    def encode(self, frames: torch.Tensor) -> torch.Tensor:
        features = super().encode(frames)
        return features.detach() if self.shares_encoder else features


class PixelCritic(PixelInput, Critic):
    """``Critic`` on frames: ``(batch, k, 64, 64)`` uint8 and ``(batch, action_dim)`` -> ``(batch,)``."""

    def __init__(self, action_dim: int, stack_size: int = 4, hidden=(256,), frame_size: int = PIXEL_FRAME,
                 layer_norm: bool = False):
        super().__init__(PIXEL_FEATURES, action_dim, hidden, layer_norm)
        self.input_shape = (stack_size, frame_size, frame_size)
        self.encoder = pixel_encoder(stack_size, frame_size)


def tanh_saturation(actor: nn.Module, observations: torch.Tensor) -> torch.Tensor:
    """mean(raw^2) of the actor's outputs before tanh, a scalar: small while the actor stays off tanh's flat ends.

    Added to the actor's loss with a small weight, it keeps the actions where
    the critic's gradient still reaches the actor: once tanh saturates, the
    actor stops hearing dQ/da and keeps its corner of the action box even where
    the critic has learnt better (the action penalty of Andrychowicz et al.'s
    HER, on the raw outputs).
    """
    return actor.raw(observations).pow(2).mean()


# ------------------------------------------------------------- policy gradients (notebook 07)
class CategoricalPolicy(nn.Module):
    """A stochastic policy over discrete actions: ``(batch, obs_dim)`` -> a categorical distribution."""

    def __init__(self, obs_dim: int, n_actions: int, hidden: tuple[int, ...] = (64,)):
        super().__init__()
        self.logits = mlp([obs_dim, *hidden, n_actions], nn.Tanh)

    def forward(self, observations: torch.Tensor) -> CategoricalActions:
        return CategoricalActions(logits=self.logits(observations))


class ValueNetwork(nn.Module):
    """V(s): ``(batch, obs_dim)`` -> ``(batch,)``."""

    def __init__(self, obs_dim: int, hidden: tuple[int, ...] = (64,)):
        super().__init__()
        self.body = mlp([obs_dim, *hidden, 1], nn.Tanh)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.body(observations).squeeze(1)


class ActorCritic(nn.Module):
    """PPO's two networks for discrete actions: the policy's logits and V(s), each its own MLP."""

    def __init__(self, obs_dim: int, n_actions: int, hidden: tuple[int, ...] = (64, 64)):
        super().__init__()
        self.policy = CategoricalPolicy(obs_dim, n_actions, hidden)
        self.value = ValueNetwork(obs_dim, hidden)

    def policy_and_value(self, observations: torch.Tensor) -> tuple[CategoricalActions, torch.Tensor]:
        return self.policy(observations), self.value(observations)


class PixelActorCritic(nn.Module):
    """PPO's networks for frame stacks ``(batch, k, 64, 64)`` uint8: one encoder (``pixel_encoder``) under a
    Beta policy head over the bounded actions and a value head; both heads' gradients train the encoder."""

    def __init__(self, action_low: np.ndarray, action_high: np.ndarray, stack_size: int = 4, hidden: int = 256,
                 frame_size: int = PIXEL_FRAME):
        super().__init__()
        self.encoder = pixel_encoder(stack_size, frame_size)
        self.action_dim = len(action_low)
        self.policy_head = mlp([PIXEL_FEATURES, hidden, 2 * self.action_dim])
        self.value_head = mlp([PIXEL_FEATURES, hidden, 1])
        self.register_buffer("action_low", torch.as_tensor(action_low, dtype=torch.float32))
        self.register_buffer("action_high", torch.as_tensor(action_high, dtype=torch.float32))

    def policy(self, frames: torch.Tensor) -> BoundedBeta:
        return self._beta(self.policy_head(self.encoder(frames_to_unit_range(frames))))

    def value(self, frames: torch.Tensor) -> torch.Tensor:
        return self.value_head(self.encoder(frames_to_unit_range(frames))).squeeze(1)

    def policy_and_value(self, frames: torch.Tensor) -> tuple[BoundedBeta, torch.Tensor]:
        """Both heads on one pass of the encoder, as a learning step and acting need them."""
        features = self.encoder(frames_to_unit_range(frames))
        return self._beta(self.policy_head(features)), self.value_head(features).squeeze(1)

    def _beta(self, head: torch.Tensor) -> BoundedBeta:
        concentrations = F.softplus(head) + 1
        alpha, beta = concentrations.split(self.action_dim, dim=-1)
        return BoundedBeta(alpha, beta, self.action_low, self.action_high)


def ppo_networks(observation_space, action_space, hidden: tuple[int, ...] = (64, 64)) -> nn.Module:
    """PPO's networks for one environment's spaces: discrete actions on vectors, or bounded actions on frames."""
    if isinstance(action_space, gym.spaces.Discrete) and len(observation_space.shape) == 1:
        return ActorCritic(observation_space.shape[0], int(action_space.n), hidden)
    if isinstance(action_space, gym.spaces.Box) and len(observation_space.shape) == 3:
        return PixelActorCritic(action_space.low, action_space.high, observation_space.shape[0], hidden[0],
                                observation_space.shape[-1])
    raise ValueError(f"PPO here plays discrete actions on vector observations or bounded actions on frame stacks; "
                     f"got {action_space} on observations of shape {observation_space.shape}")
