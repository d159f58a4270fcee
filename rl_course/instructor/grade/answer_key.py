"""The instructor's side of grading: which cells of a notebook are graded, for how many points.

A check cell is a code cell whose nbgrader metadata says ``"grade": true``
(and ``"solution": false``); its ``points`` are shared equally by its
visible part (what the student edition shows) and its hidden part (the
``### BEGIN HIDDEN TESTS`` regions, run after the visible part). nbgrader
gives a cell's points only when the whole cell passes; here a student whose
solution passes the visible check but not the hidden one gets half.

A question's answer cell is a markdown cell whose nbgrader metadata says
``"grade": true`` and ``"solution": true`` (nbgrader's "manually graded
answer"): its model answer is for the instructor, and the grader lists each
student's answer to it, to be graded by hand.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import nbformat

from rl_course.graded_agent import AGENT_TESTS, AgentTest
from rl_course.instructor import lesson_index, release


@dataclass(frozen=True)
class Check:
    """One graded part of a check cell."""

    notebook: str  # the instructor notebook's file name, "01_qlearning.ipynb"
    name: str  # the cell's nbgrader grade_id, "epsilon_greedy"
    part: str  # "visible" or "hidden"
    cell_id: str  # the id of the check cell (the same in the instructor notebook and the student edition)
    source: str  # the code this part runs: the instructor's, whatever the submission's cell holds
    points: float
    answers: tuple[str, ...] = ()  # the functions and classes the TODO cells before it define


@dataclass(frozen=True)
class Question:
    """A question answered in a markdown cell, graded by hand."""

    name: str  # the answer cell's nbgrader grade_id, "question_1"
    cell_id: str  # the id of the answer cell (the same in the instructor notebook and the student edition)
    points: float


@dataclass(frozen=True)
class AnswerKey:
    """What grading needs from one instructor notebook."""

    name: str  # file name, "01_qlearning.ipynb"
    path: Path
    code_cells: list[tuple[int, str, str]]  # (index, cell id, first line) of every code cell, in order
    checks: list[Check]  # in notebook order, visible part before hidden part
    solution_names: list[str]  # the functions and classes the TODO cells define ("epsilon_greedy", ...)
    questions: list[Question] = field(default_factory=list)  # in notebook order
    agent_test: AgentTest | None = None  # the weights file to play, for notebooks 05 and 06
    edition: str = ""  # the release's stamp of the notebook (lesson_index.edition_stamp)


def is_check_cell(cell) -> bool:
    grading = cell.get("metadata", {}).get("nbgrader", {})
    return cell.cell_type == "code" and grading.get("grade", False) and not grading.get("solution", False)


def is_answer_cell(cell) -> bool:
    grading = cell.get("metadata", {}).get("nbgrader", {})
    return cell.cell_type == "markdown" and grading.get("grade", False) and grading.get("solution", False)


def check_parts(cell, notebook: str, where: str, answers: tuple[str, ...] = ()) -> list[Check]:
    """The visible part and, when the cell has hidden tests, the hidden part of a check cell."""
    grading = cell.metadata["nbgrader"]
    lines = cell.source.splitlines()
    visible = release.student_source(cell.source, where)  # hidden regions removed
    hidden = "\n".join("\n".join(lines[first + 1:last])
                       for first, last in release.regions(cell.source, "HIDDEN TESTS", where))
    parts = [("visible", visible)] + ([("hidden", hidden)] if hidden.strip() else [])
    points = float(grading.get("points", 0)) / len(parts)
    return [Check(notebook, grading.get("grade_id", cell.id), part, cell.id, source, points, answers)
            for part, source in parts]


def read_answer_key(path: Path) -> AnswerKey:
    notebook = nbformat.read(path, as_version=4)
    checks, answers = [], ()
    for index, cell in enumerate(notebook.cells):
        if lesson_index.is_todo_cell(cell):
            answers += tuple(lesson_index.todo_definitions(nbformat.v4.new_notebook(cells=[cell])))
        if is_check_cell(cell):
            checks += check_parts(cell, path.name, f"{path.name}, cell {index}", answers)
    code_cells = [(index, cell.id, (cell.source.splitlines() or [""])[0])
                  for index, cell in enumerate(notebook.cells) if cell.cell_type == "code"]
    questions = [Question(cell.metadata["nbgrader"].get("grade_id", cell.id), cell.id,
                          float(cell.metadata["nbgrader"].get("points", 0)))
                 for cell in notebook.cells if is_answer_cell(cell)]
    return AnswerKey(path.name, path, code_cells, checks, lesson_index.todo_definitions(notebook), questions,
                     AGENT_TESTS.get(path.stem), lesson_index.edition_stamp(notebook))


def instructor_notebooks(folder: Path) -> dict[str, Path]:
    """The instructor notebooks in ``folder``, by file name (read only when a submission needs one)."""
    notebooks = {path.name: path.resolve() for path in sorted(Path(folder).glob("*.ipynb"))}
    if not notebooks:
        raise FileNotFoundError(f"no instructor notebooks in {folder}; pass --instructor with their folder")
    return notebooks
