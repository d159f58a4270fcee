"""Collect: a class's hand-ins as they come (a learning platform's download, a zip of it, or one folder per
student) -> one :class:`Submission` per notebook handed in, each knowing its student, the files handed in beside
it (the weights of notebooks 05 and 06), and when it was handed in.

The layouts, recognised file by file from the path below the folder given:

=============  ===========================================================  =====================================
layout         a file's path                                                the student
=============  ===========================================================  =====================================
Canvas         ``doejane_12345_67890_01_qlearning-1.ipynb`` (``_late_``      the name before the ids
               before the ids when late)
Moodle         ``Jane Doe_12345_assignsubmission_file_/01_qlearning.ipynb``  the name before the id
               (or that folder's name and the file's joined, flat)
Blackboard     ``Lab 1_jdoe_attempt_2027-01-15-10-30-00_01_qlearning.ipynb``  the user name; the attempt's time
folders        ``alice/01_qlearning.ipynb``, ``alice/workbook/...``           the first folder below the root
=============  ===========================================================  =====================================

``names`` (``grade --names REGEX``, as nbgrader's ``zip_collect`` takes one) replaces them: a regular expression
matched against each file's path below the root, whose group ``student`` names the student and whose optional
groups ``file`` (the file's own name) and ``timestamp`` (``YYYY-MM-DD-HH-MM-SS``) say the rest.
"""

from __future__ import annotations

import csv
import os
import re
import shutil
import zipfile
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from pathlib import Path, PurePosixPath

PLATFORM_LAYOUTS = {
    "Canvas": r"(?P<student>[^/_]+)_(?:(?P<late>late)_)?\d+_\d+_(?P<file>[^/]+)",
    "Moodle": r"(?P<student>[^/_]+)_\d+_assignsubmission_(?:file|onlinetext)_(?:/.*/|/)?(?P<file>[^/]+)",
    "Blackboard": r"[^/]*?_(?P<student>[^/_]+)_attempt_(?P<timestamp>\d{4}(?:-\d\d){5})(?:_(?P<file>[^/]+))?",
    "folders": r"(?P<student>[^/]+)/(?:.*/)?(?P<file>[^/]+)",
}
TIMESTAMP = "%Y-%m-%d-%H-%M-%S"
IGNORED = (".ipynb_checkpoints", "__MACOSX")  # Jupyter's autosaves and macOS's archive resource forks


class CollectError(ValueError):
    """A download that cannot be read as a class, or a ``--names`` pattern that cannot name a student."""


@dataclass(frozen=True)
class HandedIn:
    """One file as a student handed it in: who, its own name (the platform's prefix removed), where it lies."""

    student: str
    name: str
    path: Path
    inside: bool  # whether the file it leads to is inside the folder searched
    at: datetime  # when it was handed in: the platform's time, else the file's
    late_by_platform: bool = False  # the platform marked it late (Canvas)


@dataclass(frozen=True)
class Submission:
    """One notebook handed in, with everything its student handed in beside it."""

    student: str
    path: Path  # the notebook, as found, links not resolved
    inside: bool = True  # whether the file it leads to is inside the folder searched
    name: str = ""  # the notebook's own file name (the platform's prefix removed); the path's name by default
    files: tuple[HandedIn, ...] = field(default=(), compare=False)  # all its student's files, the notebook's too
    at: datetime | None = None  # when it was handed in
    late_by_platform: bool = False

    def __post_init__(self):
        if not self.name:
            object.__setattr__(self, "name", self.path.name)

    def handed_in_file(self, wanted: str) -> HandedIn | list[HandedIn] | None:
        """The file its student handed in as ``wanted`` (``td3_carracing_actor.pt``), whatever suffix the platform
        or a copy added (``td3_carracing_actor-1.pt``, ``td3_carracing_actor (2).pt``); several such files are
        returned as a list for the caller to refuse; None when there is none."""
        stem, suffix = Path(wanted).stem, Path(wanted).suffix
        exact = [file for file in self.files if file.name == wanted]
        if len(exact) == 1:
            return exact[0]
        near = [file for file in self.files if Path(file.name).suffix == suffix
                and re.fullmatch(re.escape(stem) + r"(?:[-_ ]?\(?\d+\)?|[-_ ]copy\d*)?", Path(file.name).stem,
                                 flags=re.IGNORECASE)]
        return near[0] if len(near) == 1 else (near or None)


def compile_names(pattern: str | None) -> list[re.Pattern]:
    """The layouts to try, in order: ``pattern`` alone where given (its group ``student`` required), else the
    platforms' and the folders'."""
    if pattern is None:
        return [re.compile(layout) for layout in PLATFORM_LAYOUTS.values()]
    try:
        compiled = re.compile(pattern)
    except re.error as error:
        raise CollectError(f"--names {pattern!r} is not a regular expression: {error}") from None
    if "student" not in compiled.groupindex:
        raise CollectError(f"--names {pattern!r} has no group (?P<student>...) to name the student by")
    return [compiled]


def extract(archive: Path, folder: Path) -> Path:
    """Unpack a platform's zip into ``folder``, each file keeping the time the archive records for it (when it
    was handed in, for ``--deadline``); a member whose path leaves the folder is refused."""
    target = folder / archive.stem
    try:
        with zipfile.ZipFile(archive) as download:
            for member in download.infolist():
                path = PurePosixPath(member.filename)
                if path.is_absolute() or ".." in path.parts:
                    raise CollectError(f"{archive}: its member {member.filename!r} would land outside the folder "
                                       "it is unpacked in; unpack the archive yourself and grade the folder")
                if member.is_dir():
                    continue
                destination = target.joinpath(*path.parts)
                destination.parent.mkdir(parents=True, exist_ok=True)
                with download.open(member) as source, open(destination, "wb") as copy:
                    shutil.copyfileobj(source, copy)
                stamp = datetime(*member.date_time).timestamp()
                os.utime(destination, (stamp, stamp))
    except zipfile.BadZipFile as error:
        raise CollectError(f"{archive}: not a zip archive ({error}); give the platform's download as it came, "
                           "or the folder it unpacks to") from None
    return target


def handed_in(root: Path, patterns: list[re.Pattern]) -> tuple[list[HandedIn], list[Path]]:
    """Every file below ``root`` that a layout names a student for, and the files that none does."""
    files, unnamed = [], []
    for path in sorted(root.rglob("*")):
        parts = path.relative_to(root).parts
        skipped = any(part in IGNORED or part.startswith(".") for part in parts)
        if skipped or (path.is_dir() and path.suffix != ".ipynb"):  # a folder named like a notebook: its row says so
            continue
        found = next(filter(None, (pattern.fullmatch("/".join(parts)) for pattern in patterns)), None)
        if found is None:
            unnamed.append(path)
            continue
        groups = found.groupdict()
        at = (datetime.strptime(groups["timestamp"], TIMESTAMP) if groups.get("timestamp")
              else datetime.fromtimestamp(path.lstat().st_mtime))
        files.append(HandedIn(groups["student"].strip(), groups.get("file") or path.name, path.absolute(),
                              within_own(path, root, parts), at, bool(groups.get("late"))))
    return files, unnamed


def within_own(path: Path, root: Path, parts: tuple[str, ...]) -> bool:
    """Whether the file leads to the student's own hand-in: inside the student's folder (the first one below the
    root), or, in a flat download, the file itself and no link (a link there leads to another's file or out)."""
    if len(parts) > 1:
        return path.resolve().is_relative_to((root / parts[0]).resolve())
    return not path.is_symlink()


def latest_attempts(files: list[HandedIn]) -> list[HandedIn]:
    """Where a platform keeps several attempts of a student, each named by its time (Blackboard), the last
    attempt's files; the files of the other layouts all stay."""
    last: dict[str, datetime] = {}
    for file in files:
        if _is_attempt(file):
            last[file.student] = max(last.get(file.student, file.at), file.at)
    return [file for file in files if not _is_attempt(file) or file.at == last[file.student]]


def _is_attempt(file: HandedIn) -> bool:
    return "_attempt_" in file.path.name


@dataclass
class Collected:
    """What :func:`collect` found: the notebooks handed in, and the files no layout names a student for."""

    submissions: list[Submission]
    unnamed: list[Path]


def collect(paths: list[Path], unpack_folder: Path, names: str | None = None) -> Collected:
    """The notebooks handed in under ``paths`` (folders, platform downloads, zips of them, or single notebooks),
    one :class:`Submission` each; a zip is unpacked into ``unpack_folder``, which must outlive the grading."""
    patterns = compile_names(names)
    submissions, unnamed = [], []
    for path in map(Path, paths):
        if path.is_file() and path.suffix.lower() == ".zip":
            path = extract(path, unpack_folder)
        if path.is_dir():
            files, left = handed_in(path, patterns)
            files, unnamed = latest_attempts(files), unnamed + left
        elif path.exists() or path.is_symlink():  # a single notebook: its folder names its student
            parent = path.absolute().parent
            files = [HandedIn(parent.name, path.name, path.absolute(), path.resolve().is_relative_to(parent.resolve()),
                              datetime.fromtimestamp(path.lstat().st_mtime))]
        else:
            raise FileNotFoundError(f"{path}: no such notebook, folder or zip")
        by_student: dict[str, list[HandedIn]] = {}
        for file in files:
            by_student.setdefault(file.student, []).append(file)
        for student, theirs in by_student.items():
            submissions += [Submission(student, file.path, file.inside, file.name, tuple(theirs), file.at,
                                       file.late_by_platform)
                            for file in theirs if file.name.endswith(".ipynb")]
    return Collected(sorted(set(submissions), key=lambda s: (s.student, s.name)), unnamed)


def lateness(submission: Submission, deadline: datetime | None) -> timedelta | None:
    """How long after ``deadline`` the notebook was handed in; None when on time (or no deadline was given).
    A platform's own mark counts too, as a lateness of unknown length (zero)."""
    if deadline is not None and submission.at is not None and submission.at > deadline:
        return submission.at - deadline
    return timedelta(0) if submission.late_by_platform else None


def student_key(name: str) -> str:
    """A name as rosters and platforms both spell it: case, spaces and punctuation ignored ("Doe, Jane" and
    "doejane" are one student; "Jane Doe" is the same as "jane_doe")."""
    return re.sub(r"[\W_]", "", name.casefold())


def read_roster(path: Path) -> list[str]:
    """The students a roster CSV lists, in its column ``student`` (named as the platform names them in the files
    it hands over); its other columns are the instructor's."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as file:
            rows = list(csv.DictReader(file))
    except OSError as error:
        raise CollectError(f"--roster {path}: cannot be read ({error.strerror or error})") from None
    if not rows or "student" not in rows[0]:
        raise CollectError(f"--roster {path}: a CSV whose header has a column 'student' and one row per student")
    students = [row["student"].strip() for row in rows]
    blank = [index + 2 for index, name in enumerate(students) if not name]
    if blank:
        raise CollectError(f"--roster {path}: line {blank[0]} names no student; fill in or delete the line")
    seen: dict[str, str] = {}
    for name in students:
        if student_key(name) in seen:
            raise CollectError(f"--roster {path}: {seen[student_key(name)]!r} and {name!r} are one student twice")
        seen[student_key(name)] = name
    return students


def read_deadline(text: str) -> datetime:
    """``--deadline`` as ISO 8601 (``2027-01-15T23:59``, this machine's time; or with its offset, ``+01:00``)."""
    try:
        deadline = datetime.fromisoformat(text)
    except ValueError:
        raise CollectError(f"--deadline {text!r}: give a date and time as 2027-01-15T23:59") from None
    return deadline.astimezone().replace(tzinfo=None) if deadline.tzinfo else deadline
