"""The autopilot's dialect: the flight mode the companion flies in, how a mode is asked
for, and the parameter that ends a setpoint stream that stopped. Told apart by the
vehicle's ``HEARTBEAT.autopilot``; every number comes from pymavlink's tables.

=========  ==============================  =============================================
dialect    the companion's mode            a mode in ``HEARTBEAT.custom_mode``
=========  ==============================  =============================================
ardupilot  GUIDED (Copter)                 the Copter mode number
px4        OFFBOARD                        main mode in bits 16-23, sub mode in 24-31
=========  ==============================  =============================================

PX4 engages OFFBOARD only on a vehicle already receiving setpoints (more than 2 Hz), so
there the companion streams a hold before the pilot's switch (``stream_before_ours``); it
leaves OFFBOARD by itself, to its failsafe, ``COM_OF_LOSS_T`` after the stream stops, as
Copter's GUID_TIMEOUT brakes and holds.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink import mavutil

from vsqp_common.px4_modes import COPTER_MODES, COPTER_TO_PX4, px4_mode_name

mavlink = mavutil.mavlink


@dataclass(frozen=True)
class Flavour:
    name: str
    ours: str  # the mode the companion flies in, in this dialect's names
    timeout_param: str  # seconds a setpoint stream outlives its last setpoint
    stream_before_ours: bool  # the autopilot engages ``ours`` only on a live setpoint stream
    # the shortest setpoint timeout worth setting: PX4 leaves OFFBOARD for good when it runs
    # out, so it must outlast a link's loss bursts (5 setpoints lost in a row at 10 Hz)
    timeout_floor_s: float = 0.0

    def mode_name(self, custom_mode: int | None) -> str:
        """The mode's name in this dialect (``UNKNOWN`` for a number it lacks)."""
        if custom_mode is None:
            return "UNKNOWN"
        if self.name == "px4":
            return px4_mode_name(custom_mode)
        return mavutil.mode_mapping_acm.get(int(custom_mode), "UNKNOWN")

    def is_ours(self, custom_mode: int | None) -> bool:
        return self.mode_name(custom_mode) == self.ours

    def local_name(self, copter_name: str) -> str:
        """A mode named as Copter names it (the config's ``handback_mode``), in this dialect."""
        return COPTER_TO_PX4.get(copter_name, "LOITER") if self.name == "px4" else copter_name

    def mode_command(self, name: str) -> tuple[float, float, float]:
        """MAV_CMD_DO_SET_MODE's first three parameters for mode ``name`` (this dialect's)."""
        if self.name == "px4":
            base, main, sub = mavutil.px4_map[name]
            return float(base | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)
        return float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(COPTER_MODES[name]), 0.0


COPTER_TYPES = frozenset(
    (
        mavlink.MAV_TYPE_QUADROTOR,
        mavlink.MAV_TYPE_HEXAROTOR,
        mavlink.MAV_TYPE_OCTOROTOR,
        mavlink.MAV_TYPE_TRICOPTER,
        mavlink.MAV_TYPE_COAXIAL,
        mavlink.MAV_TYPE_HELICOPTER,
        mavlink.MAV_TYPE_DECAROTOR,
        mavlink.MAV_TYPE_DODECAROTOR,
    )
)
"""The HEARTBEAT types ArduCopter reports (by its FRAME_CLASS): the ArduPilot vehicles whose
modes ``mode_mapping_acm`` names. ArduPlane (a quadplane too) and Rover number theirs
otherwise."""

ARDUPILOT = Flavour("ardupilot", "GUIDED", "GUID_TIMEOUT", stream_before_ours=False)
PX4 = Flavour("px4", "OFFBOARD", "COM_OF_LOSS_T", stream_before_ours=True, timeout_floor_s=0.5)


def flavour_of(autopilot: int) -> Flavour:
    """The dialect of a vehicle's ``HEARTBEAT.autopilot`` (anything but PX4 talks Copter)."""
    return PX4 if autopilot == mavlink.MAV_AUTOPILOT_PX4 else ARDUPILOT
