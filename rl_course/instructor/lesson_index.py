"""The lessons: which function or class each notebook's TODO cells define, and the lesson module that holds
the library's reference of each.

The release, the student edition of the library and the grader all read this one index, and the one stamp
of a notebook's release (:func:`edition_stamp`). A TODO cell
is a code cell with a ``### BEGIN SOLUTION`` region; its lessons are the top-level functions and
classes it defines. Notebook ``NN_name``'s lessons live in ``rl_course/lessons/name.py``, which
defines those and nothing else (a test holds each module to its notebook).
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib
import json
from pathlib import Path

import nbformat

import rl_course

LIBRARY = Path(rl_course.__file__).resolve().parent
LESSONS = LIBRARY / "lessons"
SOLUTION_MARKER = "### BEGIN SOLUTION"


def is_todo_cell(cell) -> bool:
    return cell.cell_type == "code" and SOLUTION_MARKER in cell.source


def edition_stamp(notebook) -> str:
    """The release of a notebook that grading depends on, as a short hash: its code cells (ids and sources,
    solutions and hidden tests included) and its graded cells' nbgrader metadata; prose and outputs do not count.
    The release writes it into the student edition; the grader compares it with the notebook it grades against."""
    digest = hashlib.sha256()
    for cell in notebook.cells:
        grading = cell.get("metadata", {}).get("nbgrader", {})
        if cell.cell_type == "code" or grading:
            source = cell.source if cell.cell_type == "code" else ""
            digest.update(json.dumps([cell.get("id"), cell.cell_type, source, grading], sort_keys=True).encode())
    return digest.hexdigest()[:12]


def todo_definitions(notebook) -> list[str]:
    """The names of the functions and classes that the notebook's TODO cells define, in order."""
    return [node.name for cell in notebook.cells if is_todo_cell(cell) for node in ast.parse(cell.source).body
            if isinstance(node, (ast.FunctionDef, ast.ClassDef))]


def lesson_names(notebooks: list[Path]) -> dict[str, str]:
    """``{name: notebook stem}`` for every function and class that a TODO cell defines."""
    return {name: path.stem for path in notebooks
            for name in todo_definitions(nbformat.read(path, as_version=4))}


def lesson_module(notebook: str) -> str:
    """The module of a notebook's lessons: ``"02_dqn_cartpole"`` -> ``"rl_course.lessons.dqn_cartpole"``."""
    return f"rl_course.lessons.{notebook.split('_', 1)[1]}"


def lesson_file(notebook: str) -> Path:
    """The source file of a notebook's lessons: ``rl_course/lessons/dqn_cartpole.py``."""
    return LESSONS / f"{notebook.split('_', 1)[1]}.py"


def module_definitions(path: Path) -> list[str]:
    """The top-level functions and classes of the module at ``path``, in order, read without importing it."""
    return [node.name for node in ast.parse(path.read_text(encoding="utf-8")).body
            if isinstance(node, (ast.FunctionDef, ast.ClassDef))]


@functools.cache
def defining_modules() -> dict[str, str]:
    """``{name: module}`` of every lesson module's definitions.

    Read with ``ast`` rather than imported, so that asking does not import the whole library
    (Atari, Box2D, video) for every notebook.
    """
    return {name: f"rl_course.lessons.{path.stem}" for path in sorted(LESSONS.glob("*.py"))
            if path.name != "__init__.py" for name in module_definitions(path)}


def reference(name: str):
    """The library's definition of lesson ``name`` (the instructor edition's), or None if it has none."""
    module = defining_modules().get(name)
    return None if module is None else getattr(importlib.import_module(module), name)
