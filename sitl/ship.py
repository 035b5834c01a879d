"""Ship / landing-pad motion: the paper's model, spectral seas and recorded motion.

Every model here is batched and seeded and answers the same question: where is the pad
of each of N episodes, and how fast is it moving, at each episode's own time ``t_s``
(seconds since that episode's reset). Positions are NED metres relative to the pad's
mean position; files and sea-state heave are up-positive and are converted once, here.

==============  ===========================================================================
model           pad motion
==============  ===========================================================================
``paper``       Eq. 9-10 with the ranges of Eq. 18: per axis ``A sin(2 pi f t + phi)`` plus a
                second harmonic of relative amplitude ``f_mix`` (0.2), plus a Gaussian
                random walk (step 0.01 m per 0.1 s, optionally low-passed with ``alpha``).
``spectral``    heave of a small vessel in an irregular sea: a random-phase sum of
                harmonics of a JONSWAP spectrum (Hs, Tp, gamma) through a 2nd-order heave
                response (natural period 3.5 s, damping 0.3). Sea states by WMO code.
``recorded``    measured heave (and optional surge/sway) from a CSV, quadratic
                interpolation, velocity and acceleration from the interpolant.
==============  ===========================================================================

Nominal values for the paper model (the paper gives none for heave): heave amplitude
0.75 m, frequency 0.125 Hz (8 s period), i.e. with Eq. 18's +-0.1 spread amplitudes of
0.65-0.85 m and frequencies of 0.025-0.225 Hz. A 0.75 m heave amplitude at 6-10 s periods
is what the landing pad of a 15-30 m patrol or survey vessel sees in sea state 3-4
(pad heave velocity up to about 0.6 m/s), and it matches the prototype in FINDINGS.md.
Horizontal axes have zero nominal amplitude and frequency, so Eq. 18 gives a slow
+-0.1 m drift at up to 0.1 Hz.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple, Protocol

import numpy as np
from scipy.interpolate import PPoly, make_interp_spline

TWO_PI = 2.0 * math.pi
GRAVITY_M_S2 = 9.80665
N_AXES = 3
Z = 2


class PadState(NamedTuple):
    """Pad kinematics, each ``(N, 3)`` NED."""

    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    acc_ned_m_s2: np.ndarray


class ShipBatch(Protocol):
    """The interface every ship model offers the environment and the SITL.

    Each episode has its own clock ``t_s`` (``(N,)``, zero at its reset). ``advance``
    moves every clock by ``dt_s`` and returns the state there; it equals
    ``state(t_s + dt_s)`` and is the fast path of stepping simulations.
    """

    n: int
    t_s: np.ndarray
    component: np.ndarray
    """Per episode, which of the scenario's models its motion was drawn from (the index in
    the list given to :func:`make_ship`; 0 for a single model or a record), ``(N,)``."""

    def advance(self, dt_s: float) -> PadState:
        """Move every episode's clock by ``dt_s``; the pad state at the new times."""

    n_uniforms: int

    def reset(self, index: np.ndarray, uniforms: np.ndarray) -> PadState:
        """New motion for the episodes ``index`` from their random numbers: ``uniforms``
        ``(len(index), n_uniforms)`` in [0, 1), drawn by the caller from each episode's
        own seeded generator (so the motion is a pure function of them). Returns the
        pad state of those episodes at their new time zero."""

    def state(self, t_s: np.ndarray, index: np.ndarray | None = None) -> PadState:
        """Pad state at the episodes' own times ``t_s``: all N, or those in ``index``
        (then ``t_s`` has one entry per index)."""

    def past_heave_m(self, ago_s: np.ndarray, index: np.ndarray) -> np.ndarray:
        """The pad's down position ``(len(ago_s), len(index))`` ``ago_s`` (>= 0) before
        the episodes' time zero: the deck's history a reset episode starts with."""


# --------------------------------------------------------------------------------------
# Harmonic models: the paper's sinusoids and spectral seas share one representation.
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HarmonicDraws:
    """Motion of m episodes: per axis i, ``sum_k amp[k, :, i] sin(omega[k, :, i] t + phase)``
    plus a random walk of Gaussian steps ``rw_step_m[:, i]`` every ``RW_DT_S`` whose
    normals come from the counter-based stream ``walk_key`` (see :func:`walk_normals`).
    Harmonic-major arrays: sums over harmonics are then sums of contiguous blocks."""

    amp_m: np.ndarray  # (K, m, 3)
    omega_rad_s: np.ndarray  # (K, m, 3)
    phase_rad: np.ndarray  # (K, m, 3)
    rw_step_m: np.ndarray  # (m, 3); zero: no walk on that axis
    walk_key: np.ndarray  # (m,) int64


RW_DT_S = 0.1  # random-walk knot spacing: the paper's 10 Hz step
_WALK_TABLE_BITS = 18
_WALK_TABLE = np.random.default_rng(0x5EA5_1DE).standard_normal(1 << _WALK_TABLE_BITS)
_WALK_MASK = (1 << _WALK_TABLE_BITS) - 1


def walk_normals(key: np.ndarray, knot: np.ndarray) -> np.ndarray:
    """Standard normals ``(m, 3)`` for knot ``knot`` ``(m,)`` of the walks ``key`` ``(m,)``.

    Counter-based: step ``j`` of axis ``a`` is entry ``offset + (3 j + a) * stride`` (mod
    2^18) of one fixed table of normals, with offset and odd stride taken from the
    episode's 64-bit key (drawn from its seeded generator). A step depends only on key
    and knot, so a batch of any size advances its walks in one gather and gives each
    episode the walk it has in a batch of one. An odd stride visits the whole table
    before repeating, i.e. after 87,000 knots (2.4 simulated hours).
    """
    return _WALK_TABLE[walk_cursor(key, knot) & _WALK_MASK]


def walk_cursor(key: np.ndarray, knot: np.ndarray) -> np.ndarray:
    """Unmasked table positions ``(m, 3)`` of knot ``knot`` of the walks ``key``; the
    next knot's are these plus :func:`walk_cursor_step`."""
    key = key.astype(np.int64, copy=False)
    offset = key & _WALK_MASK
    counter = knot.astype(np.int64)[:, None] * 3 + np.arange(3)
    return offset[:, None] + counter * _walk_stride(key)


def _walk_stride(key: np.ndarray) -> np.ndarray:
    """The odd table stride ``(m, 1)`` of each walk."""
    return (((key.astype(np.int64, copy=False) >> 20) & _WALK_MASK) | 1)[:, None]


def walk_cursor_step(key: np.ndarray) -> np.ndarray:
    """Advance ``(m, 1)`` of the table position per knot: three strides (one per axis)."""
    return 3 * _walk_stride(key)


def walk_at_knot(key: np.ndarray, rw_step_m: np.ndarray, knot: np.ndarray) -> np.ndarray:
    """Random-walk position ``(m, 3)`` at integer knots ``knot`` ``(m,)``: the sum of steps
    1..knot (the walk starts at zero). Closed form for tests and random access; queries
    that all share one walk (one episode at many times) take one cumulative sum."""
    m = len(key)
    out = np.zeros((m, N_AXES))
    top = int(knot.max(initial=0))
    if top == 0:
        return out
    if np.all(key == key[0]) and np.all(rw_step_m == rw_step_m[0]):
        steps = rw_step_m[0] * walk_normals(np.full(top, key[0]), np.arange(1, top + 1))
        walk = np.vstack([np.zeros((1, N_AXES)), np.cumsum(steps, axis=0)])
        return walk[knot]
    for j in range(1, top + 1):
        live = knot >= j
        out[live] += rw_step_m[live] * walk_normals(key[live], np.full(int(live.sum()), j))
    return out


@dataclass(frozen=True)
class PaperShipConfig:
    """The paper's sinusoid-plus-random-walk pad (Eq. 9, 10, 18; section 5.2).

    Amplitudes and frequencies are drawn uniformly in ``nominal +- spread`` per axis;
    ``axes`` picks which axes move (``"xyz"`` for training, ``"z"`` for the paper's
    test case, Eq. 19). The random walk takes Gaussian steps of ``rw_step_m`` every
    0.1 s. The paper's low-pass coefficient is 0 (no filter); only 0 is implemented.
    """

    heave_amp_m: float = 0.75
    heave_freq_hz: float = 0.125
    amp_spread_m: float = 0.1
    freq_spread_hz: float = 0.1
    axes: str = "xyz"
    f_mix: float = 0.2
    rw_step_m: float = 0.01
    lowpass_alpha: float = 0.0

    def __post_init__(self) -> None:
        if not self.axes or set(self.axes) - set("xyz"):
            raise ValueError(f"axes must be letters of 'xyz', got {self.axes!r}")
        if self.lowpass_alpha != 0.0:
            raise ValueError(f"lowpass_alpha: only the paper's 0 (no filter) is implemented, got {self.lowpass_alpha}")


PAPER_UNIFORMS = 13  # 3 amplitudes, 3 frequencies, 6 phases, the walk's key


def draw_paper(cfg: PaperShipConfig, u: np.ndarray) -> HarmonicDraws:
    """Episodes of the paper's model from uniforms ``u`` ``(m, PAPER_UNIFORMS)``."""
    m = len(u)
    key = (u[:, 12] * 2.0**52).astype(np.int64)
    nominal_amp = np.array([0.0, 0.0, cfg.heave_amp_m])
    nominal_freq = np.array([0.0, 0.0, cfg.heave_freq_hz])
    moving = np.array([axis in cfg.axes for axis in "xyz"])
    amp = (nominal_amp + cfg.amp_spread_m * (2.0 * u[:, 0:3] - 1.0)) * moving
    omega = TWO_PI * (nominal_freq + cfg.freq_spread_hz * (2.0 * u[:, 3:6] - 1.0))
    phase = TWO_PI * u[:, 6:12].reshape(m, 2, N_AXES).transpose(1, 0, 2)
    return HarmonicDraws(
        amp_m=amp * np.array([1.0, cfg.f_mix])[:, None, None],
        omega_rad_s=omega * np.array([1.0, 2.0])[:, None, None],
        phase_rad=phase,
        rw_step_m=np.tile(cfg.rw_step_m * moving, (m, 1)),
        walk_key=key,
    )


# WMO sea-state code 3700: significant wave height bands (m); peak periods (s) span the
# most probable values of the Bales/NATO North Atlantic table (SS3 7.5 s, SS4 8.8 s,
# SS5 9.7 s) with a spread that covers fetch-limited seas.
SEA_STATES: dict[int, tuple[tuple[float, float], tuple[float, float]]] = {
    2: ((0.1, 0.5), (3.0, 7.0)),
    3: ((0.5, 1.25), (5.0, 9.0)),
    4: ((1.25, 2.5), (6.5, 11.0)),
    5: ((2.5, 4.0), (7.5, 12.5)),
}


@dataclass(frozen=True)
class SpectralShipConfig:
    """Irregular-sea pad heave: JONSWAP spectrum through a vessel heave response.

    Either fixed ``hs_m``/``tp_s`` or a WMO ``sea_state`` (Hs and Tp drawn uniformly
    in that state's bands per episode). The vessel's heave response is
    ``H(w) = 1 / (1 - (w/wn)^2 + 2 j zeta w/wn)``, a small hull's heave resonance.
    """

    hs_m: float = 1.0
    tp_s: float = 8.0
    sea_state: int | None = None
    gamma: float = 3.3
    n_harmonics: int = 48
    min_freq_ratio: float = 0.5
    max_freq_ratio: float = 3.5
    heave_period_s: float = 3.5
    heave_damping: float = 0.3

    def __post_init__(self) -> None:
        if self.sea_state is not None and self.sea_state not in SEA_STATES:
            raise ValueError(f"sea_state must be one of {sorted(SEA_STATES)}, got {self.sea_state}")
        if not (self.hs_m > 0 and self.tp_s > 0 and self.gamma >= 1 and self.n_harmonics >= 4):
            raise ValueError("spectral sea needs hs_m > 0, tp_s > 0, gamma >= 1, n_harmonics >= 4")


def jonswap(
    omega_rad_s: np.ndarray, hs_m: np.ndarray | float, tp_s: np.ndarray | float, gamma: float = 3.3
) -> np.ndarray:
    """JONSWAP wave-elevation spectrum S(omega) in m^2 s/rad (broadcasting).

    Shape of Hasselmann et al. (1973) with sigma 0.07 below and 0.09 above the peak,
    scaled by the Pierson-Moskowitz m0 = Hs^2 / 16 times Goda's (1988) correction
    1 - 0.287 ln(gamma), so that 4 sqrt(m0) is close to Hs.
    """
    omega = np.asarray(omega_rad_s, dtype=float)
    wp = TWO_PI / np.asarray(tp_s, dtype=float)
    sigma = np.where(omega <= wp, 0.07, 0.09)
    peak = gamma ** np.exp(-((omega - wp) ** 2) / (2.0 * sigma**2 * wp**2))
    safe = np.where(omega > 0, omega, 1.0)
    pm = (5.0 / 16.0) * np.asarray(hs_m) ** 2 * wp**4 * safe**-5.0 * np.exp(-1.25 * (wp / safe) ** 4)
    pm = np.where(omega > 0, pm, 0.0)
    return (1.0 - 0.287 * math.log(gamma)) * pm * peak


def heave_response(omega_rad_s: np.ndarray, period_s: float, damping: float) -> np.ndarray:
    """Complex heave RAO of a second-order hull: 1 at long waves, resonance at ``period_s``."""
    r = np.asarray(omega_rad_s) / (TWO_PI / period_s)
    return 1.0 / (1.0 - r**2 + 2j * damping * r)


def spectral_uniforms(cfg: SpectralShipConfig) -> int:
    return 2 + 2 * cfg.n_harmonics


def draw_spectral(cfg: SpectralShipConfig, u: np.ndarray) -> HarmonicDraws:
    """Episodes of irregular-sea heave from uniforms ``u`` ``(m, 2 + 2M)``: Hs and Tp
    within the sea state, one frequency inside each of the M bins, M phases."""
    m, nh = len(u), cfg.n_harmonics
    if cfg.sea_state is None:
        hs = np.full(m, cfg.hs_m)
        tp = np.full(m, cfg.tp_s)
    else:
        (hs_lo, hs_hi), (tp_lo, tp_hi) = SEA_STATES[cfg.sea_state]
        hs = hs_lo + (hs_hi - hs_lo) * u[:, 0]
        tp = tp_lo + (tp_hi - tp_lo) * u[:, 1]
    wp = (TWO_PI / tp)[:, None]
    edges = wp * np.linspace(cfg.min_freq_ratio, cfg.max_freq_ratio, nh + 1)
    d_omega = np.diff(edges, axis=1)
    # One frequency inside each bin: the sum does not repeat within an episode.
    omega = edges[:, :-1] + u[:, 2 : 2 + nh] * d_omega
    rao = heave_response(omega, cfg.heave_period_s, cfg.heave_damping)
    wave_amp = np.sqrt(2.0 * jonswap(omega, hs[:, None], tp[:, None], cfg.gamma) * d_omega)
    amp = np.zeros((nh, m, N_AXES))
    omegas = np.zeros((nh, m, N_AXES))
    phases = np.zeros((nh, m, N_AXES))
    amp[:, :, Z] = (wave_amp * np.abs(rao)).T
    omegas[:, :, Z] = omega.T
    # Heave is up-positive; down = -heave: the same harmonic shifted by pi.
    phases[:, :, Z] = (TWO_PI * u[:, 2 + nh :] + np.angle(rao) + math.pi).T
    return HarmonicDraws(amp, omegas, phases, np.zeros((m, N_AXES)), np.zeros(m, dtype=np.int64))


ShipModelConfig = PaperShipConfig | SpectralShipConfig


def draw_harmonic(cfg: ShipModelConfig, u: np.ndarray) -> HarmonicDraws:
    if isinstance(cfg, PaperShipConfig):
        return draw_paper(cfg, u[:, :PAPER_UNIFORMS])
    if isinstance(cfg, SpectralShipConfig):
        return draw_spectral(cfg, u[:, : spectral_uniforms(cfg)])
    raise TypeError(f"not a harmonic ship model config: {cfg!r}")


def n_harmonics(cfg: ShipModelConfig) -> int:
    return 2 if isinstance(cfg, PaperShipConfig) else cfg.n_harmonics


def n_uniforms(cfg: ShipModelConfig) -> int:
    return PAPER_UNIFORMS if isinstance(cfg, PaperShipConfig) else spectral_uniforms(cfg)


class HarmonicShip:
    """Batched harmonic pad motion; each episode draws from one of ``models``.

    With several models (domain randomisation) the first uniform of each reset picks
    one, the rest draw its parameters. Arrays are harmonic-major, ``(K, N, 3)``, and
    padded to the largest harmonic count (unused harmonics have zero amplitude).
    ``advance`` rotates unit phasors ``exp(i (omega t + phase))`` instead of calling
    sin and cos, and adds one walk step per knot crossed.
    """

    # Rows of the per-harmonic parameter block ``_h`` (7, K, N, 3).
    AMP, OMEGA, PHASE, AMP_W, AMP_W2, COS, SIN = range(7)

    def __init__(self, n: int, models: ShipModelConfig | Sequence[ShipModelConfig]):
        self.n = int(n)
        single = isinstance(models, PaperShipConfig | SpectralShipConfig)
        self.models: tuple[ShipModelConfig, ...] = (models,) if single else tuple(models)
        if not self.models:
            raise ValueError("HarmonicShip needs at least one model")
        self.n_harmonics = max(n_harmonics(m) for m in self.models)
        # the harmonics that may move any axis come first; those after move the heave alone
        self._k_all = max(n_harmonics(m) if isinstance(m, PaperShipConfig) else 0 for m in self.models)
        # amplitude, omega, phase, amp*omega, amp*omega^2, and the phasor cos/sin parts
        self._h = np.zeros((7, self.n_harmonics, self.n, N_AXES))
        self._h[self.COS] = 1.0
        self._rot = np.zeros((2, self.n_harmonics, self.n, N_AXES))  # cos, sin of omega dt
        self._rot_dt_s = math.nan
        self.rw_step_m = np.zeros((self.n, N_AXES))
        self.walk_key = np.zeros(self.n, dtype=np.int64)
        self._knot = np.zeros(self.n, dtype=np.int64)  # last knot passed
        self._walk_lo = np.zeros((self.n, N_AXES))  # walk at that knot
        self._walk_step = np.zeros((self.n, N_AXES))  # step to the next knot
        self._walk_cursor = np.zeros((self.n, N_AXES), dtype=np.int64)  # its table position
        self._walk_advance = np.zeros((self.n, 1), dtype=np.int64)
        self._has_walk = any(isinstance(m, PaperShipConfig) and m.rw_step_m > 0 for m in self.models)
        self.t_s = np.zeros(self.n)
        self.component = np.zeros(self.n, dtype=np.intp)
        mixed = len(self.models) > 1
        self.n_uniforms = int(mixed) + max(n_uniforms(m) for m in self.models)

    @property
    def amp_m(self) -> np.ndarray:
        """Amplitudes ``(K, N, 3)``."""
        return self._h[self.AMP]

    @property
    def omega_rad_s(self) -> np.ndarray:
        return self._h[self.OMEGA]

    @property
    def phase_rad(self) -> np.ndarray:
        return self._h[self.PHASE]

    def reset(self, index: np.ndarray, uniforms: np.ndarray) -> PadState:
        index = np.atleast_1d(np.asarray(index, dtype=np.intp))
        uniforms = np.atleast_2d(uniforms)
        if len(self.models) == 1:
            groups = [(self.models[0], index, uniforms, slice(None))]
        else:
            choice = np.minimum((uniforms[:, 0] * len(self.models)).astype(np.intp), len(self.models) - 1)
            self.component[index] = choice
            groups = []
            for c in np.unique(choice):
                pick = np.flatnonzero(choice == c)
                groups.append((self.models[c], index[pick], uniforms[pick, 1:], pick))
        k = self.n_harmonics
        key = np.empty(index.size, dtype=np.int64)
        for model, idx, group_u, pick in groups:
            d = draw_harmonic(model, group_u)
            kk = d.amp_m.shape[0]
            block = np.zeros((7, k, idx.size, N_AXES))
            block[self.AMP, :kk] = d.amp_m
            block[self.OMEGA, :kk] = d.omega_rad_s
            block[self.PHASE, :kk] = d.phase_rad
            np.multiply(block[self.AMP], block[self.OMEGA], out=block[self.AMP_W])
            np.multiply(block[self.AMP_W], block[self.OMEGA], out=block[self.AMP_W2])
            np.cos(block[self.PHASE], out=block[self.COS])
            np.sin(block[self.PHASE], out=block[self.SIN])
            self._h[:, :, idx] = block
            if math.isfinite(self._rot_dt_s):
                self._rot[:, :, idx] = _rotation(block[self.OMEGA], self._rot_dt_s)
            self.rw_step_m[idx] = d.rw_step_m
            key[pick] = d.walk_key
        self.walk_key[index] = key
        self.t_s[index] = 0.0
        self._knot[index] = 0
        self._walk_lo[index] = 0.0
        cursor = walk_cursor(key, np.ones(index.size))
        self._walk_cursor[index] = cursor
        self._walk_advance[index] = walk_cursor_step(key)
        self._walk_step[index] = self.rw_step_m[index] * _WALK_TABLE[cursor & _WALK_MASK]
        return self._from_phasors(index)

    def state(self, t_s: np.ndarray, index: np.ndarray | None = None) -> PadState:
        t = np.asarray(t_s, dtype=float)
        sel = slice(None) if index is None else np.atleast_1d(index)
        h = self._h[:, :, sel]
        arg = h[self.OMEGA] * t[None, :, None]
        arg += h[self.PHASE]
        s = np.sin(arg)
        pos = (h[self.AMP] * s).sum(axis=0)
        vel = (h[self.AMP_W] * np.cos(arg)).sum(axis=0)
        acc = -(h[self.AMP_W2] * s).sum(axis=0)
        if self._has_walk:
            key, step = self.walk_key[sel], self.rw_step_m[sel]
            u = np.maximum(t, 0.0) / RW_DT_S + 1e-9  # the walk starts at t = 0 (zero before)
            j = np.floor(u).astype(np.int64)
            lo = walk_at_knot(key, step, j)
            incr = step * walk_normals(key, j + 1) * (t >= 0)[:, None]
            pos += lo + np.clip(u - j - 1e-9, 0.0, 1.0)[:, None] * incr
            vel += incr / RW_DT_S
        return PadState(pos, vel, acc)

    def past_heave_m(self, ago_s: np.ndarray, index: np.ndarray) -> np.ndarray:
        # the sinusoids' down axis alone (the walk is zero before time zero): what
        # ``state`` gives, a fifth of the work for a reset's few episodes
        idx = np.atleast_1d(index)
        amp, omega, phase = (self._h[row][:, idx, Z] for row in (self.AMP, self.OMEGA, self.PHASE))
        arg = phase[:, None, :] - omega[:, None, :] * np.asarray(ago_s, dtype=float)[None, :, None]
        return np.einsum("km,kdm->dm", amp, np.sin(arg))

    def advance(self, dt_s: float) -> PadState:
        if dt_s != self._rot_dt_s:
            self._rot = _rotation(self._h[self.OMEGA], dt_s)
            self._rot_dt_s = dt_s
        # Harmonics from _k_all on move the heave alone (spectral seas): their other axes'
        # phasors are left as they are (zero amplitude), a third of the work.
        k = self._k_all
        for part in ((slice(0, k), slice(None), slice(None)), (slice(k, None), slice(None), Z)):
            c, s = self._h[self.COS][part], self._h[self.SIN][part]
            rc, rs = self._rot[0][part], self._rot[1][part]
            c_new = c * rc
            c_new -= s * rs
            s *= rc
            s += c * rs
            c[...] = c_new
        self.t_s += dt_s
        if self._has_walk:
            u = self.t_s / RW_DT_S + 1e-9
            while True:  # once per knot crossed: at most once per step when dt <= 0.1 s
                crossed = np.flatnonzero(u >= self._knot + 1)
                if crossed.size == 0:
                    break
                if crossed.size == self.n:
                    crossed = slice(None)  # the usual case at dt = 0.1 s: a view, no gathers
                self._knot[crossed] += 1
                self._walk_lo[crossed] += self._walk_step[crossed]
                cursor = self._walk_cursor[crossed] + self._walk_advance[crossed]
                self._walk_cursor[crossed] = cursor
                self._walk_step[crossed] = self.rw_step_m[crossed] * _WALK_TABLE[cursor & _WALK_MASK]
        return self._from_phasors(slice(None))

    def _from_phasors(self, rows: np.ndarray | slice) -> PadState:
        """Pad state of ``rows`` at their clocks, from the phasors and the walk state."""
        k = self._k_all
        rows_used = (self.AMP, self.AMP_W, self.AMP_W2, self.COS, self.SIN)
        amp, amp_w, amp_w2, cos, sin = (self._h[row, :k][:, rows] for row in rows_used)
        pos = (amp * sin).sum(axis=0)
        vel = (amp_w * cos).sum(axis=0)
        acc = (amp_w2 * sin).sum(axis=0)
        if k < self.n_harmonics:  # the heave-only harmonics
            amp, amp_w, amp_w2, cos, sin = (self._h[row, k:, :, Z][:, rows] for row in rows_used)
            pos[:, Z] += np.einsum("km,km->m", amp, sin)
            vel[:, Z] += np.einsum("km,km->m", amp_w, cos)
            acc[:, Z] += np.einsum("km,km->m", amp_w2, sin)
        np.negative(acc, out=acc)
        if self._has_walk:
            frac = self.t_s[rows] / RW_DT_S - self._knot[rows]
            np.minimum(frac, 1.0, out=frac)
            np.maximum(frac, 0.0, out=frac)
            step = self._walk_step[rows]
            pos += self._walk_lo[rows]
            pos += frac[:, None] * step
            vel += step * (1.0 / RW_DT_S)
        return PadState(pos, vel, acc)


def _rotation(omega_rad_s: np.ndarray, dt_s: float) -> np.ndarray:
    """cos and sin of ``omega dt``, stacked: the phasor rotation of one step."""
    wdt = omega_rad_s * dt_s
    return np.stack([np.cos(wdt), np.sin(wdt)])


class TabulatedShip:
    """One episode of any ship model, served tick by tick from blocks of precomputed
    states: the closed form evaluated for ``block`` future ticks in one vectorised call.

    For simulators that step one pad at a fixed physics rate (the SITL): per-tick cost
    is an array lookup instead of a dozen small numpy operations.
    """

    def __init__(self, ship: ShipBatch, dt_s: float, block: int = 500):
        if ship.n != 1:
            raise ValueError("TabulatedShip serves a single episode")
        self.ship = ship
        self.n = 1
        self.component = ship.component
        self.dt_s = float(dt_s)
        self.block = int(block)
        self.k = 0  # ticks served
        self._start = 0
        self._table = self._fill(0)

    @property
    def t_s(self) -> np.ndarray:
        return np.array([self.k * self.dt_s])

    def _fill(self, first: int) -> PadState:
        ticks = np.arange(first, first + self.block)
        self._start = first
        return self.ship.state(ticks * self.dt_s, np.zeros(self.block, dtype=np.intp))

    def advance(self, dt_s: float) -> PadState:
        steps = int(round(dt_s / self.dt_s))
        if abs(steps * self.dt_s - dt_s) > 1e-9:
            raise ValueError(f"TabulatedShip steps in multiples of {self.dt_s} s, got {dt_s}")
        self.k += steps
        i = self.k - self._start
        if i >= self.block:
            self._table = self._fill(self.k)
            i = 0
        return PadState(*(x[i : i + 1] for x in self._table))


# --------------------------------------------------------------------------------------
# Scenario strings (the evaluation, training and SITL all name ships this way)
# --------------------------------------------------------------------------------------

SCENARIOS_HELP = "paper, paper-train, spectral:HS,TP, seastate:N or csv:FILE"


def harmonic_scenario(spec: str, paper: PaperShipConfig | None = None) -> ShipModelConfig:
    """The harmonic model a scenario names: ``paper`` (the paper's test case, Eq. 19: heave
    only), ``paper-train`` (Eq. 18, all axes), ``spectral:HS,TP`` or ``seastate:N``."""
    from dataclasses import replace

    paper = paper or PaperShipConfig()
    kind, _, arg = spec.partition(":")
    if kind == "paper":
        return replace(paper, axes="z")
    if kind == "paper-train":
        return paper
    if kind == "spectral":
        try:
            hs, tp = (float(x) for x in arg.split(","))
        except ValueError:
            raise ValueError(f"spectral scenario needs 'spectral:HS,TP' in metres and seconds, got {spec!r}") from None
        return SpectralShipConfig(hs_m=hs, tp_s=tp)
    if kind == "seastate":
        try:
            return SpectralShipConfig(sea_state=int(arg))
        except ValueError as exc:
            raise ValueError(f"bad sea-state scenario {spec!r}: {exc}") from None
    raise ValueError(f"unknown ship scenario {spec!r}; use {SCENARIOS_HELP}")


def make_ship(spec: str | Sequence[str], n: int, horizon_s: float, paper: PaperShipConfig | None = None) -> ShipBatch:
    """Batched ship model of a scenario (see :func:`harmonic_scenario`; ``csv:FILE`` is a
    recorded record), or of several harmonic scenarios, one drawn per episode."""
    specs = (spec,) if isinstance(spec, str) else tuple(spec)
    if len(specs) == 1 and specs[0].startswith("csv:"):
        return RecordedShip(n, load_record_csv(Path(specs[0][4:])), horizon_s)
    if any(x.startswith("csv:") for x in specs):
        raise ValueError("a recorded (csv:) scenario cannot be mixed with others")
    return HarmonicShip(n, [harmonic_scenario(x, paper) for x in specs])


# --------------------------------------------------------------------------------------
# Recorded motion
# --------------------------------------------------------------------------------------


class RecordFormatError(ValueError):
    """A recorded-motion CSV that cannot be used; the message names file and line."""


RECORD_REQUIRED = ("time_s", "heave_m")
RECORD_OPTIONAL = ("surge_m", "sway_m")
# A gap longer than this many median sample intervals splits the record into segments.
GAP_FACTOR = 3.0


@dataclass(frozen=True)
class MotionRecord:
    """A recorded pad motion in NED, split into gap-free segments.

    ``segments`` are ``(start, stop)`` index pairs into ``time_s`` / ``pos_ned_m``.
    """

    path: str
    time_s: np.ndarray
    pos_ned_m: np.ndarray  # (K, 3); z = -heave
    segments: tuple[tuple[int, int], ...] = field(default=())

    def segment_durations_s(self) -> np.ndarray:
        return np.array([self.time_s[b - 1] - self.time_s[a] for a, b in self.segments])


def load_record_csv(path: str | Path, gap_factor: float = GAP_FACTOR) -> MotionRecord:
    """Read a recorded-motion CSV (DESIGN.md): header, ``time_s``, ``heave_m`` (up-positive),
    optional ``surge_m``, ``sway_m``. Raises RecordFormatError naming file and line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordFormatError(f"{path}: cannot read: {exc}") from exc
    return parse_record_csv(text.splitlines(), str(path), gap_factor)


def parse_record_csv(lines: Sequence[str], name: str, gap_factor: float = GAP_FACTOR) -> MotionRecord:
    """Pure parser behind :func:`load_record_csv` (``lines`` without line endings)."""
    reader = csv.reader(lines)
    header: list[str] | None = None
    rows: list[list[float]] = []
    last_t = -math.inf
    for lineno, raw in enumerate(reader, start=1):
        if not raw or all(not c.strip() for c in raw):
            continue
        cells = [c.strip() for c in raw]
        if header is None:
            header = cells
            unknown = [c for c in header if c not in RECORD_REQUIRED + RECORD_OPTIONAL]
            if unknown:
                raise RecordFormatError(
                    f"{name}:{lineno}: unknown column {unknown[0]!r}; expected "
                    f"{', '.join(RECORD_REQUIRED)} and optionally {', '.join(RECORD_OPTIONAL)}"
                )
            missing = [c for c in RECORD_REQUIRED if c not in header]
            if missing:
                raise RecordFormatError(f"{name}:{lineno}: missing column {missing[0]!r}")
            if len(set(header)) != len(header):
                raise RecordFormatError(f"{name}:{lineno}: duplicate column name")
            cols = [header.index(c) if c in header else -1 for c in RECORD_REQUIRED + RECORD_OPTIONAL]
            continue
        if len(cells) != len(header):
            raise RecordFormatError(f"{name}:{lineno}: expected {len(header)} fields, found {len(cells)}")
        values = []
        for col, label in zip(cols, RECORD_REQUIRED + RECORD_OPTIONAL, strict=True):
            if col < 0:
                values.append(0.0)
                continue
            try:
                v = float(cells[col])
            except ValueError:
                raise RecordFormatError(f"{name}:{lineno}: {label} is not a number: {cells[col]!r}") from None
            if not math.isfinite(v):
                raise RecordFormatError(f"{name}:{lineno}: {label} is not finite: {cells[col]!r}")
            values.append(v)
        if values[0] <= last_t:
            raise RecordFormatError(f"{name}:{lineno}: time_s must increase strictly ({values[0]} after {last_t})")
        last_t = values[0]
        rows.append(values)
    if header is None:
        raise RecordFormatError(f"{name}:1: empty file, expected a header row")
    if len(rows) < 3:
        raise RecordFormatError(f"{name}: needs at least 3 samples, found {len(rows)}")
    data = np.array(rows)
    t = data[:, 0]
    heave_up = data[:, 1]
    surge, sway = data[:, 2], data[:, 3]
    pos = np.stack([surge, sway, -heave_up], axis=1)  # heave up-positive -> NED down
    dt = np.diff(t)
    breaks = np.flatnonzero(dt > gap_factor * np.median(dt)) + 1
    bounds = np.concatenate([[0], breaks, [len(t)]])
    segments = tuple((int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b - a >= 3)
    if not segments:
        raise RecordFormatError(f"{name}: no segment of 3 or more samples between gaps")
    return MotionRecord(name, t, pos, segments)


def record_ppoly(record: MotionRecord) -> PPoly:
    """One piecewise quadratic over the whole record: each segment interpolated by a
    quadratic spline (as the paper resamples 5 Hz to 10 Hz), zero in the gaps."""
    xs: list[np.ndarray] = []
    cs: list[np.ndarray] = []
    for a, b in record.segments:
        t = record.time_s[a:b]
        per_axis = [PPoly.from_spline(make_interp_spline(t, record.pos_ned_m[a:b, i], k=2)) for i in range(N_AXES)]
        x = per_axis[0].x
        c = np.stack([pp.c for pp in per_axis], axis=-1)  # (order, intervals, axis)
        keep = np.flatnonzero(np.diff(x) > 0)  # drop the zero-length end intervals
        lo, hi = keep[0], keep[-1] + 1
        x_seg = x[lo : hi + 1]
        c_seg = c[:, lo:hi]
        if xs:
            gap = np.zeros((c.shape[0], 1, N_AXES))
            if x_seg[0] > xs[-1][-1]:
                cs.append(gap)  # interval from the previous segment's end to this start
                xs.append(x_seg)
            else:
                xs.append(x_seg[1:])
        else:
            xs.append(x_seg)
        cs.append(c_seg)
    return PPoly.construct_fast(np.concatenate(cs, axis=1), np.concatenate(xs), extrapolate=False)


class RecordedShip:
    """Batched replay of a :class:`MotionRecord`; each episode starts at its own offset.

    Offsets are drawn uniformly over every start that leaves ``horizon_s`` of gap-free
    record, so segments are used in proportion to their usable length.
    """

    def __init__(self, n: int, record: MotionRecord, horizon_s: float):
        self.n = int(n)
        self.record = record
        self.horizon_s = float(horizon_s)
        starts = np.array([record.time_s[a] for a, _ in record.segments])
        usable = record.segment_durations_s() - self.horizon_s
        ok = usable > 0
        if not ok.any():
            longest = record.segment_durations_s().max()
            raise RecordFormatError(
                f"{record.path}: no gap-free segment is longer than the episode horizon "
                f"{self.horizon_s:.0f} s (longest {longest:.1f} s)"
            )
        self._seg_start_s = starts[ok]
        self._seg_usable_s = usable[ok]
        self._cum = np.cumsum(self._seg_usable_s)
        self._pp = record_ppoly(record)
        self._dpp = self._pp.derivative(1)
        self._ddpp = self._pp.derivative(2)
        self.t0_s = np.full(self.n, self._seg_start_s[0])
        self.t_s = np.zeros(self.n)
        self.component = np.zeros(self.n, dtype=np.intp)
        self.n_uniforms = 1

    @property
    def usable_s(self) -> float:
        return float(self._cum[-1])

    def offset_time(self, u: np.ndarray) -> np.ndarray:
        """Record time of the episode start for ``u`` in [0, 1) along the usable record."""
        x = np.asarray(u) * self._cum[-1]
        seg = np.minimum(np.searchsorted(self._cum, x, side="right"), len(self._cum) - 1)
        before = np.where(seg > 0, self._cum[np.maximum(seg - 1, 0)], 0.0)
        return self._seg_start_s[seg] + (x - before)

    def reset(self, index: np.ndarray, uniforms: np.ndarray) -> None:
        index = np.atleast_1d(index)
        self.t0_s[index] = self.offset_time(np.atleast_2d(uniforms)[:, 0])
        self.t_s[index] = 0.0
        return self.state(self.t_s[index], index)

    def set_offsets(self, index: np.ndarray, u: np.ndarray) -> None:
        """Place episodes at chosen fractions of the usable record (evaluation)."""
        self.t0_s[np.atleast_1d(index)] = self.offset_time(u)
        self.t_s[np.atleast_1d(index)] = 0.0

    def advance(self, dt_s: float) -> PadState:
        self.t_s += dt_s
        return self.state(self.t_s)

    def past_heave_m(self, ago_s: np.ndarray, index: np.ndarray) -> np.ndarray:
        idx = np.atleast_1d(index)
        ago = np.asarray(ago_s, dtype=float)
        return self.state(np.repeat(-ago, idx.size), np.tile(idx, ago.size)).pos_ned_m[:, Z].reshape(ago.size, idx.size)

    def state(self, t_s: np.ndarray, index: np.ndarray | None = None) -> PadState:
        t0 = self.t0_s if index is None else self.t0_s[np.atleast_1d(index)]
        # before an episode's start (the deck's past): no earlier than the record's first sample
        tr = np.maximum(t0 + np.minimum(np.asarray(t_s, dtype=float), self.horizon_s), self.record.time_s[0])
        return PadState(self._pp(tr), self._dpp(tr), self._ddpp(tr))
