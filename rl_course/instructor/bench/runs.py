"""What the long runs cost on this machine: environment steps and learning steps per second.

    python -m rl_course.instructor.bench runs [--threads N] [--updates 20] [--layouts]

For each long registry entry (``pong-dqn``, ``bipedal-td3``, ``carracing-td3``)
this builds the entry's agent, fills its replay memory with random steps,
then times agent steps (the network's action, without exploration, plus the
environment with the entry's preprocessing) and learning steps (``agent.update()`` at the
entry's batch size), on the entry's torch threads (``torch_threads``, default 1)
unless ``--threads`` sets them for all. The last column estimates the run's cost
from both. Run it on an otherwise idle machine: the figures are wall-clock.

``--layouts`` also times the learning steps with the sampled frame stacks in
the standard memory layout instead of channels-last (``network_blocks.batch_layout``),
alternating the two on the same agent in rounds of 5, so that a busy machine
slows both alike: ``update_ms_standard_layout`` against ``update_ms`` is what the layout saves.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from contextlib import contextmanager

import torch

from rl_course import dqn, network_blocks, pretrained, td3

BUILDERS = {"dqn": dqn.build_dqn_agent, "td3": td3.build_td3_agent}
ENTRIES = ("pong-dqn", "bipedal-td3", "carracing-td3")


@contextmanager
def stack_layout(layout: str):
    """Scale frame stacks into ``"channels_last"`` (the networks' own choice) or, for comparison, ``"standard"``."""
    chosen = network_blocks.batch_layout
    if layout == "standard":
        network_blocks.batch_layout = torch.Tensor.contiguous
    try:
        yield
    finally:
        network_blocks.batch_layout = chosen


def update_ms(agent, updates: int, layouts: tuple[str, ...]) -> dict[str, float]:
    """Median milliseconds per ``agent.update()`` for each layout, timed in alternating rounds of 5."""
    rounds = {layout: [] for layout in layouts}
    for first in range(0, updates, 5):
        steps = range(first, min(first + 5, updates))
        for layout in layouts:
            with stack_layout(layout):
                started = time.perf_counter()
                for step in steps:
                    agent.total_time_step = step + 1  # TD3's actor steps on every other call, as in training
                    agent.update()
                rounds[layout].append(1000 * (time.perf_counter() - started) / len(steps))
    return {layout: statistics.median(times) for layout, times in rounds.items()}


def measure(name: str, updates: int, threads: int | None = None, agent_steps: int = 200,
            compare_layouts: bool = False) -> dict:
    entry = pretrained.entry_of(name)
    threads = threads or entry.get("torch_threads", 1)
    torch.set_num_threads(threads)
    h = dict(entry["hyperparameters"], buffer_size=2_000)
    env = pretrained.make_env(entry, **entry.get("train_env_kwargs", {}))
    agent = BUILDERS[entry["algorithm"]](env, h, entry["steps"], 0)
    observation, _ = env.reset(seed=0)
    started = time.perf_counter()
    for _ in range(agent_steps):
        with torch.no_grad():
            action = agent.decide_agent_actions(observation, exploring=False)  # always through the network
        next_observation, reward, terminated, truncated, _ = env.step(action)
        agent.replay_buffer.add(observation, action, reward, next_observation, terminated, truncated)
        observation = env.reset()[0] if terminated or truncated else next_observation
    step_seconds = (time.perf_counter() - started) / agent_steps
    agent.update()  # the first call builds the kernels' caches: not timed
    milliseconds = update_ms(agent, updates, ("channels_last", "standard") if compare_layouts else ("channels_last",))
    run_hours = entry["steps"] * (step_seconds + milliseconds["channels_last"] / 1000 / h["update_every"]) / 3600
    row = {"entry": name, "threads": threads, "agent_step_ms": round(1000 * step_seconds, 2),
           "update_ms": round(milliseconds["channels_last"], 1), "steps": entry["steps"],
           "estimated_run_hours": round(run_hours, 1)}
    if compare_layouts:
        row["update_ms_standard_layout"] = round(milliseconds["standard"], 1)
    return row


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.instructor.bench runs",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=None,
                        help="torch threads for every entry (default: each entry's own, torch_threads)")
    parser.add_argument("--updates", type=int, default=20, help="learning steps timed per entry (and layout)")
    parser.add_argument("--layouts", action="store_true",
                        help="also time learning steps on frame stacks in the standard memory layout")
    args = parser.parse_args(argv)
    if (args.threads is not None and args.threads < 1) or args.updates < 1:
        parser.error("--threads and --updates must be at least 1")
    standard = f"{'standard layout':>17}" if args.layouts else ""
    print(f"{'entry':<16}{'threads':>8}{'agent step':>12}{'update':>12}{standard}{'steps':>10}{'estimated run':>16}")
    rows = []
    for name in ENTRIES:
        row = measure(name, args.updates, args.threads, compare_layouts=args.layouts)
        standard = f"{row['update_ms_standard_layout']:>14.1f} ms" if args.layouts else ""
        print(f"{name:<16}{row['threads']:>8}{row['agent_step_ms']:>9.2f} ms{row['update_ms']:>9.1f} ms{standard}"
              f"{row['steps']:>10,}{row['estimated_run_hours']:>14.1f} h", flush=True)
        rows.append(row)
    print(json.dumps({"runs": rows}))


if __name__ == "__main__":
    main()
