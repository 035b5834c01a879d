"""The pymavlink side of the companion: connect, identify, request streams, send.

Thin by design: :class:`MavlinkLink` implements :class:`companion.app.Outbox` on a
pymavlink connection (any connection string: ``udp:`` listens, ``udpout:``, ``tcp:``,
serial), with the companion identity of DESIGN.md (the vehicle's sysid, compid 191,
MAV_TYPE_ONBOARD_CONTROLLER) and MAVLink 2 signing when a key is given.
"""

from __future__ import annotations

import os
import select
import struct
import time
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from vsqp_common.signing import harden  # noqa: E402

mavutil.set_dialect("ardupilotmega")
mavlink = mavutil.mavlink

COMPANION_COMPID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
_IGNORE_POS_YAW = (
    mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)
ACCEL_ONLY_MASK = (
    _IGNORE_POS_YAW
    | mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
VELOCITY_ONLY_MASK = (
    _IGNORE_POS_YAW
    | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)


class LinkError(OSError):
    """The connection could not be opened."""


class MavlinkLink:
    def __init__(
        self,
        url: str,
        vehicle_sysid: int = 1,
        vehicle_compid: int = 1,
        key: bytes | None = None,
        tlog: str | None = None,
    ):
        try:
            self.conn = mavutil.mavlink_connection(
                url, source_system=vehicle_sysid, source_component=COMPANION_COMPID, robust_parsing=True
            )
        except OSError as exc:
            raise LinkError(f"cannot open {url!r}: {exc}") from None
        self.target = (vehicle_sysid, vehicle_compid)
        self.tlog = open(tlog, "ab") if tlog else None  # noqa: SIM115 (closed in close())
        if key is not None:
            # outgoing signed; incoming unsigned, wrongly signed or replayed packets refused
            self.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None)
            harden(self.conn.mav)
        self.sent_setpoints = 0

    def fileno(self) -> int | None:
        port = getattr(self.conn, "port", None)
        try:
            return port.fileno() if port is not None else None
        except (OSError, ValueError):
            return None

    def wait(self, timeout_s: float) -> None:
        fd = self.fileno()
        if fd is None:
            time.sleep(max(timeout_s, 0.0))
            return
        try:
            select.select([fd], [], [], max(timeout_s, 0.0))
        except (OSError, ValueError):
            pass

    def poll(self) -> list[tuple[Any, float]]:
        """The messages waiting, each with the monotonic time it was read: the instant its
        tlog record is stamped with too, so a replay of the tlog feeds each message when the
        live run did (stamped after a batch, a busy machine's batch of 50 spread them)."""
        out = []
        for _ in range(500):
            try:
                msg = self.conn.recv_msg()
            except (OSError, mavlink.MAVError, struct.error, ValueError, IndexError):
                continue
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA":
                continue
            out.append((msg, time.monotonic()))
            self._log(msg.get_msgbuf())  # stamped now too
        return out

    def _send(self, msg) -> None:
        try:
            self.conn.mav.send(msg)
        except OSError:
            return
        self._log(msg.get_msgbuf())

    def _log(self, buf) -> None:
        if self.tlog is not None and buf:
            self.tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + bytes(buf))
            self.tlog.flush()

    # --- Outbox ---------------------------------------------------------------------

    def setpoint(self, accel_ned_m_s2: np.ndarray, time_boot_ms: int) -> None:
        """An acceleration-only target (the guidance law's output)."""
        self._target(ACCEL_ONLY_MASK, (0.0, 0.0, 0.0), accel_ned_m_s2, time_boot_ms)

    def velocity(self, vel_ned_m_s: np.ndarray, time_boot_ms: int) -> None:
        """A velocity-only target (holds: the autopilot's velocity loop flies it)."""
        self._target(VELOCITY_ONLY_MASK, vel_ned_m_s, (0.0, 0.0, 0.0), time_boot_ms)

    def _target(self, mask: int, vel, acc, time_boot_ms: int) -> None:
        v, a = [float(x) for x in vel], [float(x) for x in acc]
        self._send(
            mavlink.MAVLink_set_position_target_local_ned_message(
                time_boot_ms & 0xFFFFFFFF,
                *self.target,
                mavlink.MAV_FRAME_LOCAL_NED,
                mask,
                0,
                0,
                0,
                *v,
                *a,
                0,
                0,
            )
        )
        self.sent_setpoints += 1

    def command(self, command: int, *params: float) -> None:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self._send(mavlink.MAVLink_command_long_message(*self.target, command, 0, *p))

    def param_set(self, name: str, value: float) -> None:
        self._send(
            mavlink.MAVLink_param_set_message(*self.target, name.encode(), float(value), mavlink.MAV_PARAM_TYPE_REAL32)
        )

    def param_read(self, name: str) -> None:
        """PARAM_REQUEST_READ by name (index -1): the autopilot answers with a PARAM_VALUE."""
        self._send(mavlink.MAVLink_param_request_read_message(*self.target, name.encode(), -1))

    def timesync(self, ts1: int) -> None:
        """A TIMESYNC request (tc1 = 0): the autopilot echoes ``ts1`` with its own time."""
        self._send(mavlink.MAVLink_timesync_message(0, int(ts1)))

    def set_mode(self, base_mode: float, custom_mode: float, custom_sub_mode: float = 0.0) -> None:
        """MAV_CMD_DO_SET_MODE: Copter's mode number, or PX4's main and sub mode
        (``companion.flavour.Flavour.mode_command``)."""
        self.command(mavlink.MAV_CMD_DO_SET_MODE, base_mode, custom_mode, custom_sub_mode)

    def status(self, severity: int, text: str) -> None:
        self._send(mavlink.MAVLink_statustext_message(severity, text.encode()[:50]))

    # --- identity and streams -------------------------------------------------------

    def heartbeat(self) -> None:
        self._send(
            mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
            )
        )

    def request_streams(self, rates_hz: dict[str, float]) -> None:
        for name, hz in rates_hz.items():
            msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
            self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
        self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
        self._send(mavlink.MAVLink_param_request_read_message(*self.target, b"SIM_SPEEDUP", -1))

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass
        if self.tlog is not None:
            self.tlog.close()
            self.tlog = None
