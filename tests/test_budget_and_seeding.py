import os
import random
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch

import rl_course
from tests.conftest import ROOT


def test_budget_follows_the_environment_variable(monkeypatch):
    monkeypatch.setenv("RL_COURSE_BUDGET", "quick")
    assert rl_course.budget().pick(quick=1, full=2) == 1
    monkeypatch.setenv("RL_COURSE_BUDGET", "FULL")
    assert rl_course.budget().pick(quick=1, full=2) == 2


def test_budget_defaults_to_full_outside_tests(monkeypatch):
    monkeypatch.delenv("RL_COURSE_BUDGET", raising=False)
    assert rl_course.budget().name == "full"


def test_a_misspelt_budget_says_how_to_fix_it(monkeypatch):
    monkeypatch.setenv("RL_COURSE_BUDGET", "fast")
    with pytest.raises(ValueError, match="must be 'quick' or 'full', got 'fast'"):
        rl_course.budget()


@pytest.mark.parametrize("chosen, expected", [(None, "quick"), ("full", "full")])
def test_pytest_runs_notebooks_quick_unless_told_otherwise(chosen, expected):
    """notebooks/conftest.py, which pytest loads before starting the notebook kernels."""
    env = {k: v for k, v in os.environ.items() if k != "RL_COURSE_BUDGET"}
    if chosen:
        env["RL_COURSE_BUDGET"] = chosen
    code = "import os, runpy; runpy.run_path('notebooks/conftest.py'); print(os.environ['RL_COURSE_BUDGET'])"
    done = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True)
    assert done.stdout.strip() == expected, done.stderr


def test_seed_everything_repeats_python_numpy_and_torch():
    def draw():
        return random.random(), np.random.rand(), torch.rand(1).item()
    generator = rl_course.seed_everything(3)
    first, first_generator = draw(), generator.random()
    generator = rl_course.seed_everything(3)
    assert draw() == first and generator.random() == first_generator


@pytest.mark.parametrize("bad", [-1, 1.5, "0", True])
def test_seed_everything_rejects_bad_seeds(bad):
    with pytest.raises(ValueError, match="non-negative integer"):
        rl_course.seed_everything(bad)


def test_seed_env_repeats_resets_and_action_samples():
    def rollout():
        env = gym.make("FrozenLake-v1")
        observation, _ = rl_course.seed_env(env, 5)
        return observation, [env.action_space.sample() for _ in range(10)]
    assert rollout() == rollout()
