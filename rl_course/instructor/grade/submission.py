"""The student's side of grading: read each submitted notebook (found by ``collect``), match it to its
answer key, and assemble the notebook that is run."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import nbformat

from rl_course.instructor.grade.answer_key import AnswerKey, Check
from rl_course.instructor.grade.collect import Submission


def check_source(check: Check) -> str:
    """The code run for one graded part: the instructor's, between two verifications by the guard.

    Before it, the notebook may have bound ``check`` to something else, patched the checks or what they
    compare with (the guard compares them with what it recorded before the first student cell), or
    answered a TODO with the library's solution; after it, a patch made while the check ran fails it.
    """
    verify = f"_rl_course_verify_checks({list(check.answers)!r})"
    return ("from rl_course import check\n"
            "from rl_course.instructor.grade.guard import verify_checks as _rl_course_verify_checks\n"
            f"{verify}\n{check.source}\n{verify}\n")


class NotGradable(Exception):
    """A submission that cannot be run; the message is the reason written in the grade table."""


@dataclass(frozen=True)
class Step:
    """One cell of the notebook that is run, and where it comes from."""

    cell: nbformat.NotebookNode
    label: str  # where the instructor finds it in the submission: "cell 9"
    check: Check | None  # the graded part it runs; None for the student's own cells


def read_json(submission: Submission) -> dict:
    """The submitted notebook's JSON, checked to have a notebook's shape; else NotGradable, with the reason."""
    path = submission.path
    if not submission.inside:
        raise NotGradable(f"a link to {path.resolve()}, outside its student's hand-in: not followed")
    if path.is_dir():
        raise NotGradable("a folder, not a notebook file")
    try:
        data = path.read_bytes()
    except OSError as error:  # a broken link, a file without read permission
        raise NotGradable(f"cannot be read: {error.strerror or type(error).__name__}") from None
    if not data.strip():
        raise NotGradable("the file is empty")
    try:
        raw = json.loads(data.decode("utf-8-sig"))  # a byte-order mark, as some editors write, is no error
    except UnicodeDecodeError:
        raise NotGradable("not valid JSON: the file is not UTF-8 text") from None
    except json.JSONDecodeError as error:
        raise NotGradable(f"not valid JSON: {error}") from None
    problem = notebook_shape_problem(raw)
    if problem:
        raise NotGradable(f"not a notebook: {problem}")
    return raw


def notebook_shape_problem(raw) -> str | None:
    """What in ``raw`` is not shaped as a version-4 notebook's JSON, in words; None when nothing is."""
    if not isinstance(raw, dict):
        return f"the JSON is a {type(raw).__name__}, not an object with a list of cells"
    if "worksheets" in raw or raw.get("nbformat", 4) != 4:
        return (f"nbformat {raw.get('nbformat', 3)}, where the course's notebooks are nbformat 4: open it in "
                "JupyterLab and save it again")
    if not isinstance(raw.get("cells"), list):
        return "the JSON has no list of cells"
    if not isinstance(raw.get("metadata", {}), dict):
        return "its metadata is not an object"
    for index, cell in enumerate(raw["cells"]):
        if not isinstance(cell, dict):
            return f"cell {index} is a {type(cell).__name__}, not a cell object"
        source = cell.get("source", "")
        if not (isinstance(source, str) or (isinstance(source, list) and all(isinstance(s, str) for s in source))):
            return f"cell {index}'s source is neither text nor a list of lines"
        if not isinstance(cell.get("cell_type"), str) or not isinstance(cell.get("id", ""), str):
            return f"cell {index} has no cell_type, or an id that is not text"
        if not isinstance(cell.get("metadata", {}), dict):
            return f"cell {index}'s metadata is not an object"
    return None


def matching_name(path: Path, raw: dict | None, names: list[str]) -> str:
    """The instructor notebook a submission answers: the one its metadata names (written by
    ``rl_course.instructor.release``), else the one its file name is or starts with ("01_qlearning-Copy1")."""
    recorded = ((raw or {}).get("metadata") or {}).get("rl_course", {}).get("notebook")
    if recorded in names:
        return recorded
    if path.name in names:
        return path.name
    prefixed = [name for name in names if path.stem.startswith(Path(name).stem)]
    if len(prefixed) == 1:
        return prefixed[0]
    raise NotGradable(f"matches no instructor notebook (its metadata names {recorded!r}; instructor "
                      f"notebooks: {', '.join(names)})")


def read_notebook(raw: dict):
    try:
        notebook = nbformat.reads(json.dumps(raw), as_version=4)  # joins the sources' lines, upgrades old formats
        nbformat.validate(notebook)
    except Exception as error:  # nbformat's validation, or its reader meeting fields of the wrong kind
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise NotGradable(f"not a valid notebook: {reason}") from None
    return notebook


def check_cells_kept(raw: dict, key: AnswerKey) -> None:
    """Every code cell of the student edition must still be there, in its order, matched by cell id.

    Added cells are fine; deleted or reordered ones are not: the checks would
    run without the code they depend on. Markdown cells are not compared.
    """
    present = [cell.get("id") for cell in raw["cells"] if cell.get("cell_type") == "code"]
    if present and not any(present):
        raise NotGradable("its cells have no ids (saved by an editor older than nbformat 4.5), so they cannot be "
                          "matched to the student edition")
    position = {cell_id: index for index, cell_id in enumerate(present)}
    missing = [f"cell {index} ({line!r})" for index, cell_id, line in key.code_cells if cell_id not in position]
    if missing:
        more = f" and {len(missing) - 3} more" if len(missing) > 3 else ""
        raise NotGradable(f"cells deleted: {'; '.join(missing[:3])}{more} of the student edition")
    for (index, cell_id, line), (next_index, next_id, next_line) in zip(key.code_cells, key.code_cells[1:]):
        if position[next_id] < position[cell_id]:
            raise NotGradable(f"cells reordered: cell {next_index} ({next_line!r}) of the student edition now "
                              f"comes before cell {index} ({line!r})")


def steps_to_run(notebook, key: AnswerKey) -> list[Step]:
    """The submission's code cells up to its last check cell, each check cell replaced by the
    instructor's parts (visible, then hidden) so that an edited check cannot pass itself.

    Cells after the last check (training, results) earn no points and are not run.
    """
    parts_of: dict[str, list[Check]] = {}
    for check in key.checks:
        parts_of.setdefault(check.cell_id, []).append(check)
    steps = []
    for index, cell in enumerate(notebook.cells):
        if cell.cell_type != "code":
            continue
        label = f"cell {index}"
        if cell.get("id") in parts_of:
            for check in parts_of.pop(cell.id):
                steps.append(Step(nbformat.v4.new_code_cell(check_source(check)), label, check))
            if not parts_of:
                break
        else:
            steps.append(Step(nbformat.v4.new_code_cell(cell.source), label, None))
    return steps
