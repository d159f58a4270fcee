"""The benchmarks run and print their figures (the figures themselves are not asserted: no timed tests)."""

import json
import subprocess
import sys

import pytest
import torch

from rl_course.instructor.bench import runs
from rl_course.network_blocks import frames_to_unit_range
from tests.conftest import ROOT


def test_buffers_benchmark_prints_a_table_and_its_json_figures():
    pytest.importorskip("stable_baselines3",
                        reason="the benchmark compares with Stable-Baselines3: pip install -e .[bench]")
    done = subprocess.run([sys.executable, "-m", "rl_course.instructor.bench", "buffers", "--capacity", "2000",
                           "--samples", "50"],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    figures = json.loads(lines[-1])
    assert {"bytes_per_transition", "sample_us", "sb3_sample_us", "sample_ratio"} <= set(figures)
    assert figures["bytes_per_transition"] <= 7800  # memory is a property of the layout, not a timing
    assert any("FrameReplayBuffer" in line for line in lines)


def test_runs_benchmark_times_each_long_run():
    done = subprocess.run([sys.executable, "-m", "rl_course.instructor.bench", "runs", "--updates", "1", "--layouts"],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    assert [row["entry"] for row in figures["runs"]] == ["pong-dqn", "bipedal-td3", "carracing-td3"]
    assert all(row["update_ms"] > 0 and row["estimated_run_hours"] > 0 for row in figures["runs"])
    assert all(row["update_ms_standard_layout"] > 0 for row in figures["runs"])
    assert [row["threads"] for row in figures["runs"]] == [2, 1, 1]  # each entry's own torch_threads


def test_the_layout_comparison_scales_standard_stacks_and_restores_channels_last():
    stacks = torch.zeros((4, 4, 84, 84), dtype=torch.uint8)
    with runs.stack_layout("standard"):
        assert frames_to_unit_range(stacks).is_contiguous()
    assert frames_to_unit_range(stacks.clone()).is_contiguous(memory_format=torch.channels_last)


def test_runs_benchmark_refuses_zero_threads():
    done = subprocess.run([sys.executable, "-m", "rl_course.instructor.bench", "runs", "--threads", "0"],
                          capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert done.returncode == 2 and "--threads and --updates must be at least 1" in done.stderr


def test_carracing_benchmark_times_both_designs_of_the_real_training_loop():
    done = subprocess.run([sys.executable, "-m", "rl_course.instructor.bench", "carracing", "--steps", "4",
                           "--rounds", "2", "--warmup", "70"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    figures = json.loads(lines[-1])
    assert {"baseline_steps_per_s", "steps_per_s", "ratio", "shipped_steps_per_s", "busy_baseline_steps_per_s",
            "busy_steps_per_s", "busy_ratio"} <= set(figures)
    assert figures["steps_each"] == 4 and figures["baseline_threads"] == 1 and figures["threads"] == 2
    assert any(line.startswith("baseline") for line in lines) and any(line.startswith("new") for line in lines)


def test_grading_benchmark_grades_a_generated_class_and_prints_its_figures():
    done = subprocess.run([sys.executable, "-m", "rl_course.instructor.bench", "grading", "--students", "2",
                           "--notebooks", "01_qlearning", "--jobs", "1"],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    assert figures["students"] == 2 and figures["failed_parts"] == 0 and figures["seconds"] > 0


def test_homework_benchmark_trains_evaluates_on_unseen_tracks_and_prints_its_figures():
    done = subprocess.run([sys.executable, "-m", "rl_course.instructor.bench", "homework", "06_td3_bipedal",
                           "--seeds", "0", "--max-steps", "200", "--every", "100"],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    assert [step for step, _, _ in figures["runs"][0]["evaluations"]] == [100, 200]
    assert figures["runs"][0]["first_step"] is None is figures["runs"][0]["held_step"]  # no walker walks yet
