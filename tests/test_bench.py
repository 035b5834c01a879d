"""The benchmark scripts run (tiny budgets); their numbers go into notes, not tests."""

import subprocess
import sys

from tests.conftest import REPO


def bench(script: str, *args: str) -> str:
    """The stdout of one benchmark script run with tiny budgets (fails on a non-zero exit)."""
    cmd = [sys.executable, f"tools/bench/{script}", *args]
    return subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=120, check=True).stdout


def test_env_speed_bench_prints_ratios():
    out = bench("env_speed.py", "--seconds", "0.05", "--repeats", "1", "--sizes", "1,64")
    assert "single gymnasium env" in out and "VecEnv N=64" in out and "x single" in out


def test_env_speed_bench_flies_a_training_configs_env_with_a_policy():
    args = ("--config", "training/configs/crest_contact.yaml", "--policy", "companion/policies/default.npz")
    out = bench("env_speed.py", "--seconds", "0.05", "--repeats", "1", "--sizes", "8", *args)
    assert "crest_contact.yaml" in out and "default.npz" in out and "VecEnv N=8" in out


def test_pad_accel_bench_prints_ratios():
    out = bench("pad_accel.py", "--episodes", "8", "--seconds", "6", "--scenarios", "paper")
    assert "paper" in out and out.strip().endswith("x")
