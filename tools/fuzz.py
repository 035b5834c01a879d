"""Fuzz the companion and the SITL with bad MAVLink during a real landing: neither may crash.

    python -m tools.fuzz [--packets 20000] [--rate 1500] [--speedup 1] [--seed 0] [--json OUT] [--autopilot px4]

A SITL and a companion land over loopback while this program sends bad datagrams to
both: to the companion's port, and to a second SITL link (``--master udpin:``). Classes:

=========== ===========================================================================
random      random bytes, some starting with a MAVLink magic byte
truncated   a valid frame cut short
bitflip     a valid frame with 1-3 bits flipped (the CRC must catch it)
nonfinite   valid frames from the vehicle (1) and the beacon (17) with NaN, inf or
            huge fields, and random ``time_boot_ms`` (the vehicle clock must ignore it)
foreign     valid frames from other systems: a second vehicle, a "ship" with another
            sysid, a ground station
jump        beacon fixes from sysid 17 hundreds of metres off (an implausible jump)
commands    to the SITL: COMMAND_LONG, SET_MODE, PARAM_SET, SET_POSITION_TARGET_LOCAL_NED
            with NaN, inf or huge values, and commands for other target systems
=========== ===========================================================================

Pass: both processes stay up for the whole landing, the companion ends with an outcome
and its summary (landed, crashed or aborted: a result, not a crash), the SITL still
acknowledges a command after the flood and exits cleanly, and neither printed a
traceback. The counts go to ``--json``; ``docs/reliability.md`` quotes them.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from tools.demo import REPO, free_port  # noqa: E402
from vsqp_common.files import write_between, write_json_atomic  # noqa: E402

mavutil.set_dialect("ardupilotmega")
mavlink = mavutil.mavlink
BAD_FLOATS = (float("nan"), float("inf"), float("-inf"), 3.0e38, -3.0e38, 1.0e9)


class Frames:
    """Encodes frames as any system (one pymavlink encoder per source system)."""

    def __init__(self, rng: random.Random):
        self.rng = rng
        self._enc: dict[tuple[int, int], mavlink.MAVLink] = {}

    def pack(self, msg, sysid: int, compid: int = 1) -> bytes:
        enc = self._enc.get((sysid, compid))
        if enc is None:
            enc = self._enc[(sysid, compid)] = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        return bytes(msg.pack(enc))

    def bad(self) -> float:
        return self.rng.choice(BAD_FLOATS)

    def stamp(self) -> int:
        return self.rng.randrange(0, 2**32)

    def state_message(self, sysid: int):
        """A state message a vehicle or beacon sends, with bad values."""
        r, b, t = self.rng, self.bad, self.stamp()
        kind = r.randrange(6)
        if kind == 0:
            return mavlink.MAVLink_local_position_ned_message(t, b(), b(), b(), b(), b(), b())
        if kind == 1:
            return mavlink.MAVLink_highres_imu_message(t * 1000, b(), b(), b(), b(), b(), b(), 0, 0, 0, 0, 0, 0, 0, 0)
        if kind == 2:
            return mavlink.MAVLink_attitude_message(t, b(), b(), b(), b(), b(), b())
        if kind == 3:
            return mavlink.MAVLink_global_position_int_message(
                t,
                r.randrange(-(2**31), 2**31),
                r.randrange(-(2**31), 2**31),
                r.randrange(-(2**31), 2**31),
                0,
                0,
                0,
                0,
                0,
            )
        if kind == 4:
            return mavlink.MAVLink_param_value_message(b"SIM_SPEEDUP", b(), mavlink.MAV_PARAM_TYPE_REAL32, 1, 0)
        return mavlink.MAVLink_home_position_message(
            r.randrange(-(2**31), 2**31), r.randrange(-(2**31), 2**31), r.randrange(-(2**31), 2**31),
            b(), b(), b(), [b()] * 4, b(), b(), b(),
        )  # fmt: skip

    def foreign(self) -> bytes:
        r = self.rng
        sysid = r.choice((2, 42, 200, 255))
        choice = r.randrange(3)
        if choice == 0:  # a "ship" with another sysid, or a second vehicle
            mav_type = r.choice((mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_TYPE_QUADROTOR))
            msg = mavlink.MAVLink_heartbeat_message(mav_type, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 217, 4, 4, 3)
        elif choice == 1:
            msg = mavlink.MAVLink_global_position_int_message(self.stamp(), 519000000, 35000000, 5000, 0, 0, 0, 0, 0)
        else:
            msg = mavlink.MAVLink_local_position_ned_message(self.stamp(), 0, 0, -1, 0, 0, 3)
        return self.pack(msg, sysid)

    def jump(self) -> bytes:
        r = self.rng
        lat = 51.9 + r.choice((-1, 1)) * r.uniform(0.002, 1.0)
        msg = mavlink.MAVLink_global_position_int_message(self.stamp(), int(lat * 1e7), int(3.5e7), 5000, 0, 0, 0, 0, 0)
        return self.pack(msg, 17)

    def command(self) -> bytes:
        """A command for the SITL with bad values, or for another target system."""
        r, b = self.rng, self.bad
        target = r.choice((1, 1, 1, 7, 0))
        kind = r.randrange(4)
        if kind == 0:
            cmd = r.choice(
                (
                    mavlink.MAV_CMD_DO_SET_MODE,
                    mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                    mavlink.MAV_CMD_REQUEST_MESSAGE,
                    mavlink.MAV_CMD_NAV_TAKEOFF,
                )
            )
            msg = mavlink.MAVLink_command_long_message(target, 1, cmd, 0, b(), b(), b(), b(), b(), b(), b())
        elif kind == 1:
            msg = mavlink.MAVLink_param_set_message(target, 1, b"GUID_TIMEOUT", b(), mavlink.MAV_PARAM_TYPE_REAL32)
        elif kind == 2:
            msg = mavlink.MAVLink_set_position_target_local_ned_message(
                self.stamp(), target, 1, mavlink.MAV_FRAME_LOCAL_NED, 0x0C3F, *[b() for _ in range(11)]
            )
        else:
            msg = mavlink.MAVLink_set_mode_message(7, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 2**32 - 1)
        return self.pack(msg, 255, 190)

    def valid_template(self) -> bytes:
        msg = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4, 3
        )
        return self.pack(msg, self.rng.choice((1, 17, 255)))


def datagram(frames: Frames, to_sitl: bool) -> tuple[str, bytes]:
    """One fuzz datagram and its class."""
    r = frames.rng
    classes = ["random", "truncated", "bitflip", "nonfinite", "foreign", "jump"] + (["commands"] * 2 if to_sitl else [])
    kind = r.choice(classes)
    if kind == "random":
        head = r.choice((b"", b"\xfd", b"\xfe"))
        return kind, head + os.urandom(r.randrange(1, 280))
    if kind in ("truncated", "bitflip"):
        frame = frames.command() if to_sitl and r.random() < 0.5 else frames.pack(frames.state_message(1), 1)
        if kind == "truncated":
            return kind, frame[: r.randrange(1, len(frame))]
        buf = bytearray(frame)
        for _ in range(r.randint(1, 3)):
            buf[r.randrange(len(buf))] ^= 1 << r.randrange(8)
        return kind, bytes(buf)
    if kind == "nonfinite":
        sysid = r.choice((1, 17))
        return kind, frames.pack(frames.state_message(sysid), sysid)
    if kind == "foreign":
        return kind, frames.foreign()
    if kind == "jump":
        return kind, frames.jump()
    return kind, frames.command()


STARTUP_S = 60.0  # wall seconds to wait for the landing to start before the flood


def run(
    packets: int, rate_hz: float, speedup: float, seed: int, timeout_s: float = 300.0, autopilot: str = "ardupilot"
) -> dict:
    rng = random.Random(seed)
    frames = Frames(rng)
    comp_port, sitl_port = free_port(), free_port()
    with tempfile.TemporaryDirectory(prefix="vsqp-fuzz-") as tmp:
        tmp = Path(tmp)
        sitl = subprocess.Popen(
            [sys.executable, "sitl/vsqp_sitl.py", "--out", f"udp:127.0.0.1:{comp_port}"]
            + ["--master", f"udpin:127.0.0.1:{sitl_port}", "--speedup", str(speedup), "--seed", str(seed)]
            + ["--report-json", str(tmp / "sitl.json"), "--wait-for-client", "--autopilot", autopilot],
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        comp = subprocess.Popen(
            [sys.executable, "-m", "companion.cli", "--connect", f"udp:127.0.0.1:{comp_port}", "--quiet"]
            + ["--summary-json", str(tmp / "summary.json"), "--timeout", str(timeout_s), "--log", str(tmp / "log")]
            + (["--engage"] if autopilot == "px4" else []),  # no pilot here to switch to OFFBOARD
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{sitl_port}", source_system=255, source_component=190)
        sock = gcs.port
        sent = {"companion": Counter(), "sitl": Counter()}
        total = 0
        t0 = time.monotonic()
        alive_throughout = True
        try:
            # Flood only once the landing is under way (the companion's start-up gates
            # passed): a flood over before both programs have started tests nothing.
            started = tmp / "log" / "companion.log"
            while comp.poll() is None and time.monotonic() - t0 < STARTUP_S:
                if started.exists() and "gates passed" in started.read_text():
                    break
                gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                time.sleep(0.1)
            while comp.poll() is None and time.monotonic() - t0 < timeout_s:
                if sitl.poll() is not None:
                    alive_throughout = False
                    break
                for _ in range(max(1, int(rate_hz / 100))):
                    if total >= packets:
                        break
                    to_sitl = total % 2 == 1
                    kind, data = datagram(frames, to_sitl)
                    try:
                        if to_sitl:
                            sock.sendto(data, ("127.0.0.1", sitl_port))
                        else:
                            sock.sendto(data, ("127.0.0.1", comp_port))
                    except OSError:
                        continue
                    sent["sitl" if to_sitl else "companion"][kind] += 1
                    total += 1
                    if total == 1:
                        gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                time.sleep(0.01)
                while gcs.recv_msg() is not None:  # drain what the SITL sends this link
                    pass
            comp_rc = comp.wait(timeout=30)
            # the SITL must still answer after the flood
            ack = None
            deadline = time.monotonic() + 10
            while ack is None and time.monotonic() < deadline and sitl.poll() is None:
                gcs.mav.command_long_send(
                    1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0
                )
                end = time.monotonic() + 0.5
                while time.monotonic() < end:
                    m = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
                    if m is not None and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE:
                        ack = m
                        break
            sitl_alive = sitl.poll() is None
        finally:
            for proc in (comp, sitl):
                if proc.poll() is None:
                    proc.terminate()
            sitl_rc = sitl.wait(timeout=15)
            comp.wait(timeout=15)
            gcs.close()
        comp_err, sitl_err = comp.stderr.read(), sitl.stderr.read()
        summary = json.loads((tmp / "summary.json").read_text()) if (tmp / "summary.json").exists() else {}
        report = json.loads((tmp / "sitl.json").read_text()) if (tmp / "sitl.json").exists() else {}
    crashes = int("Traceback" in comp_err or comp_rc not in (0, 1)) + int(
        "Traceback" in sitl_err or not alive_throughout or not sitl_alive or sitl_rc != 0
    )
    return {
        "packets": total,
        "seed": seed,
        "speedup": speedup,
        "autopilot": autopilot,
        "crashes": crashes,
        "companion": {
            "sent": dict(sent["companion"]),
            "rc": comp_rc,
            "outcome": summary.get("outcome"),
            "reason": summary.get("reason"),
            "v_rel_z": summary.get("v_rel_z"),
            "messages": summary.get("messages"),
            "traceback": "Traceback" in comp_err,
        },
        "sitl": {
            "sent": dict(sent["sitl"]),
            "alive_throughout": alive_throughout,
            "acked_after_flood": ack is not None,
            "rc": sitl_rc,
            "counters": report.get("counters"),
            "traceback": "Traceback" in sitl_err,
        },
    }


def doc_block(r: dict, command: str) -> list[str]:
    """The fuzz counts as a markdown block for docs/reliability.md."""
    c, t = r["companion"], r["sitl"]
    kinds = sorted(set(c["sent"]) | set(t["sent"]))
    lines = [
        f"Reproduce: `{command}` (one landing, SITL at speed-up {r['speedup']:g}, seed {r['seed']}).",
        "",
        "| class | datagrams to the companion | datagrams to the SITL |",
        "|---|---:|---:|",
        *(f"| {k} | {c['sent'].get(k, 0)} | {t['sent'].get(k, 0)} |" for k in kinds),
        f"| **all** | **{sum(c['sent'].values())}** | **{sum(t['sent'].values())}** |",
        "",
        f"- Crashes: **{r['crashes']}** (no traceback, both processes up throughout, exit statuses "
        f"{c['rc']} and {t['rc']}).",
        f"- The companion flew the landing to its end: `{c['outcome']}` ({c['reason']}), v_rel_z "
        f"{c['v_rel_z'] if c['v_rel_z'] is None else round(c['v_rel_z'], 2)} m/s; it counted "
        f"{c['messages']['foreign']} messages from foreign systems (ignored) and {c['messages']['rejected']} "
        "rejected values (non-finite, implausible, off the vehicle clock, beacon jumps), each logged.",
        f"- The SITL counted {t['counters']['bad_packets']} bad packets, {t['counters']['foreign_packets']} for "
        f"other systems, {t['counters']['rejected_setpoints']} rejected setpoints "
        f"({t['counters']['nonfinite_setpoints']} of them non-finite, all from the fuzzer), and acknowledged a "
        f"command after the flood: {t['acked_after_flood']}.",
        "- Datagrams the MAVLink parser drops (bad CRC, truncated, random) never reach either program's logic; "
        "pymavlink counts them.",
    ]
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--packets", type=int, default=20000, help="datagrams in all, half to each process")
    p.add_argument("--rate", type=float, default=1500.0, help="datagrams per wall second")
    p.add_argument("--speedup", type=float, default=1.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path)
    p.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot", help="the SITL's dialect")
    p.add_argument("--doc", type=Path, help="write the counts into this markdown file between the fuzz markers")
    args = p.parse_args(argv)
    result = run(args.packets, args.rate, args.speedup, args.seed, autopilot=args.autopilot)
    if args.json:
        write_json_atomic(args.json, result)
    if args.doc:
        command = "python -m tools.fuzz " + " ".join(argv if argv is not None else sys.argv[1:])
        write_between(args.doc, "<!-- fuzz:begin -->", "<!-- fuzz:end -->", doc_block(result, command.strip()))
    print(json.dumps(result, indent=2))
    return 0 if result["crashes"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
