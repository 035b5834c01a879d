"""tools.loop_check: the companion's guidance steps against the SITL's truth."""

import csv

import numpy as np
import pytest

from companion.app import TRACE_FIELDS
from sitl.vsqp_sitl import TRUTH_FIELDS
from tools import loop_check

KIN_KEYS = loop_check.KIN


def _write(path, fields, rows):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)


def _world(t):
    """A vehicle descending over a heaving pad, and the command flown: smooth in t."""
    heave, rise = 0.7 * np.sin(0.8 * t), 0.56 * np.cos(0.8 * t)
    return {
        **{f"{q}_{a}": 0.0 for q in ("pos", "vel", "acc", "pad_pos", "pad_vel", "pad_acc", "cmd") for a in "ned"},
        "pos_n": 0.3 * np.sin(t),
        "vel_n": 0.3 * np.cos(t),
        "pos_d": -8.0 + 0.2 * t,
        "vel_d": 0.2 + 0.0 * t,
        "acc_d": 0.5 * np.sin(2 * t),
        "pad_pos_d": -heave,
        "pad_vel_d": -rise,
        "pad_acc_d": 0.448 * np.sin(0.8 * t),
        "cmd_n": np.round(np.sin(3 * t), 3),
        "cmd_d": np.round(np.cos(3 * t), 3),
    }


def test_an_observation_aged_and_a_command_delayed_are_measured(tmp_path):
    """Guidance built on a state 120 ms old, its commands flown 40 ms later, on a SITL
    running at twice the wall clock: loop_check finds both delays and no error there."""
    speedup, age, latency = 2.0, 0.12, 0.04
    t_truth = np.arange(0.0, 30.0, 0.01)
    world = _world(t_truth)
    steps = np.arange(2.0, 28.0, 0.1)
    flown = np.zeros((t_truth.size, 3))
    for t in steps:  # each command held from its arrival to the next one's
        flown[t_truth >= t + latency - 1e-9] = [np.round(np.sin(3 * t), 3), 0.0, np.round(np.cos(3 * t), 3)]
    world.update(cmd_n=flown[:, 0], cmd_e=flown[:, 1], cmd_d=flown[:, 2])
    world = {k: np.broadcast_to(world[k], t_truth.shape) for k in KIN_KEYS}
    wall0 = 1.0e9
    truth = [
        {"wall_s": wall0 + t / speedup, "t_s": t, "mode": "GUIDED", "armed": 1, **{k: world[k][i] for k in KIN_KEYS}}
        for i, t in enumerate(t_truth)
    ]
    seen = _world(steps - age)
    seen.update(cmd_n=np.round(np.sin(3 * steps), 3), cmd_e=0.0 * steps, cmd_d=np.round(np.cos(3 * steps), 3))
    seen = {k: np.broadcast_to(seen[k], steps.shape) for k in KIN_KEYS}
    guidance = [
        {"wall_s": wall0 + t / speedup, "t_s": t - 0.01, **{k: seen[k][i] for k in KIN_KEYS}}
        for i, t in enumerate(steps)
    ]
    _write(tmp_path / "truth.csv", TRUTH_FIELDS, truth)
    (tmp_path / "log").mkdir()
    _write(tmp_path / "log" / "guidance.csv", ("wall_s", *TRACE_FIELDS), guidance)
    r = loop_check.check(tmp_path / "log" / "guidance.csv", tmp_path / "truth.csv")
    for name in ("rel_pos_n", "rel_pos_d", "rel_vel_d", "acc_d", "pad_vel_d"):
        assert r["fields"][name]["age_s"] == pytest.approx(age, abs=0.006), name
        assert r["fields"][name]["rms_at_age"] < 0.01, name
        assert r["fields"][name]["rms"] > 0.02, name  # compared at the step's own instant it is off
    assert r["step_spacing_s"]["median"] == pytest.approx(0.1, abs=1e-6)
    assert r["clock_minus_truth_s"]["median"] == pytest.approx(-0.01, abs=1e-6)
    assert r["command_latency_s"]["found"] == len(steps)
    assert r["command_latency_s"]["median"] == pytest.approx(latency, abs=0.011)  # to the physics step
    assert "rel_pos_d" in loop_check.format_report(r)


def test_a_log_without_the_columns_is_one_clear_error(tmp_path, capsys):
    (tmp_path / "log").mkdir()
    _write(tmp_path / "log" / "guidance.csv", ("wall_s", "t_s"), [{"wall_s": 1.0, "t_s": 0.0}])
    _write(tmp_path / "truth.csv", TRUTH_FIELDS, [])
    assert loop_check.main(["--log", str(tmp_path / "log"), "--truth", str(tmp_path / "truth.csv")]) == 2
    err = capsys.readouterr().err
    assert "truth.csv: no rows" in err or "guidance.csv: no column" in err
    with pytest.raises(loop_check.LoopCheckError, match="guidance.csv: no column pos_n"):
        loop_check.check(tmp_path / "log" / "guidance.csv", tmp_path / "truth.csv")
    blank = tmp_path / "blank.csv"  # a cell left empty: an error, not columns of unequal length
    _write(blank, ("wall_s", "t_s"), [{"wall_s": 1.0, "t_s": 0.0}, {"wall_s": 2.0, "t_s": ""}])
    with pytest.raises(loop_check.LoopCheckError, match="blank.csv"):
        loop_check.read_rows(blank, ("wall_s", "t_s"))
    assert loop_check.main(["--log", str(tmp_path / "nowhere"), "--truth", str(tmp_path / "truth.csv")]) == 2
    assert "No such file" in capsys.readouterr().err


def test_obs_replay_refuses_what_it_cannot_replay(tmp_path, capsys):
    """tools.obs_replay: a landing flown by another law, or a folder without its files, is
    one clear error and exit 2 (the replay itself is tested on the e2e ppo landing)."""
    import json

    from tools import obs_replay

    log = tmp_path / "log"
    log.mkdir()
    truth = tmp_path / "truth.csv"
    truth.write_text("t_s\n0\n")
    assert obs_replay.main(["--log", str(log), "--truth", str(truth)]) == 2
    assert "summary.json" in capsys.readouterr().err
    (log / "summary.json").write_text(json.dumps({"guidance": "pid-rel", "policy": ""}))
    assert obs_replay.main(["--log", str(log), "--truth", str(truth)]) == 2
    assert "only a ppo landing" in capsys.readouterr().err
    (log / "summary.json").write_text(json.dumps({"guidance": "ppo", "policy": ""}))
    assert obs_replay.main(["--log", str(log), "--truth", str(truth)]) == 2
    assert "truth.csv" in capsys.readouterr().err  # without the state columns
