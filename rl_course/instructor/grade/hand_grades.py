"""Score, by hand: the answers to the questions go into a file of their own, ``hand_grades.csv``, one row per
student and question with the answer; the instructor fills in the points (and a comment) there, and every
regrade merges them into the grades, the totals and the feedback files, and never overwrites them.

A regrade keeps every row the file holds (a student who is gone keeps theirs), adds a row for each new
answer, and writes the current answer beside the points. Where an answer changed after its points were
entered (a resubmission), the column ``changed`` says when the grader saw it, and stays until you clear it.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from rl_course.files import atomic_write
from rl_course.instructor.grade.collect import student_key

COLUMNS = ("student", "notebook", "question", "max_points", "points", "comment", "answer", "changed")


class HandGradesError(ValueError):
    """A hand-grades file that cannot be read as one; the message names the file, the line and what to fix."""


@dataclass
class HandGrade:
    """One row of the file: an answer and what the instructor gave it."""

    student: str
    notebook: str
    question: str
    max_points: float
    points: float | None  # None: not graded yet
    comment: str
    answer: str
    changed: str  # "" or when a regrade found the answer changed after its points were entered

    @property
    def key(self) -> tuple[str, str, str]:
        return student_key(self.student), self.notebook, self.question

    def row(self) -> tuple[str, ...]:
        points = "" if self.points is None else f"{self.points:g}"
        return (self.student, self.notebook, self.question, f"{self.max_points:g}", points, self.comment,
                self.answer, self.changed)


def read_hand_grades(path: Path) -> dict[tuple[str, str, str], HandGrade]:
    """The rows of ``path`` by (student, notebook, question); none where the file does not exist yet."""
    if not path.exists():
        return {}
    try:
        with open(path, newline="", encoding="utf-8-sig") as file:
            reader = csv.DictReader(file)
            missing = [column for column in COLUMNS if column not in (reader.fieldnames or [])]
            if missing:
                raise HandGradesError(f"{path}: no column {', '.join(missing)}; the grader writes the file with "
                                      f"the columns {', '.join(COLUMNS)}: keep them")
            rows = list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise HandGradesError(f"{path}: cannot be read as a CSV ({error})") from None
    grades = {}
    for line, row in enumerate(rows, start=2):
        try:
            max_points = float(row["max_points"])
        except ValueError:
            raise HandGradesError(f"{path}, line {line}: max_points {row['max_points']!r} is no number; the grader "
                                  "wrote it: put it back") from None
        grade = HandGrade(row["student"], row["notebook"], row["question"], max_points,
                          _points(path, line, row, max_points), row["comment"] or "", row["answer"] or "",
                          row["changed"] or "")
        if grade.key in grades:
            raise HandGradesError(f"{path}, line {line}: {grade.student}'s {grade.question} of {grade.notebook} "
                                  "has a row already; keep one")
        grades[grade.key] = grade
    return grades


def _points(path: Path, line: int, row: dict, max_points: float) -> float | None:
    text = (row["points"] or "").strip()
    if not text:
        return None
    try:
        points = float(text)
    except ValueError:
        points = None
    if points is None or not 0 <= points <= max_points:
        raise HandGradesError(f"{path}, line {line}: points {text!r} for {row['student']}'s {row['question']}: "
                              f"give a number from 0 to {max_points:g}, or leave it empty")
    return points


def merge(graded, kept: dict[tuple[str, str, str], HandGrade], now: datetime | None = None) -> list[HandGrade]:
    """Give each answer of ``graded`` (the class's :class:`~rl_course.instructor.grade.GradedNotebook` list) the
    points and comment of its row in ``kept``; return every row to write back: the kept ones, their answers
    brought up to date, and a new one for each answer not in the file yet."""
    stamp = (now or datetime.now()).strftime("%Y-%m-%d %H:%M")
    rows = dict(kept)
    for notebook in graded:
        for answer in notebook.answers:
            key = (student_key(notebook.student), notebook.notebook, answer.question)
            row = rows.get(key)
            if row is None:
                if not answer.text:  # no answer: nothing to grade, 0 points
                    continue
                row = rows[key] = HandGrade(notebook.student, notebook.notebook, answer.question, answer.max_points,
                                            None, "", answer.text, "")
            if row.answer != answer.text:
                if row.points is not None and not row.changed:
                    row.changed = stamp
                row.answer = answer.text
            row.max_points = answer.max_points
            answer.points, answer.comment, answer.changed = row.points, row.comment, bool(row.changed)
    return sorted(rows.values(), key=lambda row: (student_key(row.student), row.notebook, row.question))


def write_hand_grades(path: Path, rows: list[HandGrade]) -> None:
    """The file, written atomically: the instructor's points are in it whole or the old file stays."""
    def write(temporary: Path) -> None:
        with open(temporary, "w", newline="", encoding="utf-8") as file:
            writer = csv.writer(file)
            writer.writerow(COLUMNS)
            writer.writerows(row.row() for row in rows)
    atomic_write(path, write)
