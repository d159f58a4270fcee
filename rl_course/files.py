"""Files that survive: written atomically and durably, read back with a one-line error when they are damaged."""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import torch


class DamagedFileError(ValueError):
    """A file that exists but cannot be read back (truncated, empty, garbled); the message says what to do."""


class CheckpointMismatchError(ValueError):
    """A readable checkpoint of another run: another agent, or other hyperparameters; the message names them."""


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(temporary_path)``, then rename the result onto ``path``, durably.

    The rename is atomic on one file system, so ``path`` holds either the old
    file or the complete new one, never a partial write. The new file is
    flushed to the disk before the rename and the folder after it, so a power
    cut cannot leave an empty file under the new name. The file keeps the
    permissions of the one it replaces (a new one gets the usual ones, as
    ``open`` gives under the umask), not ``mkstemp``'s owner-only mode.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = stat.S_IMODE(path.stat().st_mode) if path.exists() else 0o666 & ~_umask()
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".partial")
    os.close(handle)
    try:
        write(Path(temporary))
        os.chmod(temporary, mode)
        _fsync(temporary, os.O_RDONLY)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    if hasattr(os, "O_DIRECTORY"):  # the rename is recorded in the folder; Windows cannot open a folder to flush it
        _fsync(path.parent, os.O_RDONLY | os.O_DIRECTORY)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync(path, flags: int) -> None:
    descriptor = os.open(path, flags)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


@contextmanager
def locked(path: Path):
    """Hold an exclusive lock on ``path`` (a ``.lock`` file beside it) for a read-modify-write of it.

    Two runs that train at once and update one registry each read it inside the
    lock, so neither writes back a copy that misses the other's entry.
    """
    lock_path = Path(path).with_name(Path(path).name + ".lock")
    with open(lock_path, "a+b") as lock:
        _lock(lock)
        try:
            yield
        finally:
            _unlock(lock)


try:
    import fcntl
except ImportError:  # Windows has no flock: msvcrt locks the lock file's first byte instead
    fcntl = None
    import msvcrt


def _lock(lock) -> None:
    if fcntl is not None:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return
    lock.seek(0)
    while True:
        try:
            msvcrt.locking(lock.fileno(), msvcrt.LK_LOCK, 1)
            return
        except OSError:  # still held after LK_LOCK's ten one-second tries: wait on, as flock does
            continue


def _unlock(lock) -> None:
    if fcntl is not None:
        fcntl.flock(lock, fcntl.LOCK_UN)
        return
    lock.seek(0)
    msvcrt.locking(lock.fileno(), msvcrt.LK_UNLCK, 1)


def read_torch_file(path: str | Path, device: str | torch.device = "cpu", what: str = "checkpoint",
                    remedy: str = "delete it and train again") -> dict:
    """``torch.load`` of a file this library wrote (tensors and plain values only), as a dict.

    A missing file raises ``FileNotFoundError``; a truncated, empty or garbled one, or one that holds
    something other than a dict, raises ``DamagedFileError``, each with one line naming the file and
    what to do, instead of torch's own error.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such {what}")
    try:
        state = torch.load(path, map_location=device, weights_only=True)
    except Exception as error:  # whatever its unpickler or zip reader meets; torch's message would suggest
        # unsafe loading
        reason = "it is empty" if path.stat().st_size == 0 else f"truncated or garbled: {type(error).__name__}"
        raise DamagedFileError(f"{path} is not a readable {what} ({reason}); {remedy}") from None
    if not isinstance(state, dict):
        raise DamagedFileError(f"{path} holds a {type(state).__name__}, not a {what} of rl_course; {remedy}")
    return state


def run_folder(name: str) -> Path:
    """The folder of a notebook's run files (checkpoints, logs): ``runs/<name>`` under
    ``$RL_COURSE_RUNS`` if set, else under the working directory; created if missing."""
    folder = Path(os.environ.get("RL_COURSE_RUNS", "runs")) / name
    folder.mkdir(parents=True, exist_ok=True)
    return folder
