"""The course as a student meets it: JupyterLab in headless Chromium, driven by Playwright.

The tests start ``jupyter lab`` on a fresh copy of the workbook, as the README tells a student, and
use the page as a person would: run cells, type into a TODO cell, move a slider, watch a video.
Each step leaves a screenshot in ``runs/browser/`` for a person to look at. The instructor
notebooks are opened as a reader opens them from a clone: untrusted, nothing run.

They need Chromium (``apt-get install chromium``) and the ``playwright`` package; without them they
are skipped, unless ``RL_COURSE_BROWSER=required`` (as ``.ci/run`` sets). ``pytest -m browser``
runs them alone, ``-m "not browser"`` leaves them out.
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import nbformat
import PIL.Image
import pytest

from tests.conftest import NOTEBOOKS, ROOT, WORKBOOK

pytestmark = pytest.mark.browser
SCREENSHOTS = ROOT / "runs" / "browser"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
TIMEOUT_MS = 120_000  # a cell of the quick budget, on a busy 2-core machine
REDRAW_MS = 15_000  # the widget's retraining at the quick budget takes about a second
FIRST_NOTEBOOK = "01_qlearning.ipynb"
WIDGET_CELL = "widgets.interact(retrain"
VIDEO_CELL = "show_episode(lake"


def missing_tools() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright package is not installed (pip install -r environment.txt)"
    if CHROMIUM is None:
        return "Chromium is not installed (apt-get install chromium)"
    return None


@pytest.fixture(scope="module")
def browser():
    reason = missing_tools()
    if reason:
        if os.environ.get("RL_COURSE_BROWSER") == "required":
            pytest.fail(f"RL_COURSE_BROWSER=required, but {reason}")
        pytest.skip(reason)
    from playwright.sync_api import sync_playwright
    shutil.rmtree(SCREENSHOTS, ignore_errors=True)
    SCREENSHOTS.mkdir(parents=True)
    print(f"screenshots of each step: {SCREENSHOTS}")
    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            yield chromium
        finally:
            chromium.close()


# --- the folder the server serves: the workbook, a copy broken on purpose, the instructor notebooks


def solution(source: str) -> str:
    """An instructor cell as a student would write it: the solution without its markers."""
    return "\n".join(line for line in source.splitlines() if "### BEGIN SOLUTION" not in line
                     and "### END SOLUTION" not in line)


def solutions_of(notebook: Path) -> dict[str, str]:
    """``first line -> the whole cell`` of the instructor notebook's TODO cells, solved."""
    cells = nbformat.read(notebook, as_version=4).cells
    return {cell.source.splitlines()[0]: solution(cell.source) for cell in cells
            if cell.cell_type == "code" and "### BEGIN SOLUTION" in cell.source}


def broken_copy(folder: Path) -> Path:
    """Notebook 01 of the workbook with each cell of :data:`BROKEN` broken: failures the tests must see."""
    notebook = nbformat.read(WORKBOOK / FIRST_NOTEBOOK, as_version=4)
    for replace, by in BROKEN.values():
        cells = [cell for cell in notebook.cells if replace in cell.source]
        assert len(cells) == 1, f"{replace!r} is in {len(cells)} cells of the workbook's notebook 01"
        cells[0].source = cells[0].source.replace(replace, by)
    path = folder / "broken" / FIRST_NOTEBOOK
    path.parent.mkdir()
    nbformat.write(notebook, path)
    return path


BROKEN = {  # what breaks -> (text of one cell, what replaces it)
    "a check that passes anything": ("check.epsilon_greedy(epsilon_greedy)",
                                     'print("✔ epsilon_greedy: greedy, ties at random, explores with probability '
                                     'epsilon")'),
    "a video that is not embedded": (VIDEO_CELL, "print; (lake"),
    "a widget that does not redraw": (WIDGET_CELL, "widgets.interact(lambda **values: retrain(0.1, 0.99, 0.5)"),
}


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A JupyterLab server as a student starts it, on a temporary folder: ``(url, token, folder)``.

    The folder holds a fresh copy of the workbook, notebook 01 broken as :data:`BROKEN` says, and the
    instructor notebooks under ``instructor/``. Jupyter's settings, trust database and workspaces
    are temporary too, so nothing here was trusted or opened before. The server runs the quick budget.
    """
    home = tmp_path_factory.mktemp("lab")
    folder = home / "course"
    shutil.copytree(WORKBOOK, folder / "workbook", ignore=shutil.ignore_patterns("package"))
    broken_copy(folder)
    (folder / "instructor").mkdir()
    for notebook in NOTEBOOKS:
        shutil.copy(notebook, folder / "instructor" / notebook.name)
    settings = home / "settings"
    # no autosave: a test's edits stay in its page, so every test opens the files as shipped
    for plugin, values in {"@jupyterlab/notebook-extension/tracker": {"windowingMode": "none"},
                           "@jupyterlab/docmanager-extension/plugin": {"autosave": False},
                           "@jupyterlab/apputils-extension/notification": {"fetchNews": "false",
                                                                           "checkForUpdates": False}}.items():
        path = settings / f"{plugin}.jupyterlab-settings"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(values))
    port, token = free_port(), "course-browser-test"
    env = {**os.environ, "RL_COURSE_BUDGET": "quick", "JUPYTER_CONFIG_DIR": str(home / "config"),
           "JUPYTER_DATA_DIR": str(home / "data"), "JUPYTERLAB_SETTINGS_DIR": str(settings),
           "JUPYTERLAB_WORKSPACES_DIR": str(home / "workspaces")}
    command = [sys.executable, "-m", "jupyterlab", "--no-browser", f"--port={port}", "--ServerApp.ip=127.0.0.1",
               f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={folder}"]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        command.append("--allow-root")
    log = open(home / "server.log", "w")
    server = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        url = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 120
        while True:
            try:
                urllib.request.urlopen(f"{url}/api/status?token={token}", timeout=5)
                break
            except OSError as error:
                if server.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("jupyter lab did not start: "
                                       f"{(home / 'server.log').read_text()[-2000:]}") from error
                time.sleep(0.5)
        yield url, token, folder
    finally:
        server.terminate()
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
        log.close()


@pytest.fixture(autouse=True)
def pages_closed_after_each_test(browser, lab):
    """Each test's pages closed and its kernels shut down after it, so no test meets another's leftovers."""
    yield
    for context in browser.contexts:
        context.close()
    url, token, _ = lab
    with urllib.request.urlopen(f"{url}/api/sessions?token={token}", timeout=30) as answer:
        sessions = json.load(answer)
    for session in sessions:
        request = urllib.request.Request(f"{url}/api/sessions/{session['id']}?token={token}", method="DELETE")
        urllib.request.urlopen(request, timeout=30).close()


# --- a notebook in the page


def slug(text: str) -> str:
    """``text`` as a file or workspace name: lower-case letters and digits, joined by dashes."""
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


class Notebook:
    """One notebook open in JupyterLab, driven through the page as a person would."""

    def __init__(self, page, name: str):
        self.page, self.name, self.shots = page, name, 0

    @property
    def cells(self):
        return self.page.locator(".jp-NotebookPanel:not(.lm-mod-hidden) .jp-Notebook .jp-Cell")

    def sources(self) -> list[str]:
        """The text of every cell's editor, in order."""
        return self.cells.evaluate_all("cells => cells.map(cell => (cell.querySelector('.cm-content') || {})"
                                       ".innerText || '')")

    def index_of(self, text: str, start: int = 0) -> int:
        for index, source in enumerate(self.sources()):
            if index >= start and text in source:
                return index
        raise AssertionError(f"{self.name}: no cell holds {text!r}")

    def screenshot(self, step: str) -> None:
        self.shots += 1
        name = slug(f"{self.name} {self.shots:02d} {step}")
        self.page.screenshot(path=SCREENSHOTS / f"{name}.png")

    def select(self, index: int) -> None:
        """Cell ``index`` selected in command mode."""
        cell = self.cells.nth(index)
        cell.scroll_into_view_if_needed()
        cell.locator(".jp-InputPrompt").first.click()
        self.page.keyboard.press("Escape")

    def run(self, indices) -> None:
        """Run cells ``indices`` (each with Shift+Enter, as a student does) and wait for the kernel."""
        for index in indices:
            self.select(index)
            self.page.keyboard.press("Shift+Enter")
        self.wait_idle()

    def wait_idle(self) -> None:
        self.page.wait_for_function(
            "() => [...document.querySelectorAll('.jp-NotebookPanel:not(.lm-mod-hidden) .jp-InputPrompt')]"
            ".every(prompt => !prompt.textContent.includes('*'))", timeout=TIMEOUT_MS)

    def type_into(self, index: int, text: str) -> None:
        """Replace cell ``index``'s text by ``text``, as if typed (pasted: no auto-indent, no closing brackets)."""
        editor = self.cells.nth(index).locator(".cm-content")
        editor.scroll_into_view_if_needed()
        editor.click()
        self.page.keyboard.press("ControlOrMeta+a")
        self.page.keyboard.insert_text(text)
        self.page.keyboard.press("Escape")

    def output_text(self, index: int) -> str:
        return self.cells.nth(index).locator(".jp-OutputArea").inner_text()

    def errors(self) -> list[str]:
        """The outputs that hold a traceback."""
        texts = self.page.locator(".jp-NotebookPanel:not(.lm-mod-hidden) .jp-OutputArea-output").all_inner_texts()
        return [text for text in texts if "Traceback" in text or "Error" in text.split("\n", 1)[0]]


def open_notebook(browser, lab, path: str, run: bool = True) -> Notebook:
    """Open ``path`` in a new page; with ``run``, wait for its kernel too (a reader who only looks does not).

    The page has a workspace of its own, so it restores no tab that another page had open.
    """
    from playwright.sync_api import TimeoutError as PlaywrightTimeout
    url, token, _ = lab
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    page.set_default_timeout(TIMEOUT_MS)
    page.goto(f"{url}/lab/workspaces/{slug(path)}/tree/{path}?token={token}")
    notebook = Notebook(page, path.replace("/", " "))
    stored = nbformat.read(lab[2] / path, as_version=4)
    images = sum("image/png" in output.get("data", {}) for cell in stored.cells for output in cell.get("outputs", []))
    cells = len(stored.cells)
    page.wait_for_function(f"() => document.querySelectorAll("
                           f"'.jp-NotebookPanel:not(.lm-mod-hidden) .jp-Notebook .jp-Cell').length === {cells}")
    # a stored picture is drawn after its cell: a large notebook on a busy machine needs a while
    drawn = ("() => [...document.querySelectorAll('.jp-NotebookPanel:not(.lm-mod-hidden) .jp-OutputArea-output img')]"
             ".filter(image => image.complete).length")
    try:
        page.wait_for_function(f"{drawn} >= {images}")
    except PlaywrightTimeout:
        raise AssertionError(f"{notebook.name}: {page.evaluate(drawn)} of its {images} stored pictures drawn "
                             f"after {TIMEOUT_MS / 1000:.0f} s") from None
    if run:
        page.locator(".jp-StatusBar-TextItem", has_text="Idle").first.wait_for()  # the kernel has started
    notebook.screenshot("opened")
    return notebook


# --- the steps of a student's first hour


def first_todo_index(notebook: Notebook) -> int:
    return notebook.index_of("# TODO")


def run_up_to_first_todo(notebook: Notebook) -> int:
    """Run every cell above the first TODO; no cell may fail. Returns the TODO cell's index."""
    todo = first_todo_index(notebook)
    notebook.run(range(todo))
    notebook.screenshot("cells above the first TODO run")
    assert not notebook.errors(), f"{notebook.name}: a cell above the first TODO failed:\n{notebook.errors()[0]}"
    return todo


WRONG_EPSILON_GREEDY = '''def epsilon_greedy(q_values, epsilon, rng):
    if rng.random() < epsilon:
        return int(rng.integers(len(q_values)))
    return int(np.argmax(q_values))'''


def check_names_the_mistake_then_passes(notebook: Notebook) -> None:
    """Type a wrong epsilon_greedy (ties always to the first action): the check names it; then a right one."""
    todo = run_up_to_first_todo(notebook)
    notebook.type_into(todo, WRONG_EPSILON_GREEDY)
    notebook.run([todo, todo + 1])
    notebook.screenshot("a wrong solution checked")
    told = notebook.output_text(todo + 1)
    assert "ties are always broken the same way" in told, f"the check did not name the mistake; it said:\n{told}"
    right = solutions_of(ROOT / "notebooks" / FIRST_NOTEBOOK)["def epsilon_greedy(q_values, epsilon, rng):"]
    notebook.type_into(todo, right)
    notebook.run([todo, todo + 1])
    notebook.screenshot("a right solution checked")
    told = notebook.output_text(todo + 1)
    assert "✔ epsilon_greedy" in told and "Error" not in told, f"the right solution was not accepted:\n{told}"


def solve_todos_above(notebook: Notebook, target: int) -> None:
    """Type the right solution into every TODO cell above cell ``target``, over any answer typed before."""
    solutions = solutions_of(ROOT / "notebooks" / FIRST_NOTEBOOK)
    for index, source in enumerate(notebook.sources()[:target]):
        signature = source.split("\n", 1)[0]  # a TODO cell starts with its function's, answered or not
        if signature in solutions:
            notebook.type_into(index, solutions[signature])


def solve_and_run_up_to(notebook: Notebook, marker: str) -> int:
    """Solve every TODO above the cell holding ``marker``, run everything down to that cell included
    (no cell may fail), and return its index."""
    target = notebook.index_of(marker)
    solve_todos_above(notebook, target)
    notebook.run(range(target + 1))
    notebook.screenshot(f"solved and run down to {marker}")
    assert not notebook.errors(), f"{notebook.name}: a cell failed:\n{notebook.errors()[0]}"
    return target


def run_only(notebook: Notebook, *markers: str) -> int:
    """Run just the cells holding ``markers``, in order (the cells a later one needs); returns the last one's index."""
    indices = [notebook.index_of(marker) for marker in markers]
    notebook.run(indices)
    assert not notebook.errors(), f"{notebook.name}: a cell failed:\n{notebook.errors()[0]}"
    return indices[-1]


def animations(notebook: Notebook, cell=None):
    """The outputs that are animated images (the episode videos), with their frame counts and lengths."""
    scope = notebook.cells.nth(cell) if cell is not None else notebook.page.locator(
        ".jp-NotebookPanel:not(.lm-mod-hidden) .jp-Notebook")
    found = []
    for image in scope.locator(".jp-OutputArea-output img").all():
        source = image.get_attribute("src") or ""
        if not source.startswith("data:image/"):
            continue
        with PIL.Image.open(io.BytesIO(base64.b64decode(source.split(",", 1)[1]))) as picture:
            frames = getattr(picture, "n_frames", 1)
            length_ms = 0.0
            for index in range(frames):
                picture.seek(index)
                length_ms += picture.info.get("duration", 0)
        if frames > 1:
            found.append((image, frames, length_ms))
    return found


def video_plays(notebook: Notebook, cell=None, minimum: int = 1) -> None:
    """Each episode video (in cell ``cell``, or anywhere) lasts more than zero seconds and its picture changes."""
    found = animations(notebook, cell)
    where = f"cell {cell}" if cell is not None else "any output"
    assert len(found) >= minimum, (f"{notebook.name}: no episode video in {where}"
                                   + (" (a <video> is there: an mp4, which an untrusted notebook does not play)"
                                      if notebook.page.locator(".jp-OutputArea-output video").count() else ""))
    for image, frames, length_ms in found:
        assert length_ms > 0, f"{notebook.name}: a video of {frames} frames lasts 0 s"
        image.scroll_into_view_if_needed()
        pictures = [image.screenshot()]
        for _ in range(20):  # the picture changes within a few seconds, whatever the frame rate
            time.sleep(0.25)
            pictures.append(image.screenshot())
            if pictures[-1] != pictures[0]:
                break
        assert pictures[-1] != pictures[0], f"{notebook.name}: a video of {frames} frames does not play"
    notebook.screenshot("video playing")


def widget_redraws(notebook: Notebook, cell: int) -> None:
    """Type a new alpha into the slider's box: the figure under the sliders is drawn again, differently."""
    output = notebook.cells.nth(cell).locator(".jp-OutputArea")
    figure = output.locator(".widget-output img").first
    figure.wait_for()
    before = figure.get_attribute("src")
    notebook.screenshot("widget before")
    readout = output.locator(".widget-slider .widget-readout").first
    readout.click()
    notebook.page.keyboard.press("ControlOrMeta+a")
    notebook.page.keyboard.type("0.5")
    notebook.page.keyboard.press("Enter")
    try:
        notebook.page.wait_for_function(
            "([cell, before]) => { const img = cell.querySelector('.widget-output img');"
            " return img && img.getAttribute('src') !== before; }",
            arg=[notebook.cells.nth(cell).element_handle(), before], timeout=REDRAW_MS)
    except Exception as error:  # Playwright's timeout: say what did not happen
        if type(error).__name__ != "TimeoutError":
            raise
        raise AssertionError(f"{notebook.name}: the figure was not redrawn after the slider moved") from None
    notebook.screenshot("widget after alpha 0.5")


# --- the tests


def test_a_students_first_hour_in_notebook_01(browser, lab):
    notebook = open_notebook(browser, lab, f"workbook/{FIRST_NOTEBOOK}")
    check_names_the_mistake_then_passes(notebook)
    widget = solve_and_run_up_to(notebook, WIDGET_CELL)
    video_plays(notebook, notebook.index_of(VIDEO_CELL))
    widget_redraws(notebook, widget)


@pytest.mark.parametrize("name", [path.name for path in NOTEBOOKS if path.name != FIRST_NOTEBOOK])
def test_each_other_workbook_notebook_opens_and_runs_its_first_cells(browser, lab, name):
    run_up_to_first_todo(open_notebook(browser, lab, f"workbook/{name}"))


@pytest.mark.parametrize("name", [path.name for path in NOTEBOOKS])
def test_the_saved_videos_of_each_instructor_notebook_play_untrusted(browser, lab, name):
    notebook = open_notebook(browser, lab, f"instructor/{name}", run=False)
    video_plays(notebook)


# after the cells above the first TODO, the broken copy runs only those each step needs: the lake, the solved
# TODOs and what they feed
LAKE, SHIPPED = 'env = gym.make("FrozenLake-v1"', "shipped = {name"


def test_each_step_of_the_first_hour_catches_its_own_failure(browser, lab):
    """In one page of the broken notebook 01: each step that checks the course fails, naming what broke."""
    notebook = open_notebook(browser, lab, f"broken/{FIRST_NOTEBOOK}")
    with pytest.raises(AssertionError, match="did not name the mistake"):
        check_names_the_mistake_then_passes(notebook)
    cell = run_only(notebook, SHIPPED, "lake_8x8 = shipped", "print; (lake")
    with pytest.raises(AssertionError, match="no episode video"):
        video_plays(notebook, cell)
    solve_todos_above(notebook, notebook.index_of("ENTRY_4X4 ="))
    widget = run_only(notebook, LAKE, "def epsilon_greedy", "def q_learning_update", "def linear_epsilon",
                      "def train_q_learning", "ENTRY_4X4 =", "widgets.interact(lambda")
    with pytest.raises(AssertionError, match="was not redrawn"):
        widget_redraws(notebook, widget)
