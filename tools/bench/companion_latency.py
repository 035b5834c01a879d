"""Companion loop latency: state message arrival -> setpoint on the wire, and policy forward time.

A real :class:`companion.link.MavlinkLink` sends to a loopback UDP socket; encoded MAVLink
packets of a vehicle above a heaving pad are decoded by pymavlink and fed to the
companion as the CLI does (``on_message`` then, the tick being due, ``tick``). Timed per
guidance step: from handing the LOCAL_POSITION_NED bytes to the parser until the
setpoint's ``sendto`` returned. Medians and p99 over ``--steps`` ticks, one process.

    python tools/bench/companion_latency.py [--steps 3000] [--policy companion/policies/default.npz]
"""

from __future__ import annotations

import argparse
import math
import os
import socket
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402
import pymap3d  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from companion.app import GUIDED, Companion, CompanionConfig  # noqa: E402
from companion.guidance import PpoGuidance  # noqa: E402
from companion.link import MavlinkLink  # noqa: E402
from companion.policy import SHIPPED_POLICY, load_policy  # noqa: E402
from companion.supervisor import Phase  # noqa: E402

mavlink = mavutil.mavlink
ORIGIN = (51.9, 3.5, 5.0)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--policy", type=Path, default=SHIPPED_POLICY)
    args = p.parse_args(argv)
    policy = load_policy(args.policy)

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setblocking(False)
    link = MavlinkLink(f"udpout:127.0.0.1:{sink.getsockname()[1]}")
    cfg = CompanionConfig(approach_settle_s=0.0)
    watch_s = cfg.dock_watch_s + 1.0
    comp = Companion(cfg, PpoGuidance(policy), link)
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    ship = mavlink.MAVLink(None, srcSystem=17, srcComponent=1)
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True

    def feed(msg, encoder, mono):
        for m in parser.parse_buffer(msg.pack(encoder)) or []:
            comp.on_message(m, mono)

    def world(t):  # over the pad at 10 m while the deck is watched (CompanionConfig.dock_watch_s), then down
        d = t - watch_s
        if d < 0:
            return np.array([0.1, -0.1, -10.0]), np.zeros(3)
        z = -10.0 + 0.5 * d if d < 15 else -2.5
        return np.array([0.1, -0.1, z]), np.array([0.0, 0.0, 0.5 if d < 15 else 0.0])

    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    latencies, t = [], 0.0
    feed(
        mavlink.MAVLink_gps_global_origin_message(int(ORIGIN[0] * 1e7), int(ORIGIN[1] * 1e7), int(ORIGIN[2] * 1e3), 0),
        enc,
        0.0,
    )
    for k in range(args.steps + 50 + int(watch_s / 0.1)):
        t = 0.1 * k
        tb = int(t * 1000)
        pos, vel = world(t)
        feed(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, 3, base, GUIDED, 4, 3), enc, t)
        feed(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SURFACE_BOAT, 0, 0, 0, 4, 3), ship, t)
        heave = 0.7 * math.sin(0.8 * t)
        lat, lon, alt = pymap3d.ned2geodetic(0.0, 0.0, heave, *ORIGIN)
        feed(
            mavlink.MAVLink_global_position_int_message(
                tb, int(lat * 1e7), int(lon * 1e7), int(alt * 1000), 0, 0, 0, int(56 * math.cos(0.8 * t)), 0
            ),
            ship,
            t,
        )
        feed(
            mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_MC, mavlink.MAV_LANDED_STATE_IN_AIR),
            enc,
            t,
        )
        # the 20 Hz streams the companion asks for: an untimed sample half a step earlier
        half = max(int((t - 0.05) * 1000), 0)
        p_half, v_half = world(t - 0.05)
        feed(mavlink.MAVLink_local_position_ned_message(half, *p_half, *v_half), enc, t - 0.05)
        feed(mavlink.MAVLink_attitude_message(half, 0.01, -0.02, 0.0, 0, 0, 0), enc, t - 0.05)
        feed(
            mavlink.MAVLink_highres_imu_message(
                half * 1000, 0.1, 0.0, -9.8, 0, 0, 0, 0, 0, 0, 1000, 0, 0, 20, 0x1FFF, 0
            ),
            enc,
            t - 0.05,
        )
        feed(mavlink.MAVLink_attitude_message(tb, 0.01, -0.02, 0.0, 0, 0, 0), enc, t)
        feed(
            mavlink.MAVLink_highres_imu_message(tb * 1000, 0.1, 0.0, -9.8, 0, 0, 0, 0, 0, 0, 1000, 0, 0, 20, 0x1FFF, 0),
            enc,
            t,
        )
        before = link.sent_setpoints
        t0 = time.perf_counter()
        feed(mavlink.MAVLink_local_position_ned_message(tb, *pos, *vel), enc, t)
        comp.tick(t)
        t1 = time.perf_counter()
        if comp.supervisor.phase == Phase.LANDING and link.sent_setpoints > before and k >= 50:
            latencies.append(t1 - t0)
        try:
            while sink.recv(4096):
                pass
        except BlockingIOError:
            pass
    obs = np.zeros((1, policy.obs_size))
    fwd = []
    for _ in range(5000):
        t0 = time.perf_counter()
        policy.act(obs)
        fwd.append(time.perf_counter() - t0)
    lat_us = np.array(latencies) * 1e6
    print(f"policy {args.policy} ({policy.layout}, {len(policy.weights)} layers)")
    print(f"policy forward:        median {statistics.median(fwd) * 1e6:7.1f} us")
    if lat_us.size:
        print(
            f"message -> setpoint:   median {np.median(lat_us):7.1f} us   p99 {np.percentile(lat_us, 99):7.1f} us"
            f"   ({lat_us.size} guidance steps)"
        )
    else:
        print("no guidance step reached the landing phase")
    link.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
