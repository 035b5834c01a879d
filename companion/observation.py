"""THE policy contract: relative state -> observation vector, and action -> acceleration.

Training, evaluation and the companion all build observations and scale actions with
the functions here, so they cannot drift apart. Everything is NED, SI units, and
batched over a leading axis (a single state is a batch of one).

Observation layouts
-------------------
A policy file names the layout it expects; :func:`build_observation` builds exactly it.

``paper9-v1`` (paper Eq. 11), 9 values:

=====  ==================  ===============================================  ======
index  name                meaning                                          unit
=====  ==================  ===============================================  ======
0-2    ``rel_pos_ned``     vehicle minus pad position, N E D                m
3-5    ``rel_vel_ned``     vehicle minus pad velocity, N E D                m/s
6-8    ``accel_ned``       vehicle measured (achieved) acceleration, N E D  m/s^2
=====  ==================  ===============================================  ======

``deck12-v1``, 12 values: ``paper9-v1`` followed by

=====  ==================  ===============================================  ======
9      ``pad_vel_d``       pad vertical velocity (down-positive)            m/s
10     ``pad_acc_d``       pad vertical acceleration (down-positive)        m/s^2
11     ``vel_d``           vehicle vertical velocity (down-positive)        m/s
=====  ==================  ===============================================  ======

The paper's 9 values only give the vehicle-minus-deck vertical velocity, so a policy
cannot tell its own motion from the deck's and cannot time a touchdown on the heave
cycle (FINDINGS.md). ``deck12`` adds what the beacon and the autopilot provide anyway.

``deckhist20-v1``, 20 values: ``deck12-v1`` followed by

=====  ====================  =============================================  ======
12-19  ``pad_heave_hist_d``  pad down position ``HEAVE_LAGS_S`` ago (0.5,   m
                             1.0, ... 4.0 s) minus its position now
=====  ====================  =============================================  ======

One deck sample gives the heave's velocity and acceleration but not its phase or
period: whether the deck will be rising or falling in two seconds. The last four
seconds of heave do (a deck period is 4-40 s). Positions, not velocities: the
paper's random walk puts about 0.1 m/s of noise on each beacon velocity but only
centimetres on its positions. The companion interpolates them from the beacon fixes
(``ShipEstimator.heave_history``); the env from its pad at each step.

``deckcmd18-v1`` (``deck12-v1``) and ``deckhistcmd26-v1`` (``deckhist20-v1``) append

=====  ================  =================================================  =====
+0-5   ``prev_cmd_ned``  the last two commands sent, N E D, newest first    m/s^2
=====  ================  =================================================  =====

On a link with latency the vehicle flies commands the policy sent one or two steps
before; with them in the observation it knows what is still on its way. The policy
law remembers its own commands (``companion.guidance.PpoGuidance``); the env the
actions it was given.

``deckhistcmdt27-v1``, 27 values: ``deckhistcmd26-v1`` followed by

=====  ==============  ======================================================  =====
26     ``elapsed_s``   time this landing has been guided, at most              s
                       ``ELAPSED_CAP_S`` (40 s, the training episode's limit)
=====  ==============  ======================================================  =====

Without it a policy cannot tell a hover that has just begun from one about to run out
of time. With it the env ends an episode at its step limit instead of truncating it
(``training.env``); fine-tunes without both drifted into hovering to the time limit
within 4M steps, with both 4M steps later, and with both and a discount of 0.995 not
in 8M (docs/training_log.md). The guidance law
counts its own steps (the companion's hold
ticks do not count), the env its episode time.

``deckcrestt29-v1``, 29 values: ``deckhistcmdt27-v1`` followed by

=====  ==============  ======================================================  =====
27     ``deck_crest``  the fitted next crest of the deck over the pad now      m
28                     the fit's rms residual per 0.1 s step                   m
=====  ==============  ======================================================  =====

Both from :mod:`vsqp_common.crest_fit`: a fundamental and its second harmonic (the
paper's Eq. 9) fitted to the pad's up-positions of the landing's last 20 s at the
guidance rate, refitted every 0.5 s on 6, 10, 15 or 20 s of them (the schedule ``v1``).
Before 6 s of positions nothing is fitted: index 27 is the highest position seen over
the pad now, index 28 is ``NOT_FITTED_RMS_M`` (1 m). The four seconds of
``pad_heave_hist_d`` give a phase; this gives the height the deck will reach, over a
longer memory than a period, and how well a periodic wave explains the deck (the paper's
model fits to the walk's 10 mm a step, a spectral sea of sea state 5 to 20-60 mm). The
policy law keeps its own tracker (``companion.guidance.PpoGuidance``), fed the pad it is
shown each step; the env one fed the pad its policy sees (tested to agree). The
companion's hold ticks feed it nothing: after a hold the fit sees one long step and
reads the deck as less regular for its 20 s memory.

``deckcrestt29-v2``, 29 values: the fields of ``deckcrestt29-v1``, fitted on the schedule
``v2``: every 0.2 s, on 6, 8, ... 20 s of positions. The crest moves in smaller steps and
from a longer memory sooner: the crest-hover teacher lands the paper case 89.0 % on
``v1``'s schedule, 93.0 % on this one (docs/training_log.md).

``deckcrestt29-v3``, 29 values: ``deckcrestt29-v2`` with the crest kept within what the
fit's memory has seen (from its lowest position to its highest plus its range). On ``v1``
and ``v2`` 1 % of the crests on the training ships read 9-100 m and more, from fits whose
slowest frequencies are a trend over the window: the shipped file's normalisation of
the crest has a mean of 16 m and a standard deviation of 224 m, and its actions do not
move with the crest (docs/training_log.md).

Action (paper Eq. 12)
---------------------
Three values in [-1, 1]: desired acceleration N, E, D, scaled by :func:`action_to_accel`
to the VSQP hover limits ``ACCEL_LIMIT_NED_M_S2`` = (2.0, 2.0, 2.5) m/s^2. Horizontal
2 m/s^2 needs about 11.5 deg of tilt, well inside the hover envelope of the VSQP's
ANDI controller; vertically 2.5 m/s^2 keeps the thrust between 0.75 g and 1.25 g.

Horizontal command (``HORIZONTAL_LAWS``)
----------------------------------------
Who flies north and east, named by the policy file (``horizontal``) and the env config:

==========  ===============================================================================
``policy``  the network's N and E outputs (the paper's; every file before 2026-12-16)
``pd-v1``   :func:`horizontal_pd`: ``-1.0 rel_pos - 1.6 rel_vel`` (m/s^2, per axis, from
            the observation's first six values, clipped to the limits), the PD of the
            ``pid-rel`` baseline, critically damped on the vehicle model. The network's N
            and E outputs are ignored; it flies the vertical axis only.
==========  ===============================================================================

Base law (``BASE_LAWS``)
------------------------
A policy file may name a guidance law the network's action is added to (``base``; the
env config's ``base`` trains it so): the command is the law's acceleration plus the
action's, clipped to the limits. The network then learns a residual on a law that already
lands, and its exploration noise is corrected by the law's own loops.

=================  ============================================================================
``none``           the action alone (every file before 2026-12-18)
``crest-hold-v1``  ``companion.guidance.CrestHover`` on the layout's own crest tracker (its
                   ``crest_fit``) with a softer hold (``CREST_HOLD_V1``): a ``deck_crest``
                   layout only. The teacher's stiffer hold loses half its landings to a
                   50 ms link; this one few (docs/training_log.md)
=================  ============================================================================

Descent law (``DESCENT_LAWS``)
------------------------------
A policy file may name laws that fly the vertical axis over part of the landing
(``descent``): the first metres over a calm deck, the touchdown on a deck the wave fit
predicts. They are flight laws, not trained: the network flies all the other steps and
axes, and is shown the commands the laws sent as its own last ones (they are the ones in
flight). Names joined by ``+`` fly one after the other on each step's command.

==================  ===========================================================================
``none``            the network throughout (every file before 2026-12-18)
``calm-fast-v1``    ``companion.guidance.CalmDescent``: once the layout's crest tracker holds 20
                    samples (1.9 s of deck), and where their standard deviation is under 0.1 m, a
                    braking-curve descent to 4 m over the pad, reached at about 1.4 m/s; the
                    network from there, or at once when the deck is not calm. A ``deck_crest``
                    layout only. The measured records land 0.5-0.6 s sooner (docs/training_log.md)
``wave-dock-v1``    ``companion.docking.WaveDock``: where the two-harmonic wave fitted to the
                    tracker's positions has forecast the last 2 s within 0.04 m rms for 1 s
                    running (after 10 s of deck), a model-predictive touchdown in the deck's
                    next trough; the network elsewhere. A ``deck_crest`` layout only
``wave-dock-v2``    ``companion.docking.WaveDockV2``: the same dock, with a second test (the 4 s
                    forecast within 0.12 m) that lets the first loosen to 0.05 m for 0.5 s;
                    calm decks (under 0.1 m) left to the network; a plan not started that its
                    own bounded solution misses by 0.3 m at the trough; a deck forecast to
                    accelerate under 1 m/s^2 docked at any phase; and the plan divided by
                    the vehicle's response gain, fitted on the commands sent
``wave-dock-v3``    ``companion.docking.WaveDockV3``: version 2, given by the companion the 20 s
                    of deck the beacon's track saw before the descent (its gate can pass from
                    the start), a plan started only within 1.5 m of the touchdown height;
                    without a watched deck (the gym's episodes) it flies as version 2
``wave-dock-v4``    ``companion.docking.WaveDockV4``: version 3 whose plan may start while the
                    deck still rises, for the trough after its crest
``wave-dock-v5``    ``companion.docking.WaveDockV5``: version 4, and a deck the wave fit refuses
                    but a linear predictor (order 12) forecast the last 1 s within 0.02 m
                    rms (the median of its last 10 tests), moving at least 0.2 m and not
                    accelerating over 2 m/s^2, is followed down from 1.5 m over the
                    touchdown height on that predictor's forecast
``calm-fast-v1+``   both: the calm descent, then the dock (the shipped file from 2026-12-18,
``wave-dock-v1``    tenth session, to the eleventh)
``calm-fast-v1+``   the calm descent, then version 2 of the dock (the shipped file from
``wave-dock-v2``    2026-12-18, eleventh session, to the twentieth)
``calm-fast-v1+``   the calm descent, then version 3 of the dock (the shipped file from
``wave-dock-v3``    2026-12-18, twentieth session, to the twenty-first)
``calm-fast-v1+``   the calm descent, then version 4 of the dock (the shipped file from
``wave-dock-v4``    2026-12-18, twenty-first session, to the twenty-second)
``calm-fast-v1+``   the calm descent, then version 5 of the dock (the shipped file since
``wave-dock-v5``    2026-12-18, twenty-second session)
==================  ===========================================================================

Why ``pd-v1``: the policies trained on all three axes hold the vehicle 0.13-0.18 m off
the pad centre at touchdown (mean ``d_xy``; ``pid-rel`` 0.0002), a bias that a 5x larger
touchdown penalty on the offset did not move (docs/training_log.md): a 64x64 network
shares its units between the horizontal and the vertical task, and the horizontal task
is a linear one a PD solves exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

ACCEL_LIMIT_NED_M_S2 = np.array([2.0, 2.0, 2.5])
ACTION_DIM = 3
D = 2  # the down axis


@dataclass(frozen=True)
class Layout:
    """An observation layout: its name (with version) and its named fields.

    Each field has a width and a declared bound (the observation space is
    ``[-bound, bound]``): generous physical limits that a landing episode, which ends
    10 m from the pad or 25 m above it, does not reach.
    """

    name: str
    fields: tuple[tuple[str, int, float], ...]  # (field name, width, bound) in order
    crest_fit: str = "v1"  # how ``deck_crest`` is fitted: a schedule of vsqp_common.crest_fit.SCHEDULES

    @property
    def size(self) -> int:
        return sum(width for _, width, _ in self.fields)

    @cached_property
    def _slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, width, _ in self.fields:
            out[name] = slice(start, start + width)
            start += width
        return out

    def has(self, field_name: str) -> bool:
        return field_name in self._slices

    def extends(self, other: Layout) -> bool:
        """Whether this layout is ``other`` followed by more fields (or ``other`` itself)."""
        return self.fields[: len(other.fields)] == other.fields

    @property
    def bounds(self) -> np.ndarray:
        return np.concatenate([np.full(width, bound) for _, width, bound in self.fields])

    def slice(self, field_name: str) -> slice:
        try:
            return self._slices[field_name]
        except KeyError:
            raise KeyError(f"layout {self.name} has no field {field_name!r}") from None


POS_BOUND_M, VEL_BOUND_M_S, ACC_BOUND_M_S2 = 100.0, 50.0, 20.0
_PAPER = (
    ("rel_pos_ned", 3, POS_BOUND_M),
    ("rel_vel_ned", 3, VEL_BOUND_M_S),
    ("accel_ned", 3, ACC_BOUND_M_S2),
)
_DECK = (("pad_vel_d", 1, VEL_BOUND_M_S), ("pad_acc_d", 1, ACC_BOUND_M_S2), ("vel_d", 1, VEL_BOUND_M_S))
HEAVE_LAGS_S = tuple(0.5 * k for k in range(1, 9))  # how long ago each heave-history value is
_HIST = (("pad_heave_hist_d", len(HEAVE_LAGS_S), POS_BOUND_M),)
CMD_HISTORY = 2  # previous commands in the cmd layouts
_CMD = (("prev_cmd_ned", 3 * CMD_HISTORY, ACC_BOUND_M_S2),)
ELAPSED_CAP_S = 40.0  # the elapsed-time input saturates here (a landing may run longer)
_TIME = (("elapsed_s", 1, ELAPSED_CAP_S),)
_CREST = (("deck_crest", 2, POS_BOUND_M),)
LAYOUTS: dict[str, Layout] = {
    "paper9-v1": Layout("paper9-v1", _PAPER),
    "deck12-v1": Layout("deck12-v1", _PAPER + _DECK),
    "deckhist20-v1": Layout("deckhist20-v1", _PAPER + _DECK + _HIST),
    "deckcmd18-v1": Layout("deckcmd18-v1", _PAPER + _DECK + _CMD),
    "deckhistcmd26-v1": Layout("deckhistcmd26-v1", _PAPER + _DECK + _HIST + _CMD),
    "deckhistcmdt27-v1": Layout("deckhistcmdt27-v1", _PAPER + _DECK + _HIST + _CMD + _TIME),
    "deckcrestt29-v1": Layout("deckcrestt29-v1", _PAPER + _DECK + _HIST + _CMD + _TIME + _CREST),
    "deckcrestt29-v2": Layout("deckcrestt29-v2", _PAPER + _DECK + _HIST + _CMD + _TIME + _CREST, crest_fit="v2"),
    "deckcrestt29-v3": Layout("deckcrestt29-v3", _PAPER + _DECK + _HIST + _CMD + _TIME + _CREST, crest_fit="v3"),
}
DEFAULT_LAYOUT = "paper9-v1"

REL_POS = LAYOUTS["deck12-v1"].slice("rel_pos_ned")
REL_VEL = LAYOUTS["deck12-v1"].slice("rel_vel_ned")
ACCEL = LAYOUTS["deck12-v1"].slice("accel_ned")
PAD_VEL_D = LAYOUTS["deck12-v1"].slice("pad_vel_d")
PAD_ACC_D = LAYOUTS["deck12-v1"].slice("pad_acc_d")
VEL_D = LAYOUTS["deck12-v1"].slice("vel_d")
HEAVE_HIST = LAYOUTS["deckhist20-v1"].slice("pad_heave_hist_d")


def get_layout(name: str) -> Layout:
    try:
        return LAYOUTS[name]
    except KeyError:
        raise ValueError(f"unknown observation layout {name!r}; known: {', '.join(LAYOUTS)}") from None


def build_observation(
    layout: str | Layout,
    vehicle_pos_ned_m: np.ndarray,
    vehicle_vel_ned_m_s: np.ndarray,
    vehicle_accel_ned_m_s2: np.ndarray,
    pad_pos_ned_m: np.ndarray,
    pad_vel_ned_m_s: np.ndarray,
    pad_accel_ned_m_s2: np.ndarray,
    pad_heave_hist_m: np.ndarray | None = None,
    prev_cmd_ned_m_s2: np.ndarray | None = None,
    elapsed_s: np.ndarray | None = None,
    out: np.ndarray | None = None,
    deck_crest: np.ndarray | None = None,
) -> np.ndarray:
    """Observation ``(N, layout.size)`` float32 from ``(N, 3)`` vehicle and pad kinematics.

    ``pad_heave_hist_m`` ``(N, len(HEAVE_LAGS_S))``: the pad's down position at each lag
    minus now, needed by the ``deckhist`` layouts; ``prev_cmd_ned_m_s2`` ``(N, CMD_HISTORY,
    3)``, the last commands sent (newest first), by the ``cmd`` layouts; ``elapsed_s``
    ``(N,)``, how long each landing has been guided, by the ``t`` layouts (capped at
    ``ELAPSED_CAP_S`` here). ``out`` may be
    a preallocated ``(N, size)`` array to fill (the batched env's hot path).
    """
    lay = get_layout(layout) if isinstance(layout, str) else layout
    vp = np.atleast_2d(vehicle_pos_ned_m)
    n = vp.shape[0]
    if out is None:
        out = np.empty((n, lay.size), dtype=np.float32)
    vv = np.atleast_2d(vehicle_vel_ned_m_s)
    pv = np.atleast_2d(pad_vel_ned_m_s)
    # Each layout is a prefix of the next, so the shared slices serve them all.
    np.subtract(vp, np.atleast_2d(pad_pos_ned_m), out=out[:, REL_POS], casting="same_kind")
    np.subtract(vv, pv, out=out[:, REL_VEL], casting="same_kind")
    out[:, ACCEL] = np.atleast_2d(vehicle_accel_ned_m_s2)
    if lay.has("vel_d"):
        out[:, PAD_VEL_D] = pv[:, D : D + 1]
        out[:, PAD_ACC_D] = np.atleast_2d(pad_accel_ned_m_s2)[:, D : D + 1]
        out[:, VEL_D] = vv[:, D : D + 1]
    if lay.has("pad_heave_hist_d"):
        if pad_heave_hist_m is None:
            raise ValueError(f"layout {lay.name} needs the pad's heave history")
        out[:, HEAVE_HIST] = np.reshape(pad_heave_hist_m, (n, len(HEAVE_LAGS_S)))
    if lay.has("prev_cmd_ned"):
        if prev_cmd_ned_m_s2 is None:
            raise ValueError(f"layout {lay.name} needs the previous commands")
        out[:, lay.slice("prev_cmd_ned")] = np.reshape(prev_cmd_ned_m_s2, (n, 3 * CMD_HISTORY))
    if lay.has("elapsed_s"):
        if elapsed_s is None:
            raise ValueError(f"layout {lay.name} needs the time guided")
        out[:, lay.slice("elapsed_s")] = np.minimum(np.reshape(elapsed_s, (n, 1)), ELAPSED_CAP_S)
    if lay.has("deck_crest"):
        if deck_crest is None:
            raise ValueError(f"layout {lay.name} needs the deck's fitted crest")
        out[:, lay.slice("deck_crest")] = np.reshape(deck_crest, (n, 2))
    return out


HORIZONTAL_LAWS = ("policy", "pd-v1")
HORIZONTAL_PD_KP_1_S2, HORIZONTAL_PD_KD_1_S = 1.0, 1.6  # pid-rel's horizontal gains


def horizontal_pd(obs: np.ndarray) -> np.ndarray:
    """The ``pd-v1`` horizontal command ``(N, 2)`` (m/s^2, N E) from observations ``(N, size)``
    of any layout (their first six values are the relative position and velocity)."""
    obs = np.atleast_2d(obs)
    accel = -HORIZONTAL_PD_KP_1_S2 * obs[:, REL_POS][:, :D] - HORIZONTAL_PD_KD_1_S * obs[:, REL_VEL][:, :D]
    return np.clip(accel, -ACCEL_LIMIT_NED_M_S2[:D], ACCEL_LIMIT_NED_M_S2[:D])


BASE_LAWS = ("none", "crest-hold-v1")


def check_base(base: str, layout: str, horizontal: str) -> str:
    """``base`` if it is one of ``BASE_LAWS`` and ``layout`` and ``horizontal`` suit it (a
    base law flies every axis, so the network must too), else a ValueError naming it."""
    if base not in BASE_LAWS:
        raise ValueError(f"unknown base law {base!r}; known: {', '.join(BASE_LAWS)}")
    if base == "crest-hold-v1" and not get_layout(layout).has("deck_crest"):
        raise ValueError(f"base law crest-hold-v1 needs a deck_crest layout, not {layout}")
    if base != "none" and horizontal != "policy":
        raise ValueError(f"base {base} flies every axis; horizontal must be policy, not {horizontal}")
    return base


DESCENT_LAWS = (
    "none",
    "calm-fast-v1",
    "wave-dock-v1",
    "calm-fast-v1+wave-dock-v1",
    "wave-dock-v2",
    "calm-fast-v1+wave-dock-v2",
    "wave-dock-v3",
    "calm-fast-v1+wave-dock-v3",
    "wave-dock-v4",
    "calm-fast-v1+wave-dock-v4",
    "wave-dock-v5",
    "calm-fast-v1+wave-dock-v5",
)


def check_descent(descent: str, layout: str) -> str:
    """``descent`` if it is one of ``DESCENT_LAWS`` and ``layout`` suits it (the law reads
    the deck's heave from the layout's crest tracker), else a ValueError naming it."""
    if descent not in DESCENT_LAWS:
        raise ValueError(f"unknown descent law {descent!r}; known: {', '.join(DESCENT_LAWS)}")
    if descent != "none" and not get_layout(layout).has("deck_crest"):
        raise ValueError(f"descent law {descent} needs a deck_crest layout, not {layout}")
    return descent


def check_horizontal(horizontal: str) -> str:
    """``horizontal`` if it is one of ``HORIZONTAL_LAWS``, else a ValueError naming it."""
    if horizontal not in HORIZONTAL_LAWS:
        raise ValueError(f"unknown horizontal law {horizontal!r}; known: {', '.join(HORIZONTAL_LAWS)}")
    return horizontal


def fly_horizontal(horizontal: str, obs: np.ndarray, accel_ned_m_s2: np.ndarray) -> np.ndarray:
    """``accel_ned_m_s2`` ``(N, 3)`` with its N and E replaced, in place, as ``horizontal``
    (one of ``HORIZONTAL_LAWS``) says; the array is returned."""
    if check_horizontal(horizontal) == "pd-v1":
        accel_ned_m_s2[:, :D] = horizontal_pd(obs)
    return accel_ned_m_s2


def action_to_accel(action: np.ndarray) -> np.ndarray:
    """Normalised action in [-1, 1] (clipped; NaN stays NaN) -> desired acceleration NED
    in m/s^2, as a new float64 array."""
    accel = np.array(action, dtype=float)  # a copy: the caller's array is not changed
    np.minimum(accel, 1.0, out=accel)
    np.maximum(accel, -1.0, out=accel)
    accel *= ACCEL_LIMIT_NED_M_S2
    return accel


def accel_to_action(accel_ned_m_s2: np.ndarray) -> np.ndarray:
    """Inverse of :func:`action_to_accel` (clipped to [-1, 1]), for guidance laws in m/s^2."""
    return np.clip(np.asarray(accel_ned_m_s2) / ACCEL_LIMIT_NED_M_S2, -1.0, 1.0)
