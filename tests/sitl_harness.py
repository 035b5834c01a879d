"""Start a SITL process on loopback and talk to it with pymavlink (test helper)."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from tests.conftest import REPO  # noqa: E402
from tools.demo import free_port  # noqa: E402

mavutil.set_dialect("ardupilotmega")
mavlink = mavutil.mavlink


free_udp_port = free_port


@contextlib.contextmanager
def running_sitl(
    *args: str, port: int | None = None, client_sysid: int = 255, client_compid: int = 190, key: bytes | None = None
) -> Iterator[tuple[subprocess.Popen, mavutil.mavfile]]:
    """A SITL sending to a fresh loopback port, and a pymavlink client listening there."""
    port = port or free_udp_port()
    client = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=client_sysid, source_component=client_compid
    )
    if key is not None:
        client.setup_signing(key, sign_outgoing=True)
    proc = subprocess.Popen(
        [sys.executable, "sitl/vsqp_sitl.py", "--out", f"udp:127.0.0.1:{port}", *args],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        if wait_for(client, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1, 20.0) is None:
            proc.kill()
            raise RuntimeError(f"no heartbeat from the SITL: {proc.communicate()[0]}")
        yield proc, client
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        client.close()


def wait_for(client, predicate: Callable, timeout_s: float):
    """The first message for which ``predicate`` holds, or None after ``timeout_s`` (wall)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = client.recv_match(blocking=True, timeout=0.2)
        if msg is not None and msg.get_type() != "BAD_DATA" and predicate(msg):
            return msg
    return None


def command(client, cmd: int, *params: float, timeout_s: float = 5.0):
    p = list(params) + [0.0] * (7 - len(params))
    client.mav.command_long_send(1, 1, cmd, 0, *p)
    return wait_for(client, lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd, timeout_s)


def set_mode(client, name: str):
    return command(
        client,
        mavlink.MAV_CMD_DO_SET_MODE,
        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        mavutil.mode_mapping_acm_inv()[name]
        if hasattr(mavutil, "mode_mapping_acm_inv")
        else {v: k for k, v in mavutil.mode_mapping_acm.items()}[name],
    )


from companion.link import ACCEL_ONLY_MASK as ACCEL_ONLY  # noqa: E402  (the companion's named-bit mask)


def send_accel(client, a_n: float, a_e: float, a_d: float, time_boot_ms: int = 0) -> None:
    client.mav.set_position_target_local_ned_send(
        time_boot_ms, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, ACCEL_ONLY, 0, 0, 0, 0, 0, 0, a_n, a_e, a_d, 0, 0
    )
