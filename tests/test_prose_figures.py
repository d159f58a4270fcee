"""Every figure a notebook's prose states is printed on its page: each decimal number in a notebook's
Markdown (model answers included) appears in one of that notebook's stored outputs, or is a named constant
below, with the reason it needs no cell. Links (a DOI, an arXiv number) hold no figures."""

import json
import re
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
DECIMAL = re.compile(r"(?<![\w.\-/])\d[\d,]*\.\d+(?![\w.]*\d)")
LINK_TARGET = re.compile(r"\]\([^)]*\)|https?://\S+")

# (notebook, figure) -> why the prose may state it without a cell printing it
CONSTANTS = {
    ("01_qlearning", "0.9"): "the worked update's gamma, and its target 0 + 0.9 * 1, computed in the sentence",
    ("01_qlearning", "6.6"): "the number of Sutton and Barto's example, not a measurement",
    ("04_ddpg", "0.1"): "a coefficient of Pendulum's reward, as gymnasium defines the task",
    ("04_ddpg", "0.001"): "a coefficient of Pendulum's reward, as gymnasium defines the task",
    ("04_ddpg", "0.15"): "the Ornstein-Uhlenbeck process's theta, the library's default the sentence explains",
    ("04_ddpg", "0.01"): "the Ornstein-Uhlenbeck process's time step dt, the library's default",
    ("04_ddpg", "1.8"): "the stationary spread 1 / sqrt(2 * 0.15) of that process, computed in the sentence",
    ("04_ddpg", "1.0"): "the tau a question asks the student to try",
    ("07_policy_gradients", "0.3"): "the clip fraction a rule of thumb calls high, and the one a question reads",
    ("07_policy_gradients", "0.5"): "the clip fraction a question supposes",
}


def decimal_figures(text: str) -> list[str]:
    return DECIMAL.findall(LINK_TARGET.sub("", text))


def printed(notebook: dict) -> str:
    """Every stored output's text (streams, results, displays) of the notebook's code cells, joined."""
    texts = []
    for cell in notebook["cells"]:
        for output in cell.get("outputs", []) if cell["cell_type"] == "code" else []:
            texts.append("".join(output.get("text", "")))
            for kind, value in output.get("data", {}).items():
                if kind in ("text/plain", "text/html", "text/markdown"):
                    texts.append("".join(value))
    return "\n".join(texts)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.stem)
def test_every_decimal_figure_of_the_prose_is_printed_on_the_page(path):
    notebook = json.loads(path.read_text(encoding="utf-8"))
    outputs = printed(notebook)
    missing = []
    for index, cell in enumerate(notebook["cells"]):
        if cell["cell_type"] != "markdown":
            continue
        for figure in decimal_figures("".join(cell["source"])):
            shown = re.search(rf"(?<![\d.]){re.escape(figure)}(?!\d)", outputs)
            if not shown and (path.stem, figure) not in CONSTANTS:
                missing.append(f"cell {index}: {figure}")
    assert not missing, f"{path.name} states figures no cell prints: {', '.join(missing)}"


def test_the_named_constants_are_still_stated_where_they_are_named():
    stated = {(path.stem, figure) for path in NOTEBOOKS
              for cell in json.loads(path.read_text(encoding="utf-8"))["cells"] if cell["cell_type"] == "markdown"
              for figure in decimal_figures("".join(cell["source"]))}
    assert set(CONSTANTS) <= stated, f"named but no longer stated: {sorted(set(CONSTANTS) - stated)}"


def test_a_figure_is_found_as_a_number_not_as_part_of_one():
    assert decimal_figures("a mean of 829.1 over 1,000.5 frames, [the paper](https://doi.org/10.1007/BF0099)") \
        == ["829.1", "1,000.5"]
    assert not re.search(r"(?<![\d.])0\.1(?!\d)", "10.15 and 0.125")


STUDENT_EDITION = sorted((Path(__file__).resolve().parents[1] / "workbook").glob("*.ipynb"))
MARKDOWN_LIMIT = 16_000  # characters of Markdown a student reads in one notebook, the questions included


@pytest.mark.parametrize("path", STUDENT_EDITION, ids=lambda path: path.stem)
def test_each_student_notebook_reads_within_the_limit(path):
    cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    length = sum(len("".join(cell["source"])) for cell in cells if cell["cell_type"] == "markdown")
    assert length <= MARKDOWN_LIMIT, f"{path.name} has {length:,} characters of Markdown, over {MARKDOWN_LIMIT:,}"
