"""The student edition: the instructor's notebooks with the solutions taken out.

    python -m rl_course.instructor.release --out workbook

In every code cell, each region between ``### BEGIN SOLUTION`` and
``### END SOLUTION`` becomes ``# TODO: <hint>`` and ``raise NotImplementedError``
(the hint is the region's first line when that line is a ``# TODO:`` comment),
and each region between ``### BEGIN HIDDEN TESTS`` and ``### END HIDDEN TESTS``
is removed. In every markdown cell, each region between ``<!-- BEGIN ANSWER -->`` and
``<!-- END ANSWER -->`` (a model answer to a question, invisible markers in the instructor's
notebook) becomes a line for the student's own answer. Outputs are cleared from the first TODO cell on, since they show
what the solutions produce; the outputs before it (setup, environment tours)
are kept. Each edition records the instructor notebook it comes from in its
metadata (``rl_course.notebook``), so that ``python -m rl_course.instructor.grade`` can
match a submission to its answer key even when the student renamed the file, and the release of it
(``rl_course.edition``, :func:`~rl_course.instructor.lesson_index.edition_stamp`), so that the grader can say
when a submission was made from another release than the one it grades against.
The library's student edition, without solutions, goes to ``package/``
beside the notebooks, and its wheel beside them, the one file a student installs
(``rl_course.instructor.student_package``).
"""

from __future__ import annotations

import argparse
import copy
import re
from pathlib import Path

import nbformat

from rl_course.instructor import student_package
from rl_course.instructor.lesson_index import edition_stamp, is_todo_cell

MARKERS = {"SOLUTION": ("### BEGIN SOLUTION", "### END SOLUTION"),
           "HIDDEN TESTS": ("### BEGIN HIDDEN TESTS", "### END HIDDEN TESTS"),
           "ANSWER": ("<!-- BEGIN ANSWER -->", "<!-- END ANSWER -->")}
TODO_STUB = "raise NotImplementedError"
ANSWER_STUB = "**Your answer:** *(double-click to write it here)*"
DEFAULT_SOURCE = Path(__file__).resolve().parents[2] / "notebooks"


class ReleaseError(ValueError):
    """A notebook whose markers cannot be released; the message names notebook and cell."""


def regions(source: str, kind: str, where: str) -> list[tuple[int, int]]:
    """``(begin_line, end_line)`` index pairs of the ``kind`` regions of ``source``.

    Raises :class:`ReleaseError` for a BEGIN without END, an END without BEGIN,
    or nested regions.
    """
    begin, end = MARKERS[kind]
    found, opened = [], None
    for number, line in enumerate(source.splitlines()):
        marker = line.strip()
        if marker == begin:
            if opened is not None:
                raise ReleaseError(f"{where}: line {number + 1} opens '{begin}' inside the region "
                                   f"opened at line {opened + 1}; close that one with '{end}' first")
            opened = number
        elif marker == end:
            if opened is None:
                raise ReleaseError(f"{where}: line {number + 1} has '{end}' with no '{begin}' before it")
            found.append((opened, number))
            opened = None
    if opened is not None:
        raise ReleaseError(f"{where}: '{begin}' at line {opened + 1} has no matching '{end}'")
    return found


def student_source(source: str, where: str) -> str:
    """``source`` with solutions replaced by TODO stubs and hidden tests removed."""
    lines = source.splitlines()
    spans = []
    for first, last in regions(source, "SOLUTION", where):
        indent = re.match(r"\s*", lines[first]).group()
        spans.append((first, last, [indent + line for line in todo_hint(lines[first + 1:last])] + [indent + TODO_STUB]))
    spans += [(first, last, []) for first, last in regions(source, "HIDDEN TESTS", where)]
    return replace_spans(lines, spans)


def student_markdown(source: str, where: str) -> str:
    """A markdown cell with each model answer replaced by a line for the student's own."""
    return replace_spans(source.splitlines(), [(first, last, [ANSWER_STUB])
                                               for first, last in regions(source, "ANSWER", where)])


def replace_spans(lines: list[str], spans: list[tuple[int, int, list[str]]]) -> str:
    """``lines`` with each span ``(first, last, replacement)`` of line numbers, markers included, replaced."""
    replacement = {first: new_lines for first, _, new_lines in spans}
    skipped = {number for first, last, _ in spans for number in range(first + 1, last + 1)}
    out = []
    for number, line in enumerate(lines):
        if number in replacement:
            out.extend(replacement[number])
        elif number not in skipped:
            out.append(line)
    return "\n".join(out)


def todo_hint(solution: list[str]) -> list[str]:
    """The hint a solution region opens with: its ``# TODO`` line and the comment lines that carry it on
    (a hint may take several lines), without their indentation; a generic one if it has none."""
    hint = []
    for line in solution:
        text = line.strip()
        opens = not hint and text.startswith("# TODO")
        carries_on = bool(hint) and text.startswith("#") and not text.startswith("# TODO")
        if not (opens or carries_on):
            break
        hint.append(text)
    return hint or ["# TODO: your code here"]


def student_notebook(notebook, name: str):
    """The student edition of one instructor notebook (a new object; the input is untouched)."""
    edition = copy.deepcopy(notebook)
    edition.metadata.pop("widgets", None)  # widget state belongs to the cleared outputs
    edition.metadata["rl_course"] = {"notebook": name, "edition": edition_stamp(notebook)}
    past_first_todo = False
    for index, cell in enumerate(edition.cells):
        if cell.cell_type == "markdown":
            cell.source = student_markdown(cell.source, f"{name}, cell {index}")
        if cell.cell_type != "code":
            continue
        past_first_todo = past_first_todo or is_todo_cell(cell)
        cell.source = student_source(cell.source, f"{name}, cell {index}")
        if past_first_todo:
            cell.outputs = []
            cell.execution_count = None
    return edition


def release(source: Path, out: Path, package: bool = True) -> list[Path]:
    """Write the student edition of every notebook in ``source`` to ``out``, and with ``package`` the
    library's student edition to ``out/package`` and its wheel to ``out``; return the paths written."""
    notebooks = sorted(Path(source).glob("*.ipynb"))
    if not notebooks:
        raise ReleaseError(f"no notebooks in {source}; pass --source with the folder of the instructor notebooks")
    editions = [(path.name, student_notebook(nbformat.read(path, as_version=4), path.name)) for path in notebooks]
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, edition in editions:  # all notebooks are checked before any is written
        nbformat.write(edition, out / name)
        written.append(out / name)
    if package:
        written.append(student_package.write_package(notebooks, out / "package"))
        written.append(student_package.build_wheel(out / "package", out))
    return written


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.instructor.release",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="folder for the student notebooks")
    parser.add_argument("--source", type=Path, default=DEFAULT_SOURCE, help="folder of the instructor notebooks")
    args = parser.parse_args(argv)
    try:
        for path in release(args.source, args.out):
            print(f"wrote {path}")
    except ReleaseError as error:
        parser.exit(2, f"release failed: {error}\n")


if __name__ == "__main__":
    main()
