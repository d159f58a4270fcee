"""Writing files so that a crash never leaves a half-written one behind."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from collections.abc import Callable


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(temporary_path)``, then rename the result onto ``path``.

    The rename is atomic on one file system, so ``path`` holds either the old
    file or the complete new one, never a partial write (a crash, a full disk,
    a closed laptop).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".partial")
    os.close(handle)
    try:
        write(Path(temporary))
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def run_folder(name: str) -> Path:
    """The folder of a notebook's run files (checkpoints, logs): ``runs/<name>`` under
    ``$RL_COURSE_RUNS`` if set, else under the working directory; created if missing."""
    folder = Path(os.environ.get("RL_COURSE_RUNS", "runs")) / name
    folder.mkdir(parents=True, exist_ok=True)
    return folder
