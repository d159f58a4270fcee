"""Command line of :mod:`rl_course.pretrained`: list, show, evaluate, train, ablate."""

from __future__ import annotations

import argparse
import importlib
import json

import torch

from rl_course import pretrained
from rl_course.ablations import BLOCKS
from rl_course.arguments import non_negative_int, positive_int
from rl_course.files import CheckpointMismatchError, DamagedFileError


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.pretrained", description="Shipped weights.")
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("list", help="the entries, with how each was trained")
    show = commands.add_parser("show", help="how one entry's run was made: budget, command, hardware, time")
    show.add_argument("name")
    evaluate = commands.add_parser("evaluate", help="evaluate an entry on seeded episodes")
    evaluate.add_argument("name")
    evaluate.add_argument("--episodes", type=positive_int, default=10)
    evaluate.add_argument("--seed", type=non_negative_int, default=pretrained.DEFAULT_EVALUATION_SEED,
                          help="episode i is reset with seed S + i (default %(default)s)")
    evaluate.add_argument("--record", action="store_true",
                          help="write the episodes into the entry, as the test its notebook prints (instructors)")
    train = commands.add_parser("train", help="rerun an entry's full-budget training and rewrite its files")
    train.add_argument("name")
    train.add_argument("--checkpoint-dir", default="runs/pretrained",
                       help="where long runs checkpoint, and resume from (default %(default)s)")
    ablate = commands.add_parser("ablate", help="train a TD3 entry's ablations, pilots or decline pilots at their "
                                 "budget")
    ablate.add_argument("name")
    ablate.add_argument("--block", choices=BLOCKS, default="ablations",
                        help="the entry's block of runs: the ablations of its tricks, the pilots of candidate "
                             "recipes, or the longer pilots of a late decline's candidate causes (default "
                             "%(default)s)")
    ablate.add_argument("--jobs", type=positive_int, default=1, help="runs trained at once, each in its own process")
    ablate.add_argument("--checkpoint-dir", default="runs/pretrained",
                        help="where the runs checkpoint, and resume from (default %(default)s)")
    args = parser.parse_args(argv)
    try:
        if args.command == "list":
            for name, entry in pretrained.registry().items():
                print(f"{name:24} {entry['env_id']:16} {entry['wall_time_s'] or '-':>8} s  {entry['command']}")
        elif args.command == "show":
            print(pretrained.provenance(args.name))
        elif args.command == "evaluate":
            # the entry's torch threads (default one, as the notebooks use), as its training evaluated with: the
            # same rounding of the networks' sums (a walker can fall or not, a paddle miss or not, on such a
            # difference), so the table its notebook prints; `train` sets them itself
            torch.set_num_threads(pretrained.entry_of(args.name).get("torch_threads", 1))
            if args.record:
                instructor_tool("training").record_test(args.name, args.episodes, args.seed)
                result = pretrained.recorded_test(args.name)
            else:
                result = pretrained.evaluate_pretrained(args.name, args.episodes, args.seed)
            print(result.table())
            print(json.dumps({"name": args.name, **result.summary()}))
        elif args.command == "ablate":
            block = instructor_tool("ablations").ablate(args.name, args.checkpoint_dir, args.jobs, args.block)
            print(f"trained {args.name}'s {args.block} in {block['wall_time_s']} s of runs on {block['hardware']}")
        else:
            entry = instructor_tool("training").train(args.name, args.checkpoint_dir)
            print(f"trained {args.name} in {entry['wall_time_s']} s on {entry['hardware']}")
    except USER_MISTAKES as error:  # the user's to mend, in one line; any other error is the code's: its traceback
        parser.exit(2, f"error: {error.args[0] if error.args else type(error).__name__}\n")


class MissingToolError(LookupError):
    """An instructor's tool asked of the student edition, which leaves them out."""


# a wrong entry name or entry, a missing or damaged file, a checkpoint of another run, a tool this edition lacks
USER_MISTAKES = (pretrained.UnknownEntryError, pretrained.EntryError, FileNotFoundError, DamagedFileError,
                 CheckpointMismatchError, MissingToolError)


def instructor_tool(name: str):
    """``rl_course.instructor.<name>``: training the shipped runs is the instructor's, not in the student edition."""
    try:
        return importlib.import_module(f"rl_course.instructor.{name}")
    except ModuleNotFoundError as error:
        if not (error.name or "").startswith("rl_course.instructor"):
            raise
        raise MissingToolError("training the shipped runs is an instructor's tool, which the student edition leaves "
                               "out; run it from a clone of the course") from None


if __name__ == "__main__":
    main()
