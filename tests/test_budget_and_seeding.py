import os
import random
import subprocess
import sys

import numpy as np
import pytest
import torch

import rl_course
from tests.conftest import ROOT


def test_budget_follows_the_environment_variable(monkeypatch):
    for name, expected in {"quick": 1, "LAB": 2, "full": 3}.items():
        monkeypatch.setenv("RL_COURSE_BUDGET", name)
        assert rl_course.budget().pick(quick=1, lab=2, full=3) == expected


def test_the_lab_budget_is_the_default_and_is_the_full_one_where_a_notebook_gives_no_lab_value(monkeypatch):
    monkeypatch.delenv("RL_COURSE_BUDGET", raising=False)
    assert rl_course.budget().name == "lab"
    assert rl_course.budget().pick(quick=1, full=3) == 3


def test_a_misspelt_budget_says_how_to_fix_it(monkeypatch):
    monkeypatch.setenv("RL_COURSE_BUDGET", "fast")
    with pytest.raises(ValueError, match="must be one of 'quick', 'lab', 'homework', 'full', got 'fast'"):
        rl_course.budget()


def test_a_training_cell_says_how_long_it_will_take_at_the_rate_of_the_shipped_run(capsys):
    entry = {"steps": 6_000, "wall_time_s": 100.0, "hardware": "a 2-core laptop"}
    rl_course.Budget("lab").announce("three runs", 54_000, entry)
    assert capsys.readouterr().out == ("three runs: 54,000 steps at the lab budget, about 15 min at 60 steps/s "
                                       "(the shipped run's rate on a 2-core laptop)\n")
    rl_course.Budget("quick").announce("one run", 600, entry)
    assert "under a minute" in capsys.readouterr().out


def test_at_the_lab_budget_a_training_cell_announces_the_rate_measured_there(capsys):
    entry = {"steps": 6_000, "wall_time_s": 100.0, "hardware": "a 2-core laptop",
             "lab_timing": {"steps": 30_000, "seconds": 250.0, "hardware": "another laptop"}}
    rl_course.Budget("lab").announce("three runs", 30_000, entry)
    assert capsys.readouterr().out == ("three runs: 30,000 steps at the lab budget, about 4 min at 120 steps/s "
                                       "(the lab budget's rate on another laptop)\n")
    rl_course.Budget("full").announce("the full run", 6_000, entry)  # the full budget reproduces the shipped run
    assert "about 2 min at 60 steps/s (the shipped run's rate on a 2-core laptop)" in capsys.readouterr().out


def test_at_the_homework_budget_a_training_cell_announces_the_homework_runs_rate(capsys):
    entry = {"steps": 6_000, "wall_time_s": 100.0, "hardware": "a 2-core laptop",
             "homework": {"hardware": "a third laptop", "runs": [
                 {"evaluations": [[1_000, 0.5, 10.0], [2_000, 1.0, 20.0]], "wall_minutes": 1.0},
                 {"evaluations": [[1_000, 0.5, 10.0], [4_000, 2.0, 20.0]], "wall_minutes": 2.0}]}}
    rl_course.Budget("homework").announce("the homework run", 30_000, entry)
    assert capsys.readouterr().out == ("the homework run: 30,000 steps at the homework budget, about 15 min at 33 "
                                       "steps/s (the homework runs' rate on a third laptop)\n")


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


def test_the_homework_budget_takes_its_own_value_where_a_notebook_gives_one_and_the_lab_s_elsewhere():
    homework = rl_course.Budget("homework")
    assert homework.pick(quick=1, lab=2, homework=3, full=4) == 3
    assert homework.pick(quick=1, lab=2, full=4) == 2  # a notebook that offers no homework run: its lab run
    assert homework.pick(quick=1, full=4) == 4  # and where the lab's is the full one, that
    assert rl_course.Budget("lab").pick(quick=1, lab=2, homework=3, full=4) == 2
