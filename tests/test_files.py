"""Files that survive: durable atomic writes that keep their mode, damaged checkpoints named in one line,
loads that fail without changing the agent, a metrics log without repeated rows, a registry shared by runs."""

import json
import multiprocessing
import os
import shutil
import stat
import subprocess
import sys

import numpy as np
import pytest
import torch

from rl_course import files, pretrained
from rl_course.files import DamagedFileError, atomic_write, read_torch_file
from rl_course.instructor import training
from rl_course.metrics import MetricsLog
from tests.test_agents import make_dqn


# ----------------------------------------------------------------- atomic and durable writes
def test_a_replaced_file_keeps_its_mode_and_a_new_one_gets_the_umasks(tmp_path):
    kept = tmp_path / "registry.json"
    kept.write_text("{}")
    kept.chmod(0o640)
    atomic_write(kept, lambda path: path.write_text('{"a": 1}'))
    assert stat.S_IMODE(kept.stat().st_mode) == 0o640 and kept.read_text() == '{"a": 1}'
    previous = os.umask(0o022)
    try:
        atomic_write(tmp_path / "new.pt", lambda path: path.write_bytes(b"x"))
    finally:
        os.umask(previous)
    assert stat.S_IMODE((tmp_path / "new.pt").stat().st_mode) == 0o644  # readable by all, as open() would make it


def test_the_file_is_flushed_before_the_rename_and_its_folder_after(tmp_path, monkeypatch):
    happened = []
    fsync, replace = os.fsync, os.replace

    def record_fsync(descriptor):
        happened.append("fsync folder" if stat.S_ISDIR(os.fstat(descriptor).st_mode) else "fsync file")
        fsync(descriptor)

    def record_replace(source, target):
        happened.append("rename")
        replace(source, target)
    monkeypatch.setattr(os, "fsync", record_fsync)
    monkeypatch.setattr(os, "replace", record_replace)
    atomic_write(tmp_path / "run.pt", lambda path: path.write_bytes(b"weights"))
    assert happened == ["fsync file", "rename", "fsync folder"]


# ----------------------------------------------------------------- damaged files
def damaged_copies(good, folder):
    """An empty, a truncated, a garbled copy of the file ``good``, and one that holds a bare tensor."""
    data = good.read_bytes()
    copies = {"empty": b"", "truncated": data[: len(data) // 2],
              "garbled": bytes(np.random.default_rng(0).integers(256, size=len(data), dtype=np.uint8))}
    paths = []
    for name, content in copies.items():
        (folder / f"{name}.pt").write_bytes(content)
        paths.append(folder / f"{name}.pt")
    torch.save(torch.zeros(3), folder / "tensor.pt")
    return [*paths, folder / "tensor.pt"]


def one_line_naming(error, path):
    message = str(error.value)
    assert "\n" not in message and str(path) in message, message
    assert "weights_only" not in message  # torch's own advice would be to load unsafely
    assert error.value.__cause__ is None and (error.value.__context__ is None or error.value.__suppress_context__)
    return message


def test_a_damaged_checkpoint_is_named_in_one_line_and_the_agent_is_left_as_it_was(tmp_path):
    agent = make_dqn()
    agent.train(300, warmup_steps=100, progress=False)
    agent.save_checkpoint(tmp_path / "good.pt")
    fresh = make_dqn()
    weights = {name: value.clone() for name, value in fresh.q_net.state_dict().items()}
    for path in damaged_copies(tmp_path / "good.pt", tmp_path):
        with pytest.raises(DamagedFileError) as error:
            fresh.load_checkpoint(path)
        assert "delete it" in one_line_naming(error, path)
    assert fresh.total_time_step == 0 and all(torch.equal(weights[k], v) for k, v in fresh.q_net.state_dict().items())
    with pytest.raises(FileNotFoundError, match="no such checkpoint"):
        fresh.load_checkpoint(tmp_path / "missing.pt")


def test_damaged_weights_are_named_in_one_line(tmp_path):
    agent = make_dqn()
    agent.save(tmp_path / "good.pt")
    entry = {**pretrained.entry_of("cartpole-dqn"), "command": "python -m rl_course.pretrained train cartpole-dqn"}
    for path in damaged_copies(tmp_path / "good.pt", tmp_path):
        with pytest.raises(DamagedFileError) as error:
            agent.load(path)
        one_line_naming(error, path)
        with pytest.raises(DamagedFileError) as error:
            pretrained.policy_network("cartpole-dqn", entry, path)
        assert "reproduce it with `python -m rl_course.pretrained train cartpole-dqn`" in one_line_naming(error, path)


def test_a_checkpoint_that_does_not_fit_leaves_the_agent_as_it_was(tmp_path):
    """The networks fit but the replay memory does not: nothing of the checkpoint may be taken."""
    trained = make_dqn()
    trained.train(300, warmup_steps=100, progress=False)
    trained.save_checkpoint(tmp_path / "run.pt")
    other = make_dqn()
    other.train(200, warmup_steps=100, progress=False)
    other.replay_buffer.observations = np.zeros((4000, 4), dtype=np.float32)  # another capacity
    other.replay_buffer.next_observations = np.zeros((4000, 4), dtype=np.float32)
    before = {name: {k: v.clone() for k, v in network.state_dict().items()} for name, network in other.networks.items()}
    optimizer_before = json.dumps(other.optimizer.state_dict()["param_groups"])
    step_before = other.optimizer.state_dict()["state"][0]["exp_avg"].clone()
    history = {name: list(rows) for name, rows in other.metrics.history.items()}
    with pytest.raises(ValueError, match="this buffer has shape"):
        other.load_checkpoint(tmp_path / "run.pt")
    for name, network in other.networks.items():
        assert all(torch.equal(before[name][k], v) for k, v in network.state_dict().items()), name
    assert json.dumps(other.optimizer.state_dict()["param_groups"]) == optimizer_before
    assert torch.equal(other.optimizer.state_dict()["state"][0]["exp_avg"], step_before)
    assert other.total_time_step == 200 and dict(other.metrics.history) == history


# ----------------------------------------------------------------- the metrics log across a resume
def test_a_resumed_run_s_metrics_csv_holds_each_row_once(tmp_path):
    def csv_rows(folder):
        lines = (folder / "metrics.csv").read_text().splitlines()
        assert lines[0] == "step,name,value"
        return sorted(lines[1:])

    whole = make_dqn()
    whole.metrics = MetricsLog(tmp_path / "whole")
    whole.train(700, warmup_steps=100, checkpoint_path=tmp_path / "whole.pt", checkpoint_every=250, progress=False)
    whole.metrics.close()

    session = make_dqn()  # a session that logs on past its first checkpoint, up to the end
    session.metrics = MetricsLog(tmp_path / "pieces")
    kept, save = [], session.save_checkpoint
    session.save_checkpoint = lambda path: (save(path),
                                            kept.append(shutil.copy(path, tmp_path / f"kept{len(kept)}.pt")))
    session.train(700, warmup_steps=100, checkpoint_path=tmp_path / "pieces.pt", checkpoint_every=250, progress=False)
    session.metrics.close()
    resumed = make_dqn()  # resumed from that first checkpoint, in the same folder
    resumed.metrics = MetricsLog(tmp_path / "pieces")
    resumed.load_checkpoint(kept[0])
    assert 250 <= resumed.total_time_step < 700
    resumed.train(700, warmup_steps=100, progress=False)
    resumed.metrics.close()
    assert csv_rows(tmp_path / "pieces") == csv_rows(tmp_path / "whole")


# ----------------------------------------------------------------- the registry shared by two runs
def _update_many(registry, name, times):
    """A run that updates its own entry of ``registry`` ``times`` times (in its own process)."""
    pretrained.REGISTRY = registry
    for count in range(1, times + 1):
        # B023: update_entry calls the lambda at once, within this iteration
        training.update_entry(name, lambda entry: entry.update(count=count))  # noqa: B023


def test_two_runs_that_update_the_registry_at_once_both_keep_their_entries(tmp_path):
    registry = tmp_path / "registry.json"
    registry.write_text(json.dumps({"a": {"count": 0}, "b": {"count": 0}}))
    context = multiprocessing.get_context("spawn")
    runs = [context.Process(target=_update_many, args=(registry, name, 40)) for name in "ab"]
    for run in runs:
        run.start()
    for run in runs:
        run.join(120)
        assert run.exitcode == 0
    assert json.loads(registry.read_text()) == {"a": {"count": 40}, "b": {"count": 40}}


def test_reading_a_file_that_is_not_there_says_so(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such weights file"):
        read_torch_file(tmp_path / "nothing.pt", what="weights file")
    assert files.run_folder("x").name == "x"


def test_the_library_imports_and_locks_without_fcntl_as_on_windows(tmp_path):
    """Windows has neither ``fcntl`` nor ``os.O_DIRECTORY``: the library imports, writes and locks with msvcrt."""
    code = f"""
import os, subprocess, sys, types  # subprocess first: it takes a module named msvcrt for Windows itself
sys.modules["fcntl"] = None  # importing it fails, as on Windows
del os.O_DIRECTORY
calls = []
sys.modules["msvcrt"] = types.SimpleNamespace(LK_LOCK=1, LK_UNLCK=0,
                                              locking=lambda fd, mode, n: calls.append((mode, n)))
import rl_course
from rl_course import files, pretrained
from pathlib import Path
target = Path({str(tmp_path)!r}) / "registry.json"
with files.locked(target):
    files.atomic_write(target, lambda path: path.write_text("{{}}"))
assert calls == [(1, 1), (0, 1)], calls
print(target.read_text())
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "{}"
