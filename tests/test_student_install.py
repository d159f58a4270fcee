"""The student edition as students get it: one wheel, installed alone into a fresh virtual environment,
and the workbook worked through in order.

The release writes the wheel; ``pip install`` of it is the whole install (it declares the pinned
packages). Then, for each notebook k, a workbook with notebooks 01..k solved and the later ones as
released runs notebook k from start to end at the quick budget on that install: no notebook may need
a later one's TODO.

These tests install packages and run every notebook again, so they are marked ``student_install``:
``.ci/run`` runs them after the suite (``pytest -m student_install``), ``pytest --nbval`` leaves them out.
"""

import os
import subprocess
import sys
import textwrap

import nbformat
import pytest

from rl_course.instructor import release
from tests.conftest import NOTEBOOKS, ROOT, read
from tests.test_workbook import restore

pytestmark = pytest.mark.student_install


def venv_python(venv):
    return venv / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


@pytest.fixture(scope="module")
def student(tmp_path_factory):
    """A release (workbook, wheel) and a fresh virtual environment with the wheel installed, as a student does."""
    folder = tmp_path_factory.mktemp("release")
    written = release.release(ROOT / "notebooks", folder / "workbook")
    (wheel,) = [path for path in written if path.suffix == ".whl"]
    venv = folder / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    python = venv_python(venv)
    installed = subprocess.run([str(python), "-m", "pip", "install", "--quiet", str(wheel)],  # the README's command
                               capture_output=True, text=True, timeout=1800, check=False)
    assert installed.returncode == 0, installed.stderr[-3000:]
    return {"workbook": folder / "workbook", "python": python, "wheel": wheel}


def run_in_venv(student, code: str, cwd, **environment) -> subprocess.CompletedProcess:
    env = {key: value for key, value in os.environ.items() if key not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run([str(student["python"]), "-c", textwrap.dedent(code)], cwd=cwd, capture_output=True,
                          text=True, timeout=1200, check=False, env={**env, **environment})


EXECUTE = """
    import nbformat
    from nbclient import NotebookClient
    notebook = nbformat.read({path!r}, as_version=4)
    notebook.cells = [nbformat.v4.new_code_cell("import rl_course; print(rl_course.__file__)"),
                      *notebook.cells[:{cells}]]
    where = {{"metadata": {{"path": {folder!r}}}}}
    NotebookClient(notebook, timeout=600, kernel_name="python3", resources=where).execute()
    printed = "".join(o.get("text", "") for c in notebook.cells if c.cell_type == "code" for o in c.outputs)
    print(printed)
"""


def test_the_wheel_alone_installs_the_student_edition_and_runs_the_workbook(student, tmp_path):
    shown = run_in_venv(student, """
        import importlib.util, pathlib, rl_course
        folder = pathlib.Path(rl_course.__file__).parent
        print(folder.parent.name, (folder / "instructor").exists(), importlib.util.find_spec("jupyterlab") is not None)
        """, cwd=tmp_path)
    assert shown.returncode == 0, shown.stderr[-2000:]
    assert shown.stdout.split() == ["site-packages", "False", "True"]  # installed, no instructor tools, JupyterLab
    first = NOTEBOOKS[0].name
    cells = next(i for i, cell in enumerate(read(student["workbook"] / first).cells)
                 if release.TODO_STUB in cell.source)  # the cells before the first TODO
    done = run_in_venv(student, EXECUTE.format(path=str(student["workbook"] / first), cells=cells,
                                               folder=str(student["workbook"])),
                       cwd=student["workbook"], RL_COURSE_BUDGET="quick", RL_COURSE_RUNS=str(tmp_path / "runs"))
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.startswith(str(student["python"].parent.parent))


@pytest.mark.parametrize("k", range(1, len(NOTEBOOKS) + 1), ids=[path.stem for path in NOTEBOOKS])
def test_a_student_working_in_order_runs_each_notebook_to_its_end(student, k, tmp_path):
    """Notebooks 01..k solved (the instructor's solutions put back), the later ones as released."""
    workbook = tmp_path / "workbook"
    workbook.mkdir()
    for index, path in enumerate(NOTEBOOKS, start=1):
        released = read(student["workbook"] / path.name)
        nbformat.write(restore(released, read(path)) if index <= k else released, workbook / path.name)
    notebook = NOTEBOOKS[k - 1].name
    done = run_in_venv(student, EXECUTE.format(path=str(workbook / notebook), cells=None, folder=str(workbook)),
                       cwd=workbook, RL_COURSE_BUDGET="quick", RL_COURSE_RUNS=str(tmp_path / "runs"))
    assert done.returncode == 0, f"{notebook}, with the later notebooks unsolved:\n{done.stderr[-4000:]}"
    assert done.stdout.startswith(str(student["python"].parent.parent))  # the kernel ran the installed wheel
    assert "✔" in done.stdout  # its checks ran, on the recorded answers
