"""Each notebook solution is, statement for statement, the library's reference in its lesson module, and
each lesson module holds its notebook's lessons and nothing else.

The checks, the pretrained runs and later notebooks use the library's
functions; this test keeps them identical to what the notebook teaches.
"""

import ast
import importlib
import inspect

import pytest

from rl_course import ddpg, dqn
from rl_course.instructor import lesson_index, release
from tests.conftest import NOTEBOOKS, ROOT, read

# the library modules of the agent classes that notebooks write out in full (no TODO in them)
AGENT_CLASSES = {"02_dqn_cartpole": [dqn], "04_ddpg": [ddpg]}
REFERENCES = {path.stem: [importlib.import_module(lesson_index.lesson_module(path.stem)),
                          *AGENT_CLASSES.get(path.stem, [])] for path in NOTEBOOKS}


def without_docstring(function: ast.FunctionDef) -> list[str]:
    body = function.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]
    return [ast.dump(statement) for statement in body]


def parameters(function: ast.FunctionDef) -> tuple:
    """Parameter names and defaults; annotations may differ (the library has type hints)."""
    return [a.arg for a in function.args.args], [ast.dump(d) for d in function.args.defaults]


def solved_functions(notebook):
    for cell in notebook.cells:
        if cell.cell_type == "code" and release.MARKERS["SOLUTION"][0] in cell.source:
            for node in ast.parse(cell.source).body:
                if isinstance(node, ast.FunctionDef):
                    yield node


def notebook_classes(notebook):
    for cell in notebook.cells:
        if cell.cell_type == "code":
            yield from (node for node in ast.parse(cell.source).body if isinstance(node, ast.ClassDef))


def reference_of(stem, name):
    for module in REFERENCES[stem]:
        if hasattr(module, name):
            return module, ast.parse(inspect.getsource(getattr(module, name))).body[0]
    raise AssertionError(f"{stem}: {name} has no reference in {[m.__name__ for m in REFERENCES[stem]]}")


@pytest.mark.parametrize("stem", sorted(REFERENCES))
def test_every_solution_equals_its_reference(stem):
    functions = list(solved_functions(read(ROOT / "notebooks" / f"{stem}.ipynb")))
    assert functions
    for function in functions:
        module, library = reference_of(stem, function.name)
        assert parameters(function) == parameters(library), f"{function.name}: signatures differ"
        assert without_docstring(function) == without_docstring(library), (
            f"{stem}: the solution of {function.name} differs from {module.__name__}.{function.name}")


@pytest.mark.parametrize("stem", sorted(REFERENCES))
def test_agent_classes_in_notebooks_equal_the_library_ones(stem):
    """The benchmarks and shipped runs train the library's class; the notebook shows the same code."""
    for cls in notebook_classes(read(ROOT / "notebooks" / f"{stem}.ipynb")):
        module, library = reference_of(stem, cls.name)
        assert [ast.dump(b) for b in cls.bases] == [ast.dump(b) for b in library.bases]
        assert without_docstring(cls) == without_docstring(library), (
            f"{stem}: class {cls.name} differs from {module.__name__}")


def test_every_notebook_with_todos_has_references():
    stems = {p.stem for p in (ROOT / "notebooks").glob("*.ipynb")
             if any(True for _ in solved_functions(read(p)))}
    assert stems <= set(REFERENCES), f"add the references of {sorted(stems - set(REFERENCES))}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[path.stem for path in NOTEBOOKS])
def test_each_lesson_module_defines_its_notebooks_todos_and_nothing_else(path):
    todos = lesson_index.todo_definitions(read(path))
    assert sorted(lesson_index.module_definitions(lesson_index.lesson_file(path.stem))) == sorted(todos)

