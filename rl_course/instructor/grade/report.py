"""Report: the grade table, a CSV with one row per student and check part, one per answer graded by hand
(its points from ``hand_grades.csv``, empty while still to grade), one saying when each notebook was handed in
where a deadline or the platform tells lateness, and a total per student out of every point; the feedback
files, one per student and notebook, to send back; and the summaries printed per student and per check."""

from __future__ import annotations

import csv
from collections import Counter
from itertools import groupby
from pathlib import Path

from rl_course.files import atomic_write
from rl_course.graded_agent import AGENT_TESTS
from rl_course.instructor.grade import AGENT_TEST, GradedNotebook, demo_day

COLUMNS = ("student", "notebook", "check", "part", "passed", "points", "max_points", "message")


def _number(value: float) -> str:
    return f"{value:g}"


def _points(value: float) -> str:
    return f"{_number(value)} point{'s' if value != 1 else ''}"


def by_hand(notebooks: list[GradedNotebook]) -> str:
    """The phrase "3 answers (3 points) to grade by hand", or "" when there are none left."""
    answers = [answer for notebook in notebooks for answer in notebook.answers
               if answer.text and answer.points is None]
    if not answers:
        return ""
    points = sum(answer.max_points for answer in answers)
    return f"{len(answers)} answer{'s' if len(answers) > 1 else ''} ({_points(points)}) to grade by hand"


def answer_verdict(answer) -> tuple[str, str]:
    """The ``passed`` and ``points`` columns of an answer's row."""
    if answer.points is not None:
        return ("graded, answer changed since" if answer.changed else "graded"), _number(answer.points)
    return ("to grade", "") if answer.text else ("no answer", "0")


def lateness_text(notebook: GradedNotebook) -> str:
    """When the notebook was handed in, and how late, in words."""
    when = notebook.handed_in.strftime("%Y-%m-%d %H:%M") if notebook.handed_in else "at a time not known"
    if notebook.late_by is None:
        return f"handed in {when}, on time"
    hours = notebook.late_by.total_seconds() / 3600
    return f"handed in {when}, " + (f"{hours:.1f} h after the deadline" if hours else "marked late by the platform")


def rows(graded: list[GradedNotebook]) -> list[tuple[str, ...]]:
    """The CSV rows (without header): each check part, each answer to grade by hand, a row for a
    notebook with nothing to grade, and per student a ``total`` row (of the checks) whose message lists
    the notebooks' problems and the answers left to grade by hand."""
    table = []
    for student, notebooks in groupby(sorted(graded, key=lambda g: (g.student, g.notebook)), key=lambda g: g.student):
        notebooks = list(notebooks)
        for notebook in notebooks:
            if not notebook.grades and not notebook.answers:
                table.append((student, notebook.notebook, "", "", "no", "0", "0", "; ".join(notebook.notes)))
            for grade in notebook.grades:
                table.append((student, grade.notebook, grade.check, grade.part, "yes" if grade.passed else "no",
                              _number(grade.points), _number(grade.max_points), grade.message))
            for answer in notebook.answers:
                verdict, points = answer_verdict(answer)
                comment = f"your comment: {answer.comment}; the answer: " if answer.comment else ""
                table.append((student, notebook.notebook, answer.question, "by hand", verdict, points,
                              _number(answer.max_points), comment + answer.text))
            if notebook.late_by is not None:  # the policy for late points is yours: the row says how late
                table.append((student, notebook.notebook, "late", "", "late", "", "", lateness_text(notebook)))
        notes = "; ".join([*(f"{notebook.notebook}: {note}" for notebook in notebooks for note in notebook.notes),
                           *filter(None, [by_hand(notebooks)])])
        table.append((student, "", "total", "", "", _number(sum(n.points for n in notebooks)),
                      _number(sum(n.max_points for n in notebooks)), notes))
    return table


def write_csv(graded: list[GradedNotebook], path: Path) -> None:
    """The grade table, written atomically: an earlier table is replaced whole or not at all."""
    def write(temporary: Path) -> None:
        with open(temporary, "w", newline="", encoding="utf-8") as file:
            writer = csv.writer(file)
            writer.writerow(COLUMNS)
            writer.writerows(rows(graded))
    atomic_write(path, write)


def feedback_text(notebook: GradedNotebook) -> str:
    """One student's feedback on one notebook, in Markdown: each check part with its points and message,
    the notebook's problems, and each answer to a question, which the instructor grades by hand."""
    earned, possible = notebook.check_points
    lines = [f"# {notebook.notebook}: feedback for {notebook.student}", "",
             f"**{_number(notebook.points)} of {_number(notebook.max_points)} points**: the checks"
             + (" and the agent test" if any(grade.part == "played" for grade in notebook.grades) else "")
             + f" {_number(earned)} of {_number(possible)}"]
    if notebook.answers:
        given = sum(answer.earned for answer in notebook.answers)
        possible = sum(answer.max_points for answer in notebook.answers)
        left = by_hand([notebook])
        lines[-1] += f", the questions {_number(given)} of {_number(possible)}" + (f" ({left})" if left else "")
    lines[-1] += "."
    if notebook.late_by is not None:
        lines += ["", lateness_text(notebook).capitalize() + "."]
    if notebook.grades:
        lines += ["", "## Checks", ""]
        for grade in notebook.grades:
            verdict = "passed" if grade.passed else "failed"
            part = f"{grade.part} part" if grade.part in ("visible", "hidden") else grade.part
            line = (f"- `{grade.check}`, {part}: {verdict}, "
                    f"{_number(grade.points)}/{_number(grade.max_points)}")
            lines.append(line + (f". {grade.message}" if grade.message else ""))
    if notebook.notes:
        lines += ["", "## About the notebook as a whole", "", *(f"- {note}" for note in notebook.notes)]
    if notebook.answers:
        lines += ["", "## Your answers to the questions", ""]
        for answer in notebook.answers:
            given = "still to grade" if answer.points is None and answer.text else (
                f"{_number(answer.earned)} of {_number(answer.max_points)}")
            lines += [f"### {answer.question} ({_points(answer.max_points)}): {given}", ""]
            lines += [f"> {line}" for line in answer.text.splitlines()] if answer.text else ["*No answer.*"]
            if answer.comment:
                lines += ["", answer.comment]
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def write_feedback(graded: list[GradedNotebook], folder: Path) -> list[Path]:
    """``folder/<student>/<notebook>.md`` for each graded notebook, each written atomically; return their paths."""
    written = []
    for notebook in graded:
        path = Path(folder) / notebook.student / f"{Path(notebook.notebook).stem}.md"
        text = feedback_text(notebook)
        atomic_write(path, lambda temporary, text=text: temporary.write_text(text, encoding="utf-8"))
        written.append(path)
    return written


def write_leaderboards(graded: list[GradedNotebook], demo, folder: Path) -> list[Path]:
    """A leaderboard (CSV and page, :func:`~rl_course.instructor.grade.demo_day.write_leaderboard`) for each agent
    test the class played; the paths written."""
    written = []
    for name in sorted({notebook.notebook for notebook in graded if notebook.games is not None}):
        notebooks = [notebook for notebook in graded if notebook.notebook == name and notebook.games is not None]
        test = AGENT_TESTS[Path(name).stem]
        scored = {notebook.student: next(grade.points for grade in notebook.grades if grade.check == AGENT_TEST)
                  for notebook in notebooks}
        written += demo_day.write_leaderboard([notebook.games for notebook in notebooks], test, scored,
                                              demo.seeds[test.notebook], demo.scheme, Path(folder))
    return written


def _table(header: tuple[str, ...], body: list[tuple[str, ...]]) -> str:
    widths = [max(len(str(row[i])) for row in [header, *body]) for i in range(len(header))]
    lines = ["  ".join(str(cell).ljust(width) for cell, width in zip(row, widths)).rstrip() for row in [header, *body]]
    lines.insert(1, "  ".join("-" * width for width in widths))
    return "\n".join(lines)


def _shorten(text: str, width: int = 70) -> str:
    return text if len(text) <= width else text[:width - 3] + "..."


def summary(graded: list[GradedNotebook]) -> str:
    """Two plain-text tables: points per student and notebook (every part's, the hand grades merged; the answers
    still to grade by hand beside them), and how many students passed each check or answered each question."""
    per_student = []
    for student, notebooks in groupby(sorted(graded, key=lambda g: (g.student, g.notebook)), key=lambda g: g.student):
        notebooks = list(notebooks)
        scores = ", ".join(f"{n.notebook} {_number(n.points)}/{_number(n.max_points)}" for n in notebooks)
        total = f"{_number(sum(n.points for n in notebooks))}/{_number(sum(n.max_points for n in notebooks))}"
        problems = "; ".join(note for n in notebooks for note in n.notes)
        per_student.append((student, total, scores, by_hand(notebooks), _shorten(problems)))
    by_check: dict[tuple[str, str, str], list] = {}  # in the notebooks' order, as the grades come
    answered: dict[tuple[str, str], list] = {}
    for notebook in sorted(graded, key=lambda g: g.notebook):
        for grade in notebook.grades:
            by_check.setdefault((grade.notebook, grade.check, grade.part), []).append(grade)
        for answer in notebook.answers:
            answered.setdefault((notebook.notebook, answer.question), []).append(answer)
    per_check = []
    for (notebook, check, part), group in by_check.items():
        failures = Counter(grade.message for grade in group if not grade.passed)
        common = failures.most_common(1)[0][0] if failures else ""
        per_check.append((notebook, check, part, f"{sum(g.passed for g in group)}/{len(group)}", _shorten(common)))
    per_check += [(notebook, question, "by hand", f"{sum(bool(a.text) for a in group)}/{len(group)} answered", "")
                  for (notebook, question), group in answered.items()]
    header = ("student", "total", "per notebook", "by hand", "problems")
    if not any(row[3] for row in per_student):  # no questions: no column for them
        header, per_student = header[:3] + header[4:], [row[:3] + row[4:] for row in per_student]
    return "\n\n".join([_table(header, per_student),
                        _table(("notebook", "check", "part", "passed", "most common failure"), per_check)])
