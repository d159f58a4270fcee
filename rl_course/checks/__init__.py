"""Solution checks: ``check.<lesson>(student_function)`` in a notebook's check cell.

Each check prints one line when the solution is right and raises an
AssertionError that names the likely mistake when it is not.
"""

from rl_course.checks.atari import frame_stack, nature_cnn
from rl_course.checks.ddpg import actor_loss, critic_value, ddpg_target, ou_step, soft_update, squash_to_bounds
from rl_course.checks.dqn import double_dqn_target, dqn_update, epsilon_greedy_action, hard_update, td_target
from rl_course.checks.qlearning import (
    epsilon_greedy,
    linear_epsilon,
    q_learning_update,
    sarsa_update,
    train_q_learning,
)

__all__ = ["frame_stack", "nature_cnn", "actor_loss", "critic_value", "ddpg_target", "double_dqn_target", "dqn_update", "epsilon_greedy",
           "epsilon_greedy_action", "hard_update", "linear_epsilon", "ou_step", "q_learning_update", "sarsa_update",
           "soft_update", "squash_to_bounds", "td_target", "train_q_learning"]
