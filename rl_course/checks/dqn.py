"""Checks for notebook 02: acting from a Q-network, the TD targets, the update step, the target sync."""

from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rl_course import dqn
from rl_course.buffers import Batch
from rl_course.checks._core import expect, passed, run_student
from rl_course.networks import QNetwork


class _RecordingQNet(QNetwork):
    """A Q-network that remembers whether it ran with gradients enabled."""

    def forward(self, observations):
        self.grad_enabled = torch.is_grad_enabled()
        return super().forward(observations)


def _q_net(seed: int, obs_dim: int = 4, n_actions: int = 3, cls=QNetwork) -> nn.Module:
    torch.manual_seed(seed)
    return cls(obs_dim, n_actions, hidden=(16,))


def make_batch(seed: int, size: int = 12, obs_dim: int = 4, n_actions: int = 3) -> Batch:
    """A batch with every case: plain steps, terminations, truncations, and both at once."""
    generator = torch.Generator().manual_seed(seed)
    terminated = torch.tensor([0, 1, 0, 0, 1, 0] * (size // 6) + [0] * (size % 6), dtype=torch.float32)
    truncated = torch.tensor([0, 0, 1, 0, 1, 0] * (size // 6) + [0] * (size % 6), dtype=torch.float32)
    return Batch(torch.randn(size, obs_dim, generator=generator), torch.randint(n_actions, (size,), generator=generator),
                 torch.randn(size, generator=generator), torch.randn(size, obs_dim, generator=generator),
                 terminated, truncated)


# ----------------------------------------------------------------- acting
def epsilon_greedy_action(student, seed: int = 0) -> None:
    """Check ``epsilon_greedy_action(q_net, observation, epsilon, rng) -> int``."""
    name = "epsilon_greedy_action"
    q_net = _q_net(seed, cls=_RecordingQNet)
    observations = np.random.default_rng(seed).normal(size=(20, 4)).astype(np.float32)
    with torch.no_grad():
        greedy = q_net(torch.as_tensor(observations)).argmax(dim=1).numpy()
    rng = np.random.default_rng(seed)
    actions = [run_student(student, q_net, o, 0.0, rng) for o in observations]
    if not all(isinstance(a, (int, np.integer)) and not isinstance(a, bool) for a in actions):
        raise AssertionError(f"{name}: return the action as a Python int (int(q_values.argmax())), "
                             f"got {type(actions[0]).__name__}")
    if getattr(q_net, "grad_enabled", False):
        raise AssertionError(f"{name}: run the Q-network under torch.no_grad(): choosing an action needs no "
                             "gradient, and building one for every step is slow")
    def frequencies(epsilon, n=6000, generator_seed=seed):
        generator = np.random.default_rng(generator_seed)
        chosen = [run_student(student, q_net, observations[0], epsilon, generator) for _ in range(n)]
        return np.bincount(chosen, minlength=3) / n

    mixed = frequencies(0.3)
    best = int(greedy[0])
    if abs(mixed[best] - (0.3 + 0.7 / 3)) < 0.03:
        raise AssertionError(f"{name}: epsilon is the probability of exploring, not of acting greedily "
                             "(the comparison with epsilon is reversed)")
    if list(actions) == list(_argmin(q_net, observations)):
        raise AssertionError(f"{name}: with epsilon=0 it picks the action with the smallest Q-value; take the argmax")
    if list(actions) != list(greedy):
        raise AssertionError(f"{name}: with epsilon=0 it must pick argmax_a Q(s, a) for each observation; it "
                             f"disagreed on {int(np.sum(np.array(actions) != greedy))} of 20")
    if abs(mixed[best] - (0.7 + 0.3 / 3)) > 0.03:
        raise AssertionError(f"{name}: with epsilon=0.3 and 3 actions the greedy action should be chosen with "
                             f"probability 0.7 + 0.3/3 = 0.8, got {mixed[best]:.3f}")
    if np.abs(frequencies(1.0) - 1 / 3).max() > 0.03:
        raise AssertionError(f"{name}: with epsilon=1 every action should be equally likely")
    np.random.seed(seed + 1)
    torch.manual_seed(seed + 1)
    first = frequencies(0.5, n=300, generator_seed=seed + 2)
    np.random.seed(seed + 3)
    torch.manual_seed(seed + 3)
    if not np.array_equal(first, frequencies(0.5, n=300, generator_seed=seed + 2)):
        raise AssertionError(f"{name}: draw random numbers from the rng argument (not np.random, random or "
                             "torch), so that a seeded run is repeatable")
    passed(name, "greedy on Q(s, .) without gradient, explores with probability epsilon")


def _argmin(q_net, observations) -> np.ndarray:
    with torch.no_grad():
        return q_net(torch.as_tensor(observations)).argmin(dim=1).numpy()


# ----------------------------------------------------------------- targets
def masking_mistakes(batch, next_values, gamma):
    """The targets that the classic masking and discount mistakes produce, given the next-state values."""
    r, done, cut = batch.rewards, batch.terminated, batch.truncated
    return {
        "bootstraps from terminal states: multiply the next value by (1 - terminated)": r + gamma * next_values,
        "stops bootstrapping at truncation too: a time limit is not a terminal state, mask with terminated only":
            r + gamma * (1 - torch.clamp(done + cut, max=1)) * next_values,
        "the mask is reversed: bootstrap where the episode continues, (1 - terminated), not where it ended":
            r + gamma * done * next_values,
        "drops the discount gamma": r + (1 - done) * next_values,
        "masks with truncated instead of terminated: only termination ends the bootstrap":
            r + gamma * (1 - cut) * next_values,
    }


def _check_target(student_target, expected, name, mistakes, batch_size):
    if not isinstance(student_target, torch.Tensor):
        raise AssertionError(f"{name}: return a torch tensor of shape ({batch_size},), got {type(student_target).__name__}")
    if student_target.requires_grad:
        raise AssertionError(f"{name}: the target carries a gradient; compute it under torch.no_grad() (or "
                             ".detach() it): the loss must not push the target towards Q(s, a)")
    if tuple(student_target.shape) != (batch_size,):
        raise AssertionError(f"{name}: the target must have shape ({batch_size},), one value per transition, got "
                             f"{tuple(student_target.shape)}; .max(dim=1) returns (values, indices), take .values")
    expect(student_target.numpy(), expected.numpy(), what=name, atol=1e-5,
           mistakes={message: wrong.numpy() for message, wrong in mistakes.items()})


def td_target(student, seed: int = 0) -> None:
    """Check ``td_target(batch, target_q_net, gamma) -> (batch,)``."""
    name = "td_target"
    for size in (12, 1):
        batch, target_q_net, gamma = make_batch(seed, size), _q_net(seed + 1), 0.9
        with torch.no_grad():
            next_q = target_q_net(batch.next_observations)
        mistakes = masking_mistakes(batch, next_q.max(dim=1).values, gamma)
        mistakes["uses the mean over next actions; DQN takes the max"] = (
            batch.rewards + gamma * (1 - batch.terminated) * next_q.mean(dim=1))
        mistakes["uses the min over next actions; DQN takes the max"] = (
            batch.rewards + gamma * (1 - batch.terminated) * next_q.min(dim=1).values)
        got = run_student(student, batch, target_q_net, gamma)
        _check_target(got, dqn.td_target(batch, target_q_net, gamma), f"{name} (batch of {size})", mistakes, size)
    passed(name, "r + gamma (1 - terminated) max Q_target(s', .), bootstraps through truncation, no gradient")


def double_dqn_target(student, seed: int = 0) -> None:
    """Check ``double_dqn_target(batch, q_net, target_q_net, gamma) -> (batch,)``."""
    name = "double_dqn_target"
    batch, q_net, target_q_net, gamma = make_batch(seed, 30), _q_net(seed + 1), _q_net(seed + 2), 0.9
    with torch.no_grad():
        online, target = q_net(batch.next_observations), target_q_net(batch.next_observations)
    chosen = target.gather(1, online.argmax(dim=1, keepdim=True)).squeeze(1)
    mistakes = masking_mistakes(batch, chosen, gamma)
    future = lambda values: batch.rewards + gamma * (1 - batch.terminated) * values
    mistakes.update({
        "this is the plain DQN target (max of the target network); let the online network choose a'":
            future(target.max(dim=1).values),
        "the online network both chooses and values a'; value it with the target network": future(online.max(dim=1).values),
        "the networks are swapped: the online network chooses a', the target network values it":
            future(online.gather(1, target.argmax(dim=1, keepdim=True)).squeeze(1)),
    })
    got = run_student(student, batch, q_net, target_q_net, gamma)
    _check_target(got, dqn.double_dqn_target(batch, q_net, target_q_net, gamma), name, mistakes, 30)
    passed(name, "online network chooses a', target network values it")


# ----------------------------------------------------------------- the update step
def _one_step(q_net, batch, targets, max_grad_norm, *, loss_fn=F.smooth_l1_loss, zero_grad=True, clip=True,
              gather=True):
    """The parameters after one SGD step of a (possibly mistaken) update, on copies."""
    q_net = copy.deepcopy(q_net)
    optimizer = torch.optim.SGD(q_net.parameters(), lr=0.01)  # SGD, not Adam: Adam's step hides the gradient's scale
    for p in q_net.parameters():
        p.grad = torch.full_like(p, 0.5)  # a stale gradient that zero_grad must clear
    if zero_grad:
        optimizer.zero_grad()
    all_q = q_net(batch.observations)
    q = all_q.gather(1, batch.actions.unsqueeze(1)).squeeze(1) if gather else all_q.max(dim=1).values
    loss = loss_fn(q, targets)
    loss.backward()
    if clip:
        nn.utils.clip_grad_norm_(q_net.parameters(), max_grad_norm)
    optimizer.step()
    return torch.cat([p.detach().flatten() for p in q_net.parameters()]).numpy(), loss.item()


def dqn_update(student, seed: int = 0) -> None:
    """Check ``dqn_update(q_net, optimizer, batch, targets, max_grad_norm) -> float``."""
    name = "dqn_update"
    q_net, batch = _q_net(seed), make_batch(seed + 5, 32)
    targets = 50 * torch.randn(32, generator=torch.Generator().manual_seed(seed))  # large errors: clipping matters
    max_grad_norm = 0.01  # small enough that clipping changes every step
    huber, huber_loss = _one_step(q_net, batch, targets, max_grad_norm)
    mse, mse_loss = _one_step(q_net, batch, targets, max_grad_norm, loss_fn=F.mse_loss)
    student_net = copy.deepcopy(q_net)
    optimizer = torch.optim.SGD(student_net.parameters(), lr=0.01)
    for p in student_net.parameters():
        p.grad = torch.full_like(p, 0.5)
    loss = run_student(student, student_net, optimizer, batch, targets.clone(), max_grad_norm)
    after = torch.cat([p.detach().flatten() for p in student_net.parameters()]).numpy()
    before = torch.cat([p.detach().flatten() for p in q_net.parameters()]).numpy()
    if np.array_equal(after, before):
        raise AssertionError(f"{name}: the Q-network did not change; call loss.backward() and optimizer.step()")
    mistakes = {
        "forgets optimizer.zero_grad(): gradients of earlier steps are added to this one":
            _one_step(q_net, batch, targets, max_grad_norm, zero_grad=False)[0],
        "does not clip the gradient norm: call nn.utils.clip_grad_norm_(q_net.parameters(), max_grad_norm) "
        "between backward() and step()": _one_step(q_net, batch, targets, max_grad_norm, clip=False)[0],
        "fits max_a Q(s, a); the loss is on Q(s, a) of the action taken: q_net(obs).gather(1, actions.unsqueeze(1))":
            _one_step(q_net, batch, targets, max_grad_norm, gather=False)[0],
    }
    matches_mse = np.allclose(after, mse, atol=1e-6)
    if not matches_mse:
        expect(after, huber, what=f"{name}: the weights after one step", atol=1e-6, mistakes=mistakes)
    if not isinstance(loss, float):
        raise AssertionError(f"{name}: return the loss as a Python float (loss.item()), got {type(loss).__name__}")
    expect(loss, mse_loss if matches_mse else huber_loss, what=f"{name}'s returned loss", atol=1e-5)
    passed(name, "zero_grad, backward, clipped gradient, step on the TD error of the actions taken")


def hard_update(student, seed: int = 0) -> None:
    """Check ``hard_update(target, source)``: the target becomes an independent copy of the source."""
    name = "hard_update"
    source, target = _q_net(seed), _q_net(seed + 1)
    source_before = copy.deepcopy(source.state_dict())
    returned = run_student(student, target, source)
    if returned is not None and returned is not target:
        raise AssertionError(f"{name}: update the target network in place (target.load_state_dict(...)); "
                             "a new network returned is lost when the caller keeps its old target")
    for key, value in source.state_dict().items():
        if not torch.equal(value, source_before[key]):
            raise AssertionError(f"{name}: it changed the source (online) network; copy source -> target")
    for key, value in target.state_dict().items():
        if not torch.equal(value, source_before[key]):
            raise AssertionError(f"{name}: the target's {key} differs from the source's; copy every weight")
    with torch.no_grad():
        next(source.parameters()).add_(1.0)
    if torch.equal(next(source.parameters()), next(target.parameters())):
        raise AssertionError(f"{name}: the target shares its tensors with the source, so it follows every "
                             "step of the online network; copy the values (load_state_dict)")
    passed(name, "the target is an independent copy of the online network")
