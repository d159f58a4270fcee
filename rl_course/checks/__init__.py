"""Solution checks: ``check.<lesson>(student_function)`` in a notebook's check cell.

Each check prints one line when the solution is right and raises an
AssertionError that names the likely mistake when it is not.
"""

from rl_course.checks.qlearning import (
    epsilon_greedy,
    linear_epsilon,
    q_learning_update,
    sarsa_update,
    train_q_learning,
)

__all__ = ["epsilon_greedy", "linear_epsilon", "q_learning_update", "sarsa_update", "train_q_learning"]
