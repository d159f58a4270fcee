"""python -m rl_course.instructor.grade SUBMISSION... --out grades.csv [--roster students.csv] [--deadline ...]"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from rl_course.arguments import positive_float, positive_int
from rl_course.instructor.grade import DEFAULT_JOBS, DEFAULT_TIME_LIMIT, DemoDay, demo_day, grade, hand_grades, report
from rl_course.instructor.grade.collect import CollectError, collect, read_deadline, read_roster
from rl_course.instructor.release import DEFAULT_SOURCE


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.instructor.grade",
                                     description="Grade student notebooks with the visible and hidden checks.")
    parser.add_argument("submissions", nargs="+", type=Path,
                        help="a learning platform's download (Canvas, Moodle, Blackboard), as a folder or the zip "
                             "itself; a folder of one folder per student; or notebooks")
    parser.add_argument("--out", type=Path, required=True, help="the CSV to write")
    parser.add_argument("--names", metavar="REGEX", default=None,
                        help="a regular expression matched against each file's path in the download, whose group "
                             "(?P<student>...) names the student (optional groups: file, timestamp); default: the "
                             "platforms' layouts, then one folder per student")
    parser.add_argument("--roster", type=Path, default=None,
                        help="a CSV with a column 'student' listing the class: each student gets a row for every "
                             "notebook, 0 where it was not handed in")
    parser.add_argument("--deadline", default=None,
                        help="hand-ins after it are marked late, by how much: 2027-01-15T23:59 (this machine's time) "
                             "or with an offset, 2027-01-15T23:59+01:00")
    parser.add_argument("--agent-seeds", default=None,
                        help="the demo-day tracks the agent tests play: a range (31000-31009), a list (5,17,23) or a "
                             "file of seeds kept out of the release; default: drawn at random at the first grading and "
                             f"kept in {demo_day.SEED_FILE} beside the CSV, so that a regrade plays the same")
    parser.add_argument("--agent-scheme", choices=demo_day.SCHEMES, default="linear",
                        help="the agent tests' points: linear (in proportion to the mean, full marks at 300) or lab "
                             "(the lab's baseline tiers and the rank among the class's own agents)")
    parser.add_argument("--lab-weights", default="15,35",
                        help="the lab scheme's baseline and rank shares (default: 15,35, as the lab weighs them)")
    parser.add_argument("--games-time-limit", type=positive_float, default=None,
                        help="seconds for one weights file's games (default: 30 a CarRacing game, 15 a walker's)")
    parser.add_argument("--hand-grades", type=Path, default=None,
                        help="the answers to grade by hand, with your points: read and kept by every regrade "
                             "(default: hand_grades.csv beside the CSV)")
    parser.add_argument("--feedback", type=Path, default=None,
                        help="folder for the feedback files, one per student and notebook "
                             "(default: feedback/ beside the CSV)")
    parser.add_argument("--instructor", type=Path, default=DEFAULT_SOURCE,
                        help="folder of the instructor notebooks (default: the course's notebooks/)")
    parser.add_argument("--time-limit", type=positive_float, default=DEFAULT_TIME_LIMIT,
                        help=f"seconds each notebook may run, checks included (default: {DEFAULT_TIME_LIMIT})")
    parser.add_argument("--jobs", type=positive_int, default=DEFAULT_JOBS,
                        help=f"submissions run at once, each in its own kernel (default: {DEFAULT_JOBS}, one per core)")
    args = parser.parse_args(argv)
    folder = args.out.parent if str(args.out.parent) else Path(".")
    if not folder.is_dir():  # found now, not after grading the whole class
        parser.error(f"--out {args.out}: the folder {folder} does not exist; create it or write elsewhere")
    if args.out.is_dir() or not os.access(folder, os.W_OK):
        parser.error(f"--out {args.out}: cannot write a file there; name a CSV file in a folder you can write to")
    hand_grades_path = args.hand_grades or folder / "hand_grades.csv"
    try:  # read before a class is graded: a mistake in them is told now
        roster = read_roster(args.roster) if args.roster else None
        deadline = read_deadline(args.deadline) if args.deadline else None
        kept = hand_grades.read_hand_grades(hand_grades_path)
        demo = DemoDay(demo_day.demo_seeds(args.agent_seeds, folder), args.agent_scheme,
                       demo_day.parse_lab_weights(args.lab_weights), args.games_time_limit)
    except (CollectError, hand_grades.HandGradesError, demo_day.DemoDayError) as error:
        parser.exit(2, f"grading failed: {error}\n")
    try:
        graded = grade(args.submissions, args.instructor, args.time_limit,
                       progress=lambda message: print(message, file=sys.stderr, flush=True), jobs=args.jobs,
                       names=args.names, roster=roster, deadline=deadline, demo=demo)
    except (FileNotFoundError, CollectError) as error:
        parser.exit(2, f"grading failed: {error}\n")
    with tempfile.TemporaryDirectory() as unpacked:
        empty = [str(path) for path in args.submissions
                 if path.is_dir() and not collect([path], Path(unpacked), args.names).submissions]
    for path in empty:
        print(f"warning: {path} holds no notebook (*.ipynb); was it the right folder?", file=sys.stderr)
    if not graded:
        parser.exit(1, f"nothing graded: no notebooks found; {args.out} not written\n")
    rows = hand_grades.merge(graded, kept)
    hand_grades.write_hand_grades(hand_grades_path, rows)
    report.write_csv(graded, args.out)
    feedback = report.write_feedback(graded, args.feedback or folder / "feedback")
    for board in report.write_leaderboards(graded, demo, folder):
        print(f"wrote {board}")
    print(report.summary(graded))
    print(f"\nwrote {len(feedback)} feedback files to {args.feedback or folder / 'feedback'}")
    to_grade = sum(row.points is None for row in rows)
    print(f"wrote {hand_grades_path}: {len(rows)} answers, {to_grade} still to grade (fill in their points there, "
          "then grade again)")
    print(f"wrote {args.out}")
    if empty:
        parser.exit(1, f"{len(empty)} of the folders given held no notebook (see the warnings above)\n")


if __name__ == "__main__":
    main()
