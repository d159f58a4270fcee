"""``python -m rl_course.instructor.bench buffers``: run one benchmark by name."""

from __future__ import annotations

import argparse
import importlib

BENCHMARKS = {"buffers": "rl_course.instructor.bench.buffers", "carracing": "rl_course.instructor.bench.carracing",
              "cartpole": "rl_course.instructor.bench.cartpole", "runs": "rl_course.instructor.bench.runs"}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.instructor.bench",
                                     description="Benchmarks that print figures.")
    parser.add_argument("name", choices=sorted(BENCHMARKS))
    args, rest = parser.parse_known_args(argv)
    importlib.import_module(BENCHMARKS[args.name]).main(rest)


if __name__ == "__main__":
    main()
