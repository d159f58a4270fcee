"""Each notebook-07 check passes the right solution and names each typical mistake."""

import numpy as np
import pytest
import torch

from rl_course import check
from rl_course.lessons import policy_gradients as pg
from tests.conftest import caught

pytestmark = pytest.mark.usefixtures("edition")  # each test runs with the answer key and without


@pytest.mark.parametrize("check_function, solution", [
    (check.elite_update, pg.elite_update), (check.returns_to_go, pg.returns_to_go),
    (check.policy_gradient_loss, pg.policy_gradient_loss),
    (check.generalized_advantages, pg.generalized_advantages),
    (check.clipped_surrogate_loss, pg.clipped_surrogate_loss), (check.ppo_loss, pg.ppo_loss),
])
@pytest.mark.parametrize("seed", [0, 1])  # the visible check's inputs and the hidden test's
def test_each_check_accepts_the_solution(check_function, solution, seed, capsys):
    check_function(solution, seed=seed)
    assert capsys.readouterr().out.startswith("✔ ")


def elite(population, scores, fraction, pick=lambda order, n: order[-n:], spread=lambda e: e.std(axis=0),
          count=lambda fraction, size: max(1, round(fraction * size))):
    elite = population[pick(np.argsort(scores), count(fraction, len(scores)))]
    return elite.mean(axis=0), spread(elite)


def sorted_in_place(population, scores, fraction):
    order = np.argsort(scores)
    population[:], scores[:] = population[order], scores[order]
    return pg.elite_update(population, scores, fraction)


# the mistakes the elite_update check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (lambda p, s, f: elite(p, s, f, pick=lambda order, n: order[:n]), "keeps the lowest scores"),
    (lambda p, s, f: (p.mean(axis=0), p.std(axis=0)), "averages the whole population"),
    (lambda p, s, f: elite(p, s, f, spread=lambda e: e.var(axis=0)), "is the elite's variance"),
    (lambda p, s, f: elite(p, s, f, spread=lambda e: e.std(axis=0, ddof=1)), "sample standard deviation"),
    (lambda p, s, f: (elite(p, s, f)[0], p.std(axis=0)), "the std: is the whole population's"),
    (lambda p, s, f: (np.full(p.shape[1], elite(p, s, f)[0].mean()), elite(p, s, f)[1]), "averages over the param"),
    (lambda p, s, f: elite(p, s, f, count=lambda fraction, size: int(fraction * size)), "at least one"),
    (lambda p, s, f: elite(p, s, f)[0], "return the pair (mean, std)"),
    (lambda p, s, f: (p[np.argsort(s)[-10:]].mean(), p[np.argsort(s)[-10:]].std()), "per parameter, shape (6,)"),
    (sorted_in_place, "changed the population or the scores in place"),
])
def test_elite_update_names_the_mistake(mistake, phrase):
    caught(check.elite_update, mistake, phrase)


def returns_with(rewards, gamma, start=0.0, include_own=True, discount=True, dtype=float):
    returns, future = np.zeros(len(rewards), dtype=dtype), start
    for t in reversed(range(len(rewards))):
        future = rewards[t] + (gamma if discount else 1.0) * future
        returns[t] = future if include_own else future - rewards[t]
    return returns


# the mistakes the returns_to_go check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (lambda r, g: np.full(len(r), np.sum(g ** np.arange(len(r)) * r)), "the episode's whole return"),
    (lambda r, g: returns_with(r, g, discount=False), "does not discount"),
    (lambda r, g: np.cumsum((g ** np.arange(len(r)) * r)[::-1])[::-1], "discounts from the episode's start"),
    (lambda r, g: np.array([np.sum(g ** np.arange(t, -1, -1) * r[:t + 1]) for t in range(len(r))]),
     "sums the rewards before step t"),
    (lambda r, g: returns_with(r, g, include_own=False), "leaves out r_t"),
    (lambda r, g: returns_with(r, g, dtype=np.asarray(r).dtype), "keep the returns as floats"),
    (lambda r, g: returns_with(r, g)[:-1], "one return per step"),
])
def test_returns_to_go_names_the_mistake(mistake, phrase):
    caught(check.returns_to_go, mistake, phrase)


# the mistakes the policy_gradient_loss check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (lambda lp, g, b: (lp * (g - b.detach())).mean(), "has the wrong sign"),
    (lambda lp, g, b: -(lp * (g - b.detach())).sum(), "sums over the batch"),
    (lambda lp, g, b: -(lp * g).mean(), "leaves out the baseline"),
    (lambda lp, g, b: -(lp * (g + b.detach())).mean(), "adds the baseline"),
    (lambda lp, g, b: -(lp.exp() * (g - b.detach())).mean(), "weighs pi(a|s), not its logarithm"),
    (lambda lp, g, b: -(lp * (g - b)).mean(), "detach the baseline"),
    (lambda lp, g, b: -(lp * (g - b)).mean().detach(), "no gradient reaches the policy"),
    (lambda lp, g, b: -(lp * (g - b.detach())), "scalar tensor"),
])
def test_policy_gradient_loss_names_the_mistake(mistake, phrase):
    caught(check.policy_gradient_loss, mistake, phrase)


def advantages_with(rewards, values, next_values, terminated, truncated, gamma, lam, bootstrap_mask=True,
                    ends="done", decay=None, in_place=False, truncation_terminates=False):
    mask = (1 - terminated) if bootstrap_mask else 1.0
    if truncation_terminates:
        mask = 1 - torch.maximum(terminated, truncated)
    deltas = rewards + gamma * mask * next_values - values
    done = {"done": torch.maximum(terminated, truncated), "terminated": terminated,
            "never": torch.zeros_like(terminated)}[ends]
    decay = gamma * lam if decay is None else decay
    advantages = rewards if in_place else torch.zeros_like(rewards)
    following = torch.zeros_like(rewards[0])
    for t in reversed(range(len(rewards))):
        following = deltas[t] + decay * (1 - done[t]) * following
        advantages[t] = following
    return advantages


def forwards(rewards, values, next_values, terminated, truncated, gamma, lam):
    deltas = rewards + gamma * (1 - terminated) * next_values - values
    done = torch.maximum(terminated, truncated)
    advantages, running = torch.zeros_like(rewards), torch.zeros_like(rewards[0])
    for t in range(len(rewards)):
        running = deltas[t] + gamma * lam * (1 - done[t]) * running
        advantages[t] = running
    return advantages


def shifted_values(rewards, values, next_values, terminated, truncated, gamma, lam):
    following = torch.cat([values[1:], next_values[-1:]])
    return advantages_with(rewards, values, following, terminated, truncated, gamma, lam)


# the mistakes the generalized_advantages check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (lambda *a: advantages_with(*a, bootstrap_mask=False), "bootstraps from a terminal state"),
    (lambda *a: advantages_with(*a, truncation_terminates=True), "treats a truncation as a termination"),
    (lambda *a: advantages_with(*a, ends="never"), "sums across an episode's end"),
    (lambda *a: advantages_with(*a, ends="terminated"), "stops the sum only at terminations"),
    (lambda r, v, nv, te, tr, g, lam: advantages_with(r, v, nv, te, tr, g, lam, decay=g), "decays by gamma alone"),
    (lambda r, v, nv, te, tr, g, lam: advantages_with(r, v, nv, te, tr, g, lam, decay=lam), "decays by lam alone"),
    (shifted_values, "reads V(s_(t+1)) off the next row of values"),
    (lambda *a: pg.generalized_advantages(*a) + a[1], "returns the returns A + V"),
    (forwards, "sums forwards"),
    (lambda *a: advantages_with(*a, in_place=True), "changed its inputs in place"),
    (lambda *a: pg.generalized_advantages(*a)[:, 0], "shape (T, n_envs)"),
])
def test_generalized_advantages_names_the_mistake(mistake, phrase):
    caught(check.generalized_advantages, mistake, phrase)


def surrogate_with(log_probs, old, advantages, clip, combine=torch.min, ratio_of=lambda new, old: torch.exp(new - old),
                   clip_advantage=False, detach_old=True, reduce=torch.mean, sign=-1):
    old = old.detach() if detach_old else old
    ratio = ratio_of(log_probs, old)
    clipped = ratio * advantages.clamp(1 - clip, 1 + clip) if clip_advantage else ratio.clamp(1 - clip, 1 + clip) \
        * advantages
    return sign * reduce(combine(ratio * advantages, clipped))


# the mistakes the clipped_surrogate_loss check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (lambda *a: surrogate_with(*a, combine=torch.max), "takes the max of the two terms"),
    (lambda lp, old, adv, clip: -(torch.exp(lp - old.detach()) * adv).mean(), "does not clip the ratio"),
    (lambda lp, old, adv, clip: -(torch.exp(lp - old.detach()).clamp(1 - clip, 1 + clip) * adv).mean(),
     "uses the clipped term alone"),
    (lambda *a: surrogate_with(*a, clip_advantage=True), "clips the advantage"),
    (lambda *a: surrogate_with(*a, ratio_of=lambda new, old: new / old), "ratio of the log-probabilities"),
    (lambda *a: surrogate_with(*a, ratio_of=lambda new, old: new - old), "uses log pi - log pi_old as the ratio"),
    (lambda *a: surrogate_with(*a, sign=1), "has the wrong sign"),
    (lambda *a: surrogate_with(*a, reduce=torch.sum), "sums over the batch"),
    (lambda *a: surrogate_with(*a, detach_old=False), "old_log_probs.detach()"),
    (lambda *a: surrogate_with(*a).detach(), "no gradient reaches the policy"),
    (lambda *a: surrogate_with(*a, reduce=lambda x: x), "scalar tensor"),
])
def test_clipped_surrogate_loss_names_the_mistake(mistake, phrase):
    caught(check.clipped_surrogate_loss, mistake, phrase)


def ppo_loss_with(log_probs, old_log_probs, advantages, values, old_values, entropies, clip, value_coef,
                  entropy_coef, normalise="sample", returns_from="raw", entropy_sign=-1, value_error=None,
                  one_sample_guard=True, in_place=False):
    returns = (advantages if returns_from == "raw" else advantages - advantages) + old_values
    if normalise and (len(advantages) > 1 or not one_sample_guard):
        spread = advantages.std(correction=0 if normalise == "population" else 1)
        if in_place:
            advantages -= advantages.mean()
            advantages /= spread + 1e-8
        else:
            advantages = (advantages - advantages.mean()) / (spread + 1e-8)
    if returns_from == "normalised":
        returns = advantages + old_values
    policy_loss = pg.clipped_surrogate_loss(log_probs, old_log_probs, advantages, clip)
    value_loss = value_error(values, returns) if value_error else (values - returns).pow(2).mean()
    return policy_loss + value_coef * value_loss + entropy_sign * entropy_coef * entropies.mean(), policy_loss, \
        value_loss


@pytest.mark.parametrize("solution", [
    pg.ppo_loss,
    lambda *a: ppo_loss_with(*a, normalise="population"),  # NumPy's std, as some codebases normalise
    lambda *a: ppo_loss_with(*a, value_error=torch.nn.functional.mse_loss),
    lambda *a: ppo_loss_with(*a, value_error=lambda v, r: ((r - v) ** 2).mean()),
])
def test_ppo_loss_accepts_the_usual_idioms(solution, capsys):
    check.ppo_loss(solution)
    assert capsys.readouterr().out.startswith("✔ ")


# the mistakes the ppo_loss check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (lambda *a: ppo_loss_with(*a, normalise=None), "uses the advantages as they came"),
    (lambda *a: ppo_loss_with(*a, returns_from="normalised"), "returns from the normalised advantages"),
    (lambda *a: ppo_loss_with(*a, entropy_sign=1), "adds the entropy bonus"),
    (lambda *a: ppo_loss_with(*a, value_error=lambda v, r: 0.5 * (v - r).pow(2).mean()), "halves the squared error"),
    (lambda *a: ppo_loss_with(*a, value_error=lambda v, r: (v - a[4]).pow(2).mean()), "regresses V on the old values"),
    (lambda *a: ppo_loss_with(*a, value_error=lambda v, r: (v - a[2]).pow(2).mean()), "regresses V on the advantages"),
    (lambda *a: ppo_loss_with(*a, one_sample_guard=False), "a minibatch of one sample"),
    (lambda *a: ppo_loss_with(*a, in_place=True), "changed its inputs in place"),
    (lambda *a: ppo_loss_with(*a)[0], "return three scalar tensors"),
    (lambda *a: tuple(part.detach() for part in ppo_loss_with(*a)), "no gradient reaches the policy"),
])
def test_ppo_loss_names_the_mistake(mistake, phrase):
    caught(check.ppo_loss, mistake, phrase)
