"""The companion's brain: MAVLink messages and a clock in, setpoints and commands out.

Event-driven (STYLE.md habit 7): ``on_message(msg, mono_s)`` for every decoded MAVLink
message, ``tick(mono_s)`` at the guidance rate. Everything it wants to send goes to an
:class:`Outbox`; the I/O layer (``companion.link``) implements it with pymavlink, tests
with a list. No sockets, no sleeping, no wall clock inside.

The loop at each tick, in vehicle time: estimate vehicle and pad, ask the supervisor,
then per phase either command a hold, the approach, the guidance law's acceleration, or
nothing. Acceleration-only SET_POSITION_TARGET_LOCAL_NED (type mask built from named
bits) go out only while the vehicle is in the companion's mode and armed: ArduPilot
Copter's GUIDED or PX4's OFFBOARD (``companion.flavour``, told by the vehicle's
HEARTBEAT). PX4 engages OFFBOARD only on a live setpoint stream, so there, once the
gates pass, the companion streams a zero-velocity hold (which PX4 ignores outside
OFFBOARD) until the pilot switches.
"""

from __future__ import annotations

import math
import re
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
from pymavlink import mavutil

from companion.docking import MAX_WATCH_S
from companion.docking import STEP_S as DOCK_STEP_S
from companion.estimator import (
    GRAVITY_M_S2,
    ClockOffset,
    InnerLoopModel,
    Kinematic,
    RoundTrip,
    ShipEstimator,
    VehicleClock,
    VehicleEstimator,
)
from companion.flavour import ARDUPILOT, COPTER_MODES, COPTER_TYPES, Flavour, flavour_of
from companion.guidance import GuidanceLaw, HoverHold, Kinematics, dock_of
from companion.observation import ACCEL_LIMIT_NED_M_S2, D
from companion.supervisor import Limits, Phase, Supervisor, Verdict
from vsqp_common.trace import STATE_FIELDS

mavlink = mavutil.mavlink
GUIDED = COPTER_MODES["GUIDED"]  # ArduPilot Copter's custom mode number, from pymavlink's table
# Streams the companion needs and the rates it asks for (Hz).
STREAMS_HZ = {
    "LOCAL_POSITION_NED": 20.0,
    "HIGHRES_IMU": 20.0,
    "ATTITUDE": 20.0,
    "EXTENDED_SYS_STATE": 5.0,
    "HEARTBEAT": 1.0,
}
IMU_FALLBACK = "SCALED_IMU"
"""Asked for in HIGHRES_IMU's place once HIGHRES_IMU has not come for IMU_FALLBACK_AFTER_S
of the gates: ArduPilot builds HIGHRES_IMU only for boards with more than 1 MB of flash
(``AP_MAVLINK_MSG_HIGHRES_IMU_ENABLED``), SCALED_IMU everywhere (milli-g, body FRD)."""
IMU_FALLBACK_AFTER_S = 4.0
STREAM_IDS = {name: getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in (*STREAMS_HZ, IMU_FALLBACK)}


class Outbox(Protocol):
    def setpoint(self, accel_ned_m_s2: np.ndarray, time_boot_ms: int) -> None: ...
    def velocity(self, vel_ned_m_s: np.ndarray, time_boot_ms: int) -> None: ...
    def param_set(self, name: str, value: float) -> None: ...
    def param_read(self, name: str) -> None: ...
    def timesync(self, ts1: int) -> None: ...
    def command(self, command: int, *params: float) -> None: ...
    def set_mode(self, base_mode: float, custom_mode: float, custom_sub_mode: float = 0.0) -> None: ...
    def status(self, severity: int, text: str) -> None: ...


HANDBACK_MODES = ("LOITER", "BRAKE", "POSHOLD", "ALT_HOLD", "RTL", "LAND")  # Copter's names; PX4 has each


@dataclass(frozen=True)
class CompanionConfig:
    guidance: str = "ppo"
    vehicle_sysid: int = 1
    ship_sysid: int = 17
    rate_hz: float = 10.0
    takeoff: bool = False
    approach_height_m: float = 10.0
    approach_settle_s: float = 2.0
    dock_watch_s: float = 20.0
    """For a deck dock that asks for the deck seen before the descent (``WaveDock.watch_s``),
    the approach hover waits until the beacon's track holds this much of it (at most the
    dock's ``watch_s``); 0: no wait, the dock gets what there is. Its gate can then pass
    from the descent's start (docs/reliability.md, "The deck watched before the descent")."""
    handback_mode: str = "LOITER"
    engage: bool = False
    """Once the gates pass, ask the autopilot for the companion's mode (GUIDED; PX4:
    OFFBOARD, after a second of setpoint stream) instead of waiting for the pilot to
    switch. Off by default: the pilot hands the vehicle over."""
    gate_timeout_s: float = 30.0
    guid_timeout_s: float | None = 0.3
    """Set the autopilot's GUID_TIMEOUT (Copter) or COM_OF_LOSS_T (PX4) to this at
    start-up (None: leave it). An acceleration target persists until it times out (3 s by
    default on Copter, 1 s on PX4), so a lost uplink would keep the last command going; at
    0.3 s (three setpoints at 10 Hz) Copter brakes and holds until the next setpoint. PX4
    takes its offboard-loss failsafe instead and leaves OFFBOARD for good, so there it is
    at least 0.5 s: at 0.3 s two setpoints lost in a row on a 10 % lossy link ended 11 of
    20 landings (docs/reliability.md, "PX4")."""
    latency_lead: float = 0.0
    """Fly the guidance law on the state predicted this fraction of the link's round trip
    (TIMESYNC, summary ``round_trip_s``) ahead; 0 turns it off. The vehicle clock is
    synced on arrivals, so a constant downlink delay is invisible in the stamps: without
    the lead every state is that delay older than it looks. Half the round trip is the
    downlink's share on a symmetric link. The uplink's share is left to the law: the
    policy trained with late commands and sees its last two. Off by default: on a
    downlink-only delay it helped, on the fault matrix's symmetric 50 ms cell it did not
    (docs/reliability.md, "The 50 ms cell taken apart")."""
    max_lead_s: float = 0.4
    dock_max_round_trip_s: float = 0.25
    """A policy file's deck dock (``wave-dock-v1`` or ``-v2``, ``companion.docking``) flies only over
    a loop this fast (TIMESYNC round trip; unknown counts as slow). It plans through the
    loop's delay, told the round trip each tick (``WaveDock.set_loop_delay``, at most
    ``companion.docking.MAX_LEAD_S``); over a slower loop its vehicle is the network's for
    good. Offline, 50 ms each way and 10 % of the commands lost: 92.5 % told the delay,
    77.5 % not, the network alone 83 % (docs/training_log.md, "The dock through the link")."""
    accel_model: bool = False
    """Carry the vehicle's measured acceleration from its IMU sample's instant to the
    guidance step's with the inner-loop model driven by the targets sent
    (:class:`~companion.estimator.InnerLoopModel`). The IMU sample is up to 50 ms old at
    20 Hz, more on a lossy link, where the policy trained on an acceleration as old as the
    position; with the model it is (10 % + 50 ms link: 55-65 ms old, as the position, and
    0.02-0.09 m/s^2 off there, against 100-135 ms and 0.15). Off by default: over the SITL
    it landed no more (docs/reliability.md, "The acceleration carried by the inner-loop
    model")."""
    limits: Limits = field(default_factory=Limits)

    def __post_init__(self) -> None:
        if self.handback_mode not in HANDBACK_MODES:
            raise ValueError(f"handback_mode must be one of {', '.join(HANDBACK_MODES)}, got {self.handback_mode!r}")
        if not 0.0 <= self.latency_lead <= 1.0:
            raise ValueError(f"latency_lead must be a fraction of the round trip in [0, 1], got {self.latency_lead}")
        if not 0.0 <= self.max_lead_s <= 1.0:
            raise ValueError(f"max_lead_s must be in [0, 1] s, got {self.max_lead_s}")
        if not 0.0 <= self.dock_watch_s <= MAX_WATCH_S:
            raise ValueError(f"dock_watch_s must be in [0, {MAX_WATCH_S:g}] s, got {self.dock_watch_s}")
        if not 0.0 <= self.dock_max_round_trip_s <= 1.0:
            raise ValueError(f"dock_max_round_trip_s must be in [0, 1] s, got {self.dock_max_round_trip_s}")


@dataclass
class Touchdown:
    t_s: float
    v_dz: float
    v_rel_z: float
    d_xy: float
    ttc: float
    vehicle_age_s: float = 0.0  # age of the vehicle state the last command was built on
    ship_age_s: float = 0.0  # age of the beacon fix then
    verdict: str = "ok"  # the supervisor's verdict on the last tick before contact
    impact_from: str = "relative state"  # or "velocity jump" (Companion._judge_impact)


TRACE_FIELDS = ("t_s", *STATE_FIELDS, "descent_law")


def guidance_row(now_s: float, k: Kinematics, accel: np.ndarray, descent_law: bool = False) -> dict[str, float]:
    """One guidance step as the flight log's ``guidance.csv`` keeps it (``TRACE_FIELDS``):
    the vehicle time, the state the law was given (NED: vehicle and pad position, velocity
    and acceleration), the acceleration sent, and 1 where a policy file's descent law
    (``companion.guidance.CalmDescent``) flew its vertical axis, else 0."""
    values = np.concatenate([np.ravel(x[0]) for x in (*k[:6], accel[None])])
    return dict(zip(TRACE_FIELDS, (now_s, *values.tolist(), float(descent_law)), strict=True))


IMU_STAMP_WINDOW_S = (1.0, 0.05)  # before, after the arrival


def imu_stamp(time_usec: int, arrival_s: float) -> float:
    """A HIGHRES_IMU sample's instant on the vehicle clock: its ``time_usec`` (since boot on
    ArduPilot, PX4 and the SITL) when that is within a second before its arrival, else
    the arrival (an autopilot stamping another epoch). A stamp a little after the arrival
    is the clock's own lag (it keeps the fastest delivery's offset, in whole ms): the
    arrival then."""
    t = time_usec * 1e-6
    before, after = IMU_STAMP_WINDOW_S
    if not math.isfinite(arrival_s) or not arrival_s - before <= t <= arrival_s + after:
        return arrival_s
    return min(t, arrival_s)


def _closing(sample: dict[str, float]) -> float:
    """A contact sample's vertical velocity towards the pad (down-positive), as the beacon gives the pad's."""
    return sample["vel_d"] - sample["pad_vel_d"]


def _rel_speed(sample: dict[str, float]) -> float:
    """A contact sample's vertical speed relative to the pad, as the beacon gives the pad's."""
    return abs(_closing(sample))


class Companion:
    """One landing, from the start-up gates to the summary."""

    def __init__(self, cfg: CompanionConfig, law: GuidanceLaw, out: Outbox, log=None, trace=None):
        self.cfg = cfg
        self.law = law
        self.descent_law = getattr(law, "descent", None)  # a policy file's descent law (CalmDescent), if any
        self.dock = dock_of(self.descent_law)  # its deck dock (WaveDock), if any
        self._dock_grid_s: float | None = None  # the dock's last grid time (_feed_dock)
        self.out = out
        self.log = log or (lambda text: None)
        self._hold_said: tuple[str, float] | None = None  # the cause of the hold last told, and when
        self.trace = trace or (lambda row: None)  # each guidance step: what the law saw and sent
        self.clock = VehicleClock()
        self.vehicle = VehicleEstimator(InnerLoopModel() if cfg.accel_model else None)
        self.ship = ShipEstimator()
        self.ship_clock = ClockOffset()
        self.supervisor = Supervisor(cfg.limits, cfg.approach_height_m)
        self.hold_law = HoverHold(1)  # the approach: holds the point over the pad
        self.mode: int | None = None
        self.flavour: Flavour = ARDUPILOT  # the autopilot's dialect, from its HEARTBEAT
        self.priming_since_mono: float | None = None  # PX4: streaming a hold until OFFBOARD is engaged
        self.priming_since_s = math.inf
        self.prime_announced = False
        self._engage_sent_s = -math.inf
        self.armed = False
        self.landed_state = mavlink.MAV_LANDED_STATE_UNDEFINED
        self.disarm_accepted = False  # the autopilot accepted the disarm sent at a contact
        self.disarm = {"requests": 0, "refusals": 0}  # this contact's disarms sent, and refused
        self._disarm_sent_s = -math.inf
        self.handback: dict[str, Any] | None = None  # the mode handed to: requests, confirmed
        self._handback_since_s = self._handback_sent_s = -math.inf
        self._takeoff_engaged = False  # TAKEOFF: the vehicle has been ours and armed
        self._takeoff_from_m = 0.0  # ... at this height over the pad
        self._takeoff_asked_s = -math.inf  # the last request (mode and arm, then NAV_TAKEOFF)
        self.confirmed_by: str | None = None  # the autopilot's word on the touchdown (None: estimates only)
        self.contacts_not_held: list[dict[str, float]] = []  # contacts read, then flown clear of
        self.seen: dict[str, float] = {}  # message kind -> vehicle time last seen
        self.counts: dict[str, int] = {
            "foreign": 0,
            "rejected": 0,
            "setpoints": 0,
            "velocity_setpoints": 0,
            "prime_setpoints": 0,  # PX4: the hold streamed before OFFBOARD was engaged
            "beacon_burst_dropped": 0,  # beacon fixes of a burst that mapped onto the instant of the one before
        }
        self.speedup_known = False
        self.guid_timeout_confirmed: float | None = None  # the autopilot's echo of our GUID_TIMEOUT
        self._guid_timeout_sent_mono = -math.inf
        self._guid_timeout_tries = 0
        self.guid_timeout_before: float | None = None  # its value before ours: put back at the end
        self._guid_timeout_read_mono: float | None = None  # when it was first asked for (None: not yet)
        self._guid_timeout_reread_mono = -math.inf
        self.restore: dict[str, Any] | None = None  # putting it back: {param, value, requests, confirmed}
        self._restore_since_mono = self._restore_sent_mono = -math.inf
        self.round_trip = RoundTrip()
        self._timesync_sent_mono = -math.inf
        self.touchdown: Touchdown | None = None
        self.abort_reason = ""  # the abort a climb-out ends in
        self.outcome: str | None = None
        self.reason = ""
        self.guidance_start_s: float | None = None
        self.approach_ok_since_s: float | None = None
        self.last_height_m = math.inf
        self.recent_samples: deque[dict[str, float]] = deque()  # the contact samples of the last CONTACT_LOOKBACK_S
        self.gates_since_mono: float | None = None
        self.commanding = False
        self.status_line = ""
        self._mono = 0.0
        self.arrivals: dict[str, deque] = {name: deque(maxlen=200) for name in (*STREAMS_HZ, IMU_FALLBACK)}
        self.imu = "HIGHRES_IMU"  # the IMU stream flown on (IMU_FALLBACK once it had to be)
        self.trajectory: list[tuple[float, float, float]] = []  # landing: (t, height, vel_d)
        self.last_ages: tuple[float, float, str] = (math.inf, math.inf, "none")
        self.rejections_logged = 0

    # --- messages -------------------------------------------------------------------

    def on_message(self, msg: Any, mono_s: float) -> None:
        mtype = msg.get_type()
        sysid = msg.get_srcSystem()
        if sysid == self.cfg.vehicle_sysid:
            self._on_vehicle(mtype, msg, mono_s)
        elif sysid == self.cfg.ship_sysid:
            self._on_ship(mtype, msg, mono_s)
        else:
            self.counts["foreign"] += 1
            if self.counts["foreign"] <= 3 or self.counts["foreign"] % 100 == 0:
                self.log(f"ignored #{self.counts['foreign']} from foreign system {sysid} ({mtype})")

    def _on_vehicle(self, mtype: str, msg: Any, mono_s: float) -> None:
        if msg.get_srcComponent() != mavlink.MAV_COMP_ID_AUTOPILOT1:
            # a camera, a gimbal or another companion on the vehicle's system: its clock and
            # its state are not the autopilot's (a boot clock of its own read as a reboot)
            self.counts["foreign"] += 1
            if self.counts["foreign"] <= 3 or self.counts["foreign"] % 100 == 0:
                self.log(f"ignored #{self.counts['foreign']} from component {msg.get_srcComponent()} ({mtype})")
            return
        tb = getattr(msg, "time_boot_ms", None)
        if tb is not None and not self.clock.sync(tb / 1000.0, mono_s):
            self.counts["rejected"] += 1  # a stamp that jumps away from the vehicle clock
            self._note_rejection(f"{mtype} stamped {tb / 1000.0:.1f} s, off the vehicle clock")
            return
        now = self.clock.now(mono_s)
        if mtype in self.arrivals and math.isfinite(now):
            self.arrivals[mtype].append(now)
        if mtype == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER:
                return  # another companion speaking for the autopilot's component
            flavour = flavour_of(msg.autopilot)
            if flavour == ARDUPILOT and msg.type not in COPTER_TYPES:
                # Copter's mode numbers mean other modes on a Plane or a Rover (4 is ACRO on
                # ArduPlane, HOLD on Rover): engaged, handed back or landed by them, such a
                # vehicle would be sent to the wrong mode
                if "heartbeat" in self.seen or self.outcome is not None:
                    self.counts["rejected"] += 1
                    self._note_rejection(f"HEARTBEAT of an ArduPilot vehicle of MAV_TYPE {msg.type}")
                else:
                    self._finish(
                        "aborted",
                        f"an ArduPilot vehicle of MAV_TYPE {msg.type}, not a multicopter: "
                        "the companion flies ArduCopter's GUIDED or PX4's OFFBOARD",
                    )
                return
            if "heartbeat" in self.seen and flavour != self.flavour:
                self.counts["rejected"] += 1  # an autopilot does not change its dialect: not this vehicle's
                self._note_rejection(f"HEARTBEAT of a {flavour.name} autopilot from a {self.flavour.name} one")
                return
            if flavour != self.flavour:
                self.flavour = flavour
                self.supervisor.ours = flavour.ours
                self.log(f"companion: a {flavour.name} autopilot, flown in {flavour.ours}")
            self.mode = msg.custom_mode
            self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.seen["heartbeat"] = now if math.isfinite(now) else 0.0
        elif mtype == "LOCAL_POSITION_NED":
            if self.vehicle.on_local_position(
                msg.time_boot_ms / 1000.0, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
            ):
                self.seen["LOCAL_POSITION_NED"] = now
                self._track_contact(now)
            else:
                self.counts["rejected"] += 1
                self._note_rejection("implausible LOCAL_POSITION_NED")
        elif mtype == "ATTITUDE":
            if self.vehicle.on_attitude(msg.roll, msg.pitch, msg.yaw, msg.time_boot_ms / 1000.0):
                self.seen["ATTITUDE"] = now
            else:
                self.counts["rejected"] += 1
                self._note_rejection("implausible ATTITUDE")
        elif mtype == "HIGHRES_IMU" or (mtype == IMU_FALLBACK and self.imu == IMU_FALLBACK):
            if mtype == "HIGHRES_IMU":
                self.imu = "HIGHRES_IMU"  # the better one, whenever it comes
                stamp, f = imu_stamp(msg.time_usec, now), (msg.xacc, msg.yacc, msg.zacc)
            else:  # milli-g, stamped in ms since boot
                stamp = imu_stamp(msg.time_boot_ms * 1000, now)
                f = tuple(x * GRAVITY_M_S2 / 1000.0 for x in (msg.xacc, msg.yacc, msg.zacc))
            if self.vehicle.on_specific_force(stamp, f):
                self.seen["HIGHRES_IMU"] = now  # the IMU gate, whichever stream
            else:
                self.counts["rejected"] += 1
                self._note_rejection(f"implausible {mtype}")
        elif mtype == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
            self.seen["EXTENDED_SYS_STATE"] = now
        elif mtype == "GPS_GLOBAL_ORIGIN":
            # the EKF origin LOCAL_POSITION_NED is relative to; never HOME_POSITION, which
            # ArduPilot moves to wherever the vehicle arms (on a ship, far from the origin)
            lat, lon, alt = msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0
            if self.ship.set_origin(lat, lon, alt):
                self.seen["origin"] = now
        elif mtype == "PARAM_VALUE" and msg.param_id == "SIM_SPEEDUP":
            if math.isfinite(msg.param_value) and 0.1 <= msg.param_value <= 1000:
                self.clock.speedup = float(msg.param_value)
                self.speedup_known = True
        elif (
            mtype == "PARAM_VALUE"
            and msg.param_id == self.flavour.timeout_param
            and self.setpoint_timeout_s() is not None
        ):
            value = float(msg.param_value)
            asked = self._guid_timeout_read_mono is not None and self._guid_timeout_tries == 0  # read, not yet set
            if asked and self.guid_timeout_before is None and 0.0 <= value <= self.TIMEOUT_PARAM_MAX_S:
                self.guid_timeout_before = value  # the value to put back (never a garbage one)
                self.log(f"companion: autopilot {msg.param_id} was {value:.2f} s")
            if math.isfinite(value) and abs(value - self.setpoint_timeout_s()) < 1e-3:
                if self.guid_timeout_confirmed is None:
                    self.log(f"companion: autopilot {msg.param_id} = {value:.2f} s")
                self.guid_timeout_confirmed = value
            if self.restoring and abs(value - self.restore["value"]) < 1e-3:
                self.restore["confirmed"] = True
                self.log(f"companion: autopilot {msg.param_id} = {value:.2f} s again")
        elif mtype == "TIMESYNC" and msg.tc1 != 0:  # the autopilot's echo of one of our requests
            self.round_trip.on_reply(msg.ts1, mono_s, self.clock.rate)
        elif mtype == "STATUSTEXT":
            self.log(f"vehicle: {msg.text}")
        elif (
            mtype == "COMMAND_ACK"
            and msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM
            and getattr(msg, "target_system", 0) in (0, self.cfg.vehicle_sysid)  # ours (0: MAVLink 1, unaddressed)
            and getattr(msg, "target_component", 0) in (0, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)
        ):
            # the disarm sent at a contact: accepted, the autopilot holds the vehicle landed
            in_touchdown = self.supervisor.phase == Phase.TOUCHDOWN
            accepted = msg.result == mavlink.MAV_RESULT_ACCEPTED
            self.disarm_accepted = self.disarm_accepted or (accepted and in_touchdown)
            if in_touchdown and not accepted and msg.result != mavlink.MAV_RESULT_IN_PROGRESS:
                self.disarm["refusals"] += 1  # in flight by its land detector, so far

    def _note_rejection(self, what: str) -> None:
        """Log a rejected message: the first ten, then every hundredth (counts are in the summary)."""
        self.rejections_logged += 1
        n = self.rejections_logged
        if n <= 10 or n % 100 == 0:
            self.log(f"rejected #{n}: {what}")

    def _on_ship(self, mtype: str, msg: Any, mono_s: float) -> None:
        now = self.clock.now(mono_s)
        if not (math.isfinite(now) and self.clock.settled):
            return  # no vehicle clock yet, or not yet at its rate: beacon stamps mapped on it would be seconds off
        if mtype == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_SURFACE_BOAT:
                self.seen["ship_heartbeat"] = now
        elif mtype == "GLOBAL_POSITION_INT" and self.ship.origin is None:
            pass  # no EKF origin yet to put the fix in local NED (asked for): not a fault, not counted
        elif mtype == "GLOBAL_POSITION_INT":
            # stamped by the beacon's clock mapped onto vehicle time, not by arrival
            stamp = self.ship_clock.to_local(msg.time_boot_ms / 1000.0, now)
            if self.ship_clock.repeated:  # a burst's fix that adds no instant of its own: not a fault
                self.counts["beacon_burst_dropped"] += 1
                return
            ok = stamp is not None and self.ship.on_global_position(
                stamp,
                msg.lat / 1e7,
                msg.lon / 1e7,
                msg.alt / 1000.0,
                (msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0),
            )
            if ok:
                self.seen["ship_position"] = now
            else:
                self.counts["rejected"] += 1
                self._note_rejection(f"beacon fix at {msg.lat / 1e7:.5f}, {msg.lon / 1e7:.5f}: a jump or garbage")

    # --- state ----------------------------------------------------------------------

    def kinematics(self, now_s: float) -> Kinematics | None:
        pad = self.ship.state(now_s)
        if pad is None or not math.isfinite(self.vehicle.pos_t_s):
            return None
        v = self.vehicle.state(now_s)
        return Kinematics(
            v.pos_ned_m[None],
            v.vel_ned_m_s[None],
            v.acc_ned_m_s2[None],
            pad.pos_ned_m[None],
            pad.vel_ned_m_s[None],
            pad.acc_ned_m_s2[None],
            self.ship.heave_history(now_s)[None],
        )

    # Samples kept before a contact: one seen late (the vehicle carried by the deck while the
    # pad estimate reads it a few mm up, until the autopilot's land detector speaks after its
    # 1 s on the ground, or the pad reads right) still has the approach it hit the deck with.
    CONTACT_LOOKBACK_S = 2.0
    CONTACT_BAND_M = 0.01  # the pad estimate's error near the deck (the beacon's pad a few cm off at times)
    REACH_MARGIN = 1.5  # a sample's approach times its gap to the next, times this: the deck within reach
    IMPACT_WINDOW_S = 1.0  # samples before the contact searched for the velocity jump
    # This long within CONTACT_BAND_M of the pad, the vehicle is on the deck: carried by it
    # while the pad estimate reads it a few mm up, and kept from the land detector's 1 s on
    # the ground by the policy's commands (the SITL lifts a vehicle off that asks to climb).
    DWELL_S = 0.5
    SETTLE_S = 0.3  # vehicle seconds of samples after a contact before the impact is judged
    DECK_MATCH_M_S = 0.35  # on the deck: its velocity within this of the beacon's (the beacon's error)
    FLIGHT_BRAKE_MARGIN = 1.5  # a faster drop than this times the vertical acceleration limit is a contact

    def _track_contact(self, now_s: float) -> None:
        """Touchdown from the estimates: the first state at or below the pad, or the one that
        ends DWELL_S within CONTACT_BAND_M of it; the impact is taken from the state the
        vehicle hit the deck with (``_contact_sample``).
        After the contact the samples go on being kept for ``_judge_impact``, and during a
        climb-out for ``_deck_strike``."""
        if self.supervisor.phase not in (Phase.LANDING, Phase.TOUCHDOWN, Phase.CLIMB_OUT):
            return
        seen = self._relative_to_pad(now_s)
        if seen is None:
            return
        rel, pad = seen
        height = -rel[2]
        sample = {
            "t": now_s,
            "h": height,
            "d_xy": math.hypot(rel[0], rel[1]),
            "vel_d": float(self.vehicle.vel[2]),
            "pad_vel_d": float(pad.vel_ned_m_s[2]),
        }
        if self.supervisor.phase == Phase.TOUCHDOWN:
            self.recent_samples.append(sample)
            return
        on_ground = self.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
        # a pad extrapolated over a beacon outage is no contact: only the autopilot's word then
        pad_seen = self.ship.age_s(now_s) <= self.supervisor.limits.ship_stale_near_deck_s
        self.recent_samples.append(sample)
        contact = ((height <= 0.0 or self._dwelt(self.recent_samples)) and pad_seen) or on_ground
        if self.supervisor.phase == Phase.LANDING and contact and self.touchdown is None:
            self.touchdown = self._touchdown_from(self._contact_sample(list(self.recent_samples)))
        while now_s - self.recent_samples[0]["t"] > self.CONTACT_LOOKBACK_S:
            self.recent_samples.popleft()
        self.last_height_m = height

    FALSE_CONTACT_M = 0.25  # this far over the pad after a contact, the autopilot airborne: none
    # Vehicle seconds after a contact to wait for the autopilot's word. Land detectors need
    # about 1 s on the ground at low thrust (ArduCopter's LAND_DETECTOR_TRIGGER_SEC; PX4's
    # ground contact, maybe-landed, landed), and refuse a disarm until then; a lost disarm
    # or answer is retried. On a 50 ms link the commands still in flight at the contact can
    # lift the vehicle off the deck again, and the detector starts over when it is pressed
    # back down (3 s left 2 of 20 landings of the fault matrix's 10 % + 50 ms cell unconfirmed).
    # Lifted off so, at the SITL's 10x speed-up (a 5 ms stall is 50 ms of vehicle time), a
    # vehicle pressed back at 0.3 m/s over a sinking deck was confirmed 4.5-4.9 s after the
    # contact, and once in CI after more than 5 s (docs/reliability.md, "A lift-off at 10x").
    CONFIRM_S = 8.0
    DISARM_RETRY_S = 0.5  # vehicle seconds between disarms while the autopilot refuses them
    PRESS_M_S = 0.3  # the descent relative to the deck flown after a contact until confirmed
    PRESS_LEAD_MAX_S = 0.3  # the press's deck velocity predicted at most this far on (a round trip)

    def confirmation(self) -> str | None:
        """How the autopilot says the vehicle is down: ``landed state``, ``disarm accepted``
        (the disarm sent at the contact, which ArduPilot and PX4 refuse in flight) or
        ``disarmed`` (a crash, too); None: it has not."""
        if self.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND:
            return "landed state"
        if self.disarm_accepted:
            return "disarm accepted"
        return None if self.armed else "disarmed"

    def _press(self, now_s: float) -> None:
        """After a contact and until the autopilot confirms it: descend onto the deck at
        PRESS_M_S relative to it, with the pad horizontally (a velocity target, flown on the
        autopilot's own state), and ask for the disarm again every DISARM_RETRY_S.

        A land detector fires only on a vehicle that wants to go lower and cannot (its
        thrust at the bottom): a zero target would hover on the deck unconfirmed, and a
        contact read a few cm early (the beacon's pad is that far off at times) would hover
        over a heaving deck until it rose into the vehicle. Pressed, the first lands and the
        second touches down at the press's speed.

        The deck's vertical velocity is added only while the beacon is fresh: projected on
        from a stale fix, a rising deck's would become a climb away from the deck. It is the
        deck's one round trip on (the beacon's fix is that old when the target is flown): a
        rising deck that slows at 1.7 m/s^2 rose 0.2 m/s slower by then than the beacon
        said, and a target following the beacon climbed off it (the SITL lifts off a vehicle
        asking to rise 0.2 m/s faster than the deck) over a 50 ms link; the deck then fell
        away, a false contact, and the landing that went on ran out of time (the fault
        matrix's 10 % + 50 ms cell, docs/reliability.md, "The companion's impact
        estimate")."""
        pad = self.ship.state(now_s) or self.ship.last
        target = np.zeros(3)
        if pad is not None:
            target[:2] = self._follow_xy(pad)
            if self.ship.age_s(now_s) <= self.supervisor.limits.ship_stale_near_deck_s:
                ahead_s = min(self.round_trip.estimate_s() or 0.0, self.PRESS_LEAD_MAX_S)
                deck_d = pad.vel_ned_m_s[2] + pad.acc_ned_m_s2[2] * ahead_s
                target[2] = float(np.clip(deck_d, -self.HOLD_MAX_CLIMB_M_S, self.HOLD_MAX_CLIMB_M_S))
        target[2] += self.PRESS_M_S
        self._send_velocity(target, now_s)
        if now_s - self._disarm_sent_s >= self.DISARM_RETRY_S - 1e-9:
            self._request_disarm(now_s)

    def _request_disarm(self, now_s: float) -> None:
        self.out.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        self.disarm["requests"] += 1
        self._disarm_sent_s = now_s

    def _height_if_clear(self, now_s: float) -> float | None:
        """The vehicle's height over the pad if a contact read from the estimates did not
        hold: it is more than FALSE_CONTACT_M over the pad again. The beacon's pad is a few
        cm off at times, so a vehicle creeping down just over the deck could read as on it,
        and the zero target sent at the contact then left it hovering in reach of the deck.
        The margin is well above that error, so a vehicle carried by the deck stays down."""
        seen = self._relative_to_pad(now_s)
        if seen is None:
            return None
        height = -float(seen[0][2])
        return height if height > self.FALSE_CONTACT_M else None

    def _relative_to_pad(self, now_s: float) -> tuple[np.ndarray, Kinematic] | None:
        """The vehicle's latest position minus the pad's at ``now_s``, and the pad (None
        before a beacon fix)."""
        pad = self.ship.state(now_s)
        if pad is None:
            return None
        return self.vehicle.pos - pad.pos_ned_m, pad

    def _resume_landing(self, now_s: float, height_m: float) -> None:
        """Back to the landing after a contact that did not hold, on its first clock (the
        time limit still counts from the landing's start)."""
        self.supervisor.events["false_contact"] += 1
        self._say(mavlink.MAV_SEVERITY_WARNING, f"Companion: no contact ({height_m:.2f} m up), landing on")
        td = self.touchdown
        if td is not None:  # kept for the summary: it may have been a contact the vehicle left again
            self.contacts_not_held.append({"ttc": td.ttc, "v_rel_z": td.v_rel_z, "height_after_m": height_m})
        self.touchdown = None
        self.last_height_m = height_m
        self.supervisor.enter(Phase.LANDING, self.guidance_start_s if self.guidance_start_s is not None else now_s)

    def _judge_impact(self) -> None:
        """The impact from the vehicle's own velocity, where it can be had: on the deck the
        vehicle moves with it, so the drop of its vertical velocity across the contact is
        its speed relative to the deck, without the beacon's velocity error (which the
        estimate from the relative state carries: against the SITL's ground truth it
        called 14 % of the fault matrix's touchdowns wrongly).

        A drop between consecutive samples is the contact's only if it is faster than
        flight can brake (FLIGHT_BRAKE_MARGIN times the vertical acceleration limit over
        the samples' gap). The impact is the velocity before the run of such drops around
        the largest one minus the velocity after it (a landing gear that gives spreads the
        contact over samples), if the vehicle then moves as the beacon says the deck does
        (within DECK_MATCH_M_S). Otherwise the relative-state estimate stands
        (``impact_from`` in the summary says which)."""
        td = self.touchdown
        if td is None:
            return
        # From IMPACT_WINDOW_S before: a contact seen late (the pad estimate a few cm high,
        # the autopilot's landed state at 5 Hz) still has its drop in the window.
        lo, hi = td.t_s - self.IMPACT_WINDOW_S, self.supervisor.phase_since_s + self.SETTLE_S
        s = [x for x in self.recent_samples if lo <= x["t"] <= hi]
        brake = self.FLIGHT_BRAKE_MARGIN * float(ACCEL_LIMIT_NED_M_S2[2])
        drops = [a["vel_d"] - b["vel_d"] for a, b in zip(s, s[1:], strict=False)]
        hard = [d > brake * (b["t"] - a["t"]) for d, a, b in zip(drops, s, s[1:], strict=False)]
        if not any(hard):
            return
        k = max((i for i, h in enumerate(hard) if h), key=lambda i: drops[i])
        first, last = k, k
        while first > 0 and hard[first - 1]:
            first -= 1
        while last + 1 < len(hard) and hard[last + 1]:
            last += 1
        before, after = s[first], s[last + 1]
        if abs(after["vel_d"] - after["pad_vel_d"]) <= self.DECK_MATCH_M_S:
            td.v_rel_z, td.v_dz = before["vel_d"] - after["vel_d"], abs(before["vel_d"])
            td.impact_from = "velocity jump"

    def _dwelt(self, samples: deque[dict[str, float]]) -> bool:
        """The latest of ``samples`` end a run of at least DWELL_S within CONTACT_BAND_M of the pad."""
        run_start = None
        for s in reversed(samples):
            if s["h"] > self.CONTACT_BAND_M:
                break
            run_start = s["t"]
        return run_start is not None and samples[-1]["t"] - run_start >= self.DWELL_S

    def _contact_sample(self, samples: list[dict[str, float]]) -> dict[str, float]:
        """The sample the vehicle hit the deck with, for the relative-state impact, of
        ``samples`` (oldest first, the last at or after the contact): the one closing on the
        pad fastest of its entry into CONTACT_BAND_M of the pad (the first of the latest run
        of samples within it), the sample after the entry, and the one before it if the deck
        was within its reach (:meth:`_in_reach`). A vehicle carried by the deck closes on it
        at about zero, so a contact seen late (the pad estimate a few mm low, the vehicle
        carried until the land detector speaks) keeps its approach; later samples do not
        count (on a deck whose velocity the beacon smooths, their closing speeds are its
        error: the fastest of many over-reads the impact).

        If the latest sample is not within the band (a pad estimate further off; the
        autopilot's word), the samples in reach up to the first at or below the pad stand
        in for the entry (the last sample, if none is)."""
        i = len(samples)
        while i > 0 and samples[i - 1]["h"] <= self.CONTACT_BAND_M:
            i -= 1
        if i < len(samples):
            entry = samples[i : i + 2]
            if i > 0 and self._in_reach(samples[i - 1], samples[i]["t"]):
                entry = [samples[i - 1], *entry]
        else:
            entry = []
            for a, b in zip(samples, [*samples[1:], None], strict=True):
                if self._in_reach(a, a["t"] if b is None else b["t"]):
                    entry.append(a)
                    if a["h"] <= 0.0:
                        break
        return max(entry or samples[-1:], key=_closing)

    def _in_reach(self, s: dict[str, float], next_t_s: float) -> bool:
        """The deck was within reach of sample ``s`` before the next one, at ``next_t_s``: it
        was at most CONTACT_BAND_M over the pad plus REACH_MARGIN times its closing speed
        over the gap."""
        return s["h"] <= self.CONTACT_BAND_M + self.REACH_MARGIN * max(_closing(s), 0.0) * (next_t_s - s["t"])

    def _touchdown_from(self, s: dict[str, float]) -> Touchdown:
        start = self.guidance_start_s if self.guidance_start_s is not None else s["t"]
        ages = self.last_ages
        return Touchdown(s["t"], abs(s["vel_d"]), _rel_speed(s), s["d_xy"], s["t"] - start, *ages)

    def guided_armed(self) -> bool:
        return self.flavour.is_ours(self.mode) and self.armed

    # --- gates ----------------------------------------------------------------------

    GATES = ("heartbeat", "ship_heartbeat", "ship_position", "origin", "LOCAL_POSITION_NED", "ATTITUDE", "HIGHRES_IMU")

    RATE_WINDOW_S = 2.0
    MIN_RATE_FRACTION = 0.6

    def stream_rate_hz(self, name: str, now_s: float) -> float:
        """Arrival rate of a stream over the last RATE_WINDOW_S of vehicle time (or since
        its first message, if that is later; 0 until it has two)."""
        times = [t for t in self.arrivals[name] if now_s - t <= self.RATE_WINDOW_S]
        span = now_s - times[0] if times else 0.0
        return (len(times) - 1) / span if len(times) >= 2 and span > 0 else 0.0

    def missing_gates(self, now_s: float) -> list[str]:
        fresh = 2.0  # a gate counts if its message came within the last 2 s of vehicle time
        missing = [
            g
            for g in self.GATES
            if not (now_s - self.seen.get(g, -math.inf) <= fresh or g == "origin" and g in self.seen)
        ]
        # The requested rates must be arriving: an autopilot streams its defaults (the SITL 10 Hz,
        # ArduPilot's SRx_ a few Hz) until it takes the request, which can be lost, and a
        # guidance law fed 10 Hz state lands worse. 60 % allows for a lossy link.
        for name, hz in self.streams().items():
            if self.stream_rate_hz(name, now_s) < self.MIN_RATE_FRACTION * hz:
                missing.append(f"{name} at {hz:g} Hz")
        return missing

    def streams(self) -> dict[str, float]:
        """The streams to ask for (SET_MESSAGE_INTERVAL) and their rates: STREAMS_HZ, with
        IMU_FALLBACK for HIGHRES_IMU once it has not come for IMU_FALLBACK_AFTER_S of the
        gates (wall seconds: the vehicle clock may not be running yet)."""
        waited = self.gates_since_mono is not None and self._mono - self.gates_since_mono >= IMU_FALLBACK_AFTER_S
        if self.imu == "HIGHRES_IMU" and waited and not self.arrivals["HIGHRES_IMU"]:
            self.imu = IMU_FALLBACK
            self.log(f"companion: no HIGHRES_IMU in {IMU_FALLBACK_AFTER_S:g} s: asking for {IMU_FALLBACK}")
        if self.imu == "HIGHRES_IMU":
            return dict(STREAMS_HZ)
        return {(IMU_FALLBACK if k == "HIGHRES_IMU" else k): hz for k, hz in STREAMS_HZ.items()}

    # --- the tick -------------------------------------------------------------------

    def tick(self, mono_s: float) -> None:
        self._mono = mono_s
        now = self.clock.now(mono_s)
        phase = self.supervisor.phase
        if phase in (Phase.DONE, Phase.ABORTED):
            self._confirm_handback(now)
            if not self.handing_back:
                self._restore_timeout(mono_s)
            return
        self._configure_autopilot(mono_s)
        if "heartbeat" in self.seen and mono_s - self._timesync_sent_mono >= self.TIMESYNC_PERIOD_S:
            self._timesync_sent_mono = mono_s
            self.out.timesync(self.round_trip.request(mono_s))
        if phase == Phase.GATES:
            if self.priming_since_mono is not None:
                self._prime(now, mono_s)
                return
            if self.gates_since_mono is None:
                self.gates_since_mono = mono_s
            missing = self.missing_gates(now) if math.isfinite(now) else list(self.GATES)
            if not missing:
                self._gates_passed(now)
            elif mono_s - self.gates_since_mono > self.cfg.gate_timeout_s:
                self._finish("aborted", f"start-up gate timed out: waiting for {', '.join(missing)}")
            return
        if phase == Phase.CLIMB_OUT:
            self._climb_out_tick(now)
            return
        if phase == Phase.TOUCHDOWN:
            confirmed = self.confirmation() is not None
            if not confirmed and not self.guided_armed():  # armed, and the pilot took it: hands off
                self._taken_by_pilot(f"vehicle left {self.flavour.ours} during the touchdown")
                return
            if not confirmed:
                self._press(now)
            if self.touchdown is not None and now < self.supervisor.phase_since_s + self.SETTLE_S:
                return  # samples of the vehicle on the deck still coming: they give the impact
            if not confirmed:
                clear = self._height_if_clear(now)
                if clear is not None:
                    self._resume_landing(now, clear)
                    return
                if now < self.supervisor.phase_since_s + self.CONFIRM_S:
                    return  # the autopilot has not said landed yet, nor has the vehicle flown clear
                refused = self.disarm["refusals"]
                self._say(
                    mavlink.MAV_SEVERITY_WARNING,
                    f"Companion: touchdown unconfirmed, {refused} disarm{'s' if refused != 1 else ''} refused",
                )
                # Not left armed with nobody commanding: the autopilot's LAND descends onto
                # the deck and disarms when its own detector fires.
                self._hand_to(self.flavour.local_name("LAND"), now)
            self.confirmed_by = self.confirmation()
            if self.confirmed_by == "landed state" and self.armed:
                # the disarms sent before were refused in flight; on the ground it is taken (a
                # Copter left armed in GUIDED idles its motors on the deck, and its own
                # auto-disarm waits for a throttle stick at zero): asked until it shows
                self._hand_to("DISARMED", now)
            self._judge_impact()
            td = self.touchdown
            self._say(mavlink.MAV_SEVERITY_INFO, f"Companion: impact {td.v_rel_z:.2f} m/s ({td.impact_from})")
            why = "touchdown" if self.confirmed_by else "touchdown, unconfirmed: handed to LAND"
            self._finish("landed" if self._soft() else "crashed", why)
            return
        if (
            phase == Phase.LANDING
            and self.touchdown is None
            and self.recent_samples
            and self.last_height_m < 0.5
            and self.confirmation() is not None
        ):
            # The autopilot saw the contact first (landed state, or a crash disarm): a touchdown,
            # not a mode loss. The latest samples may already be on the deck (moving with it).
            self.touchdown = self._touchdown_from(self._contact_sample(list(self.recent_samples)))
        if phase == Phase.LANDING and self.touchdown is not None:
            self._touchdown(now)
            return
        k = self.kinematics(now)
        rel = None if k is None else (k.vehicle_pos_ned_m - k.pad_pos_ned_m)[0]
        finite = k is not None and all(np.all(np.isfinite(x)) for x in k)
        check = self.supervisor.check(
            now,
            self.vehicle.age_s(now),
            self.ship.age_s(now),
            self.guided_armed() or phase == Phase.TAKEOFF,
            rel if finite else None,
            finite,
        )
        self.last_ages = (float(self.vehicle.age_s(now)), float(self.ship.age_s(now)), str(check.verdict))
        if check.verdict == Verdict.MODE_LOST:
            self.commanding = False
            self._finish("aborted", f"{check.reason}: stopped commanding")
            return
        if check.verdict == Verdict.ABORT:
            self._abort(now, check.reason)
            return
        if check.verdict == Verdict.HOLD:
            self._say_hold(check.reason, now)
            self._send_velocity(self.hold_velocity(k), now)
            if phase == Phase.LANDING and self.descent_law is not None:  # its fast descent does not
                self.descent_law.hand_over(slice(None))  # resume after a hold
            return
        self._hold_said = None
        assert k is not None
        if phase == Phase.TAKEOFF:
            self._takeoff_tick(now, k)
        elif phase == Phase.APPROACH:
            self._approach_tick(now, k, rel)
        elif phase == Phase.LANDING:
            if self.touchdown is not None:
                self._touchdown(now)
                return
            seen = self.predicted(k, now)
            self._gate_dock(now)
            self._feed_dock(now)
            accel = self.law.accel(seen, 1.0 / self.cfg.rate_hz)[0]
            if not np.all(np.isfinite(accel)):
                self._abort(now, "non-finite action")
                return
            flew = self.descent_law is not None and bool(self.descent_law.flew[0])
            self.trace(guidance_row(now, seen, accel, flew))  # stamped before it leaves
            self._send(accel, now)
            self.trajectory.append(
                (now - (self.guidance_start_s or now), float(-rel[2]), float(k.vehicle_vel_ned_m_s[0, 2]))
            )
            self.status_line = (
                f"landing  h {-rel[2]:6.2f} m  v_rel "
                f"{(k.vehicle_vel_ned_m_s - k.pad_vel_ned_m_s)[0][2]:+5.2f} m/s  "
                f"d_xy {math.hypot(rel[0], rel[1]):5.2f} m"
            )

    HOLD_CLEARANCE_M = 2.0  # nearer than this to the last pad fix, the hold climbs
    HOLD_CLIMB_M_S = 1.0  # climb rate of the hold near the deck, plus the deck's rise
    HOLD_MAX_CLIMB_M_S = 2.5
    HOLD_MAX_SPEED_M_S = 5.0  # the horizontal velocity a hold follows (the pad's, capped)

    def hold_velocity(self, k: Kinematics | None, clearance_m: float = HOLD_CLEARANCE_M) -> np.ndarray:
        """The hold on stale data, as a velocity target (NED) for the autopilot's own loop:
        it flies it on its own fresh state, whatever the companion still sees. Horizontally
        it follows the pad's last known velocity (zero with no fix); vertically it stops,
        and within ``clearance_m`` of the highest the deck has been in the beacon's last
        30 s (``ShipEstimator.deck_top_d_m``) it climbs at HOLD_CLIMB_M_S plus the deck's
        rise at the last fix, so a heaving deck cannot rise into it. The climb-out flies it
        with CLIMB_OUT_HEIGHT_M."""
        target = np.zeros(3)
        last_pad = self.ship.last
        if last_pad is None:
            return target
        target[:2] = self._follow_xy(last_pad)
        vehicle_d = k.vehicle_pos_ned_m[0, 2] if k is not None else self.vehicle.pos[2]
        top_d = min(float(last_pad.pos_ned_m[2]), self.ship.deck_top_d_m())  # the deck's recent highest
        if not math.isfinite(vehicle_d) or top_d - vehicle_d < clearance_m:
            rise = max(0.0, -float(last_pad.vel_ned_m_s[2]))
            target[2] = -min(self.HOLD_CLIMB_M_S + rise, self.HOLD_MAX_CLIMB_M_S)
        return target

    def _follow_xy(self, pad: Kinematic) -> np.ndarray:
        """The pad's horizontal velocity, capped: what a velocity target (hold, press) follows."""
        return np.clip(pad.vel_ned_m_s[:2], -self.HOLD_MAX_SPEED_M_S, self.HOLD_MAX_SPEED_M_S)

    TIMESYNC_PERIOD_S = 1.0  # wall seconds between TIMESYNC requests

    def _gate_dock(self, now: float) -> None:
        """Tell the deck dock the loop's delay, the TIMESYNC round trip (less the latency
        lead already flown); hand its vehicle to the network for good over a slow loop
        (``dock_max_round_trip_s``; no TIMESYNC echo yet counts as slow)."""
        if self.dock is None or self.dock.handed_over[0]:
            return
        rtt = self.round_trip.estimate_s()
        if rtt is None or rtt > self.cfg.dock_max_round_trip_s:
            self.dock.hand_over(slice(None))
            shown = "unknown" if rtt is None else f"{1000 * rtt:.0f} ms"
            limit = f"{1000 * self.cfg.dock_max_round_trip_s:.0f} ms"
            self.log(f"deck dock off: the loop's round trip is {shown} (at most {limit})")
            return
        self.dock.set_loop_delay(slice(None), max(rtt - self.lead_s(), 0.0))

    def _deck_watched(self, now: float) -> bool:
        """Whether the beacon's track holds the deck a watching dock waits for (``dock_watch_s``)."""
        if self.dock is None or self.dock.watch_s <= 0:
            return True
        return self.ship.track_span_s(now) >= min(self.cfg.dock_watch_s, self.dock.watch_s)

    def _feed_dock(self, now: float) -> None:
        """Give a deck dock the pad on its own grid (``WaveDock.feed_deck``): the beacon's
        track at the dock's step after the last, ``DOCK_STEP_S`` on from the descent's start,
        not at this tick's time (a tick more than half a step off it starts the grid anew)."""
        if self.dock is None:
            return
        due = now if self._dock_grid_s is None else self._dock_grid_s + DOCK_STEP_S
        self._dock_grid_s = due if abs(now - due) <= 0.5 * DOCK_STEP_S else now
        up = self.ship.deck_up_at(np.array([self._dock_grid_s]))
        if len(up) and np.isfinite(up).all():
            self.dock.feed_deck(up)

    def _watched_deck(self, now: float) -> None:
        """Give a deck dock that asks for it (``WaveDock.watch_s``) the deck the beacon's
        track saw before the descent, at the dock's step: its gate can then pass from the
        descent's start instead of 10-15 s into it."""
        if self.dock is None or self.dock.watch_s <= 0:
            return
        seen = self.ship.deck_up_track(now, self.dock.watch_s, DOCK_STEP_S)
        if len(seen):
            self.dock.watch_deck(slice(None), seen)
            self.log(f"deck dock: given {DOCK_STEP_S * (len(seen) - 1):.1f} s of deck seen before the descent")

    def predicted(self, k: Kinematics, now: float) -> Kinematics:
        """The state ``lead_s`` ahead (``latency_lead``), extrapolated as between messages."""
        lead = self.lead_s()
        ahead = self.kinematics(now + lead) if lead > 0 else None
        return k if ahead is None else ahead

    def lead_s(self) -> float:
        """How far ahead the guidance law's state is predicted: ``latency_lead`` times the
        measured round trip, at most ``max_lead_s`` (0 before the first TIMESYNC echo)."""
        rtt = self.round_trip.estimate_s()
        if self.cfg.latency_lead <= 0 or rtt is None:
            return 0.0
        return min(max(self.cfg.latency_lead * rtt, 0.0), self.cfg.max_lead_s)

    TIMEOUT_PARAM_MAX_S = 60.0  # the largest either autopilot takes (PX4's COM_OF_LOSS_T; Copter's is 0.1-5 s)
    GUID_TIMEOUT_READ_S = 1.5  # wall seconds the value before ours is waited for, before ours is set anyway
    GUID_TIMEOUT_REREAD_S = 0.5  # ... asked for again this often
    GUID_TIMEOUT_RETRY_S = 1.0  # wall seconds between PARAM_SETs until the autopilot echoes it
    GUID_TIMEOUT_TRIES = 5  # then give up: an autopilot without it never echoes

    def setpoint_timeout_s(self) -> float | None:
        """The setpoint timeout to set: ``guid_timeout_s``, at least the dialect's floor
        (PX4 leaves OFFBOARD for good when it runs out; Copter brakes until the next)."""
        want = self.cfg.guid_timeout_s
        return None if want is None else max(want, self.flavour.timeout_floor_s)

    def _configure_autopilot(self, mono_s: float) -> None:
        """Set GUID_TIMEOUT (Copter) or COM_OF_LOSS_T (PX4) until the autopilot's
        PARAM_VALUE confirms it. Not a gate: an autopilot without it is still flown, with a
        warning."""
        want = self.setpoint_timeout_s()
        if want is None or self.guid_timeout_confirmed is not None or "heartbeat" not in self.seen:
            return
        if self._guid_timeout_read_mono is None:  # first its value now, to put back at the end
            self._guid_timeout_read_mono = self._guid_timeout_reread_mono = mono_s
            self.out.param_read(self.flavour.timeout_param)
            return
        if self.guid_timeout_before is None and self._guid_timeout_tries == 0:
            if mono_s - self._guid_timeout_read_mono < self.GUID_TIMEOUT_READ_S:
                if mono_s - self._guid_timeout_reread_mono >= self.GUID_TIMEOUT_REREAD_S - 1e-9:
                    self._guid_timeout_reread_mono = mono_s  # asked again: a read, or its answer, can be lost
                    self.out.param_read(self.flavour.timeout_param)
                return  # waiting for the answer
            self._say(
                mavlink.MAV_SEVERITY_WARNING,
                f"Companion: {self.flavour.timeout_param} not read: not restored",  # (50 characters at most)
            )
        if mono_s - self._guid_timeout_sent_mono < self.GUID_TIMEOUT_RETRY_S:
            return
        if self._guid_timeout_tries >= self.GUID_TIMEOUT_TRIES:
            if self._guid_timeout_tries == self.GUID_TIMEOUT_TRIES:
                self._guid_timeout_tries += 1  # warn once
                self._say(mavlink.MAV_SEVERITY_WARNING, f"Companion: {self.flavour.timeout_param} not confirmed")
            return
        self._guid_timeout_sent_mono = mono_s
        self._guid_timeout_tries += 1
        self.out.param_set(self.flavour.timeout_param, want)

    def _gates_passed(self, now: float) -> None:
        self._say(mavlink.MAV_SEVERITY_INFO, "Companion: gates passed")
        ours = self.flavour.ours
        if self.cfg.takeoff:
            if self.flavour.stream_before_ours:
                self._finish("aborted", f"--takeoff is Copter's GUIDED takeoff: on PX4 take off, then switch to {ours}")
                return
            self.supervisor.enter(Phase.TAKEOFF, now)
            self._takeoff_engaged, self._takeoff_from_m = False, 0.0
            self._takeoff_asked_s = now
            self.out.set_mode(*self.flavour.mode_command(ours))
            self.out.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        else:
            if not self.guided_armed():
                if self.armed and (self.flavour.stream_before_ours or self.cfg.engage):
                    self.priming_since_mono, self.priming_since_s = self._mono, now
                    self._prime(now, self._mono)
                    return  # still in the gates: _prime waits (and streams, on PX4) until it is ours
                hint = "arm it and switch to" if self.flavour.stream_before_ours else "use --takeoff from the deck, or"
                self._finish("aborted", f"vehicle is not {ours} and armed ({hint} {ours})")
                return
            self.supervisor.enter(Phase.APPROACH, now)

    PRIME_S = 1.0  # vehicle seconds of stream before the call to switch (PX4 wants 1 s of it)
    ENGAGE_RETRY_S = 1.0  # vehicle seconds between requests for the mode (``engage``)

    def _prime(self, now: float, mono_s: float) -> None:
        """Armed, gates passed, not yet in our mode: wait for it for at most
        ``gate_timeout_s``. On PX4 a zero-velocity target every tick meanwhile (PX4 engages
        OFFBOARD only on a stream of more than 2 Hz that has run for a second, and ignores
        it in any other mode: the one target sent while the vehicle is not ours). The pilot
        switches, or with ``engage`` the companion asks (after PRIME_S of stream on PX4)."""
        ours = self.flavour.ours
        if self.guided_armed():
            self.priming_since_mono = None
            self._say(mavlink.MAV_SEVERITY_INFO, f"Companion: {ours}, approaching")
            self.supervisor.enter(Phase.APPROACH, now)
            return
        if not self.armed:
            self._finish("aborted", f"vehicle disarmed while waiting for {ours}")
            return
        if mono_s - self.priming_since_mono > self.cfg.gate_timeout_s:
            self._finish("aborted", f"vehicle not switched to {ours} in {self.cfg.gate_timeout_s:.0f} s")
            return
        if not math.isfinite(now):
            return
        if self.flavour.stream_before_ours:
            self.out.velocity(np.zeros(3), int(now * 1000))
            self.counts["prime_setpoints"] += 1
        ready = not self.flavour.stream_before_ours or now - self.priming_since_s >= self.PRIME_S
        if ready and not self.prime_announced:
            self.prime_announced = True  # PX4 engages OFFBOARD on a stream a second old
            self._say(mavlink.MAV_SEVERITY_INFO, f"Companion: {'engaging' if self.cfg.engage else 'switch to'} {ours}")
        if ready and self.cfg.engage and now - self._engage_sent_s >= self.ENGAGE_RETRY_S:
            self._engage_sent_s = now
            self.out.set_mode(*self.flavour.mode_command(ours))

    def _taken_by_pilot(self, what: str) -> None:
        """The vehicle left our mode, or was disarmed, in a phase the supervisor does not judge
        so (the touchdown, the takeoff once engaged): hands off at once."""
        self.supervisor.events["mode_lost"] += 1
        self.commanding = False
        self._finish("aborted", f"{what}: stopped commanding")

    TAKEOFF_RETRY_S = 1.0  # vehicle seconds between requests (mode and arm; then the takeoff)
    TAKEOFF_CLIMB_M = 0.3  # the vehicle has left the deck: the takeoff was taken
    TAKEOFF_MAX_S = 30.0  # vehicle seconds from the gates to the approach height, or abort

    def _takeoff_tick(self, now: float, k: Kinematics) -> None:
        """GUIDED and armed asked for every TAKEOFF_RETRY_S until the vehicle is both; from
        then on a vehicle that leaves either is the pilot's (stopped commanding, as in any
        phase). NAV_TAKEOFF then asked for every TAKEOFF_RETRY_S until the vehicle climbs
        TAKEOFF_CLIMB_M (a lost or refused one would leave it idling on the deck), and the
        approach height within TAKEOFF_MAX_S, or abort."""
        ours = self.flavour.ours
        height = float(k.pad_pos_ned_m[0, 2] - k.vehicle_pos_ned_m[0, 2])
        if not self.guided_armed() and self._takeoff_engaged:
            self._taken_by_pilot(f"vehicle left {ours} or disarmed during the takeoff")
            return
        if now - self.supervisor.phase_since_s > self.TAKEOFF_MAX_S:
            self._give_up_takeoff(now, f"takeoff not taken in {self.TAKEOFF_MAX_S:.0f} s", height)
            return
        if not self.guided_armed():
            if now - self._takeoff_asked_s >= self.TAKEOFF_RETRY_S - 1e-9:
                self._takeoff_asked_s = now
                self.out.set_mode(*self.flavour.mode_command(ours))
                self.out.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            return
        if not self._takeoff_engaged:
            self._takeoff_engaged, self._takeoff_from_m, self._takeoff_asked_s = True, height, -math.inf
        if height < self._takeoff_from_m + self.TAKEOFF_CLIMB_M:
            if now - self._takeoff_asked_s >= self.TAKEOFF_RETRY_S - 1e-9:
                if self._takeoff_asked_s == -math.inf:
                    self._say(mavlink.MAV_SEVERITY_INFO, f"Companion: takeoff to {self.cfg.approach_height_m:.0f} m")
                self._takeoff_asked_s = now
                self.out.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, self.cfg.approach_height_m)
            return
        if height > self.cfg.approach_height_m - 1.0:
            self.supervisor.enter(Phase.APPROACH, now)

    def _on_the_deck(self, height_m: float) -> bool:
        """Down, by the autopilot's landed state (or, where it has said nothing, the height)."""
        if self.landed_state == mavlink.MAV_LANDED_STATE_UNDEFINED:
            return height_m < self._takeoff_from_m + self.TAKEOFF_CLIMB_M
        return self.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND

    def _give_up_takeoff(self, now: float, reason: str, height_m: float) -> None:
        """A takeoff that did not get there: on the deck, stopped and disarmed (not left
        idling there); in the air, an abort (a climb-out near the deck, then the hand-back)."""
        if self.guided_armed() and not self._on_the_deck(height_m):
            self._abort(now, reason)
            return
        self.commanding = False
        if not self.guided_armed():  # never ours (or no longer): nothing to hand back or disarm
            self._finish("aborted", reason)
            return
        self._hand_to("DISARMED", now)
        self._finish("aborted", f"{reason}: stopped, disarm asked")

    def _approach_tick(self, now: float, k: Kinematics, rel: np.ndarray) -> None:
        """Hold ``approach_height_m`` over the deck's mean level (``deck_level_d_m``),
        horizontally over the pad: the hover does not ride the heave. Riding it through the
        link's delay, it swung 3-4 m peak to peak over a 1.6 m heave under 10 % loss and 50
        ms, never settled (an abort after 60 s) or began the descent climbing at 1.8 m/s,
        where training starts within 0.5 m/s of still (docs/reliability.md, "The approach
        over the deck's level")."""
        level = self.ship.deck_level_d_m()
        level = float(k.pad_pos_ned_m[0, D]) if level is None else level
        held = k.pad_pos_ned_m.copy()
        held[:, D] = level - self.cfg.approach_height_m
        still = np.array([[1.0, 1.0, 0.0]])  # the pad's horizontal motion only
        target = Kinematics(
            k.vehicle_pos_ned_m,
            k.vehicle_vel_ned_m_s,
            k.vehicle_accel_ned_m_s2,
            held,
            k.pad_vel_ned_m_s * still,
            k.pad_accel_ned_m_s2 * still,
        )
        accel = self.hold_law.accel(target, 1.0 / self.cfg.rate_hz)[0]
        self._send(accel, now)
        rel_vel = (k.vehicle_vel_ned_m_s - k.pad_vel_ned_m_s)[0]
        settled = (
            math.hypot(rel[0], rel[1]) < 1.0
            and abs(level - float(k.vehicle_pos_ned_m[0, D]) - self.cfg.approach_height_m) < 1.5
            and np.linalg.norm(rel_vel[:2]) < 0.5
        )
        if not settled:
            self.approach_ok_since_s = None
        elif self.approach_ok_since_s is None:
            self.approach_ok_since_s = now
        elif now - self.approach_ok_since_s >= self.cfg.approach_settle_s and self._deck_watched(now):
            self.supervisor.enter(Phase.LANDING, now)
            self.guidance_start_s = now
            self.law.reset(np.array([0]))
            self._dock_grid_s = None
            self._watched_deck(now)
            self._say(mavlink.MAV_SEVERITY_INFO, f"Companion: landing with {self.law.name}")

    def _touchdown(self, now: float) -> None:
        td = self.touchdown
        self._send(np.zeros(3), now)  # an acceleration target persists: cancel it first
        self.disarm_accepted = False
        self.disarm = {"requests": 0, "refusals": 0}
        self.supervisor.enter(Phase.TOUCHDOWN, now)
        self._request_disarm(now)
        self._say(mavlink.MAV_SEVERITY_INFO, f"Companion: touchdown, d_xy {td.d_xy:.2f} m")
        self.commanding = False

    def _soft(self) -> bool:
        td = self.touchdown
        return td is not None and td.v_rel_z <= 0.5 and td.d_xy <= 0.5

    CLIMB_OUT_HEIGHT_M = 3.0  # over the pad's last fix: clear of a heaving deck (the paper's: +-1 m)
    CLIMB_OUT_MAX_S = 6.0  # vehicle seconds; then hand back wherever it is

    def _abort(self, now: float, reason: str) -> None:
        self._say(mavlink.MAV_SEVERITY_CRITICAL, f"Abort: {reason}"[:50])
        near_deck = self._height_over_last_fix() < self.CLIMB_OUT_HEIGHT_M
        airborne = self.landed_state != mavlink.MAV_LANDED_STATE_ON_GROUND
        phases = (Phase.TAKEOFF, Phase.APPROACH, Phase.LANDING)
        if self.guided_armed() and near_deck and airborne and self.supervisor.phase in phases:
            # Handed back here, the autopilot's hold (LOITER) keeps its height over the sea,
            # and the deck rose into a vehicle aborted 0.3 m over it at 1.2 m/s (fault matrix).
            self.abort_reason = reason
            self.supervisor.enter(Phase.CLIMB_OUT, now)
            self._climb_out_tick(now)
            return
        self._hand_back(now, reason)

    def _hand_back(self, now: float, reason: str) -> None:
        if self.guided_armed():
            self._send(np.array([0.0, 0.0, -1.0]), now)  # climb away from the deck
        self._hand_to(self.flavour.local_name(self.cfg.handback_mode), now)
        self._finish("aborted", reason)

    HANDBACK_RETRY_S = 0.5  # vehicle seconds between requests (the hand-back's mode, or the disarm)
    HANDBACK_CONFIRM_S = 3.0  # ... until the HEARTBEAT shows it taken

    def _hand_to(self, mode: str, now: float) -> None:
        """After the end, hand the vehicle to the autopilot's ``mode`` (this dialect's name;
        ``DISARMED``: the disarm of a vehicle on the deck): asked for now and again every
        HANDBACK_RETRY_S until a HEARTBEAT shows it taken, for HANDBACK_CONFIRM_S
        (:meth:`_confirm_handback`, on the ticks after the end; the process runs on while
        :attr:`handing_back`). A mode hand-back is taken once the vehicle is out of ours in
        any mode (the pilot's, a failsafe's: theirs, not asked for again) or disarmed. A lost
        or refused request would leave a Copter braked in GUIDED with nobody commanding it,
        or armed and idling on the deck."""
        self.handback = {"mode": mode, "requests": 0, "confirmed": None, "mode_after": None}
        self._handback_since_s = now
        self._request_handback(now)

    def _request_handback(self, now: float) -> None:
        assert self.handback is not None
        if self.handback["mode"] == "DISARMED":  # (not the touchdown's disarms: those are counted there)
            self.out.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        else:
            self.out.set_mode(*self.flavour.mode_command(self.handback["mode"]))
        self.handback["requests"] += 1
        self._handback_sent_s = now

    @property
    def handing_back(self) -> bool:
        """A hand-back asked for and not yet shown by the autopilot (nor given up on)."""
        return self.handback is not None and self.handback["confirmed"] is None

    def _confirm_handback(self, now: float) -> None:
        if not self.handing_back or not math.isfinite(now):
            return
        assert self.handback is not None
        if not math.isfinite(self._handback_since_s):  # asked for before the clock ran
            self._handback_since_s = self._handback_sent_s = now
        disarm = self.handback["mode"] == "DISARMED"
        if not self.armed or not self.flavour.is_ours(self.mode):
            # disarmed; or out of our mode: the hand-back's, or the pilot's or a failsafe's
            # (theirs: a disarm is not asked for under the pilot either)
            self.handback["confirmed"] = True
            self.handback["mode_after"] = "DISARMED" if not self.armed else self.flavour.mode_name(self.mode)
        elif now - self._handback_since_s >= self.HANDBACK_CONFIRM_S - 1e-9:
            if disarm:  # refused on the deck: the autopilot's LAND disarms on its own detector
                self._say(mavlink.MAV_SEVERITY_WARNING, "Companion: disarm not taken: handing to LAND")
                self._hand_to(self.flavour.local_name("LAND"), now)
                return
            self.give_up_handback()
        elif now - self._handback_sent_s >= self.HANDBACK_RETRY_S - 1e-9:
            self._request_handback(now)

    def give_up_handback(self) -> None:
        """No more asking (the hand-back's time, or the process's, is up): the pilot is told."""
        if self.handing_back:
            assert self.handback is not None
            self.handback["confirmed"] = False
            self._say(mavlink.MAV_SEVERITY_CRITICAL, f"Companion: {self.handback['mode']} not taken: take over")

    RESTORE_RETRY_S = 0.5  # wall seconds between PARAM_SETs of the value before ours...
    RESTORE_CONFIRM_S = 3.0  # ... until the autopilot echoes it

    @property
    def timeout_to_restore(self) -> bool:
        """Ours was asked for (echoed or not: the autopilot may hold it, and stores it) over a
        known other value, and nothing has yet been done to put that back."""
        before, want = self.guid_timeout_before, self.setpoint_timeout_s()
        asked = self._guid_timeout_tries > 0 and want is not None
        return self.restore is None and before is not None and asked and abs(before - want) >= 1e-3

    def _restore_timeout(self, mono_s: float) -> None:
        """After the hand-back, put the setpoint timeout back to its value before ours:
        ArduPilot and PX4 store a PARAM_SET, so a Copter would keep 0.3 s for its next
        flights, in GUIDED under any other companion or ground station. Asked for every
        RESTORE_RETRY_S until the autopilot echoes it, for RESTORE_CONFIRM_S (wall seconds:
        the vehicle clock may not run); the process runs on while :attr:`winding_up`.
        Nothing to do where it was never changed, or never read."""
        if self.timeout_to_restore:
            assert self.guid_timeout_before is not None
            value = self.guid_timeout_before
            self.restore = {"param": self.flavour.timeout_param, "value": value, "requests": 0, "confirmed": None}
            self._restore_since_mono = mono_s
        if not self.restoring:
            return
        if mono_s - self._restore_since_mono >= self.RESTORE_CONFIRM_S - 1e-9:
            self.give_up_restore()
        elif mono_s - self._restore_sent_mono >= self.RESTORE_RETRY_S - 1e-9:
            self._request_restore(mono_s)

    def _request_restore(self, mono_s: float) -> None:
        assert self.restore is not None
        self.out.param_set(self.restore["param"], self.restore["value"])
        self.restore["requests"] += 1
        self._restore_sent_mono = mono_s

    @property
    def restoring(self) -> bool:
        """The setpoint timeout's old value asked for and not yet echoed (nor given up on)."""
        return self.restore is not None and self.restore["confirmed"] is None

    def give_up_restore(self) -> None:
        """No more asking (the restore's time, or the process's, is up; or the process is
        stopped). One last request where none was made yet, but only for a vehicle no longer
        ours: under our command the short timeout is the safe one. The pilot is told."""
        if self.timeout_to_restore and not self.guided_armed():
            self._restore_timeout(self._mono)  # creates it, sends the first request
        if self.restoring or self.timeout_to_restore:
            param, want = self.flavour.timeout_param, self.setpoint_timeout_s()
            was = self.guid_timeout_before
            if self.restore is not None:
                self.restore["confirmed"] = False
            self._say(mavlink.MAV_SEVERITY_WARNING, f"Companion: {param} left at {want:g} s, was {was:g}")

    @property
    def winding_up(self) -> bool:
        """After the outcome, still at work: a hand-back unconfirmed, or the setpoint timeout
        not yet put back (or about to be: a hand-back just taken)."""
        return self.handing_back or self.restoring or self.timeout_to_restore

    def time_out(self, reason: str) -> None:
        """The process's own time limit, by phase: an approach or a landing aborts (a
        climb-out near the deck, then the hand-back); a climb-out runs on to its own end; a
        touchdown is handed to LAND; a takeoff is given up (disarmed on the deck); before any
        of them, nothing was commanded."""
        now = self.clock.now(self._mono)
        phase = self.supervisor.phase
        if not (math.isfinite(now) and self.guided_armed()) or phase == Phase.GATES:
            self._finish("aborted", reason)
        elif phase == Phase.TAKEOFF:
            height = self._height_over_last_fix()
            self._give_up_takeoff(now, reason, height if math.isfinite(height) else 0.0)
        elif phase == Phase.TOUCHDOWN:
            self._hand_to(self.flavour.local_name("LAND"), now)
            self._finish("aborted", reason)
        elif phase != Phase.CLIMB_OUT:
            self._abort(now, reason)

    def _height_over_last_fix(self) -> float:
        """The vehicle's height over the pad's last beacon fix (inf without either)."""
        last = self.ship.last
        d = self.vehicle.pos[2]
        return math.inf if last is None or not math.isfinite(d) else float(last.pos_ned_m[2] - d)

    def _climb_out_tick(self, now: float) -> None:
        """An abort near the deck: a velocity target up (the hold's: 1 m/s plus the deck's
        rise at its last fix, with the pad horizontally), flown by the autopilot on its own
        state, until CLIMB_OUT_HEIGHT_M over the pad's last fix or CLIMB_OUT_MAX_S; then the
        hand-back. The pilot taking the vehicle (a mode change, a disarm) ends it at once."""
        if not self.guided_armed():
            self.commanding = False
            struck = self._deck_strike()
            if struck is not None:
                self.touchdown = struck
                self._finish(
                    "aborted",
                    f"{self.abort_reason}; the deck struck the vehicle during the climb-out ({struck.v_rel_z:.2f} m/s)",
                )
                return
            left = "was disarmed" if not self.armed else f"left {self.flavour.ours}"
            self._finish("aborted", f"{self.abort_reason}; vehicle {left} during the climb-out")
            return
        height = self._height_over_last_fix()
        if height >= self.CLIMB_OUT_HEIGHT_M or now - self.supervisor.phase_since_s >= self.CLIMB_OUT_MAX_S:
            self._hand_back(now, f"{self.abort_reason}; climbed out to {height:.1f} m over the deck")
            return
        self._send_velocity(self.hold_velocity(None, clearance_m=self.CLIMB_OUT_HEIGHT_M), now)

    def _deck_strike(self) -> Touchdown | None:
        """A climb-out ended by a disarm on the deck (the autopilot's crash disarm, or
        landed): the deck rose into the vehicle while it climbed away. Its impact is the
        one it was struck with (``_contact_sample``), and its verdict "abort", so the
        summary says the companion was aborting on fresh data when it was struck."""
        near = self.last_height_m < self.FALSE_CONTACT_M or self.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
        if self.armed or not near or not self.recent_samples:
            return None
        return replace(self._touchdown_from(self._contact_sample(list(self.recent_samples))), verdict="abort")

    def _finish(self, outcome: str, reason: str) -> None:
        self.outcome = outcome
        self.reason = reason
        self.supervisor.enter(Phase.DONE if outcome in ("landed", "crashed") else Phase.ABORTED, math.nan)
        self.log(f"companion: {outcome}: {reason}")

    def _send(self, accel: np.ndarray, now: float) -> None:
        """An acceleration target (guidance, approach, abort), within the action limits. It
        drives the inner-loop model from when it should be on board: a round trip on the
        vehicle clock, which lags the vehicle by the downlink."""
        accel = np.clip(np.asarray(accel, float), -ACCEL_LIMIT_NED_M_S2, ACCEL_LIMIT_NED_M_S2)
        if self._emit(self.out.setpoint, "setpoints", accel, now) and self.vehicle.model is not None:
            self.vehicle.model.command(now + (self.round_trip.estimate_s() or 0.0), accel)

    def _send_velocity(self, vel: np.ndarray, now: float) -> None:
        """A velocity target (holds): the autopilot's own loop flies it, not the model's."""
        if self.vehicle.model is not None:
            self.vehicle.model.reset()
        self._emit(self.out.velocity, "velocity_setpoints", np.asarray(vel, float), now)

    def _emit(self, send, counter: str, values: np.ndarray, now: float) -> bool:
        """Send a target while the vehicle is ours (GUIDED or OFFBOARD, armed); never a non-finite one.
        Whether it was sent; a vehicle not ours leaves the inner-loop model not knowing what
        is flown."""
        if not self.guided_armed() or not np.all(np.isfinite(values)):
            if self.vehicle.model is not None:
                self.vehicle.model.reset()
            return False
        send(values, int(now * 1000) if math.isfinite(now) else 0)
        self.counts[counter] += 1
        self.commanding = True
        return True

    HOLD_TEXT_PERIOD_S = 1.0  # a hold's STATUSTEXT: when its cause changes, else once a second

    def _say_hold(self, reason: str, now_s: float) -> None:
        """Tell the ground station of a hold, not at the 10 Hz it is commanded: when it
        begins or its cause changes (its numbers aside), else once every HOLD_TEXT_PERIOD_S."""
        cause = re.sub(r"\d+(\.\d+)?", "#", reason)
        said = self._hold_said
        if said is None or said[0] != cause or now_s - said[1] >= self.HOLD_TEXT_PERIOD_S:
            self._say(mavlink.MAV_SEVERITY_WARNING, f"Hold: {reason}")
            self._hold_said = (cause, now_s)

    def _say(self, severity: int, text: str) -> None:
        self.out.status(severity, text[:50])
        self.log(text)

    def summary(self, policy: str = "") -> dict[str, Any]:
        td = self.touchdown
        out: dict[str, Any] = {"outcome": self.outcome or "aborted", "reason": self.reason}
        for key in ("v_dz", "v_rel_z", "d_xy", "ttc"):
            out[key] = None if td is None or self.outcome == "aborted" else float(getattr(td, key))
        # what the last command before contact was built on: a blind descent shows here
        out["at_touchdown"] = (
            None
            if td is None
            else {
                "vehicle_age_s": td.vehicle_age_s if math.isfinite(td.vehicle_age_s) else None,
                "ship_age_s": td.ship_age_s if math.isfinite(td.ship_age_s) else None,
                "verdict": td.verdict,
                "impact_from": td.impact_from,
            }
        )
        # touchdowns read from the estimates that the vehicle then flew clear of: none, or a
        # contact it left again (the outcome above is the last contact's)
        out["contacts_not_held"] = [dict(c) for c in self.contacts_not_held]
        # the autopilot's word on the touchdown: landed state, disarm accepted, disarmed, or
        # None (the estimates' touchdown stood unconfirmed after CONFIRM_S); its disarms
        out["touchdown_confirmed_by"] = self.confirmed_by if td is not None else None
        out["disarm"] = dict(self.disarm)
        out["guidance"] = self.cfg.guidance
        out["policy"] = policy
        out["safety_events"] = dict(self.supervisor.events)
        out["autopilot"] = self.flavour.name  # ardupilot (GUIDED) or px4 (OFFBOARD), from its HEARTBEAT
        # the mode (or DISARMED) handed to, its requests, whether taken and the mode then (None: none)
        out["handback"] = dict(self.handback) if self.handback is not None else None
        out["guid_timeout_s"] = self.guid_timeout_confirmed  # GUID_TIMEOUT or COM_OF_LOSS_T; None: not confirmed
        out["guid_timeout_before_s"] = self.guid_timeout_before  # its value before ours; None: unread
        out["guid_timeout_restore"] = dict(self.restore) if self.restore is not None else None
        out["round_trip_s"] = self.round_trip.estimate_s()  # TIMESYNC, vehicle seconds (None: no echo)
        out["lead_s"] = self.lead_s()
        out["accel_model"] = self.cfg.accel_model  # the acceleration carried by the inner-loop model
        # the landing's seconds flown by the policy file's descent law (None: the law flown has none)
        law = self.descent_law
        out["descent_law_s"] = None if law is None else float(law.flown_steps[0]) / self.cfg.rate_hz
        out["dock_s"] = None if self.dock is None else float(self.dock.flown_steps[0]) / self.cfg.rate_hz  # of those
        out["follow_s"] = None if self.dock is None else float(self.dock.follow_steps[0]) / self.cfg.rate_hz  # of those
        out["dock_loop_delay_s"] = None if self.dock is None else float(self.dock.loop_delay_s[0])  # the last told
        out["messages"] = dict(self.counts, rejected_vehicle=self.vehicle.rejected, rejected_ship=self.ship.rejected)
        return out
