"""Each notebook solution is, statement for statement, the library's reference.

The checks, the pretrained runs and later notebooks use the library's
functions; this test keeps them identical to what the notebook teaches.
"""

import ast
import inspect

import pytest

from rl_course import release, tabular
from tests.conftest import ROOT, read

# notebook -> the library module holding the reference of each of its TODO functions
REFERENCES = {"01_qlearning": tabular}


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


@pytest.mark.parametrize("stem", sorted(REFERENCES))
def test_every_solution_equals_its_reference(stem):
    module = REFERENCES[stem]
    functions = list(solved_functions(read(ROOT / "notebooks" / f"{stem}.ipynb")))
    assert functions
    for function in functions:
        reference = getattr(module, function.name, None)
        assert reference is not None, f"{stem}: {function.name} has no reference in {module.__name__}"
        library = ast.parse(inspect.getsource(reference)).body[0]
        assert parameters(function) == parameters(library), f"{function.name}: signatures differ"
        assert without_docstring(function) == without_docstring(library), (
            f"{stem}: the solution of {function.name} differs from {module.__name__}.{function.name}")


def test_every_notebook_with_todos_has_references():
    stems = {p.stem for p in (ROOT / "notebooks").glob("*.ipynb")
             if any(True for _ in solved_functions(read(p)))}
    assert stems <= set(REFERENCES), f"add the references of {sorted(stems - set(REFERENCES))}"
