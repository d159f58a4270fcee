"""python -m rl_course.instructor.grade SUBMISSION... --out grades.csv"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from rl_course.arguments import positive_float, positive_int
from rl_course.instructor.grade import DEFAULT_JOBS, DEFAULT_TIME_LIMIT, grade, report
from rl_course.instructor.grade.submission import find_submissions
from rl_course.instructor.release import DEFAULT_SOURCE


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.instructor.grade",
                                     description="Grade student notebooks with the visible and hidden checks.")
    parser.add_argument("submissions", nargs="+", type=Path,
                        help="notebooks, or folders searched for them; a notebook's folder names its student")
    parser.add_argument("--out", type=Path, required=True, help="the CSV to write")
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
    try:
        graded = grade(args.submissions, args.instructor, args.time_limit,
                       progress=lambda message: print(message, file=sys.stderr, flush=True), jobs=args.jobs)
    except FileNotFoundError as error:
        parser.exit(2, f"grading failed: {error}\n")
    empty = [str(path) for path in args.submissions if path.is_dir() and not find_submissions([path])]
    for path in empty:
        print(f"warning: {path} holds no notebook (*.ipynb); was it the right folder?", file=sys.stderr)
    if not graded:
        parser.exit(1, f"nothing graded: no notebooks found; {args.out} not written\n")
    report.write_csv(graded, args.out)
    feedback = report.write_feedback(graded, args.feedback or folder / "feedback")
    print(report.summary(graded))
    print(f"\nwrote {len(feedback)} feedback files to {args.feedback or folder / 'feedback'}")
    print(f"wrote {args.out}")
    if empty:
        parser.exit(1, f"{len(empty)} of the folders given held no notebook (see the warnings above)\n")


if __name__ == "__main__":
    main()
