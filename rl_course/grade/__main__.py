"""python -m rl_course.grade SUBMISSION... --out grades.csv"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rl_course.grade import DEFAULT_TIME_LIMIT, grade, report
from rl_course.release import DEFAULT_SOURCE


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.grade",
                                     description="Grade student notebooks with the visible and hidden checks.")
    parser.add_argument("submissions", nargs="+", type=Path,
                        help="notebooks, or folders searched for them; a notebook's folder names its student")
    parser.add_argument("--out", type=Path, required=True, help="the CSV to write")
    parser.add_argument("--instructor", type=Path, default=DEFAULT_SOURCE,
                        help="folder of the instructor notebooks (default: the course's notebooks/)")
    parser.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT,
                        help=f"seconds each notebook may run, checks included (default: {DEFAULT_TIME_LIMIT})")
    args = parser.parse_args(argv)
    try:
        graded = grade(args.submissions, args.instructor, args.time_limit,
                       progress=lambda message: print(message, file=sys.stderr, flush=True))
    except FileNotFoundError as error:
        parser.exit(2, f"grading failed: {error}\n")
    report.write_csv(graded, args.out)
    print(report.summary(graded))
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
