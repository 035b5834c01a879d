"""Fault injection, fuzzing and crash-safe outputs (reduced sizes of the tools' full runs)."""

import csv
import json
import os
import random
import signal
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil

from tests.conftest import REPO
from tests.sitl_harness import free_udp_port
from tools import fault_matrix, fuzz
from tools.fault_relay import CHANNELS, Channel, Faults, FaultSpecError, frame_source, parse_spec
from vsqp_common.files import write_json_atomic

mavlink = mavutil.mavlink


def offer_many(faults, n=20000, dt_s=0.01, clock=None, seed=1):
    ch = Channel(faults, random.Random(seed))
    out = [ch.offer(bytes([0xFD, 9, 0, 0, i % 256, 1, 1, 0, 0, 0]), i * dt_s, clock) for i in range(n)]
    return ch, out


def test_random_loss_rate_and_latency():
    ch, out = offer_many(Faults(loss=0.1, latency_s=0.05, jitter_s=0.01))
    delivered = [d for o in out for d, _ in o]
    assert 0.09 < ch.stats.dropped_loss / ch.stats.packets < 0.11
    assert min(delivered) >= 0.05 and max(delivered) <= 0.06


def test_bursty_loss_fraction_and_bursts():
    ch, out = offer_many(Faults(burst_s=0.5, burst_every_s=4.5), n=50000)
    lost = [not o for o in out]
    assert 0.07 < sum(lost) / len(lost) < 0.13  # 0.5 / (0.5 + 4.5)
    runs, run = [], 0
    for x in lost:
        if x:
            run += 1
        elif run:
            runs.append(run)
            run = 0
    assert 30 < sum(runs) / len(runs) < 70  # mean burst about 0.5 s of 10 ms packets


def test_silent_window_and_duplicate_reorder_corrupt():
    ch = Channel(Faults(silent=((1.0, 2.0),)), random.Random(0))
    assert ch.offer(b"x", 0.0, 0.5) and not ch.offer(b"x", 0.0, 1.5) and ch.offer(b"x", 0.0, 3.0)
    assert ch.offer(b"x", 0.0, None)  # the window's clock has not started
    ch, out = offer_many(Faults(duplicate=0.2, reorder=0.1, corrupt=0.1))
    assert 0.18 < ch.stats.duplicated / ch.stats.packets < 0.22
    assert ch.stats.reordered > 0 and ch.stats.corrupted > 0
    assert any(d >= 0.05 for o in out for d, _ in o)  # held back, so later ones overtake


def test_spec_is_strict_and_frames_are_classified():
    spec = parse_spec({"down": {"loss": 0.1}, "down_ship": {"silent": [[3, 1]]}})
    assert spec["down_vehicle"].loss == 0.1 and spec["down_ship"].silent == ((3, 1),) and spec["up"] == Faults()
    assert set(spec) == set(CHANNELS)
    with pytest.raises(FaultSpecError, match="unknown key.*lsos"):
        parse_spec({"up": {"lsos": 0.1}})
    with pytest.raises(FaultSpecError, match="unknown channel"):
        parse_spec({"sideways": {}})
    with pytest.raises(FaultSpecError, match="probability"):
        parse_spec({"up": {"loss": 1.5}})
    enc = mavlink.MAVLink(None, srcSystem=17, srcComponent=1)
    frame = bytes(mavlink.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, 0, 0).pack(enc))
    assert frame_source(frame) == (17, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    assert frame_source(b"\x00garbage") == (None, None)


@pytest.mark.parametrize("cell", fault_matrix.CELLS + fault_matrix.DIAGNOSTIC_CELLS, ids=lambda c: c.name)
def test_every_matrix_cell_passes_options_its_tools_accept(cell):
    """A typo in a cell (a missing spec file, a companion option that does not exist)
    would only show as 20 failed landings; each tool's own parser checks it here."""
    from companion.cli import load_config
    from tools.fault_relay import build_parser, spec_from_args

    relay = build_parser().parse_args(["--listen", "127.0.0.1:1", "--to", "127.0.0.1:2", *cell.relay])
    if relay.spec is not None:
        relay.spec = REPO / relay.spec  # the matrix runs the relay in the repository
    spec = spec_from_args(relay)
    assert set(spec) == set(CHANNELS)
    if "down only" in cell.name or "downlink only" in cell.name:
        assert spec["up"] == Faults() and any(spec[ch].latency_s > 0 for ch in ("down_vehicle", "down_ship"))
    if "uplink only" in cell.name:
        assert spec["up"].latency_s > 0 and spec["down_vehicle"] == spec["down_ship"] == Faults()
    from companion.cli import build_parser as companion_parser

    args = companion_parser().parse_args(["--connect", "udp:127.0.0.1:1", *cell.companion])  # exits on a typo
    cfg = load_config(None, vars(args))
    if "lead" in cell.name:
        assert cfg.latency_lead == float(cell.name.rsplit(" ", 1)[1]) > 0


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_reduced_fault_matrix(tmp_path):
    doc = tmp_path / "reliability.md"
    doc.write_text("# R\n\nbefore\n<!-- fault-matrix:begin -->\nSTALE-TABLE\n<!-- fault-matrix:end -->\nafter\n")
    args = ["--reduced", "--speedup", "10", "--jobs", "1", "--out", str(tmp_path / "fm"), "--doc", str(doc)]
    assert fault_matrix.main(args) == 0
    rows = [json.loads(line) for line in (tmp_path / "fm" / "landings.jsonl").read_text().splitlines()]
    assert len(rows) == 6 and {r["cell"] for r in rows} == set(fault_matrix.REDUCED)
    assert all(r["companion_rc"] in (0, 1) for r in rows)  # a result each time, never a crash
    assert sum(r["blind"] for r in rows) == 0 and sum(r["nonfinite_setpoints"] for r in rows) == 0
    # each touchdown the companion reported, the autopilot confirmed (its land detector's
    # refusals waited out), on the lossy link too
    assert all(r["confirmed_by"] for r in rows if r["companion_outcome"] in ("landed", "crashed")), rows
    for r in rows:
        if r["cell"] == "loss 10% latency 50 ms":
            assert 0.05 < r["relay"]["down_vehicle"]["dropped_loss"] / r["relay"]["down_vehicle"]["packets"] < 0.15
        if r["cell"] == "beacon dropout 3 s":
            assert r["relay"]["down_ship"]["dropped_silent"] > 0 and r["holds"] > 0  # it held while blind
    # against the SITL's truth the state guidance flew on, and its commands, came 50 ms late at least
    late = [r for r in rows if r["cell"] == "loss 10% latency 50 ms" and r["state_age_s"] is not None]
    assert late and all(0.04 <= r["state_age_s"] < 0.5 and 0.04 <= r["command_latency_s"] < 0.5 for r in late), late
    text = doc.read_text()
    assert "before" in text and "after" in text and "STALE-TABLE" not in text and "| beacon dropout 3 s | ppo |" in text
    assert all(r["round_trip_s"] > 0 for r in rows) and text.count(" ms |") >= 3  # the loop's own delay, per cell
    # resumable: a second run flies nothing new
    assert fault_matrix.main(["--reduced", "--out", str(tmp_path / "fm")]) == 0
    assert len((tmp_path / "fm" / "landings.jsonl").read_text().splitlines()) == 6


@pytest.mark.slow
@pytest.mark.timeout(300)
@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_fuzz_during_a_landing_crashes_nothing(autopilot):
    result = fuzz.run(packets=3000, rate_hz=1500, speedup=5, seed=3, autopilot=autopilot)
    assert result["crashes"] == 0, result
    assert result["autopilot"] == autopilot
    assert result["companion"]["outcome"] in ("landed", "crashed", "aborted") and not result["companion"]["traceback"]
    assert result["sitl"]["alive_throughout"] and result["sitl"]["acked_after_flood"]
    msgs = result["companion"]["messages"]
    assert msgs["foreign"] > 0 and msgs["rejected"] > 0  # foreign systems ignored, bad values counted
    assert result["sitl"]["counters"]["bad_packets"] > 0


def test_atomic_json_keeps_the_old_file_when_a_write_fails(tmp_path, monkeypatch):
    path = tmp_path / "out.json"
    write_json_atomic(path, {"a": 1})

    def boom(*args):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        write_json_atomic(path, {"a": 2})
    assert json.loads(path.read_text()) == {"a": 1}


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_sigkill_mid_flight_leaves_the_logs_readable(tmp_path):
    port = free_udp_port()
    sitl_log = tmp_path / "sitl.tlog"
    sitl = subprocess.Popen(
        [sys.executable, "sitl/vsqp_sitl.py", "--out", f"udp:127.0.0.1:{port}", "--speedup", "2"]
        + ["--tlog", str(sitl_log), "--report-json", str(tmp_path / "sitl.json")]
        + ["--truth-log", str(tmp_path / "t.csv")],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    comp = subprocess.Popen(
        [sys.executable, "-m", "companion.cli", "--connect", f"udp:127.0.0.1:{port}", "--quiet"]
        + ["--log", str(tmp_path / "log")],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    flight = tmp_path / "log" / "flight.tlog"
    text_log = tmp_path / "log" / "companion.log"
    steps = tmp_path / "log" / "guidance.csv"

    def mid_flight() -> bool:
        landing = text_log.exists() and "landing with" in text_log.read_text()
        guided = steps.exists() and steps.read_text().count("\n") > 3
        return landing and guided and flight.exists() and flight.stat().st_size > 20000

    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not mid_flight():
        time.sleep(0.05)  # polling a condition: the companion is mid-flight
    comp.send_signal(signal.SIGKILL)
    sitl.send_signal(signal.SIGKILL)
    comp.wait(timeout=10)
    sitl.wait(timeout=10)
    for log in (flight, sitl_log):
        reader = mavutil.mavlink_connection(str(log))
        types = set()
        while (m := reader.recv_msg()) is not None:
            types.add(m.get_type())
        assert {"HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED" if log == flight else "LOCAL_POSITION_NED"} <= types
    assert "landing with" in text_log.read_text()  # line-buffered, nothing lost
    for table in (steps, tmp_path / "t.csv"):  # the CSVs too: whole rows only, a header first
        rows = list(csv.reader(table.read_text().splitlines()))
        assert len(rows) > 3 and all(len(r) == len(rows[0]) for r in rows), table


def _cli(*args):
    return subprocess.run([sys.executable, *args], cwd=REPO, capture_output=True, text=True, timeout=120)


def test_bad_files_get_one_clear_error_and_nothing_half_written(tmp_path):
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"PK\x03\x04 not really a zip")
    summary = tmp_path / "summary.json"
    done = _cli("-m", "companion.cli", "--connect", "udp:127.0.0.1:1", "--policy", str(corrupt))
    assert done.returncode == 2 and "corrupt.npz" in done.stderr and "Traceback" not in done.stderr
    assert not summary.exists()

    bad_yaml = tmp_path / "sitl.yaml"
    bad_yaml.write_text("speedup: fast\nshipp: paper\n")
    done = _cli("sitl/vsqp_sitl.py", "--config", str(bad_yaml))
    assert done.returncode == 2 and "sitl.yaml" in done.stderr and "shipp" in done.stderr

    bad_csv = tmp_path / "deck.csv"
    bad_csv.write_text("time_s,heave_m\n0,0.1\n0.1,nan\n")
    out = tmp_path / "eval.json"
    done = _cli("-m", "training.eval_cli", "--guidance", "pid-rel", "--scenario", f"csv:{bad_csv}", "--json", str(out))
    assert done.returncode == 2 and "deck.csv:3" in done.stderr and not out.exists()

    spec = tmp_path / "faults.yaml"
    spec.write_text("up: {loss: 0.1, lag: 3}\n")
    done = _cli("-m", "tools.fault_relay", "--listen", "127.0.0.1:0", "--to", "127.0.0.1:1", "--spec", str(spec))
    assert done.returncode == 2 and "faults.yaml: up: unknown key(s): lag" in done.stderr

    train = tmp_path / "train.yaml"
    train.write_text("env: {observation: deck12-v1}\nppo: [1, 2]\n")
    done = _cli("-m", "training.train", "--config", str(train), "--out", str(tmp_path / "run"))
    assert done.returncode == 2 and "train.yaml: ppo" in done.stderr and not (tmp_path / "run").exists()


def test_unsafe_touchdowns_are_told_apart_blind_descent_or_hold():
    def summary(verdict, vehicle=0.05, ship=0.1):
        return {"at_touchdown": {"vehicle_age_s": vehicle, "ship_age_s": ship, "verdict": verdict}}

    assert not fault_matrix._blind(summary("ok")) and not fault_matrix._in_hold(summary("ok"))
    assert fault_matrix._blind(summary("ok", vehicle=0.8))  # descended on stale vehicle state
    assert fault_matrix._blind(summary("ok", ship=None))
    assert fault_matrix._blind({"at_touchdown": None})  # never saw it coming
    for verdict in ("hold", "abort"):
        assert fault_matrix._in_hold(summary(verdict, vehicle=0.8)) and not fault_matrix._blind(summary(verdict))


def test_a_companion_that_fails_to_start_leaves_its_error_in_the_row():
    """A landing whose companion exits 2 at start-up (here a setting out of range) is a row
    with its last stderr line, not a silent 'none'."""
    cell = fault_matrix.Cell("bad setting", companion=("--latency-lead", "5"))
    row = fault_matrix.run_landing(cell, "pid-rel", 0, 10.0, "paper", 30.0)
    assert row["companion_rc"] == 2 and row["companion_outcome"] == "none"
    assert "latency_lead" in row["companion_error"], row


def _stand_in_landing(monkeypatch, outcome: str, rc: int) -> None:
    """Stand in for a landing's three processes: the SITL's report (a touchdown at 1.56
    m/s in GUIDED where its arguments say ``unsafe``, else 0.2) and the companion's summary
    (``outcome``, no touchdown record, exit status ``rc``), written where their arguments say."""

    class Proc:
        def __init__(self, args, **kwargs):
            if "--report-json" in args:
                impact = 1.56 if "unsafe" in " ".join(args) else 0.2
                report = {"touchdowns": [{"impact_m_s": impact, "offset_m": 0.1, "mode": "GUIDED"}]}
                write_json_atomic(args[args.index("--report-json") + 1], report)

        def terminate(self):
            pass

        def wait(self, timeout=None):
            return 0

    def call(args, **kwargs):
        write_json_atomic(args[args.index("--summary-json") + 1], {"outcome": outcome, "at_touchdown": None})
        return rc

    monkeypatch.setattr(fault_matrix.subprocess, "Popen", Proc)
    monkeypatch.setattr(fault_matrix.subprocess, "call", call)


def test_a_blind_descents_files_are_kept_for_reading(tmp_path, monkeypatch):
    """A landing the matrix counts as a blind descent (an unsafe contact in GUIDED, the
    companion's summary without a touchdown record) leaves its files under ``keep_blind``;
    a safe one leaves nothing. The three processes are stood in for: the SITL's report
    and the companion's summary are written where their arguments say."""

    _stand_in_landing(monkeypatch, "aborted", 1)
    kept = tmp_path / "blind"
    unsafe = fault_matrix.Cell("unsafe", sitl=("--note", "unsafe"))
    row = fault_matrix.run_landing(unsafe, "ppo", 7, 1.0, "paper", 30.0, keep_blind=kept)
    assert row["blind"] and row["unsafe_guided"]
    folder = kept / "unsafe-ppo-7"
    assert json.loads((folder / "summary.json").read_text())["outcome"] == "aborted"
    assert (folder / "sitl.json").exists()
    safe = fault_matrix.run_landing(fault_matrix.Cell("safe"), "ppo", 7, 1.0, "paper", 30.0, keep_blind=kept)
    assert not safe["blind"] and sorted(p.name for p in kept.iterdir()) == ["unsafe-ppo-7"]


def test_a_kept_landing_of_a_policy_file_is_one_folder(tmp_path, monkeypatch):
    """``--guidance ppo:runs/x/file.npz --keep``: the landing's files lie in one folder
    under ``landings/``, not in folders nested after the file's path. The processes are
    stood in for, as above."""

    _stand_in_landing(monkeypatch, "landed", 0)
    kept = tmp_path / "landings"
    fault_matrix.run_landing(fault_matrix.Cell("loss 10%"), "ppo:runs/s/v.npz", 3, 1.0, "paper", 30.0, keep=kept)
    assert [p.name for p in kept.iterdir()] == ["loss_10%-ppo:runs_s_v.npz-3"]
    assert (kept / "loss_10%-ppo:runs_s_v.npz-3" / "sitl.json").exists()
