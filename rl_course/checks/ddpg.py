"""Checks for notebook 04: squashing actions into bounds, the critic's input, the DDPG target,
the actor loss, the soft target update and the Ornstein-Uhlenbeck step."""

from __future__ import annotations

import copy

import numpy as np
import torch

from rl_course import ddpg, networks, noise
from rl_course.checks._core import close, expect, passed, run_student
from rl_course.checks.dqn import make_batch
from rl_course.checks.key.dqn import masking_mistakes


def squash_to_bounds(student, seed: int = 0) -> None:
    """Check ``squash_to_bounds(raw, low, high) -> actions in [low, high]``."""
    name = "squash_to_bounds"
    generator = torch.Generator().manual_seed(seed)
    raw = (20 * torch.randn(64, 3, generator=generator)).requires_grad_()
    low, high = torch.tensor([-1.0, 0.0, 0.0]), torch.tensor([1.0, 1.0, 2.0])  # CarRacing-like: not symmetric
    actions = run_student(student, raw, low, high)
    if not isinstance(actions, torch.Tensor) or actions.shape != raw.shape:
        raise AssertionError(f"{name}: return a tensor of the raw output's shape {tuple(raw.shape)}")
    if not actions.requires_grad:
        raise AssertionError(f"{name}: the actions carry no gradient; the actor learns through them, so use "
                             "torch operations (torch.tanh), not NumPy or .detach()")
    if close(actions.detach().numpy(), (torch.tanh(raw) * high).detach().numpy()):
        raise AssertionError(f"{name}: scales tanh by high only; with low != -high the map is "
                             "low + (tanh + 1) (high - low) / 2")
    if (actions < low - 1e-6).any() or (actions > high + 1e-6).any():
        raise AssertionError(f"{name}: actions outside the bounds [low, high]; squash the raw output with tanh first")
    clamped = torch.clamp(raw, low, high)
    if torch.allclose(actions, clamped):
        raise AssertionError(f"{name}: clamping has zero gradient outside the bounds, so a saturated actor "
                             "stops learning; squash with tanh, then map [-1, 1] onto [low, high]")
    expect(actions.detach().numpy(), networks.squash_to_bounds(raw, low, high).detach().numpy(), what=name, atol=1e-5)
    passed(name, "tanh, then an affine map onto [low, high], with gradient")



def squash_to_bounds_edge_cases(student, seed: int = 0) -> None:
    """Check ``squash_to_bounds`` on other bounds than the visible check's: Pendulum's [-2, 2] with a
    batch of one, and two dimensions with bounds that are not symmetric, on saturated raw outputs.

    A solution that hard-codes the bounds or the action dimension passes the
    visible check and fails here.
    """
    name = "squash_to_bounds"
    generator = torch.Generator().manual_seed(seed)
    cases = [(torch.randn(1, 1, generator=generator), torch.tensor([-2.0]), torch.tensor([2.0])),
             (100 * torch.randn(16, 2, generator=generator), torch.tensor([0.0, -0.5]), torch.tensor([10.0, 0.25]))]
    for raw, low, high in cases:
        raw = raw.requires_grad_()
        where = f"{name} with low={low.tolist()}, high={high.tolist()} on raw outputs of shape {tuple(raw.shape)}"
        actions = run_student(student, raw, low, high)
        if not isinstance(actions, torch.Tensor) or actions.shape != raw.shape:
            shape = tuple(actions.shape) if isinstance(actions, torch.Tensor) else type(actions).__name__
            raise AssertionError(f"{where}: return a tensor of the raw output's shape {tuple(raw.shape)}, got "
                                 f"{shape}; take the bounds from the low and high arguments")
        if not actions.requires_grad:
            raise AssertionError(f"{where}: the actions carry no gradient; use torch operations (torch.tanh)")
        expect(actions.detach().numpy(), networks.squash_to_bounds(raw, low, high).detach().numpy(), what=where,
               atol=1e-5)
    passed(name, "other bounds, one and two dimensions, saturated outputs")


def critic_value(student, seed: int = 0) -> None:
    """Check ``critic_value(critic_body, observations, actions) -> (batch,)``."""
    name = "critic_value"
    torch.manual_seed(seed)
    body = networks.mlp([3 + 2, 8, 1])
    observations, actions = torch.randn(6, 3), torch.randn(6, 2)
    q = run_student(student, body, observations, actions)
    if not isinstance(q, torch.Tensor) or q.shape != (6,):
        shape = tuple(q.shape) if isinstance(q, torch.Tensor) else type(q).__name__
        raise AssertionError(f"{name}: return one value per row, shape (6,), got {shape}; .squeeze(1) the "
                             "body's (batch, 1) output")
    expect(q.detach().numpy(), networks.critic_value(body, observations, actions).detach().numpy(), what=name,
           atol=1e-6, mistakes={"puts the action before the state; the body was built for [state, action] rows":
                                body(torch.cat([actions, observations], dim=1)).squeeze(1).detach().numpy()})
    passed(name, "Q(s, a) from the concatenated [state, action] row")


def _actor_critic(seed: int, obs_dim: int = 4, action_dim: int = 2):
    torch.manual_seed(seed)
    low, high = -2 * np.ones(action_dim), 2 * np.ones(action_dim)
    return networks.Actor(obs_dim, low, high, hidden=(16,)), networks.Critic(obs_dim, action_dim, hidden=(16,))


def ddpg_target(student, seed: int = 0) -> None:
    """Check ``ddpg_target(batch, target_actor, target_critic, gamma) -> (batch,)``."""
    name = "ddpg_target"
    batch = make_batch(seed, 12)
    batch = type(batch)(**{**vars(batch), "actions": torch.randn(12, 2)})
    target_actor, target_critic = _actor_critic(seed + 1)
    for p in list(target_actor.parameters()) + list(target_critic.parameters()):
        p.requires_grad_(True)  # so that a missing no_grad shows
    gamma = 0.9
    got = run_student(student, batch, target_actor, target_critic, gamma)
    with torch.no_grad():
        next_q = target_critic(batch.next_observations, target_actor(batch.next_observations))
        stored = target_critic(batch.next_observations, batch.actions)
    mistakes = {message: wrong.numpy() for message, wrong in masking_mistakes(batch, next_q, gamma).items()}
    mistakes["uses the stored action a; the target values the target actor's action mu'(s') in s'"] = (
        batch.rewards + gamma * (1 - batch.terminated) * stored).numpy()
    if not isinstance(got, torch.Tensor) or got.shape != (12,):
        raise AssertionError(f"{name}: return a tensor of shape (12,), one target per transition")
    if got.requires_grad:
        raise AssertionError(f"{name}: the target carries a gradient into the target networks; compute it under "
                             "torch.no_grad()")
    expect(got.numpy(), ddpg.ddpg_target(batch, target_actor, target_critic, gamma).numpy(), what=name, atol=1e-5,
           mistakes=mistakes)
    passed(name, "r + gamma (1 - terminated) Q'(s', mu'(s')), no gradient")


def actor_loss(student, seed: int = 0) -> None:
    """Check ``actor_loss(actor, critic, observations) -> scalar tensor``."""
    name = "actor_loss"
    actor, critic = _actor_critic(seed)
    observations = torch.randn(10, 4, generator=torch.Generator().manual_seed(seed))
    loss = run_student(student, actor, critic, observations)
    if not isinstance(loss, torch.Tensor) or loss.dim() != 0:
        raise AssertionError(f"{name}: return the loss as a scalar tensor (take the mean over the batch)")
    with torch.no_grad():
        q = critic(observations, actor(observations))
    expect(loss.item(), ddpg.actor_loss(actor, critic, observations).item(), what=name, atol=1e-5, mistakes={
        "has the wrong sign: the actor climbs the critic, so minimise -Q(s, mu(s))": q.mean().item(),
        "sums over the batch; take the mean, so the step size does not grow with the batch": -q.sum().item(),
    })
    actor.zero_grad()
    loss.backward()
    if all(p.grad is None or not p.grad.any() for p in actor.parameters()):
        raise AssertionError(f"{name}: no gradient reaches the actor; do not detach mu(s) or compute it under no_grad")
    passed(name, "-mean Q(s, mu(s)), with gradient into the actor")


def soft_update(student, seed: int = 0) -> None:
    """Check ``soft_update(target, source, tau)``: target <- tau * source + (1 - tau) * target, in place."""
    name = "soft_update"
    target, source = _actor_critic(seed)[1], _actor_critic(seed + 1)[1]
    for p in target.parameters():
        p.requires_grad_(False)
    before_target, before_source = copy.deepcopy(target.state_dict()), copy.deepcopy(source.state_dict())
    tau = 0.1
    returned = run_student(student, target, source, tau)
    if returned is not None and returned is not target:
        raise AssertionError(f"{name}: update the target in place (e.g. target_param.data.copy_(...)); a new "
                             "network returned is lost")
    if any(not torch.equal(v, before_source[k]) for k, v in source.state_dict().items()):
        raise AssertionError(f"{name}: it changed the source (online) network; only the target moves")
    got = np.concatenate([v.flatten().numpy() for v in target.state_dict().values()])
    t0 = np.concatenate([v.flatten().numpy() for v in before_target.values()])
    s0 = np.concatenate([v.flatten().numpy() for v in before_source.values()])
    if np.array_equal(got, t0):
        raise AssertionError(f"{name}: the target did not change; update its parameters in place")
    expect(got, tau * s0 + (1 - tau) * t0, what=name, atol=1e-6, mistakes={
        "applies tau the wrong way round: the target keeps 1 - tau of itself and takes tau of the source":
            (1 - tau) * s0 + tau * t0,
        "copies the source (a hard update); a soft update moves only a fraction tau": s0,
    })
    if any(p.requires_grad for p in target.parameters()):
        raise AssertionError(f"{name}: the target's parameters now require gradients; update them under "
                             "torch.no_grad() or through .data")
    passed(name, "target <- tau source + (1 - tau) target, in place")


def ou_step(student, seed: int = 0) -> None:
    """Check ``ou_step(state, theta, mu, sigma, dt, rng) -> next state``."""
    name = "ou_step"
    state, theta, mu, sigma, dt = np.array([0.5, -1.0, 2.0]), 0.15, 0.3, 0.2, 0.01
    got = run_student(student, state.copy(), theta, mu, sigma, dt, np.random.default_rng(seed))
    if np.shape(got) != state.shape:
        raise AssertionError(f"{name}: return the next state, shape {state.shape}")
    draw = np.random.default_rng(seed).normal(size=state.shape)
    drift = theta * (mu - state) * dt
    expect(got, noise.ou_step(state, theta, mu, sigma, dt, np.random.default_rng(seed)), what=name, atol=1e-9,
           mistakes={
               "does not scale the noise by sqrt(dt)": state + drift + sigma * draw,
               "scales the noise by dt; Brownian increments grow with sqrt(dt)": state + drift + sigma * dt * draw,
               "the drift pushes away from mu; it is theta (mu - x) dt": state - drift + sigma * np.sqrt(dt) * draw,
               "forgets the drift, so the noise is a random walk that wanders off": state + sigma * np.sqrt(dt) * draw,
           })
    passed(name, "x + theta (mu - x) dt + sigma sqrt(dt) N(0, 1)")
