"""The deck's next crest from its recent heave: a two-harmonic wave fitted by least squares.

Pure numpy, batched. :func:`fit_crest` takes ``(L, n)`` pad up-positions, newest first, at
a fixed step, and returns per column how far above the newest sample the fitted wave's
crest is and the fit's rms residual per step. The wave is a fundamental and its second
harmonic (the paper's Eq. 9) on a grid of frequencies; the fit is on the steps between
samples, where the paper's random walk is white noise and its level no trend. A regular
deck fits to millimetres a step; an irregular sea does not, and the residual says so.
:class:`CrestTracker` keeps the samples of N decks (the training env's and the policy
law's, fed the same positions) and gives both numbers as the ``deck_crest`` observation.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

OMEGAS_RAD_S = np.arange(0.14, 1.50, 0.04)
MEMORY_S = 20.0
MIN_FIT_S = 6.0
NOT_FITTED_RMS_M = 1.0
_THETA = np.linspace(0.0, 2 * np.pi, 72, endpoint=False)[:, None]


@dataclass(frozen=True)
class FitSchedule:
    """When a tracker fits, and on how much: every ``refit_every`` samples, each deck on
    the longest of ``lengths_s`` it has seen since its reset (the first is ``MIN_FIT_S``,
    the last ``MEMORY_S``). A fit costs: the fewer lengths and fits, the cheaper."""

    refit_every: int
    lengths_s: tuple[float, ...]
    bounded: bool = False
    """The crest kept within what the memory has seen: from its lowest position to its
    highest plus its range. Unbounded, a fit whose lowest grid frequencies are nearly a
    trend over the window (a period of 45 s fitted on 6-20 s) can put the crest kilometres
    up: on the training ships 1 % of the v1 and v2 crests were over 9-100 m."""


SCHEDULES = {
    # deckcrestt29-v1: every 0.5 s, on 6, 10, 15 or 20 s. Between 10 and 15 s of samples a
    # deck is fitted on 10 s of them, and its crest jumps at each refit.
    "v1": FitSchedule(5, (MIN_FIT_S, 10.0, 15.0, MEMORY_S)),
    # deckcrestt29-v2 and the crest-hover teacher: every 0.2 s, on 6, 8, ... 20 s. The
    # teacher lands the paper case 89.0 % on v1, 90.5 % on v1's refits with these
    # lengths, 93.0 % on these (docs/training_log.md).
    "v2": FitSchedule(2, tuple(float(s) for s in range(int(MIN_FIT_S), int(MEMORY_S) + 1, 2))),
}
# deckcrestt29-v3: v2 with the crest bounded by what the memory has seen.
SCHEDULES["v3"] = replace(SCHEDULES["v2"], bounded=True)


@lru_cache(maxsize=32)
def _normal_equations(length: int, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per grid frequency, the steps over ``length`` samples (newest first) as one matrix
    ``(W * 5, L-1)`` (a product with the data is one BLAS call) and the inverses of their
    Gram matrices ``(W, 5, 5)``."""
    steps = _steps(-dt_s * np.arange(length), OMEGAS_RAD_S[:, None])
    flat = np.ascontiguousarray(steps.transpose(0, 2, 1).reshape(-1, length - 1))
    return flat, np.linalg.pinv(steps.transpose(0, 2, 1) @ steps)


def _steps(t: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """The steps between samples at times ``t`` (newest first) of [t, cos wt, sin wt,
    cos 2wt, sin 2wt], one frequency per row of ``omega`` ``(m, 1)``: ``(m, L-1, 5)``."""
    wt = omega * t
    basis = np.empty((*wt.shape, 5))
    basis[..., 0] = t
    np.cos(wt, out=basis[..., 1])
    np.sin(wt, out=basis[..., 2])
    basis[..., 3] = 2.0 * basis[..., 1] ** 2 - 1.0  # cos 2wt, sin 2wt from the double angle: half the trig
    basis[..., 4] = 2.0 * basis[..., 1] * basis[..., 2]
    return basis[:, :-1] - basis[:, 1:]


def fit_wave(samples_up_m: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The two-harmonic wave fitted to each column of ``samples_up_m`` ``(L, n)`` (newest
    first): its frequency ``omega`` ``(n,)`` (rad/s), its coefficients ``(5, n)`` on
    [t, cos wt, sin wt, cos 2wt, sin 2wt] with t the time since the newest sample, and the
    fit's rms residual per step ``(n,)``.

    The frequency: the grid's best, refined by a parabola through its residual and its
    neighbours' (the grid's 0.04 rad/s step alone left a crest 0.15 m off between points)."""
    y = np.asarray(samples_up_m, dtype=float)
    dy = y[:-1] - y[1:]
    steps, inv = _normal_equations(len(y), float(dt_s))
    n_omega = len(OMEGAS_RAD_S)
    g = (steps @ dy).reshape(n_omega, 5, -1)  # S^T y per frequency
    c = inv @ g
    res = np.einsum("ln,ln->n", dy, dy)[None, :] - np.einsum("wkn,wkn->wn", g, c)  # ||y - S c||^2
    cols = np.arange(y.shape[1])
    best = np.clip(np.argmin(res, axis=0), 1, n_omega - 2)
    r_lo, r_mid, r_hi = res[best - 1, cols], res[best, cols], res[best + 1, cols]
    curv = r_lo - 2 * r_mid + r_hi
    shift = np.where(curv > 0, 0.5 * (r_lo - r_hi) / np.where(curv > 0, curv, 1.0), 0.0)
    omega = OMEGAS_RAD_S[best] + np.clip(shift, -1.0, 1.0) * (OMEGAS_RAD_S[1] - OMEGAS_RAD_S[0])
    s = _steps(-float(dt_s) * np.arange(len(y)), omega[:, None])  # (n, L-1, 5)
    st = s.transpose(0, 2, 1)
    gram = st @ s + 1e-12 * np.eye(5)
    gn = st @ dy.T[:, :, None]  # (n, 5, 1)
    cb = np.linalg.solve(gram, gn)  # (n, 5, 1)
    rms = np.sqrt(np.mean((dy.T - (s @ cb)[:, :, 0]) ** 2, axis=1))
    return omega, cb[:, :, 0].T, rms


def wave_ahead(omega: np.ndarray, coef: np.ndarray, ahead_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A :func:`fit_wave` wave ``ahead_s`` ``(G,)`` seconds after its newest sample (or
    ``(G, n)``, a column per wave), each ``(G, n)``: its rise over that sample (m, up), its
    velocity and its acceleration. The trend term (the walk's mean step over the window) is
    left out: a random walk has none."""
    ahead = np.asarray(ahead_s, dtype=float)
    wt = omega[None, :] * (ahead[:, None] if ahead.ndim == 1 else ahead)
    c1, s1, c2, s2 = np.cos(wt), np.sin(wt), np.cos(2 * wt), np.sin(2 * wt)
    a1, b1, a2, b2 = coef[1:5]
    w = omega[None, :]
    rise = a1 * (c1 - 1) + b1 * s1 + a2 * (c2 - 1) + b2 * s2
    vel = w * (b1 * c1 - a1 * s1) + 2 * w * (b2 * c2 - a2 * s2)
    acc = -(w**2) * (a1 * c1 + b1 * s1) - 4 * w**2 * (a2 * c2 + b2 * s2)
    return rise, vel, acc


def fit_crest(samples_up_m: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(rise_m, rms_m)`` per column of ``samples_up_m`` ``(L, n)`` (newest first): how far
    above the newest sample the :func:`fit_wave` wave's crest is, and the fit's rms."""
    _, cb, rms = fit_wave(samples_up_m, dt_s)
    wave = cb[1] * np.cos(_THETA) + cb[2] * np.sin(_THETA) + cb[3] * np.cos(2 * _THETA) + cb[4] * np.sin(2 * _THETA)
    return wave.max(axis=0) - wave[0], rms


class CrestTracker:
    """The last MEMORY_S of N decks' up-positions; a reset fills a deck's memory with its
    position then (no steps: nothing fitted until it moves). Fitted as ``schedule`` says."""

    def __init__(self, n: int, dt_s: float, schedule: FitSchedule):
        self.dt_s = float(dt_s)
        self.schedule = schedule
        self.buf = np.zeros((int(round(MEMORY_S / dt_s)), n))
        self.fresh = np.ones(n, dtype=bool)  # reset: filled at the next push
        self.count = np.zeros(n, dtype=int)  # samples since the reset
        self.fitted_at = np.full(n, -1)  # the count at the last fit (-1: none since the reset)
        self.cached = np.zeros((n, 2))  # the crest's height and the rms of the last fit

    def reset(self, index: np.ndarray | slice) -> None:
        self.fresh[index] = True
        self.count[index] = 0
        self.fitted_at[index] = -1

    def push(self, up_m: np.ndarray, rows: np.ndarray | slice = slice(None)) -> None:
        """The newest positions of the decks ``rows`` (all by default)."""
        up = np.asarray(up_m, dtype=float)
        idx = np.arange(self.buf.shape[1])[rows]
        fresh = self.fresh[idx]
        self.buf[:, idx[fresh]] = up[fresh]
        self.fresh[idx] = False
        self.count[idx] += 1
        old = idx[~fresh]
        self.buf[1:, old] = self.buf[:-1, old]
        self.buf[0, old] = up[~fresh]

    def update(self, up_m: np.ndarray, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        """:meth:`push` the newest positions, then the :meth:`features` of the same decks."""
        self.push(up_m, rows)
        return self.features(rows)

    def features(self, rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        """``(n, 2)``: the fitted crest's height over the newest position, the fit's rms (m),
        both of the last fit (every ``schedule.refit_every`` samples). Before MIN_FIT_S of samples: the
        highest seen, and an rms of NOT_FITTED_RMS_M (nothing is known of the deck yet)."""
        idx = np.arange(self.buf.shape[1])[rows]
        since = self.count[idx] - self.fitted_at[idx]
        due = idx[(self.fitted_at[idx] < 0) | (since >= self.schedule.refit_every)]  # first after a reset
        self.fitted_at[due] = self.count[due]
        if due.size:
            fit = self._fit(due)
            crest = fit[:, 0] + self.buf[0, due]  # the crest kept as a height
            if self.schedule.bounded:
                low, high = self.buf[:, due].min(axis=0), self.buf[:, due].max(axis=0)
                crest = np.clip(crest, low, 2.0 * high - low)
            self.cached[due, 0] = crest
            self.cached[due, 1] = fit[:, 1]
        out = self.cached[idx].copy()
        out[:, 0] -= self.buf[0, idx]  # over where the deck is now
        early = self.count[idx] * self.dt_s < MIN_FIT_S  # or a fit of too few samples: what is seen now
        if early.any():
            seen = self.buf[:, idx[early]]
            out[early, 0] = seen.max(axis=0) - seen[0]
            out[early, 1] = NOT_FITTED_RMS_M
        return out

    def spread(self) -> np.ndarray:
        """``(n,)``: the standard deviation (m) of each deck's positions since its reset, the
        memory's worth at most (0 before any)."""
        seen = np.minimum(self.count, len(self.buf))
        mask = np.arange(len(self.buf))[:, None] < seen
        k = np.maximum(seen, 1)
        mean = np.where(mask, self.buf, 0.0).sum(axis=0) / k
        return np.sqrt(np.where(mask, (self.buf - mean) ** 2, 0.0).sum(axis=0) / k)

    def _fit(self, rows: np.ndarray) -> np.ndarray:
        buf = self.buf[:, rows]
        count = self.count[rows]
        rise = buf.max(axis=0) - buf[0]
        rms = np.full(len(count), NOT_FITTED_RMS_M)
        # each deck fitted on its newest samples since its reset, in a few lengths
        lengths = [round(s / self.dt_s) for s in self.schedule.lengths_s if round(s / self.dt_s) <= len(buf)]
        for i, length in enumerate(lengths):
            longer = lengths[i + 1] if i + 1 < len(lengths) else np.inf
            pick = np.flatnonzero((count >= length) & (count < longer))
            if pick.size:
                rise[pick], rms[pick] = fit_crest(buf[:length, pick], self.dt_s)
        return np.stack([rise, rms], axis=1)
