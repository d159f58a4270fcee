"""Run one assembled submission in a fresh kernel and read what each check did.

The kernel starts in the submission's temporary working folder with the
quick budget, runs the guard (``rl_course.instructor.grade.guard``) before any student
cell, then the steps one by one, each with what is left of the notebook's
time limit. A failing cell does not stop the others, so every check gets
its own verdict; after the time limit, or when the kernel dies, the
remaining checks are "not run".
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from time import monotonic

from rl_course.instructor.grade.answer_key import Check
from rl_course.instructor.grade.kernel import Kernel
from rl_course.instructor.grade.submission import Step

GUARD_SECONDS = 120  # the guard imports the library (torch): not the student's time
REPORT_SECONDS = 15
ANSI_ESCAPES = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")
NOT_IMPLEMENTED = "not implemented: the TODO still raises NotImplementedError"


@dataclass
class Outcome:
    """What running one submission gave: a verdict per check, and problems of the whole notebook."""

    verdicts: dict[Check, tuple[bool, str]] = field(default_factory=dict)  # check -> (passed, message)
    notes: list[str] = field(default_factory=list)


def failure_message(outputs: list) -> str | None:
    """The message of the error a cell raised, or None when it raised none."""
    for output in outputs:
        if output.get("output_type") == "error":
            name, value = output.get("ename", ""), ANSI_ESCAPES.sub("", output.get("evalue", ""))
            if name == "NotImplementedError":
                return NOT_IMPLEMENTED
            if name == "AssertionError" and value:
                return value  # a check's message names the mistake
            return f"{name}: {value}" if value else name
    return None


def kernel_environment(work_folder: Path) -> dict[str, str]:
    """The grading kernel's environment: quick budget, every scratch file inside the working folder."""
    (work_folder / "tmp").mkdir()
    return {**os.environ, "RL_COURSE_BUDGET": "quick", "RL_COURSE_RUNS": str(work_folder / "runs"),
            "TMPDIR": str(work_folder / "tmp"),
            "PYTHONDONTWRITEBYTECODE": "1"}  # a .pyc written next to the library would be a write outside


def prepare_user_caches() -> None:
    """Build, outside any guard, what libraries write to the user's folders the first time they run.

    matplotlib makes its configuration folder and runs ``fc-list`` to build its font cache the first time
    it is imported on a machine (or with a new ``MPLCONFIGDIR``). In a grading kernel the guard refuses
    both (a write outside the working folder, a program), and each submission would be blamed for it. A
    separate process with the kernels' environment builds them, as the kernels would find them.
    """
    subprocess.run([sys.executable, "-c", "import matplotlib.font_manager"], check=True, env=os.environ)


def guard_source(work_folder: Path, denied_reads: list[Path], solution_names: list[str]) -> str:
    return ("from rl_course.instructor.grade import guard as _rl_course_guard\n"
            f"_rl_course_guard.install({str(work_folder)!r}, {[str(p) for p in denied_reads]!r}, {solution_names!r})")


def run_steps(steps: list[Step], work_folder: Path, denied_reads: list[Path], solution_names: list[str],
              time_limit: float) -> Outcome:
    """Execute ``steps`` in a fresh kernel started in ``work_folder``; ``time_limit`` (seconds) bounds
    the student's cells and checks together."""
    outcome = Outcome()
    with Kernel(work_folder, kernel_environment(work_folder), GUARD_SECONDS) as kernel:
        guarding = kernel.run(guard_source(work_folder, denied_reads, solution_names), GUARD_SECONDS)
        problem = failure_message(guarding.outputs) or {"time limit": f"no answer within {GUARD_SECONDS} s",
                                                        "dead kernel": "the kernel died"}.get(guarding.ended)
        if problem:
            raise RuntimeError(f"the grading guard failed to start: {problem}")
        deadline = monotonic() + time_limit
        for index, step in enumerate(steps, 1):
            run = kernel.run(step.cell.source, max(1.0, deadline - monotonic()))
            if run.ended == "dead kernel":
                stop(outcome, steps, index, f"the kernel died in {step.label} (a crash, os._exit, or out of memory)")
                return outcome  # and with it the guard's record
            if run.ended == "time limit":
                kernel.interrupt()
                stop(outcome, steps, index, f"the time limit of {time_limit:g} s was reached in {step.label} "
                                            "(an endless loop?)")
                break
            if step.check:
                message = failure_message(run.outputs)
                outcome.verdicts[step.check] = (message is None, message or "")
        outcome.notes += refusals(kernel)
    return outcome


def stop(outcome: Outcome, steps: list[Step], index: int, why: str) -> None:
    """Step ``index`` (1-based) ended the run: its check failed for ``why``, and later checks did not run."""
    outcome.notes.append(why)
    if steps[index - 1].check:
        outcome.verdicts[steps[index - 1].check] = (False, f"stopped: {why}")
    for later in steps[index:]:
        if later.check:
            outcome.verdicts[later.check] = (False, f"not run: {why}")


def refusals(kernel: Kernel) -> list[str]:
    """What the guard refused, in words; nothing when the kernel no longer answers."""
    run = kernel.run("print(_rl_course_guard.report())", REPORT_SECONDS)
    if run.ended == "dead kernel":
        return []
    if run.ended == "time limit":
        return ["the kernel did not stop after the time limit, so what the guard refused is not known"]
    text = "".join(output.get("text", "") for output in run.outputs if output["output_type"] == "stream")
    try:
        return [f"refused: {what}" for what in json.loads(text.strip().splitlines()[-1])]
    except (ValueError, IndexError):
        return ["the guard's report could not be read (did the notebook replace print or sys.stdout?)"]
