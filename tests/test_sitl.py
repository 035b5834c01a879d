"""The SITL against a pymavlink client over loopback (each test starts its own SITL)."""

import math
import os
import re
import signal
import socket

import numpy as np
import pytest

from sitl.vehicle import simulate
from tests.sitl_harness import ACCEL_ONLY, command, mavlink, running_sitl, send_accel, set_mode, wait_for

pytestmark = pytest.mark.timeout(120)


def is_(mtype, sysid=1):
    return lambda m: m.get_type() == mtype and m.get_srcSystem() == sysid


def test_heartbeats_from_vehicle_and_ship_beacon():
    with running_sitl("--speedup", "5") as (_, c):
        v = wait_for(c, is_("HEARTBEAT", 1), 5)
        s = wait_for(c, is_("HEARTBEAT", 17), 5)
        assert v.type == mavlink.MAV_TYPE_QUADROTOR and v.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert v.custom_mode == 4 and v.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # GUIDED, armed
        assert s.type == mavlink.MAV_TYPE_SURFACE_BOAT
        pos = wait_for(c, is_("GLOBAL_POSITION_INT", 17), 5)
        assert abs(pos.lat / 1e7 - 51.9) < 0.01


def test_mode_arm_takeoff_from_deck_acknowledged():
    with running_sitl("--start", "deck", "--speedup", "10") as (_, c):
        hb = wait_for(c, is_("HEARTBEAT"), 5)
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert command(c, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5).result == mavlink.MAV_RESULT_FAILED
        assert set_mode(c, "GUIDED").result == mavlink.MAV_RESULT_ACCEPTED
        assert command(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_ACCEPTED
        assert command(c, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5).result == mavlink.MAV_RESULT_ACCEPTED
        up = wait_for(
            c, lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == 1 and m.relative_alt > 4500, 30
        )
        assert up is not None
        state = wait_for(c, is_("EXTENDED_SYS_STATE"), 5)
        assert state.landed_state in (mavlink.MAV_LANDED_STATE_IN_AIR, mavlink.MAV_LANDED_STATE_TAKEOFF)
        # disarm in flight is refused without the force magic
        assert command(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == mavlink.MAV_RESULT_FAILED


def test_arming_refused_in_land_mode():
    with running_sitl("--start", "deck", "--speedup", "5") as (_, c):
        assert set_mode(c, "LAND").result == mavlink.MAV_RESULT_ACCEPTED
        assert command(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_FAILED
        assert wait_for(c, lambda m: m.get_type() == "STATUSTEXT" and "not armable" in m.text, 5)


def collect_velocity(c, seconds_sim, start_ms):
    out = []
    while True:
        m = wait_for(c, is_("LOCAL_POSITION_NED"), 5)
        if m is None:
            break
        if m.time_boot_ms >= start_ms:
            out.append((m.time_boot_ms / 1000.0, m.vx))
        if m.time_boot_ms > start_ms + seconds_sim * 1000:
            break
    return np.array(out)


def test_acceleration_setpoint_gives_the_model_step_response():
    # real time keeps the client's 20 Hz setpoints dense in simulated time
    with running_sitl("--speedup", "1", "--ship", "paper") as (_, c):
        command(c, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20_000)
        first = wait_for(c, is_("LOCAL_POSITION_NED"), 5)
        start_ms = first.time_boot_ms
        samples = []
        import time as _t

        t_end = _t.monotonic() + 2.5
        while _t.monotonic() < t_end:
            send_accel(c, 1.0, 0.0, 0.0)
            m = wait_for(c, is_("LOCAL_POSITION_NED"), 1)
            if m is not None:
                samples.append((m.time_boot_ms / 1000.0, m.vx))
        data = np.array(samples)
        # model: velocity under a unit step from rest (6th order), at 1 ms resolution
        v_model = simulate(6, 0.001, np.ones(4000))[:, 1]
        best = math.inf
        for onset in np.arange(start_ms / 1000.0 - 0.2, start_ms / 1000.0 + 0.5, 0.005):
            k = np.round((data[:, 0] - onset) / 0.001).astype(int)
            pred = np.where(k > 0, v_model[np.clip(k, 0, len(v_model) - 1)], 0.0)
            best = min(best, float(np.max(np.abs(pred - data[:, 1]))))
        assert data[-1, 1] > 1.2  # it accelerated north (ideal 2.0 m/s after 2 s, less the lag)
        assert best < 0.03, best  # the shape is the model's, not a constant


def test_setpoints_ignored_outside_guided():
    with running_sitl("--speedup", "10") as (_, c):
        assert set_mode(c, "LOITER").result == mavlink.MAV_RESULT_ACCEPTED
        for _ in range(40):
            send_accel(c, 2.0, 0.0, 0.0)
            m = wait_for(c, is_("LOCAL_POSITION_NED"), 2)
        assert abs(m.vx) < 0.05
        t = wait_for(c, is_("POSITION_TARGET_LOCAL_NED"), 5)
        assert t.type_mask == 0xFFFF


def test_guided_timeout_brakes_and_holds():
    with running_sitl("--speedup", "10") as (_, c):
        for _ in range(15):
            send_accel(c, 1.5, 0.0, 0.0)
            wait_for(c, is_("LOCAL_POSITION_NED"), 2)
        moving = wait_for(c, is_("LOCAL_POSITION_NED"), 2)
        assert moving.vx > 0.3
        note = wait_for(c, lambda m: m.get_type() == "STATUSTEXT" and "timeout" in m.text, 20)
        assert note is not None
        stopped = wait_for(
            c, lambda m: is_("LOCAL_POSITION_NED")(m) and m.time_boot_ms > moving.time_boot_ms + 12000, 30
        )
        assert abs(stopped.vx) < 0.1


def test_message_interval_honoured():
    with running_sitl("--speedup", "5") as (_, c):
        ack = command(c, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 20_000)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        times = []
        first = wait_for(c, is_("ATTITUDE"), 5).time_boot_ms
        while not times or times[-1] < first + 3000:
            m = wait_for(c, is_("ATTITUDE"), 5)
            if m.time_boot_ms > first + 1000:
                times.append(m.time_boot_ms)
        rate = (len(times) - 1) / ((times[-1] - times[0]) / 1000.0)
        assert rate == pytest.approx(50.0, rel=0.1)
        ack = command(c, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        c.mav.command_long_send(
            1, 1, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 0, mavlink.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0
        )
        reply = wait_for(c, lambda m: m.get_type() == "MESSAGE_INTERVAL", 5)
        assert reply.interval_us == -1
        ack = command(c, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        assert wait_for(c, is_("HOME_POSITION"), 5) is not None


def test_parameters_listed_and_set():
    with running_sitl("--speedup", "20") as (_, c):
        c.mav.param_request_list_send(1, 1)
        names = {}
        while True:
            m = wait_for(c, lambda m: m.get_type() == "PARAM_VALUE", 2)
            if m is None:
                break
            names[m.param_id] = m
            if len(names) == m.param_count:
                break
        assert {"GUID_TIMEOUT", "LAND_SPEED", "SIM_SPEEDUP"} <= set(names)
        assert names["SIM_SPEEDUP"].param_value == pytest.approx(20.0)
        c.mav.param_set_send(1, 1, b"GUID_TIMEOUT", 1.5, mavlink.MAV_PARAM_TYPE_REAL32)
        m = wait_for(c, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "GUID_TIMEOUT", 5)
        assert m.param_value == pytest.approx(1.5)
        c.mav.param_set_send(1, 1, b"GUID_TIMEOUT", float("nan"), mavlink.MAV_PARAM_TYPE_REAL32)
        m = wait_for(c, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "GUID_TIMEOUT", 5)
        assert m.param_value == pytest.approx(1.5)  # refused, old value announced
        c.mav.param_request_read_send(1, 1, b"LAND_SPEED", -1)
        m = wait_for(c, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "LAND_SPEED", 5)
        assert m.param_value == pytest.approx(50.0)


def test_touchdown_reported_with_impact_velocity():
    with running_sitl("--speedup", "20", "--ship", "paper") as (_, c):
        assert set_mode(c, "LAND").result == mavlink.MAV_RESULT_ACCEPTED
        note = wait_for(c, lambda m: m.get_type() == "STATUSTEXT" and ("Touchdown" in m.text or "Crash" in m.text), 60)
        assert note is not None, "no touchdown"
        assert "impact" in note.text and "m/s" in note.text
        impact = float(note.text.split("impact")[1].split("m/s")[0])
        assert 0.0 < impact < 3.0
        state = wait_for(
            c, lambda m: is_("EXTENDED_SYS_STATE")(m) and m.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND, 10
        )
        assert state is not None


def test_malformed_and_foreign_packets_are_ignored():
    with running_sitl("--speedup", "5") as (proc, c):
        rng = np.random.default_rng(0)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        addr = next(iter(c.clients))  # the SITL's address, as the client saw it
        for _ in range(200):
            sock.sendto(rng.bytes(int(rng.integers(1, 300))), addr)
        good = c.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(c.mav)
        sock.sendto(good[: len(good) // 2], addr)  # truncated
        flipped = bytearray(good)
        flipped[6] ^= 0xFF
        sock.sendto(bytes(flipped), addr)  # bad CRC
        c.mav.command_long_send(42, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)  # foreign
        # answered only once the SITL has read the burst before it: the counted setpoints
        # below then meet an empty socket buffer (the burst nearly fills one)
        assert command(c, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION) is not None
        for _ in range(20):
            c.mav.set_position_target_local_ned_send(
                0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, ACCEL_ONLY, 0, 0, 0, 0, 0, 0, float("nan"), 0, float("inf"), 0, 0
            )
            c.mav.set_position_target_local_ned_send(
                0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, ACCEL_ONLY, 0, 0, 0, 0, 0, 0, 1e9, 0, 0, 0, 0
            )
        sock.close()
        hb = wait_for(c, lambda m: is_("HEARTBEAT")(m), 5)
        hb = wait_for(c, lambda m: is_("HEARTBEAT")(m), 5)
        assert hb is not None and proc.poll() is None
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # the foreign disarm did nothing
        m = wait_for(c, is_("LOCAL_POSITION_NED"), 5)
        assert abs(m.vx) < 0.05  # the NaN and absurd setpoints were rejected
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=10)
        assert proc.returncode == 0 and "stopped" in out
        counts = out.split("stopped at")[1]
        assert "'bad_packets'" in counts and "'rejected_setpoints': 40" in counts


def test_bad_options_give_a_clear_error(tmp_path):
    import subprocess
    import sys

    from tests.conftest import REPO

    cfg = tmp_path / "sitl.yaml"
    cfg.write_text("speedup: 2\nshipp: paper\n")
    r = subprocess.run(
        [sys.executable, "sitl/vsqp_sitl.py", "--config", str(cfg)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and "shipp" in r.stderr
    r = subprocess.run(
        [sys.executable, "sitl/vsqp_sitl.py", "--physics-hz", "95"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and "multiple of the 10 Hz" in r.stderr
    assert os.path.exists(REPO / "sitl" / "vsqp_sitl.py")


def test_master_listen_endpoint_and_tlog(tmp_path):
    import subprocess
    import sys

    from pymavlink import mavutil

    from tests.conftest import REPO
    from tests.sitl_harness import free_udp_port

    port = free_udp_port()
    tlog = tmp_path / "sitl.tlog"
    proc = subprocess.Popen(
        [
            sys.executable,
            "sitl/vsqp_sitl.py",
            "--master",
            f"udpin:127.0.0.1:{port}",
            "--speedup",
            "5",
            "--tlog",
            str(tlog),
        ],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
    )
    client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255)
    try:
        hb = None
        for _ in range(50):  # a listening SITL answers once it has heard from the client
            client.mav.heartbeat_send(6, 8, 0, 0, 0)
            hb = wait_for(client, is_("HEARTBEAT"), 0.5)
            if hb is not None:
                break
        assert hb is not None
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        client.close()
    log = mavutil.mavlink_connection(str(tlog))
    types = set()
    while (m := log.recv_match()) is not None:
        types.add(m.get_type())
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"} <= types


def test_signed_link_accepts_signed_and_ignores_unsigned(tmp_path):
    from tests.sitl_harness import free_udp_port

    keyfile = tmp_path / "key.txt"
    keyfile.write_text("correct horse battery staple\n")
    import hashlib

    key = hashlib.sha256(b"correct horse battery staple").digest()
    port = free_udp_port()
    with running_sitl("--speedup", "5", "--signing-key", str(keyfile), port=port, key=key) as (_, c):
        assert set_mode(c, "LOITER").result == mavlink.MAV_RESULT_ACCEPTED  # signed command taken
    port = free_udp_port()
    with running_sitl("--speedup", "5", "--signing-key", str(keyfile), port=port, key=None) as (_, c):
        # unsigned client: it can read the signed stream, but its command is refused (no ACK)
        assert (
            command(c, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 5, timeout_s=3) is None
        )


def test_set_mode_message_changes_mode():
    with running_sitl("--speedup", "5") as (_, c):
        c.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 9)  # LAND, by the SET_MODE message
        hb = wait_for(c, lambda m: is_("HEARTBEAT")(m) and m.custom_mode == 9, 10)
        assert hb is not None
        state = wait_for(c, lambda m: is_("EXTENDED_SYS_STATE")(m) and m.landed_state == 4, 5)  # LANDING
        assert state is not None


def test_the_px4_dialect_speaks_px4_modes_and_engages_offboard_only_on_a_stream():
    """``--autopilot px4``: the HEARTBEAT names PX4 with its mode encoding, OFFBOARD is
    refused (temporarily) without setpoints arriving and engaged with them, and COM_OF_LOSS_T
    is the setpoint timeout."""
    from pymavlink import mavutil

    with running_sitl("--speedup", "5", "--autopilot", "px4") as (_, c):
        hb = wait_for(c, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1, 10)
        assert hb is not None and hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
        assert mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode) == "LOITER"
        offboard = mavutil.px4_map["OFFBOARD"]
        refused = command(c, mavlink.MAV_CMD_DO_SET_MODE, *offboard)
        assert refused is not None and refused.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        for _ in range(15):  # PX4 wants a second of it
            send_accel(c, 0.0, 0.0, 0.0)
            wait_for(c, lambda m: m.get_type() == "HEARTBEAT", 0.05)
        accepted = command(c, mavlink.MAV_CMD_DO_SET_MODE, *offboard)
        assert accepted is not None and accepted.result == mavlink.MAV_RESULT_ACCEPTED
        c.mav.param_request_read_send(1, 1, b"COM_OF_LOSS_T", -1)
        value = wait_for(c, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "COM_OF_LOSS_T", 5)
        assert value is not None and value.param_value == pytest.approx(1.0)


def test_stalls_are_counted_once_each_with_their_worst_lag():
    from sitl.vsqp_sitl import StallCounter

    c = StallCounter()
    for behind in (0.0, 0.01, StallCounter.STALL_S / 2):  # late, but on time within the allowance
        c.update(behind)
    assert c.stalls == 0 and c.total_s() == 0.0
    for behind in (0.2, 0.3, 0.1, 0.0, 0.08, 0.0):  # a stall of 0.3 s at worst, then one of 0.08
        c.update(behind)
    assert c.stalls == 2 and c.total_s() == pytest.approx(0.38)


def test_the_report_at_a_touchdown_does_not_wait_on_the_disk(tmp_path, monkeypatch):
    """Rewritten at each touchdown inside the physics loop, the report skips the fsync (one
    took 1.3 s under disk load: a stall the 10x loop made up flat out, which the companion
    read as 2.4 s of silence and aborted on); the one at the close is durable."""
    import json

    import vsqp_common.files
    from sitl.autopilot import Touchdown
    from sitl.vsqp_sitl import Sitl, SitlConfig
    from tests.sitl_harness import free_udp_port

    synced = []
    monkeypatch.setattr(vsqp_common.files.os, "fsync", lambda fd: synced.append(fd))
    report = tmp_path / "sitl.json"
    sim = Sitl(SitlConfig(out=(f"udp:127.0.0.1:{free_udp_port()}",), report_json=str(report)))
    step = sim.ap.step

    def step_to_a_touchdown(dt_s):
        step(dt_s)
        sim.ap.touchdowns.append(Touchdown(sim.t_s, 0.2, 0.3, 0.01, False, True, "GUIDED"))

    monkeypatch.setattr(sim.ap, "step", step_to_a_touchdown)
    sim.tick()
    assert [td["impact_m_s"] for td in json.loads(report.read_text())["touchdowns"]] == [0.2]
    assert synced == []  # written whole, not synced
    sim.close()
    assert len(synced) == 1


@pytest.mark.slow
def test_a_stalled_sitl_counts_the_stall():
    """SIGSTOP the SITL (10x) for 0.6 s: the stall is in its counters (and so in the fault
    matrix's landings, which say whether a landing flew on a SITL that kept its pace)."""
    import time

    with running_sitl("--speedup", "10") as (proc, c):
        assert wait_for(c, is_("LOCAL_POSITION_NED"), 5) is not None
        proc.send_signal(signal.SIGSTOP)
        time.sleep(0.6)  # the stall itself (not a wait on a condition)
        proc.send_signal(signal.SIGCONT)
        assert wait_for(c, is_("LOCAL_POSITION_NED"), 5) is not None
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=10)
        stalls = re.search(r"stalls (\d+) \(([0-9.]+) s\)", out.split("stopped at")[1])
        assert stalls is not None and int(stalls.group(1)) >= 1 and float(stalls.group(2)) >= 0.5, out


def test_free_ports_are_below_the_ephemeral_range_and_never_handed_out_twice():
    """A port the kernel picks (bind to 0) comes from the ephemeral range, where a socket
    that sends without binding can take it before the process it was meant for binds it."""
    from tools.demo import free_port

    low, high = (int(x) for x in open("/proc/sys/net/ipv4/ip_local_port_range").read().split())
    ports = [free_port() for _ in range(30)]
    assert len(set(ports)) == len(ports) and all(p < low or p > high for p in ports)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", ports[-1]))  # free for UDP and TCP when handed out
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", ports[-1]))


def test_a_build_without_highres_imu_denies_it_and_streams_scaled_imu_on_request():
    with running_sitl("--speedup", "5", "--no-highres-imu") as (_, c):
        hires = command(c, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, 50_000)
        assert hires is not None and hires.result == mavlink.MAV_RESULT_DENIED
        scaled = command(c, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_SCALED_IMU, 50_000)
        assert scaled is not None and scaled.result == mavlink.MAV_RESULT_ACCEPTED
        m = wait_for(c, is_("SCALED_IMU"), 5)
        assert m is not None and abs(m.zacc + 1000) < 100  # hovering: -1 g on the body z axis, in milli-g
        assert wait_for(c, is_("HIGHRES_IMU"), 1.0) is None


def test_a_beacon_offset_puts_the_reported_pad_below_the_deck():
    """``--beacon-offset-d`` (a survey or lever-arm error): the beacon's fix is the pad's
    position that far down, the vehicle's state and the touchdown physics untouched; more
    than 1 m is refused."""
    from sitl.vsqp_sitl import Sitl, SitlConfig, SitlConfigError
    from tests.sitl_harness import free_udp_port

    def fix(offset_m):
        sim = Sitl(SitlConfig(out=(f"udp:127.0.0.1:{free_udp_port()}",), beacon_offset_d_m=offset_m))
        try:
            return sim.ship_message("GLOBAL_POSITION_INT"), sim.vehicle_message("LOCAL_POSITION_NED")
        finally:
            sim.close()

    (ship0, veh0), (ship3, veh3) = fix(0.0), fix(0.03)
    assert ship0.relative_alt - ship3.relative_alt == 30 and ship0.alt - ship3.alt == pytest.approx(30, abs=1)
    assert (ship3.lat, ship3.lon, ship3.vz) == (ship0.lat, ship0.lon, ship0.vz)
    assert (veh3.x, veh3.y, veh3.z) == (veh0.x, veh0.y, veh0.z)
    with pytest.raises(SitlConfigError, match="beacon-offset-d"):
        SitlConfig(out=("udp:127.0.0.1:1",), beacon_offset_d_m=1.5)
