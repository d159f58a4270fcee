"""The lessons of notebook 01, tabular Q-learning: the functions its TODO cells define, and nothing else.

The notebook's solutions are these, statement for statement (a test compares them). Shapes: a Q-table
is ``(n_states, n_actions)``; a state is an ``int``.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np


def epsilon_greedy(q_values: np.ndarray, epsilon: float, rng: np.random.Generator) -> int:
    """With probability ``epsilon`` a uniformly random action, else a greedy one.

    ``q_values``: ``(n_actions,)``, the Q-table row of the current state.
    Ties between greedy actions are broken at random: with ``argmax`` an
    all-zero table would always pick action 0 and never explore the others.
    The draws, in this order: ``rng.random()`` for the epsilon coin, then one
    ``rng.integers`` to explore or one ``rng.choice`` among the best to exploit
    (a seeded run's actions then come out the same in every solution).
    """
    if rng.random() < epsilon:
        return int(rng.integers(len(q_values)))
    best_actions = np.flatnonzero(q_values == q_values.max())
    return int(rng.choice(best_actions))


def q_learning_update(q_table, state, action, reward, next_state, terminated, alpha, gamma) -> float:
    """One Q-learning step on ``q_table`` (in place); returns the TD error.

    Target: r + gamma * max_a' Q(s', a'), or just r when s' is terminal.
    A time limit (truncation) is not terminal: the state still has a future,
    so the caller passes ``terminated``, never ``terminated or truncated``.
    """
    bootstrap = 0.0 if terminated else gamma * q_table[next_state].max()
    td_error = reward + bootstrap - q_table[state, action]
    q_table[state, action] += alpha * td_error
    return td_error


def sarsa_update(q_table, state, action, reward, next_state, next_action, terminated, alpha, gamma) -> float:
    """One SARSA step on ``q_table`` (in place); returns the TD error.

    Target: r + gamma * Q(s', a') with a' the action the agent will really take
    (on-policy), instead of Q-learning's greedy max (off-policy).
    """
    bootstrap = 0.0 if terminated else gamma * q_table[next_state, next_action]
    td_error = reward + bootstrap - q_table[state, action]
    q_table[state, action] += alpha * td_error
    return td_error


def linear_epsilon(episode: int, n_episodes: int, start: float = 1.0, end: float = 0.05,
                   decay_fraction: float = 0.5) -> float:
    """Epsilon falls linearly from ``start`` to ``end`` over the first
    ``decay_fraction`` of the ``n_episodes``, then stays at ``end``."""
    decay_episodes = decay_fraction * n_episodes
    progress = min(episode / decay_episodes, 1.0)
    return start + progress * (end - start)


def train_q_learning(env: gym.Env, n_episodes: int, alpha: float, gamma: float,
                     epsilon_at: Callable[[int], float], seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Q-learning for ``n_episodes``; returns the Q-table and each episode's return.

    ``epsilon_at(episode)`` gives the exploration rate of each episode.
    Episode ``i`` is reset with seed ``seed + i``, so a run is repeatable.
    Returns ``q_table`` ``(n_states, n_actions)`` and ``returns`` ``(n_episodes,)``.
    """
    rng = np.random.default_rng(seed)
    q_table = np.zeros((env.observation_space.n, env.action_space.n))
    returns = np.zeros(n_episodes)
    for episode in range(n_episodes):
        state, _ = env.reset(seed=seed + episode)
        epsilon = epsilon_at(episode)
        done = False
        while not done:
            action = epsilon_greedy(q_table[state], epsilon, rng)
            next_state, reward, terminated, truncated, _ = env.step(action)
            q_learning_update(q_table, state, action, reward, next_state, terminated, alpha, gamma)
            returns[episode] += reward
            state = next_state
            done = terminated or truncated
    return q_table, returns


def train_sarsa(env: gym.Env, n_episodes: int, alpha: float, gamma: float,
                epsilon_at: Callable[[int], float], seed: int) -> tuple[np.ndarray, np.ndarray]:
    """SARSA for ``n_episodes``, same contract as :func:`train_q_learning`.

    The next action is chosen *before* the update, because the SARSA target
    needs it; that action is then the one taken.
    """
    rng = np.random.default_rng(seed)
    q_table = np.zeros((env.observation_space.n, env.action_space.n))
    returns = np.zeros(n_episodes)
    for episode in range(n_episodes):
        state, _ = env.reset(seed=seed + episode)
        epsilon = epsilon_at(episode)
        action = epsilon_greedy(q_table[state], epsilon, rng)
        done = False
        while not done:
            next_state, reward, terminated, truncated, _ = env.step(action)
            next_action = epsilon_greedy(q_table[next_state], epsilon, rng)
            sarsa_update(q_table, state, action, reward, next_state, next_action, terminated, alpha, gamma)
            returns[episode] += reward
            state, action = next_state, next_action
            done = terminated or truncated
    return q_table, returns
