"""Training metrics: kept in memory for the notebook's plots, written to CSV, and to TensorBoard if asked."""

from __future__ import annotations

import csv
from collections import defaultdict
from pathlib import Path

import numpy as np

from rl_course.files import atomic_write


class MetricsLog:
    """``log(step, episode_return=..., loss=...)`` appends one row per value.

    ``folder``: where ``metrics.csv`` (columns step, name, value) and, with
    ``tensorboard=True``, TensorBoard event files go; ``None`` keeps the
    metrics in memory only. TensorBoard needs the ``tensorboard`` package;
    asking for it without the package is an error, not a silent no-op.
    """

    def __init__(self, folder: str | Path | None = None, tensorboard: bool = False):
        self.history: dict[str, list[tuple[int, float]]] = defaultdict(list)
        self.folder = Path(folder) if folder is not None else None
        self._csv = self._writer = None
        if self.folder is not None:
            self.folder.mkdir(parents=True, exist_ok=True)
            path = self.folder / "metrics.csv"
            new = not path.exists()
            self._csv = path.open("a", newline="")
            if new:
                csv.writer(self._csv).writerow(["step", "name", "value"])
        if tensorboard:
            if self.folder is None:
                raise ValueError("TensorBoard logging needs a folder: MetricsLog(folder, tensorboard=True)")
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError as error:
                raise ImportError("TensorBoard logging needs the tensorboard package: pip install "
                                  "tensorboard") from error
            self._writer = SummaryWriter(str(self.folder))

    def log(self, step: int, **values: float) -> None:
        for name, value in values.items():
            value = float(value)
            self.history[name].append((int(step), value))
            if self._csv is not None:
                csv.writer(self._csv).writerow([int(step), name, value])
            if self._writer is not None:
                self._writer.add_scalar(name, value, int(step))
        if self._csv is not None:
            self._csv.flush()  # a crash loses no logged row

    def restore(self, history: dict[str, list[tuple[int, float]]]) -> None:
        """Replace every metric by ``history`` (a checkpoint's), and ``metrics.csv`` by exactly its rows.

        A run resumed from a checkpoint logs again what came after it: the rows the stopped
        session wrote past the checkpoint leave the file, so no row is there twice.
        (TensorBoard's event files are only appended to; it shows the newest value of a step.)
        """
        self.history.clear()
        self.history.update({name: list(rows) for name, rows in history.items()})
        if self._csv is None:
            return
        self._csv.close()
        rows = sorted(((step, name, value) for name, series in self.history.items() for step, value in series),
                      key=lambda row: row[0])  # stable: within a step, the order the names were logged in

        def write(path: Path) -> None:
            with path.open("w", newline="") as file:
                writer = csv.writer(file)
                writer.writerow(["step", "name", "value"])
                writer.writerows(rows)
        atomic_write(self.folder / "metrics.csv", write)
        self._csv = (self.folder / "metrics.csv").open("a", newline="")

    def series(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``(steps, values)`` of one metric, in logging order."""
        if name not in self.history:
            raise KeyError(f"no metric {name!r} logged; have {sorted(self.history)}")
        steps, values = zip(*self.history[name])
        return np.array(steps), np.array(values)

    def close(self) -> None:
        if self._csv is not None:
            self._csv.close()
        if self._writer is not None:
            self._writer.close()
