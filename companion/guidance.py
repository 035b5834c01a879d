"""Guidance laws: vehicle and pad kinematics in, desired acceleration (NED, m/s^2) out.

Every law here is batched over N vehicles, pure numpy (no torch: the companion runs
it), and stateful only where the law needs memory (integrators), with ``reset`` to
clear it for chosen vehicles. The environment, the evaluation and the companion call
the same objects.

==========  =========================================================================
law         what it does
==========  =========================================================================
pid-rel     the paper's PID_rel benchmark: tracks a descent rate *relative to the
            pad*, min(v_max, k_h h), with a PI loop on relative vertical velocity,
            and centres over the pad with a PD on relative horizontal position.
pid-abs     the paper's PID_abs benchmark: position tracking only. A P loop on the
            position error to the pad makes a velocity command (descent added), a
            PI loop tracks it on the vehicle's *own* velocity: it never sees the
            pad's velocity, only where the pad is.
==========  =========================================================================

Gains: chosen by ``python -m tools.tune_baselines``, a grid search (64 candidates per law)
on the training ship distribution only (the paper's model and sea states 2-5, never the
measured records), judged at contact as ``vsqp-eval`` judges, ranked by success rate, then
mean impact speed. The best of each law lies inside the grid (2026-12-16; the grid before
stopped at descent gain 0.2 and kp 3.0, and chose both: pid-rel's success on that set
0.608 then, 0.734 now). The horizontal PD
(1.0 s^-2, 1.6 s^-1) is critically damped on the 4th-order vehicle model.

==========  =========================================================================
crest-hover a hover at the deck's crest: where the two-harmonic fit of
            :mod:`vsqp_common.crest_fit` explains the deck (rms under 13 mm a step), it
            hovers 3 cm over the fitted next crest plus the touchdown height and lets
            the deck come up; elsewhere it flies pid-rel. Not a baseline of the paper:
            a teacher for a warm start, and ``tools/deck_wait_study.py``'s law.
crest-hover-v1 the same law as ``training/configs/crest.yaml`` imitates (the shipped
            policy's warm start): 1 cm under the crest, on the ``v1`` fit.
==========  =========================================================================
ppo         a trained policy file (``companion.policy``): builds the observation its
            layout names, runs the numpy actor, scales the action; a file whose
            ``horizontal`` is ``pd-v1`` flies N and E with pid-rel's PD instead; for a
            ``deck_crest`` layout it keeps a :class:`~vsqp_common.crest_fit.CrestTracker`
            fed the pad it is shown, a sample each step (``CREST_SAMPLE_S``); a file whose
            ``base`` is ``crest-hold-v1`` adds its network's command to :class:`CrestHover`'s
            on that tracker (:func:`make_base`, :func:`add_base`); a file whose
            ``descent`` is ``calm-fast-v1`` flies the descent's first metres over a calm
            deck with :class:`CalmDescent` instead of its network (:func:`make_descent`).
==========  =========================================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from companion.docking import WaveDock, WaveDockV2, WaveDockV3, WaveDockV4, WaveDockV5
from companion.flight_law import HandoverBook
from companion.observation import (
    ACCEL_LIMIT_NED_M_S2,
    CMD_HISTORY,
    DESCENT_LAWS,
    action_to_accel,
    build_observation,
    fly_horizontal,
    get_layout,
)
from companion.policy import Policy, load_policy
from vsqp_common.crest_fit import NOT_FITTED_RMS_M, SCHEDULES, CrestTracker

D = 2
CREST_SAMPLE_S = 0.1  # the deck_crest layouts' fit samples the pad at the training env's guidance step


class Kinematics(NamedTuple):
    """What guidance sees, each ``(N, 3)`` NED: vehicle p, v, measured a; pad p, v, a;
    and, for the ``deckhist20-v1`` observation, the pad's recent heave ``(N, lags)``
    (``companion.observation.HEAVE_LAGS_S``; None where nobody needs it)."""

    vehicle_pos_ned_m: np.ndarray
    vehicle_vel_ned_m_s: np.ndarray
    vehicle_accel_ned_m_s2: np.ndarray
    pad_pos_ned_m: np.ndarray
    pad_vel_ned_m_s: np.ndarray
    pad_accel_ned_m_s2: np.ndarray
    pad_heave_hist_m: np.ndarray | None = None


class GuidanceLaw(Protocol):
    name: str

    def reset(self, index: np.ndarray | slice) -> None:
        """Forget any memory (integrators) of the vehicles ``index``."""

    def accel(self, k: Kinematics, dt_s: float) -> np.ndarray:
        """Desired acceleration ``(N, 3)`` NED m/s^2, within ACCEL_LIMIT_NED_M_S2."""


@dataclass
class PidRel:
    """PID_rel: descend at a rate relative to the pad that shrinks with height."""

    n: int
    descent_max_m_s: float = 1.5  # relative descent rate far from the pad
    descent_gain_1_s: float = 0.15  # rate = min(max, gain * height)
    kp_vz_1_s: float = 4.0
    ki_vz_1_s2: float = 0.0
    kp_xy_1_s2: float = 1.0
    kd_xy_1_s: float = 1.6
    name: str = "pid-rel"

    def __post_init__(self) -> None:
        self._integral = np.zeros(self.n)

    def reset(self, index: np.ndarray | slice) -> None:
        self._integral[index] = 0.0

    def accel(self, k: Kinematics, dt_s: float) -> np.ndarray:
        rel_pos = k.vehicle_pos_ned_m - k.pad_pos_ned_m
        rel_vel = k.vehicle_vel_ned_m_s - k.pad_vel_ned_m_s
        height = np.maximum(-rel_pos[:, D], 0.0)
        v_ref = np.minimum(self.descent_max_m_s, self.descent_gain_1_s * height)  # down-positive
        err = v_ref - rel_vel[:, D]
        self._integral += err * dt_s
        out = np.empty_like(rel_pos)
        out[:, :D] = -self.kp_xy_1_s2 * rel_pos[:, :D] - self.kd_xy_1_s * rel_vel[:, :D]
        out[:, D] = self.kp_vz_1_s * err + self.ki_vz_1_s2 * self._integral
        return np.clip(out, -ACCEL_LIMIT_NED_M_S2, ACCEL_LIMIT_NED_M_S2)


@dataclass
class PidAbs:
    """PID_abs: position tracking only; velocity loop on the vehicle's own velocity."""

    n: int
    descent_max_m_s: float = 1.0
    descent_gain_1_s: float = 0.15
    kp_pos_1_s: float = 1.0  # position error -> velocity command (horizontal)
    kp_vel_1_s: float = 4.0  # velocity error -> acceleration
    ki_vel_1_s2: float = 0.5
    name: str = "pid-abs"

    def __post_init__(self) -> None:
        self._integral = np.zeros((self.n, 3))

    def reset(self, index: np.ndarray | slice) -> None:
        self._integral[index] = 0.0

    def accel(self, k: Kinematics, dt_s: float) -> np.ndarray:
        err_pos = k.pad_pos_ned_m - k.vehicle_pos_ned_m
        height = np.maximum(err_pos[:, D], 0.0)
        v_cmd = self.kp_pos_1_s * err_pos
        v_cmd[:, D] = np.minimum(self.descent_max_m_s, self.descent_gain_1_s * height)
        err_vel = v_cmd - k.vehicle_vel_ned_m_s
        self._integral += err_vel * dt_s
        out = self.kp_vel_1_s * err_vel + self.ki_vel_1_s2 * self._integral
        return np.clip(out, -ACCEL_LIMIT_NED_M_S2, ACCEL_LIMIT_NED_M_S2)


@dataclass
class HoverHold:
    """Hold a point that moves with the pad (the approach: ``approach_height_m`` over
    it), relative to it as PID_rel flies. Horizontally a PD on the position and velocity
    relative to it (PID_rel's gains) with a slow integral; vertically a position loop
    gives a climb rate relative to the pad (at most ``max_climb_m_s``) that a PI loop on
    the relative vertical velocity tracks. The integrals take out a steady push (wind):
    without them the approach drifted down into the deck under 0.5 m/s^2 gusts in the
    fault matrix."""

    n: int
    kp_xy_1_s2: float = 1.0
    kd_xy_1_s: float = 1.6
    ki_xy_1_s3: float = 0.2
    kp_z_1_s: float = 0.3
    max_climb_m_s: float = 1.5
    kp_vz_1_s: float = 3.0
    ki_vz_1_s2: float = 0.3
    name: str = "hover-hold"

    def __post_init__(self) -> None:
        self._integral = np.zeros((self.n, 3))

    def reset(self, index: np.ndarray | slice) -> None:
        self._integral[index] = 0.0

    def accel(self, k: Kinematics, dt_s: float) -> np.ndarray:
        """``k.pad_*`` is the point to hold (the caller shifts the pad up)."""
        err = k.pad_pos_ned_m - k.vehicle_pos_ned_m
        err_vel = k.pad_vel_ned_m_s - k.vehicle_vel_ned_m_s
        vz_cmd = np.clip(self.kp_z_1_s * err[:, D], -self.max_climb_m_s, self.max_climb_m_s)
        err_vz = vz_cmd + err_vel[:, D]  # relative: it rides the heave, as PID_rel does
        ki = np.array([self.ki_xy_1_s3, self.ki_xy_1_s3, self.ki_vz_1_s2])
        limit = ACCEL_LIMIT_NED_M_S2 / np.maximum(ki, 1e-9)  # no wind-up beyond what the output can use
        self._integral[:, :D] += err[:, :D] * dt_s
        self._integral[:, D] += err_vz * dt_s
        self._integral = np.clip(self._integral, -limit, limit)
        out = ki * self._integral
        out[:, :D] += self.kp_xy_1_s2 * err[:, :D] + self.kd_xy_1_s * err_vel[:, :D]
        out[:, D] += self.kp_vz_1_s * err_vz
        return np.clip(out, -ACCEL_LIMIT_NED_M_S2, ACCEL_LIMIT_NED_M_S2)


class PpoGuidance:
    """A trained policy as a guidance law. Its memory: for the ``cmd`` layouts the last
    ``CMD_HISTORY`` commands it gave each vehicle, for the ``t`` layouts the time it has
    guided each, for a file with a descent law that law's handover (all cleared by
    ``reset``; each call of ``accel`` is a step of ``dt_s``)."""

    def __init__(self, policy: Policy, n: int = 1):
        self.policy = policy
        self.n = n
        self.name = "ppo"
        self._sent = np.zeros((n, CMD_HISTORY, 3))  # newest first
        self._elapsed_s = np.zeros(n)
        layout = get_layout(policy.layout)
        self._crest = CrestTracker(n, CREST_SAMPLE_S, SCHEDULES[layout.crest_fit]) if layout.has("deck_crest") else None
        self._crest_now = np.zeros((n, 2))  # the crest features of the last observation
        self.base = make_base(policy.base, n, self._crest)
        self.descent = make_descent(policy.descent, n)

    def reset(self, index: np.ndarray | slice) -> None:
        self._sent[index] = 0.0
        self._elapsed_s[index] = 0.0
        if self._crest is not None:
            self._crest.reset(index)
        if self.base is not None:
            self.base.reset(index)
        if self.descent is not None:
            self.descent.reset(index)

    def observe(self, k: Kinematics) -> np.ndarray:
        crest = None
        if self._crest is not None:
            crest = self._crest_now = self._crest.update(-k.pad_pos_ned_m[:, D])
        return build_observation(self.policy.layout, *k, self._sent, self._elapsed_s, deck_crest=crest)

    def accel(self, k: Kinematics, dt_s: float) -> np.ndarray:
        obs = self.observe(k)
        accel = fly_horizontal(self.policy.horizontal, obs, action_to_accel(self.policy.act(obs)))
        if self.base is not None:
            accel = add_base(accel, self.base.accel_on(k, *self._crest_now.T, dt_s))
        if self.descent is not None:
            accel = self.descent.command(k, accel, self._crest)
        self._sent[:, 1:] = self._sent[:, :-1]
        self._sent[:, 0] = accel
        self._elapsed_s += dt_s
        return accel


@dataclass
class CalmDescent(HandoverBook):
    """A policy file's descent law ``calm-fast-v1`` (``companion.observation.DESCENT_LAWS``):
    over a calm deck, the descent's vertical axis down to ``handover_m`` over the pad.

    The shipped network comes down from 10 m in the same profile over every deck: about
    6 s to 2.5 m, 8 more for the rest. Over a deck whose heave has a standard deviation
    under ``calm_sigma_m`` (the measured records, 0.05-0.10 m) the deck's motion is small
    against that height, and this law flies a braking curve instead: a descent rate
    relative to the pad of ``sqrt(handover_m_s^2 + 2 brake_m_s2 (h - handover_m))``, at
    most ``max_rate_m_s``, tracked with the curve's own deceleration and the deck's
    acceleration fed forward, so the vehicle reaches ``handover_m`` at about
    ``handover_m_s``, the rate the network descends at there itself. The network flies
    from ``handover_m`` on, and from the first step where the deck is not calm; the
    handover is for good, and so is a :meth:`hand_over` (the companion's hold on stale
    data). The deck is judged on the policy's own crest tracker once it holds
    ``min_samples`` positions (0.1 s apart: 1.9 s of deck; the network flies before).

    The paper's model and sea states 3-5 deviate more than ``calm_sigma_m``, but not always
    over their first samples: a sinusoid of 0.75 m at 0.125 Hz reads calm over 20 samples
    from 16 % of its phases. The law then flies until the deviation passes ``calm_sigma_m``
    or the vehicle reaches ``handover_m``; on the validation episodes that cost no landing
    (docs/training_log.md). Horizontal: the network's command."""

    n: int
    calm_sigma_m: float = 0.1
    min_samples: int = 20
    handover_m: float = 4.0
    handover_m_s: float = 1.4
    brake_m_s2: float = 0.8
    max_rate_m_s: float = 2.5
    kd_1_s: float = 3.0
    name: str = "calm-fast-v1"

    def __post_init__(self) -> None:
        self._open_book(self.n)

    def reset(self, index: np.ndarray | slice) -> None:
        self._reset_book(index)

    def _fly(self, height_m: np.ndarray, tracker: CrestTracker) -> np.ndarray:
        """Which vehicles this law flies this step, the deck seen on ``tracker`` (fed this
        step's pad): a calm deck, the vehicle above the handover height, never handed over
        before. Once a step (it hands over for good)."""
        if self._handed_over.all():  # the rest of the descent is the network's: no deck to judge
            self._flew[:] = False
            return self._flew.copy()
        seen = tracker.count >= self.min_samples
        calm = tracker.spread() < self.calm_sigma_m  # NaN (a garbage pad position): not calm
        self._handed_over |= (height_m <= self.handover_m) | (seen & ~calm)
        self._flew = seen & ~self._handed_over
        self._flown += self._flew
        return self._flew.copy()

    def command(self, k: Kinematics, accel: np.ndarray, tracker: CrestTracker) -> np.ndarray:
        """``accel`` (the network's command) with the vertical axis flown by this law where
        it flies this step (:attr:`flew`). A non-finite network command stays non-finite,
        for the companion to refuse."""
        height = k.pad_pos_ned_m[:, D] - k.vehicle_pos_ned_m[:, D]
        flies = self._fly(height, tracker)
        if not flies.any():
            return accel
        rel_down = k.vehicle_vel_ned_m_s[:, D] - k.pad_vel_ned_m_s[:, D]
        rate = np.sqrt(self.handover_m_s**2 + 2.0 * self.brake_m_s2 * np.maximum(height - self.handover_m, 0.0))
        braking = rate < self.max_rate_m_s  # on the curve, whose rate falls at brake * rel_down / rate
        feed = np.where(braking, -self.brake_m_s2 * rel_down / rate, 0.0)
        down = self.kd_1_s * (np.minimum(rate, self.max_rate_m_s) - rel_down) + feed + k.pad_accel_ned_m_s2[:, D]
        down = np.where(np.isfinite(accel).all(axis=1), down, np.nan)
        out = accel.copy()
        out[flies, D] = np.clip(down[flies], -ACCEL_LIMIT_NED_M_S2[D], ACCEL_LIMIT_NED_M_S2[D])
        return out


class DescentChain:
    """Descent laws flown one after the other on each step's command (``a+b`` in
    ``DESCENT_LAWS``): each gets the command the one before it returned. One law to the
    companion: a hold hands every vehicle over in each, and it flew a vehicle where any did."""

    def __init__(self, laws: list) -> None:
        self.laws = laws
        self.name = "+".join(law.name for law in laws)

    @property
    def handed_over(self) -> np.ndarray:
        return np.logical_and.reduce([law.handed_over for law in self.laws])

    @property
    def flown_steps(self) -> np.ndarray:
        return np.sum([law.flown_steps for law in self.laws], axis=0)

    @property
    def flew(self) -> np.ndarray:
        return np.logical_or.reduce([law.flew for law in self.laws])

    def reset(self, index: np.ndarray | slice) -> None:
        for law in self.laws:
            law.reset(index)

    def hand_over(self, index: np.ndarray | slice) -> None:
        for law in self.laws:
            law.hand_over(index)

    def command(self, k: Kinematics, accel: np.ndarray, tracker: CrestTracker) -> np.ndarray:
        for law in self.laws:
            accel = law.command(k, accel, tracker)
        return accel


def dock_of(law) -> WaveDock | None:
    """The deck dock of a descent law (itself, or one of a chain's), if it has one."""
    laws = law.laws if isinstance(law, DescentChain) else [law]
    return next((x for x in laws if isinstance(x, WaveDock)), None)


DESCENT_FACTORIES = {
    "calm-fast-v1": CalmDescent,
    "wave-dock-v1": WaveDock,
    "wave-dock-v2": WaveDockV2,
    "wave-dock-v3": WaveDockV3,
    "wave-dock-v4": WaveDockV4,
    "wave-dock-v5": WaveDockV5,
}


def make_descent(name: str, n: int) -> CalmDescent | WaveDock | DescentChain | None:
    """A policy's descent law (``companion.observation.DESCENT_LAWS``) for ``n`` vehicles;
    None for ``none``; a chain for names joined by ``+``."""
    if name == "none":
        return None
    parts = name.split("+")
    unknown = [p for p in parts if p not in DESCENT_FACTORIES]
    if unknown or name not in DESCENT_LAWS:
        raise ValueError(f"unknown descent law {name!r}")
    laws = [DESCENT_FACTORIES[p](n) for p in parts]
    return laws[0] if len(laws) == 1 else DescentChain(laws)


@dataclass
class CrestHover:
    """The warm start's teacher of ``training/configs/crest.yaml``: on a deck the
    two-harmonic fit explains (rms under ``regular_rms_m``), hover ``margin_m`` over its
    fitted next crest plus the landing height and let the deck come up; elsewhere PID_rel
    rides the deck. Alone it lands the paper case 93.0 % with a mean v_dz of 0.045 m/s,
    and fails on irregular seas where the fit's rms dips under the threshold
    (docs/training_log.md). ``tools/deck_wait_study.py`` flies its hover alone."""

    n: int
    regular_rms_m: float = 0.013
    margin_m: float = 0.03  # over the crest: a crest fitted low is met near its top, one fitted high sunk to
    landing_m: float = 0.1  # the gym's touchdown height
    sink_m_s: float = 0.01  # the target sinks this fast while the vehicle holds it
    settle_m: float = 0.05  # held: within this of the target
    slow_deck_m_s: float = 0.35  # a deck never faster than this over 1 s (its period too long to fit)...
    creep_m_s: float = 0.1  # ...is met creeping down at this speed...
    rise_hold_m_s: float = 0.2  # ...paused while the deck rises faster than this (it comes up to meet it)
    kp_1_s: float = 0.6
    kd_1_s: float = 3.0
    max_rate_m_s: float = 1.5
    standoff_m: float = 0.6  # over the highest position seen, until a fit exists
    fit: str = "v2"  # the crest tracker's schedule (vsqp_common.crest_fit.SCHEDULES)
    tracker: CrestTracker | None = None
    """A crest tracker its owner feeds and resets (a policy's, as a base law: see
    :meth:`accel_on`); None: its own on ``fit``, fed by :meth:`accel`."""
    name: str = "crest-hover"

    def __post_init__(self) -> None:
        self._own = self.tracker is None
        self._crest = CrestTracker(self.n, CREST_SAMPLE_S, SCHEDULES[self.fit]) if self._own else self.tracker
        self._pid = PidRel(self.n)
        self._held_s = np.zeros(self.n)

    def reset(self, index: np.ndarray | slice) -> None:
        if self._own:
            self._crest.reset(index)
        self._pid.reset(index)
        self._held_s[index] = 0.0

    def accel(self, k: Kinematics, dt_s: float) -> np.ndarray:
        rise, rms = self.deck_crest(k)
        return self.accel_on(k, rise, rms, dt_s)

    def accel_on(self, k: Kinematics, rise: np.ndarray, rms: np.ndarray, dt_s: float) -> np.ndarray:
        """The law's command on the crest ``rise`` (m over the pad) and fit ``rms`` its tracker
        gave for this step (:meth:`deck_crest`, or the owner's tracker fed the same pad)."""
        out = self._pid.accel(k, dt_s)
        hover = self.hover_down_accel(k, rise, rms < NOT_FITTED_RMS_M, dt_s)
        out[:, D] = np.where(self.hovers(k, rms), hover, out[:, D])
        return out

    def deck_crest(self, k: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        """The next crest's height over the pad now and the fit's rms (``NOT_FITTED_RMS_M``
        before a fit), from the tracker fed the pad a sample a call."""
        rise, rms = self._crest.update(-k.pad_pos_ned_m[:, D]).T
        return rise, rms

    def hovers(self, k: Kinematics, rms: np.ndarray) -> np.ndarray:
        """Which vehicles hover (the others ride with pid-rel): where the fit explains the
        deck, and before any fit (the standoff over the highest position seen)."""
        return (rms < self.regular_rms_m) | (rms >= NOT_FITTED_RMS_M)

    def hover_down_accel(self, k: Kinematics, rise_m: np.ndarray, fitted: np.ndarray, dt_s: float) -> np.ndarray:
        """The hover's down acceleration: a climb-rate loop to ``margin_m`` over the crest
        ``rise_m`` above the pad plus the landing height (``standoff_m`` more where nothing
        is ``fitted``), sinking while held; over a slow deck a creep down instead."""
        pad_up = -k.pad_pos_ned_m[:, D]
        up = -k.vehicle_pos_ned_m[:, D]
        rise = np.where(fitted, rise_m, rise_m + self.standoff_m)
        target = pad_up + rise + self.landing_m + self.margin_m - self.sink_m_s * self._held_s
        self._held_s += dt_s * (np.abs(target - up) < self.settle_m)
        rate = np.clip(self.kp_1_s * (target - up), -self.max_rate_m_s, self.max_rate_m_s)
        buf = self._crest.buf
        second = round(1.0 / CREST_SAMPLE_S)  # the deck's fastest change over 1 s
        speed = np.abs(buf[:-second] - buf[second:]).max(axis=0)
        creep = -np.clip(self.kp_1_s * np.maximum(up - pad_up - 1.0, 0.0) + self.creep_m_s, 0.0, self.max_rate_m_s)
        rising = -k.pad_vel_ned_m_s[:, D] > self.rise_hold_m_s
        creep = np.where(rising, np.minimum(creep + self.creep_m_s, 0.0), creep)
        rate = np.where(speed < self.slow_deck_m_s, creep, rate)
        hover = -self.kd_1_s * (rate + k.vehicle_vel_ned_m_s[:, D])
        return np.clip(hover, -ACCEL_LIMIT_NED_M_S2[D], ACCEL_LIMIT_NED_M_S2[D])


@dataclass
class CrestHoverV1(CrestHover):
    """The teacher as ``training/configs/crest.yaml`` imitates it (the shipped policy's warm
    start): 1 cm under the crest, a 5 mm/s sink, a creep that never pauses, the ``v1``
    fit. Alone: the paper case 82.5 %, mean v_dz 0.076 m/s."""

    margin_m: float = -0.01
    sink_m_s: float = 0.005
    rise_hold_m_s: float = np.inf
    fit: str = "v1"
    name: str = "crest-hover-v1"


CREST_HOLD_V1 = {"kp_1_s": 0.4, "kd_1_s": 2.0}
"""The base law ``crest-hold-v1``: CrestHover with a softer hold. Offline on 200 paper
validation episodes, under a 50 ms link each way with 10 % of the commands lost, the
teacher's gains (0.6, 3.0) land 36.5 %, these 90.0 % (88.0 and 90.0 % without faults)."""


def make_base(name: str, n: int, tracker: CrestTracker | None) -> CrestHover | None:
    """A policy's base law (``companion.observation.BASE_LAWS``) for ``n`` vehicles, on the
    policy's own crest ``tracker``; None for ``none``."""
    if name == "none":
        return None
    if name != "crest-hold-v1":
        raise ValueError(f"unknown base law {name!r}")
    if tracker is None:
        raise ValueError(f"base law {name} needs a crest tracker (a deck_crest layout)")
    return CrestHover(n, tracker=tracker, name=name, **CREST_HOLD_V1)


def add_base(action_accel: np.ndarray, base_accel: np.ndarray) -> np.ndarray:
    """The command of a policy with a base law: the law's acceleration plus the action's,
    clipped to the limits (NaN stays NaN for the supervisor to refuse)."""
    return np.clip(action_accel + base_accel, -ACCEL_LIMIT_NED_M_S2, ACCEL_LIMIT_NED_M_S2)


BASELINES = {"pid-rel": PidRel, "pid-abs": PidAbs, "crest-hover": CrestHover, "crest-hover-v1": CrestHoverV1}
GUIDANCE_NAMES = ("ppo", "ppo:PATH", *BASELINES)


def guidance_policy(name: str) -> Policy | None:
    """The policy file a guidance name flies: the shipped one for ``ppo``, PATH's for
    ``ppo:PATH``; None for a baseline."""
    if name == "ppo":
        return load_policy()
    if name.startswith("ppo:"):
        return load_policy(name[4:])
    return None


def make_guidance(name: str, n: int, policy: Policy | None = None) -> GuidanceLaw:
    """``ppo`` (the shipped policy, or ``policy``), ``ppo:PATH``, or a baseline's name."""
    if name == "ppo" and policy is not None:
        return PpoGuidance(policy, n)
    flown = guidance_policy(name)
    if flown is not None:
        return PpoGuidance(flown, n)
    try:
        return BASELINES[name](n)
    except KeyError:
        raise ValueError(f"unknown guidance {name!r}; use one of {', '.join(GUIDANCE_NAMES)}") from None
