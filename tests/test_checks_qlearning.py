"""Each notebook-01 check passes the right solution and names each typical mistake."""

import gymnasium as gym
import numpy as np
import pytest

from rl_course import check, tabular
from rl_course.lessons import qlearning
from tests.conftest import caught

pytestmark = pytest.mark.usefixtures("edition")  # each test runs with the answer key and without


# ----------------------------------------------------------------- epsilon-greedy
def test_epsilon_greedy_accepts_the_solution(capsys):
    check.epsilon_greedy(qlearning.epsilon_greedy)
    assert capsys.readouterr().out.startswith("✔ epsilon_greedy")


def test_epsilon_greedy_accepts_another_correct_solution():
    def by_choice(q_values, epsilon, rng):
        if rng.uniform() < epsilon:
            return int(rng.choice(len(q_values)))
        return int(rng.choice(np.where(np.isclose(q_values, np.max(q_values)))[0]))
    check.epsilon_greedy(by_choice)


def argmax_ties(q_values, epsilon, rng):
    return int(rng.integers(len(q_values))) if rng.random() < epsilon else int(np.argmax(q_values))


def reversed_epsilon(q_values, epsilon, rng):
    return qlearning.epsilon_greedy(q_values, 1 - epsilon, rng)


def explores_only_non_greedy(q_values, epsilon, rng):
    best = int(rng.choice(np.flatnonzero(q_values == q_values.max())))
    if rng.random() < epsilon:
        return int(rng.choice([a for a in range(len(q_values)) if a != best]))
    return best


def global_random(q_values, epsilon, rng):
    return qlearning.epsilon_greedy(q_values, epsilon, np.random.default_rng(np.random.randint(1 << 30)))


def returns_float(q_values, epsilon, rng):
    return float(qlearning.epsilon_greedy(q_values, epsilon, rng))


def never_explores(q_values, epsilon, rng):
    return qlearning.epsilon_greedy(q_values, 0.0, rng)


def minimises(q_values, epsilon, rng):
    return qlearning.epsilon_greedy(-q_values, epsilon, rng)


def breaks_ties_in_place(q_values, epsilon, rng):
    q_values += 1e-9 * rng.random(len(q_values))  # a tiny random nudge, written into the caller's Q-table
    return qlearning.epsilon_greedy(q_values, epsilon, rng)


def fresh_generator(q_values, epsilon, rng):
    return qlearning.epsilon_greedy(q_values, epsilon, np.random.default_rng())


def never_the_last_action(q_values, epsilon, rng):
    if rng.random() < epsilon:
        return int(rng.integers(len(q_values) - 1))
    return int(rng.choice(np.flatnonzero(q_values == q_values.max())))


def tie_break_first(q_values, epsilon, rng):  # right in distribution, its draws in another order
    tie_break = int(rng.choice(np.flatnonzero(q_values == q_values.max())))
    return int(rng.integers(len(q_values))) if rng.random() < epsilon else tie_break


# the mistakes the epsilon_greedy check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (argmax_ties, "ties are always broken"),
    (reversed_epsilon, "comparison with epsilon is reversed"),
    (explores_only_non_greedy, "from *all* actions"),
    (global_random, "from the rng argument"),
    (returns_float, "as an int"),
    (never_explores, "probability 0.8 + 0.2/4"),
    (minimises, "always pick the greedy action"),
    (breaks_ties_in_place, "it changed q_values"),
    (fresh_generator, "from the rng argument"),
    (never_the_last_action, "each other one with 0.05"),
    (tie_break_first, "another order than its docstring's"),
])
def test_epsilon_greedy_names_the_mistake(mistake, phrase):
    caught(check.epsilon_greedy, mistake, phrase)


def test_a_crash_names_the_function_and_inputs():
    def crashes(q_values, epsilon, rng):
        return q_values[10]
    caught(check.epsilon_greedy, crashes, "crashes(array(shape=(4,)), 0.0", "IndexError")


def test_unimplemented_todo_is_reported_as_such():
    def todo(q_values, epsilon, rng):
        raise NotImplementedError
    with pytest.raises(NotImplementedError):
        check.epsilon_greedy(todo)


# ----------------------------------------------------------------- Q-learning update
def bootstraps_terminal(q, s, a, r, s2, terminated, alpha, gamma):
    return qlearning.q_learning_update(q, s, a, r, s2, False, alpha, gamma)


def next_same_action(q, s, a, r, s2, terminated, alpha, gamma):
    target = r + (0 if terminated else gamma * q[s2, a])
    error = target - q[s, a]
    q[s, a] += alpha * error
    return error


def no_learning_rate(q, s, a, r, s2, terminated, alpha, gamma):
    error = r + (0 if terminated else gamma * q[s2].max()) - q[s, a]
    q[s, a] += error
    return error


def wrong_sign(q, s, a, r, s2, terminated, alpha, gamma):
    error = q[s, a] - (r + (0 if terminated else gamma * q[s2].max()))
    q[s, a] += alpha * error
    return error


def no_discount(q, s, a, r, s2, terminated, alpha, gamma):
    return qlearning.q_learning_update(q, s, a, r, s2, terminated, alpha, 1.0)


def adds_the_target(q, s, a, r, s2, terminated, alpha, gamma):
    target = r + (0 if terminated else gamma * q[s2].max())
    error = target - q[s, a]
    q[s, a] += alpha * target
    return error


def uses_min(q, s, a, r, s2, terminated, alpha, gamma):
    error = r + (0 if terminated else gamma * q[s2].min()) - q[s, a]
    q[s, a] += alpha * error
    return error


def copies_table(q, s, a, r, s2, terminated, alpha, gamma):
    q = q.copy()
    return qlearning.q_learning_update(q, s, a, r, s2, terminated, alpha, gamma)


def returns_nothing(q, s, a, r, s2, terminated, alpha, gamma):
    qlearning.q_learning_update(q, s, a, r, s2, terminated, alpha, gamma)


def returns_scaled_error(q, s, a, r, s2, terminated, alpha, gamma):
    return alpha * qlearning.q_learning_update(q, s, a, r, s2, terminated, alpha, gamma)


def updates_whole_row(q, s, a, r, s2, terminated, alpha, gamma):
    error = r + (0 if terminated else gamma * q[s2].max()) - q[s, a]
    q[s] += alpha * error
    return error


def bootstraps_from_the_current_state(q, s, a, r, s2, terminated, alpha, gamma):
    return qlearning.q_learning_update(q, s, a, r, s, terminated, alpha, gamma)


def bootstraps_from_the_argmax(q, s, a, r, s2, terminated, alpha, gamma):
    error = r + (0 if terminated else gamma * q[s2].argmax()) - q[s, a]
    q[s, a] += alpha * error
    return error


def discounts_the_reward(q, s, a, r, s2, terminated, alpha, gamma):
    error = gamma * (r + (0 if terminated else q[s2].max())) - q[s, a]
    q[s, a] += alpha * error
    return error


def reversed_terminal_mask(q, s, a, r, s2, terminated, alpha, gamma):
    return qlearning.q_learning_update(q, s, a, r, s2, not terminated, alpha, gamma)


def skips_terminal_transitions(q, s, a, r, s2, terminated, alpha, gamma):
    if terminated:
        return r - q[s, a]
    return qlearning.q_learning_update(q, s, a, r, s2, terminated, alpha, gamma)


def error_after_the_update(q, s, a, r, s2, terminated, alpha, gamma):
    target = r + (0 if terminated else gamma * q[s2].max())
    q[s, a] += alpha * (target - q[s, a])
    return target - q[s, a]


def test_q_learning_update_accepts_the_solution(capsys):
    check.q_learning_update(qlearning.q_learning_update)
    assert "✔ q_learning_update" in capsys.readouterr().out


# the mistakes the q_learning_update check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (bootstraps_terminal, "bootstraps from a terminal state"),
    (next_same_action, "uses Q(s', a)"),
    (no_learning_rate, "forgets the learning rate"),
    (wrong_sign, "wrong sign"),
    (no_discount, "drops the discount"),
    (uses_min, "uses min"),
    (adds_the_target, "adds alpha times the target"),
    (copies_table, "update it in place"),
    (returns_nothing, "return the TD error"),
    (returns_scaled_error, "returns alpha * TD error"),
    (updates_whole_row, "other than Q(state, action)"),
    (bootstraps_from_the_current_state, "bootstraps from the current state"),
    (bootstraps_from_the_argmax, "the index of the best action"),
    (discounts_the_reward, "discounts the reward"),
    (reversed_terminal_mask, "the terminal mask is reversed"),
    (skips_terminal_transitions, "on a terminal transition"),
    (error_after_the_update, "after the update"),
])
def test_q_learning_update_names_the_mistake(mistake, phrase):
    caught(check.q_learning_update, mistake, phrase)


# ----------------------------------------------------------------- SARSA update
def sarsa_with_max(q, s, a, r, s2, a2, terminated, alpha, gamma):
    return qlearning.q_learning_update(q, s, a, r, s2, terminated, alpha, gamma)


def sarsa_bootstraps_terminal(q, s, a, r, s2, a2, terminated, alpha, gamma):
    return qlearning.sarsa_update(q, s, a, r, s2, a2, False, alpha, gamma)


def sarsa_same_action(q, s, a, r, s2, a2, terminated, alpha, gamma):
    return qlearning.sarsa_update(q, s, a, r, s2, a, terminated, alpha, gamma)


def sarsa_no_discount(q, s, a, r, s2, a2, terminated, alpha, gamma):
    return qlearning.sarsa_update(q, s, a, r, s2, a2, terminated, alpha, 1.0)


def sarsa_from_the_current_state(q, s, a, r, s2, a2, terminated, alpha, gamma):
    return qlearning.sarsa_update(q, s, a, r, s, a2, terminated, alpha, gamma)


def sarsa_no_learning_rate(q, s, a, r, s2, a2, terminated, alpha, gamma):
    return qlearning.sarsa_update(q, s, a, r, s2, a2, terminated, 1.0, gamma)


def sarsa_wrong_sign(q, s, a, r, s2, a2, terminated, alpha, gamma):
    error = q[s, a] - (r + (0 if terminated else gamma * q[s2, a2]))
    q[s, a] += alpha * error
    return error


def sarsa_expected_value(q, s, a, r, s2, a2, terminated, alpha, gamma):
    error = r + (0 if terminated else gamma * q[s2].mean()) - q[s, a]
    q[s, a] += alpha * error
    return error


def sarsa_returns_nothing(q, s, a, r, s2, a2, terminated, alpha, gamma):
    qlearning.sarsa_update(q, s, a, r, s2, a2, terminated, alpha, gamma)


def sarsa_error_after_the_update(q, s, a, r, s2, a2, terminated, alpha, gamma):
    target = r + (0 if terminated else gamma * q[s2, a2])
    q[s, a] += alpha * (target - q[s, a])
    return target - q[s, a]


def test_sarsa_update_accepts_the_solution(capsys):
    check.sarsa_update(qlearning.sarsa_update)
    assert "✔ sarsa_update" in capsys.readouterr().out


# the mistakes the sarsa_update check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (sarsa_with_max, "Q-learning's target"),
    (sarsa_bootstraps_terminal, "bootstraps from a terminal state"),
    (sarsa_same_action, "instead of Q(s', next_action)"),
    (sarsa_no_discount, "drops the discount"),
    (sarsa_from_the_current_state, "bootstraps from the current state"),
    (sarsa_no_learning_rate, "forgets the learning rate"),
    (sarsa_wrong_sign, "wrong sign"),
    (sarsa_expected_value, "the mean over next actions"),
    (sarsa_returns_nothing, "return the TD error"),
    (sarsa_error_after_the_update, "after the update"),
])
def test_sarsa_update_names_the_mistake(mistake, phrase):
    caught(check.sarsa_update, mistake, phrase)


# ----------------------------------------------------------------- epsilon schedule
def never_clamped(episode, n_episodes, start, end, decay_fraction):
    return start + episode / (decay_fraction * n_episodes) * (end - start)


def decays_over_everything(episode, n_episodes, start, end, decay_fraction):
    return start + episode / n_episodes * (end - start)


def backwards(episode, n_episodes, start, end, decay_fraction):
    return qlearning.linear_epsilon(episode, n_episodes, end, start, decay_fraction)


def one_episode_late(episode, n_episodes, start, end, decay_fraction):
    return qlearning.linear_epsilon(episode + 1, n_episodes, start, end, decay_fraction)


def whole_steps(episode, n_episodes, start, end, decay_fraction):
    progress = min(episode // (decay_fraction * n_episodes), 1.0)  # integer division: 0 until the decay is over
    return start + progress * (end - start)


def default_bounds(episode, n_episodes, start, end, decay_fraction):
    return qlearning.linear_epsilon(episode, n_episodes, 1.0, 0.05, decay_fraction)


def test_linear_epsilon_accepts_the_solution(capsys):
    check.linear_epsilon(qlearning.linear_epsilon)
    assert "✔ linear_epsilon" in capsys.readouterr().out


# the mistakes the linear_epsilon check catches, and the phrase of its message
@pytest.mark.parametrize("mistake, phrase", [
    (never_clamped, "keeps falling"),
    (decays_over_everything, "decays over all n_episodes"),
    (backwards, "runs from end to start"),
    (one_episode_late, "one episode late"),
    (whole_steps, "integer division"),
    (default_bounds, "expected"),
])
def test_linear_epsilon_names_the_mistake(mistake, phrase):
    caught(check.linear_epsilon, mistake, phrase)


# ----------------------------------------------------------------- training loop
def loop(env, n_episodes, alpha, gamma, epsilon_at, seed, *, advance=True, done_is_terminal=False,
         use_schedule=True, seeded=True, accumulate=True, seeded_resets=True, stops_at_truncation=True,
         schedule_by_step=False, swaps_alpha_and_gamma=False, random_start=False, one_generator=True,
         explores=True):
    """The training loop with switches for the classic mistakes."""
    rng = np.random.default_rng(seed if seeded else None)
    q_table = rng.normal(size=(env.observation_space.n, env.action_space.n)) if random_start else (
        np.zeros((env.observation_space.n, env.action_space.n)))
    returns = np.zeros(n_episodes)
    if swaps_alpha_and_gamma:
        alpha, gamma = gamma, alpha
    steps = 0
    for episode in range(n_episodes):
        if not one_generator:
            rng = np.random.default_rng(seed)  # every episode draws the same random numbers again
        state, _ = env.reset(seed=seed + episode) if seeded_resets else env.reset()
        epsilon = epsilon_at(steps if schedule_by_step else episode) if use_schedule else 0.1
        done = False
        while not done:
            action = (qlearning.epsilon_greedy(q_table[state], epsilon, rng) if explores
                      else int(q_table[state].argmax()))
            next_state, reward, terminated, truncated, _ = env.step(action)
            end = terminated or truncated if done_is_terminal else terminated
            qlearning.q_learning_update(q_table, state, action, reward, next_state, end, alpha, gamma)
            returns[episode] = returns[episode] + reward if accumulate else reward
            if advance:
                state = next_state
            done = terminated or truncated if stops_at_truncation else terminated
            steps += 1
    return q_table, returns


def test_train_q_learning_accepts_the_solution(capsys):
    check.train_q_learning(qlearning.train_q_learning)
    assert "✔ train_q_learning" in capsys.readouterr().out
    check.train_q_learning(loop)


# the mistakes the train_q_learning check catches (as switches of ``loop``), and the phrase of its message
@pytest.mark.parametrize("switch, phrase", [
    (dict(advance=False), "state = next_state"),
    (dict(done_is_terminal=True), "treats the time limit as terminal"),
    (dict(use_schedule=False), "call epsilon_at(episode)"),
    (dict(seeded=False), "two runs with the same seed differ"),
    (dict(accumulate=False), "every return is 5"),
    (dict(seeded_resets=False), "env.reset(seed=seed + episode)"),
    (dict(stops_at_truncation=False), "after the episode ended"),
    (dict(schedule_by_step=True), "call epsilon_at(episode)"),
    (dict(swaps_alpha_and_gamma=True), "close to Q*"),
    (dict(random_start=True), "start from a Q-table of zeros"),
    (dict(one_generator=False), "close to Q*"),
    (dict(explores=False), "the Q-table is still all zeros"),
])
def test_train_q_learning_names_the_mistake(switch, phrase):
    caught(check.train_q_learning, lambda *args: loop(*args, **switch), phrase)


def test_train_q_learning_wants_a_pair():
    caught(check.train_q_learning, lambda *args: loop(*args)[0], "return the pair (q_table, returns)")


def sarsa_loop(env, n_episodes, alpha, gamma, epsilon_at, seed, *, takes_next_action=True, on_policy=True,
               cut_is_terminal=False, accumulate=True, seeded_resets=True, stops_at_truncation=True,
               next_action_from_next_state=True):
    """The SARSA loop with switches for its classic mistakes."""
    rng = np.random.default_rng(seed)
    q_table = np.zeros((env.observation_space.n, env.action_space.n))
    returns = np.zeros(n_episodes)
    for episode in range(n_episodes):
        state, _ = env.reset(seed=seed + episode) if seeded_resets else env.reset()
        epsilon = epsilon_at(episode)
        action = qlearning.epsilon_greedy(q_table[state], epsilon, rng)
        done = False
        while not done:
            next_state, reward, terminated, truncated, _ = env.step(action)
            next_action = qlearning.epsilon_greedy(q_table[next_state if next_action_from_next_state else state],
                                                 epsilon, rng)
            end = terminated or truncated if cut_is_terminal else terminated
            if on_policy:
                qlearning.sarsa_update(q_table, state, action, reward, next_state, next_action, end, alpha, gamma)
            else:
                qlearning.q_learning_update(q_table, state, action, reward, next_state, end, alpha, gamma)
            returns[episode] = returns[episode] + reward if accumulate else reward
            state = next_state
            action = next_action if takes_next_action else qlearning.epsilon_greedy(q_table[state], epsilon, rng)
            done = terminated or truncated if stops_at_truncation else terminated
    return q_table, returns


def test_train_sarsa_accepts_the_solution(capsys):
    check.train_sarsa(qlearning.train_sarsa)
    check.train_sarsa(sarsa_loop, seed=1)
    assert capsys.readouterr().out.count("✔ train_sarsa") == 2


# the mistakes the train_sarsa check catches (as switches of ``sarsa_loop``), and the phrase of its message
@pytest.mark.parametrize("switch, phrase", [
    (dict(takes_next_action=False), "the next step must take next_action"),
    (dict(on_policy=False), "learns off-policy"),
    (dict(cut_is_terminal=True), "treats the time limit as terminal"),
    (dict(accumulate=False), "the returns of the 50 episodes"),
    (dict(seeded_resets=False), "env.reset(seed=seed + episode)"),
    (dict(stops_at_truncation=False), "after the episode ended"),
    (dict(next_action_from_next_state=False), "chooses the next action in the current state"),
])
def test_train_sarsa_names_the_mistake(switch, phrase):
    caught(check.train_sarsa, lambda *args: sarsa_loop(*args, **switch), phrase)


def test_train_sarsa_that_draws_its_actions_elsewhere_is_told_the_order():
    def late(env, n_episodes, alpha, gamma, epsilon_at, seed):  # draws the first action inside the loop
        rng, q_table = np.random.default_rng(seed), np.zeros((env.observation_space.n, env.action_space.n))
        for episode in range(n_episodes):
            state, _ = env.reset(seed=seed + episode)
            done, action = False, None
            while not done:
                action = qlearning.epsilon_greedy(q_table[state], 0.3, rng) if action is None else action
                rng.random()  # an extra draw per step
                next_state, reward, terminated, truncated, _ = env.step(action)
                next_action = qlearning.epsilon_greedy(q_table[next_state], epsilon_at(episode), rng)
                qlearning.sarsa_update(q_table, state, action, reward, next_state, next_action, terminated, alpha,
                                       gamma)
                state, action, done = next_state, next_action, terminated or truncated
        return q_table, np.zeros(n_episodes)
    caught(check.train_sarsa, late, "your actions match the reference's up to episode 0, step ",
           "the same seed gives the same actions only if the draws come in the same order",
           "for the first action right after the reset")


def test_value_iteration_solves_frozenlake_4x4_exactly():
    """Bellman optimality holds at the fixed point, and the known start value of 4x4 slippery."""
    env = gym.make("FrozenLake-v1", map_name="4x4")
    q_star = tabular.value_iteration(env, gamma=0.99)
    for state, actions in env.unwrapped.P.items():
        for action, outcomes in actions.items():
            backup = sum(p * (r + (0 if t else 0.99 * q_star[s2].max())) for p, s2, r, t in outcomes)
            assert q_star[state, action] == pytest.approx(backup, abs=1e-8)
    assert q_star[0].max() == pytest.approx(0.5420, abs=1e-3)


def test_value_iteration_refuses_an_env_without_dynamics():
    with pytest.raises(ValueError, match="no known dynamics"):
        tabular.value_iteration(gym.make("CartPole-v1"), gamma=0.99)
