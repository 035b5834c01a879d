"""Vehicle and ship state from MAVLink message contents, on the vehicle's clock.

Pure: the companion's I/O layer decodes messages and calls these with plain numbers and
the vehicle time (seconds) at which each sample is valid. Nothing here reads a clock.

- :class:`VehicleClock` turns the vehicle's ``time_boot_ms`` into "vehicle time now"
  between messages, scaled by the SITL's ``SIM_SPEEDUP`` (1 on a real autopilot).
- :class:`VehicleEstimator`: position and velocity from LOCAL_POSITION_NED, measured
  acceleration from HIGHRES_IMU's body specific force rotated by ATTITUDE (plus
  gravity), extrapolated to the query time.
- :class:`InnerLoopModel`: the acceleration the inner loop flies for the targets sent
  (the model the policy trained on), which carries the measured acceleration from its
  sample's instant to the query time.
- :class:`ShipEstimator`: pad position from the beacon's GLOBAL_POSITION_INT converted
  to local NED on the vehicle's EKF origin (pymap3d), velocity from the message,
  acceleration from successive velocities (:class:`PadAccelFilter`), predicted between
  beacon messages; implausible jumps are rejected and counted. It keeps the last
  seconds of fixes for the heave history of the ``deckhist20-v1`` observation.
- :class:`PadAccelFilter`: the pad acceleration estimated from beacon velocities, batched
  so the training environment runs the very same filter on every episode.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pymap3d

from companion.observation import HEAVE_LAGS_S
from vsqp_common.inner_loop import ACC, discretise

GRAVITY_M_S2 = 9.80665


class JumpConfirm:
    """Samples that jumped away from a clock mapping, kept until ``needed`` consistent
    ones (each offset within ``tol_s`` of the one before) show the other clock really
    restarted; one that does not fit starts the count again."""

    def __init__(self, needed: int, tol_s: float = 1.0):
        self.needed, self.tol_s = needed, tol_s
        self._items: list[tuple[float, object]] = []

    def offer(self, offset_s: float, sample: object) -> list | None:
        """The confirmed samples, oldest first, once ``needed`` agree; else None."""
        if not (self._items and abs(offset_s - self._items[-1][0]) < self.tol_s):
            self._items = []
        self._items.append((offset_s, sample))
        if len(self._items) < self.needed:
            return None
        confirmed = [x for _, x in self._items]
        self._items = []
        return confirmed

    def clear(self) -> None:
        self._items = []


class VehicleClock:
    """Vehicle time from ``time_boot_ms`` and the local monotonic clock.

    ``sync(boot_s, mono_s)`` on every vehicle message. The clock runs at ``speedup``
    (the SITL's ``SIM_SPEEDUP``, 1 on a real autopilot) until ``MIN_SPAN_S`` of wall time
    of messages is in, then at the rate fitted (least squares) to the last ``RATE_SPAN_S``
    of wall time: a SITL that cannot keep its speed-up runs slower than it says, and one
    whose CPU is taken slows from one moment to the next. ``now(mono_s)`` is
    ``mono_s * rate + c`` with ``c`` the largest ``boot - mono * rate`` of the messages
    stamped in the last ``OFFSET_SPAN_S`` of vehicle time: arrival delays only make it
    smaller, so the largest is the delay-free one, and the jitter of arrivals (which a
    speed-up multiplies) stays out. The span is short because a rate still catching up
    with a slowed SITL errs by the span times the rate's error: with a second of stamps,
    a 10x SITL slowed to 5x read every fresh message as 1.5 s old. Never runs backwards.
    """

    OFFSET_SPAN_S = 0.1  # vehicle seconds of stamps the offset is the upper envelope of
    RATE_SPAN_S = 0.5  # wall seconds of messages the rate is fitted to
    RATE_STEP_S = 0.05  # wall spacing of the points of that fit
    MIN_SPAN_S = 0.4  # wall seconds of messages before the fitted rate is trusted

    def __init__(self, speedup: float = 1.0):
        self.speedup = speedup
        self._samples: list[tuple[float, float]] = []  # (mono, boot)
        self._history: list[tuple[float, float]] = []  # sparse, for the rate
        self._last = -math.inf
        self._newest = -math.inf  # the latest stamp taken
        self._rate = speedup
        self._offset: float | None = None
        self._jumps = JumpConfirm(self.REBOOT_SAMPLES)  # stamps that jumped, kept in case of a reboot

    @property
    def synced(self) -> bool:
        return bool(self._samples)

    @property
    def rate(self) -> float:
        return self._rate

    @property
    def settled(self) -> bool:
        """Synced and running at a fitted rate (MIN_SPAN_S of wall time of messages in).
        Before then it runs at the nominal speed-up, which a companion that joins a
        running SITL does not know yet: its vehicle time can then leap by seconds."""
        return len(self._history) > 1 and self._history[-1][0] - self._history[0][0] >= self.MIN_SPAN_S

    JUMP_S = 5.0  # a stamp this far from the clock is a reboot, a stray packet or a spoof
    REBOOT_SAMPLES = 10  # consistent stamps it takes to believe a jump (a reboot)

    def sync(self, boot_s: float, mono_s: float) -> bool:
        """Take one stamp; False (and ignored) when it jumps away from the clock, until
        REBOOT_SAMPLES consistent stamps show that the vehicle really restarted its clock."""
        if not finite(boot_s, mono_s):
            return False
        if self._samples and abs(boot_s - self.now(mono_s, keep=False)) > self.JUMP_S:
            rebooted = self._jumps.offer(boot_s - mono_s * self._rate, (mono_s, boot_s))
            if rebooted is None:
                return False
            self._samples, self._history = rebooted[:-1], rebooted[:1]  # rebooted: start over
            self._last = -math.inf
            self._newest = max((b for _, b in self._samples), default=-math.inf)
        self._jumps.clear()
        self._samples.append((mono_s, boot_s))
        self._newest = max(self._newest, boot_s)
        self._samples = [x for x in self._samples if x[1] >= self._newest - self.OFFSET_SPAN_S]
        if not self._history or mono_s - self._history[-1][0] >= self.RATE_STEP_S:
            self._history.append((mono_s, boot_s))
            self._history = [x for x in self._history if mono_s - x[0] <= self.RATE_SPAN_S]
            self._rate = self._fitted_rate()
        self._offset = max(b - m * self._rate for m, b in self._samples)
        return True

    def _fitted_rate(self) -> float:
        """Vehicle seconds per wall second over the recent points; the nominal speed-up
        until they span ``MIN_SPAN_S`` (or if the fit is not a forward-running clock)."""
        mono, boot = np.array(self._history).T
        if mono[-1] - mono[0] < self.MIN_SPAN_S:
            return self.speedup
        slope = float(np.polyfit(mono - mono[0], boot - boot[0], 1)[0])
        return slope if math.isfinite(slope) and slope > 0 else self.speedup

    def now(self, mono_s: float, keep: bool = True) -> float:
        if self._offset is None:
            return math.nan
        t = mono_s * self._rate + self._offset
        if not keep:
            return t
        self._last = max(self._last, t)
        return self._last


class RoundTrip:
    """Link round-trip time from TIMESYNC: the companion stamps a request with its own
    clock (``ts1``), the autopilot echoes the stamp with its time in ``tc1`` (ArduPilot and
    PX4 both answer), and the wall time to the echo, times the vehicle clock's rate, is
    the round trip in vehicle seconds. The estimate is the median of the last few, so a
    late echo does not move it; only echoes of stamps this companion sent count."""

    KEEP = 9  # round trips in the median
    MAX_PENDING = 16
    MAX_RTT_WALL_S = 2.0

    def __init__(self) -> None:
        self._pending: dict[int, float] = {}  # ts1 sent -> wall time
        self._samples: list[float] = []

    def request(self, mono_s: float) -> int:
        """The ``ts1`` to send (nanoseconds of the local clock)."""
        ts1 = int(mono_s * 1e9)
        self._pending[ts1] = mono_s
        while len(self._pending) > self.MAX_PENDING:
            self._pending.pop(next(iter(self._pending)))
        return ts1

    def on_reply(self, ts1: int, mono_s: float, rate: float) -> bool:
        """An echo arrived at wall time ``mono_s``; False unless it answers one of ours."""
        sent = self._pending.pop(ts1, None)
        if sent is None or not finite(rate) or rate <= 0 or not 0.0 <= mono_s - sent <= self.MAX_RTT_WALL_S:
            return False
        self._samples = [*self._samples[-(self.KEEP - 1) :], (mono_s - sent) * rate]
        return True

    @property
    def samples(self) -> int:
        return len(self._samples)

    def estimate_s(self) -> float | None:
        """The round trip in vehicle seconds (median), None before the first echo."""
        return float(np.median(self._samples)) if self._samples else None


class ClockOffset:
    """Maps another system's timestamps (the beacon's ``time_boot_ms``) onto vehicle time.

    The offset is the smallest ``arrival - stamp`` over the last ``window`` messages:
    transport delay only ever adds, so the minimum is the delay-free offset, and stamped
    samples carry none of the arrival jitter (which a SITL's speed-up multiplies).
    A stamp that runs backwards (the other system rebooted) restarts the estimate.

    A stamp newer than the one before is never mapped before it: when the offset falls (a
    less delayed arrival, the end of a burst) it goes one of the other clock's steps after
    it, and never after its arrival. A burst read at one instant can still map a newer
    stamp onto the previous one's instant: :attr:`repeated` says so for the last call.
    """

    JUMP_S = 5.0  # a stamp this far off the mapping is a stray packet or a spoof...
    RESTART_SAMPLES = 5  # ...unless this many consistent ones say the other clock restarted

    def __init__(self, window: int = 100):
        self.window = window
        self._diffs: list[float] = []
        self._jumps = JumpConfirm(self.RESTART_SAMPLES)
        self._last: tuple[float, float] | None = None  # the last stamp mapped: its own, and local
        self.repeated = False  # the last stamp, though newer, mapped onto the instant of the one before

    def to_local(self, stamp_s: float, arrival_s: float) -> float | None:
        """The stamp on the local clock, or None for a stamp that jumps off the mapping."""
        self.repeated = False
        if not finite(stamp_s, arrival_s):
            return None
        diff = arrival_s - stamp_s
        if self._diffs and abs(diff - min(self._diffs)) > self.JUMP_S:
            restarted = self._jumps.offer(diff, diff)
            if restarted is None:
                return None
            self._diffs = restarted[:-1]  # the other system restarted its clock
        self._jumps.clear()
        self._diffs.append(diff)
        if len(self._diffs) > self.window:
            self._diffs.pop(0)
        local = stamp_s + min(self._diffs)
        last = self._last
        if last is not None and stamp_s > last[0] and local <= last[1]:  # the offset fell, not the other clock
            local = last[1] + (stamp_s - last[0])
            self.repeated = min(local, arrival_s) <= last[1]
        local = min(local, arrival_s)
        if not self.repeated:  # (a repeat keeps the one before as the step's start)
            self._last = (stamp_s, local)
        return local


def ned_from_body(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation taking FRD body vectors to NED (ZYX Euler angles)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
            [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
            [-sp, sr * cp, cr * cp],
        ]
    )


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


@dataclass
class Kinematic:
    """A state estimate valid at ``t_s`` (vehicle time)."""

    t_s: float
    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    acc_ned_m_s2: np.ndarray

    def predict(self, t_s: float) -> Kinematic:
        dt = max(0.0, t_s - self.t_s)
        return Kinematic(
            t_s,
            self.pos_ned_m + self.vel_ned_m_s * dt + 0.5 * self.acc_ned_m_s2 * dt * dt,
            self.vel_ned_m_s + self.acc_ned_m_s2 * dt,
            self.acc_ned_m_s2.copy(),
        )


class InnerLoopModel:
    """The acceleration the inner loop flies for the acceleration targets sent.

    ``vsqp_common.inner_loop``'s model of the ANDI loop (the one the policy trained on), run on a
    grid of vehicle time, each target from the instant it is expected on board. It carries
    a measured acceleration from its sample's instant ``t0`` to another ``t1``:
    ``a(t1) = a_meas(t0) + m(t1) - m(t0)``. The measurement keeps what the model lacks (a
    gust, a gain error); the model gives only the change. The IMU streams at 20 Hz and a
    jittery link delivers it late, so without this the acceleration reads 50-75 ms older
    than the position (docs/reliability.md, "What the companion sees").

    Trusted once it has run :attr:`WARMUP_S` on our targets; :meth:`reset` when the vehicle
    flies anything else (a velocity hold, another mode).
    """

    DT_S = 0.005
    HISTORY_S = 1.0  # how far back a sample may be carried from
    WARMUP_S = 0.5  # the model's own start-up transient has died out by then
    MAX_CHANGE_M_S2 = 10.0  # a larger change than this is not the inner loop's
    MAX_GAP_S = 10.0  # not asked for this long: no landing is flown on it

    def __init__(self, order: int = 4) -> None:
        model = discretise(order, self.DT_S)
        self.ad, self.bd = model.ad[ACC:, ACC:], model.bd[ACC:]
        self.reset()

    def reset(self) -> None:
        self.x: np.ndarray | None = None  # (n, 3): the model's state at t_s
        self.t_s = -math.inf
        self.since_s = math.inf
        self.u = np.zeros(3)
        self.pending: deque[tuple[float, np.ndarray]] = deque()
        self.hist_t0_s = -math.inf  # the instant of hist[0]; hist[i] is DT_S * i later
        self.hist: deque[np.ndarray] = deque(maxlen=round(self.HISTORY_S / self.DT_S) + 1)

    def command(self, t_s: float, accel: np.ndarray) -> None:
        """A target sent, expected on board from vehicle time ``t_s``."""
        u = np.asarray(accel, float).copy()
        if not (math.isfinite(t_s) and np.all(np.isfinite(u))):
            return
        if self.x is None:  # start as if the first target had been held: its response is itself
            self.x = np.linalg.solve(np.eye(len(self.bd)) - self.ad, np.outer(self.bd, u))
            self.t_s = self.since_s = self.hist_t0_s = t_s
            self.u = u
            self.hist.append(self.x[0].copy())
            return
        last = self.pending[-1][0] if self.pending else self.t_s
        self.pending.append((max(t_s, last), u))

    def advance(self, t_s: float) -> None:
        """Run the model up to ``t_s`` (a gap longer than :attr:`MAX_GAP_S` forgets it)."""
        if self.x is None or not math.isfinite(t_s) or t_s <= self.t_s:
            return
        steps = int((t_s - self.t_s) / self.DT_S + 1e-6)
        if steps > self.MAX_GAP_S / self.DT_S:
            self.reset()
            return
        for _ in range(steps):
            while self.pending and self.pending[0][0] <= self.t_s + 1e-6:  # the grid's float drift
                self.u = self.pending.popleft()[1]
            self.x = self.ad @ self.x + np.outer(self.bd, self.u)
            self.t_s += self.DT_S
            if len(self.hist) == self.hist.maxlen:
                self.hist_t0_s += self.DT_S
            self.hist.append(self.x[0].copy())

    def output(self, t_s: float) -> np.ndarray | None:
        """The model's acceleration at ``t_s`` within its history, else None."""
        f = (t_s - self.hist_t0_s) / self.DT_S
        if not (math.isfinite(f) and -1e-6 <= f <= len(self.hist) - 1 + 1e-6):
            return None
        f = min(max(f, 0.0), len(self.hist) - 1.0)
        i = min(int(f), len(self.hist) - 2) if len(self.hist) > 1 else 0
        w = f - i
        return self.hist[i] if w == 0.0 else (1.0 - w) * self.hist[i] + w * self.hist[i + 1]

    def change(self, t0_s: np.ndarray, t1_s: float) -> np.ndarray | None:
        """The model's acceleration change per axis from ``t0_s`` (3,) to ``t1_s``; None
        unless trusted there."""
        t0_s = np.asarray(t0_s, float)
        if self.x is None or not np.all(t0_s >= self.since_s + self.WARMUP_S):
            return None
        self.advance(max(t1_s, *t0_s))
        m1 = self.output(min(t1_s, self.t_s))
        m0 = [self.output(t) for t in t0_s]
        if m1 is None or any(m is None for m in m0):
            return None
        delta = m1 - np.array([m[i] for i, m in enumerate(m0)])
        return delta if np.max(np.abs(delta)) <= self.MAX_CHANGE_M_S2 else None


class VehicleEstimator:
    """The vehicle's p, v (LOCAL_POSITION_NED) and measured a (HIGHRES_IMU + ATTITUDE),
    the acceleration carried to the query time by an :class:`InnerLoopModel` if given."""

    MAX_SPEED_M_S = 60.0
    MAX_ACCEL_M_S2 = 30.0
    MAX_RANGE_M = 100_000.0  # farther from the EKF origin than this is garbage
    PAIRING_S = 0.5  # an attitude stamped farther than this from the IMU sample is not its pair

    def __init__(self, model: InnerLoopModel | None = None) -> None:
        self.model = model
        self.pos_t_s = -math.inf
        self.pos = np.zeros(3)
        self.vel = np.zeros(3)
        self.acc = np.zeros(3)
        self.attitude: tuple[float, float, float] | None = None
        self.attitude_t_s = -math.inf
        self.acc_from_s = np.full(3, -math.inf)  # per axis, the instant the acceleration reads
        self.rejected = 0

    def on_local_position(self, t_s: float, pos: tuple[float, float, float], vel: tuple[float, float, float]) -> bool:
        if (
            not finite(t_s, *pos, *vel)
            or max(abs(v) for v in vel) > self.MAX_SPEED_M_S
            or max(abs(x) for x in pos) > self.MAX_RANGE_M
        ):
            self.rejected += 1
            return False
        self.pos_t_s, self.pos, self.vel = t_s, np.array(pos, float), np.array(vel, float)
        return True

    def on_attitude(self, roll: float, pitch: float, yaw: float, t_s: float = -math.inf) -> bool:
        if not finite(roll, pitch, yaw) or max(abs(roll), abs(pitch), abs(yaw)) > 2 * math.pi:
            self.rejected += 1
            return False
        self.attitude = (roll, pitch, yaw)
        self.attitude_t_s = t_s if math.isfinite(t_s) else -math.inf
        return True

    def on_specific_force(self, t_s: float, f_body: tuple[float, float, float]) -> bool:
        """HIGHRES_IMU xacc, yacc, zacc (m/s^2, FRD): a_ned = R f + g."""
        if self.attitude is None or not finite(t_s, *f_body):
            self.rejected += 1
            return False
        acc = ned_from_body(*self.attitude) @ np.array(f_body, float) + np.array([0.0, 0.0, GRAVITY_M_S2])
        if np.max(np.abs(acc)) > self.MAX_ACCEL_M_S2:
            self.rejected += 1
            return False
        self.acc = acc
        # In hover the horizontal acceleration is gravity over the tilt: it reads the
        # attitude's instant (older or newer than the sample on a jittery link), the
        # vertical the sample's.
        t_att = self.attitude_t_s if abs(self.attitude_t_s - t_s) <= self.PAIRING_S else t_s
        self.acc_from_s = np.array([t_att, t_att, t_s])
        return True

    def age_s(self, now_s: float) -> float:
        return now_s - min(self.pos_t_s, self.acc_from_s[2])  # the IMU sample's instant

    def acceleration(self, t_s: float) -> np.ndarray:
        """The measured acceleration, carried to ``t_s`` by the model where it is trusted."""
        delta = None if self.model is None else self.model.change(self.acc_from_s, t_s)
        return self.acc if delta is None else self.acc + delta

    def state(self, now_s: float) -> Kinematic:
        """Position and velocity extrapolated to ``now_s`` with the acceleration there."""
        return Kinematic(self.pos_t_s, self.pos, self.vel, self.acceleration(now_s)).predict(now_s)


class PadAccelFilter:
    """Pad acceleration from beacon velocities: per axis, a Kalman filter on (velocity,
    acceleration) with white jerk, whose measurement noise is estimated on line.

    The beacon's velocity is the deck's smooth motion plus noise: whole-cm/s rounding on
    real records and spectral seas (std 3 mm/s), and on the paper's model the random walk
    (0.01 m steps every 0.1 s: about 0.1 m/s of white velocity noise). Differencing such
    velocities gives mostly noise (1.4 m/s^2 std on the paper's model); a fixed low-pass
    that suits one noise level lags badly at the other. The measurement variance is
    therefore estimated from the velocities' second differences (which white noise
    dominates; the deck's jerk adds little at 10 Hz), smoothed, and floored at the
    rounding's. Its error against the model's exact acceleration, beside the differences
    it replaced: ``tools/bench/pad_accel.py`` (paper 0.36 against 0.60 m/s^2).

    Batched: every array is ``shape`` (rows, axes); :meth:`reset` starts rows from one
    velocity, :meth:`update` feeds all rows a new velocity ``dt_s`` after the last (a
    scalar, or one per row). A gap over ``MAX_GAP_S`` restarts the row.
    """

    JERK_PSD = 1.0  # (m/s^3)^2/s: how fast the deck's acceleration may change
    R_INIT = 0.1**2  # measurement variance before two differences exist (the paper's walk)
    R_FLOOR = 0.01**2 / 12.0  # whole-cm/s rounding
    R_SMOOTHING = 0.9  # low-pass on the second-difference variance
    A_INIT_VAR = 1.0  # (m/s^2)^2: the acceleration is unknown at a reset
    MAX_GAP_S = 1.0

    def __init__(self, shape: tuple[int, ...]) -> None:
        z = lambda: np.zeros(shape)  # noqa: E731
        self.vel, self.acc = z(), z()  # the estimate
        self.p00, self.p01, self.p11 = z(), z(), z()  # its covariance
        self.r = np.full(shape, self.R_INIT)
        self.meas1, self.meas2 = z(), z()  # the last two measurements
        self.dt1 = np.ones(shape[0])  # the interval before the last measurement
        self.samples = np.zeros(shape[0], dtype=np.int64)  # measurements since the reset

    def reset(self, rows: np.ndarray | slice, vel: np.ndarray) -> None:
        self.vel[rows], self.acc[rows] = vel, 0.0
        self.p00[rows], self.p01[rows], self.p11[rows] = self.R_INIT, 0.0, self.A_INIT_VAR
        self.r[rows] = self.R_INIT
        self.meas1[rows] = vel
        self.samples[rows] = 1

    _STATE = ("vel", "acc", "p00", "p01", "p11", "r", "meas1", "meas2", "dt1", "samples")

    def update(self, vel: np.ndarray, dt_s: float | np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Feed every row its next velocity (with ``rows``, a boolean mask, only those: the
        others keep their state, as if nothing came); the acceleration estimates (a view)."""
        if rows is not None and not np.all(rows):
            kept = {name: getattr(self, name)[~rows].copy() for name in self._STATE}
            self.update(vel, dt_s)
            for name, value in kept.items():
                getattr(self, name)[~rows] = value
            return self.acc
        dt = np.broadcast_to(np.asarray(dt_s, float), self.samples.shape)
        gap = ~(dt < self.MAX_GAP_S)
        dt_c = dt[:, None]
        q = self.JERK_PSD
        # Measurement noise from the second difference (white noise of variance r gives
        # var(v2 - (1 + rho) v1 + rho v0) = r (1 + (1 + rho)^2 + rho^2), rho = dt / dt1).
        rho = (dt / self.dt1)[:, None]
        d2 = (vel - (1.0 + rho) * self.meas1 + rho * self.meas2) ** 2 / (1.0 + (1.0 + rho) ** 2 + rho**2)
        first = (self.samples == 2)[:, None]
        later = (self.samples > 2)[:, None]
        self.r = np.where(first, d2, np.where(later, self.R_SMOOTHING * self.r + (1 - self.R_SMOOTHING) * d2, self.r))
        r = np.maximum(self.r, self.R_FLOOR)
        # Predict (constant acceleration, white jerk) ...
        self.vel += self.acc * dt_c
        self.p00 += 2.0 * dt_c * self.p01 + dt_c**2 * self.p11 + q * dt_c**3 / 3.0
        self.p01 += dt_c * self.p11 + q * dt_c**2 / 2.0
        self.p11 += q * dt_c
        # ... and correct with the measured velocity.
        s = self.p00 + r
        k0, k1 = self.p00 / s, self.p01 / s
        innov = vel - self.vel
        self.vel += k0 * innov
        self.acc += k1 * innov
        self.p11 -= k1 * self.p01
        self.p00 -= k0 * self.p00
        self.p01 -= k0 * self.p01
        self.meas2, self.meas1 = self.meas1, np.array(vel, float)
        self.dt1 = np.where(gap, 1.0, dt)
        self.samples += 1
        if gap.any():
            self.reset(gap, vel[gap])
        return self.acc


def local_cubic(t: np.ndarray, y: np.ndarray, at: np.ndarray) -> np.ndarray:
    """``y(at)`` by the cubic through the four samples ``(t, y)`` around each time (``t``
    increasing, at least four; Lagrange's form). A spline through a whole track for the one
    sample a tick needs cost 0.25 ms; this, a few microseconds."""
    first = np.clip(np.searchsorted(t, at) - 2, 0, len(t) - 4)
    idx = first[:, None] + np.arange(4)
    tt, yy = t[idx], y[idx]
    w = np.ones_like(tt)
    for j in range(4):
        for k in range(4):
            if k != j:
                w[:, j] *= (at - tt[:, k]) / (tt[:, j] - tt[:, k])
    return (w * yy).sum(axis=1)


class ShipEstimator:
    """The pad from the beacon's GLOBAL_POSITION_INT, in local NED on ``origin``."""

    MAX_SPEED_M_S = 20.0  # a pad moving faster than this is a bad fix or a spoof
    JUMP_MARGIN_M = 2.0
    MAX_RANGE_M = 20_000.0  # a pad farther than this from the EKF origin is garbage
    REACQUIRE_FIXES = 5  # consistent fixes off the track that replace it (the track was wrong)

    def __init__(self) -> None:
        self.origin: tuple[float, float, float] | None = None
        self.last: Kinematic | None = None
        self.rejected = 0
        self.acc_filter = PadAccelFilter((1, 3))
        self._off_track: list[Kinematic] = []
        self._heave: deque[tuple[float, float]] = deque()  # (t_s, down position) of the track's fixes
        self._top: deque[tuple[float, float]] = deque()  # the same over DECK_TOP_KEEP_S, for deck_top_d_m

    def set_origin(self, lat_deg: float, lon_deg: float, alt_m: float) -> bool:
        if not finite(lat_deg, lon_deg, alt_m) or abs(lat_deg) > 90 or abs(lon_deg) > 180:
            return False
        self.origin = (lat_deg, lon_deg, alt_m)
        return True

    def on_global_position(
        self, t_s: float, lat_deg: float, lon_deg: float, alt_m: float, vel_ned_m_s: tuple[float, float, float]
    ) -> bool:
        if self.origin is None or not finite(t_s, lat_deg, lon_deg, alt_m, *vel_ned_m_s):
            self.rejected += 1
            return False
        n, e, d = pymap3d.geodetic2ned(lat_deg, lon_deg, alt_m, *self.origin)
        pos, vel = np.array([n, e, d], float), np.array(vel_ned_m_s, float)
        if np.max(np.abs(vel)) > self.MAX_SPEED_M_S or np.max(np.abs(pos)) > self.MAX_RANGE_M:
            self.rejected += 1
            return False
        acc = np.zeros(3)
        if self.last is not None:
            dt = t_s - self.last.t_s
            expected = self.last.predict(t_s).pos_ned_m
            if dt <= 0:
                self.rejected += 1
                return False
            if np.linalg.norm(pos - expected) > self.MAX_SPEED_M_S * dt + self.JUMP_MARGIN_M:
                self.rejected += 1  # an implausible jump: keep the track, count it
                if not self._consistent_off_track(Kinematic(t_s, pos, vel, acc)):
                    return False
                self._off_track = []  # the old track was the odd one out (a bad first fix)
                self.last = None
                dt = math.inf
            self._off_track = []
        if self.last is None:
            self.acc_filter.reset(slice(None), vel[None, :])
            self._heave.clear()
            self._top.clear()
        else:
            acc = self.acc_filter.update(vel[None, :], dt)[0].copy()
        self.last = Kinematic(t_s, pos, vel, acc)
        self._heave.append((t_s, float(pos[2])))
        while self._heave[0][0] < t_s - self.HEAVE_KEEP_S:
            self._heave.popleft()
        self._top.append((t_s, float(pos[2])))
        while self._top[0][0] < t_s - self.DECK_TOP_KEEP_S:
            self._top.popleft()
        return True

    DECK_TOP_KEEP_S = 30.0  # longer than most deck periods (sea states under 15 s, the paper's 4-40 s): a crest is kept

    def deck_top_d_m(self) -> float | None:
        """The highest the pad has been (its least down position) over the track's fixes of
        the last DECK_TOP_KEEP_S: where a hold must stay clear of, not the last fix (a hold
        2 m over a fix in the trough had a 2 m heave rise into it). None before a fix."""
        return min(d for _, d in self._top) if self._top else None

    def deck_level_d_m(self) -> float | None:
        """The deck's mean down position over the track's fixes of the last DECK_TOP_KEEP_S:
        the level the approach hover holds its height over, without riding the heave. None
        before a fix."""
        return float(np.mean([d for _, d in self._top])) if self._top else None

    def deck_up_track(self, now_s: float, span_s: float, step_s: float) -> np.ndarray:
        """The pad's up-position every ``step_s`` up to ``now_s``, over the last ``span_s``
        (at most DECK_TOP_KEEP_S, and not before the track's first fix), oldest first and
        ``now_s`` last (:meth:`deck_up_at`). Empty before a fix. What the vehicle saw of the
        deck before its descent (``WaveDock.watch_deck``)."""
        if not self._top:
            return np.empty(0)
        steps = int(max(min(span_s, self.track_span_s(now_s)), 0.0) / step_s + 1e-9)
        return self.deck_up_at(now_s - step_s * np.arange(steps, -1, -1))

    def deck_up_at(self, t_s: np.ndarray) -> np.ndarray:
        """The pad's up-position at the times ``t_s`` (empty before a fix): a cubic through
        the four fixes around each (:func:`local_cubic`; a line through fewer), and after
        the last fix predicted from it as the pad the guidance is given is (:meth:`state`),
        so that a deck sampled from the track runs on into the live one without a step (a
        linear predictor fitted across a step of centimetres, or across the 2-3 mm a line
        between fixes cuts off a sea's crests, forecast a sea's deck 2-5 cm wrong over 1 s).
        Only the fixes from a second before the earliest time are read: once a tick, the
        last few."""
        at = np.atleast_1d(np.asarray(t_s, float))
        if not self._top:
            return np.empty(0)
        since = at.min() - 1.0
        near = []
        for fix in reversed(self._top):
            near.append(fix)
            if fix[0] < since and len(near) >= 4:
                break
        t, d = np.array(near[::-1]).T
        down = local_cubic(t, d, np.clip(at, t[0], t[-1])) if len(t) >= 4 else np.interp(at, t, d)
        after = at > t[-1]
        if after.any() and self.last is not None:
            down[after] = [self.state(x).pos_ned_m[2] for x in at[after]]
        return -down

    def track_span_s(self, now_s: float) -> float:
        """How far back from ``now_s`` the track's kept fixes reach (at most DECK_TOP_KEEP_S; 0 before a fix)."""
        return now_s - self._top[0][0] if self._top else 0.0

    HEAVE_KEEP_S = max(HEAVE_LAGS_S) + 1.0  # fixes kept for the heave history

    def heave_history(self, now_s: float, lags_s: Sequence[float] = HEAVE_LAGS_S) -> np.ndarray | None:
        """The pad's down position ``lags_s`` before ``now_s`` minus its position at
        ``now_s`` (``deckhist20-v1``): linear between fixes, the oldest fix kept before
        them; "now" extrapolated as :meth:`state` does."""
        now = self.state(now_s)
        if now is None:
            return None
        t, d = np.array(self._heave).T
        return np.interp(now_s - np.asarray(lags_s, float), t, d) - now.pos_ned_m[2]

    def _consistent_off_track(self, fix: Kinematic) -> bool:
        """Keep fixes that disagree with the track; True once REACQUIRE_FIXES of them agree
        with each other (each a plausible move from the one before)."""
        prev = self._off_track[-1] if self._off_track else None
        dt = fix.t_s - prev.t_s if prev is not None else 0.0
        if prev is None or not (
            0 < dt < 2.0 and np.linalg.norm(fix.pos_ned_m - prev.predict(fix.t_s).pos_ned_m) <= self.MAX_SPEED_M_S * dt
        ):
            self._off_track = []
        self._off_track.append(fix)
        return len(self._off_track) >= self.REACQUIRE_FIXES

    def age_s(self, now_s: float) -> float:
        return math.inf if self.last is None else now_s - self.last.t_s

    ACCEL_HORIZON_S = 0.3  # extrapolate with the acceleration this long, then at constant velocity

    def state(self, now_s: float) -> Kinematic | None:
        if self.last is None:
            return None
        t_acc = min(now_s, self.last.t_s + self.ACCEL_HORIZON_S)
        k = self.last.predict(t_acc)
        if now_s > t_acc:
            k = Kinematic(now_s, k.pos_ned_m + k.vel_ned_m_s * (now_s - t_acc), k.vel_ned_m_s, np.zeros(3))
        return k
