"""``python -m rl_course.instructor TOOL ...``: the instructor's tools by name."""

from __future__ import annotations

import argparse
import importlib
import sys

TOOLS = {"release": ("rl_course.instructor.release", "write the student edition (notebooks and library)"),
         "grade": ("rl_course.instructor.grade.__main__", "grade a class's notebooks"),
         "bench": ("rl_course.instructor.bench.__main__", "run a benchmark that prints figures"),
         "strip": ("rl_course.instructor.strip", "film the shipped agents for the README")}


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in TOOLS:  # the tool reads the rest, --help included: its own options are shown
        importlib.import_module(TOOLS[argv[0]][0]).main(argv[1:])
        return
    parser = argparse.ArgumentParser(prog="python -m rl_course.instructor", description=__doc__.split(":")[1].strip(),
                                     epilog="; ".join(f"{name}: {help}" for name, (_, help) in TOOLS.items())
                                     + "; training the shipped runs: python -m rl_course.pretrained train NAME; "
                                     "each tool's options: python -m rl_course.instructor TOOL --help")
    parser.add_argument("tool", choices=sorted(TOOLS))
    parser.parse_args(argv)


if __name__ == "__main__":
    main()
