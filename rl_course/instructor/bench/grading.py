"""How long a class takes to grade: a generated class, handed in as a Canvas download, graded and timed.

    python -m rl_course.instructor bench grading --students 4 [--notebooks 01_qlearning 05_td3_carracing] [--jobs 2]
    python -m rl_course.instructor bench grading --students 20 --notebooks 05_td3_carracing 06_td3_bipedal --agents

Each generated student hands in a copy of every instructor notebook named (every check passes, every
question has its model answer), as one zip in Canvas's layout, with a roster; with ``--agents``, for notebooks
05 and 06 also a weights file: the shipped actor with noise of its own (each drives whole games, the slowest
kind; the grader finds it derived from the shipped one, and still plays it); ``grade`` then runs the
whole pipeline on it (collect, run, play, score, report) into a temporary folder. Printed: the wall time,
the notebooks graded, seconds per notebook, and what a class of 200 would take at that rate on this machine
with these jobs. Grading is one kernel per notebook at the quick budget: the time grows with the class and
falls with the cores, one job per core (run it where you grade, idle, to size a class).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
import zipfile
from pathlib import Path

import torch

from rl_course import pretrained
from rl_course.arguments import positive_int
from rl_course.graded_agent import AGENT_TESTS, AgentTest
from rl_course.instructor.grade import DEFAULT_JOBS, grade
from rl_course.instructor.release import DEFAULT_SOURCE


def noisy_actor(test: AgentTest, seed: int, path: Path) -> None:
    """The shipped actor of ``test`` with a little noise of its own, saved as a notebook saves one."""
    entry = pretrained.entry_of(test.entry)
    saved = torch.load(pretrained.FOLDER / entry["weights"], weights_only=True)
    generator = torch.Generator().manual_seed(seed)
    state = {name: value + 0.01 * value.abs().mean() * torch.randn(value.shape, generator=generator)
             if value.is_floating_point() and not name.startswith("action_") else value
             for name, value in saved["networks"][entry["policy_network"]].items()}
    torch.save({"agent": "TD3Agent", "networks": {entry["policy_network"]: state}}, path)


def generated_class(folder: Path, students: int, notebooks: list[Path], agents: bool) -> tuple[Path, list[str]]:
    """A Canvas download of ``students`` students, each handing in ``notebooks`` (and with ``agents`` the weights
    files of the agent tests); and its roster."""
    names = [f"student{index:03d}" for index in range(students)]
    archive = folder / "download.zip"
    with zipfile.ZipFile(archive, "w") as download:
        for index, name in enumerate(names):
            prefix = f"{name}_{1000 + index}_{5000 + index}_"
            for notebook in notebooks:
                download.write(notebook, prefix + notebook.name)
                test = AGENT_TESTS.get(notebook.stem)
                if agents and test is not None:
                    noisy_actor(test, index, folder / test.weights_file)
                    download.write(folder / test.weights_file, prefix + test.weights_file)
    return archive, names


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rl_course.instructor bench grading",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--students", type=positive_int, default=4)
    parser.add_argument("--notebooks", nargs="+", default=None,
                        help="the instructor notebooks to hand in (file stems; default: all of notebooks/)")
    parser.add_argument("--jobs", type=positive_int, default=DEFAULT_JOBS)
    parser.add_argument("--agents", action="store_true",
                        help="hand in a weights file with notebooks 05 and 06, played on 10 demo-day tracks")
    args = parser.parse_args(argv)
    notebooks = sorted(DEFAULT_SOURCE.glob("*.ipynb"))
    if args.notebooks:
        unknown = sorted(set(args.notebooks) - {path.stem for path in notebooks})
        if unknown:
            parser.error(f"no instructor notebook {', '.join(unknown)}; they are {[p.stem for p in notebooks]}")
        notebooks = [path for path in notebooks if path.stem in args.notebooks]
    with tempfile.TemporaryDirectory(prefix="rl_course_bench_grading_") as folder:
        archive, roster = generated_class(Path(folder), args.students, notebooks, args.agents)
        started = time.perf_counter()
        graded = grade([archive], DEFAULT_SOURCE, jobs=args.jobs, roster=roster)
        seconds = time.perf_counter() - started
    failed = sum(not grade_.passed for notebook in graded for grade_ in notebook.grades if grade_.check != "agent_test")
    per_notebook = seconds / len(graded)
    print(f"{len(graded)} notebooks of {args.students} students graded in {seconds:.1f} s with {args.jobs} job(s) "
          f"on {os.cpu_count()} cores: {per_notebook:.1f} s a notebook; {failed} check parts failed")
    print(f"a class of 200 handing in the same: about {200 * len(notebooks) * per_notebook / 3600:.1f} h here")
    games = {}
    for notebook in graded:
        if notebook.games is not None and notebook.games.returns:
            games.setdefault(notebook.notebook, []).append(notebook.games.seconds)
    timeouts = sum("past their time limit" in (notebook.games.problem if notebook.games else "") for notebook in graded)
    for name, times in sorted(games.items()):
        test = AGENT_TESTS[Path(name).stem]
        print(f"{name}: {len(times)} weights files played, {len(test.seeds)} games each in {min(times):.0f} to "
              f"{max(times):.0f} s (the limit: {test.seconds_per_game * len(test.seeds):g} s)")
    print(f"games past their time limit: {timeouts}")
    print(json.dumps({"students": args.students, "notebooks": [p.stem for p in notebooks], "jobs": args.jobs,
                      "cores": os.cpu_count(), "seconds": round(seconds, 1),
                      "seconds_per_notebook": round(per_notebook, 2), "failed_parts": failed, "timeouts": timeouts,
                      "game_seconds": {name: [round(min(t), 1), round(max(t), 1)] for name, t in games.items()}}))


if __name__ == "__main__":
    main()
