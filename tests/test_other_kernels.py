"""The other math kernels of ``.ci/run``'s second pass change the games a shipped agent plays here.

That pass runs the notebooks again with ``.ci/other-kernels.env`` set, so that a stored output only
one processor's rounding reproduces fails on this machine too; it would prove nothing if those
kernels rounded as the default ones do. One episode of a pixel agent (MKL's and oneDNN's sums) and
one of a vector agent (MKL's alone), with and without them, must differ.
"""

import json
import os
import subprocess
import sys

import pytest
import torch

from tests.conftest import ROOT

pytestmark = pytest.mark.shipped  # games of the shipped agents: .ci/run plays them in its second pass

SETTINGS = dict(line.split("=", 1) for line in (ROOT / ".ci" / "other-kernels.env").read_text().splitlines()
                if line.strip() and not line.startswith("#"))


def one_episode(name: str, **environment) -> float:
    env = {key: value for key, value in os.environ.items() if key not in SETTINGS}
    done = subprocess.run([sys.executable, "-m", "rl_course.pretrained", "evaluate", name, "--episodes", "1"],
                          capture_output=True, text=True, timeout=600, check=False, env={**env, **environment})
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.splitlines()[-1])["mean"]


@pytest.mark.skipif(not torch.backends.mkl.is_available(), reason="torch without MKL: the settings change nothing")
@pytest.mark.parametrize("name", ["carracing-td3", "bipedal-td3"])
def test_the_other_kernels_play_another_game(name):
    default, other = one_episode(name), one_episode(name, **SETTINGS)
    assert default != other, (f"{name} scored {default} with and without {SETTINGS}: the second pass of .ci/run "
                              "would not catch an output that only this machine's rounding reproduces")
