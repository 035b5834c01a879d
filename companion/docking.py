"""The deck dock: a model-predictive touchdown in a trough of a deck the wave fit predicts.

Pure numpy, batched over N vehicles, no clock and no I/O: the policy file's descent law
``calm-fast-v1+wave-dock-v1`` (:mod:`companion.guidance`) runs it after the network's
command each guidance step.

Why. The shipped network rides the deck down, and on the paper's fast decks (0.15-0.23 Hz,
up to 3 m/s^2 at a crest) it lands about nine in ten: the inner loop answers a command in
about 0.4 s (half its step response; ``vsqp_common.inner_loop``), and a deck that turns
in that time rises into the vehicle a little past the damage limit. A law that knows the
deck's next seconds and the inner loop's response can plan through the lag instead.

What it does, per vehicle:

1. **Judge the deck.** Every step, the two-harmonic wave of :mod:`vsqp_common.crest_fit`
   is fitted to the pad's positions up to ``test_s`` ago and its forecast compared with
   the ``test_s`` of positions since. A deck whose forecast error (rms) stays under
   ``predictable_m`` for ``sustain`` steps in a row, with ``min_data_s`` of positions
   seen, is predictable: the paper's model is; spectral seas almost never are (their
   error is 0.1-0.6 m where the paper's is 0.02-0.05).
2. **Dock.** Once the deck is predictable, has just passed a crest (it falls, and the
   forecast puts its next trough 0.8-3 s ahead) and the vehicle is over the touchdown
   height, the law takes the vertical axis for good. It plans the gap over the deck (over
   the touchdown height) to close from ``g0`` to zero at the trough, as
   ``s tau + (g0 - s T) (tau / T)^2`` with ``tau`` the time left, ``T`` the time from the
   start and ``s`` = ``settle_m_s`` (0.05 m/s) the closing rate at the trough, and on at
   ``s`` after it: through the gym's touchdown height and on to the deck itself. (Held at
   zero instead, the gym counts a hover 0.1 m over the deck as a landing: 95 % of the
   paper's validation episodes, while 3 of 20 SITL landings, whose contact is physical,
   hovered to the 60 s limit; docs/training_log.md.) It tracks the forecast deck plus
   that gap with a model-predictive controller: ``HORIZON`` steps of the inner loop's
   discrete model (``vsqp_common.inner_loop``, 4th order) from the vehicle's state, with
   the deck's forecast acceleration as the nominal command, least squares on position and
   velocity, the command bounded by the acceleration limit (:func:`box_qp`).
3. **Hand over.** A :meth:`WaveDock.hand_over` (the companion's hold on stale data, or
   its loop too slow) gives the vehicle back to the network for good. A vehicle found
   ``LOST_M`` over its plan after the trough, or not down ``OVERDUE_S`` after it, goes
   back to the network until the next crest starts a new plan. The network always flies
   the horizontal.

**Version 2** (``wave-dock-v2``, :class:`WaveDockV2`) adds five rules, each off
in :class:`WaveDock`'s defaults so ``wave-dock-v1`` flies as it did:

- *A second forecast test.* The fit up to 4 s ago must also forecast the 4 s since within
  ``long_predictable_m`` (0.12 m). A sea's two-harmonic forecast sometimes passes the 2 s
  test by luck, rarely both: it lets the 2 s test loosen to 0.05 m held for 5 steps, and
  the gate passes sooner on the paper's decks.
- *A calm deck is the network's.* A deck whose standard deviation is under ``min_sigma_m``
  (0.1 m, the calm descent's own bound) is not docked: the absolute forecast test reads
  every small motion predictable, and the measured records landed worse docked.
- *A plan the vehicle cannot fly is not started.* The bounded plan's own prediction must
  meet its trough within ``max_miss_m`` (0.3 m). A deck falling away faster than the
  vehicle can follow it (the acceleration limit, the inner loop's lag) otherwise leaves it
  0.5 m high at the trough, and the rising deck hits it.
- *A slow deck docks at any phase.* Where the forecast deck accelerates under
  ``slow_accel_m_s2`` (1 m/s^2) over the next 3.2 s, the plan touches down
  ``gap / slow_close_m_s`` ahead (within ``trough_s``) instead of waiting for a trough: on
  an 8-13 s deck the next trough often comes after the network has landed.
- *The vehicle's own gain.* From its reset on, the law runs the nominal model open loop on
  every command sent (the network's too) and fits the ratio of the measured acceleration
  to the model's, forgetting over ``gain_memory_s`` (5 s), bounded to ``gain_bounds``. It
  plans in the vehicle's own acceleration and divides the command by that gain. A vehicle
  answering 20 % short of the model missed its plans otherwise: the fault matrix's gain
  -20 % cell landed 8 of the 13 it docked.

**Version 3** (``wave-dock-v3``, :class:`WaveDockV3`) judges the deck from the
descent's start. The dock keeps its own memory of the deck (:attr:`WaveDock.deck`, not the
network's tracker, which starts at the descent as in training), and the companion gives it
the 20 s of deck the beacon's track saw before the descent (:meth:`WaveDock.watch_deck`;
its approach hover waits for them). The gate, which needs 10 s of deck and passed a median
13.6 s into the descent, when the vehicle was low or down, then passes at once; so a plan
starts only within ``max_start_gap_m`` (1.5 m) of the touchdown height: from 8 m, plans of
3 s at most dove onto the deck. Without a watched deck (the gym's episodes start at 10 m
with none) version 3 flies as version 2.

**Version 4** (``wave-dock-v4``, :class:`WaveDockV4`) may start a plan while the
deck still rises, for the trough after its crest (within ``trough_s`` too). Versions 1-3
start only past a crest, and on a deck falling from it faster than the vehicle can follow
(2-3 m/s^2 at its peaks, the command's limit 2.5) that plan missed its trough by 0.6-1.2 m
and was not started: the network landed those decks 85 % offline and crashed the fault
matrix's hard cell on them. Started before the crest, the vehicle is already descending
when the deck turns.

**Version 5** (``wave-dock-v5``, :class:`WaveDockV5`; shipped) also follows down the decks
the wave fit refuses: a spectral sea's, whose two harmonics of one frequency forecast 2 s
within 0.1-0.6 m, left to the network by versions 1-4 (it lands sea states 3-5 at a mean
0.24-0.35 m/s, 1.6-2.3 times softer than PID_rel, where the issue asks 3). A linear
predictor (:func:`ar_fit`, order ``follow_order``, least squares over the deck's memory)
of a sum of sinusoids is exact, and of the seas' narrow band of them forecasts 1 s within
millimetres noise-free (a median 2 mm over sea states 3-5, the paper's walked deck 54 mm);
the beacon's whole millimetres of height make that about 18 mm. Where the wave fit's test
fails, the deck moves at least ``follow_min_sigma_m``, has not accelerated over
``follow_max_accel_m_s2`` in its memory, and the predictor fitted up to ``follow_test_s``
ago forecast the time since within ``follow_predictable_m`` (the median of its last
``follow_sustain`` tests), a vehicle within ``max_start_gap_m`` of the touchdown height
starts a follow plan: the same gap curve (closing at ``follow_close_m_s`` on average, at
``settle_m_s`` at its end and on to the deck) on the predictor's forecast
(:func:`ar_ahead`) instead of to a trough, planned by the same controller. A deck forecast
to accelerate over ``follow_max_accel_m_s2`` within the horizon, or a plan its vehicle
cannot fly (``max_miss_m``), is not started; the lost and overdue rules and the handover
hold as for the trough plans. The paper's walked decks mostly fail the test and fly as
version 4; calm decks (the measured records) are the network's (docs/training_log.md,
"Following a sea's deck").

The vehicle's inner-loop states beyond its measured position, velocity and acceleration
come from the model run on the commands this law returned (:attr:`WaveDock.model_state`).

**The loop's delay** (:meth:`WaveDock.set_loop_delay`; the companion tells it the TIMESYNC
round trip each tick, ``run_episodes`` the env's own delays). A state ``d_obs`` old and a
command acting ``d_cmd`` late make a loop ``L = d_obs + d_cmd`` long, and only the sum
matters: the plan starts from the model carried ``L`` on from the observation, on the
commands returned before this one (each acts from ``L`` minus its age in steps), against
the deck forecast ``L`` ahead; the tracked model and the gain fit's open-loop model run
as late. Untold, 50 ms each way (10 % of the commands lost) cost the dock 22 points offline
as the SITL flies, more than the network lost; told, 6 (docs/training_log.md, "The dock
through the link"). 0 (the default) flies as before.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.interpolate import CubicSpline

from companion.flight_law import HandoverBook
from companion.observation import ACCEL_LIMIT_NED_M_S2
from vsqp_common.crest_fit import MEMORY_S, SCHEDULES, CrestTracker, fit_wave, wave_ahead
from vsqp_common.inner_loop import ACC, POS, VEL, discretise

D = 2
HORIZON = 30  # planning steps of STEP_S
STEP_S = 0.1  # the guidance step the plan is made in (the policy's)
MODEL_ORDER = 4  # the inner-loop model the plan predicts with (the env's)
MIN_FIT = 60  # positions a fit needs (6 s at 0.1 s)
LEAD_SUBSTEPS = 10  # the loop's delay is flown in steps of STEP_S / this
MAX_LEAD_S = 0.3  # the longest loop delay planned through
MAX_WATCH_S = 60.0  # the longest deck an owner may watch before the descent (the companion's dock_watch_s)
LEAD_HISTORY = 1 + int(np.ceil(MAX_LEAD_S / STEP_S))  # commands kept: those a delay that long leaves in flight


@dataclass(frozen=True)
class DockPlanner:
    """The model-predictive controller's matrices, for the inner-loop model at ``STEP_S``.

    A plan of ``HORIZON`` commands ``u = a_nom + delta`` minimises
    ``|Fp x0 + Gp u - p_ref|^2 + w_v |Fv x0 + Gv u - v_ref|^2 + lam |delta|^2``:
    ``gain`` is its unconstrained solution for ``delta`` on the residuals, ``hessian`` and
    ``stack`` the problem :func:`box_qp` solves with the bounds."""

    free_p: np.ndarray  # (H, ns): position after j steps from the state
    free_v: np.ndarray
    forced_p: np.ndarray  # (H, H): position after j steps from command i
    forced_v: np.ndarray
    stack: np.ndarray  # (2H, H): [Gp; sqrt(w_v) Gv]
    hessian: np.ndarray  # (H, H)
    gain: np.ndarray  # (H, 2H)
    w_v: float


@lru_cache(maxsize=4)
def dock_planner(w_v: float = 0.3, lam: float = 0.02) -> DockPlanner:
    """The planner of the inner-loop model (cached: it is the same for every vehicle)."""
    m = discretise(MODEL_ORDER, STEP_S)
    powers = [np.linalg.matrix_power(m.ad, j) for j in range(HORIZON + 1)]
    free_p = np.array([powers[j][POS] for j in range(1, HORIZON + 1)])
    free_v = np.array([powers[j][VEL] for j in range(1, HORIZON + 1)])
    forced_p, forced_v = np.zeros((HORIZON, HORIZON)), np.zeros((HORIZON, HORIZON))
    for j in range(1, HORIZON + 1):
        for i in range(j):
            x = powers[j - 1 - i] @ m.bd
            forced_p[j - 1, i], forced_v[j - 1, i] = x[POS], x[VEL]
    stack = np.vstack([forced_p, np.sqrt(w_v) * forced_v])
    hessian = stack.T @ stack + lam * np.eye(HORIZON)
    return DockPlanner(free_p, free_v, forced_p, forced_v, stack, hessian, np.linalg.solve(hessian, stack.T), w_v)


def box_qp(
    hessian: np.ndarray, q: np.ndarray, lo: np.ndarray, hi: np.ndarray, x0: np.ndarray, iters: int = 60
) -> np.ndarray:
    """``argmin 0.5 x' H x - q' x`` subject to ``lo <= x <= hi``, each column of ``q``
    ``(H, n)`` a problem, by accelerated projected gradient (FISTA) from ``x0``."""
    step = 1.0 / np.linalg.eigvalsh(hessian).max()
    x = np.clip(x0, lo, hi)
    y, t = x.copy(), 1.0
    for _ in range(iters):
        nxt = np.clip(y - step * (hessian @ y - q), lo, hi)
        t_next = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        y = nxt + ((t - 1.0) / t_next) * (nxt - x)
        x, t = nxt, t_next
    return x


FIT_QUANTUM = 20  # fits use the newest multiple of this many positions: few lengths, their matrices cached


def _by_length(count: np.ndarray, least: int):
    """``(length, columns)`` for each fit length of at least ``least``: a fit uses each
    deck's own positions only (a tracker fills a reset deck's memory with its first
    position), their newest multiple of ``FIT_QUANTUM`` (``crest_fit`` caches the
    matrices of each length: a length a step would rebuild them every step)."""
    length = (count // FIT_QUANTUM) * FIT_QUANTUM
    for size in np.unique(length[length >= least]):
        yield int(size), np.flatnonzero(length == size)


AR_PAST = 4  # positions before the newest the forecast's spline runs through (smooth at the start)


def ar_fit(up_m: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
    """The linear predictor of each column of ``up_m`` ``(L, n)`` (newest first, ``STEP_S``
    apart): ``y[t] = sum_i c_i y[t-1-i]`` on the positions relative to the newest, by least
    squares over the whole memory. Returns ``c`` ``(order, n)`` and those relative
    positions, oldest first ``(L, n)``. A sum of K sinusoids obeys such a recurrence of
    order 2K exactly; a sea's narrow band of them nearly, over a few seconds."""
    y = (up_m - up_m[:1])[::-1]
    rows = len(y) - order
    lagged = np.stack([y[order - 1 - i : order - 1 - i + rows] for i in range(order)], axis=-1)  # (rows, n, order)
    normal = np.einsum("rnp,rnq->npq", lagged, lagged)
    normal += (1e-12 * np.trace(normal, axis1=1, axis2=2)[:, None, None] + 1e-15) * np.eye(order)  # a still deck's
    rhs = np.einsum("rnp,rn->np", lagged, y[order:])
    return np.linalg.solve(normal, rhs[..., None])[..., 0].T, y


def ar_run(coef: np.ndarray, y: np.ndarray, steps: int) -> np.ndarray:
    """``steps`` positions ``(steps, n)`` after the newest of ``y`` (oldest first, relative
    to the newest), the predictor ``coef`` run on its own forecasts."""
    order = len(coef)
    hist = y[::-1][:order].copy()  # newest first
    out = np.empty((steps, y.shape[1]))
    for k in range(steps):
        out[k] = np.einsum("pn,pn->n", coef, hist)
        hist = np.vstack([out[k][None], hist[:-1]])
    return out


def forecast_error(buf: np.ndarray, count: np.ndarray, lag: int, rise) -> np.ndarray:
    """Per deck, the rms error over the last ``lag`` positions of a forecast made from those
    before them (inf where there are too few): ``rise(past)`` gives, from the positions up to
    ``lag`` steps ago ``(L, m)`` (newest first), the ``lag`` after them ``(lag, m)`` as rises
    over the newest."""
    err = np.full(buf.shape[1], np.inf)
    for length, cols in _by_length(count, MIN_FIT + lag):
        past = buf[lag:length, cols]
        seen = buf[:lag, cols][::-1]  # oldest first, as the forecast runs
        err[cols] = np.sqrt(np.mean((past[0][None] + rise(past) - seen) ** 2, axis=0))
    return err


def ar_forecast_error(buf: np.ndarray, count: np.ndarray, lag: int, order: int) -> np.ndarray:
    """Per deck, the rms error of the predictor fitted on its positions up to ``lag`` steps
    ago over the ``lag`` since (inf where there are too few positions)."""
    return forecast_error(buf, count, lag, lambda past: ar_run(*ar_fit(past, order), lag))


def ar_ahead(buf: np.ndarray, count: np.ndarray, rows: np.ndarray, order: int):
    """The decks ``rows``' forecasts by their predictors, as :func:`wave_ahead` gives the
    fit's: a function of ``t`` ``(H, len(rows))`` (s after the newest position, up to the
    plan's horizon and the loop's delay) returning the rise over the newest position, the
    velocity and the acceleration, each ``(H, len(rows))``, from a cubic spline through the
    last positions and the forecast (scipy)."""
    steps = HORIZON + LEAD_HISTORY + 2
    path = np.zeros((AR_PAST + 1 + steps, len(rows)))
    for length, cols in _by_length(count[rows], MIN_FIT):
        coef, y = ar_fit(buf[:length, rows[cols]], order)
        path[:, cols] = np.vstack([y[-1 - AR_PAST :], ar_run(coef, y, steps)])
    spline = CubicSpline(STEP_S * np.arange(-AR_PAST, steps + 1), path, axis=0)
    cols = np.arange(len(rows))

    def ahead(t: np.ndarray):
        return tuple(spline(t, nu)[:, cols, cols] for nu in (0, 1, 2))

    return ahead


@dataclass
class WaveDock(HandoverBook):
    """The dock for ``n`` vehicles (module docstring). Its deck is its own memory
    (:attr:`deck`, a ``CrestTracker`` fed the pad each step, 0.1 s apart)."""

    n: int
    predictable_m: float = 0.04
    test_s: float = 2.0
    sustain: int = 10
    min_data_s: float = 10.0
    trough_s: tuple[float, float] = (0.8, 3.0)
    touchdown_m: float = 0.1  # the gym's touchdown height: the gap is measured over it
    min_gap_m: float = 0.15
    settle_m_s: float = 0.05  # the gap's closing rate at the trough and after it, to the deck itself
    accel_limit_m_s2: float = float(ACCEL_LIMIT_NED_M_S2[D])
    # wave-dock-v2's rules (WaveDockV2); these defaults turn them off
    long_test_s: float = 4.0  # a second forecast test: the fit up to this long ago, over the time since...
    long_predictable_m: float = np.inf  # ...must err (rms) under this too
    min_sigma_m: float = 0.0  # a deck calmer than this (standard deviation) is left to the network
    max_miss_m: float = np.inf  # a plan whose bounded solution misses its trough by more is not started
    slow_accel_m_s2: float = 0.0  # a deck whose forecast acceleration stays under this docks at any phase...
    slow_close_m_s: float = 0.5  # ...planned to touch down in gap / this (within trough_s)
    learn_gain: bool = False  # plan with the vehicle's response gain, fitted on the flight so far
    gain_memory_s: float = 5.0  # the fit's forgetting time
    gain_bounds: tuple[float, float] = (0.6, 1.5)
    # wave-dock-v3's (WaveDockV3)
    max_start_gap_m: float = np.inf  # a plan starts only this near the touchdown height...
    watch_s: float = 0.0  # ...and the owner gives the deck seen this long before the descent (watch_deck)
    # wave-dock-v4's (WaveDockV4)
    start_rising: bool = False  # a plan may start while the deck still rises, for the trough after its crest
    # wave-dock-v5's (WaveDockV5)
    follow: bool = False  # a deck the wave fit does not forecast but a linear predictor does is followed down
    follow_order: int = 12  # the predictor's order (positions STEP_S apart)
    follow_test_s: float = 1.0  # its fit up to this long ago must forecast the time since...
    follow_predictable_m: float = 0.02  # ...within this (rms), the median of...
    follow_sustain: int = 10  # ...its last this many tests (a step the deck was not a candidate counts as failed)
    follow_close_m_s: float = 0.4  # the follow plan's mean closing rate (its end's is settle_m_s)
    follow_max_accel_m_s2: float = 2.0  # a deck that accelerated more in its memory, or is forecast to, is not followed
    follow_min_sigma_m: float = 0.2  # nor one calmer than this (standard deviation): the network lands those
    name: str = "wave-dock-v1"

    def __post_init__(self) -> None:
        self.planner = dock_planner()
        self._model = discretise(MODEL_ORDER, STEP_S)
        self.model_state = np.zeros((self._model.n_states, self.n))  # up-positive
        self._open_book(self.n)
        self._docking = np.zeros(self.n, dtype=bool)  # flying a plan to a trough
        self._following = np.zeros(self.n, dtype=bool)  # flying a follow plan (follow)
        self._followed = np.zeros(self.n, dtype=int)  # steps flown on follow plans, since the reset
        self._follow_err = np.full((self.follow_sustain, self.n), np.inf)  # the predictor's last tests, newest first
        self._good = np.zeros(self.n, dtype=int)
        self._tau = np.zeros(self.n)  # s to the planned trough
        self._span = np.ones(self.n)  # s from the dock's start to the trough
        self._gap0 = np.zeros(self.n)
        self._open = np.zeros((self._model.n_states, self.n))  # the model run open loop on the commands
        self._sxy, self._sxx = np.zeros(self.n), np.zeros(self.n)  # the gain fit's sums
        self._fine = discretise(MODEL_ORDER, STEP_S / LEAD_SUBSTEPS)
        self._sent = np.zeros((LEAD_HISTORY, self.n))  # the commands returned (up, m/s^2), newest first
        self._lead_q = np.zeros(self.n, dtype=int)  # the loop's delay, in substeps (set_loop_delay)
        self.deck = CrestTracker(self.n, STEP_S, SCHEDULES["v3"])  # the deck's memory (only pushed, never fitted)
        self._fed: np.ndarray | None = None  # the deck's position this step, if the owner gave it (feed_deck)

    def reset(self, index: np.ndarray | slice) -> None:
        self._reset_book(index)
        self._docking[index] = self._following[index] = False
        self._followed[index] = 0
        self._good[index] = 0
        self._follow_err[:, index] = np.inf
        self.model_state[:, index] = 0.0
        self._open[:, index] = 0.0
        self._sxy[index] = self._sxx[index] = 0.0
        self._sent[:, index] = 0.0
        self.deck.reset(index)

    def watch_deck(self, index: np.ndarray | slice, up_m: np.ndarray) -> None:
        """The deck the vehicles ``index`` saw before their descent: its up-positions
        ``(L,)`` or ``(L, len(index))``, oldest first, ``STEP_S`` apart, the newest the last
        before the descent's first step (at most ``MEMORY_S`` of them are kept). Call it after
        :meth:`reset`: the gate then judges the deck from the descent's start."""
        for up in np.asarray(up_m, float)[-int(round(MEMORY_S / STEP_S)) :]:
            self.deck.push(np.broadcast_to(up, np.arange(self.n)[index].shape), index)

    def feed_deck(self, up_m: np.ndarray) -> None:
        """The decks' up-positions ``(n,)`` at this step's nominal time, for the next
        :meth:`command` to remember instead of the pad it is given. The companion's ticks
        come a few milliseconds early or late, and a memory sampled at them is a sea's
        deck with noise the follow plan's predictor cannot take (over the SITL its 1 s test
        flickered between 3 and 90 mm); the companion samples the beacon's track on the
        dock's own 0.1 s grid instead."""
        self._fed = np.asarray(up_m, float).copy()

    def set_loop_delay(self, index: np.ndarray | slice, delay_s: np.ndarray | float) -> None:
        """The loop's delay for the vehicles ``index``: how old their state is when it
        reaches this law plus how late a command acts on board (s; the companion's TIMESYNC
        round trip), at most ``MAX_LEAD_S``. The plan starts from the state predicted that
        far ahead on the commands already returned, against the deck forecast as far
        ahead; the gain is fitted on the model run as late. 0 (the default): none."""
        delay = np.clip(np.nan_to_num(np.asarray(delay_s, float)), 0.0, MAX_LEAD_S)
        self._lead_q[index] = np.rint(delay * LEAD_SUBSTEPS / STEP_S).astype(int)

    @property
    def loop_delay_s(self) -> np.ndarray:
        """Per vehicle, the loop delay planned through (s, in steps of ``STEP_S / LEAD_SUBSTEPS``)."""
        return self._lead_q * (STEP_S / LEAD_SUBSTEPS)

    @property
    def follow_steps(self) -> np.ndarray:
        """Steps each vehicle flew on follow plans since its reset (of :attr:`flown_steps`)."""
        return self._followed.copy()

    def _advance(self, x: np.ndarray, rows: np.ndarray, scale: np.ndarray, last: int, newest: int) -> np.ndarray:
        """The model's states ``x`` ``(ns, len(rows))`` at the observation's instant carried
        over its first ``last`` substeps after it (each vehicle at most its loop delay
        further when ``newest`` is 1), each substep under the command acting on board then.
        A command returned ``m`` steps before the newest acts from the delay minus ``m``
        steps on; ``newest`` is the age in steps of ``_sent``'s first (0: returned this step,
        1: the step before). ``scale``: the vehicles' gains on the command."""
        q = self._lead_q[rows]
        sent = self._sent[:, rows]
        cols = np.arange(len(rows))
        for i in range(last):
            age = -((i - q) // LEAD_SUBSTEPS)  # steps before this step's command, of the one acting at substep i
            u = sent[np.clip(age - newest, 0, LEAD_HISTORY - 1), cols] * scale
            nxt = self._fine.ad @ x + self._fine.bd[:, None] * u[None, :]
            x = nxt if newest == 0 else np.where((i < q)[None, :], nxt, x)
        return x

    def hand_over(self, index: np.ndarray | slice) -> None:
        super().hand_over(index)
        self._docking[index] = self._following[index] = False

    def predictable(self, buf: np.ndarray, count: np.ndarray) -> np.ndarray:
        """Update and return which decks are predictable, from the tracker's positions
        ``buf`` ``(L, n)`` (newest first) and counts ``count`` ``(n,)``."""
        err = self._forecast_error(buf, count, self.test_s) < self.predictable_m  # NaN positions: not predictable
        if np.isfinite(self.long_predictable_m) and err.any():  # only where the first test passed: half the cost
            err &= self._forecast_error(buf, np.where(err, count, 0), self.long_test_s) < self.long_predictable_m
        self._good = np.where(err, self._good + 1, 0)
        return (self._good >= self.sustain) & (count >= int(round(self.min_data_s / STEP_S)))

    def _forecast_error(self, buf: np.ndarray, count: np.ndarray, test_s: float) -> np.ndarray:
        """Per deck, the rms error of the wave fitted on its positions up to ``test_s`` ago
        over the ``test_s`` since (inf where there are too few positions)."""
        lag = int(round(test_s / STEP_S))
        ahead = STEP_S * np.arange(1, lag + 1)
        return forecast_error(buf, count, lag, lambda past: wave_ahead(*fit_wave(past, STEP_S)[:2], ahead)[0])

    def command(self, k, accel: np.ndarray, tracker: CrestTracker | None = None) -> np.ndarray:
        """``accel`` with the vertical axis of the docking vehicles planned by this law. A
        non-finite network command stays non-finite, for the companion to refuse. The deck
        is judged on this law's own memory of it (:attr:`deck`, fed the pad each step and
        what :meth:`watch_deck` gave), not on the network's ``tracker``, which starts at the
        descent as in training."""
        z = -k.vehicle_pos_ned_m[:, D]
        vz = -k.vehicle_vel_ned_m_s[:, D]
        az = -k.vehicle_accel_ned_m_s2[:, D]
        pad_up = -k.pad_pos_ned_m[:, D]
        self.deck.push(pad_up if self._fed is None else self._fed)
        self._fed = None
        if self.learn_gain:
            self._fit_gain(az)
        out = accel
        live = ~self._handed_over
        if live.any():
            out = self._dock(z, vz, az, pad_up, accel, live)
        self._flew = self._docking | self._following
        self._flown += self._flew
        self._followed += self._following
        self._track(z, vz, az, out)
        return out

    def _dock(self, z, vz, az, pad_up, accel, live) -> np.ndarray:
        out = self._dock_wave(z, vz, az, pad_up, accel, live & ~self._following)
        if self.follow:
            out = self._dock_follow(z, vz, az, pad_up, out, live)
        return out

    def _dock_wave(self, z, vz, az, pad_up, accel, live) -> np.ndarray:
        """The plans to a trough of the decks the wave fit forecasts (steps 1-2 of the module
        docstring), for the vehicles ``live``."""
        buf, count = self.deck.buf, np.minimum(self.deck.count, len(self.deck.buf))
        ok = self.predictable(buf, count) & live
        if self.min_sigma_m > 0 and ok.any():
            ok &= self.deck.spread() >= self.min_sigma_m
        fit = ok | self._docking
        if not fit.any():
            return accel
        rows = np.flatnonzero(fit)
        omega, coef = np.zeros(len(rows)), np.zeros((5, len(rows)))
        for length, cols in _by_length(count[rows], MIN_FIT):
            omega[cols], coef[:, cols], _ = fit_wave(buf[:length, rows[cols]], STEP_S)
        gap = z[rows] - pad_up[rows] - self.touchdown_m
        start, t_trough = np.zeros(len(rows), dtype=bool), np.zeros(len(rows))
        could = ok[rows] & ~self._docking[rows] & (gap > self.min_gap_m) & (gap < self.max_start_gap_m)
        may = np.flatnonzero(could)  # could start a plan
        if len(may):
            start[may], t_trough[may] = self._touchdown_time(omega[may], coef[:, may], gap[may])
        new = rows[start]
        self._docking[new] = True
        self._tau[new], self._span[new], self._gap0[new] = t_trough[start], t_trough[start], gap[start]
        lost = self._docking[rows] & ~start & self._lost(gap, rows)
        self._docking[rows[lost]] = False  # the network's until the next crest starts a new plan
        fly = self._docking[rows]
        if not fly.any():
            return accel
        r = rows[fly]
        om, cf = omega[fly], coef[:, fly]
        plan = self._plan(z[r], vz[r], az[r], pad_up[r], lambda t: wave_ahead(om, cf, t), r)
        return self._fly(accel, r, *plan, new, self._docking)

    def _dock_follow(self, z, vz, az, pad_up, accel, live) -> np.ndarray:
        """Version 5's follow plans (module docstring): a vehicle within ``max_start_gap_m``
        over a deck the wave fit's test refuses, moving at least ``follow_min_sigma_m``, not
        accelerating over ``follow_max_accel_m_s2`` in its memory nor in the forecast, whose
        linear predictor (:func:`ar_fit`) forecast the last ``follow_test_s`` within
        ``follow_predictable_m`` (the median of the last ``follow_sustain`` tests), closes
        the gap at ``follow_close_m_s`` on average and at ``settle_m_s`` at the end,
        tracking the predictor's forecast of the deck."""
        buf, count = self.deck.buf, np.minimum(self.deck.count, len(self.deck.buf))
        gap = z - pad_up - self.touchdown_m
        lag = int(round(self.follow_test_s / STEP_S))
        least = MIN_FIT + lag
        idle = live & ~self._docking & ~self._following & (self._good == 0) & (count >= least)  # the wave test fails
        if idle.any():
            idle &= self.deck.spread() >= max(self.min_sigma_m, self.follow_min_sigma_m)
            idle &= self._peak_accel(buf, count) < self.follow_max_accel_m_s2
        err = ar_forecast_error(buf, np.where(idle, count, 0), lag, self.follow_order)  # inf where not a candidate
        self._follow_err = np.vstack([err[None], self._follow_err[:-1]])
        passed = np.median(self._follow_err, axis=0) < self.follow_predictable_m
        could = passed & idle & (gap > self.min_gap_m) & (gap < self.max_start_gap_m)  # a candidate now, too
        new = np.flatnonzero(could)
        if len(new):  # a deck forecast to accelerate more than the vehicle can follow is not followed
            grid = np.broadcast_to(STEP_S * np.arange(1, HORIZON + 1)[:, None], (HORIZON, len(new)))
            _, _, acc = ar_ahead(buf, count, new, self.follow_order)(grid)
            new = new[np.abs(acc).max(axis=0) < self.follow_max_accel_m_s2]
        if len(new):
            span = np.maximum(2.0 * gap[new] / (self.follow_close_m_s + self.settle_m_s), self.trough_s[0])
            self._following[new] = True
            self._follow_err[:, new] = np.inf
            self._tau[new], self._span[new], self._gap0[new] = span, span, gap[new]
        r = np.flatnonzero(self._following & live)
        if len(r):
            lost = self._lost(gap[r], r)
            self._following[r[lost]] = False  # the network's, until a new plan starts
            r = r[~lost]
        if not len(r):
            return accel
        plan = self._plan(z[r], vz[r], az[r], pad_up[r], ar_ahead(buf, count, r, self.follow_order), r)
        return self._fly(accel, r, *plan, new, self._following)

    @staticmethod
    def _peak_accel(buf: np.ndarray, count: np.ndarray) -> np.ndarray:
        """Per deck, the largest acceleration (m/s^2) its memory shows: second differences
        over 0.2 s either side (a millimetre of the beacon's rounding reads 0.02 m/s^2
        there). Where a deck has fewer positions, its first ones count as still."""
        span = 2
        acc = (buf[: -2 * span] - 2.0 * buf[span:-span] + buf[2 * span :]) / (span * STEP_S) ** 2
        valid = np.arange(len(acc))[:, None] + 2 * span < count[None, :]
        return np.where(valid, np.abs(acc), 0.0).max(axis=0)

    def _fly(self, accel, r, down, miss, new, flying) -> np.ndarray:
        """``accel`` with the vertical of the vehicles ``r`` their plans' first commands
        ``down``, except a plan started now (``new``) whose bounded solution misses by more
        than ``max_miss_m``: the vehicle cannot fly it, and it is not started (``flying``,
        the mode's flags, cleared). A non-finite network command stays non-finite."""
        unmet = np.isin(r, new) & (miss > self.max_miss_m)
        if unmet.any():
            flying[r[unmet]] = False
            r, down = r[~unmet], down[~unmet]
            if not len(r):
                return accel
        self._tau[r] -= STEP_S
        out = accel.copy()
        finite = np.isfinite(accel[r]).all(axis=1)
        out[r, D] = np.where(finite, down, np.nan)
        return out

    def _touchdown_time(self, omega: np.ndarray, coef: np.ndarray, gap: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For decks that could start a plan (their fits, the gap over the touchdown height):
        which can start one now, and the planned touchdown (s ahead). The next trough, when
        it is ``trough_s`` ahead and the deck falls now (past its crest; with
        ``start_rising`` also while it still rises, the trough after its crest); on a slow
        deck, ``gap / slow_close_m_s``."""
        grid = 0.05 * np.arange(65)  # the forecast's 3.2 s, for the next trough
        _, vel_g, acc_g = wave_ahead(omega, coef, grid)
        turn = (vel_g[:-1] < 0) & (vel_g[1:] >= 0)  # up-velocity from falling to rising
        t_trough = grid[np.argmax(turn, axis=0)]
        lo, hi = self.trough_s
        phase_ok = (vel_g[0] < 0) | self.start_rising  # past the crest (v1-v3), or at any phase (v4)
        at_trough = turn.any(axis=0) & phase_ok & (t_trough > lo) & (t_trough < hi)
        slow = np.abs(acc_g).max(axis=0) < self.slow_accel_m_s2
        t_slow = np.clip(gap / self.slow_close_m_s, lo + STEP_S, hi - STEP_S)
        return at_trough | slow, np.where(at_trough | ~slow, t_trough, t_slow)

    def _gap_ref(self, tau: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The planned gap over the touchdown height and its rate, ``tau`` s before the
        trough (negative: after it), for the docking vehicles ``r``: ``g0`` at the start,
        closing at ``settle_m_s`` through zero at the trough and on, to at most
        ``FLOOR_M`` into the deck."""
        close = self.settle_m_s
        span = np.maximum(self._span[r], STEP_S)
        gap0 = self._gap0[r]
        curve = (gap0 - close * span) / span**2  # gap = close tau + curve tau^2
        ahead = tau > 0
        gap = np.where(ahead, close * tau + curve * tau**2, close * tau)
        rate = np.where(ahead, -close - 2.0 * curve * tau, -close)
        floor = -self.touchdown_m - self.FLOOR_M
        return np.maximum(gap, floor), np.where(gap > floor, rate, 0.0)

    FLOOR_M = 0.05  # the plan's deepest: this far into the deck (it presses on it, no more)
    LOST_M = 0.4  # a docking vehicle this far over its plan's gap after the trough waits again...
    OVERDUE_S = 3.0  # ...and so does one still not down this long after the planned trough

    def _lost(self, gap: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Which docking vehicles of ``rows`` (their gap over the touchdown height ``gap``)
        left the plan after its trough: a contact the companion called and the autopilot
        refused leaves a vehicle resuming well over it, and the plan carried on from there
        would dive for the deck. They go back to waiting for a crest (:meth:`_dock`)."""
        tau = self._tau[rows]
        want, _ = self._gap_ref(tau, rows)
        return ((tau < 0) & (gap - want > self.LOST_M)) | (tau < -self.OVERDUE_S)

    def _plan(self, z, vz, az, pad_up, ahead, r) -> np.ndarray:
        """The first planned command (down, m/s^2) of the docking vehicles ``r``, and by how
        far (m) the plan's own prediction of the vehicle misses the reference at the trough
        (the bounds can make a plan unflyable: a deck falling away faster than the vehicle
        can follow it down). ``ahead(t)``: the deck's forecast rise over its newest position,
        velocity and acceleration at ``t`` ``(H, len(r))`` s after it (:func:`wave_ahead` of
        the fit, or the follow plan's :func:`ar_ahead`)."""
        p = self.planner
        lead = self._lead_q[r] * (STEP_S / LEAD_SUBSTEPS)  # the plan starts where this step's command acts
        j = np.arange(1, HORIZON + 1)[:, None] * STEP_S + lead[None, :]  # (H, n): s after the observation
        rise, vel, _ = ahead(j)
        _, _, acc_mid = ahead(j - 0.5 * STEP_S)
        gap, gap_rate = self._gap_ref(self._tau[r][None, :] - j, r)
        p_ref = pad_up[None, :] + rise + self.touchdown_m + gap
        v_ref = vel + gap_rate
        gain = self.gain[r]
        x0 = self.model_state[:, r].copy()
        x0[POS], x0[VEL], x0[ACC] = z, vz, az
        if lead.any():  # on to where this step's command acts, on the commands still in flight
            x0 = self._advance(x0, r, gain, int(self._lead_q[r].max()), newest=1)
        resid = np.vstack(
            [
                p_ref - (p.free_p @ x0 + p.forced_p @ acc_mid),
                np.sqrt(p.w_v) * (v_ref - (p.free_v @ x0 + p.forced_v @ acc_mid)),
            ]
        )
        lim = self.accel_limit_m_s2 * gain  # the vehicle's own acceleration at the command's limit
        delta = box_qp(p.hessian, p.stack.T @ resid, -lim - acc_mid, lim - acc_mid, p.gain @ resid)
        u = acc_mid + delta
        at = np.clip(np.rint((self._tau[r] - lead) / STEP_S).astype(int), 1, HORIZON) - 1  # the trough's step
        cols = np.arange(len(r))
        miss = np.abs((p.free_p @ x0 + p.forced_p @ u)[at, cols] - p_ref[at, cols])
        return -u[0] / gain, miss

    def _track(self, z, vz, az, out) -> None:
        """Carry the inner-loop model one step on the vertical commands acting on board
        (times the fitted gain), and the open-loop model the gain is fitted on: the one
        returned now, or over a loop delay those still in flight first."""
        x = self.model_state.copy()
        x[POS], x[VEL], x[ACC] = z, vz, az
        self._sent[1:] = self._sent[:-1]
        self._sent[0] = np.nan_to_num(-out[:, D])
        self.model_state = self._carry(np.nan_to_num(x), self.gain)
        self._open = self._carry(self._open, np.ones(self.n))

    def _carry(self, x: np.ndarray, scale: np.ndarray) -> np.ndarray:
        """The model's states ``x`` ``(ns, n)`` one step on, under the commands acting on board
        (``scale``: the vehicles' gains on them): over no loop delay the one just returned,
        in one step of the model; over one, :meth:`_advance`'s substeps."""
        if self._lead_q.any():
            return self._advance(x, np.arange(self.n), scale, LEAD_SUBSTEPS, newest=0)
        return self._model.ad @ x + self._model.bd[:, None] * (scale * self._sent[0])[None, :]

    MIN_GAIN_DATA = 5.0  # (m/s^2)^2 of the model's acceleration before the fit is used

    @property
    def gain(self) -> np.ndarray:
        """Per vehicle, the fitted ratio of its measured acceleration to the nominal model's
        answer to the commands sent (1 without ``learn_gain`` or before enough data)."""
        if not self.learn_gain:
            return np.ones(self.n)
        fitted = self._sxy / np.where(self._sxx > 0, self._sxx, 1.0)
        return np.where(self._sxx >= self.MIN_GAIN_DATA, np.clip(fitted, *self.gain_bounds), 1.0)

    def _fit_gain(self, az: np.ndarray) -> None:
        """One step of the gain fit: the measured acceleration against the open-loop model's."""
        keep = np.exp(-STEP_S / self.gain_memory_s)
        y = self._open[ACC]
        ok = np.isfinite(az)
        self._sxy = np.where(ok, keep * self._sxy + np.nan_to_num(az) * y, self._sxy)
        self._sxx = np.where(ok, keep * self._sxx + y * y, self._sxx)


@dataclass
class WaveDockV2(WaveDock):
    """``wave-dock-v2``: the dock with the rules :class:`WaveDock` turns off (module
    docstring, "Version 2"), tuned on the paper's validation episodes and checked on Table
    2's (docs/training_log.md, "The deck dock, version 2")."""

    predictable_m: float = 0.05
    sustain: int = 5
    long_predictable_m: float = 0.12
    min_sigma_m: float = 0.1
    max_miss_m: float = 0.3
    slow_accel_m_s2: float = 1.0
    learn_gain: bool = True
    name: str = "wave-dock-v2"


@dataclass
class WaveDockV3(WaveDockV2):
    """``wave-dock-v3``: version 2 given the deck seen before the descent (``watch_s``, by
    the companion from the beacon's track), so that its gate can pass from the descent's
    start; a plan then starts only within ``max_start_gap_m`` of the touchdown height (from
    higher, plans of 3 s at most dove onto the deck: docs/training_log.md, "The deck
    watched before the descent"). Without a watched deck it flies as version 2: the gate
    passes late, when the vehicle is low."""

    max_start_gap_m: float = 1.5
    watch_s: float = MEMORY_S
    name: str = "wave-dock-v3"


@dataclass
class WaveDockV4(WaveDockV3):
    """``wave-dock-v4``: version 3 whose plan may start while the deck still rises, for the
    trough after its crest (``start_rising``). On a deck that falls from its crest faster
    than the vehicle can follow (peaks of 2-3 m/s^2 against the 2.5 m/s^2 command limit),
    a plan started past the crest misses its trough and is not flown; started before the
    crest, the vehicle is already coming down when the deck turns (docs/training_log.md,
    "Plans started before the crest")."""

    start_rising: bool = True
    name: str = "wave-dock-v4"


@dataclass
class WaveDockV5(WaveDockV4):
    """``wave-dock-v5``: version 4, and a deck the wave fit does not forecast (a spectral
    sea's) but a linear predictor does is followed down instead of left to the network
    (``follow``; docs/training_log.md, "Following a sea's deck")."""

    follow: bool = True
    name: str = "wave-dock-v5"
