"""The checks that only hidden tests call: each catches a solution tuned to the visible check."""

import numpy as np
import pytest
import torch

from rl_course import check
from rl_course.lessons import ddpg, qlearning
from tests.conftest import caught


# ----------------------------------------------------------------- epsilon-greedy (notebook 01)
def four_actions(q_values, epsilon, rng):
    """Right for FrozenLake and for the visible check, which both have four actions."""
    if rng.random() < epsilon:
        return int(rng.integers(4))
    return int(rng.choice(np.flatnonzero(q_values == q_values.max())))


def maximum_from_zero(q_values, epsilon, rng):
    if rng.random() < epsilon:
        return int(rng.integers(len(q_values)))
    best, best_value = [0], 0.0
    for action, value in enumerate(q_values):
        if value > best_value:
            best, best_value = [action], value
        elif value == best_value:
            best.append(action)
    return int(rng.choice(best))


def first_of_ties(q_values, epsilon, rng):
    return int(rng.integers(len(q_values))) if rng.random() < epsilon else int(np.argmax(q_values))


@pytest.mark.parametrize("seed", [0, 1, 5])
def test_epsilon_greedy_edge_cases_accept_the_solution(seed, capsys):
    check.epsilon_greedy_edge_cases(qlearning.epsilon_greedy, seed=seed)
    assert capsys.readouterr().out == "✔ epsilon_greedy: any number of actions, negative Q-values, a single action\n"


def test_a_hard_coded_number_of_actions_passes_the_visible_check_only():
    check.epsilon_greedy(four_actions)
    caught(check.epsilon_greedy_edge_cases, four_actions, "with a single action", "range(len(q_values))")


@pytest.mark.parametrize("mistake, phrase", [
    (maximum_from_zero, "a search for the maximum that starts at 0"),
    (first_of_ties, "actions 0 and 2 should each be chosen half the time"),
])
def test_epsilon_greedy_edge_cases_name_the_mistake(mistake, phrase):
    caught(check.epsilon_greedy_edge_cases, mistake, phrase)


# ----------------------------------------------------------------- squashing into bounds (notebook 04)
def visible_bounds(raw, low, high):
    """Right for the visible check's bounds [-1, 0, 0] .. [1, 1, 2], whatever low and high are passed."""
    low, high = torch.tensor([-1.0, 0.0, 0.0]), torch.tensor([1.0, 1.0, 2.0])
    return low + (torch.tanh(raw) + 1) * (high - low) / 2


@pytest.mark.parametrize("seed", [0, 1, 5])
def test_squash_to_bounds_edge_cases_accept_the_solution(seed, capsys):
    check.squash_to_bounds_edge_cases(ddpg.squash_to_bounds, seed=seed)
    assert capsys.readouterr().out == "✔ squash_to_bounds: other bounds, one and two dimensions, saturated outputs\n"


def test_hard_coded_bounds_pass_the_visible_check_only():
    check.squash_to_bounds(visible_bounds)
    caught(check.squash_to_bounds_edge_cases, visible_bounds, "low=[-2.0], high=[2.0]", "take the bounds from")


@pytest.mark.parametrize("mistake, phrase", [
    (lambda raw, low, high: torch.tanh(raw) * high, "low=[0.0, -0.5], high=[10.0, 0.25]"),
    (lambda raw, low, high: ddpg.squash_to_bounds(raw, low, high).detach(), "carry no gradient"),
])
def test_squash_to_bounds_edge_cases_name_the_mistake(mistake, phrase):
    caught(check.squash_to_bounds_edge_cases, mistake, phrase)
