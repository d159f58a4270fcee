"""Command line of :mod:`rl_course.pretrained`: list, evaluate, train, ablate."""

from __future__ import annotations

import argparse
import json

import torch

from rl_course import ablations, pretrained
from rl_course.arguments import non_negative_int, positive_int


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.pretrained", description="Shipped weights.")
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("list", help="the entries, with how each was trained")
    evaluate = commands.add_parser("evaluate", help="evaluate an entry on seeded episodes")
    evaluate.add_argument("name")
    evaluate.add_argument("--episodes", type=positive_int, default=10)
    evaluate.add_argument("--seed", type=non_negative_int, default=pretrained.DEFAULT_EVALUATION_SEED,
                          help="episode i is reset with seed S + i (default %(default)s)")
    train = commands.add_parser("train", help="rerun an entry's full-budget training and rewrite its files")
    train.add_argument("name")
    train.add_argument("--checkpoint-dir", default="runs/pretrained",
                       help="where long runs checkpoint, and resume from (default %(default)s)")
    ablate = commands.add_parser("ablate", help="train a TD3 entry's ablations at their full budget")
    ablate.add_argument("name")
    ablate.add_argument("--jobs", type=positive_int, default=1, help="runs trained at once, each in its own process")
    ablate.add_argument("--checkpoint-dir", default="runs/pretrained",
                        help="where the runs checkpoint, and resume from (default %(default)s)")
    args = parser.parse_args(argv)
    try:
        if args.command == "list":
            for name, entry in pretrained.registry().items():
                print(f"{name:24} {entry['env_id']:16} {entry['wall_time_s'] or '-':>8} s  {entry['command']}")
        elif args.command == "evaluate":
            # the entry's torch threads (default one, as the notebooks use), as its training evaluated with: the
            # same rounding of the networks' sums (a walker can fall or not, a paddle miss or not, on such a
            # difference), so the table its notebook prints; `train` sets them itself
            torch.set_num_threads(pretrained.entry_of(args.name).get("torch_threads", 1))
            result = pretrained.evaluate_pretrained(args.name, args.episodes, args.seed)
            print(result.table())
            print(json.dumps({"name": args.name, **result.summary()}))
        elif args.command == "ablate":
            block = ablations.ablate(args.name, args.checkpoint_dir, args.jobs)
            print(f"ablated {args.name} in {block['wall_time_s']} s of runs on {block['hardware']}")
        else:
            entry = pretrained.train(args.name, args.checkpoint_dir)
            print(f"trained {args.name} in {entry['wall_time_s']} s on {entry['hardware']}")
    except (KeyError, ValueError, FileNotFoundError) as error:  # a wrong name, entry or file: one line, no traceback
        parser.exit(2, f"error: {error.args[0]}\n")


if __name__ == "__main__":
    main()
