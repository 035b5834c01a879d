"""SITL real-time factor with a client attached, at several --speedup values.

For each speed-up it starts ``sitl/vsqp_sitl.py`` (100 Hz physics by default) sending to a
loopback pymavlink client that asks for LOCAL_POSITION_NED, HIGHRES_IMU and ATTITUDE at
``--stream-hz`` (20 Hz, what the companion asks for) and answers every 10 Hz state with an
acceleration setpoint, as the companion does. The
real-time factor is simulated seconds (``time_boot_ms``) per wall second over the
measurement window; all configurations run in one invocation, side by side.

    python tools/bench/sitl_speed.py [--speedups 1,10,50,200] [--seconds 3] [--physics-hz 100]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from tests.sitl_harness import ACCEL_ONLY, command, mavlink, running_sitl  # noqa: E402


def measure(speedup: float, seconds: float, physics_hz: float, stream_hz: float) -> tuple[float, int]:
    with running_sitl("--speedup", str(speedup), "--physics-hz", str(physics_hz)) as (_, c):
        for msg_id in (
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
            mavlink.MAVLINK_MSG_ID_HIGHRES_IMU,
            mavlink.MAVLINK_MSG_ID_ATTITUDE,
        ):
            command(c, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / stream_hz)
        t_wall0 = sim0 = None
        last_cmd_ms = -1000
        received = 0
        while True:
            m = c.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=2)
            if m is None:
                break
            received += 1
            now = time.monotonic()
            if t_wall0 is None:
                t_wall0, sim0 = now, m.time_boot_ms
            if m.time_boot_ms - last_cmd_ms >= 100:  # 10 Hz guidance in simulated time
                last_cmd_ms = m.time_boot_ms
                c.mav.set_position_target_local_ned_send(
                    m.time_boot_ms, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, ACCEL_ONLY, 0, 0, 0, 0, 0, 0, 0.0, 0.0, 0.0, 0, 0
                )
            if now - t_wall0 >= seconds:
                return (m.time_boot_ms - sim0) / 1000.0 / (now - t_wall0), received
    return float("nan"), received


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--speedups", default="1,10,50,200")
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--physics-hz", type=float, default=100.0)
    p.add_argument("--stream-hz", type=float, default=20.0, help="rate the client asks for its state streams")
    args = p.parse_args(argv)
    print(
        f"physics {args.physics_hz:g} Hz, client attached ({args.stream_hz:g} Hz streams, 10 Hz setpoints), "
        f"{args.seconds:g} s each"
    )
    print(f"{'--speedup':>10}{'real-time factor':>18}{'of requested':>14}")
    for s in (float(x) for x in args.speedups.split(",")):
        rtf, _ = measure(s, args.seconds, args.physics_hz, args.stream_hz)
        print(f"{s:>10g}{rtf:>18.1f}{rtf / s:>14.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
