"""vsqp-study on a local Ray instance: a tiny study, a trial killed mid-run, a resume."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from tests.conftest import REPO
from tests.test_train import TINY

ray = pytest.importorskip("ray", reason="the Ray backend is the optional extra .[ray]")
pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]


def tiny_study(tmp_path):
    configs = []
    for name, reward in (("a", "R4"), ("b", "R1")):
        cfg = {**TINY, "env": {**TINY["env"], "reward": {"combination": reward}}}
        cfg["run"] = {**TINY["run"], "total_timesteps": 8192, "checkpoint_every": 0, "stages": []}
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(cfg))
        configs.append(str(path))
    spec = tmp_path / "study.yaml"
    spec.write_text(
        yaml.safe_dump(
            {
                "name": "tiny",
                "configs": configs,
                "seeds": [0, 1],
                "workers": 2,
                "eval": {"scenario": "paper", "episodes": 4, "seed": 7},
            }
        )
    )
    return spec


def study_cmd(spec, out):
    return [sys.executable, "-m", "training.study", "--study", str(spec), "--out", str(out), "--ray", "auto"]


def test_ray_study_survives_a_killed_trial_and_resumes(tmp_path):
    spec, out = tiny_study(tmp_path), tmp_path / "out"
    env = {**os.environ, "RAY_ADDRESS": "", "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(study_cmd(spec, out), cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    victim = out / "a_s1" / "attempts.log"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and not victim.exists() and proc.poll() is None:
        time.sleep(0.1)  # waiting on a condition: trial a_s1 has started training
    assert victim.exists(), proc.stdout.read().decode()[-3000:]
    os.kill(int(victim.read_text().split()[0]), signal.SIGKILL)  # kill that trial's worker mid-run
    output = proc.communicate(timeout=400)[0].decode()
    assert proc.returncode == 0, output[-3000:]

    trials = json.loads((out / "trials.json").read_text())
    names = sorted(f"{os.path.basename(r['dir'])}" for r in trials)
    assert names == ["a_s0", "a_s1", "b_s0", "b_s1"]  # every trial once: none lost, none twice
    assert all("summary" in r for r in trials)
    assert len(victim.read_text().split()) == 2  # the killed trial was retried, once
    table = (out / "table.md").read_text()
    assert "| a | 2 |" in table and "| b | 2 |" in table
    assert (out / "box.png").exists() and (out / "seeds.png").exists()

    # resume: nothing is trained again
    mtimes = {p: p.stat().st_mtime for p in out.glob("*/policy.npz")}
    done = subprocess.run(study_cmd(spec, out), cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert {p: p.stat().st_mtime for p in out.glob("*/policy.npz")} == mtimes
    assert len(victim.read_text().split()) == 2
    # the written report: tables, figures and the winner with its bootstrap interval
    from tools.study_report import report

    text = report([out], tmp_path / "docs" / "studies.md", resamples=200)
    assert "## Study `out`" in text and "**Winner:" in text and "95 % bootstrap interval" in text
    assert (tmp_path / "docs" / "studies" / "out_box.png").exists()


def test_ray_study_on_an_existing_cluster_address(tmp_path):
    """``--ray ADDRESS``: a head started with ``ray start`` (a one-node cluster)."""
    from tests.sitl_harness import free_udp_port

    port = free_udp_port()  # a free port number (Ray's GCS listens on TCP there)
    ray_cli = os.path.join(os.path.dirname(sys.executable), "ray")
    head = [ray_cli, "start", "--head", "--port", str(port), "--num-cpus", "2", "--include-dashboard", "false"]
    env = {**os.environ, "RAY_ADDRESS": ""}
    subprocess.run([*head, "--disable-usage-stats"], check=True, capture_output=True, timeout=120, env=env)
    try:
        spec, out = tiny_study(tmp_path), tmp_path / "out"
        cmd = [sys.executable, "-m", "training.study", "--study", str(spec), "--out", str(out)]
        done = subprocess.run(
            [*cmd, "--ray", f"127.0.0.1:{port}", "--seeds", "0"], cwd=REPO, env=env, capture_output=True, text=True,
            timeout=300,
        )  # fmt: skip
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
        trials = json.loads((out / "trials.json").read_text())
        assert sorted(os.path.basename(r["dir"]) for r in trials) == ["a_s0", "b_s0"]
    finally:
        subprocess.run([ray_cli, "stop", "--force"], capture_output=True, timeout=120)
