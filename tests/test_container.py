"""The grading container of docs/teaching.md: it copies only what grading needs, and where Docker runs it builds
and grades a notebook."""

import re
import shutil
import subprocess

import pytest

from tests.conftest import ROOT

NEEDED = {"environment.txt", "pyproject.toml", "README.md", "rl_course/", "notebooks/"}


def recipe() -> str:
    text = (ROOT / "docs" / "teaching.md").read_text(encoding="utf-8")
    return re.search(r"```dockerfile\n(.*?)```", text, flags=re.DOTALL).group(1)


def test_the_container_copies_only_what_grading_needs():
    copied = {source for line in recipe().splitlines() if line.startswith("COPY")
              for source in line.split()[1:-1]}
    assert copied <= NEEDED, f"the image copies {sorted(copied - NEEDED)}, which grading does not need"


def docker_runs() -> bool:
    return shutil.which("docker") is not None and subprocess.run(
        ["docker", "info"], capture_output=True, check=False).returncode == 0


@pytest.mark.skipif(not docker_runs(), reason="no Docker daemon on this machine")
def test_the_container_builds_and_grades(tmp_path):
    built = subprocess.run(["docker", "build", "-q", "-t", "rl-course-grader-test", "-f", "-", str(ROOT)],
                           input=recipe(), capture_output=True, text=True, timeout=1800, check=False)
    assert built.returncode == 0, built.stderr[-2000:]
    shutil.copytree(ROOT / "workbook", tmp_path / "submissions" / "ada",
                    ignore=shutil.ignore_patterns("package", "*.whl"))
    (tmp_path / "out").mkdir()
    done = subprocess.run(["docker", "run", "--rm", "--network", "none", "-v", f"{tmp_path / 'submissions'}:/s:ro",
                           "-v", f"{tmp_path / 'out'}:/out", "rl-course-grader-test", "/s/ada/01_qlearning.ipynb",
                           "--out", "/out/grades.csv"], capture_output=True, text=True, timeout=900, check=False)
    assert (tmp_path / "out" / "grades.csv").exists(), done.stderr[-2000:]
