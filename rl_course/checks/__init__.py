"""Solution checks: ``check.<lesson>(student_function)`` in a notebook's check cell.

Each check prints one line when the solution is right and raises an
AssertionError that names the likely mistake when it is not. A check's module
is imported when a notebook first asks for one of its checks, so that notebook
01's checks load none of the later notebooks' networks and environments.
"""

from __future__ import annotations

import importlib

MODULE_OF = {  # check -> the module of rl_course.checks that defines it
    "actor_loss": "ddpg",
    "clipped_double_q_target": "td3",
    "clipped_surrogate_loss": "policy_gradients",
    "critic_step": "td3",
    "critic_value": "ddpg",
    "ddpg_target": "ddpg",
    "deterministic_policy": "bipedal",
    "double_dqn_target": "dqn",
    "dqn_update": "dqn",
    "elite_update": "policy_gradients",
    "epsilon_greedy": "qlearning",
    "epsilon_greedy_action": "dqn",
    "epsilon_greedy_edge_cases": "qlearning",
    "exploration_action": "td3",
    "fall_penalty": "bipedal",
    "frame_stack": "atari",
    "generalized_advantages": "policy_gradients",
    "grass_penalty": "td3",
    "hard_update": "dqn",
    "linear_epsilon": "qlearning",
    "nature_cnn": "atari",
    "ou_step": "ddpg",
    "policy_gradient_loss": "policy_gradients",
    "ppo_loss": "policy_gradients",
    "q_learning_update": "qlearning",
    "returns_to_go": "policy_gradients",
    "sarsa_update": "qlearning",
    "saved_agent_round_trip": "bipedal",
    "smoothed_target_action": "td3",
    "soft_update": "dqn",
    "squash_to_bounds": "ddpg",
    "squash_to_bounds_edge_cases": "ddpg",
    "stack_window": "atari",
    "td3_update": "td3",
    "td_target": "dqn",
    "train_q_learning": "qlearning",
    "train_sarsa": "qlearning",
    "vector_networks": "bipedal",
}
__all__ = sorted(MODULE_OF)


def __getattr__(name: str):
    if name not in MODULE_OF:
        raise AttributeError(f"rl_course.checks has no check {name!r}; the checks are {', '.join(__all__)}")
    value = getattr(importlib.import_module(f"{__name__}.{MODULE_OF[name]}"), name)
    globals()[name] = value  # found directly from now on
    return value


def __dir__() -> list[str]:
    return __all__


def load_all() -> None:
    """Import every check now (the grader watches them all for changes); a name already bound stays as it is."""
    for name in __all__:
        if name not in globals():
            __getattr__(name)
