"""The lessons: each notebook's TODO definitions in a module of its own, and the stand-ins of the student edition.

``rl_course/lessons/dqn_cartpole.py`` holds what notebook 02's TODO cells define (``td_target``,
``soft_update``, ...) and nothing else; so for each notebook, in layers: a lesson module imports only
what lies below it (the batch type, network blocks, noise, earlier notebooks' lessons), and what
composes lessons (the agents, the memories, the environment makers, ``pretrained``) imports them by
name from here.

The student edition of ``rl_course`` holds no solution: each lesson module there is a list of
stand-ins, ``td_target = lesson("02_dqn_cartpole", "td_target")``, that when called run *your*
``td_target``: the one defined in the running notebook, if there is one there, else the one in your
copy of notebook 02 in the workbook folder (the current folder, or the folder named by the
environment variable ``RL_COURSE_WORKBOOK``), read afresh whenever you save it.
"""

from __future__ import annotations

import ast
import functools
import json
import os
import sys
from pathlib import Path

WORKBOOK_VARIABLE = "RL_COURSE_WORKBOOK"


class LessonNotFoundError(LookupError):
    """Your solution of an earlier TODO could not be found; the message says where it was looked for."""


def lesson(notebook: str, name: str):
    """A stand-in for your ``name`` from ``notebook`` (``"02_dqn_cartpole"``): calling it calls yours.

    Classes too: calling the stand-in of a class builds an instance of your class.
    """
    def stand_in(*args, **kwargs):
        definition = your_definition(notebook, name)
        try:
            return definition(*args, **kwargs)
        except NotImplementedError as error:
            if not _raised_in(error, notebook):  # not the TODO's stub: an error of the code it calls
                raise
            raise LessonNotFoundError(f"{name} is still a TODO in {notebook}.ipynb: finish it there, save that "
                                      "notebook, and run this cell again") from None

    stand_in.__name__ = stand_in.__qualname__ = name
    stand_in.__doc__ = f"Your {name}, from {notebook}.ipynb (the student edition of rl_course holds no solution)."
    return stand_in


def _raised_in(error: BaseException, notebook: str) -> bool:
    """Whether ``error`` was raised by a line of the saved ``notebook``'s own cells (its TODO's stub)."""
    frame = error.__traceback__
    while frame.tb_next is not None:
        frame = frame.tb_next
    return frame.tb_frame.f_code.co_filename.startswith(f"{notebook}.ipynb, cell ")


def your_definition(notebook: str, name: str):
    """Your ``name``: defined in this kernel's notebook, else read from your ``notebook``.ipynb."""
    live = getattr(sys.modules.get("__main__"), name, None)
    if getattr(live, "__module__", None) == "__main__":  # defined by a cell of the running notebook
        return live
    folder = Path(os.environ.get(WORKBOOK_VARIABLE, Path.cwd()))
    path = folder / f"{notebook}.ipynb"
    if not path.exists():
        raise LessonNotFoundError(f"{name} is your solution in {notebook}.ipynb, which is not in {folder}: open "
                                  f"the notebooks from the workbook folder, or set {WORKBOOK_VARIABLE} to it")
    definitions = _definitions(path, path.stat().st_mtime_ns)
    if name not in definitions:
        raise LessonNotFoundError(f"{path.name} defines no {name}; keep the name its TODO cell gives it")
    if isinstance(definitions[name], LessonNotFoundError):
        raise definitions[name]
    return definitions[name]


@functools.cache
def _definitions(path: Path, modified: int) -> dict:
    """The functions and classes that ``path``'s code cells define, with the imports and constants they use.

    ``modified`` (the file's time stamp) is part of the cache key: a saved edit is read again.
    Only definitions run, never the cells' other statements (their training runs, their plots). A
    definition that cannot run on its own (its default value is a result of the notebook) is kept as
    the error it raised, which a lesson that needs it then reports.
    """
    notebook = json.loads(path.read_text(encoding="utf-8"))
    namespace, definitions = {"__name__": f"rl_course.lessons.{path.stem}"}, {}
    for index, cell in enumerate(notebook["cells"]):
        if cell["cell_type"] != "code":
            continue
        try:
            tree = ast.parse("".join(cell["source"]))
        except SyntaxError:  # a cell with IPython magics (or unfinished code) defines nothing usable here
            continue
        for node in filter(_is_definition, tree.body):
            try:
                exec(compile(ast.Module([node], type_ignores=[]), f"{path.name}, cell {index}", "exec"), namespace)
            except Exception as error:  # kept, and reported if a lesson asks for this name
                failed = LessonNotFoundError(f"{getattr(node, 'name', 'a statement')} in {path.name} (cell {index}) "
                                             f"cannot run outside the notebook: {type(error).__name__}: {error}")
                definitions[getattr(node, "name", None)] = failed
                continue
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)):  # not imports: an import may be a stand-in
                definitions[node.name] = namespace[node.name]
    return definitions


def _is_definition(node: ast.stmt) -> bool:
    """Imports, functions, classes, and assignments of literal constants (``STACK = 4``)."""
    if isinstance(node, (ast.Import, ast.ImportFrom, ast.FunctionDef, ast.ClassDef)):
        return True
    if isinstance(node, ast.Assign) and all(isinstance(target, ast.Name) for target in node.targets):
        try:
            ast.literal_eval(node.value)
        except ValueError:
            return False
        return True
    return False
