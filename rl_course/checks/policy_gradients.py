"""Checks for notebook 07: the cross-entropy method's elite update, returns-to-go, REINFORCE's loss
with a baseline, generalised advantage estimation, PPO's clipped surrogate and its whole loss."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from rl_course.checks._core import close, expect, passed, run_student
from rl_course.checks._key import answer


def elite_inputs(seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    """A population of 50 parameter vectors ``(50, 6)``, their scores ``(50,)`` and an elite fraction of 0.2."""
    rng = np.random.default_rng(seed)
    return rng.normal(size=(50, 6)), rng.normal(100, 30, size=50), 0.2


def elite_update(student, seed: int = 0) -> None:
    """Check ``elite_update(population, scores, elite_fraction) -> (mean, std)``."""
    name = "elite_update"
    population, scores, fraction = elite_inputs(seed)
    key = answer("policy_gradients.elite_update", seed=seed)
    kept = population.copy(), scores.copy()
    result = run_student(student, population, scores, fraction)
    if not (np.array_equal(population, kept[0]) and np.array_equal(scores, kept[1])):
        raise AssertionError(f"{name}: it changed the population or the scores in place; select the elite "
                             "without sorting the arrays themselves (np.argsort gives the order)")
    if not (isinstance(result, tuple) and len(result) == 2):
        raise AssertionError(f"{name}: return the pair (mean, std) of the elite")
    mean, std = (np.asarray(part, dtype=float) for part in result)
    if mean.shape != (6,) or std.shape != (6,):
        raise AssertionError(f"{name}: the mean and the std are per parameter, shape (6,) here; take them over "
                             f"the elite members (axis=0), got {mean.shape} and {std.shape}")
    expect(mean, key["mean"], what=f"{name}: the mean", mistakes=key["mean_mistakes"])
    expect(std, key["std"], what=f"{name}: the std", mistakes=key["std_mistakes"])
    one_mean, one_std = (np.asarray(part, dtype=float) for part in
                         run_student(student, population[:4], scores[:4], 0.1))
    if not (close(one_mean, key["one_mean"]) and close(one_std, np.zeros(6))):
        raise AssertionError(f"{name}: with 4 members and an elite fraction of 0.1 the elite is the best one "
                             "member (at least one): its parameters, with a std of 0")
    passed(name, "the mean and std of the best-scoring fraction, at least one member")


def returns_inputs(seed: int) -> tuple[np.ndarray, float]:
    """An episode of 8 rewards and gamma 0.9."""
    return np.random.default_rng(seed).normal(size=8).round(2), 0.9


def returns_to_go(student, seed: int = 0) -> None:
    """Check ``returns_to_go(rewards, gamma) -> (T,)``."""
    name = "returns_to_go"
    rewards, gamma = returns_inputs(seed)
    key = answer("policy_gradients.returns_to_go", seed=seed)
    got = run_student(student, rewards.copy(), gamma)
    if np.shape(got) != rewards.shape:
        raise AssertionError(f"{name}: return one return per step, shape {rewards.shape}, got {np.shape(got)}")
    expect(got, key["expected"], what=name, atol=1e-9, mistakes=key["mistakes"])
    if not close(run_student(student, np.array([2, 1, 0, 1]), 0.5), [2.625, 1.25, 0.5, 1.0]):
        raise AssertionError(f"{name}: integer rewards [2, 1, 0, 1] with gamma 0.5 give [2.625, 1.25, 0.5, 1.0]; "
                             "keep the returns as floats (np.zeros(len(rewards)) holds floats)")
    passed(name, "G_t = r_t + gamma G_(t+1), backwards from the episode's end")


def small_networks(seed: int) -> tuple[nn.Module, nn.Module, torch.Tensor, torch.Tensor]:
    """A policy over 3 actions and a value network on 4-number states, 16 states and the actions taken."""
    torch.manual_seed(seed)
    policy, value = nn.Linear(4, 3), nn.Linear(4, 1)
    generator = torch.Generator().manual_seed(seed)
    states = torch.randn(16, 4, generator=generator)
    actions = torch.randint(0, 3, (16,), generator=generator)
    return policy, value, states, actions


def loss_inputs(seed: int) -> tuple:
    """log pi(a|s) ``(16,)`` with gradient into the policy, returns ``(16,)``, baselines with gradient into
    the value."""
    policy, value, states, actions = small_networks(seed)
    log_probs = torch.log_softmax(policy(states), dim=1).gather(1, actions[:, None]).squeeze(1)
    returns = 10 + 5 * torch.randn(16, generator=torch.Generator().manual_seed(seed + 1))
    return policy, value, log_probs, returns, value(states).squeeze(1)


def backward_of_loss(name: str, loss, key: dict) -> None:
    """A policy loss as the answer key expects it, a scalar tensor with gradient; then its backward pass."""
    if not isinstance(loss, torch.Tensor) or loss.dim() != 0:
        raise AssertionError(f"{name}: return the loss as a scalar tensor (the mean over the batch)")
    expect(loss.item(), key["expected"], what=name, atol=1e-5, mistakes=key["mistakes"])
    if not loss.requires_grad:
        raise AssertionError(f"{name}: no gradient reaches the policy; keep log_probs as they come, with gradient")
    loss.backward()


def policy_gradient_loss(student, seed: int = 0) -> None:
    """Check ``policy_gradient_loss(log_probs, returns, baselines) -> scalar tensor``."""
    name = "policy_gradient_loss"
    policy, value, log_probs, returns, baselines = loss_inputs(seed)
    key = answer("policy_gradients.policy_gradient_loss", seed=seed)
    backward_of_loss(name, run_student(student, log_probs, returns, baselines), key)
    if any(p.grad is not None and p.grad.any() for p in value.parameters()):
        raise AssertionError(f"{name}: the loss sends gradient into the baseline's network; detach the baseline "
                             "(baselines.detach()): it centres the returns, and learns by its own regression")
    if all(p.grad is None or not p.grad.any() for p in policy.parameters()):
        raise AssertionError(f"{name}: no gradient reaches the policy; do not detach log_probs")
    passed(name, "-mean(log pi(a|s) (G - b)), the baseline without gradient")


def run_keeping_inputs(name: str, student, tensors, others, remedy: str):
    """The student's result on ``(*tensors, *others)``, refused where it wrote into one of the tensors (a rollout's
    own, in the library)."""
    kept = [tensor.clone() for tensor in tensors]
    result = run_student(student, *tensors, *others)
    if not all(torch.equal(tensor, before) for tensor, before in zip(tensors, kept)):
        raise AssertionError(f"{name}: it changed its inputs in place; {remedy}")
    return result


def advantage_inputs(seed: int) -> tuple:
    """A rollout of 6 steps in 3 environments: rewards, values, next values, terminated, truncated, gamma, lambda.

    Environment 0 terminates at step 2, environment 1 is truncated at step 3, environment 2 runs on.
    """
    generator = torch.Generator().manual_seed(seed)
    rewards, values, next_values = (torch.randn(6, 3, generator=generator) for _ in range(3))
    terminated, truncated = torch.zeros(6, 3), torch.zeros(6, 3)
    terminated[2, 0], truncated[3, 1] = 1.0, 1.0
    return rewards, values, next_values, terminated, truncated, 0.9, 0.8


def generalized_advantages(student, seed: int = 0) -> None:
    """Check ``generalized_advantages(rewards, values, next_values, terminated, truncated, gamma, lam)``,
    advantages ``(T, n_envs)``."""
    name = "generalized_advantages"
    inputs = advantage_inputs(seed)
    key = answer("policy_gradients.generalized_advantages", seed=seed)
    got = run_keeping_inputs(name, student, inputs[:5], inputs[5:],
                             "write the advantages into a new tensor (torch.zeros_like(rewards))")
    if not isinstance(got, torch.Tensor) or got.shape != (6, 3):
        raise AssertionError(f"{name}: return a tensor of the rollout's shape (T, n_envs) = (6, 3)")
    expect(got.detach().numpy(), key["expected"], what=name, atol=1e-5, mistakes=key["mistakes"])
    passed(name, "deltas with the termination mask, summed backwards by gamma lambda within each episode")


def surrogate_inputs(seed: int) -> tuple:
    """A policy, log pi(a|s) ``(16,)`` with gradient, old log-probabilities near them (with a gradient that must not
    be used), advantages of both signs ``(16,)`` and the clip 0.2."""
    policy, _, states, actions = small_networks(seed)
    log_probs = torch.log_softmax(policy(states), dim=1).gather(1, actions[:, None]).squeeze(1)
    generator = torch.Generator().manual_seed(seed + 2)
    old_log_probs = (log_probs.detach() + 0.4 * torch.randn(16, generator=generator)).requires_grad_()
    return policy, log_probs, old_log_probs, torch.randn(16, generator=generator), 0.2


def clipped_surrogate_loss(student, seed: int = 0) -> None:
    """Check ``clipped_surrogate_loss(log_probs, old_log_probs, advantages, clip) -> scalar tensor``."""
    name = "clipped_surrogate_loss"
    _, log_probs, old_log_probs, advantages, clip = surrogate_inputs(seed)
    key = answer("policy_gradients.clipped_surrogate_loss", seed=seed)
    backward_of_loss(name, run_student(student, log_probs, old_log_probs, advantages, clip), key)
    if old_log_probs.grad is not None and old_log_probs.grad.any():
        raise AssertionError(f"{name}: gradient flows into the old policy's log-probabilities; they are data: "
                             "old_log_probs.detach()")
    passed(name, "-mean(min(rho A, clip(rho, 1 - eps, 1 + eps) A)), rho = exp(log pi - log pi_old)")


def ppo_loss_inputs(seed: int) -> tuple:
    """A policy and a value network, and a minibatch of 16 for PPO's loss: log pi(a|s) with gradient, old
    log-probabilities, advantages off centre and wide (so that normalising them matters), V(s) with gradient,
    the old values, the entropies; then clip 0.2, value_coef 0.5 and entropy_coef 0.1."""
    policy, log_probs, old_log_probs, _, clip = surrogate_inputs(seed)
    _, value, states, _ = small_networks(seed)
    generator = torch.Generator().manual_seed(seed + 3)
    advantages = 2.0 + 5.0 * torch.randn(16, generator=generator)
    old_values = 10.0 + torch.randn(16, generator=generator)
    entropies = 0.5 + torch.rand(16, generator=generator)
    return (policy, value, log_probs, old_log_probs.detach(), advantages, value(states).squeeze(1), old_values,
            entropies, clip, 0.5, 0.1)


def ppo_loss(student, seed: int = 0) -> None:
    """Check ``ppo_loss(log_probs, old_log_probs, advantages, values, old_values, entropies, clip, value_coef,
    entropy_coef) -> (loss, policy_loss, value_loss)``."""
    name = "ppo_loss"
    policy, value, *inputs = ppo_loss_inputs(seed)
    key = answer("policy_gradients.ppo_loss", seed=seed)
    result = run_keeping_inputs(name, student, inputs[:6], inputs[6:], "advantages -= ... changes the rollout's "
                                "own tensor: normalise into a new tensor")
    if not (isinstance(result, tuple) and len(result) == 3
            and all(isinstance(part, torch.Tensor) and part.dim() == 0 for part in result)):
        raise AssertionError(f"{name}: return three scalar tensors, (loss, policy_loss, value_loss)")
    loss, policy_loss, value_loss = result
    # the sample standard deviation (torch's default) and the population one (NumPy's) are both common
    spread = "population" if close(policy_loss.item(), key["population_std"]["policy_loss"], atol=1e-5) else "sample"
    expected = key[f"{spread}_std"]
    expect(value_loss.item(), expected["value_loss"], what=f"{name}: the value loss", atol=1e-5,
           mistakes=key["value_mistakes"])
    expect(policy_loss.item(), expected["policy_loss"], what=f"{name}: the policy loss", atol=1e-5,
           mistakes=key["policy_mistakes"])
    expect(loss.item(), expected["loss"], what=f"{name}: the whole loss", atol=1e-5,
           mistakes=key[f"{spread}_loss_mistakes"])
    if not loss.requires_grad:
        raise AssertionError(f"{name}: no gradient reaches the policy or the value; keep log_probs and values as "
                             "they come, with gradient")
    loss.backward()
    for network, what in ((policy, "the policy (log_probs)"), (value, "the value (values)")):
        if all(p.grad is None or not p.grad.any() for p in network.parameters()):
            raise AssertionError(f"{name}: no gradient reaches {what}; keep those inputs as they come, with gradient")
    one = run_student(student, *(tensor[:1] for tensor in inputs[:6]), *inputs[6:])
    if not all(torch.isfinite(part).all() for part in one):
        raise AssertionError(f"{name}: a minibatch of one sample gives a loss that is not finite: one advantage has "
                             "no spread to divide by (its std is nan); keep it as it is when len(advantages) < 2")
    expect(one[1].item(), key["one_sample_policy_loss"], what=f"{name}: the policy loss of one sample", atol=1e-5,
           mistakes={"normalises a single advantage; keep it as it is when len(advantages) < 2": 0.0})
    passed(name, "clipped surrogate on normalised advantages + c_v (V - (A + V_old))^2 - c_e entropy")
