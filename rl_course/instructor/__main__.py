"""``python -m rl_course.instructor TOOL ...``: the instructor's tools by name."""

from __future__ import annotations

import argparse
import importlib

TOOLS = {"release": ("rl_course.instructor.release", "write the student edition (notebooks and library)"),
         "grade": ("rl_course.instructor.grade.__main__", "grade a class's notebooks"),
         "bench": ("rl_course.instructor.bench.__main__", "run a benchmark that prints figures"),
         "strip": ("rl_course.instructor.strip", "film the shipped agents for the README")}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.instructor", description=__doc__.split(":")[1].strip(),
                                     epilog="; ".join(f"{name}: {help}" for name, (_, help) in TOOLS.items())
                                     + "; training the shipped runs: python -m rl_course.pretrained train NAME")
    parser.add_argument("tool", choices=sorted(TOOLS))
    args, rest = parser.parse_known_args(argv)
    importlib.import_module(TOOLS[args.tool][0]).main(rest)


if __name__ == "__main__":
    main()
