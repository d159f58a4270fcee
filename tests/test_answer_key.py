"""The student edition's checks answer from recorded values: no solution needed, a clear error when none fits."""

import ast
import importlib
import inspect

import pytest

from rl_course import check
from rl_course.checks import _key, atari, bipedal, ddpg, qlearning, td3
from rl_course.checks import dqn as dqn_checks
from rl_course.instructor import lesson_index
from rl_course.lessons import dqn_cartpole
from rl_course.lessons.qlearning import linear_epsilon
from tests.conftest import NOTEBOOKS, read


@pytest.mark.parametrize("edition", ["student edition"], indirect=True)
def test_without_the_key_package_a_check_answers_from_recorded_values(edition, capsys):
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("rl_course.instructor.key.dqn")
    check.td_target(dqn_cartpole.td_target)
    check.linear_epsilon(linear_epsilon, seed=1)
    assert capsys.readouterr().out.count("✔") == 2
    assert set(_key._recorded) == {("dqn.td_target", (("seed", 0), ("size", 12))),
                                   ("dqn.td_target", (("seed", 0), ("size", 1))),
                                   ("qlearning.linear_epsilon", (("seed", 1),))}


@pytest.mark.parametrize("edition", ["student edition"], indirect=True)
def test_a_check_called_with_unrecorded_parameters_says_which_it_has(edition, monkeypatch):
    monkeypatch.setattr(_key, "_recorded", {_key.entry("dqn.td_target", {"seed": 0, "size": 12}): None})
    with pytest.raises(_key.MissingAnswer, match=r"carry answers for \{'seed': 0, 'size': 12\}, not for \{'seed': 5"):
        check.td_target(dqn_cartpole.td_target, seed=5)


@pytest.mark.parametrize("module", [qlearning, dqn_checks, atari, ddpg, td3, bipedal],
                         ids=lambda module: module.__name__.rsplit(".", 1)[1])
def test_a_check_module_calls_no_solution_and_no_key_directly(module):
    """Solutions and the key reach a converted check only through ``answer``: the student edition has neither."""
    lessons = {name for path in NOTEBOOKS for name in lesson_index.todo_definitions(read(path))}
    tree = ast.parse(inspect.getsource(module))
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert not any(name.startswith("rl_course.instructor.key") for name in imported)
    used = {node.attr for node in ast.walk(tree) if isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in {"tabular", "dqn", "ddpg", "td3", "networks", "buffers", "noise", "envs", "frames"}}
    assert not used & lessons, f"{module.__name__} calls the solutions {sorted(used & lessons)}"
