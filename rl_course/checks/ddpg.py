"""Checks for notebook 04: squashing actions into bounds, the critic's input, the DDPG target,
the actor loss, the soft target update and the Ornstein-Uhlenbeck step."""

from __future__ import annotations

import numpy as np
import torch

from rl_course import network_blocks, networks
from rl_course.checks._core import close, equal, expect, passed, run_student
from rl_course.checks._key import answer
from rl_course.checks.dqn import check_batch_unchanged, copy_of, make_batch


def squash_inputs(seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Raw actor outputs ``(64, 3)``, many saturated, and CarRacing-like bounds that are not symmetric."""
    generator = torch.Generator().manual_seed(seed)
    raw = (20 * torch.randn(64, 3, generator=generator)).requires_grad_()
    return raw, torch.tensor([-1.0, 0.0, 0.0]), torch.tensor([1.0, 1.0, 2.0])


def squash_to_bounds(student, seed: int = 0) -> None:
    """Check ``squash_to_bounds(raw, low, high) -> actions in [low, high]``."""
    name = "squash_to_bounds"
    raw, low, high = squash_inputs(seed)
    key = answer("ddpg.squash_to_bounds", seed=seed)
    actions = run_student(student, raw, low, high)
    if not isinstance(actions, torch.Tensor) or actions.shape != raw.shape:
        raise AssertionError(f"{name}: return a tensor of the raw output's shape {tuple(raw.shape)}")
    if not actions.requires_grad:
        raise AssertionError(f"{name}: the actions carry no gradient; the actor learns through them, so use "
                             "torch operations (torch.tanh), not NumPy or .detach()")
    if close(actions.detach().numpy(), key["tanh_times_high"]):
        raise AssertionError(f"{name}: scales tanh by high only; with low != -high the map is "
                             "low + (tanh + 1) (high - low) / 2")
    if (actions < low - 1e-6).any() or (actions > high + 1e-6).any():
        raise AssertionError(f"{name}: actions outside the bounds [low, high]; tanh(raw) lies in [-1, 1], and "
                             "low + (tanh(raw) + 1) * (high - low) / 2 maps it onto [low, high] (mind the / 2 and "
                             "the + low)")
    if close(actions.detach().numpy(), key["clamped"], atol=1e-5):
        raise AssertionError(f"{name}: clamping has zero gradient outside the bounds, so a saturated actor "
                             "stops learning; squash with tanh, then map [-1, 1] onto [low, high]")
    expect(actions.detach().numpy(), key["expected"], what=name, atol=1e-5, mistakes={
        "squashes with a sigmoid; tanh(raw) in [-1, 1], then map -1 to low and +1 to high": key["sigmoid"],
        "squashes twice, tanh(tanh(raw)): the actions never reach the bounds, and the gradient shrinks at both "
        "tanh; apply tanh once, to the raw output": key["twice"]})
    passed(name, "tanh, then an affine map onto [low, high], with gradient")



def squash_edge_inputs(seed: int) -> list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    """Pendulum's bounds on a batch of one, and two dimensions of uneven bounds on saturated outputs."""
    generator = torch.Generator().manual_seed(seed)
    cases = [(torch.randn(1, 1, generator=generator), torch.tensor([-2.0]), torch.tensor([2.0])),
             (100 * torch.randn(16, 2, generator=generator), torch.tensor([0.0, -0.5]), torch.tensor([10.0, 0.25]))]
    return [(raw.requires_grad_(), low, high) for raw, low, high in cases]


def squash_to_bounds_edge_cases(student, seed: int = 0) -> None:
    """Check ``squash_to_bounds`` on other bounds than the visible check's: Pendulum's [-2, 2] with a
    batch of one, and two dimensions with bounds that are not symmetric, on saturated raw outputs.

    A solution that hard-codes the bounds or the action dimension passes the
    visible check and fails here.
    """
    name = "squash_to_bounds"
    key = answer("ddpg.squash_to_bounds_edge_cases", seed=seed)
    for (raw, low, high), expected in zip(squash_edge_inputs(seed), key):
        where = f"{name} with low={low.tolist()}, high={high.tolist()} on raw outputs of shape {tuple(raw.shape)}"
        actions = run_student(student, raw, low, high)
        if not isinstance(actions, torch.Tensor) or actions.shape != raw.shape:
            shape = tuple(actions.shape) if isinstance(actions, torch.Tensor) else type(actions).__name__
            raise AssertionError(f"{where}: return a tensor of the raw output's shape {tuple(raw.shape)}, got "
                                 f"{shape}; take the bounds from the low and high arguments")
        if not actions.requires_grad:
            raise AssertionError(f"{where}: the actions carry no gradient; use torch operations (torch.tanh)")
        expect(actions.detach().numpy(), expected, what=where, atol=1e-5)
    passed(name, "other bounds, one and two dimensions, saturated outputs")


def critic_inputs(seed: int) -> tuple:
    """A critic body for 3-dimensional states and 2-dimensional actions, 6 states and 6 actions."""
    torch.manual_seed(seed)
    body = network_blocks.mlp([3 + 2, 8, 1])
    return body, torch.randn(6, 3), torch.randn(6, 2)


def critic_value(student, seed: int = 0) -> None:
    """Check ``critic_value(critic_body, observations, actions) -> (batch,)``."""
    name = "critic_value"
    body, observations, actions = critic_inputs(seed)
    key = answer("ddpg.critic_value", seed=seed)
    q = run_student(student, body, observations, actions)
    if not isinstance(q, torch.Tensor) or q.shape != (6,):
        shape = tuple(q.shape) if isinstance(q, torch.Tensor) else type(q).__name__
        raise AssertionError(f"{name}: return one value per row, shape (6,), got {shape}; .squeeze(1) the "
                             "body's (batch, 1) output")
    expect(q.detach().numpy(), key["expected"], what=name, atol=1e-6, mistakes=key["mistakes"])
    one = run_student(student, body, observations[:1], actions[:1])
    if not isinstance(one, torch.Tensor) or one.shape != (1,):
        shape = tuple(one.shape) if isinstance(one, torch.Tensor) else type(one).__name__
        raise AssertionError(f"{name}: on a batch of one it returned shape {shape}, expected (1,); .squeeze(1) drops "
                             "the body's last dimension only, .squeeze() the batch dimension too")
    expect(one.detach().numpy(), key["expected"][:1], what=f"{name} on a batch of one", atol=1e-6)
    passed(name, "Q(s, a) from the concatenated [state, action] row")


def actor_and_critic(seed: int, obs_dim: int = 4, action_dim: int = 2):
    torch.manual_seed(seed)
    low, high = -2 * np.ones(action_dim), 2 * np.ones(action_dim)
    return networks.Actor(obs_dim, low, high, hidden=(16,)), networks.Critic(obs_dim, action_dim, hidden=(16,))


def target_inputs(seed: int) -> tuple:
    """A batch of 12 with 2-dimensional actions, target actor and critic (with gradients on), gamma."""
    batch = make_batch(seed, 12)
    actions = torch.randn(12, 2, generator=torch.Generator().manual_seed(seed))
    batch = type(batch)(**{**vars(batch), "actions": actions})
    target_actor, target_critic = actor_and_critic(seed + 1)
    for p in list(target_actor.parameters()) + list(target_critic.parameters()):
        p.requires_grad_(True)  # so that a missing no_grad shows
    return batch, target_actor, target_critic, 0.9


def ddpg_target(student, seed: int = 0) -> None:
    """Check ``ddpg_target(batch, target_actor, target_critic, gamma) -> (batch,)``."""
    name = "ddpg_target"
    key = answer("ddpg.ddpg_target", seed=seed)
    batch, *networks = target_inputs(seed)
    before = copy_of(batch)
    got = run_student(student, batch, *networks)
    check_batch_unchanged(name, batch, before)
    if not isinstance(got, torch.Tensor) or got.shape != (12,):
        raise AssertionError(f"{name}: return a tensor of shape (12,), one target per transition")
    if got.requires_grad:
        raise AssertionError(f"{name}: the target carries a gradient into the target networks; compute it under "
                             "torch.no_grad()")
    expect(got.numpy(), key["expected"], what=name, atol=1e-5, mistakes=key["mistakes"])
    passed(name, "r + gamma (1 - terminated) Q'(s', mu'(s')), no gradient")


def actor_loss_inputs(seed: int) -> tuple:
    """An actor, a critic and 10 states ``(10, 4)``."""
    actor, critic = actor_and_critic(seed)
    return actor, critic, torch.randn(10, 4, generator=torch.Generator().manual_seed(seed))


def actor_loss(student, seed: int = 0) -> None:
    """Check ``actor_loss(actor, critic, observations) -> scalar tensor``."""
    name = "actor_loss"
    actor, critic, observations = actor_loss_inputs(seed)
    key = answer("ddpg.actor_loss", seed=seed)
    loss = run_student(student, actor, critic, observations)
    if not isinstance(loss, torch.Tensor) or loss.dim() != 0:
        raise AssertionError(f"{name}: return the loss as a scalar tensor (take the mean over the batch)")
    expect(loss.item(), key["expected"], what=name, atol=1e-5, mistakes=key["mistakes"])
    if loss.requires_grad:
        actor.zero_grad()
        loss.backward()
    if not loss.requires_grad or all(p.grad is None or not p.grad.any() for p in actor.parameters()):
        raise AssertionError(f"{name}: no gradient reaches the actor; do not detach mu(s) or compute it under no_grad")
    passed(name, "-mean Q(s, mu(s)), with gradient into the actor")


OU_INPUTS = (np.array([0.5, -1.0, 2.0]), 0.15, 0.3, 0.2, 0.01)  # state, theta, mu, sigma, dt


def ou_step(student, seed: int = 0) -> None:
    """Check ``ou_step(state, theta, mu, sigma, dt, rng) -> next state``."""
    name = "ou_step"
    state, theta, mu, sigma, dt = OU_INPUTS
    key = answer("ddpg.ou_step", seed=seed)
    got = run_student(student, state.copy(), theta, mu, sigma, dt, np.random.default_rng(seed))
    if np.shape(got) != state.shape:
        raise AssertionError(f"{name}: return the next state, shape {state.shape}")
    np.random.seed(seed + 1)
    first = run_student(student, state.copy(), theta, mu, sigma, dt, np.random.default_rng(seed + 2))
    np.random.seed(seed + 3)
    if not equal(first, run_student(student, state.copy(), theta, mu, sigma, dt, np.random.default_rng(seed + 2))):
        raise AssertionError(f"{name}: draw the noise from the rng argument (rng.normal), not from np.random, so "
                             "that a seeded run is repeatable")
    expect(got, key["expected"], what=name, atol=1e-9, mistakes=key["mistakes"])
    passed(name, "x + theta (mu - x) dt + sigma sqrt(dt) N(0, 1)")
