"""How long a student's run takes to reach the agent test's baseline (a mean of 300) on tracks nobody saw.

    python -m rl_course.instructor bench homework 05_td3_carracing --seeds 0 1 2 [--max-steps 30000] [--threads 1]

The notebook's agent (the registry entry's recipe, built by the library from the lessons: the reference
solution of every TODO) trains from each seed as the notebook trains it, and every ``--every`` agent steps
drives 10 unseen tracks (seeds from 60,000: no notebook, evaluation, validation or test uses them); the run
stops once two evaluations in a row reach the baseline, or at ``--max-steps``. Printed per seed: the first
agent step at which the mean reached 300, the first from which two evaluations in a row did, their minutes of
training (evaluations excluded) on this machine and its threads, and every evaluation; the last line is the
JSON of all seeds. Run seeds one at a time, or two at a time with one thread each, on an otherwise idle
machine: the minutes are wall-clock.
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from rl_course import pretrained, td3
from rl_course.arguments import positive_int
from rl_course.graded_agent import AGENT_TESTS, held

UNSEEN_TRACKS = range(60_000, 60_010)


def reach_baseline(notebook: str, seed: int, max_steps: int, every: int) -> dict:
    """One seed's run: the evaluations ``(step, training minutes, mean)`` and the first step at the baseline."""
    entry, baseline = pretrained.entry_of(AGENT_TESTS[notebook].entry), AGENT_TESTS[notebook].full_marks_at
    h = entry["hyperparameters"]
    env = pretrained.make_env(entry, **entry.get("train_env_kwargs", {}))
    agent = td3.build_td3_agent(env, h, entry["steps"], seed)
    eval_env, evaluations = pretrained.make_env(entry), []
    started = time.perf_counter()
    for end in range(every, max_steps + 1, every):
        agent.train(end, warmup_steps=h["warmup_steps"], update_every=h.get("update_every", 1), progress=False)
        mean = agent.evaluate(UNSEEN_TRACKS, eval_env).mean
        evaluations.append((end, round(agent.train_seconds / 60, 1), round(mean, 1)))
        print(f"{notebook} seed {seed}: step {end:,}, {agent.train_seconds / 60:.1f} min, unseen tracks {mean:.1f}",
              flush=True)
        if held(evaluations, baseline):
            break
    first = next((evaluation for evaluation in evaluations if evaluation[2] >= baseline), None)
    kept = held(evaluations, baseline)
    return {"seed": seed, "first_step": first and first[0], "first_minutes": first and first[1],
            "held_step": kept and kept[0], "held_minutes": kept and kept[1], "evaluations": evaluations,
            "wall_minutes": round((time.perf_counter() - started) / 60, 1)}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.instructor bench homework",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("notebook", choices=sorted(AGENT_TESTS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--max-steps", type=positive_int, default=30_000)
    parser.add_argument("--every", type=positive_int, default=2_500)
    parser.add_argument("--threads", type=positive_int, default=1)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    runs = [reach_baseline(args.notebook, seed, args.max_steps, args.every) for seed in args.seeds]
    for run in runs:
        first = (f"first reached at agent step {run['first_step']:,} ({run['first_minutes']} min of training)"
                 if run["first_step"] else f"not reached within {args.max_steps:,} agent steps")
        kept = (f"held (two evaluations in a row) from {run['held_step']:,} ({run['held_minutes']} min)"
                if run["held_step"] else "not held within the run")
        baseline = AGENT_TESTS[args.notebook].full_marks_at
        print(f"seed {run['seed']}: the baseline of {baseline:g} on unseen tracks {first}; {kept}")
    print(json.dumps({"notebook": args.notebook, "threads": args.threads, "runs": runs}))


if __name__ == "__main__":
    main()
