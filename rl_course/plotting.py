"""Figures for the notebooks: learning curves, ablation grids, Q-tables.

Every function returns a ``matplotlib.figure.Figure`` and never calls
``show``: a notebook displays it once, as the cell's value.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

DPI = 72  # stored notebooks stay small
FROZENLAKE_ARROWS = "←↓→↑"  # FrozenLake's actions 0..3: left, down, right, up
CLIFFWALKING_ARROWS = "↑→↓←"  # CliffWalking's actions 0..3: up, right, down, left


def new_figure(size) -> Figure:
    """A figure made through pyplot (which sets up Jupyter's display of figures) and
    closed there at once, so Jupyter shows it only where a cell returns it."""
    fig = plt.figure(figsize=size, dpi=DPI, layout="constrained")
    plt.close(fig)
    return fig


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Moving average over the last ``window`` entries of each row: ``(..., n) -> (..., n - window + 1)``."""
    values = np.asarray(values, dtype=float)
    if not 1 <= window <= values.shape[-1]:
        raise ValueError(f"window must be between 1 and the curve length {values.shape[-1]}, got {window}")
    cumulative = np.cumsum(np.insert(values, 0, 0.0, axis=-1), axis=-1)
    return (cumulative[..., window:] - cumulative[..., :-window]) / window


def _draw_curves(ax, curves: Mapping[str, np.ndarray], window: int, x_values=None) -> None:
    for label, runs in curves.items():
        runs = np.atleast_2d(runs)
        smoothed = smooth(runs, window)
        x = np.arange(window, runs.shape[1] + 1) if x_values is None else np.asarray(x_values)[window - 1:]
        line, = ax.plot(x, smoothed.mean(axis=0), label=f"{label} (mean of {len(runs)})" if len(runs) > 1 else label)
        if len(runs) > 1:
            ax.fill_between(x, smoothed.min(axis=0), smoothed.max(axis=0), color=line.get_color(), alpha=0.2)


def plot_learning_curves(curves: Mapping[str, np.ndarray], window: int = 100, *, x_values=None,
                         xlabel: str = "episode", ylabel: str = "return", title: str | None = None,
                         size=(6.4, 3.6)) -> Figure:
    """One line per entry of ``curves`` (label -> ``(n_seeds, n_points)``).

    Each line is the mean over seeds of the ``window``-point moving average;
    the band is the min-max across seeds, so a lucky seed cannot hide.
    ``x_values``: the x of each point (e.g. environment steps), default 1, 2, ...
    """
    fig = new_figure(size)
    ax = fig.add_subplot()
    _draw_curves(ax, curves, window, x_values)
    unit = "episode" if x_values is None else "point"
    ax.set(xlabel=xlabel, ylabel=f"{ylabel} ({window}-{unit} average)" if window > 1 else ylabel, title=title)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return fig


def plot_ablation_grid(results: Mapping[tuple, Mapping[str, np.ndarray]], rows: Sequence, cols: Sequence,
                       *, row_name: str, col_name: str, window: int = 100, ylabel: str = "return") -> Figure:
    """A grid of learning-curve panels: panel ``(row, col)`` draws ``results[(row, col)]``.

    Axes are shared, so panels compare at a glance.
    """
    fig = new_figure((2.6 * len(cols), 2.0 * len(rows)))
    axes = fig.subplots(len(rows), len(cols), sharex=True, sharey=True, squeeze=False)
    for i, row in enumerate(rows):
        for j, col in enumerate(cols):
            ax = axes[i, j]
            _draw_curves(ax, results[(row, col)], window)
            ax.set_title(f"{row_name}={row}, {col_name}={col}", fontsize="small")
            ax.grid(alpha=0.3)
    fig.supxlabel("episode")
    fig.supylabel(f"{ylabel} ({window}-episode average)")
    return fig


def plot_q_table(q_table: np.ndarray, tiles: np.ndarray, arrows: str = FROZENLAKE_ARROWS,
                 terminal: str = "HG", title: str | None = None) -> Figure:
    """Heatmap of max_a Q(s, a) on the grid, with the greedy action as an arrow.

    ``tiles``: ``(rows, cols)`` array of one-letter tile names (FrozenLake's
    ``desc``); tiles whose letter is in ``terminal`` get no arrow.
    ``q_table``: ``(rows * cols, n_actions)``, states numbered row by row.
    """
    tiles = np.asarray(tiles).astype(str)
    n_rows, n_cols = tiles.shape
    if q_table.shape[0] != n_rows * n_cols:
        raise ValueError(f"q_table has {q_table.shape[0]} states but the grid has {n_rows}x{n_cols} tiles")
    values = q_table.max(axis=1).reshape(n_rows, n_cols)
    is_terminal = np.isin(tiles, list(terminal))
    fig = new_figure((0.55 * n_cols + 1.2, 0.55 * n_rows + 0.6))
    ax = fig.add_subplot()
    # terminal tiles have no value to learn: grey, so they do not stretch the colour scale
    image = ax.imshow(np.ma.masked_array(values, is_terminal),
                      cmap=plt.colormaps["viridis"].with_extremes(bad="lightgrey"))
    fig.colorbar(image, ax=ax, label="max Q(s, a)", shrink=0.8)
    greedy = q_table.argmax(axis=1).reshape(n_rows, n_cols)
    for r in range(n_rows):
        for c in range(n_cols):
            if is_terminal[r, c]:
                ax.text(c, r, tiles[r, c], ha="center", va="center", color="black")
            else:
                bright = image.norm(values[r, c]) > 0.5
                ax.text(c, r, arrows[greedy[r, c]], ha="center", va="center", color="black" if bright else "white")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title)
    return fig


def in_notebook() -> bool:
    """Whether this runs in a Jupyter kernel, where a figure can be shown while a cell still runs."""
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and hasattr(shell, "kernel")


class LiveEvaluations:
    """A run's evaluation returns drawn as they arrive: one figure below the progress bar, updated in place (what
    TensorBoard shows a run's scalars); the saved notebook keeps the last one."""

    def __init__(self, title: str):
        self.title, self.handle = title, None
        self.fig = new_figure((5.5, 2.6))
        self.ax = self.fig.subplots()

    def update(self, steps: np.ndarray, returns: np.ndarray) -> None:
        from IPython.display import display
        self.ax.clear()
        self.ax.plot(steps, returns, marker="o", ms=3)
        self.ax.set(xlabel="agent steps", ylabel="evaluation return", title=self.title)
        if self.handle is None:  # shown at the first evaluation, not as an empty frame before it
            self.handle = display(self.fig, display_id=True)
        else:
            self.handle.update(self.fig)
