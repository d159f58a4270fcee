"""Answers of notebook 01's checks: the TD updates and the epsilon schedule."""

from __future__ import annotations

import numpy as np

from rl_course.checks.qlearning import EpisodeRules, draw_order_inputs, sarsa_inputs, schedule_settings, update_inputs
from rl_course.lessons import qlearning


def _moved_towards(target_of):
    """The Q(s, a) that a wrong target would give, with the right learning-rate step."""
    def wrong(q_table, args):
        old = q_table[args["state"], args["action"]]
        return old + args["alpha"] * (target_of(q_table, args) - old)
    return wrong


def _future(q_table, args, value_of_next):
    return 0.0 if args["terminated"] else args["gamma"] * value_of_next(q_table, args)


def _best_next(q_table, args):
    return q_table[args["next_state"]].max()


def _taken_next(q_table, args):
    return q_table[args["next_state"], args["next_action"]]


def _reversed_mask(q_table, args, value_of_next):
    return args["gamma"] * value_of_next(q_table, args) if args["terminated"] else 0.0


def _discounted_reward(q_table, args, value_of_next):
    return args["gamma"] * (args["reward"] + (0.0 if args["terminated"] else value_of_next(q_table, args)))


def _added(target_of):
    """The Q(s, a) of an update that adds alpha times the target instead of moving towards it."""
    def wrong(q_table, args):
        return q_table[args["state"], args["action"]] + args["alpha"] * target_of(q_table, args)
    return wrong


def _common_mistakes(value_of_next, from_state, target: str, written: str) -> dict:
    """The mistakes either TD update can make with its bootstrap ``value_of_next`` (``target`` in words,
    ``written`` as in r + gamma ...); ``from_state`` is that bootstrap taken at the current state."""
    return {
        "adds alpha times the target instead of moving towards it: Q(s, a) += alpha (target - Q(s, a))":
            _added(lambda q, args: args["reward"] + _future(q, args, value_of_next)),
        "drops the discount: the next state's value is multiplied by gamma":
            _moved_towards(lambda q, args: args["reward"] + (0.0 if args["terminated"] else value_of_next(q, args))),
        f"bootstraps from the current state s; the target uses the next state: {target}":
            _moved_towards(lambda q, args: args["reward"] + _future(q, args, from_state)),
        f"discounts the reward too; gamma multiplies only the next state's value, r + gamma {written}":
            _moved_towards(lambda q, args: _discounted_reward(q, args, value_of_next)),
        "the terminal mask is reversed: bootstrap when the episode goes on, and not when it terminated":
            _moved_towards(lambda q, args: args["reward"] + _reversed_mask(q, args, value_of_next)),
    }


Q_LEARNING_MISTAKES = {
    "bootstraps from a terminal state: when terminated, the target is just the reward":
        _moved_towards(lambda q, args: args["reward"] + args["gamma"] * _best_next(q, args)),
    "uses Q(s', a) for the next state; Q-learning bootstraps from max over a' of Q(s', a')":
        _moved_towards(lambda q, args: args["reward"] + _future(q, args, lambda q, a: q[a["next_state"], a["action"]])),
    "uses min over a' of Q(s', a'); the target takes the max":
        _moved_towards(lambda q, args: args["reward"] + _future(q, args, lambda q, a: q[a["next_state"]].min())),
    "bootstraps from the index of the best action (argmax); the target uses its value, max over a' of Q(s', a')":
        _moved_towards(lambda q, args: args["reward"] + _future(q, args, lambda q, a: q[a["next_state"]].argmax())),
    **_common_mistakes(_best_next, lambda q, a: q[a["state"]].max(), "max over a' of Q(s', a')", "max Q(s', .)"),
}

SARSA_MISTAKES = {
    "uses max over a' of Q(s', a'), which is Q-learning's target; SARSA uses Q(s', next_action)":
        _moved_towards(lambda q, args: args["reward"] + _future(q, args, _best_next)),
    "bootstraps from a terminal state: when terminated, the target is just the reward":
        _moved_towards(lambda q, args: args["reward"] + args["gamma"] * q[args["next_state"], args["next_action"]]),
    "uses Q(s', action) instead of Q(s', next_action)":
        _moved_towards(lambda q, args: args["reward"] + _future(q, args, lambda q, a: q[a["next_state"], a["action"]])),
    "uses the mean over next actions (Expected SARSA); SARSA uses Q(s', next_action), the action taken next":
        _moved_towards(lambda q, args: args["reward"] + _future(q, args, lambda q, a: q[a["next_state"]].mean())),
    **_common_mistakes(_taken_next, lambda q, a: q[a["state"], a["next_action"]], "Q(s', next_action)",
                       "Q(s', next_action)"),
}


def _update_answers(reference, mistakes: dict, with_next_action: bool, seed: int) -> dict:
    """Per test transition: the old and updated Q(s, a), the TD error, alpha, and each mistake's Q(s, a)."""
    old, updated, errors, alphas = [], [], [], []
    wrong = {message: [] for message in mistakes}
    for q_table, positional, args in update_inputs(seed, with_next_action):
        table = q_table.copy()
        errors.append(reference(table, *positional))
        s, a = args["state"], args["action"]
        old.append(q_table[s, a])
        updated.append(table[s, a])
        alphas.append(args["alpha"])
        for message, mistake in mistakes.items():
            wrong[message].append(mistake(q_table, args))
    return {"old": np.array(old), "updated": np.array(updated), "errors": np.array(errors),
            "alphas": np.array(alphas), "mistakes": {message: np.array(v) for message, v in wrong.items()}}


def epsilon_greedy_draws(seed: int) -> list[int]:
    rows, epsilon, generator = draw_order_inputs(seed)
    return [qlearning.epsilon_greedy(row, epsilon, generator) for row in rows]


def q_learning_update(seed: int) -> dict:
    return _update_answers(qlearning.q_learning_update, Q_LEARNING_MISTAKES, False, seed)


def sarsa_update(seed: int) -> dict:
    return _update_answers(qlearning.sarsa_update, SARSA_MISTAKES, True, seed)


def linear_epsilon(seed: int) -> list[dict]:
    """Per schedule: epsilon at every episode 0..n_episodes, and what each known mistake gives."""
    answers = []
    for n_episodes, start, end, fraction in schedule_settings(seed):
        episodes = np.arange(n_episodes + 1)
        unclamped = start + episodes / (fraction * n_episodes) * (end - start)
        # B023: schedule is called within this iteration only, with this iteration's start and end
        schedule = lambda progress: start + np.minimum(progress, 1) * (end - start)  # noqa: B023
        answers.append({
            "expected": np.array([qlearning.linear_epsilon(int(e), n_episodes, start, end, fraction)
                                  for e in episodes]),
            "mistakes": {
                "keeps falling after the decay: epsilon stays at `end` once the decay is over":
                    unclamped if fraction < 1 else np.nan,
                "decays over all n_episodes; it should reach `end` after decay_fraction * n_episodes":
                    start + episodes / n_episodes * (end - start),
                "runs from end to start; epsilon starts high (explore) and falls":
                    end + np.minimum(episodes / (fraction * n_episodes), 1) * (start - end),
                "is one episode late: at episode 0 epsilon is start, the decay has not begun":
                    schedule((episodes + 1) / (fraction * n_episodes)),
                "moves in one jump: // is integer division, use / for the fraction of the decay that is done":
                    schedule(episodes // (fraction * n_episodes)),
            }})
    return answers


def _sarsa_loop(env, n_episodes, alpha, gamma, seed, *, takes_next_action=True, update="sarsa", cut_is_terminal=False,
                chooses_in_next_state=True):
    """The reference SARSA loop, or one of its classic mistakes; returns the Q-table (epsilon 0.3)."""
    rng = np.random.default_rng(seed)
    q_table = np.zeros((env.observation_space.n, env.action_space.n))
    for episode in range(n_episodes):
        state, _ = env.reset(seed=seed + episode)
        action = qlearning.epsilon_greedy(q_table[state], 0.3, rng)
        done = False
        while not done:
            next_state, reward, terminated, truncated, _ = env.step(action)
            next_action = qlearning.epsilon_greedy(q_table[next_state if chooses_in_next_state else state], 0.3, rng)
            ended = terminated or truncated if cut_is_terminal else terminated
            if update == "sarsa":
                qlearning.sarsa_update(q_table, state, action, reward, next_state, next_action, ended, alpha, gamma)
            else:
                qlearning.q_learning_update(q_table, state, action, reward, next_state, ended, alpha, gamma)
            state = next_state
            action = next_action if takes_next_action else qlearning.epsilon_greedy(q_table[state], 0.3, rng)
            done = terminated or truncated
    return q_table


def train_sarsa(seed: int) -> list[dict]:
    """Per environment of the check: the reference's Q-table, returns and actions, and each mistake's Q-table."""
    answers = []
    for _, env, n_episodes, alpha, gamma in sarsa_inputs():
        recorded = EpisodeRules(env)  # the reference's actions, to tell a student where the draws part
        q_table, returns = qlearning.train_sarsa(recorded, n_episodes, alpha, gamma, lambda episode: 0.3, seed)
        # B023: loop is called within this iteration only, with this iteration's inputs
        loop = lambda **mistake: _sarsa_loop(env, n_episodes, alpha, gamma, seed, **mistake)  # noqa: B023
        answers.append({"q_table": q_table, "returns": returns, "actions": recorded.actions, "mistakes": {
            "takes another action than the one it bootstrapped from: the next step must take next_action":
                loop(takes_next_action=False),
            "learns off-policy: SARSA updates with sarsa_update and the next action, not q_learning_update":
                loop(update="q_learning"),
            "treats the time limit as terminal; pass `terminated` (not `terminated or truncated`) to the update":
                loop(cut_is_terminal=True),
            "chooses the next action in the current state; choose it in the next one, "
            "epsilon_greedy(q_table[next_state])":
                loop(chooses_in_next_state=False),
        }})
    return answers
