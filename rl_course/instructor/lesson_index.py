"""The lessons: which function or class each notebook's TODO cells define, and where the library defines it.

The release, the student edition of the library and the grader all read this one index: a TODO
cell is a code cell with a ``### BEGIN SOLUTION`` region; its lessons are the top-level functions
and classes it defines; the library's reference for a lesson is the top-level definition of that
name in a module of ``rl_course`` outside ``instructor/`` and ``checks/`` (the checks define
functions named after the lessons they check).
"""

from __future__ import annotations

import ast
import functools
import importlib
from pathlib import Path

import nbformat

import rl_course

LIBRARY = Path(rl_course.__file__).resolve().parent
SOLUTION_MARKER = "### BEGIN SOLUTION"
NOT_LESSONS = ("instructor", "checks")  # the folders of rl_course whose definitions are no lesson's reference


def is_todo_cell(cell) -> bool:
    return cell.cell_type == "code" and SOLUTION_MARKER in cell.source


def todo_definitions(notebook) -> list[str]:
    """The names of the functions and classes that the notebook's TODO cells define, in order."""
    return [node.name for cell in notebook.cells if is_todo_cell(cell) for node in ast.parse(cell.source).body
            if isinstance(node, (ast.FunctionDef, ast.ClassDef))]


def lesson_names(notebooks: list[Path]) -> dict[str, str]:
    """``{name: notebook stem}`` for every function and class that a TODO cell defines."""
    return {name: path.stem for path in notebooks
            for name in todo_definitions(nbformat.read(path, as_version=4))}


def is_lesson_module(relative: Path) -> bool:
    """Whether the library file at ``relative`` (to ``rl_course/``) may hold a lesson's reference."""
    return relative.parts[0] not in NOT_LESSONS and "__pycache__" not in relative.parts


@functools.cache
def defining_modules() -> dict[str, str]:
    """``{name: module}`` of every top-level function and class of the library's lesson modules.

    Read with ``ast`` rather than imported, so that asking does not import the whole library
    (Atari, Box2D, video) for every notebook.
    """
    modules = {}
    for path in sorted(LIBRARY.rglob("*.py")):
        relative = path.relative_to(LIBRARY)
        if not is_lesson_module(relative):
            continue
        module = ".".join(("rl_course", *relative.with_suffix("").parts)).removesuffix(".__init__")
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                modules.setdefault(node.name, module)
    return modules


def reference(name: str):
    """The library's definition of lesson ``name`` (the instructor edition's), or None if it has none."""
    module = defining_modules().get(name)
    return None if module is None else getattr(importlib.import_module(module), name)
