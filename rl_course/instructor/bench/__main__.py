"""``python -m rl_course.instructor.bench buffers``: run one benchmark by name."""

from __future__ import annotations

import argparse
import importlib
import sys

BENCHMARKS = {"buffers": "rl_course.instructor.bench.buffers", "carracing": "rl_course.instructor.bench.carracing",
              "cartpole": "rl_course.instructor.bench.cartpole", "grading": "rl_course.instructor.bench.grading",
              "homework": "rl_course.instructor.bench.homework",
              "runs": "rl_course.instructor.bench.runs"}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.instructor.bench",
                                     description="Benchmarks that print figures.")
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in BENCHMARKS:  # the benchmark reads the rest, --help included
        importlib.import_module(BENCHMARKS[argv[0]]).main(argv[1:])
        return
    parser.add_argument("name", choices=sorted(BENCHMARKS))
    parser.parse_args(argv)


if __name__ == "__main__":
    main()
