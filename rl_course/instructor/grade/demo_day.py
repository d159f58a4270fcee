"""Play and score the lab's demo day: each student's own agent on tracks nobody saw, ranked across the class.

The lab the course is built on grades the agent itself, on tracks whose seeds are given only on demo day.
So the grader plays each weights file handed in on **demo-day seeds**: the instructor's (``grade
--agent-seeds 31000-31009``, a list, or a file kept out of the release), else seeds drawn at random when the
class is first graded and kept in ``agent_seeds.json`` beside the grades, so that a regrade plays the same
tracks; never the notebooks' public test tracks. Then, with every game of the class played:

- **the student's own agent**: a file equal to, or derived from, a network the course ships (its parameters
  within :data:`DERIVED` of one, relative to that one's size) scores 0, with the reason; two students whose
  files are that close to each other are flagged for the instructor on both rows (not zeroed: you judge);
- **the points**, by the scheme the instructor picks: ``linear`` (the test's points in proportion to the
  mean, full marks at its ``full_marks_at``) or ``lab`` (the lab's baseline tiers, 0 / 5 / 10 / 15 of 15 at a
  mean of 0-99 / 100-199 / 200-299 / 300 and up, plus 35 for the rank among the class's own agents, the best
  35, the last 0, linear between; the two weights set by ``--lab-weights``), scaled to the test's points;
- **a leaderboard** per agent test: a CSV, and a page with each student's mean, standard error, rank and
  points and a figure of every agent's return on every track.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import secrets
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from rl_course import pretrained
from rl_course.files import atomic_write
from rl_course.graded_agent import AGENT_TESTS, AgentTest

SEED_FILE = "agent_seeds.json"
DEMO_SEED_RANGE = (100_000_000, 2**31 - 1)  # far from every seed a notebook, an evaluation or a training uses
# Relative distance |a - b| / |b| between two actors' parameters below which one is taken as derived from the
# other: well above what fine-tuning a shipped actor moves it, well below what an honest run lies from it
# (measured, docs/teaching.md: fine-tuned 5,000 walker steps 0.11, 750 CarRacing learning steps 0.19; an honest
# walker run of 20,000 steps from the shipped run's own seed 0.99; two independent walker trainings 1.19).
DERIVED = 0.4
SCHEMES = ("linear", "lab")
LAB_TIERS = ((300, 15), (200, 10), (100, 5))  # the lab's baseline: a mean of at least ... earns ... of 15


class DemoDayError(ValueError):
    """Demo-day seeds or a scheme that cannot be used; the message says what to give instead."""


@dataclass
class Games:
    """One student's games of one agent test, or why there are none."""

    student: str
    seeds: tuple[int, ...] = ()
    returns: tuple[float, ...] = ()
    problem: str = ""  # why the file was not played, or played to no points ("" when it was played)
    parameters: torch.Tensor | None = field(default=None, repr=False)  # the actor's, for the originality checks
    flags: list[str] = field(default_factory=list)  # what the instructor should look at
    seconds: float = 0.0  # the wall time of the games, their process's start included

    @property
    def mean(self) -> float:
        return float(np.mean(self.returns)) if self.returns else float("nan")

    @property
    def standard_error(self) -> float:
        return float(np.std(self.returns) / np.sqrt(len(self.returns))) if len(self.returns) > 1 else 0.0


def parse_seeds(text: str) -> tuple[int, ...]:
    """``31000-31009`` (both ends included), ``5,17,23``, or a file holding seeds (a JSON list, or whitespace
    or comma separated numbers)."""
    path = Path(text)
    if path.is_file():
        raw = path.read_text(encoding="utf-8").strip()
        try:
            values = json.loads(raw) if raw.startswith("[") else raw.replace(",", " ").split()
            seeds = tuple(int(value) for value in values)
        except (ValueError, TypeError):
            raise DemoDayError(f"--agent-seeds {path}: the file holds no list of whole numbers") from None
    else:
        try:
            if "-" in text.strip("-"):
                first, last = (int(part) for part in text.split("-", 1))
                seeds = tuple(range(first, last + 1))
            else:
                seeds = tuple(int(part) for part in text.split(","))
        except ValueError:
            raise DemoDayError(f"--agent-seeds {text!r}: give a range (31000-31009), a list (5,17,23) or a file "
                               "of seeds") from None
    if not seeds or any(seed < 0 for seed in seeds) or len(set(seeds)) != len(seeds):
        raise DemoDayError(f"--agent-seeds {text!r}: give distinct seeds of 0 or more, at least one")
    return seeds


def parse_lab_weights(text: str) -> tuple[float, float]:
    """``--lab-weights 15,35``: the lab scheme's baseline share and rank share."""
    try:
        baseline, rank = (float(share) for share in text.split(","))
    except ValueError:
        raise DemoDayError(f"--lab-weights {text!r}: two shares, baseline,rank, as 15,35") from None
    if min(baseline, rank) < 0 or baseline + rank <= 0:
        raise DemoDayError(f"--lab-weights {text!r}: shares of 0 or more, not both 0")
    return baseline, rank


def demo_seeds(option: str | None, folder: Path | None) -> dict[str, tuple[int, ...]]:
    """The seeds each agent test plays: ``option``'s for every test; else those kept in ``folder``'s seed file
    (a regrade plays the tracks the first grading played); else new ones, drawn at random and written there
    (where ``folder`` is given). The notebooks' public test tracks are refused: a student has practised on them."""
    path = folder / SEED_FILE if folder is not None else None
    if option is not None:
        seeds = dict.fromkeys(AGENT_TESTS, parse_seeds(option))
    elif path is not None and path.exists():
        try:
            seeds = {name: tuple(values) for name, values in json.loads(path.read_text(encoding="utf-8")).items()}
        except (ValueError, TypeError, AttributeError):
            raise DemoDayError(f"{path}: not the seed file the grader writes; delete it to draw new tracks") from None
    else:
        draw = secrets.SystemRandom()
        seeds = {name: tuple(sorted(draw.sample(range(*DEMO_SEED_RANGE), len(test.seeds))))
                 for name, test in AGENT_TESTS.items()}
        if path is not None:
            atomic_write(path, lambda temporary: temporary.write_text(json.dumps(seeds, indent=1) + "\n"))
    for name, test in AGENT_TESTS.items():
        public = sorted(set(seeds.get(name, ())) & set(test.seeds))
        if public:
            raise DemoDayError(f"the seeds {public} are {name}'s public test tracks, played in the notebook: a "
                               "student has practised on them; choose others")
    return seeds


def actor_parameters(path: Path, test: AgentTest) -> torch.Tensor | None:
    """The weights file's actor as one vector of its learnt parameters (its action bounds left out); None where
    the file holds no such actor (the games then say why)."""
    try:
        saved = torch.load(path, map_location="cpu", weights_only=True)
        state = saved["networks"][pretrained.entry_of(test.entry)["policy_network"]]
        return torch.cat([value.flatten().float() for name, value in state.items()
                          if value.is_floating_point() and not name.startswith("action_")])
    except Exception:  # anything unreadable: the games, played in a process of their own, name the problem
        return None


def shipped_actors(test: AgentTest) -> dict[str, torch.Tensor]:
    """Every network the course ships that a student could hand in as this test's actor, by file name."""
    entry = pretrained.entry_of(test.entry)
    shipped = {}
    for other in pretrained.registry().values():
        if other.get("network_class") == entry["network_class"] and other.get("network") == entry["network"]:
            for file in filter(None, (other.get("weights"), other.get("final_weights"))):
                parameters = actor_parameters(pretrained.FOLDER / file, test)
                if parameters is not None:
                    shipped[file] = parameters
    return shipped


def distance(a: torch.Tensor, b: torch.Tensor) -> float:
    """|a - b| / |b|: how far one actor lies from another, relative to the other's size."""
    return float((a - b).norm() / b.norm()) if a.shape == b.shape else float("inf")


def check_originality(games: list[Games], test: AgentTest) -> None:
    """Zero the files derived from a shipped network (with the reason); flag the pairs of students that are
    nearly the same (without zeroing: the instructor judges)."""
    shipped = shipped_actors(test)
    for played in games:
        if played.parameters is None:
            continue
        near = [(distance(played.parameters, parameters), file) for file, parameters in shipped.items()]
        close = min(near, default=(float("inf"), ""))
        if close[0] < DERIVED and not played.problem:
            played.problem = (f"not your own agent: its actor is the course's shipped {close[1]}, or derived from "
                              f"it (distance {close[0]:.3f} of its size, against about 1 between independent "
                              "trainings); train your own")
    for index, one in enumerate(games):
        for other in games[index + 1:]:
            if one.parameters is None or other.parameters is None:
                continue
            apart = distance(one.parameters, other.parameters)
            if apart < DERIVED:
                word = "the same file as" if apart == 0 else f"nearly the same actor as (distance {apart:.3f})"
                one.flags.append(f"{word} {other.student}'s: for the instructor to look at")
                other.flags.append(f"{word} {one.student}'s: for the instructor to look at")


def ranks(means: list[float]) -> list[int]:
    """1 for the best mean; tied means share the better rank (1, 2, 2, 4)."""
    return [1 + sum(other > mean for other in means) for mean in means]


def points(games: list[Games], test: AgentTest, scheme: str, lab_weights: tuple[float, float]) -> dict[str, float]:
    """Each student's points of the agent test, by ``scheme``; a file not played, or not the student's own, 0."""
    if scheme not in SCHEMES:
        raise DemoDayError(f"--agent-scheme {scheme!r}: one of {', '.join(SCHEMES)}")
    ranked = [played for played in games if not played.problem and played.returns]
    scored = {played.student: 0.0 for played in games}
    if scheme == "linear":
        scored.update({played.student: test.points_for(played.mean) for played in ranked})
        return scored
    baseline, rank_weight = lab_weights
    for played, rank in zip(ranked, ranks([played.mean for played in ranked])):
        tier = next((share for least, share in LAB_TIERS if played.mean >= least), 0) / 15 * baseline
        rank_share = rank_weight * ((len(ranked) - rank) / (len(ranked) - 1) if len(ranked) > 1 else 1.0)
        scored[played.student] = round(test.points * (tier + rank_share) / (baseline + rank_weight), 2)
    return scored


def leaderboard_rows(games: list[Games], scored: dict[str, float]) -> list[dict]:
    """The leaderboard, best first: rank (among the class's own agents), student, mean, standard error, points,
    why a file scored nothing or what to look at."""
    ranked = [played for played in games if not played.problem and played.returns]
    rank_of = dict(zip((played.student for played in ranked), ranks([played.mean for played in ranked])))
    rows = [{"rank": rank_of.get(played.student, ""), "student": played.student,
             "mean": "" if not played.returns else round(played.mean, 1),
             "standard_error": "" if not played.returns else round(played.standard_error, 1),
             "points": scored[played.student], "note": "; ".join(filter(None, [played.problem, *played.flags])),
             "returns": list(played.returns)} for played in games]
    return sorted(rows, key=lambda row: (row["rank"] == "", row["rank"] or 0, row["student"]))


def figure_png(games: list[Games], test: AgentTest) -> bytes:
    """Every played agent's return on every track, one row a student, best mean on top."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib import pyplot as plt
    played = sorted((g for g in games if g.returns), key=lambda g: g.mean)
    figure, ax = plt.subplots(figsize=(7, 1.2 + 0.28 * max(len(played), 1)), dpi=90)
    for row, one in enumerate(played):
        ax.plot(one.returns, [row] * len(one.returns), "o", ms=4, alpha=0.6, color="C3" if one.problem else "C0")
        ax.plot([one.mean], [row], "|", ms=14, mew=2, color="k")
    ax.set_yticks(range(len(played)), [one.student for one in played], fontsize=8)
    ax.set(xlabel="return on a demo-day track (|: the mean; red: not scored)", title=f"{test.notebook}: every agent")
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    plt.close(figure)
    return buffer.getvalue()


def write_leaderboard(games: list[Games], test: AgentTest, scored: dict[str, float], seeds: tuple[int, ...],
                      scheme: str, folder: Path) -> tuple[Path, Path]:
    """``leaderboard-<notebook>.csv`` and ``.html`` in ``folder``, each written atomically; their paths."""
    rows = leaderboard_rows(games, scored)
    stem = f"leaderboard-{test.notebook}"
    columns = ["rank", "student", "mean", "standard_error", "points", "note", *(f"seed {seed}" for seed in seeds)]

    def write_csv(temporary: Path) -> None:
        with open(temporary, "w", newline="", encoding="utf-8") as file:
            writer = csv.writer(file)
            writer.writerow(columns)
            writer.writerows([*(row[key] for key in columns[:6]), *row["returns"]] for row in rows)
    atomic_write(folder / f"{stem}.csv", write_csv)
    table = "\n".join("<tr>" + "".join(f"<td>{html.escape(str(row[key]))}</td>" for key in columns[:6]) + "</tr>"
                      for row in rows)
    image = base64.b64encode(figure_png(games, test)).decode()
    page = (f"<!doctype html><meta charset='utf-8'><title>{html.escape(stem)}</title>"
            "<style>body{font-family:sans-serif}td,th{padding:2px 8px;text-align:left}</style>"
            f"<h1>{html.escape(test.notebook)}: the class's agents</h1>"
            f"<p>Played on {len(seeds)} demo-day tracks (seeds {', '.join(map(str, seeds))}); points by the "
            f"<b>{scheme}</b> scheme, out of {test.points:g}.</p>"
            "<table><tr>" + "".join(f"<th>{html.escape(key)}</th>" for key in columns[:6]) + f"</tr>{table}</table>"
            f"<p><img alt='every agent's return on every track' src='data:image/png;base64,{image}'></p>")
    atomic_write(folder / f"{stem}.html", lambda temporary: temporary.write_text(page, encoding="utf-8"))
    return folder / f"{stem}.csv", folder / f"{stem}.html"
