"""The README and the docs stay honest: every command they show answers ``--help``, every relative link
resolves, the strip's scores are the recorded tests', and the teaching page's points are the answer keys'."""

import importlib
import importlib.util
import re
import shlex
import shutil
import sys
import tomllib
from pathlib import Path

import nbformat
import pytest

from rl_course import pretrained
from rl_course.instructor.grade.answer_key import read_answer_key
from tests.conftest import ROOT

README = ROOT / "README.md"
PAGES = [README, ROOT / "CONTRIBUTING.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]
VENV_BIN = Path(sys.executable).parent


def shell_lines(page: Path) -> list[str]:
    """The commands of the page's ```bash blocks, comments and continuation lines joined."""
    commands, joined = [], ""
    for block in re.findall(r"```bash\n(.*?)```", page.read_text(encoding="utf-8"), flags=re.S):
        for line in block.splitlines():
            line = re.sub(r"\s+#.*$", "", line).strip()
            if not line or line.startswith("#"):
                continue
            joined += line.removesuffix("\\").strip() + " "
            if not line.endswith("\\"):
                commands.append(joined.strip())
                joined = ""
    return commands


def commands(page: Path) -> list[list[str]]:
    """Each simple command of the page: a line split on ``&&`` and ``;``, leading assignments and ``nohup`` left
    out, output redirections and a trailing ``&`` dropped."""
    found = []
    for line in shell_lines(page):
        for part in re.split(r"&&|;", line):
            words = shlex.split(re.sub(r"\s*(\d?>&?\d?|>)\s*\S+|&\s*$", " ", part))
            while words and (re.match(r"^[A-Z_]+=", words[0]) or words[0] in ("nohup", "env")):
                words = words[1:]
            if words:
                found.append(words)
    return found


def test_the_readme_is_a_front_door():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines; the rest belongs in docs/"
    assert "pytest --nbval" in README.read_text(encoding="utf-8")  # the test command .ci/run calls


@pytest.mark.parametrize("page", PAGES, ids=lambda page: page.relative_to(ROOT).as_posix())
def test_every_relative_link_resolves(page):
    text = page.read_text(encoding="utf-8")
    targets = re.findall(r"\]\(([^)\s]+)\)", text) + re.findall(r'<img src="([^"]+)"', text)
    local = [target.split("#")[0] for target in targets if not re.match(r"^[a-z]+:", target) and target[0] != "#"]
    assert len(local) >= 10 or page != README
    missing = [target for target in local if not (page.parent / target).exists()]
    assert not missing, f"{page.name} links to missing {missing}"


def python_module_help(words: list[str], capsys) -> None:
    """``python -m MODULE [WORD]`` answers ``--help``: its ``main``, given its first word (a subcommand, or a
    positional argument) and ``--help``, prints its usage, naming every option the command shows, and exits 0;
    an unknown subcommand exits 2."""
    module = words[words.index("-m") + 1]
    after = words[words.index("-m") + 2:]
    rest = after[:next((i for i, word in enumerate(after) if word.startswith("-")), len(after))][:2]
    is_package = importlib.util.find_spec(module).submodule_search_locations is not None
    main = importlib.import_module(f"{module}.__main__" if is_package else module).main
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_:
        main([*rest, "--help"])
    assert exit_.value.code == 0, words
    shown = capsys.readouterr().out
    unknown = [word.split("=")[0] for word in words if word.startswith("--") and word.split("=")[0] not in shown]
    assert not unknown, f"{' '.join(words)}: its help names no {unknown}"


@pytest.mark.parametrize("page", PAGES, ids=lambda page: page.relative_to(ROOT).as_posix())
def test_every_command_shown_exists(page, capsys):
    version = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["version"]
    for words in commands(page):
        program = words[0]
        module = words[words.index("-m") + 1] if "-m" in words else None
        if program in ("python", "python3.11") and module not in (None, "venv", "pip"):
            python_module_help(words, capsys)
        elif program == "pip":
            wheels = [word for word in words if word.endswith(".whl")]
            assert all(Path(wheel).name == f"rl_course-{version}-py3-none-any.whl" for wheel in wheels), words
            assert all((ROOT / word).is_file() for word in words[words.index("-r") + 1:][:1]) if "-r" in words else True
        elif program == "bash":
            assert (ROOT / words[1]).is_file(), words
        elif program in ("source", "docker", "python3.11", "python", "cd"):
            continue  # the shell's own, a container's, or making the environment
        else:
            assert shutil.which(program, path=f"{VENV_BIN}:{shutil.os.environ.get('PATH', '')}"), words
    capsys.readouterr()


def test_the_strip_shows_the_recorded_test_of_each_agent_it_films():
    from rl_course.instructor.strip import SHOTS
    captions = dict(re.findall(r"`([a-z0-9-]+)`: (-?[\d.]+) over \d+ games", README.read_text(encoding="utf-8")))
    counts = dict(re.findall(r"`([a-z0-9-]+)`: -?[\d.]+ over (\d+) games", README.read_text(encoding="utf-8")))
    assert sorted(captions) == sorted(shot.entry for shot in SHOTS)
    for name, mean in captions.items():
        test = pretrained.recorded_test(name)
        assert (float(mean), int(counts[name])) == (round(test.mean, 1), len(test.seeds)), name
        assert (ROOT / "docs" / "images" / f"{name}.png").is_file(), name


def test_the_teaching_page_gives_each_notebook_its_points():
    rows = re.findall(r"^\| (\d\d_\w+) \| (\d+) \| (\d+|–) \| (\d+) \((\d+) questions\) \| (.*) \|$",
                      (ROOT / "docs" / "teaching.md").read_text(encoding="utf-8"), flags=re.M)
    notebooks = sorted((ROOT / "notebooks").glob("0*.ipynb"))
    assert [row[0] for row in rows] == [path.stem for path in notebooks]
    for (_, checks, agent, by_hand, questions, each), path in zip(rows, notebooks):
        key = read_answer_key(path)
        points = {}
        for check in key.checks:
            points[check.name] = points.get(check.name, 0) + check.points
        assert float(checks) == sum(points.values()), path.name
        assert each == ", ".join(f"{name} {value:g}" for name, value in points.items()), path.name
        assert agent == (f"{key.agent_test.points:g}" if key.agent_test else "–"), path.name
        assert (float(by_hand), int(questions)) == (sum(q.points for q in key.questions), len(key.questions))


def test_the_lab_times_are_the_notebooks_own_time_boxes():
    row = r"^\| \[(\d\d) [^|]*\]\([^)]*\) \|[^|]*\|[^|]*\| "  # | [NN name](link) | idea | environment |
    for page, minutes_cell in ((README, r"(\d+) min \|$"), (ROOT / "docs" / "syllabus.md", r"about (\d+) min \|$")):
        rows = dict(re.findall(row + minutes_cell, page.read_text(encoding="utf-8"), flags=re.M))
        notebooks = sorted((ROOT / "notebooks").glob("0*.ipynb"))
        assert sorted(rows) == [path.name[:2] for path in notebooks], page.name
        for path in notebooks:
            time_box = nbformat.read(path, as_version=4).cells[0].source
            minutes = re.search(r"about (\d+) minutes of computing", time_box).group(1)
            assert rows[path.name[:2]] == minutes, f"{page.name}: {path.name} says about {minutes} minutes"
