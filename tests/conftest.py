"""Shared test helpers: the course's folders and its notebooks, and the two editions of the checks."""

import importlib
import os
import pickle
import pkgutil
import sys
from pathlib import Path

import nbformat
import pytest

if os.environ.get("PYTEST_XDIST_WORKER"):
    # one worker per core: a second torch thread in a test, its kernels or its subprocesses would only
    # take the other worker's core. Notebooks that set two threads keep them (notebook 03 replays a
    # test recorded on two), and their threads sleep while they wait instead of spinning on that core.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
WORKBOOK = ROOT / "workbook"
# the files that take longest, longest first (`pytest --durations`): the workers start on them, and
# the many short files fill the gaps, so that both workers finish together
LONGEST_FIRST = ["test_browser.py", "test_student_package.py", "test_grade.py", "05_td3_carracing.ipynb",
                 "03_dqn_pong.ipynb", "04_ddpg.ipynb", "06_td3_bipedal.ipynb", "02_dqn_cartpole.ipynb"]


def pytest_collection_modifyitems(items):
    """The longest files first; the others after them, in their own order."""
    rank = {name: index for index, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


def read(path):
    return nbformat.read(path, as_version=4)


def caught(check_function, solution, *phrases):
    """Assert that the check rejects ``solution`` with a message containing every phrase."""
    with pytest.raises(AssertionError) as error:
        check_function(solution)
    for phrase in phrases:
        assert phrase in str(error.value), f"expected {phrase!r} in: {error.value}"


@pytest.fixture(params=NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def instructor_notebook(request):
    return request.param


class AnswersOnDemand(dict):
    """A recorded answer key that records each answer when a check first asks for it.

    The values go through pickle, as the student edition's recorded key does: a
    check that needed more than plain values from the key would fail here.
    """

    def __init__(self, key_modules):
        super().__init__()
        self.key_modules = key_modules

    def __missing__(self, entry):
        check, parameters = entry
        module, function = check.split(".")
        self[entry] = pickle.loads(pickle.dumps(getattr(self.key_modules[module], function)(**dict(parameters))))
        return self[entry]


@pytest.fixture(params=["instructor edition", "student edition"])
def edition(request, monkeypatch):
    """Run a check test twice: with the answer key package, and without it, from recorded answers only."""
    from rl_course.checks import _key
    if request.param == "student edition":
        from rl_course.instructor import key
        modules = {info.name: importlib.import_module(f"{key.__name__}.{info.name}")
                   for info in pkgutil.iter_modules(key.__path__)}
        monkeypatch.setattr(_key, "_recorded", AnswersOnDemand(modules))
        monkeypatch.setattr(_key, "KEY_FOLDER", _key.KEY_FOLDER.with_name("not-in-the-student-edition"))
        for name in [name for name in sys.modules if name.startswith("rl_course.instructor.key")]:
            monkeypatch.setitem(sys.modules, name, None)  # importing the key now fails, as in the student edition
    return request.param


@pytest.fixture
def training_starts(monkeypatch):
    """The step each ``Agent.train`` call starts from: a resumed run starts at its checkpoint's, not at 0.

    Without it a test of resuming passes even when loading the checkpoint does nothing: a seeded
    run trained again from the start ends exactly as the uninterrupted one.
    """
    from rl_course import agents
    starts, train = [], agents.Agent.train

    def recording(self, total_steps, *args, **kwargs):
        starts.append(self.total_time_step)
        return train(self, total_steps, *args, **kwargs)
    monkeypatch.setattr(agents.Agent, "train", recording)
    return starts
