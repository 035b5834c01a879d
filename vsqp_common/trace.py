"""The state columns the SITL's truth log and the companion's ``guidance.csv`` share, so
``tools.loop_check`` reads both by the same names: vehicle and pad position, velocity and
acceleration, and the acceleration commanded, each N, E, D."""

from __future__ import annotations

STATE_FIELDS = tuple(
    f"{what}_{axis}" for what in ("pos", "vel", "acc", "pad_pos", "pad_vel", "pad_acc", "cmd") for axis in "ned"
)
