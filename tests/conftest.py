"""Shared test helpers: the course's folders and its notebooks."""

from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
WORKBOOK = ROOT / "workbook"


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
