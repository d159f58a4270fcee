"""The committed student workbook: fresh, free of solutions, failing at the first TODO, restorable."""

import ast

import nbformat
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

from rl_course.instructor import release
from rl_course.instructor.grade.kernel import IOPUB_SECONDS
from tests.conftest import ROOT, WORKBOOK, read


def test_workbook_is_the_current_release(instructor_notebook, tmp_path):
    release.release(ROOT / "notebooks", tmp_path, package=False)  # the package: test_student_package
    committed = WORKBOOK / instructor_notebook.name
    assert committed.exists(), f"{committed} is missing: run `python -m rl_course.instructor.release --out workbook`"
    assert read(committed) == read(tmp_path / instructor_notebook.name), (
        f"{committed.name} is stale: run `python -m rl_course.instructor.release --out workbook`")


def solution_lines(notebook):
    """The code lines inside solution regions (comments and hints excluded)."""
    lines = set()
    for cell in notebook.cells:
        source = cell.source.splitlines()
        for first, last in release.regions(cell.source, "SOLUTION", "notebook"):
            lines.update(line.strip() for line in source[first + 1:last]
                         if line.strip() and not line.strip().startswith("#"))
    return lines


def code_lines(notebook):
    return {line.strip() for cell in notebook.cells if cell.cell_type == "code" for line in cell.source.splitlines()}


def test_workbook_holds_no_solution_line(instructor_notebook):
    instructor = read(instructor_notebook)
    solutions = solution_lines(instructor)
    assert solutions, "an instructor notebook without solutions teaches nothing"
    # a line such as `with torch.no_grad():` may also stand in the notebook's given code: that is no leak
    given = {line.strip() for i, cell in enumerate(instructor.cells) if cell.cell_type == "code"
             for line in release.student_source(cell.source, f"cell {i}").splitlines()}
    leaked = (solutions & code_lines(read(WORKBOOK / instructor_notebook.name))) - given
    assert not leaked, f"solution lines in the workbook: {sorted(leaked)}"


def restore(student, instructor):
    """Put the instructor's solution regions back in place of the student's stubs."""
    restored = nbformat.from_dict(student)
    for cell, original in zip(restored.cells, instructor.cells):
        if cell.cell_type == "markdown":  # the model answers back in place of the student's answer lines
            original_lines = original.source.splitlines()
            answers = ["\n".join(original_lines[first:last + 1])
                       for first, last in release.regions(original.source, "ANSWER", "restore")]
            cell.source = "\n".join(answers.pop(0) if line == release.ANSWER_STUB else line
                                    for line in cell.source.splitlines())
            continue
        if release.MARKERS["SOLUTION"][0] not in original.source:
            continue
        original_lines = original.source.splitlines()
        regions = release.regions(original.source, "SOLUTION", "restore")
        bodies = ["\n".join(original_lines[first:last + 1]) for first, last in regions]
        hint_lengths = [len(release.todo_hint(original_lines[first + 1:last])) for first, last in regions]
        out = []
        for line in cell.source.splitlines():
            if line.strip() == release.TODO_STUB:
                del out[len(out) - hint_lengths.pop(0):]  # the hint's lines before the stub belong to the region
                out.append(bodies.pop(0))
            else:
                out.append(line)
        cell.source = "\n".join(out)
    return restored


def without_hidden_tests(source):
    return release.student_source(source, "strip") if "HIDDEN TESTS" in source else source


def test_putting_the_solutions_back_gives_the_answer_key(instructor_notebook):
    instructor = read(instructor_notebook)
    restored = restore(read(WORKBOOK / instructor_notebook.name), instructor)
    assert [c.source for c in restored.cells] == [without_hidden_tests(c.source) for c in instructor.cells]


def test_workbook_runs_until_the_first_todo_and_stops_there(instructor_notebook, monkeypatch):
    monkeypatch.setenv("RL_COURSE_BUDGET", "quick")
    student = read(WORKBOOK / instructor_notebook.name)
    first_todo = next(i for i, c in enumerate(student.cells) if release.TODO_STUB in c.source)
    first_check = next(i for i, c in enumerate(student.cells) if i > first_todo and c.cell_type == "code")
    student.cells = student.cells[:first_check + 1]
    client = NotebookClient(student, timeout=300, kernel_name="python3", iopub_timeout=IOPUB_SECONDS,
                            resources={"metadata": {"path": str(ROOT / "workbook")}})
    with pytest.raises(CellExecutionError) as error:
        client.execute()
    assert "NotImplementedError" in str(error.value)
    ran = [i for i, c in enumerate(student.cells) if c.cell_type == "code" and c.get("execution_count")]
    assert ran[-1] == first_check


def test_solution_code_is_valid_python(instructor_notebook):
    for cell in read(instructor_notebook).cells:
        if cell.cell_type == "code" and release.MARKERS["SOLUTION"][0] in cell.source:
            ast.parse(cell.source)
