"""The benchmarks run and print their figures (the figures themselves are not asserted: no timed tests)."""

import json
import subprocess
import sys

import pytest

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
