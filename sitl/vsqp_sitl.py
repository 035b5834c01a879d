"""`python sitl/vsqp_sitl.py` / `vsqp-sitl`: the VSQP + ship MAVLink simulator.

It behaves like an ArduCopter SITL on the VSQP in hover mode (vehicle: sysid 1, compid 1)
plus a ship landing beacon (sysid 17), on the same links:

    vsqp-sitl [--out udp:127.0.0.1:14550 ...] [--master udpin:0.0.0.0:14551 ...]
              [--ship paper|paper-train|spectral:HS,TP|seastate:N|csv:FILE] [--model 6|4]
              [--physics-hz 100] [--speedup K] [--start airborne|deck] [--wind A]
              [--sensor-noise K] [--seed S] [--tlog FILE] [--truth-log FILE]
              [--signing-key FILE] [--config sitl.yaml] [--duration S] [--beacon-offset-d M]

``--out`` sends to that address and takes replies from it (MAVProxy's and ArduPilot's
``--out``): ``udp:H:P`` is pymavlink's ``udpout``; ``tcp:H:P`` connects out. ``--master``
adds endpoints that wait for clients (``udpin:``, ``tcpin:``). Time is simulated: with
``--speedup K`` the world runs K times faster than the wall clock, messages are stamped
in simulated time, and ``SIM_SPEEDUP`` tells clients (as ArduPilot's SITL does). A
stall of the process (a busy machine) is made up after it; the stalls are counted
(``StallCounter``).

Streams (rates per link, changed by MAV_CMD_SET_MESSAGE_INTERVAL, one-off by
MAV_CMD_REQUEST_MESSAGE): see ``DEFAULT_RATES_HZ``. The physics and the autopilot are
``sitl.autopilot``; this module is sockets, clock, streams and parameters only.
"""

from __future__ import annotations

import argparse
import math
import os
import select
import signal
import struct
import sys
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
import pymap3d  # noqa: E402
import yaml  # noqa: E402
from pymavlink import mavutil  # noqa: E402

if __package__ in (None, ""):  # run as a script: python sitl/vsqp_sitl.py
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl.autopilot import FORCE_DISARM_MAGIC, GRAVITY_M_S2, MODES, Autopilot, Params  # noqa: E402
from sitl.ship import RecordedShip, TabulatedShip, load_record_csv, make_ship  # noqa: E402
from vsqp_common.config import strict_from_dict  # noqa: E402
from vsqp_common.files import write_json_atomic  # noqa: E402
from vsqp_common.px4_modes import COPTER_TO_PX4, PX4_TO_COPTER, px4_custom_mode, px4_mode_name, px4_name_of  # noqa: E402
from vsqp_common.signing import counters, harden, read_key_file  # noqa: E402
from vsqp_common.trace import STATE_FIELDS  # noqa: E402

VEHICLE_SYSID = 1
VEHICLE_COMPID = 1
SHIP_SYSID = 17
SHIP_COMPID = 1

mavlink: Any = None  # the MAVLink 2 dialect module, bound by _mavlink2()


def _mavlink2():
    """Bind the ardupilotmega dialect with MAVLink 2 framing (signing needs it)."""
    global mavlink
    os.environ["MAVLINK20"] = "1"
    mavutil.set_dialect("ardupilotmega")
    mavlink = mavutil.mavlink
    return mavlink


_mavlink2()

# Default stream rates of the vehicle (Hz), per link; 0 = off until requested.
DEFAULT_RATES_HZ = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "SYSTEM_TIME": 1.0,
    "LOCAL_POSITION_NED": 10.0,
    "GLOBAL_POSITION_INT": 10.0,
    "ATTITUDE": 10.0,
    "HIGHRES_IMU": 10.0,
    "SCALED_IMU": 0.0,  # milli-g: what ArduPilot on a 1 MB board has in HIGHRES_IMU's place
    "EXTENDED_SYS_STATE": 2.0,
    "POSITION_TARGET_LOCAL_NED": 4.0,
    "HOME_POSITION": 0.2,
    "GPS_GLOBAL_ORIGIN": 0.2,
}
STREAMABLE = set(DEFAULT_RATES_HZ) | {"AUTOPILOT_VERSION"}
MAX_RATE_HZ = 400.0


TRUTH_FIELDS = ("wall_s", "t_s", "mode", "armed", *STATE_FIELDS)


class StallCounter:
    """The SITL's stalls: times it fell more than STALL_S (wall) behind its speed-up, and
    the wall seconds of the worst lag of each, summed. One stall lasts until it is back on
    schedule. After a stall the SITL makes the time up, flat out; the companion's clock ran
    on meanwhile and waits for the vehicle's, so either way its setpoints pause for about
    the stall times the speed-up (docs/reliability.md, "A lift-off at 10x")."""

    STALL_S = 0.05

    def __init__(self) -> None:
        self.stalls = 0
        self.stalled_wall_s = 0.0
        self._worst_s: float | None = None  # the lag of the stall under way (None: on schedule)

    def update(self, behind_s: float) -> None:
        if self._worst_s is None:
            if behind_s > self.STALL_S:
                self.stalls += 1
                self._worst_s = behind_s
            return
        if behind_s <= 0.0:
            self.stalled_wall_s += self._worst_s
            self._worst_s = None
        else:
            self._worst_s = max(self._worst_s, behind_s)

    def total_s(self) -> float:
        """The stalls' wall seconds, the one under way included."""
        return self.stalled_wall_s + (self._worst_s or 0.0)


class SitlConfigError(ValueError):
    """A bad SITL option or config file; the message names it."""


@dataclass(frozen=True)
class SitlConfig:
    """Every SITL setting; the YAML ``--config`` holds the same keys."""

    out: tuple[str, ...] = ("udp:127.0.0.1:14550",)
    master: tuple[str, ...] = ()
    ship: str = "paper"
    model: int = 6
    physics_hz: float = 100.0
    speedup: float = 1.0
    start: str = "airborne"
    start_height_m: float = 10.0
    wind: float = 0.0
    model_gain: float = 1.0  # vehicle-model fault: delivered / commanded acceleration
    model_lag_s: float = 0.0  # vehicle-model fault: extra command delay
    autopilot: str = "ardupilot"  # the dialect spoken: ardupilot (Copter) or px4 (sitl.autopilot)
    sensor_noise: float = 0.0
    seed: int = 0
    tlog: str | None = None
    truth_log: str | None = None  # CSV of the ground truth at every physics step (TRUTH_FIELDS)
    signing_key: str | None = None
    report_json: str | None = None  # touchdowns and counters, rewritten atomically at each touchdown and at exit
    ship_rate_hz: float = 10.0
    beacon_offset_d_m: float = 0.0  # the beacon puts the pad this far below the deck (a survey or lever-arm error)
    origin_lat_deg: float = 51.9
    origin_lon_deg: float = 3.5
    deck_alt_m: float = 5.0
    duration_s: float | None = None
    max_episode_s: float = 3600.0
    wait_for_client: bool = False  # hold the clock at 0 (heartbeats only) until a client speaks
    highres_imu: bool = True  # False: a build without HIGHRES_IMU (ArduPilot's boards of 1 MB flash)
    stream_rates_hz: dict[str, float] | None = None  # per-message default rates, e.g. {ATTITUDE: 4}

    def __post_init__(self) -> None:
        if self.model not in (4, 6):
            raise SitlConfigError(f"--model must be 4 or 6, got {self.model}")
        if not (self.physics_hz > 0 and math.isfinite(self.physics_hz)):
            raise SitlConfigError(f"--physics-hz must be positive, got {self.physics_hz}")
        ratio = self.physics_hz / 10.0
        if abs(ratio - round(ratio)) > 1e-9:
            raise SitlConfigError(f"--physics-hz {self.physics_hz} is not a multiple of the 10 Hz guidance rate")
        if not (0.1 <= self.speedup <= 1000):
            raise SitlConfigError(f"--speedup must be in [0.1, 1000], got {self.speedup}")
        if not 0.5 <= self.model_gain <= 2.0:
            raise SitlConfigError(f"--model-gain must be in [0.5, 2], got {self.model_gain}")
        if not 0.0 <= self.model_lag_s <= 0.5:
            raise SitlConfigError(f"--model-lag must be in [0, 0.5] s, got {self.model_lag_s}")
        if self.autopilot not in ("ardupilot", "px4"):
            raise SitlConfigError(f"--autopilot must be ardupilot or px4, got {self.autopilot!r}")
        if not abs(self.beacon_offset_d_m) <= 1.0:
            raise SitlConfigError(f"--beacon-offset-d must be within 1 m, got {self.beacon_offset_d_m}")
        if self.start not in ("airborne", "deck"):
            raise SitlConfigError(f"--start must be airborne or deck, got {self.start!r}")
        if not self.out and not self.master:
            raise SitlConfigError("no link: give --out or --master")
        for name, hz in (self.stream_rates_hz or {}).items():
            if name not in DEFAULT_RATES_HZ or not (isinstance(hz, int | float) and 0 <= hz <= MAX_RATE_HZ):
                raise SitlConfigError(
                    f"stream_rates_hz: {name}: need one of {sorted(DEFAULT_RATES_HZ)} at 0-{MAX_RATE_HZ:g} Hz"
                )


def load_sitl_config(path: str | Path, **overrides: Any) -> SitlConfig:
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise SitlConfigError(f"{path}: {exc}") from None
    if not isinstance(data, dict):
        raise SitlConfigError(f"{path}: expected a mapping of SITL options")
    data = {**data, **overrides}
    for key in ("out", "master"):
        if isinstance(data.get(key), str):
            data[key] = [data[key]]
    return strict_from_dict(SitlConfig, data, str(path), SitlConfigError)


def make_sitl_ship(spec: str, horizon_s: float, seed: int):
    """The SITL's ship: one seeded episode of a scenario (``sitl.ship.make_ship``); a
    recorded one replays a gap-free stretch, as long as asked, at most the longest segment."""
    try:
        if spec.startswith("csv:"):
            record = load_record_csv(spec[4:])
            ship = RecordedShip(1, record, min(horizon_s, 0.999 * float(record.segment_durations_s().max())))
        else:
            ship = make_ship(spec, 1, horizon_s)
    except ValueError as exc:
        raise SitlConfigError(f"--ship: {exc}") from None
    ship.reset(np.array([0]), np.random.default_rng(seed).random((1, ship.n_uniforms)))
    return ship


class TangentPlane:
    """Local NED <-> geodetic around the origin, linearised once with pymap3d.

    The pad and the vehicle stay within a few hundred metres of the origin, where the
    curvature terms left out are below 2 mm; the exact conversion per message (pymap3d's
    iterative ``ecef2geodetic``) would cost more than the whole physics step.
    """

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float):
        self.origin = (lat_deg, lon_deg, alt_m)
        lat_n, _, _ = pymap3d.ned2geodetic(1.0, 0.0, 0.0, lat_deg, lon_deg, alt_m)
        _, lon_e, _ = pymap3d.ned2geodetic(0.0, 1.0, 0.0, lat_deg, lon_deg, alt_m)
        self.deg_per_m_north = lat_n - lat_deg
        self.deg_per_m_east = lon_e - lon_deg

    def geodetic(self, ned: np.ndarray) -> tuple[float, float, float]:
        lat0, lon0, alt0 = self.origin
        return (
            lat0 + float(ned[0]) * self.deg_per_m_north,
            lon0 + float(ned[1]) * self.deg_per_m_east,
            alt0 - float(ned[2]),
        )


class Link:
    """One MAVLink endpoint with encoders for the vehicle and the ship beacon."""

    def __init__(self, device: str, key: bytes | None, link_id: int, sim: Sitl):
        self.device = device
        kind, _, rest = device.partition(":")
        target = {"udp": "udpout", "tcp": "tcp"}.get(kind, kind) + ":" + rest
        if kind not in ("udp", "tcp", "udpout", "udpin", "tcpin"):
            raise SitlConfigError(f"unsupported link {device!r}: use udp:, tcp:, udpin:, udpout: or tcpin:")
        try:
            self.conn = mavutil.mavlink_connection(
                target, source_system=VEHICLE_SYSID, source_component=VEHICLE_COMPID, robust_parsing=True
            )
        except OSError as exc:
            raise SitlConfigError(f"cannot open link {device!r}: {exc}") from None
        self.vehicle = self.conn.mav
        self.ship = mavlink.MAVLink(self.conn, srcSystem=SHIP_SYSID, srcComponent=SHIP_COMPID)
        self.ship.robust_parsing = True
        self.sim = sim
        self.signed = key is not None
        if key is not None:
            # Outgoing signed on both encoders; incoming unsigned packets are refused.
            self.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None, link_id=link_id)
            harden(self.conn.mav)  # verify before the replay rules; count every refusal
            self.ship.signing.secret_key = key
            self.ship.signing.sign_outgoing = True
            self.ship.signing.link_id = link_id
            self.ship.signing.timestamp = self.vehicle.signing.timestamp
        # per-link stream intervals (s) and next due times (sim s)
        rates = {**DEFAULT_RATES_HZ, **(sim.cfg.stream_rates_hz or {})}
        if not sim.cfg.highres_imu:
            rates["HIGHRES_IMU"] = 0.0
        self.default_hz = rates
        self.interval_s = {name: (1.0 / hz if hz > 0 else 0.0) for name, hz in rates.items()}
        self.next_due_s = {name: 0.0 for name in DEFAULT_RATES_HZ}
        self.ship_next_s = {"HEARTBEAT": 0.0, "GLOBAL_POSITION_INT": 0.0, "ATTITUDE": 0.0}
        self.next_any_s = 0.0  # earliest due time of any stream on this link

    def fileno(self) -> int | None:
        port = getattr(self.conn, "port", None)
        try:
            return port.fileno() if port is not None else None
        except (OSError, ValueError):
            return None

    def send(self, encoder, msg) -> None:
        try:
            buf = msg.pack(encoder)
            self.conn.write(buf)
        except (OSError, ConnectionError):
            self.sim.counters["send_errors"] += 1
            return
        self.sim.log_packet(buf)

    def poll(self):
        """All messages waiting on this link (non-blocking), bad data included."""
        out = []
        fd = self.fileno()
        if fd is not None and not getattr(self.conn, "buf", b""):
            try:  # a zero-timeout select is far cheaper than a recvfrom that fails
                if not select.select([fd], [], [], 0)[0]:
                    return out
            except (OSError, ValueError):
                pass
        for _ in range(1000):
            try:
                msg = self.conn.recv_msg()
            except (OSError, ConnectionError, mavutil.mavlink.MAVError, struct.error, ValueError, IndexError):
                self.sim.counters["bad_packets"] += 1
                continue
            if msg is None:
                break
            out.append(msg)
        return out

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass


class Sitl:
    """The simulator: one autopilot, one ship, N links, a simulated clock."""

    def __init__(self, cfg: SitlConfig):
        self.cfg = cfg
        params = Params.for_dialect(cfg.autopilot)
        params.values["SIM_SPEEDUP"] = float(cfg.speedup)
        params.values["SIM_WIND_SPD"] = float(cfg.wind)
        params.values["SIM_NOISE"] = float(cfg.sensor_noise)
        params.values["SIM_MDL_GAIN"] = float(cfg.model_gain)
        params.values["SIM_MDL_LAG"] = float(cfg.model_lag_s)
        self.physics_dt_s = 1.0 / cfg.physics_hz
        self.ship = TabulatedShip(make_sitl_ship(cfg.ship, cfg.max_episode_s, cfg.seed), self.physics_dt_s)
        self.ap = Autopilot(
            self.ship, cfg.model, self.physics_dt_s, cfg.start, cfg.start_height_m, params, cfg.seed, cfg.autopilot
        )
        self.rng = np.random.default_rng(cfg.seed + 1)
        self.plane = TangentPlane(cfg.origin_lat_deg, cfg.origin_lon_deg, cfg.deck_alt_m)
        self.boot_wall_s = time.time()
        self.counters = {
            "bad_packets": 0,
            "foreign_packets": 0,
            "rejected_setpoints": 0,
            "nonfinite_setpoints": 0,
            "setpoints": 0,
            "send_errors": 0,
            "commands": 0,
        }
        self.stall = StallCounter()
        self.tlog = open(cfg.tlog, "ab") if cfg.tlog else None  # noqa: SIM115 (closed in close())
        self.truth = open(cfg.truth_log, "w", buffering=1) if cfg.truth_log else None  # noqa: SIM115 (likewise)
        if self.truth is not None:
            self.truth.write(",".join(TRUTH_FIELDS) + "\n")
        key = read_key_file(cfg.signing_key) if cfg.signing_key else None  # KeyFileError: main reports it
        self.links: list[Link] = []
        try:
            for i, dev in enumerate((*cfg.out, *cfg.master)):
                self.links.append(Link(dev, key, i, self))
        except Exception:
            self.close()
            raise
        self.stop = False
        self.beacon_muted_until_s = -1.0

    # --- time and logging -----------------------------------------------------------

    @property
    def t_s(self) -> float:
        return self.ap.t_s

    @property
    def time_boot_ms(self) -> int:
        return int(self.ap.t_s * 1000.0)

    def time_usec(self) -> int:
        return int((self.boot_wall_s + self.ap.t_s) * 1e6)

    def log_packet(self, buf: bytes) -> None:
        if self.tlog is not None:
            self.tlog.write(struct.pack(">Q", self.time_usec()) + bytes(buf))
            self.tlog.flush()

    def log_truth(self) -> None:
        """One row of the truth log (``TRUTH_FIELDS``): the wall time the state was made
        and sent at, the simulated time, the mode, the vehicle's and the pad's position,
        velocity and acceleration (NED) and the acceleration the autopilot flew."""
        if self.truth is None:
            return
        ap = self.ap
        values = (ap.pos_ned_m, ap.vel_ned_m_s, ap.accel_ned_m_s2, *(x[0] for x in ap.pad), ap.accel_des_ned_m_s2)
        numbers = ",".join(f"{x:.6g}" for x in np.concatenate(values).tolist())
        self.truth.write(f"{time.time():.4f},{ap.t_s:.4f},{ap.mode},{int(ap.armed)},{numbers}\n")

    def report(self) -> dict[str, Any]:
        """Ground truth of the run: every touchdown, the packet counters, signing refusals."""
        sign = [counters(link.conn.mav) for link in self.links if link.signed]
        return {
            "t_s": self.t_s,
            "touchdowns": [asdict(td) for td in self.ap.touchdowns],
            "counters": dict(self.counters),
            "stalls": self.stall.stalls,
            "stalled_wall_s": round(self.stall.total_s(), 4),
            "signing": {k: sum(c[k] for c in sign) for k in sign[0]} if sign else None,
        }

    def write_report(self, durable: bool = False) -> None:
        """The report, rewritten at each touchdown without an fsync (the loop must not wait
        on the disk: vsqp_common.files.write_text_atomic) and at the close with one."""
        if self.cfg.report_json:
            try:
                write_json_atomic(self.cfg.report_json, self.report(), durable=durable)
            except OSError as exc:
                print(f"vsqp-sitl: cannot write {self.cfg.report_json}: {exc}", file=sys.stderr)

    def close(self) -> None:
        self.write_report(durable=True)
        for link in self.links:
            link.close()
        self.links = []
        for f in (self.tlog, self.truth):
            if f is not None:
                f.close()
        self.tlog = self.truth = None

    # --- the loop -------------------------------------------------------------------

    def wait_for_client(self) -> None:
        """Simulated time stands still, with a vehicle HEARTBEAT each wall second, until
        a valid packet arrives: a landing then starts at the same ship phase every run,
        however long the client took to start."""
        fds = [fd for fd in (link.fileno() for link in self.links) if fd is not None]
        next_beat = 0.0
        while not self.stop:
            if time.monotonic() >= next_beat:
                for link in self.links:
                    self.send_message(link, "HEARTBEAT")
                next_beat = time.monotonic() + 1.0
            try:
                select.select(fds, [], [], 0.05)
            except (OSError, ValueError):
                time.sleep(0.05)
            for link in self.links:
                msgs = [m for m in link.poll() if m.get_type() != "BAD_DATA"]
                for msg in msgs:
                    self.handle(link, msg)
                if msgs:
                    return

    def run(self) -> None:
        """Run until stopped (signal, or ``duration_s`` of simulated time)."""
        if self.cfg.wait_for_client:
            self.wait_for_client()
        wall0 = time.monotonic()
        sim0 = self.t_s
        try:
            while not self.stop:
                if self.cfg.duration_s is not None and self.t_s >= self.cfg.duration_s:
                    break
                self.tick()
                speedup = self.ap.params["SIM_SPEEDUP"]
                deadline = wall0 + (self.t_s - sim0) / speedup
                self.stall.update(time.monotonic() - deadline)
                self.wait_until(deadline)
        finally:
            self.close()

    def wait_until(self, deadline: float) -> None:
        """Sleep until the wall-clock deadline, waking for incoming packets."""
        fds = [fd for fd in (link.fileno() for link in self.links) if fd is not None]
        while not self.stop:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            if not fds:
                time.sleep(remaining)
                return
            try:
                ready, _, _ = select.select(fds, [], [], remaining)
            except (OSError, ValueError):
                time.sleep(min(remaining, 0.001))
                return
            if ready:
                self.receive()

    def tick(self) -> None:
        self.receive()
        contacts = len(self.ap.touchdowns)
        self.ap.step(self.physics_dt_s)
        self.log_truth()
        if len(self.ap.touchdowns) != contacts:
            self.write_report()
        self.send_events()
        self.send_streams()

    # --- receiving ------------------------------------------------------------------

    def receive(self) -> None:
        for link in self.links:
            for msg in link.poll():
                self.handle(link, msg)

    def handle(self, link: Link, msg) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.counters["bad_packets"] += 1
            return
        target_sys = getattr(msg, "target_system", None)
        if (
            target_sys != VEHICLE_SYSID
            and msg.get_srcSystem() not in (VEHICLE_SYSID, SHIP_SYSID)
            or msg.get_srcComponent() != VEHICLE_COMPID
            and target_sys in (None, 0)
        ):
            self.route(link, msg)  # MAVLink routing, as ArduPilot forwards between its links
        if target_sys not in (None, 0, VEHICLE_SYSID):
            self.counters["foreign_packets"] += 1
            return
        handler = getattr(self, f"on_{mtype.lower()}", None)
        if handler is None:
            return
        try:
            handler(link, msg)
        except (ValueError, TypeError, OverflowError, KeyError) as exc:  # malformed field values
            self.counters["bad_packets"] += 1
            self.ap.event(mavlink.MAV_SEVERITY_WARNING, f"Bad {mtype}: {type(exc).__name__}")

    def route(self, came_from: Link, msg) -> None:
        """Forward a packet that is not only for this vehicle to the other links."""
        buf = msg.get_msgbuf()
        for other in self.links:
            if other is not came_from:
                try:
                    other.conn.write(buf)
                except OSError:
                    self.counters["send_errors"] += 1

    def ack(self, link: Link, msg, command: int, result: int) -> None:
        link.send(
            link.vehicle,
            mavlink.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()),
        )

    def on_command_long(self, link: Link, msg) -> None:
        self.counters["commands"] += 1
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self.ack(link, msg, msg.command, self.command(link, msg.command, p))

    def on_command_int(self, link: Link, msg) -> None:
        self.counters["commands"] += 1
        p = [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), float(msg.z)]
        self.ack(link, msg, msg.command, self.command(link, msg.command, p))

    def command(self, link: Link, command: int, p: list[float]) -> int:
        ap = self.ap
        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            return ap.arm(p[0] > 0.5, force=int(round(p[1])) == FORCE_DISARM_MAGIC)
        if command == mavlink.MAV_CMD_DO_SET_MODE:
            if not all(math.isfinite(x) for x in p[:3]) or not int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return mavlink.MAV_RESULT_UNSUPPORTED
            if self.cfg.autopilot == "px4":  # main and sub mode
                return self.set_px4_mode(px4_name_of(p[1], p[2]))
            return ap.set_mode(int(p[1]))
        if command == mavlink.MAV_CMD_NAV_TAKEOFF:
            return ap.takeoff(p[6])
        if command == mavlink.MAV_CMD_NAV_LAND:
            return ap.land()
        if command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self.set_interval(link, p[0], p[1])
        if command == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            name = self.stream_name(p[0])
            if name is None:
                return mavlink.MAV_RESULT_DENIED
            interval = link.interval_s.get(name, 0.0)
            link.send(
                link.vehicle,
                mavlink.MAVLink_message_interval_message(int(p[0]), int(interval * 1e6) if interval > 0 else -1),
            )
            return mavlink.MAV_RESULT_ACCEPTED
        if command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            name = self.stream_name(p[0])
            if name is None:
                return mavlink.MAV_RESULT_DENIED
            self.send_message(link, name)
            return mavlink.MAV_RESULT_ACCEPTED
        if command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.send_message(link, "AUTOPILOT_VERSION")
            return mavlink.MAV_RESULT_ACCEPTED
        return mavlink.MAV_RESULT_UNSUPPORTED

    def stream_name(self, msg_id: float) -> str | None:
        """The streamable message of ``msg_id`` (None: unknown, or not in this build)."""
        if not math.isfinite(msg_id):
            return None
        cls = mavlink.mavlink_map.get(int(msg_id))
        name = cls.msgname if cls is not None else None
        if name == "HIGHRES_IMU" and not self.cfg.highres_imu:
            return None
        return name if name in STREAMABLE else None

    def set_interval(self, link: Link, msg_id: float, interval_us: float) -> int:
        name = self.stream_name(msg_id)
        if name is None or name == "AUTOPILOT_VERSION" or not math.isfinite(interval_us):
            return mavlink.MAV_RESULT_DENIED
        if interval_us == -1:
            link.interval_s[name] = 0.0
        elif interval_us == 0:
            hz = link.default_hz.get(name, 0.0)
            link.interval_s[name] = 1.0 / hz if hz > 0 else 0.0
        elif interval_us > 0:
            link.interval_s[name] = max(interval_us * 1e-6, 1.0 / MAX_RATE_HZ)
        else:
            return mavlink.MAV_RESULT_DENIED
        link.next_due_s[name] = self.t_s
        link.next_any_s = self.t_s
        return mavlink.MAV_RESULT_ACCEPTED

    def set_px4_mode(self, px4_name: str) -> int:
        name = PX4_TO_COPTER.get(px4_name)
        return mavlink.MAV_RESULT_UNSUPPORTED if name is None else self.ap.set_mode(MODES[name])

    def on_set_mode(self, link: Link, msg) -> None:
        if msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            if self.cfg.autopilot == "px4":
                self.set_px4_mode(px4_mode_name(msg.custom_mode))
            else:
                self.ap.set_mode(msg.custom_mode)

    def on_set_position_target_local_ned(self, link: Link, msg) -> None:
        self.counters["setpoints"] += 1
        ok = self.ap.set_position_target(
            msg.type_mask,
            msg.coordinate_frame,
            (msg.x, msg.y, msg.z),
            (msg.vx, msg.vy, msg.vz),
            (msg.afx, msg.afy, msg.afz),
        )
        if not ok:
            self.counters["rejected_setpoints"] += 1
            fields_ = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz, msg.yaw, msg.yaw_rate)
            if not all(math.isfinite(x) for x in fields_):
                self.counters["nonfinite_setpoints"] += 1

    def on_timesync(self, link: Link, msg) -> None:
        """Answer a TIMESYNC request as ArduPilot does: the sender's ts1 back, with tc1
        this autopilot's time (ns, simulated clock); echoes (tc1 != 0) need no answer."""
        if msg.tc1 == 0:
            link.send(link.vehicle, mavlink.MAVLink_timesync_message(max(1, int(self.t_s * 1e9)), msg.ts1))

    def on_param_request_list(self, link: Link, msg) -> None:
        names = self.ap.params.names()
        for i, name in enumerate(names):
            self.send_param(link, name, i, len(names))

    def on_param_request_read(self, link: Link, msg) -> None:
        names = self.ap.params.names()
        name = (
            msg.param_id if msg.param_index < 0 else (names[msg.param_index] if msg.param_index < len(names) else None)
        )
        if name in self.ap.params.values:
            self.send_param(link, name, names.index(name), len(names))

    def on_param_set(self, link: Link, msg) -> None:
        name = msg.param_id
        if name not in self.ap.params.values:
            return  # ArduPilot ignores unknown parameters
        if not self.ap.params.set(name, float(msg.param_value)):
            self.ap.event(mavlink.MAV_SEVERITY_WARNING, f"Param {name}: value refused")
        elif name == "SIM_BCN_MUTE":
            self.beacon_muted_until_s = self.t_s + self.ap.params[name]
        names = self.ap.params.names()
        for each in self.links:  # ArduPilot announces the new value on every link
            self.send_param(each, name, names.index(name), len(names))

    def send_param(self, link: Link, name: str, index: int, count: int) -> None:
        link.send(
            link.vehicle,
            mavlink.MAVLink_param_value_message(
                name.encode(), float(self.ap.params[name]), mavlink.MAV_PARAM_TYPE_REAL32, count, index
            ),
        )

    # --- sending --------------------------------------------------------------------

    def send_events(self) -> None:
        events, self.ap.events = self.ap.events, []
        for severity, text in events:
            for link in self.links:
                link.send(link.vehicle, mavlink.MAVLink_statustext_message(severity, text.encode()))

    def send_streams(self) -> None:
        t = self.t_s
        for link in self.links:
            if t + 1e-9 < link.next_any_s:
                continue
            for name, interval in link.interval_s.items():
                if interval > 0 and t + 1e-9 >= link.next_due_s[name]:
                    link.next_due_s[name] = max(link.next_due_s[name] + interval, t)
                    self.send_message(link, name)
            muted = t < self.beacon_muted_until_s
            for name, hz in (("HEARTBEAT", 1.0), ("GLOBAL_POSITION_INT", self.cfg.ship_rate_hz), ("ATTITUDE", 2.0)):
                if hz > 0 and t + 1e-9 >= link.ship_next_s[name] and not muted:
                    link.ship_next_s[name] = max(link.ship_next_s[name] + 1.0 / hz, t)
                    link.send(link.ship, self.ship_message(name))
            due = [d for n, d in link.next_due_s.items() if link.interval_s[n] > 0]
            link.next_any_s = min([*due, *link.ship_next_s.values()])

    def noise(self, scale: float, size: int = 3) -> np.ndarray:
        k = self.ap.params["SIM_NOISE"]
        return self.rng.normal(0.0, scale * k, size) if k > 0 else np.zeros(size)

    def geodetic(self, ned: np.ndarray) -> tuple[float, float, float]:
        return self.plane.geodetic(ned)

    def send_message(self, link: Link, name: str) -> None:
        link.send(link.vehicle, self.vehicle_message(name))

    def vehicle_message(self, name: str):
        ap, m = self.ap, mavlink
        tb = self.time_boot_ms
        if name == "HEARTBEAT":
            base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_STABILIZE_ENABLED
            if ap.mode == "GUIDED":
                base |= m.MAV_MODE_FLAG_GUIDED_ENABLED
            if ap.armed:
                base |= m.MAV_MODE_FLAG_SAFETY_ARMED
            status = m.MAV_STATE_ACTIVE if ap.armed else m.MAV_STATE_STANDBY
            if self.cfg.autopilot == "px4":
                px4_name = COPTER_TO_PX4[ap.mode]
                base = mavutil.px4_map[px4_name][0] | (m.MAV_MODE_FLAG_SAFETY_ARMED if ap.armed else 0)
                return m.MAVLink_heartbeat_message(
                    m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, base, px4_custom_mode(px4_name), status, 3
                )
            return m.MAVLink_heartbeat_message(
                m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_ARDUPILOTMEGA, base, ap.custom_mode, status, 3
            )
        if name == "SYS_STATUS":
            sensors = (
                m.MAV_SYS_STATUS_SENSOR_3D_GYRO
                | m.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | m.MAV_SYS_STATUS_SENSOR_GPS
                | m.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            )
            return m.MAVLink_sys_status_message(sensors, sensors, sensors, 200, 16000, 1000, 90, 0, 0, 0, 0, 0, 0)
        if name == "SYSTEM_TIME":
            return m.MAVLink_system_time_message(self.time_usec(), tb)
        if name == "LOCAL_POSITION_NED":
            p = ap.pos_ned_m + self.noise(0.02)
            v = ap.vel_ned_m_s + self.noise(0.02)
            return m.MAVLink_local_position_ned_message(tb, *p.tolist(), *v.tolist())
        if name == "GLOBAL_POSITION_INT":
            lat, lon, alt = self.geodetic(ap.pos_ned_m)
            rel = ap.home_ned_m[2] - ap.pos_ned_m[2]
            v = ap.vel_ned_m_s
            return m.MAVLink_global_position_int_message(
                tb,
                int(lat * 1e7),
                int(lon * 1e7),
                int(alt * 1000),
                int(rel * 1000),
                int(v[0] * 100),
                int(v[1] * 100),
                int(v[2] * 100),
                0,
            )
        if name == "ATTITUDE":
            roll, pitch, yaw = ap.attitude()
            return m.MAVLink_attitude_message(tb, roll, pitch, yaw, 0.0, 0.0, 0.0)
        if name == "HIGHRES_IMU":
            f = ap.specific_force_body() + self.noise(0.05)
            _, _, alt = self.geodetic(ap.pos_ned_m)
            pressure_hpa = 1013.25 * (1 - 2.25577e-5 * alt) ** 5.25588
            boot_us = int(self.ap.t_s * 1e6)  # stamped since boot, as ArduPilot and PX4 do
            return m.MAVLink_highres_imu_message(
                boot_us, *f.tolist(), 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, pressure_hpa, 0.0, alt, 20.0, 0x1FFF, 0
            )
        if name == "SCALED_IMU":
            f = ap.specific_force_body() + self.noise(0.05)
            milli_g = [int(np.clip(round(x * 1000.0 / GRAVITY_M_S2), -32768, 32767)) for x in f.tolist()]
            return m.MAVLink_scaled_imu_message(tb, *milli_g, 0, 0, 0, 0, 0, 0, 2000)
        if name == "EXTENDED_SYS_STATE":
            return m.MAVLink_extended_sys_state_message(m.MAV_VTOL_STATE_MC, ap.landed_state)
        if name == "POSITION_TARGET_LOCAL_NED":
            t = ap.target_for_report()
            if t is None:
                mask = 0xFFFF & ~0  # nothing active
                return m.MAVLink_position_target_local_ned_message(tb, m.MAV_FRAME_LOCAL_NED, mask, *[0.0] * 11)
            vals = [float(x) if math.isfinite(x) else 0.0 for x in (*t.pos_ned_m, *t.vel_ned_m_s, *t.acc_ned_m_s2)]
            return m.MAVLink_position_target_local_ned_message(tb, m.MAV_FRAME_LOCAL_NED, t.type_mask, *vals, 0.0, 0.0)
        if name == "HOME_POSITION":
            lat, lon, alt = self.geodetic(ap.home_ned_m)
            return m.MAVLink_home_position_message(
                int(lat * 1e7),
                int(lon * 1e7),
                int(alt * 1000),
                *ap.home_ned_m.tolist(),
                [1.0, 0.0, 0.0, 0.0],
                0.0,
                0.0,
                0.0,
                self.time_usec(),
            )
        if name == "GPS_GLOBAL_ORIGIN":
            return m.MAVLink_gps_global_origin_message(
                int(self.cfg.origin_lat_deg * 1e7),
                int(self.cfg.origin_lon_deg * 1e7),
                int(self.cfg.deck_alt_m * 1000),
                self.time_usec(),
            )
        if name == "AUTOPILOT_VERSION":
            caps = (
                m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | m.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            )
            return m.MAVLink_autopilot_version_message(
                caps, 0x04060000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1, [0] * 18
            )
        raise KeyError(name)

    def ship_message(self, name: str):
        m = mavlink
        tb = self.time_boot_ms
        pad = self.ap.pad
        if name == "HEARTBEAT":
            return m.MAVLink_heartbeat_message(
                m.MAV_TYPE_SURFACE_BOAT, m.MAV_AUTOPILOT_GENERIC, 0, 0, m.MAV_STATE_ACTIVE, 3
            )
        if name == "GLOBAL_POSITION_INT":
            p = pad.pos_ned_m[0] + self.noise(0.02) + np.array([0.0, 0.0, self.cfg.beacon_offset_d_m])
            v = pad.vel_ned_m_s[0]
            lat, lon, alt = self.geodetic(p)
            return m.MAVLink_global_position_int_message(
                tb,
                int(round(lat * 1e7)),
                int(round(lon * 1e7)),
                int(round(alt * 1000)),
                int(round(-p[2] * 1000)),
                int(round(v[0] * 100)),
                int(round(v[1] * 100)),
                int(round(v[2] * 100)),
                0,
            )
        if name == "ATTITUDE":
            return m.MAVLink_attitude_message(tb, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        raise KeyError(name)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vsqp-sitl", description="VSQP + ship MAVLink SITL")
    p.add_argument("--config", type=Path, help="YAML file with any of the options below")
    p.add_argument("--out", action="append", help="send to and take replies from (repeatable)")
    p.add_argument("--master", action="append", help="listen endpoint for clients (udpin:, tcpin:)")
    p.add_argument("--ship", help="paper | paper-train | spectral:HS,TP | seastate:N | csv:FILE")
    p.add_argument("--model", type=int, choices=(4, 6))
    p.add_argument("--physics-hz", type=float)
    p.add_argument("--speedup", type=float)
    p.add_argument("--start", choices=("airborne", "deck"))
    p.add_argument("--start-height", type=float, dest="start_height_m")
    p.add_argument("--wind", type=float, help="gust acceleration std, m/s^2")
    p.add_argument("--model-gain", type=float, help="vehicle-model fault: delivered/commanded accel (0.5-2)")
    p.add_argument("--model-lag", type=float, dest="model_lag_s", help="vehicle-model fault: extra delay, s")
    p.add_argument(
        "--autopilot", choices=("ardupilot", "px4"), help="the dialect: Copter's GUIDED (default) or PX4's OFFBOARD"
    )
    p.add_argument("--report-json", help="touchdowns and counters (written at each touchdown and at exit)")
    p.add_argument("--sensor-noise", type=float)
    p.add_argument("--seed", type=int)
    p.add_argument("--tlog", help="telemetry log (tlog) of every packet sent")
    p.add_argument("--truth-log", help="CSV of the ground truth at every physics step (for tools.loop_check)")
    p.add_argument("--signing-key", help="file whose first line is the signing passphrase")
    p.add_argument("--ship-rate", type=float, dest="ship_rate_hz")
    p.add_argument(
        "--beacon-offset-d",
        type=float,
        dest="beacon_offset_d_m",
        help="fault: the beacon reports the pad this many m below the deck (negative: above)",
    )
    p.add_argument("--duration", type=float, dest="duration_s", help="stop after this simulated time")
    p.add_argument(
        "--wait-for-client", action="store_true", default=None, help="start the clock when a client first speaks"
    )
    p.add_argument(
        "--no-highres-imu",
        action="store_false",
        dest="highres_imu",
        default=None,
        help="a build without HIGHRES_IMU (ArduPilot on a 1 MB board): SCALED_IMU only",
    )
    return p


def config_from_args(args: argparse.Namespace) -> SitlConfig:
    names = {f.name for f in fields(SitlConfig)}
    overrides = {k: v for k, v in vars(args).items() if k in names and v is not None}
    if args.config is not None:
        return load_sitl_config(args.config, **overrides)
    try:
        return replace(SitlConfig(), **{k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()})
    except TypeError as exc:
        raise SitlConfigError(str(exc)) from None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cfg = config_from_args(args)
        sim = Sitl(cfg)
    except (SitlConfigError, ValueError, OSError) as exc:
        print(f"vsqp-sitl: {exc}", file=sys.stderr)
        return 2

    def _stop(signum, frame):
        sim.stop = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    links = ", ".join(link.device for link in sim.links)
    print(
        f"vsqp-sitl: {cfg.ship} ship, model order {cfg.model}, {cfg.physics_hz:g} Hz physics, "
        f"speedup {cfg.speedup:g}, start {cfg.start}; links {links}",
        flush=True,
    )
    sim.run()
    stalls = f"stalls {sim.stall.stalls} ({sim.stall.total_s():.2f} s)"
    print(f"vsqp-sitl: stopped at t = {sim.t_s:.1f} s; {sim.counters}; {stalls}", flush=True)
    return 0


__all__ = ["Sitl", "SitlConfig", "main", "MODES", "asdict"]

if __name__ == "__main__":
    sys.exit(main())
