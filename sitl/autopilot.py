"""The emulated autopilot: an ArduCopter-style flight stack around the ANDI+VSQP model.

Pure logic, no sockets and no clock: the SITL front (``sitl/vsqp_sitl.py``) feeds it
decoded commands and calls ``step(dt_s)`` at the physics rate; it answers with MAVLink
result codes and queues STATUSTEXT events. Everything is in the local NED frame whose
origin is the pad's mean position (the EKF origin, as it would be after a boot on deck).

Behaviour, following ArduPilot Copter where the companion or a ground station can see it:

=========  ==================================================================================
mode       what the vehicle does
=========  ==================================================================================
GUIDED     follows SET_POSITION_TARGET_LOCAL_NED: acceleration-only targets (type mask
           0x0C3F) are held as the desired acceleration; velocity and position targets go
           through the autopilot's own P/PD loops. A target older than GUID_TIMEOUT (3 s) is
           dropped and the vehicle brakes and holds where it is. NAV_TAKEOFF climbs to the
           requested height above home at WPNAV_SPEED_UP.
LOITER,    hold the current position (absolute: the autopilot does not know the deck).
BRAKE,
POSHOLD,
ALT_HOLD,
STABILIZE
LAND       descend at LAND_SPEED (cm/s) holding position; disarm on touchdown.
RTL        return over home at the current height, then LAND.
=========  ==================================================================================

``dialect="px4"`` (``vsqp-sitl --autopilot px4``) keeps these behaviours under PX4's rules
where a companion sees them: GUIDED is OFFBOARD, which engages only on a stream of
setpoints that has run for a second (each within COM_OF_LOSS_T, 1 s, of the last;
setpoints are noted but not flown in any other mode; PX4's documentation asks for the
second from v1.14, older versions only for a live stream). A stream that stops for
COM_OF_LOSS_T triggers the offboard-loss failsafe: a hold in LOITER (AUTO.LOITER, PX4's
"Hold"; its default with an RC link is Position mode), instead of Copter's brake in
GUIDED. The front (``sitl/vsqp_sitl.py``) speaks PX4's mode encoding for it
(``vsqp_common.px4_modes``).

Arming (MAV_CMD_COMPONENT_ARM_DISARM) runs pre-arm checks (mode armable, not already
armed, vehicle settled); disarm in flight needs the force magic 21196, and "in flight"
lasts until the land detector has seen the vehicle on the deck for SIM_LAND_DET (1 s, as
ArduCopter's and PX4's detectors; the landed state says in-air until then). Touchdown is
physical contact (height above the pad <= 0) over the deck: a STATUSTEXT gives the impact
velocity relative to the deck and the offset from the pad centre; an impact above
SIM_DMG_SPD is a crash (the vehicle is disarmed). On the deck the vehicle moves with it
until it is commanded up.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from pymavlink import mavutil

from sitl.ship import PadState, ShipBatch
from sitl.vehicle import POS, VEL, VehicleBatch
from vsqp_common.px4_modes import COPTER_MODES

mavlink = mavutil.mavlink
GRAVITY_M_S2 = 9.80665
MODES = COPTER_MODES
HOLD_MODES = {"LOITER", "BRAKE", "POSHOLD", "ALT_HOLD", "STABILIZE"}
SUPPORTED_MODES = HOLD_MODES | {"GUIDED", "LAND", "RTL"}
ARMABLE_MODES = {"GUIDED", "LOITER", "ALT_HOLD", "STABILIZE", "POSHOLD"}
FORCE_DISARM_MAGIC = 21196

# Type-mask bits of SET_POSITION_TARGET_LOCAL_NED, by name.
_POS_BITS = (
    mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
_VEL_BITS = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
_ACC_BITS = (
    mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
_YAW_BITS = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
ACCEL_ONLY_MASK = _POS_BITS | _VEL_BITS | _YAW_BITS  # 0x0C3F
# Limits that make a target "absurd" (rejected, not clamped).
MAX_TARGET_POS_M = 10_000.0
MAX_TARGET_VEL_M_S = 100.0
MAX_TARGET_ACC_M_S2 = 100.0


@dataclass
class Params:
    """The SITL's parameters (PARAM_* names and units as ArduPilot uses them)."""

    values: dict[str, float] = field(
        default_factory=lambda: {
            "GUID_TIMEOUT": 3.0,  # s
            "LAND_SPEED": 50.0,  # cm/s
            "WPNAV_SPEED_UP": 250.0,  # cm/s
            "WPNAV_SPEED": 500.0,  # cm/s
            "DISARM_DELAY": 10.0,  # s
            "SIM_SPEEDUP": 1.0,
            "SIM_DMG_SPD": 0.5,  # m/s: touchdown faster than this relative to the deck is a crash
            "SIM_ACC_LIM_XY": 2.0,  # m/s^2: the VSQP's horizontal acceleration limit in hover
            "SIM_ACC_LIM_Z": 2.5,  # m/s^2
            "SIM_DECK_HALF": 4.0,  # m: half-width of the deck around the pad
            "SIM_FREEBOARD": 1.5,  # m: deck height above the water
            "SIM_WIND_SPD": 0.0,  # m/s^2 of gust acceleration (std)
            "SIM_NOISE": 0.0,  # sensor noise scale (1 = typical GNSS/IMU noise)
            "SIM_BCN_MUTE": 0.0,  # s: setting it silences the ship beacon for that long (fault test)
            "SIM_MDL_GAIN": 1.0,  # vehicle-model fault: the ANDI loop delivers this times the command
            "SIM_MDL_LAG": 0.0,  # s: vehicle-model fault: extra transport delay of the command
            # s on the deck before the land detector says landed (ArduCopter's
            # LAND_DETECTOR_TRIGGER_SEC is 1 s; PX4's multicopter detector passes ground
            # contact and maybe-landed first, on timers): until then the landed state is
            # in-air and a disarm is refused, as on a real autopilot
            "SIM_LAND_DET": 1.0,
        }
    )
    limits: dict[str, tuple[float, float]] = field(
        default_factory=lambda: {
            "GUID_TIMEOUT": (0.1, 60.0),
            "LAND_SPEED": (10.0, 200.0),
            "WPNAV_SPEED_UP": (10.0, 1000.0),
            "WPNAV_SPEED": (20.0, 2000.0),
            "DISARM_DELAY": (0.0, 127.0),
            "SIM_SPEEDUP": (0.1, 1000.0),
            "SIM_DMG_SPD": (0.05, 10.0),
            "SIM_ACC_LIM_XY": (0.1, 9.0),
            "SIM_ACC_LIM_Z": (0.1, 9.0),
            "SIM_DECK_HALF": (0.5, 50.0),
            "SIM_FREEBOARD": (0.0, 20.0),
            "SIM_WIND_SPD": (0.0, 5.0),
            "SIM_NOISE": (0.0, 10.0),
            "SIM_BCN_MUTE": (0.0, 3600.0),
            "SIM_MDL_GAIN": (0.5, 2.0),
            "SIM_MDL_LAG": (0.0, 0.5),
            "SIM_LAND_DET": (0.0, 10.0),
        }
    )
    read_only: frozenset[str] = frozenset({"SIM_SPEEDUP"})

    @classmethod
    def for_dialect(cls, dialect: str) -> Params:
        """The parameters of an ``ardupilot`` or a ``px4`` autopilot: PX4 ends a setpoint
        stream after COM_OF_LOSS_T (1 s) where Copter has GUID_TIMEOUT (3 s)."""
        params = cls()
        if dialect == "px4":
            del params.values["GUID_TIMEOUT"], params.limits["GUID_TIMEOUT"]
            params.values["COM_OF_LOSS_T"], params.limits["COM_OF_LOSS_T"] = 1.0, (0.0, 60.0)
        elif dialect != "ardupilot":
            raise ValueError(f"unknown autopilot dialect {dialect!r}: use ardupilot or px4")
        return params

    def names(self) -> list[str]:
        return sorted(self.values)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def set(self, name: str, value: float) -> bool:
        """Set a parameter if it exists, is writable and the value is finite and in range."""
        if name not in self.values or name in self.read_only or not math.isfinite(value):
            return False
        lo, hi = self.limits.get(name, (-math.inf, math.inf))
        if not lo <= value <= hi:
            return False
        self.values[name] = float(value)
        return True


@dataclass
class Target:
    """The active GUIDED target (NaN where the type mask ignores a field)."""

    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    acc_ned_m_s2: np.ndarray
    type_mask: int
    received_s: float


@dataclass
class Touchdown:
    time_s: float
    impact_m_s: float  # vehicle minus deck vertical velocity at contact (down-positive)
    vel_d_m_s: float  # vehicle vertical velocity at contact
    offset_m: float  # horizontal distance from the pad centre
    crashed: bool
    on_deck: bool
    mode: str = ""  # the flight mode at contact (GUIDED: the companion was flying it)


class Autopilot:
    """One vehicle over one ship; ``step`` advances the physics by ``dt_s``."""

    # Gains of the autopilot's own loops (position -> velocity -> acceleration).
    KP_POS_1_S = 0.6
    KP_VEL_1_S = 2.0

    def __init__(
        self,
        ship: ShipBatch,
        model_order: int = 6,
        physics_dt_s: float = 0.01,
        start: str = "airborne",
        start_height_m: float = 10.0,
        params: Params | None = None,
        seed: int = 0,
        dialect: str = "ardupilot",
    ):
        if start not in ("airborne", "deck"):
            raise ValueError(f"start must be 'airborne' or 'deck', got {start!r}")
        self.ship = ship
        self.dialect = dialect  # "px4": OFFBOARD's rules (engaged on a live stream, failsafe on its loss)
        self.params = params or Params.for_dialect(dialect)
        self.stream_target: Target | None = None  # px4: the last setpoint received, in any mode
        self.stream_since_s = math.inf  # px4: when the unbroken setpoint stream began
        self.physics_dt_s = physics_dt_s
        self.vehicle = VehicleBatch(1, model_order, physics_dt_s)
        self.rng = np.random.default_rng(seed)
        self.t_s = 0.0
        self.events: list[tuple[int, str]] = []
        self.pad: PadState = ship.advance(0.0)
        self.home_ned_m = self.pad.pos_ned_m[0].copy()
        self.target: Target | None = None
        self.hold_ned_m = np.zeros(3)
        self.climb_to_d_m: float | None = None
        self.touchdown: Touchdown | None = None
        self.gust_m_s2 = np.zeros(3)
        self.accel_des_ned_m_s2 = np.zeros(3)
        self.command_fifo: deque[np.ndarray] = deque()  # delays the command by SIM_MDL_LAG
        self.touchdowns: list[Touchdown] = []  # every contact of the run, for the report
        self.landed_since_s: float | None = None
        # After a lift-off the deck can still catch up with a climbing vehicle: until it
        # is CLEARANCE_M above the deck, contact pushes it up instead of touching down.
        self.clear_of_deck = start == "airborne"
        # Braking: stop first (velocity to zero), then hold where the vehicle stopped, as
        # Copter does on a guided timeout or on entering a hold mode.
        self.braking = False
        if start == "airborne":
            pos = self.pad.pos_ned_m[0] * [1, 1, 0] + [0.0, 0.0, -start_height_m]
            self.vehicle.set_state(np.array([0]), pos[None], np.zeros((1, 3)), np.zeros((1, 3)))
            self.mode = "GUIDED" if dialect == "ardupilot" else "LOITER"  # PX4: OFFBOARD needs a stream first
            self.armed = True
            self.on_deck = False
            self.hold_ned_m = pos.copy()
        else:
            self._glue_to_deck()
            self.mode = "STABILIZE"
            self.armed = False
            self.on_deck = True
        self.event(mavlink.MAV_SEVERITY_INFO, f"VSQP SITL ready: {self.mode}, {'armed' if self.armed else 'disarmed'}")

    # --- outputs --------------------------------------------------------------------

    @property
    def pos_ned_m(self) -> np.ndarray:
        return self.vehicle.pos_ned_m[0]

    @property
    def vel_ned_m_s(self) -> np.ndarray:
        return self.vehicle.vel_ned_m_s[0]

    @property
    def accel_ned_m_s2(self) -> np.ndarray:
        return self.vehicle.accel_ned_m_s2[0]

    @property
    def height_above_pad_m(self) -> float:
        return float(self.pad.pos_ned_m[0, 2] - self.pos_ned_m[2])

    @property
    def custom_mode(self) -> int:
        return MODES[self.mode]

    @property
    def land_detected(self) -> bool:
        """On the deck for SIM_LAND_DET (a vehicle that started there: at once)."""
        if not self.on_deck:
            return False
        return self.landed_since_s is None or self.t_s - self.landed_since_s >= self.params["SIM_LAND_DET"] - 1e-9

    @property
    def landed_state(self) -> int:
        if self.land_detected:
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if self.mode == "LAND":
            return mavlink.MAV_LANDED_STATE_LANDING
        if self.climb_to_d_m is not None:
            return mavlink.MAV_LANDED_STATE_TAKEOFF
        return mavlink.MAV_LANDED_STATE_IN_AIR

    def attitude(self) -> tuple[float, float, float]:
        """Roll, pitch, yaw (rad) that point the thrust along the achieved acceleration
        (yaw held at 0, north). Pitch forward (negative) accelerates north."""
        f = self.accel_ned_m_s2 - np.array([0.0, 0.0, GRAVITY_M_S2])  # specific force, NED
        pitch = math.atan2(f[0], -f[2])
        roll = math.atan2(f[1], math.hypot(f[0], f[2]))
        return roll, -pitch, 0.0

    def specific_force_body(self) -> np.ndarray:
        """What the IMU measures (m/s^2, FRD body frame): acceleration minus gravity."""
        roll, pitch, yaw = self.attitude()
        f_ned = self.accel_ned_m_s2 - np.array([0.0, 0.0, GRAVITY_M_S2])
        return body_from_ned(roll, pitch, yaw) @ f_ned

    def target_for_report(self) -> Target | None:
        return self.target if self.mode == "GUIDED" else None

    def event(self, severity: int, text: str) -> None:
        self.events.append((severity, text[:50]))

    # --- commands -------------------------------------------------------------------

    def set_mode(self, custom_mode: int) -> int:
        name = mavutil.mode_mapping_acm.get(int(custom_mode))
        if name not in SUPPORTED_MODES:
            return mavlink.MAV_RESULT_DENIED if name else mavlink.MAV_RESULT_UNSUPPORTED
        if name == "GUIDED" and name != self.mode and self.dialect == "px4" and not self._offboard_available():
            self.event(mavlink.MAV_SEVERITY_CRITICAL, "Switching to Offboard is currently not available")
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        if name != self.mode:
            self.mode = name
            self.target = self.stream_target if name == "GUIDED" and self.dialect == "px4" else None
            self.climb_to_d_m = None
            self.hold_ned_m = self.pos_ned_m.copy()
            self.braking = not self.on_deck and (name in HOLD_MODES or name == "GUIDED")
            if name == "RTL":
                self.hold_ned_m = np.array([self.home_ned_m[0], self.home_ned_m[1], self.pos_ned_m[2]])
            self.event(mavlink.MAV_SEVERITY_INFO, f"Mode {name}")
        return mavlink.MAV_RESULT_ACCEPTED

    OFFBOARD_STREAM_S = 1.0  # PX4 engages OFFBOARD on a stream that has run this long

    def _stream_alive(self) -> bool:
        """Setpoints still arriving: the last within COM_OF_LOSS_T (at least 0.1 s)."""
        t = self.stream_target
        return t is not None and self.t_s - t.received_s <= max(self.params["COM_OF_LOSS_T"], 0.1)

    def _offboard_available(self) -> bool:
        """PX4 engages OFFBOARD only on a live stream of setpoints that has run for a second."""
        return self._stream_alive() and self.t_s - self.stream_since_s >= self.OFFBOARD_STREAM_S - 1e-9

    def arm(self, arm: bool, force: bool = False) -> int:
        if arm:
            if self.armed:
                return mavlink.MAV_RESULT_ACCEPTED
            if self.mode not in ARMABLE_MODES:
                self.event(mavlink.MAV_SEVERITY_CRITICAL, f"Arm: Mode not armable ({self.mode})")
                return mavlink.MAV_RESULT_FAILED
            if not self.on_deck and not force:
                self.event(mavlink.MAV_SEVERITY_CRITICAL, "Arm: vehicle not landed")
                return mavlink.MAV_RESULT_FAILED
            self.armed = True
            self.event(mavlink.MAV_SEVERITY_INFO, "Arming motors")
            return mavlink.MAV_RESULT_ACCEPTED
        if not self.armed:
            return mavlink.MAV_RESULT_ACCEPTED
        if not self.land_detected and not force:
            self.event(mavlink.MAV_SEVERITY_CRITICAL, "Disarm: vehicle in flight")
            return mavlink.MAV_RESULT_FAILED
        self._disarm("Disarming motors")
        return mavlink.MAV_RESULT_ACCEPTED

    def takeoff(self, alt_m: float) -> int:
        if not (self.mode == "GUIDED" and self.armed) or not math.isfinite(alt_m) or not 0.5 <= alt_m <= 100:
            return mavlink.MAV_RESULT_FAILED
        if not self.on_deck:
            return mavlink.MAV_RESULT_FAILED  # Copter refuses a takeoff in the air
        self.on_deck = False
        self.clear_of_deck = False
        self.braking = False
        self.touchdown = None
        self.target = None
        self.climb_to_d_m = self.home_ned_m[2] - alt_m
        self.hold_ned_m = np.array([self.pos_ned_m[0], self.pos_ned_m[1], self.climb_to_d_m])
        self.event(mavlink.MAV_SEVERITY_INFO, f"Takeoff to {alt_m:.1f} m")
        return mavlink.MAV_RESULT_ACCEPTED

    def land(self) -> int:
        return self.set_mode(MODES["LAND"])

    def set_position_target(
        self,
        type_mask: int,
        frame: int,
        pos_ned_m: tuple[float, float, float],
        vel_ned_m_s: tuple[float, float, float],
        acc_ned_m_s2: tuple[float, float, float],
    ) -> bool:
        """A SET_POSITION_TARGET_LOCAL_NED; True if taken. Ignored unless GUIDED and armed
        (PX4: kept as the stream OFFBOARD would start on, if valid); rejected if the frame is
        not LOCAL_NED or a used field is non-finite or absurd."""
        ours = self.mode == "GUIDED" and self.armed
        if not ours and not (self.dialect == "px4" and self.armed):
            return False
        if frame != mavlink.MAV_FRAME_LOCAL_NED:
            return False
        use_pos = not type_mask & _POS_BITS
        use_vel = not type_mask & _VEL_BITS
        use_acc = not type_mask & _ACC_BITS
        if not (use_pos or use_vel or use_acc):
            return False
        nan3 = np.full(3, np.nan)
        fields = []
        for used, values, limit in (
            (use_pos, pos_ned_m, MAX_TARGET_POS_M),
            (use_vel, vel_ned_m_s, MAX_TARGET_VEL_M_S),
            (use_acc, acc_ned_m_s2, MAX_TARGET_ACC_M_S2),
        ):
            v = np.asarray(values, dtype=float)
            if used and not (np.all(np.isfinite(v)) and np.all(np.abs(v) <= limit)):
                return False
            fields.append(v if used else nan3)
        target = Target(fields[0], fields[1], fields[2], int(type_mask), self.t_s)
        if self.dialect == "px4" and not self._stream_alive():
            self.stream_since_s = self.t_s  # a new stream begins
        if not ours:
            self.stream_target = target
            return False
        self.target = self.stream_target = target
        self.climb_to_d_m = None
        self.braking = False
        if self.on_deck and (
            (use_acc and fields[2][2] < -0.5)
            or (use_vel and fields[1][2] < float(self.pad.vel_ned_m_s[0, 2]) - self.LIFT_OFF_M_S)
        ):
            self._lift_off()
        return True

    # --- physics --------------------------------------------------------------------

    def step(self, dt_s: float) -> None:
        """Advance the world by ``dt_s`` (a multiple of the physics step)."""
        n = max(1, int(round(dt_s / self.physics_dt_s)))
        for _ in range(n):
            self._physics_step()

    def _physics_step(self) -> None:
        dt = self.physics_dt_s
        self.t_s += dt
        self.pad = self.ship.advance(dt)
        if self.on_deck:
            self._glue_to_deck()
            if self.armed and self.mode == "LAND":
                self._auto_disarm()
            return
        a_des = self._desired_accel()
        wind = self.params["SIM_WIND_SPD"]
        if wind > 0:  # first-order Gauss-Markov gust, 2 s correlation time
            tau = 2.0
            self.gust_m_s2 += -self.gust_m_s2 * dt / tau + wind * math.sqrt(2 * dt / tau) * self.rng.normal(size=3)
        self.accel_des_ned_m_s2 = a_des
        lag_steps = int(round(self.params["SIM_MDL_LAG"] / dt))
        self.command_fifo.append(a_des)
        while len(self.command_fifo) > lag_steps + 1:
            self.command_fifo.popleft()
        a_cmd = self.command_fifo[0] * self.params["SIM_MDL_GAIN"]
        self.vehicle.step((a_cmd + self.gust_m_s2)[None])
        self._check_contact()

    def _desired_accel(self) -> np.ndarray:
        if not self.armed:
            return np.array([0.0, 0.0, 0.0])  # unpowered: the model is only valid armed
        p, v = self.pos_ned_m, self.vel_ned_m_s
        if self.mode == "GUIDED":
            if self.dialect == "px4":
                if self.target is None or not self._stream_alive():  # the stream's last setpoint is the target
                    self.event(mavlink.MAV_SEVERITY_WARNING, "Failsafe: offboard signal lost, holding")
                    self.set_mode(MODES["LOITER"])  # PX4's offboard-loss failsafe: AUTO.LOITER here
                    return self._desired_accel()
                return self._clamp(self._track_target(self.target, p, v))
            timeout = self.params["GUID_TIMEOUT"]
            if self.target is not None and self.t_s - self.target.received_s > timeout:
                self.target = None
                self.braking = True
                self.event(mavlink.MAV_SEVERITY_WARNING, "Guided: setpoint timeout, holding")
            if self.target is not None:
                return self._clamp(self._track_target(self.target, p, v))
            if self.climb_to_d_m is not None and abs(p[2] - self.climb_to_d_m) < 0.2 and abs(v[2]) < 0.3:
                self.climb_to_d_m = None
                self.event(mavlink.MAV_SEVERITY_INFO, "Takeoff complete")
            return self._clamp(self._hold(self.hold_ned_m, p, v, climb=self.climb_to_d_m is not None))
        if self.mode == "LAND":
            vel_cmd = self._pos_to_vel(self.hold_ned_m - p)
            vel_cmd[2] = self.params["LAND_SPEED"] / 100.0
            return self._clamp(self.KP_VEL_1_S * (vel_cmd - v))
        if self.mode == "RTL":
            if math.hypot(*(self.hold_ned_m[:2] - p[:2])) < 0.5 and np.linalg.norm(v) < 0.5:
                self.set_mode(MODES["LAND"])
            return self._clamp(self._hold(self.hold_ned_m, p, v))
        return self._clamp(self._hold(self.hold_ned_m, p, v))

    def _track_target(self, t: Target, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        acc = np.nan_to_num(t.acc_ned_m_s2, nan=0.0)
        has_pos = not np.isnan(t.pos_ned_m[0])
        has_vel = not np.isnan(t.vel_ned_m_s[0])
        if not (has_pos or has_vel):
            return acc  # acceleration-only: held as the desired acceleration
        vel_cmd = np.nan_to_num(t.vel_ned_m_s, nan=0.0)
        if has_pos:
            vel_cmd = vel_cmd + self._pos_to_vel(t.pos_ned_m - p)
        return acc + self.KP_VEL_1_S * (vel_cmd - v)

    def _pos_to_vel(self, err: np.ndarray) -> np.ndarray:
        k = self.KP_POS_1_S
        vn, ve, vd = k * float(err[0]), k * float(err[1]), k * float(err[2])
        up = self.params["WPNAV_SPEED_UP"] / 100.0
        horizontal = self.params["WPNAV_SPEED"] / 100.0
        h = math.hypot(vn, ve)
        if h > horizontal:
            vn, ve = vn * horizontal / h, ve * horizontal / h
        return np.array([vn, ve, min(max(vd, -up), up)])

    BRAKE_DONE_M_S = 0.2

    def _hold(self, where: np.ndarray, p: np.ndarray, v: np.ndarray, climb: bool = False) -> np.ndarray:
        if self.braking:
            if float(np.linalg.norm(v)) > self.BRAKE_DONE_M_S:
                return -self.KP_VEL_1_S * v
            self.braking = False
            where[:] = p  # hold where it stopped
        return self.KP_VEL_1_S * (self._pos_to_vel(where - p) - v)

    def _clamp(self, a: np.ndarray) -> np.ndarray:
        xy, z = self.params["SIM_ACC_LIM_XY"], self.params["SIM_ACC_LIM_Z"]
        return np.array([min(max(a[0], -xy), xy), min(max(a[1], -xy), xy), min(max(a[2], -z), z)])

    CLEARANCE_M = 0.3
    LIFT_OFF_M_S = 0.2  # a velocity target this much faster up than the deck lifts off it

    def _check_contact(self) -> None:
        pad_p, pad_v = self.pad.pos_ned_m[0], self.pad.vel_ned_m_s[0]
        rel = self.pos_ned_m - pad_p
        half = self.params["SIM_DECK_HALF"]
        over_deck = abs(rel[0]) <= half and abs(rel[1]) <= half
        height = -rel[2]
        if not self.clear_of_deck:
            # Climbing away from the deck it lifted off (wanting to rise faster than the
            # deck does), a vehicle the deck catches is carried up: no touchdown. One that
            # wants to go no faster up than the deck, sits on it: a touchdown.
            climbing = self.accel_des_ned_m_s2[2] < float(self.pad.acc_ned_m_s2[0, 2])
            if height > self.CLEARANCE_M or not over_deck:
                self.clear_of_deck = True
            elif height <= 0.0 and climbing:
                state = self.vehicle.state
                state[POS, 0, 2] = pad_p[2]
                state[VEL, 0, 2] = min(state[VEL, 0, 2], pad_v[2])
            if self.clear_of_deck or height > 0.0 or climbing:
                return
        if over_deck and height <= 0.0:
            impact = float(self.vel_ned_m_s[2] - pad_v[2])
            offset = math.hypot(rel[0], rel[1])
            crashed = impact > self.params["SIM_DMG_SPD"]
            self.touchdown = Touchdown(self.t_s, impact, float(self.vel_ned_m_s[2]), offset, crashed, True, self.mode)
            self.touchdowns.append(self.touchdown)
            self.on_deck = True
            self.target = None
            self._glue_to_deck()
            self.landed_since_s = self.t_s
            text = f"Touchdown: impact {impact:.2f} m/s, offset {offset:.2f} m"
            if crashed:
                self.event(mavlink.MAV_SEVERITY_CRITICAL, f"Crash: {text[11:]}")
                self._disarm("Crash: disarming")
            else:
                self.event(mavlink.MAV_SEVERITY_INFO, text)
        elif not over_deck and height <= -self.params["SIM_FREEBOARD"]:
            impact = float(self.vel_ned_m_s[2] - pad_v[2])
            self.touchdown = Touchdown(
                self.t_s, impact, float(self.vel_ned_m_s[2]), math.hypot(rel[0], rel[1]), True, False, self.mode
            )
            self.touchdowns.append(self.touchdown)
            self.event(mavlink.MAV_SEVERITY_CRITICAL, "Crash: vehicle in the water")
            self._disarm("Crash: disarming")
            self.vehicle.set_state(np.array([0]), self.pos_ned_m[None], np.zeros((1, 3)), np.zeros((1, 3)))
            self.on_deck = False
            self.armed = False

    def _glue_to_deck(self) -> None:
        p = self.pad.pos_ned_m[0].copy()
        if self.touchdown is not None:  # stay where it touched down on the deck
            p[:2] = self.pos_ned_m[:2]
        self.vehicle.set_state(np.array([0]), p[None], self.pad.vel_ned_m_s[:1], self.pad.acc_ned_m_s2[:1])

    def _lift_off(self) -> None:
        self.on_deck = False
        self.clear_of_deck = False
        self.touchdown = None
        self.landed_since_s = None
        self.event(mavlink.MAV_SEVERITY_INFO, "Lift-off")

    def _auto_disarm(self) -> None:
        if self.landed_since_s is None:
            self.landed_since_s = self.t_s
        if self.t_s - self.landed_since_s >= min(self.params["DISARM_DELAY"], 1.0):
            self._disarm("Land: disarming")

    def _disarm(self, text: str) -> None:
        self.armed = False
        self.target = None
        self.event(mavlink.MAV_SEVERITY_INFO, text)


def body_from_ned(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix taking NED vectors to the FRD body frame (ZYX Euler angles)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cp * cy, cp * sy, -sp],
            [sr * sp * cy - cr * sy, sr * sp * sy + cr * cy, sr * cp],
            [cr * sp * cy + sr * sy, cr * sp * sy - sr * cy, cr * cp],
        ]
    )
