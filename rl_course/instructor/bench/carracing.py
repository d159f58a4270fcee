"""Pixel TD3 on CarRacing: agent steps per second of the real training loop, before and after its speed-ups.

    python -m rl_course.instructor.bench carracing [--steps 200] [--rounds 4] [--threads 2] [--no-busy]

One ``carracing-td3`` agent, with the entry's hyperparameters and its full-size replay
memory, is filled by its random warm-up; then ``Agent.train`` runs on past it, learning
at every agent step, in alternating rounds of ``steps // rounds`` agent steps of each design,
so that a machine busy with something else slows both alike:

- ``baseline``: gymnasium's own CarRacing (every frame of the action repeat drawn, each
  polygon turned in Python), every encoder converting and encoding its input itself, one
  torch thread (the shipped run's);
- ``new``: the course's CarRacing (``rl_course.car_racing``: only the repeat's last frame is
  drawn, the polygons turned at once; the same pixels), an encoder's features kept for the
  same frames and weights and a batch converted to floats once (``rl_course.networks``; the
  same values), ``--threads`` torch threads (default 2: drawing no longer fills the second core).

Both learn exactly what the other would from the same memory: the speed-ups change where the
time goes, not a value (tests/test_car_racing.py, tests/test_networks_noise.py). The agent is the
entry's recipe, whatever its hyperparameters (n-step samples, random shifts, the batch) make it cost.

Then the same rounds again with one other process busy on a core, as a student's laptop rarely
is idle: a torch that splits its work over more threads than the free cores waits at every
operation for the thread that lost its core. The figures are wall-clock. The last line is JSON:
``{"baseline_steps_per_s": ..., "steps_per_s": ..., "ratio": ..., "shipped_steps_per_s": ...,
"busy_baseline_steps_per_s": ..., "busy_steps_per_s": ..., "busy_ratio": ...}``, the fourth the
shipped run's own logged rate (agent steps over its training seconds).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from contextlib import contextmanager, nullcontext

import torch

from rl_course import network_blocks, pretrained, td3
from rl_course.arguments import positive_int

ENTRY = "carracing-td3"


@contextmanager
def design(name: str, agent, envs: dict, threads: dict):
    """Train ``agent`` as the ``"baseline"`` or the ``"new"`` design inside the block."""
    agent.env = envs[name]
    torch.set_num_threads(threads[name])
    with network_blocks.nothing_remembered() if name == "baseline" else nullcontext():
        yield


def spin() -> None:
    """Keep one core busy until terminated: the other program of a student's laptop."""
    while True:
        pass


@contextmanager
def one_core_busy():
    """One other process spinning on a core for the block's length."""
    busy = multiprocessing.get_context("spawn").Process(target=spin, daemon=True)
    busy.start()
    try:
        time.sleep(1.0)  # the spawned interpreter started and spinning
        yield
    finally:
        busy.terminate()
        busy.join()


def timed_rounds(agent, envs: dict, threads: dict, steps: int, rounds: int, warmup: int) -> tuple[dict, int]:
    """Agent steps per second of each design over ``rounds`` alternating rounds of ``steps // rounds``
    each, and the steps each design was timed on."""
    seconds, counted = {"baseline": 0.0, "new": 0.0}, {"baseline": 0, "new": 0}
    per_round = max(1, steps // rounds)
    for _ in range(rounds):
        for name in ("baseline", "new"):
            with design(name, agent, envs, threads):
                first, started = agent.total_time_step, time.perf_counter()
                agent.train(first + per_round, warmup_steps=warmup, progress=False)
                seconds[name] += time.perf_counter() - started
                counted[name] += agent.total_time_step - first
    return {name: counted[name] / seconds[name] for name in seconds}, counted["new"]


def shipped_rate(entry: dict) -> float:
    """The shipped run's agent steps per second of training, from its log."""
    seconds = float(pretrained.load(ENTRY).arrays["train_seconds"].sum())
    return entry["steps"] / seconds


def measure(steps: int, rounds: int, new_threads: int, warmup: int | None = None, busy: bool = True) -> dict:
    entry = pretrained.entry_of(ENTRY)
    h = dict(entry["hyperparameters"])
    warmup = h["warmup_steps"] if warmup is None else warmup
    envs = {"baseline": pretrained.make_env(entry, env_id="CarRacing-v3", **entry.get("train_env_kwargs", {})),
            "new": pretrained.make_env(entry, **entry.get("train_env_kwargs", {}))}
    agent = td3.build_td3_agent(envs["new"], h, entry["steps"], seed=0)
    threads = {"baseline": entry.get("torch_threads", 1), "new": new_threads}
    started = time.perf_counter()
    agent.train(warmup, warmup_steps=warmup, progress=False)  # random actions fill the memory: not timed
    print(f"warm-up: {warmup:,} random agent steps into a memory of {h['buffer_size']:,} in "
          f"{time.perf_counter() - started:.0f} s", flush=True)
    with design("new", agent, envs, threads):
        agent.train(agent.total_time_step + 2, warmup_steps=warmup, progress=False)  # kernels built: not timed
    rates, counted = timed_rounds(agent, envs, threads, steps, rounds, warmup)
    figures = {"baseline_steps_per_s": round(rates["baseline"], 2), "steps_per_s": round(rates["new"], 2),
               "ratio": round(rates["new"] / rates["baseline"], 2),
               "shipped_steps_per_s": round(shipped_rate(entry), 2),
               "baseline_threads": threads["baseline"], "threads": threads["new"], "steps_each": counted}
    if busy:
        with one_core_busy():
            rates, _ = timed_rounds(agent, envs, threads, steps, rounds, warmup)
        figures.update(busy_baseline_steps_per_s=round(rates["baseline"], 2), busy_steps_per_s=round(rates["new"], 2),
                       busy_ratio=round(rates["new"] / rates["baseline"], 2))
    return figures


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.instructor.bench carracing",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=positive_int, default=200, help="agent steps timed per design")
    parser.add_argument("--rounds", type=positive_int, default=4, help="alternating rounds the steps are cut into")
    parser.add_argument("--threads", type=positive_int, default=2, help="torch threads of the new design")
    parser.add_argument("--warmup", type=positive_int, default=None,
                        help="random agent steps before learning (default: the entry's warm-up)")
    parser.add_argument("--no-busy", dest="busy", action="store_false",
                        help="time the idle machine only, not again beside one busy process")
    args = parser.parse_args(argv)
    figures = measure(args.steps, args.rounds, args.threads, args.warmup, args.busy)
    print(f"{'design':<10}{'threads':>8}{'idle: agent steps/s':>21}{'one core busy':>15}")
    for name, key, threads in (("baseline", "baseline_steps_per_s", "baseline_threads"),
                               ("new", "steps_per_s", "threads")):
        busy = f"{figures['busy_' + key]:>15.2f}" if args.busy else f"{'-':>15}"
        print(f"{name:<10}{figures[threads]:>8}{figures[key]:>21.2f}{busy}")
    print(f"ratio {figures['ratio']:.2f}; {figures['steps_per_s'] / figures['shipped_steps_per_s']:.1f} times the "
          f"shipped run's logged {figures['shipped_steps_per_s']:.2f} agent steps/s")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
