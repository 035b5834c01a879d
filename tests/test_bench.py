"""The benchmark scripts run (tiny budgets); their numbers go into notes, not tests."""

import subprocess
import sys

from tests.conftest import REPO


def test_env_speed_bench_prints_ratios():
    out = subprocess.run(
        [sys.executable, "tools/bench/env_speed.py", "--seconds", "0.05", "--repeats", "1", "--sizes", "1,64"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    assert "single gymnasium env" in out and "VecEnv N=64" in out and "x single" in out
