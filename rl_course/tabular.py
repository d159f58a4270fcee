"""Tabular reinforcement learning: the lessons of notebook 01, written once.

The notebook's solutions are these functions, line for line (a test compares
their code), so the checks, the pretrained tables and later notebooks all run
the same code the student writes.

Shapes: a Q-table is ``(n_states, n_actions)``; a state is an ``int``.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np


def value_iteration(env: gym.Env, gamma: float, tolerance: float = 1e-10) -> np.ndarray:
    """The optimal Q-table Q* of a toy-text environment with known dynamics.

    Uses ``env.unwrapped.P[s][a]``: a list of ``(probability, next_state,
    reward, terminated)``. Repeats the Bellman optimality backup
    Q(s, a) <- sum_s' p(s'|s, a) [r + gamma * (1 - terminated) * max_a' Q(s', a')]
    until no entry moves by more than ``tolerance``. Returns ``(n_states, n_actions)``.
    """
    dynamics = getattr(env.unwrapped, "P", None)
    if dynamics is None:
        raise ValueError(f"{env.spec.id if env.spec else env} has no known dynamics "
                         "(env.unwrapped.P); value iteration needs a toy-text environment.")
    n_states, n_actions = env.observation_space.n, env.action_space.n
    expected_reward = np.zeros((n_states, n_actions))
    # continuing[s, a, s']: probability of reaching s' from (s, a) without the episode ending there
    continuing = np.zeros((n_states, n_actions, n_states))
    for state in range(n_states):
        for action in range(n_actions):
            for probability, next_state, reward, terminated in dynamics[state][action]:
                expected_reward[state, action] += probability * reward
                if not terminated:
                    continuing[state, action, next_state] += probability
    q_table = np.zeros((n_states, n_actions))
    while True:
        new_q = expected_reward + gamma * continuing @ q_table.max(axis=1)
        if np.abs(new_q - q_table).max() < tolerance:
            return new_q
        q_table = new_q


def greedy_policy(q_table: np.ndarray) -> Callable[[int], int]:
    """The policy that acts greedily on ``q_table`` (lowest index on ties, so it is deterministic)."""
    return lambda state: int(np.argmax(q_table[state]))
