"""Answers of notebook 07's checks: the elite update, returns-to-go, REINFORCE's loss, generalised
advantages, PPO's clipped surrogate and its whole loss, with the formulas of the usual mistakes."""

from __future__ import annotations

import numpy as np
import torch

from rl_course.checks.policy_gradients import (
    advantage_inputs,
    elite_inputs,
    loss_inputs,
    ppo_loss_inputs,
    returns_inputs,
    surrogate_inputs,
)
from rl_course.lessons import policy_gradients


def elite_update(seed: int) -> dict:
    population, scores, fraction = elite_inputs(seed)
    n_elite = round(fraction * len(scores))
    order = np.argsort(scores)
    best, worst = population[order[-n_elite:]], population[order[:n_elite]]
    mean, std = policy_gradients.elite_update(population, scores, fraction)
    return {"mean": mean, "std": std, "one_mean": population[:4][np.argmax(scores[:4])],
            "mean_mistakes": {
                "keeps the lowest scores; the elite are the best, np.argsort(scores)[-n_elite:]": worst.mean(axis=0),
                "averages the whole population; refit on the elite alone": population.mean(axis=0),
                "averages over the parameters; take the mean of each parameter over the elite (axis=0)":
                    np.full(population.shape[1], best.mean())},
            "std_mistakes": {
                "is the elite's variance; return its standard deviation": best.var(axis=0),
                "is the sample standard deviation (ddof=1); use the elite's own, np.std's default":
                    best.std(axis=0, ddof=1),
                "keeps the lowest scores' spread; the elite are the best": worst.std(axis=0),
                "is the whole population's; refit on the elite alone": population.std(axis=0)}}


def returns_to_go(seed: int) -> dict:
    rewards, gamma = returns_inputs(seed)
    n = len(rewards)
    discounts = gamma ** np.arange(n)
    return {"expected": policy_gradients.returns_to_go(rewards, gamma), "mistakes": {
        "gives every step the episode's whole return; credit step t with the rewards from t on":
            np.full(n, np.sum(discounts * rewards)),
        "does not discount: G_t = r_t + gamma G_(t+1)": np.cumsum(rewards[::-1])[::-1],
        "discounts from the episode's start (gamma^k r_k); discount from step t, gamma^(k - t)":
            np.cumsum((discounts * rewards)[::-1])[::-1],
        "sums the rewards before step t; the return to go sums those after it, backwards from the end":
            np.array([np.sum(gamma ** np.arange(t, -1, -1) * rewards[:t + 1]) for t in range(n)]),
        "leaves out r_t: G_t = r_t + gamma G_(t+1) starts with the step's own reward":
            policy_gradients.returns_to_go(rewards, gamma) - rewards}}


def policy_gradient_loss(seed: int) -> dict:
    _, _, log_probs, returns, baselines = loss_inputs(seed)
    with torch.no_grad():
        advantages = returns - baselines
        return {"expected": policy_gradients.policy_gradient_loss(log_probs, returns, baselines).item(), "mistakes": {
            "has the wrong sign: the loss is minimised, so it is -log pi(a|s) (G - b)":
                (log_probs * advantages).mean().item(),
            "sums over the batch; take the mean": -(log_probs * advantages).sum().item(),
            "leaves out the baseline; weigh log pi(a|s) by G - b(s)": -(log_probs * returns).mean().item(),
            "adds the baseline; subtract it, G - b(s)": -(log_probs * (returns + baselines)).mean().item(),
            "weighs pi(a|s), not its logarithm; the log-derivative trick needs log pi":
                -(log_probs.exp() * advantages).mean().item()}}


def generalized_advantages(seed: int) -> dict:
    rewards, values, next_values, terminated, truncated, gamma, lam = advantage_inputs(seed)
    done = torch.maximum(terminated, truncated)

    def backwards(deltas, decay, ends):
        advantages, following = torch.zeros_like(deltas), torch.zeros_like(deltas[0])
        for t in reversed(range(len(deltas))):
            following = deltas[t] + decay * (1 - ends[t]) * following
            advantages[t] = following
        return advantages

    deltas = rewards + gamma * (1 - terminated) * next_values - values
    shifted = torch.cat([values[1:], next_values[-1:]])  # V(s_(t+1)) read off the next row: wrong at episode ends
    wrong = {
        "bootstraps from a terminal state: delta_t = r_t + gamma (1 - terminated_t) V(s_(t+1)) - V(s_t)":
            backwards(rewards + gamma * next_values - values, gamma * lam, done),
        "treats a truncation as a termination: a truncated step still bootstraps from next_values[t] (the time "
        "limit cut the episode, its last state has a future); mask the bootstrap with terminated alone":
            backwards(rewards + gamma * (1 - done) * next_values - values, gamma * lam, done),
        "sums across an episode's end; (1 - done_t), done_t = terminated or truncated, stops the sum":
            backwards(deltas, gamma * lam, torch.zeros_like(done)),
        "stops the sum only at terminations; a truncated episode ends there too (the next step is another "
        "episode's)": backwards(deltas, gamma * lam, terminated),
        "decays by gamma alone; the sum decays by gamma * lam": backwards(deltas, gamma, done),
        "decays by lam alone; the sum decays by gamma * lam": backwards(deltas, lam, done),
        "reads V(s_(t+1)) off the next row of values; use next_values[t], the value of step t's own next state "
        "(another episode's first state follows an episode's end)":
            backwards(rewards + gamma * (1 - terminated) * shifted - values, gamma * lam, done),
        "returns the returns A + V; return the advantages": backwards(deltas, gamma * lam, done) + values,
        "sums forwards; the advantage at t sums the deltas from t on, backwards from the rollout's end":
            torch.flip(backwards(torch.flip(deltas, [0]), gamma * lam, torch.flip(done, [0])), [0]),
    }
    expected = policy_gradients.generalized_advantages(rewards, values, next_values, terminated, truncated, gamma, lam)
    return {"expected": expected.numpy(), "mistakes": {message: value.numpy() for message, value in wrong.items()}}


def clipped_surrogate_loss(seed: int) -> dict:
    _, log_probs, old_log_probs, advantages, clip = surrogate_inputs(seed)
    with torch.no_grad():
        ratio = torch.exp(log_probs - old_log_probs)
        clipped = ratio.clamp(1 - clip, 1 + clip)
        return {"expected": policy_gradients.clipped_surrogate_loss(log_probs, old_log_probs, advantages,
                                                                     clip).item(), "mistakes": {
            "takes the max of the two terms; the min keeps the pessimistic one":
                -torch.max(ratio * advantages, clipped * advantages).mean().item(),
            "does not clip the ratio; clip it to [1 - clip, 1 + clip] inside the min":
                -(ratio * advantages).mean().item(),
            "uses the clipped term alone; take the min of the clipped and the unclipped terms":
                -(clipped * advantages).mean().item(),
            "clips the advantage; clip the ratio rho":
                -torch.min(ratio * advantages, ratio * advantages.clamp(1 - clip, 1 + clip)).mean().item(),
            "takes the ratio of the log-probabilities; rho = exp(log pi - log pi_old)":
                -torch.min((log_probs / old_log_probs) * advantages,
                           (log_probs / old_log_probs).clamp(1 - clip, 1 + clip) * advantages).mean().item(),
            "uses log pi - log pi_old as the ratio; rho = exp(log pi - log pi_old)":
                -torch.min((log_probs - old_log_probs) * advantages,
                           (log_probs - old_log_probs).clamp(1 - clip, 1 + clip) * advantages).mean().item(),
            "has the wrong sign: the loss is minus the objective":
                torch.min(ratio * advantages, clipped * advantages).mean().item(),
            "sums over the batch; take the mean": -torch.min(ratio * advantages, clipped * advantages).sum().item()}}


def ppo_loss(seed: int) -> dict:
    _, _, log_probs, old_log_probs, advantages, values, old_values, entropies, clip, value_coef, entropy_coef = \
        ppo_loss_inputs(seed)
    surrogate = policy_gradients.clipped_surrogate_loss
    with torch.no_grad():
        centred = advantages - advantages.mean()
        by_spread = {"sample": centred / (advantages.std() + 1e-8),
                     "population": centred / (advantages.std(correction=0) + 1e-8)}
        returns = advantages + old_values
        value_loss = (values - returns).pow(2).mean()
        bonus = entropy_coef * entropies.mean()
        answers = {}
        for spread, normalised in by_spread.items():
            policy_loss = surrogate(log_probs, old_log_probs, normalised, clip)
            loss = policy_loss + value_coef * value_loss - bonus
            answers[f"{spread}_std"] = {"loss": loss.item(), "policy_loss": policy_loss.item(),
                                        "value_loss": value_loss.item()}
            answers[f"{spread}_loss_mistakes"] = {
                "adds the entropy bonus; subtract it (- entropy_coef * entropy): minimising the loss must raise the "
                "entropy": (policy_loss + value_coef * value_loss + bonus).item(),
                "leaves out value_coef; the value loss enters weighted": (policy_loss + value_loss - bonus).item(),
                "leaves out entropy_coef; the entropy enters weighted": (policy_loss + value_coef * value_loss
                                                                          - entropies.mean()).item(),
                "leaves out the entropy bonus; subtract entropy_coef * mean entropy":
                    (policy_loss + value_coef * value_loss).item(),
                "subtracts the value loss; add it, weighted by value_coef":
                    (policy_loss - value_coef * value_loss - bonus).item()}
        sample = by_spread["sample"]
        answers["policy_mistakes"] = {
            "uses the advantages as they came; normalise them to mean 0 and std 1 for the surrogate":
                surrogate(log_probs, old_log_probs, advantages, clip).item(),
            "only centres the advantages; divide by their std as well": surrogate(log_probs, old_log_probs, centred,
                                                                                  clip).item(),
            "only scales the advantages; subtract their mean as well":
                surrogate(log_probs, old_log_probs, advantages / (advantages.std() + 1e-8), clip).item(),
            "has the wrong sign: the surrogate is maximised, so its loss is clipped_surrogate_loss as it is":
                -surrogate(log_probs, old_log_probs, sample, clip).item()}
        answers["value_mistakes"] = {
            "regresses V on returns from the normalised advantages; the returns are advantages + old_values, the "
            "advantages as they came": (values - (sample + old_values)).pow(2).mean().item(),
            "regresses V on the advantages; its target is the return, advantages + old_values":
                (values - advantages).pow(2).mean().item(),
            "regresses V on the old values; its target is the return, advantages + old_values":
                (values - old_values).pow(2).mean().item(),
            "halves the squared error; here the value loss is the mean squared error, value_coef weighs it":
                0.5 * value_loss.item(),
            "sums the squared errors; take their mean": (values - returns).pow(2).sum().item(),
            "takes the absolute error; the value loss is the mean squared error":
                (values - returns).abs().mean().item()}
        answers["one_sample_policy_loss"] = surrogate(log_probs[:1], old_log_probs[:1], advantages[:1], clip).item()
    return answers
