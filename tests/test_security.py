"""MAVLink 2 signing end to end: unsigned, wrongly signed and replayed packets are refused."""

import json
import os
import signal
import socket
import subprocess
import sys

import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from tests.conftest import REPO  # noqa: E402
from tests.sitl_harness import free_udp_port, wait_for  # noqa: E402
from vsqp_common.signing import counters, frame_timestamp, harden, passphrase_key  # noqa: E402

mavutil.set_dialect("ardupilotmega")
mavlink = mavutil.mavlink
KEY = passphrase_key("correct horse battery staple")
OTHER = passphrase_key("a different passphrase")


def encoder(key, sysid=1, compid=1, link_id=0):
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = 1_000_000_000
    return mav


def receiver(key=KEY):
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    mav.signing.secret_key = key
    mav.signing.timestamp = 1_000_000_000
    harden(mav)
    return mav


def heartbeat(mav):
    return bytes(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(mav))


def accepted(rx, buf) -> bool:
    msgs = rx.parse_buffer(buf) or []
    return any(m.get_type() == "HEARTBEAT" for m in msgs)


def test_signed_accepted_unsigned_wrong_key_and_replay_refused():
    rx, tx = receiver(), encoder(KEY)
    first = heartbeat(tx)
    assert accepted(rx, first)
    assert not accepted(rx, first)  # the very same packet again: a replay
    assert not accepted(rx, heartbeat(encoder(None)))  # unsigned
    assert not accepted(rx, heartbeat(encoder(OTHER)))  # signed with another key
    assert accepted(rx, heartbeat(tx))  # the genuine stream goes on
    c = counters(rx)
    assert c == {"good_signatures": 2, "bad_signatures": 1, "replays": 1, "unsigned_rejected": 1}


def test_forged_future_timestamp_does_not_lock_out_the_genuine_stream():
    """pymavlink alone records a stream's timestamp before checking the signature: one
    forged packet stamped in the future makes every genuine packet after it a 'replay'."""
    forger = encoder(OTHER)
    forger.signing.timestamp = 2**47  # far in the future
    forged = heartbeat(forger)
    tx = encoder(KEY)
    assert frame_timestamp(forged) > 2**46

    stock = mavlink.MAVLink(None)
    stock.robust_parsing = True
    stock.signing.secret_key = KEY
    stock.signing.timestamp = 1_000_000_000
    stock.parse_buffer(forged)
    assert not accepted(stock, heartbeat(tx))  # the denial of service, in stock pymavlink

    rx, tx = receiver(), encoder(KEY)
    rx.parse_buffer(forged)
    assert accepted(rx, heartbeat(tx))  # hardened: the forgery changed nothing


def test_replay_from_an_old_session_is_refused():
    old = encoder(KEY)
    old.signing.timestamp = 1_000_000_000 - 10 * 60 * 100_000  # ten minutes before our clock
    rx = receiver()
    assert not accepted(rx, heartbeat(old))
    assert counters(rx)["replays"] == 1


@pytest.fixture
def keyfile(tmp_path):
    path = tmp_path / "key.txt"
    path.write_text("correct horse battery staple\n")
    return path


def _sitl(keyfile, port, report, *args):
    return subprocess.Popen(
        [sys.executable, "sitl/vsqp_sitl.py", "--out", f"udp:127.0.0.1:{port}", "--speedup", "5"]
        + ["--signing-key", str(keyfile), "--report-json", str(report), *args],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _client(port, key):
    c = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    if key is not None:
        c.setup_signing(key, sign_outgoing=True)
    return c


def _ack(conn, timeout_s=3.0):
    return wait_for(
        conn, lambda m: m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_DO_SET_MODE, timeout_s
    )


def _set_mode_frame(mav, mode):
    msg = mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode, 0, 0, 0, 0, 0
    )
    return bytes(msg.pack(mav))


@pytest.mark.timeout(120)
def test_signed_sitl_refuses_unsigned_wrong_key_and_replayed_commands(keyfile, tmp_path):
    port, report = free_udp_port(), tmp_path / "sitl.json"
    sitl = _sitl(keyfile, port, report)
    try:
        good = _client(port, KEY)
        assert wait_for(good, lambda m: m.get_type() == "HEARTBEAT", 20) is not None
        frame = _set_mode_frame(good.mav, 5)
        good.write(frame)
        assert _ack(good) is not None  # signed: taken
        good.write(frame)  # the same signed bytes again
        assert _ack(good, 2.0) is None  # replay: refused, no ACK
        for key in (None, OTHER):  # unsigned, then wrongly signed
            good.write(_set_mode_frame(encoder(key, 255, 190), 9))
            assert _ack(good, 2.0) is None
        setpoint = mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0x0C3F, 0, 0, 0, 0, 0, 0, 0, 0, -1, 0, 0
        )
        good.write(bytes(setpoint.pack(encoder(None, 1, 191))))  # an unsigned setpoint
        # A fresh signed command behind it: its ACK proves the SITL has read every datagram
        # before it (one socket, in order), so SIGTERM cannot race the unsigned setpoint.
        good.write(_set_mode_frame(good.mav, 5))
        assert _ack(good) is not None
    finally:
        sitl.send_signal(signal.SIGTERM)
        sitl.wait(timeout=10)
    sign = json.loads(report.read_text())["signing"]
    assert sign["good_signatures"] >= 1 and sign["replays"] >= 1
    assert sign["unsigned_rejected"] >= 2 and sign["bad_signatures"] >= 1
    assert json.loads(report.read_text())["counters"]["setpoints"] == 0


def _companion(port, tmp_path, *args):
    return subprocess.run(
        [sys.executable, "-m", "companion.cli", "--connect", f"udp:127.0.0.1:{port}", "--quiet"]
        + ["--summary-json", str(tmp_path / "summary.json"), "--timeout", "120", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=180,
    )


@pytest.mark.slow
@pytest.mark.timeout(200)
def test_signed_companion_lands_on_a_signed_sitl_and_ignores_an_unsigned_one(keyfile, tmp_path):
    port, report = free_udp_port(), tmp_path / "sitl.json"
    sitl = _sitl(keyfile, port, report, "--wait-for-client")
    try:
        done = _companion(port, tmp_path, "--signing-key", str(keyfile))
    finally:
        sitl.send_signal(signal.SIGTERM)
        sitl.wait(timeout=10)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["outcome"] in ("landed", "crashed"), done.stdout + done.stderr  # it flew the descent
    assert summary["signing"]["good_signatures"] > 100
    assert json.loads(report.read_text())["counters"]["setpoints"] > 50

    # the same companion against an unsigned SITL: no state is taken, the gates time out
    cfg = tmp_path / "companion.yaml"
    cfg.write_text("gate_timeout_s: 3\n")
    port = free_udp_port()
    unsigned = subprocess.Popen(
        [sys.executable, "sitl/vsqp_sitl.py", "--out", f"udp:127.0.0.1:{port}", "--speedup", "5"],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:  # the SITL is up and sending:
            probe.bind(("127.0.0.1", port))  # only then does the 3 s gate timeout start
            probe.settimeout(60)
            probe.recv(512)
        done = _companion(port, tmp_path, "--signing-key", str(keyfile), "--config", str(cfg))
    finally:
        unsigned.terminate()
        unsigned.wait(timeout=10)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert done.returncode != 0 and summary["outcome"] == "aborted"
    assert "start-up gate timed out" in summary["reason"] and "heartbeat" in summary["reason"]
    assert summary["signing"]["unsigned_rejected"] > 10 and summary["signing"]["good_signatures"] == 0
