"""Solution checks: ``check.<lesson>(student_function)`` in a notebook's check cell.

Each check prints one line when the solution is right and raises an
AssertionError that names the likely mistake when it is not.
"""

from rl_course.checks.atari import frame_stack, nature_cnn, stack_window
from rl_course.checks.bipedal import deterministic_policy, fall_penalty, saved_agent_round_trip, vector_networks
from rl_course.checks.ddpg import (
    actor_loss,
    critic_value,
    ddpg_target,
    ou_step,
    soft_update,
    squash_to_bounds,
    squash_to_bounds_edge_cases,
)
from rl_course.checks.dqn import double_dqn_target, dqn_update, epsilon_greedy_action, hard_update, td_target
from rl_course.checks.qlearning import (
    epsilon_greedy,
    epsilon_greedy_edge_cases,
    linear_epsilon,
    q_learning_update,
    sarsa_update,
    train_q_learning,
    train_sarsa,
)
from rl_course.checks.td3 import (
    clipped_double_q_target,
    critic_step,
    exploration_action,
    grass_penalty,
    smoothed_target_action,
    td3_update,
)

__all__ = ["actor_loss", "clipped_double_q_target", "critic_step", "critic_value", "ddpg_target",
           "deterministic_policy", "double_dqn_target", "dqn_update", "epsilon_greedy", "epsilon_greedy_action",
           "epsilon_greedy_edge_cases", "exploration_action", "fall_penalty", "frame_stack", "grass_penalty",
           "hard_update", "linear_epsilon", "nature_cnn", "ou_step", "q_learning_update", "sarsa_update",
           "saved_agent_round_trip", "smoothed_target_action", "soft_update", "squash_to_bounds",
           "squash_to_bounds_edge_cases", "stack_window", "td3_update", "td_target", "train_q_learning", "train_sarsa",
           "vector_networks"]
