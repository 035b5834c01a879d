"""PX4's flight modes beside ArduPilot Copter's, for the companion and the SITL alike.

PX4 packs a mode into ``HEARTBEAT.custom_mode`` as a main mode (bits 16-23) and a sub mode
(bits 24-31); pymavlink's ``px4_map`` and ``interpret_px4_mode`` name them. The table pairs
each Copter mode the project uses with the PX4 mode that does its job (PX4 has no BRAKE:
its hold is AUTO.LOITER, ``LOITER`` in pymavlink's names)."""

from __future__ import annotations

from pymavlink import mavutil

COPTER_MODES = {name: number for number, name in mavutil.mode_mapping_acm.items()}  # Copter's mode numbers
COPTER_TO_PX4 = {
    "GUIDED": "OFFBOARD",
    "LOITER": "LOITER",
    "BRAKE": "LOITER",
    "POSHOLD": "POSCTL",
    "ALT_HOLD": "ALTCTL",
    "STABILIZE": "STABILIZED",
    "RTL": "RTL",
    "LAND": "LAND",
}
PX4_TO_COPTER = {px4: copter for copter, px4 in COPTER_TO_PX4.items() if copter != "BRAKE"}
MAIN_SHIFT, SUB_SHIFT = 16, 24


def px4_custom_mode(name: str) -> int:
    """``HEARTBEAT.custom_mode`` of the PX4 mode ``name`` (pymavlink's ``px4_map`` names)."""
    _, main, sub = mavutil.px4_map[name]
    return (main << MAIN_SHIFT) | (sub << SUB_SHIFT)


def px4_mode_name(custom_mode: int) -> str:
    """The PX4 mode of a ``HEARTBEAT.custom_mode`` (``UNKNOWN`` if none)."""
    return mavutil.interpret_px4_mode(0, int(custom_mode) & 0xFFFFFFFF)


def px4_name_of(main_mode: float, sub_mode: float) -> str:
    """The PX4 mode of MAV_CMD_DO_SET_MODE's main and sub mode parameters (each a byte)."""
    main, sub = int(main_mode), int(sub_mode)
    if not (0 <= main <= 0xFF and 0 <= sub <= 0xFF):
        return "UNKNOWN"
    return px4_mode_name((main << MAIN_SHIFT) | (sub << SUB_SHIFT))
