"""Hyperparameters, typed: one dataclass per algorithm, built from a registry entry's dict and checked.

    config = TD3Config.from_hyperparameters(entry["hyperparameters"])   # or td3.build_td3_agent(env, entry[...], ...)

A key the algorithm does not know is refused with the names it knows (``n_steps`` for
``n_step`` would otherwise train 1-step DQN without a word), and so is a missing one.
The builders (``dqn.build_dqn_agent``, ``ddpg.build_ddpg_agent``, ``td3.build_td3_agent``)
take either a dict or the config, with one signature: ``(env, hyperparameters, total_steps, seed)``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Self


@dataclass(frozen=True, kw_only=True)
class Config:
    """What every algorithm's configuration has: the loop's warm-up and how often it learns."""

    warmup_steps: int = 0  # uniformly random actions first, to fill the replay memory
    update_every: int = 1  # environment steps per learning step

    @classmethod
    def from_hyperparameters(cls, hyperparameters: Mapping[str, Any] | Self) -> Self:
        """The config of a registry entry's ``hyperparameters``; unknown or missing keys are refused by name."""
        if isinstance(hyperparameters, cls):
            return hyperparameters
        fields = {field.name: field for field in dataclasses.fields(cls)}
        algorithm = cls.__name__.removesuffix("Config")
        unknown = sorted(set(hyperparameters) - set(fields))
        if unknown:
            raise ValueError(f"{algorithm} has no hyperparameter {', '.join(map(repr, unknown))}; "
                             f"the known ones are: {', '.join(sorted(fields))}")
        missing = sorted(name for name, field in fields.items() if name not in hyperparameters
                         and field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING)
        if missing:
            raise ValueError(f"{algorithm} needs the hyperparameter(s) {', '.join(map(repr, missing))}")
        values = dict(hyperparameters)
        if "hidden" in values:
            values["hidden"] = tuple(values["hidden"])  # JSON gives a list
        return cls(**values)


@dataclass(frozen=True, kw_only=True)
class DQNConfig(Config):
    """DQN (notebooks 02, 03). The target follows by a periodic sync or by Polyak averaging: give one rule."""

    lr: float
    batch_size: int
    buffer_size: int
    gamma: float
    epsilon_start: float
    epsilon_end: float
    decay_fraction: float  # of the run's steps
    double: bool
    max_grad_norm: float
    hidden: tuple[int, ...] = (128, 128)  # vector observations; frame stacks get the Nature CNN
    target_update_every: int | None = None  # the hard sync of Mnih et al. (2015)
    tau: float | None = None  # or Polyak averaging after every learning step
    lr_end: float | None = None  # where the learning rate arrives, linearly, at the last step
    adam_eps: float = 1e-8
    n_step: int = 1  # rewards summed per sampled transition (frame stacks only)

    def __post_init__(self) -> None:
        if (self.tau is None) == (self.target_update_every is None):
            raise ValueError("give the target network one rule: target_update_every (a periodic sync) or tau (Polyak)")


@dataclass(frozen=True, kw_only=True)
class ActorCriticConfig(Config):
    """What DDPG and TD3 share: the networks' sizes, their optimisers, the memory, the targets, the noise."""

    hidden: tuple[int, ...]
    lr_actor: float
    lr_critic: float
    batch_size: int
    buffer_size: int
    gamma: float
    tau: float
    noise_sigma: float  # exploration noise, in action units


@dataclass(frozen=True, kw_only=True)
class DDPGConfig(ActorCriticConfig):
    """DDPG (notebook 04): Gaussian or Ornstein-Uhlenbeck exploration noise of ``noise_sigma`` in action units."""

    noise: str

    def __post_init__(self) -> None:
        if self.noise not in ("gaussian", "ou"):
            raise ValueError(f"noise is 'gaussian' or 'ou' (Ornstein-Uhlenbeck), got {self.noise!r}")


@dataclass(frozen=True, kw_only=True)
class TD3Config(ActorCriticConfig):
    """TD3 (notebooks 05, 06). ``policy_delay``: critic steps per actor step.

    The exploration noise can decay: from the fraction ``noise_decay_from`` of the run it falls
    linearly to ``noise_sigma_end`` at the fraction ``noise_decay_until`` (give the first two, or neither).
    """

    target_noise: float
    noise_clip: float
    policy_delay: int
    saturation_penalty: float = 0.0  # weighs networks.tanh_saturation in the actor's loss
    noise_sigma_end: float | None = None
    noise_decay_from: float | None = None
    noise_decay_until: float = 1.0
    n_step: int = 1  # rewards summed per sampled transition (frame stacks only)
    shift: int = 0  # random shift of the sampled frames, up to so many pixels each way (frame stacks only)
    lr_end_fraction: float | None = None  # the learning rates fall linearly over the run to this share of their start
    critic_layer_norm: bool = False  # LayerNorm after each hidden layer of the critics' heads
    critic_weight_decay: float = 0.0  # AdamW's decoupled weight decay on the critics (0: plain Adam)

    def __post_init__(self) -> None:
        if (self.noise_sigma_end is None) != (self.noise_decay_from is None):
            raise ValueError("a decay of the exploration noise needs both noise_sigma_end and noise_decay_from")
        if self.noise_decay_from is not None and not 0 <= self.noise_decay_from < self.noise_decay_until <= 1:
            raise ValueError("the noise decays between two fractions of the run, 0 <= noise_decay_from < "
                             f"noise_decay_until <= 1; got {self.noise_decay_from} and {self.noise_decay_until}")
        if self.lr_end_fraction is not None and not 0 <= self.lr_end_fraction <= 1:
            raise ValueError(f"lr_end_fraction is the share of the learning rates left at the run's end, between 0 "
                             f"and 1; got {self.lr_end_fraction}")
        if self.critic_weight_decay < 0:
            raise ValueError(f"critic_weight_decay is at least 0; got {self.critic_weight_decay}")
        if self.n_step < 1 or self.shift < 0:
            raise ValueError(f"n_step is at least 1 and shift at least 0 pixels; got {self.n_step} and {self.shift}")
