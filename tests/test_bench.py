"""The benchmarks run and print their figures (the figures themselves are not asserted: no timed tests)."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from rl_course.bench import runs
from rl_course.buffers import FrameReplayBuffer
from tests.conftest import ROOT


def test_buffers_benchmark_prints_a_table_and_its_json_figures():
    pytest.importorskip("stable_baselines3", reason="the benchmark compares with Stable-Baselines3: pip install -e .[bench]")
    done = subprocess.run([sys.executable, "-m", "rl_course.bench", "buffers", "--capacity", "2000", "--samples", "50"],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    figures = json.loads(lines[-1])
    assert {"bytes_per_transition", "sample_us", "sb3_sample_us", "sample_ratio"} <= set(figures)
    assert figures["bytes_per_transition"] <= 7800  # memory is a property of the layout, not a timing
    assert any("FrameReplayBuffer" in line for line in lines)


def test_runs_benchmark_times_each_long_run():
    done = subprocess.run([sys.executable, "-m", "rl_course.bench", "runs", "--updates", "1", "--layouts"],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    assert [row["entry"] for row in figures["runs"]] == ["pong-dqn", "bipedal-td3", "carracing-td3"]
    assert all(row["update_ms"] > 0 and row["estimated_run_hours"] > 0 for row in figures["runs"])
    assert all(row["update_ms_standard_layout"] > 0 for row in figures["runs"])
    assert [row["threads"] for row in figures["runs"]] == [2, 1, 1]  # each entry's own torch_threads


def test_the_layout_comparison_samples_standard_stacks_and_restores_channels_last():
    buffer = FrameReplayBuffer(20, (84, 84), 4)
    stack = np.zeros((4, 84, 84), dtype=np.uint8)
    for t in range(10):
        buffer.add(stack, 0, 0.0, stack, False, False)
    rng = np.random.default_rng(0)
    with runs.stack_layout("standard"):
        assert buffer.sample(4, rng).observations.is_contiguous()
    assert buffer.sample(4, rng).observations.is_contiguous(memory_format=torch.channels_last)


def test_runs_benchmark_refuses_zero_threads():
    done = subprocess.run([sys.executable, "-m", "rl_course.bench", "runs", "--threads", "0"],
                          capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert done.returncode == 2 and "--threads and --updates must be at least 1" in done.stderr


def test_carracing_benchmark_times_both_designs_of_the_real_training_loop():
    done = subprocess.run([sys.executable, "-m", "rl_course.bench", "carracing", "--steps", "4", "--rounds", "2",
                           "--warmup", "70"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    figures = json.loads(lines[-1])
    assert {"baseline_steps_per_s", "steps_per_s", "ratio", "shipped_steps_per_s"} <= set(figures)
    assert figures["steps_each"] == 4 and figures["baseline_threads"] == 1 and figures["threads"] == 2
    assert any(line.startswith("baseline") for line in lines) and any(line.startswith("new") for line in lines)
