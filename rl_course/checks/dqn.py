"""Checks for notebook 02: acting from a Q-network, the TD targets, the update step, the target sync."""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import nn

from rl_course.buffers import Batch
from rl_course.checks._core import close, equal, expect, passed, run_student, tensors_equal
from rl_course.checks._key import answer
from rl_course.devices import default_device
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
    return Batch(torch.randn(size, obs_dim, generator=generator),
                 torch.randint(n_actions, (size,), generator=generator),
                 torch.randn(size, generator=generator), torch.randn(size, obs_dim, generator=generator),
                 terminated, truncated)


# ----------------------------------------------------------------- acting
def epsilon_greedy_action(student, seed: int = 0) -> None:
    """Check ``epsilon_greedy_action(q_net, observation, epsilon, rng) -> int``."""
    name = "epsilon_greedy_action"
    q_net, observations = acting_inputs(seed, cls=_RecordingQNet)
    key = answer("dqn.epsilon_greedy_action", seed=seed)
    greedy = key["greedy"]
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

    mixed, uniform = frequencies(0.3), frequencies(1.0)
    best = int(greedy[0])
    if abs(mixed[best] - (0.3 + 0.7 / 3)) < 0.03:
        raise AssertionError(f"{name}: epsilon is the probability of exploring, not of acting greedily "
                             "(the comparison with epsilon is reversed)")
    if list(actions) == list(key["argmin"]):
        raise AssertionError(f"{name}: with epsilon=0 it picks the action with the smallest Q-value; take the argmax")
    if list(actions) != list(greedy):
        raise AssertionError(f"{name}: with epsilon=0 it must pick argmax_a Q(s, a) for each observation; it "
                             f"disagreed on {int(np.sum(np.array(actions) != greedy))} of 20")
    if uniform.min() == 0:
        raise AssertionError(f"{name}: with epsilon=1 it never chose action {int(uniform.argmin())}; draw the random "
                             "action from all q_net.n_actions actions")
    if abs(mixed[best] - (0.7 + 0.3 / 3)) > 0.03:
        raise AssertionError(f"{name}: with epsilon=0.3 and 3 actions the greedy action should be chosen with "
                             f"probability 0.7 + 0.3/3 = 0.8, got {mixed[best]:.3f}")
    if np.abs(uniform - 1 / 3).max() > 0.03:
        raise AssertionError(f"{name}: with epsilon=1 every action should be equally likely")
    np.random.seed(seed + 1)
    torch.manual_seed(seed + 1)
    first = frequencies(0.5, n=300, generator_seed=seed + 2)
    np.random.seed(seed + 3)
    torch.manual_seed(seed + 3)
    if not equal(first, frequencies(0.5, n=300, generator_seed=seed + 2)):
        raise AssertionError(f"{name}: draw random numbers from the rng argument (not np.random, random or "
                             "torch), so that a seeded run is repeatable")
    passed(name, "greedy on Q(s, .) without gradient, explores with probability epsilon")


def acting_inputs(seed: int, cls=QNetwork) -> tuple[nn.Module, torch.Tensor]:
    """The Q-network and the 20 observations ``(20, 4)`` that an acting check decides on, on the device the
    agents use (a GPU where there is one): the agent hands ``epsilon_greedy_action`` a tensor there."""
    device = default_device()
    observations = torch.as_tensor(np.random.default_rng(seed).normal(size=(20, 4)).astype(np.float32))
    return _q_net(seed, cls=cls).to(device), observations.to(device)


# ----------------------------------------------------------------- targets
def copy_of(batch: Batch) -> Batch:
    """A copy of every tensor of ``batch``: what it held before a student's function could write into it."""
    return Batch(**{field: value.clone() for field, value in vars(batch).items()})


def check_batch_unchanged(name: str, batch: Batch, before: Batch) -> None:
    """Refuse a target that wrote into the batch it was given (``targets = batch.rewards; targets += ...``)."""
    for field, value in vars(before).items():
        if not tensors_equal(getattr(batch, field), value):
            raise AssertionError(f"{name}: it changed the batch's {field} in place (targets = batch.{field} is no "
                                 f"copy, and += writes into it); compute a new tensor: batch.{field} + ...")


def _check_target(student_target, expected, name, mistakes, batch_size):
    if not isinstance(student_target, torch.Tensor):
        raise AssertionError(f"{name}: return a torch tensor of shape ({batch_size},), got "
                             f"{type(student_target).__name__}")
    if student_target.requires_grad:
        raise AssertionError(f"{name}: the target carries a gradient; compute it under torch.no_grad() (or "
                             ".detach() it): the loss must not push the target towards Q(s, a)")
    if tuple(student_target.shape) != (batch_size,):
        raise AssertionError(f"{name}: the target must have shape ({batch_size},), one value per transition, got "
                             f"{tuple(student_target.shape)}; .max(dim=1) returns (values, indices), take .values")
    expect(student_target.numpy(), expected, what=name, atol=1e-5, mistakes=mistakes)


def target_inputs(seed: int, size: int, double: bool) -> tuple:
    """A target check's batch, its network(s) and gamma: ``(batch, target_q_net, gamma)``, or with
    ``double`` ``(batch, q_net, target_q_net, gamma)``."""
    if double:
        return make_batch(seed, size), _q_net(seed + 1), _q_net(seed + 2), 0.9
    return make_batch(seed, size), _q_net(seed + 1), 0.9


def td_target(student, seed: int = 0) -> None:
    """Check ``td_target(batch, target_q_net, gamma) -> (batch,)``."""
    name = "td_target"
    for size in (12, 1):
        key = answer("dqn.td_target", seed=seed, size=size)
        batch, *networks = target_inputs(seed, size, double=False)
        before = copy_of(batch)
        got = run_student(student, batch, *networks)
        check_batch_unchanged(f"{name} (batch of {size})", batch, before)
        _check_target(got, key["expected"], f"{name} (batch of {size})", key["mistakes"], size)
    passed(name, "r + gamma (1 - terminated) max Q_target(s', .), bootstraps through truncation, no gradient")


def double_dqn_target(student, seed: int = 0) -> None:
    """Check ``double_dqn_target(batch, q_net, target_q_net, gamma) -> (batch,)``."""
    name = "double_dqn_target"
    key = answer("dqn.double_dqn_target", seed=seed, size=30)
    batch, *networks = target_inputs(seed, 30, double=True)
    before = copy_of(batch)
    got = run_student(student, batch, *networks)
    check_batch_unchanged(name, batch, before)
    _check_target(got, key["expected"], name, key["mistakes"], 30)
    passed(name, "online network chooses a', target network values it")


# ----------------------------------------------------------------- the update step
def update_inputs(seed: int) -> tuple:
    """An update check's Q-network, batch of 32, targets with large errors and a small clipping norm."""
    q_net, batch = _q_net(seed), make_batch(seed + 5, 32)
    targets = 50 * torch.randn(32, generator=torch.Generator().manual_seed(seed))  # large errors: clipping matters
    return q_net, batch, targets, 0.01  # a norm small enough that clipping changes every step


def fresh_sgd(q_net: nn.Module) -> torch.optim.Optimizer:
    """SGD, not Adam (Adam's step hides the gradient's scale), over gradients left by an earlier step."""
    optimizer = torch.optim.SGD(q_net.parameters(), lr=0.01)
    for p in q_net.parameters():
        p.grad = torch.full_like(p, 0.5)  # a stale gradient that zero_grad must clear
    return optimizer


def flat_parameters(q_net: nn.Module) -> np.ndarray:
    return torch.cat([p.detach().flatten() for p in q_net.parameters()]).numpy()


def dqn_update(student, seed: int = 0) -> None:
    """Check ``dqn_update(q_net, optimizer, batch, targets, max_grad_norm) -> float``."""
    name = "dqn_update"
    q_net, batch, targets, max_grad_norm = update_inputs(seed)
    key = answer("dqn.dqn_update", seed=seed)
    student_net = copy.deepcopy(q_net)
    loss = run_student(student, student_net, fresh_sgd(student_net), batch, targets.clone(), max_grad_norm)
    after = flat_parameters(student_net)
    if equal(after, flat_parameters(q_net)):
        raise AssertionError(f"{name}: the Q-network did not change; call optimizer.zero_grad() before "
                             "loss.backward() (not between backward and step), then optimizer.step()")
    matches_mse = close(after, key["mse"], atol=1e-6)
    if not matches_mse:
        expect(after, key["huber"], what=f"{name}: the weights after one step", atol=1e-6, mistakes=key["mistakes"])
    if not isinstance(loss, float):
        raise AssertionError(f"{name}: return the loss as a Python float (loss.item()), got {type(loss).__name__}")
    loss_name = "mse" if matches_mse else "huber"
    expect(loss, key[f"{loss_name}_loss"], what=f"{name}'s returned loss", atol=1e-5, mistakes={
        "sums the loss over the batch; take its mean (the default reduction), so that the step size does not grow "
        "with the batch": key[f"{loss_name}_sum"]})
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
        if not tensors_equal(value, source_before[key]):
            raise AssertionError(f"{name}: it changed the source (online) network; copy source -> target")
    for key, value in target.state_dict().items():
        if not tensors_equal(value, source_before[key]):
            raise AssertionError(f"{name}: the target's {key} differs from the source's; copy every weight")
    with torch.no_grad():
        next(source.parameters()).add_(1.0)
    if tensors_equal(next(source.parameters()), next(target.parameters())):
        raise AssertionError(f"{name}: the target shares its tensors with the source, so it follows every "
                             "step of the online network; copy the values (load_state_dict)")
    passed(name, "the target is an independent copy of the online network")


def soft_update_inputs(seed: int) -> tuple:
    """Two Q-networks, the target without gradients, and tau."""
    target, source = _q_net(seed), _q_net(seed + 1)
    for p in target.parameters():
        p.requires_grad_(False)
    return target, source, 0.1


def flat_state(state_dict: dict) -> np.ndarray:
    return np.concatenate([v.flatten().numpy() for v in state_dict.values()])


def soft_update(student, seed: int = 0) -> None:
    """Check ``soft_update(target, source, tau)``: target <- tau * source + (1 - tau) * target, in place."""
    name = "soft_update"
    target, source, tau = soft_update_inputs(seed)
    key = answer("dqn.soft_update", seed=seed)
    before_target, before_source = copy.deepcopy(target.state_dict()), copy.deepcopy(source.state_dict())
    returned = run_student(student, target, source, tau)
    if returned is not None and returned is not target:
        raise AssertionError(f"{name}: update the target in place (e.g. target_param.data.copy_(...)); a new "
                             "network returned is lost")
    if any(not tensors_equal(v, before_source[k]) for k, v in source.state_dict().items()):
        raise AssertionError(f"{name}: it changed the source (online) network; only the target moves")
    got = flat_state(target.state_dict())
    if equal(got, flat_state(before_target)):
        raise AssertionError(f"{name}: the target did not change; update its parameters in place")
    for parameter_name, value in target.state_dict().items():
        if tensors_equal(value, before_target[parameter_name]):
            raise AssertionError(f"{name}: the target's {parameter_name} did not move; update every parameter "
                                 "(is a return inside the loop?)")
    expect(got, key["expected"], what=name, atol=1e-6, mistakes=key["mistakes"])
    if any(p.requires_grad for p in target.parameters()):
        raise AssertionError(f"{name}: the target's parameters now require gradients; update them under "
                             "torch.no_grad() or through .data")
    passed(name, "target <- tau source + (1 - tau) target, in place")
