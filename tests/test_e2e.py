"""End to end: vsqp-companion against the SITL over loopback (each test its own pair)."""

import json
import math
import subprocess
import sys

import pytest

from tests.conftest import REPO
from tests.sitl_harness import command, free_udp_port, mavlink, mavutil, set_mode, wait_for
from tools import obs_replay
from tools.loop_check import check

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


class Flight:
    """A SITL sending to the companion's port and to a test ground station's port."""

    def __init__(self, tmp_path, sitl_args=(), companion_args=(), join_at_beacon_s=None):
        self.port, self.gcs_port = free_udp_port(), free_udp_port()
        self.gcs = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{self.gcs_port}", source_system=255, source_component=190
        )
        self.sitl = subprocess.Popen(
            [
                sys.executable,
                "sitl/vsqp_sitl.py",
                "--out",
                f"udp:127.0.0.1:{self.port}",
                "--out",
                f"udp:127.0.0.1:{self.gcs_port}",
                *sitl_args,
            ],
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        self.summary_path = tmp_path / "summary.json"
        if join_at_beacon_s is not None:  # the companion joins a SITL already running, as it would an autopilot
            beacon = wait_for(
                self.gcs,
                lambda m: (
                    m.get_type() == "GLOBAL_POSITION_INT"
                    and m.get_srcSystem() == 17
                    and m.time_boot_ms >= 1000 * join_at_beacon_s
                ),
                60,
            )
            assert beacon is not None, "the SITL's beacon never reached the joining time"
        self.companion = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "companion.cli",
                "--connect",
                f"udp:127.0.0.1:{self.port}",
                "--quiet",
                "--summary-json",
                str(self.summary_path),
                "--log",
                str(tmp_path / "log"),
                "--timeout",
                "240",
                *companion_args,
            ],
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )

    def wait_text(self, text, timeout_s=120):
        return wait_for(self.gcs, lambda m: m.get_type() == "STATUSTEXT" and text in m.text, timeout_s)

    def finish(self, timeout_s=240):
        out, _ = self.companion.communicate(timeout=timeout_s)
        summary = json.loads(self.summary_path.read_text())
        return self.companion.returncode, summary, out

    def close(self):
        for p in (self.companion, self.sitl):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
        self.gcs.close()


@pytest.fixture
def flight(tmp_path):
    made = []

    def start(sitl_args=(), companion_args=(), **kw):
        f = Flight(tmp_path, sitl_args, companion_args, **kw)
        made.append(f)
        return f

    yield start
    for f in made:
        f.close()


def vehicle_mode_becomes(gcs, mode, timeout_s=10):
    return (
        wait_for(
            gcs,
            lambda m: (
                m.get_type() == "HEARTBEAT"
                and m.get_srcSystem() == 1
                and m.get_srcComponent() == 1
                and m.custom_mode == mode
            ),
            timeout_s,
        )
        is not None
    )


@pytest.mark.parametrize("guidance", ["ppo", "pid-rel", "pid-abs"])
def test_landing_on_the_paper_ship(flight, guidance, tmp_path):
    truth, report = tmp_path / "truth.csv", tmp_path / "sitl.json"
    sitl = ("--speedup", "10", "--ship", "paper", "--seed", "3", "--truth-log", str(truth))
    sitl += ("--report-json", str(report))
    f = flight(sitl, ("--guidance", guidance))
    rc, s, out = f.finish()
    # What the law was given matches the SITL's truth and the commands reached the autopilot
    # (guidance.csv against the truth log). At 10x on a busy machine every wall millisecond of
    # the three processes is 10 ms of vehicle time, so the bounds catch a wrong frame, axis or
    # unit (metres off), not the loop's milliseconds: docs/reliability.md measures those.
    loop = check(tmp_path / "log" / "guidance.csv", truth)
    assert loop["steps"] > 20
    for name in ("rel_pos_n", "rel_pos_d", "rel_vel_d"):
        assert loop["fields"][name]["age_s"] < 0.5 and loop["fields"][name]["rms_at_age"] < 0.3, (name, loop)
    assert loop["command_latency_s"]["found"] >= 0.8 * loop["steps"] and loop["command_latency_s"]["median"] < 0.3
    if guidance == "ppo":  # the companion's estimators replayed from the tlog give the logged commands
        r = obs_replay.replay(tmp_path / "log", truth)
        assert r["steps"] > 20 and max(r["replayed_command_rms"].values()) < 0.05, r
        assert all(math.isfinite(v) for v in r["command_rms"].values())
        assert sum(b["share"] for b in r["pad_velocity_by_fix_age"]) == pytest.approx(1.0, abs=1e-3)
    assert s["outcome"] in ("landed", "crashed"), (s, out)
    assert rc == (0 if s["outcome"] == "landed" else 1)
    # the SITL's land detector refuses a disarm for its first second on the deck, as
    # ArduPilot's and PX4's do: the companion pressed on, asked again and had its word
    assert s["touchdown_confirmed_by"] in ("landed state", "disarm accepted", "disarmed"), s
    # the SITL's ground truth of the first contact (written at each touchdown) agrees with
    # the companion's verdict (it used to be read from a STATUSTEXT on the ground station's
    # socket, which nobody drained during the flight: usually lost, the check skipped)
    contacts = json.loads(report.read_text())["touchdowns"]
    # the first, unless the companion read one it then saw it fly clear of (its touchdown a later one)
    judged = contacts if s["contacts_not_held"] else contacts[:1]
    assert contacts and min(abs(abs(c["impact_m_s"]) - s["v_rel_z"]) for c in judged) < 0.35, (contacts, s)
    assert s["v_rel_z"] is not None and 0 <= s["v_rel_z"] < 5 and s["ttc"] > 2
    assert s["guidance"] == guidance
    assert s["guid_timeout_s"] == pytest.approx(0.3, abs=1e-3)  # set on the autopilot and echoed back
    assert s["guid_timeout_before_s"] == pytest.approx(3.0) and s["guid_timeout_restore"]["confirmed"]  # and put back
    assert s["round_trip_s"] is not None and 0 < s["round_trip_s"] < 5.0  # the SITL answers TIMESYNC


@pytest.mark.parametrize("guidance", ["ppo", "pid-rel"])
def test_landing_on_a_measured_record(flight, usv_record_csv, guidance, tmp_path):
    truth = tmp_path / "truth.csv"
    sitl = ("--speedup", "10", "--ship", f"csv:{usv_record_csv}", "--truth-log", str(truth))
    f = flight(sitl, ("--guidance", guidance))
    rc, s, out = f.finish()
    assert s["outcome"] in ("landed", "crashed"), (s, out)
    if guidance == "ppo":  # the record's deck is calm: the shipped file's descent law flies the first metres
        assert s["descent_law_s"] > 1.0, s
        r = obs_replay.replay(tmp_path / "log", truth)  # and the replay tells its steps from the network's
        assert r["descent_law_steps"] > 10 and max(r["replayed_command_rms"].values()) < 0.05, r
    else:
        assert s["descent_law_s"] is None


def test_joining_a_running_sitl_rejects_no_beacon_fix(flight):
    """Started after the SITL (as against a flying autopilot), the companion's vehicle
    clock runs at the nominal speed-up until its rate is fitted: beacon fixes mapped on it
    then read as seconds-long jumps. They wait for the fitted clock instead."""
    f = flight(("--speedup", "10", "--ship", "paper", "--seed", "4"), ("--guidance", "ppo"), join_at_beacon_s=8.0)
    rc, s, out = f.finish()
    assert s["outcome"] in ("landed", "crashed"), (s, out)
    assert s["messages"]["rejected_ship"] == 0, s["messages"]


def test_landing_on_an_autopilot_without_highres_imu(flight, tmp_path):
    """The SITL as ArduPilot on a board of 1 MB flash (no HIGHRES_IMU, SET_MESSAGE_INTERVAL
    for it denied): the companion asks for SCALED_IMU after IMU_FALLBACK_AFTER_S and lands."""
    f = flight(("--speedup", "10", "--ship", "paper", "--seed", "3", "--no-highres-imu"), ("--guidance", "pid-rel"))
    rc, s, out = f.finish()
    assert s["outcome"] in ("landed", "crashed"), (s, out)
    assert "asking for SCALED_IMU" in (tmp_path / "log" / "companion.log").read_text()


def test_the_process_time_limit_hands_the_vehicle_back(flight):
    """``--timeout`` runs out mid-flight: the companion hands the vehicle back (LOITER) and
    stays until the autopilot's HEARTBEAT shows it, rather than leave it braked in GUIDED."""
    # at 2x a landing takes 15 s and more, the gates 2-5 s: past them, short of a touchdown
    f = flight(("--speedup", "2", "--ship", "paper", "--seed", "3"), ("--guidance", "pid-rel", "--timeout", "9"))
    rc, s, out = f.finish()
    assert s["outcome"] == "aborted" and "no result after 9 s" in s["reason"], (s, out)
    assert s["handback"] is not None, (s, out)  # None: timed out before it was commanding (gates too slow)
    assert s["handback"]["mode"] == "LOITER" and s["handback"]["confirmed"] is True, s["handback"]
    assert s["handback"]["mode_after"] == "LOITER"
    assert s["guid_timeout_restore"]["confirmed"] is True, s["guid_timeout_restore"]  # then GUID_TIMEOUT put back


def test_takeoff_from_the_deck_then_land(flight):
    f = flight(("--speedup", "10", "--ship", "paper", "--start", "deck"), ("--guidance", "pid-rel", "--takeoff"))
    assert f.wait_text("Takeoff to 10.0 m") is not None
    rc, s, out = f.finish()
    assert s["outcome"] in ("landed", "crashed"), (s, out)


def test_pilot_mode_change_mid_descent(flight):
    f = flight(("--speedup", "5", "--ship", "paper"), ("--guidance", "pid-rel"))
    assert f.wait_text("Companion: landing") is not None
    # wait until it is descending (the vehicle's own LOCAL_POSITION_NED), not for a fixed time
    descending = lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.get_srcSystem() == 1 and m.vz > 0.2  # noqa: E731
    assert wait_for(f.gcs, descending, 30) is not None
    set_mode(f.gcs, "LOITER")
    rc, s, out = f.finish()
    assert rc != 0 and s["outcome"] == "aborted" and "GUIDED" in s["reason"]
    # after the mode change the vehicle is the autopilot's: it holds in LOITER
    assert vehicle_mode_becomes(f.gcs, 5)


def test_beacon_loss_mid_descent_holds_then_aborts(flight):
    f = flight(("--speedup", "5", "--ship", "paper"), ("--guidance", "pid-rel"))
    assert f.wait_text("Companion: landing") is not None
    f.gcs.mav.param_set_send(1, 1, b"SIM_BCN_MUTE", 30.0, mavlink.MAV_PARAM_TYPE_REAL32)
    assert f.wait_text("Hold: ship beacon", 30) is not None
    rc, s, out = f.finish()
    assert s["outcome"] == "aborted" and "ship beacon" in s["reason"]
    assert s["safety_events"]["hold"] > 0 and s["safety_events"]["abort"] == 1
    assert vehicle_mode_becomes(f.gcs, 5)  # handed back: LOITER


def test_a_short_beacon_loss_mid_descent_holds_then_lands(flight):
    """A 3 s beacon outage: the companion holds, waits for the deck's history to refill,
    and then lands (the fault matrix's 3 s dropouts all ended in an abort before)."""
    f = flight(("--speedup", "5", "--ship", "paper"), ("--guidance", "pid-rel"))
    assert f.wait_text("Companion: landing") is not None
    f.gcs.mav.param_set_send(1, 1, b"SIM_BCN_MUTE", 3.0, mavlink.MAV_PARAM_TYPE_REAL32)
    assert f.wait_text("Hold: ship beacon", 30) is not None
    assert f.wait_text("Hold: ship beacon back", 30) is not None
    rc, s, out = f.finish()
    assert s["outcome"] in ("landed", "crashed"), (s, out)
    assert s["safety_events"]["hold"] > 0 and s["safety_events"]["abort"] == 0


@pytest.mark.parametrize("who", ["pilot", "engage"])
def test_landing_on_a_px4_autopilot(flight, who):
    """The same companion against the SITL speaking PX4 (``--autopilot px4``): it finds the
    dialect in the HEARTBEAT, streams a hold so that OFFBOARD can be engaged, and the pilot
    (here the test's ground station) or the companion itself (``--engage``) engages it; the
    landing then runs as on Copter, with COM_OF_LOSS_T in place of GUID_TIMEOUT and the
    touchdown confirmed by the autopilot."""
    args = ("--guidance", "ppo", *(("--engage",) if who == "engage" else ()))
    # At 5x, not the other landings' 10x: PX4 leaves OFFBOARD after COM_OF_LOSS_T (0.5 vehicle
    # seconds) without a setpoint, which at 10x is a 50 ms stall of the companion on a busy
    # 2-core machine (it happened under load); Copter's GUID_TIMEOUT only brakes and holds.
    f = flight(("--speedup", "5", "--ship", "paper", "--seed", "3", "--autopilot", "px4"), args)
    if who == "pilot":
        assert f.wait_text("switch to OFFBOARD", 60) is not None
        acks = []
        for _ in range(3):  # as a pilot would, again if PX4 has not seen the stream yet
            acks.append(command(f.gcs, mavlink.MAV_CMD_DO_SET_MODE, *mavutil.px4_map["OFFBOARD"]))
            if acks[-1] is not None and acks[-1].result == mavlink.MAV_RESULT_ACCEPTED:
                break
        assert acks[-1] is not None and acks[-1].result == mavlink.MAV_RESULT_ACCEPTED, [a and a.result for a in acks]
    rc, s, out = f.finish()
    assert s["autopilot"] == "px4" and s["outcome"] in ("landed", "crashed"), (s, out)
    assert s["messages"]["prime_setpoints"] > 0 and s["messages"]["setpoints"] > 20
    assert s["guid_timeout_s"] == pytest.approx(0.5, abs=1e-3)  # COM_OF_LOSS_T at PX4's floor, set and echoed
    restore = s["guid_timeout_restore"]  # put back to PX4's default once the flight was over
    assert (restore["param"], restore["value"], restore["confirmed"]) == ("COM_OF_LOSS_T", 1.0, True), restore
    assert s["touchdown_confirmed_by"] in ("landed state", "disarm accepted", "disarmed"), s
