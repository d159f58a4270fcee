"""Checks for notebook 01: epsilon-greedy, the Q-learning and SARSA updates,
the epsilon schedule and the training loop."""

from __future__ import annotations

from typing import ClassVar

import gymnasium as gym
import numpy as np

from rl_course import tabular
from rl_course.checks._core import close, equal, expect, passed, run_student
from rl_course.checks._key import answer


# ----------------------------------------------------------------- epsilon-greedy
def epsilon_greedy(student, seed: int = 0) -> None:
    """Check ``epsilon_greedy(q_values, epsilon, rng) -> int``."""
    name = "epsilon_greedy"
    rng = np.random.default_rng(seed)
    q_values = np.array([0.0, 0.0, 5.0, 0.0])
    action = run_student(student, q_values.copy(), 0.0, rng)
    if not isinstance(action, (int, np.integer)) or isinstance(action, bool):
        raise AssertionError(f"{name}: return one action as an int, got {type(action).__name__} {action!r}")
    if not 0 <= action < len(q_values):
        raise AssertionError(f"{name}: action {action} is outside 0..{len(q_values) - 1}")

    given = q_values.copy()
    run_student(student, given, 0.5, rng)
    if not equal(given, q_values):
        raise AssertionError(f"{name}: it changed q_values; choosing an action must not modify the Q-table")

    def frequencies(values, epsilon, n=20_000, generator_seed=seed):
        generator = np.random.default_rng(generator_seed)
        actions = [run_student(student, values, epsilon, generator) for _ in range(n)]
        return np.bincount(actions, minlength=len(values)) / n

    mixed = frequencies(q_values, 0.2)
    p_greedy = mixed[2]  # the two classic mistakes first: they also fail the greedy test below
    if abs(p_greedy - 0.4) < 0.015:
        raise AssertionError(f"{name}: epsilon is the probability of exploring, not of acting greedily "
                             "(the comparison with epsilon is reversed)")
    if abs(p_greedy - 0.8) < 0.015:
        raise AssertionError(f"{name}: exploration never picks the greedy action; a random action is "
                             "drawn uniformly from *all* actions")

    greedy = frequencies(q_values, 0.0, n=200)
    if greedy[2] != 1.0:
        raise AssertionError(f"{name}: with epsilon=0 it must always pick the greedy action "
                             f"(here action 2 of {q_values}), it did so {greedy[2]:.0%} of the time")

    tied = frequencies(np.array([1.0, 3.0, 3.0, 0.0]), 0.0, n=2_000)
    if tied[1] == 1.0 or tied[2] == 1.0:
        raise AssertionError(f"{name}: ties are always broken the same way (np.argmax takes the first); "
                             "pick at random among all actions with the maximal Q-value")
    if tied[0] + tied[3] > 0 or not (0.4 < tied[1] < 0.6):
        raise AssertionError(f"{name}: with epsilon=0 and Q=[1, 3, 3, 0] actions 1 and 2 should each be "
                             f"chosen half the time, got frequencies {np.round(tied, 3).tolist()}")

    if abs(p_greedy - 0.85) > 0.015 or np.abs(mixed[[0, 1, 3]] - 0.05).max() > 0.01:
        raise AssertionError(f"{name}: with epsilon=0.2 and 4 actions the greedy action should be chosen "
                             f"with probability 0.8 + 0.2/4 = 0.85 and each other one with 0.05; got "
                             f"{np.round(mixed, 3).tolist()}")

    uniform = frequencies(q_values, 1.0)
    if np.abs(uniform - 0.25).max() > 0.015:
        raise AssertionError(f"{name}: with epsilon=1 every action should be equally likely, got "
                             f"{np.round(uniform, 3).tolist()}")

    np.random.seed(seed + 1)
    first = frequencies(q_values, 0.5, n=200, generator_seed=seed + 2)
    np.random.seed(seed + 3)
    second = frequencies(q_values, 0.5, n=200, generator_seed=seed + 2)
    if not equal(first, second):
        raise AssertionError(f"{name}: draw random numbers from the rng argument, not from np.random or "
                             "random, so that a seeded run is repeatable")
    rows, epsilon, generator = draw_order_inputs(seed)
    drawn = [run_student(student, row.copy(), epsilon, generator) for row in rows]
    if drawn != answer("qlearning.epsilon_greedy_draws", seed=seed):
        raise AssertionError(f"{name}: right in distribution, but it draws from rng in another order than its "
                             "docstring's: first rng.random() for the epsilon coin, then one rng.integers(n_actions) "
                             "to explore, or one rng.choice among the best actions to exploit (even when one is "
                             "best); the training checks replay that order")
    passed(name, "greedy, ties at random, explores with probability epsilon")


def draw_order_inputs(seed: int) -> tuple[np.ndarray, float, np.random.Generator]:
    """Q-rows of 4 actions, a tie in every other one, 0.5 as epsilon and a seeded generator: a sequence of
    actions that only the docstring's order of draws reproduces."""
    rows = np.array([[0.0, 2.0, 2.0, 1.0], [3.0, 0.0, 1.0, 2.0]] * 50)
    return rows, 0.5, np.random.default_rng(seed + 5)



def epsilon_greedy_edge_cases(student, seed: int = 0) -> None:
    """Check ``epsilon_greedy`` beyond the visible check's four actions: seven actions with
    negative Q-values, ties between negative maxima, and a state with a single action.

    A solution that hard-codes the number of actions, or starts its search for
    the maximum at 0, passes the visible check and fails here.
    """
    name = "epsilon_greedy"
    rng = np.random.default_rng(seed)
    single = np.array([-3.0])
    for epsilon in (0.0, 1.0):
        actions = {run_student(student, single.copy(), epsilon, rng) for _ in range(50)}
        if actions != {0}:
            raise AssertionError(f"{name}: with a single action (q_values={single.tolist()}) and epsilon={epsilon} "
                                 f"the only choice is action 0, got actions {sorted(actions)}; draw random actions "
                                 "from range(len(q_values)), not from a fixed number of actions")

    q_values = -10 + rng.permutation(7).astype(float)  # seven distinct negative values
    best = int(np.argmax(q_values))
    greedy = {run_student(student, q_values.copy(), 0.0, rng) for _ in range(50)}
    if greedy != {best}:
        raise AssertionError(f"{name}: with epsilon=0 and all-negative q_values={q_values.tolist()} it must pick "
                             f"action {best}, got actions {sorted(greedy)} (a search for the maximum that starts "
                             "at 0 never finds a negative one; use q_values.max())")

    n = 14_000
    uniform = np.bincount([run_student(student, q_values.copy(), 1.0, rng) for _ in range(n)], minlength=7) / n
    if len(uniform) != 7 or np.abs(uniform - 1 / 7).max() > 0.02:
        raise AssertionError(f"{name}: with 7 actions and epsilon=1 every action should be chosen with "
                             f"probability 1/7, got frequencies {np.round(uniform, 3).tolist()}; the number of "
                             "actions is len(q_values)")

    tied = np.array([-1.0, -5.0, -1.0])
    choices = np.bincount([run_student(student, tied.copy(), 0.0, rng) for _ in range(2_000)], minlength=3) / 2_000
    if choices[1] > 0 or not 0.4 < choices[0] < 0.6:
        raise AssertionError(f"{name}: with epsilon=0 and q_values={tied.tolist()} actions 0 and 2 should each be "
                             f"chosen half the time, got frequencies {np.round(choices, 3).tolist()}")
    passed(name, "any number of actions, negative Q-values, a single action")


# ----------------------------------------------------------------- TD updates
def _transitions(rng: np.random.Generator, n_states: int, n_actions: int):
    """Transitions covering the edge cases: terminal, self-loop, alpha=1, gamma=1."""
    cases = []
    for index in range(12):
        state, next_state = rng.integers(n_states, size=2)
        if index == 3:
            next_state = state
        cases.append(dict(state=int(state), action=int(rng.integers(n_actions)),
                          reward=float(rng.normal()), next_state=int(next_state),
                          terminated=bool(index % 3 == 1),
                          alpha=1.0 if index == 5 else float(rng.uniform(0.1, 0.9)),
                          gamma=1.0 if index == 7 else float(rng.uniform(0.5, 0.99))))
    return cases


def update_inputs(seed: int, with_next_action: bool) -> list[tuple[np.ndarray, list, dict]]:
    """The 12 test transitions of a TD-update check: ``(q_table, positional arguments, arguments by name)`` each."""
    rng = np.random.default_rng(seed)
    n_states, n_actions = 6, 3
    inputs = []
    for case in _transitions(rng, n_states, n_actions):
        q_table = rng.normal(size=(n_states, n_actions))
        args = dict(case, next_action=int(rng.integers(n_actions))) if with_next_action else dict(case)
        positional = [args[key] for key in ("state", "action", "reward", "next_state", "next_action",
                                            "terminated", "alpha", "gamma") if key in args]
        inputs.append((q_table, positional, args))
    return inputs


def _check_update(student, name: str, seed: int, with_next_action: bool) -> None:
    """Run a TD update on random tables; compare the updated Q(s, a) and the returned TD error.

    The values of all transitions are compared at once, so a mistake is named
    only when it explains every transition, not one by coincidence.
    """
    key = answer(f"qlearning.{name}", seed=seed)
    got, got_errors = [], []
    for q_table, positional, args in update_inputs(seed, with_next_action):
        student_table = q_table.copy()
        got_errors.append(run_student(student, student_table, *positional))
        s, a = args["state"], args["action"]
        where = (f"on the transition s={s}, a={a}, r={args['reward']:.3f}, s'={args['next_state']}, "
                 f"terminated={args['terminated']}")
        if equal(student_table, q_table) and args["terminated"]:
            raise AssertionError(f"{name}: Q(s, a) did not move {where}; on a terminal transition the target "
                                 "is just the reward, and Q(s, a) still moves a step alpha towards it")
        if equal(student_table, q_table):
            raise AssertionError(f"{name}: q_table was not changed {where}; update it in place "
                                 "(q_table[state, action] += ...), do not build a new table")
        others = np.ones_like(q_table, dtype=bool)
        others[s, a] = False
        if not equal(student_table[others], q_table[others]):
            raise AssertionError(f"{name}: it changed entries other than Q(state, action) {where}")
        got.append(student_table[s, a])
    old, alphas = key["old"], key["alphas"]
    wrong = dict(key["mistakes"])
    wrong["forgets the learning rate: Q(s, a) must move by alpha * TD error, not jump to the target"] = (
        old + key["errors"])
    wrong["the TD error has the wrong sign: it is target - Q(s, a), and Q(s, a) moves towards the target"] = (
        old - alphas * key["errors"])
    expect(got, key["updated"], what=f"{name}: the updated Q(s, a) on 12 test transitions", mistakes=wrong)
    if any(error is None for error in got_errors):
        raise AssertionError(f"{name}: return the TD error (target - old Q(s, a)); it returned None")
    expect(got_errors, key["errors"], what=f"{name}: the returned TD error", mistakes={
        "returns alpha * TD error; return the TD error itself": alphas * key["errors"],
        "returns the new Q(s, a); return the TD error": key["updated"],
        "returns the TD error after the update (target - new Q(s, a)); return the one that the update used":
            (1 - alphas) * key["errors"],
    })


def q_learning_update(student, seed: int = 0) -> None:
    """Check ``q_learning_update(q_table, state, action, reward, next_state, terminated, alpha, gamma)``."""
    _check_update(student, "q_learning_update", seed, with_next_action=False)
    passed("q_learning_update", "target r + gamma max Q(s', .), no bootstrap from terminal states")


def sarsa_update(student, seed: int = 0) -> None:
    """Check ``sarsa_update(q_table, state, action, reward, next_state, next_action, terminated, alpha, gamma)``."""
    _check_update(student, "sarsa_update", seed, with_next_action=True)
    passed("sarsa_update", "target r + gamma Q(s', a'), no bootstrap from terminal states")


# ----------------------------------------------------------------- epsilon schedule
def schedule_settings(seed: int) -> list[tuple[int, float, float, float]]:
    """``(n_episodes, start, end, decay_fraction)`` of the schedules a check tries: two fixed, one drawn."""
    rng = np.random.default_rng(seed)
    settings = [(1000, 1.0, 0.05, 0.5), (10, 0.5, 0.1, 1.0)]
    settings.append((int(rng.integers(50, 500)), float(rng.uniform(0.5, 1)), float(rng.uniform(0, 0.2)),
                     float(rng.uniform(0.2, 0.9))))
    return settings


def linear_epsilon(student, seed: int = 0) -> None:
    """Check ``linear_epsilon(episode, n_episodes, start, end, decay_fraction) -> float``."""
    name = "linear_epsilon"
    key = answer("qlearning.linear_epsilon", seed=seed)
    for (n_episodes, start, end, fraction), values in zip(schedule_settings(seed), key):
        got = [run_student(student, int(e), n_episodes, start, end, fraction) for e in range(n_episodes + 1)]
        expect(got, values["expected"], atol=1e-9,
               what=f"{name}(episode, n_episodes={n_episodes}, start={start:.3g}, end={end:.3g}, "
                    f"decay_fraction={fraction:.3g}) over episodes 0..{n_episodes}",
               mistakes=values["mistakes"])
    passed(name, "start -> end linearly, then constant")


# ----------------------------------------------------------------- training loop
class Corridor(gym.Env):
    """States 0..4 in a row; action 1 steps right, action 0 left; reaching 4 ends the episode with reward 1.

    ``P`` holds its dynamics in the toy-text format, so value iteration gives Q*.
    """

    observation_space = gym.spaces.Discrete(5)
    action_space = gym.spaces.Discrete(2)
    P: ClassVar[dict] = ({state: {action: [(1.0, min(max(state + 2 * action - 1, 0), 4),
                                           float(state == 3 and action == 1), state == 3 and action == 1)]
                                  for action in (0, 1)} for state in range(4)}
                         | {4: {action: [(1.0, 4, 0.0, True)] for action in (0, 1)}})

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position = 0
        return self.position, {}

    def step(self, action):
        self.position = max(self.position + (1 if action == 1 else -1), 0)
        terminated = self.position == 4
        return self.position, float(terminated), terminated, False, {}


class EndlessReward(gym.Env):
    """One state, reward 1 at every step, never terminates: only a time limit ends it."""

    observation_space = gym.spaces.Discrete(1)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return 0, {}

    def step(self, action):
        return 0, 1.0, False, False, {}


class EpisodeRules(gym.Wrapper):
    """Notes the seed of every reset, and refuses a step after the episode has ended.

    The check's environments are deterministic, so only the notes show a reset
    without its seed; and a loop that ignores ``truncated`` would step an endless
    episode forever instead of failing.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.reset_seeds, self.ended = [], True
        self.actions: list[list[int]] = []  # per episode, the actions taken: what the draws decided

    def reset(self, *, seed=None, options=None):
        self.reset_seeds.append(seed)
        self.actions.append([])
        self.ended = False
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        if self.ended:
            raise AssertionError("env.step() after the episode ended (or before the first reset): an episode ends "
                                 "when terminated or truncated, done = terminated or truncated")
        self.actions[-1].append(int(action))
        observation, reward, terminated, truncated, info = self.env.step(action)
        self.ended = terminated or truncated
        return observation, reward, terminated, truncated, info


def _check_reset_seeds(name: str, env: EpisodeRules, seed: int, n_episodes: int) -> None:
    if env.reset_seeds != [seed + episode for episode in range(n_episodes)]:
        raise AssertionError(f"{name}: reset episode i with env.reset(seed=seed + episode), so that a run on a random "
                             f"environment is repeatable; the resets got seeds {env.reset_seeds[:4]}...")


def train_q_learning(student, seed: int = 0) -> None:
    """Check ``train_q_learning(env, n_episodes, alpha, gamma, epsilon_at, seed) -> (q_table, returns)``."""
    name = "train_q_learning"
    corridor = EpisodeRules(gym.wrappers.TimeLimit(Corridor(), max_episode_steps=30))
    called = []

    def epsilon_at(episode):
        called.append(episode)
        return 0.3

    result = run_student(student, corridor, 300, 0.5, 0.9, epsilon_at, seed)
    if not (isinstance(result, tuple) and len(result) == 2):
        raise AssertionError(f"{name}: return the pair (q_table, returns), got {type(result).__name__}")
    q_table, returns = (np.asarray(part) for part in result)
    if q_table.shape != (5, 2):
        raise AssertionError(f"{name}: the Q-table must have shape (n_states, n_actions) = (5, 2) on a "
                             f"5-state, 2-action environment, got {q_table.shape}")
    if returns.shape != (300,):
        raise AssertionError(f"{name}: returns must hold one return per episode, shape (300,), got {returns.shape}")
    if sorted(set(called)) != list(range(300)):
        raise AssertionError(f"{name}: call epsilon_at(episode) for every episode 0..n_episodes-1 and use "
                             "it as the exploration rate")
    _check_reset_seeds(name, corridor, seed, 300)
    if not q_table.any():
        raise AssertionError(f"{name}: the Q-table is still all zeros after 300 episodes: the agent never reached the "
                             "goal; choose each action with epsilon_greedy(q_table[state], epsilon, rng), which "
                             "explores")
    if not q_table[1:].any():
        raise AssertionError(f"{name}: only the start state's Q-values changed; after each step the next "
                             "state becomes the current one (state = next_state)")
    if q_table[4].any():
        raise AssertionError(f"{name}: the terminal state's Q-values are not 0; start from a Q-table of zeros "
                             "(np.zeros) and never update from a state after the episode has ended")
    optimal = tabular.value_iteration(Corridor(), gamma=0.9)[:4]
    expect(q_table[:4], optimal, atol=0.02,
           what=f"{name}: after 300 episodes on a 5-state corridor (gamma=0.9) Q should be close to Q*")
    if not np.isin(returns, [0.0, 1.0]).all() or returns.sum() < 150:
        raise AssertionError(f"{name}: returns[episode] must be the sum of the episode's rewards (0 or 1 "
                             f"here, mostly 1 once learned); got values {np.unique(returns)[:5]}")

    endless = EpisodeRules(gym.wrappers.TimeLimit(EndlessReward(), max_episode_steps=5))
    q_table, returns = run_student(student, endless, 200, 0.5, 0.5, lambda episode: 0.5, seed)
    if not close(returns, np.full(200, 5.0)):
        raise AssertionError(f"{name}: with reward 1 per step and a 5-step time limit every return is 5, "
                             f"got {np.unique(returns)[:5]}")
    if np.asarray(q_table).min() < 1.9:
        raise AssertionError(f"{name}: it treats the time limit as terminal; pass `terminated` (not "
                             "`terminated or truncated`) to the update, so truncated episodes still bootstrap")

    again = [run_student(student, corridor, 50, 0.5, 0.9, lambda episode: 0.5, seed + 1) for _ in range(2)]
    if not all(equal(a, b) for a, b in zip(*again)):
        raise AssertionError(f"{name}: two runs with the same seed differ; draw every random number from "
                             "rng = np.random.default_rng(seed) and reset episode i with seed + i")
    passed(name, "converges to Q* on a corridor, bootstraps through time limits, repeatable")



def sarsa_inputs() -> list[tuple[str, gym.Env, int, float, float]]:
    """The environments a SARSA check trains on: ``(description, env, n_episodes, alpha, gamma)``, epsilon 0.3.

    The corridor learns something; the endless reward is cut by its time limit at every episode.
    """
    return [("on the corridor", gym.wrappers.TimeLimit(Corridor(), max_episode_steps=30), 200, 0.5, 0.9),
            ("with reward 1 per step and a 5-step time limit",
             gym.wrappers.TimeLimit(EndlessReward(), max_episode_steps=5), 50, 0.5, 0.5)]


def where_the_draws_part(actions: list[list[int]], reference: list[list[int]]) -> str:
    """What to look at when a training loop's Q-table is none the check knows: the first action where the
    student's run and the reference's part (the random draws then differ), or, if none, the update."""
    for episode, (taken, expected) in enumerate(zip(actions, reference)):
        for step, (mine, theirs) in enumerate(zip(taken, expected)):
            if mine != theirs:
                return (f"your actions match the reference's up to episode {episode}, step {step}, where you took "
                        f"action {mine} and the reference {theirs}. With one rng = np.random.default_rng(seed), the "
                        "same seed gives the same actions only if the draws come in the same order: one "
                        "epsilon_greedy(q_table[state], epsilon, rng) for the first action right after the reset, "
                        "one for each next action right after env.step, in the next state, before the update, and "
                        "no other draw from rng")
        if len(taken) != len(expected):
            return (f"your episode {episode} took {len(taken)} steps, the reference's {len(expected)}: an episode "
                    "ends when terminated or truncated")
    return ("your actions are the reference's, step for step, but your Q-table is not: look at the update (the "
            "SARSA target r + gamma * Q(s', a') with the next action taken, no bootstrap after termination)")


def train_sarsa(student, seed: int = 0) -> None:
    """Check ``train_sarsa(env, n_episodes, alpha, gamma, epsilon_at, seed) -> (q_table, returns)``."""
    name = "train_sarsa"
    key = answer("qlearning.train_sarsa", seed=seed)
    for (where, env, n_episodes, alpha, gamma), expected in zip(sarsa_inputs(), key):
        called = []

        def epsilon_at(episode):
            called.append(episode)  # noqa: B023  (epsilon_at is called within this iteration only)
            return 0.3

        env = EpisodeRules(env)
        result = run_student(student, env, n_episodes, alpha, gamma, epsilon_at, seed)
        if not (isinstance(result, tuple) and len(result) == 2):
            raise AssertionError(f"{name}: return the pair (q_table, returns), got {type(result).__name__}")
        q_table, returns = (np.asarray(part) for part in result)
        shape = (env.observation_space.n, env.action_space.n)
        if q_table.shape != shape or returns.shape != (n_episodes,):
            raise AssertionError(f"{name}: {where} return a {shape} Q-table and one return per episode "
                                 f"({n_episodes},), got {q_table.shape} and {returns.shape}")
        if sorted(set(called)) != list(range(n_episodes)):
            raise AssertionError(f"{name}: call epsilon_at(episode) for every episode 0..n_episodes-1 and use it")
        _check_reset_seeds(name, env, seed, n_episodes)
        what = f"{name}: the Q-table after {n_episodes} episodes {where} (epsilon 0.3, seed {seed})"
        if not any(close(q_table, table, 1e-9) for table in (expected["q_table"], *expected["mistakes"].values())):
            raise AssertionError(f"{what}: {where_the_draws_part(env.actions, expected['actions'])}")
        expect(q_table, expected["q_table"], atol=1e-9, mistakes=expected["mistakes"], what=what)
        expect(returns, expected["returns"], atol=1e-9,
               what=f"{name}: the returns of the {n_episodes} episodes {where}")
    passed(name, "on-policy: the next action chosen before the update is the one taken; bootstraps through time limits")
