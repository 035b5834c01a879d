"""Hover at the crest: how far a law that waits for the deck could go, and how far it gets.

    python -m tools.deck_wait_study [--laws oracle fit] [--scenarios paper seastate:3 seastate:5]
        [--episodes 200] [--seed 0]

A vehicle that hovers just under where the deck's next crest will be lets the deck come
up to it: its own vertical speed at touchdown (the paper's ``v_dz``) is near zero, and the
impact (``v_rel_z``) is the deck's speed a few centimetres short of its crest. Both laws
here fly that, on the ``vsqp-eval`` episodes (same seeds, judged at contact), and differ
only in how they know the crest:

======  ==================================================================================
law     the crest it hovers under
======  ==================================================================================
oracle  the model's own future: the highest the pad's sinusoids reach 2-12 s ahead, plus
        the random walk's level now (the walk's future is not used). An upper bound, not
        a guidance law: no vehicle can know it.
fit     the pad's last ``memory_s`` of positions (10 Hz) fitted by least squares as a
        fundamental and its second harmonic (the paper's model, Eq. 9) on a grid of
        frequencies, on the steps between samples (the walk's steps are white noise, its
        level no trend); the crest is the fitted wave's highest point above where the pad
        is now. Uses only what the companion has (its beacon fixes). Its target sinks by
        ``sink_m_s`` while the vehicle holds it (a crest fitted too high is not waited
        under for ever), and over a deck slower than ``slow_deck_m_s`` (a period too long
        for the memory to fit) it creeps down at ``creep_m_s`` instead.
======  ==================================================================================

Vertically both fly a velocity loop to ``crest + landing height - delta_m`` (the gym's
touchdown is at 0.1 m over the pad); horizontally pid-rel's PD. Research code for
``docs/training_log.md`` ("Hovering at the crest"), not a shipped law.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field, replace

import numpy as np

from companion.guidance import Kinematics
from companion.observation import (
    ACCEL_LIMIT_NED_M_S2,
    HORIZONTAL_PD_KD_1_S,
    HORIZONTAL_PD_KP_1_S2,
    accel_to_action,
)
from training.env import LandingCore
from training.evaluate import run_episodes, scenario_config, summarise

D = 2
FIT_OMEGAS_RAD_S = np.arange(0.14, 1.50, 0.02)  # the paper model's 0.025-0.225 Hz, with margin
ORACLE_LEAD_S, ORACLE_WINDOW_S = 2.0, 10.0


@dataclass
class CrestHover:
    """The hover under a crest: subclasses say where the crest is (``crest_up_m``, up-positive)."""

    n: int
    delta_m: float = 0.03
    landing_m: float = 0.1
    kp_1_s: float = 0.6
    kd_1_s: float = 3.0
    max_rate_m_s: float = 1.5
    name: str = "crest-hover"

    def reset(self, index: np.ndarray | slice) -> None:
        pass

    def crest_up_m(self, k: Kinematics) -> np.ndarray:
        raise NotImplementedError

    def target_up_m(self, k: Kinematics, dt_s: float) -> np.ndarray:
        """The height to hold: under the crest by ``delta_m``, over it by the landing height."""
        return self.crest_up_m(k) + self.landing_m - self.delta_m

    def rate_up_m_s(self, k: Kinematics, rate: np.ndarray) -> np.ndarray:
        """The climb rate flown, given the one that holds the target (here that one)."""
        return rate

    def accel(self, k: Kinematics, dt_s: float) -> np.ndarray:
        target = self.target_up_m(k, dt_s)
        rate = np.clip(self.kp_1_s * (target + k.vehicle_pos_ned_m[:, D]), -self.max_rate_m_s, self.max_rate_m_s)
        return self.fly(k, self.rate_up_m_s(k, rate))

    def fly(self, k: Kinematics, rate: np.ndarray) -> np.ndarray:
        """The command: vertically the climb rate ``rate`` (up-positive), horizontally the PD."""
        rel_pos = k.vehicle_pos_ned_m - k.pad_pos_ned_m
        rel_vel = k.vehicle_vel_ned_m_s - k.pad_vel_ned_m_s
        out = np.empty_like(rel_pos)
        out[:, :D] = -HORIZONTAL_PD_KP_1_S2 * rel_pos[:, :D] - HORIZONTAL_PD_KD_1_S * rel_vel[:, :D]
        out[:, D] = -self.kd_1_s * (rate + k.vehicle_vel_ned_m_s[:, D])  # up-rate error, sent down-positive
        return np.clip(out, -ACCEL_LIMIT_NED_M_S2, ACCEL_LIMIT_NED_M_S2)


@dataclass
class OracleHover(CrestHover):
    """The model's future crest, set each step by :func:`oracle_observer` (an upper bound)."""

    crest: np.ndarray = field(default=None)  # type: ignore[assignment]
    name: str = "oracle"

    def crest_up_m(self, k: Kinematics) -> np.ndarray:
        return self.crest


def oracle_crest_up_m(core: LandingCore) -> np.ndarray:
    """The highest the pad's sinusoids reach ORACLE_LEAD_S to +ORACLE_WINDOW_S ahead, plus
    the random walk's level now, up-positive (harmonic ships only)."""
    ship = core.ship
    amp, omega, phase = (ship._h[row][:, :, D] for row in (ship.AMP, ship.OMEGA, ship.PHASE))
    ahead = np.arange(ORACLE_LEAD_S, ORACLE_LEAD_S + ORACLE_WINDOW_S, 0.1)
    t = core.t_s[None, :] + ahead[:, None]
    down = np.einsum("kn,gkn->gn", amp, np.sin(omega[None] * t[:, None, :] + phase[None]))
    if ship._has_walk:
        down = down + ship._walk_lo[None, :, D]
    return -down.min(axis=0)


@dataclass
class FitHover(CrestHover):
    """The crest of a two-harmonic wave fitted to the pad's recent positions."""

    delta_m: float = 0.01
    memory_s: float = 20.0
    min_fit_s: float = 6.0
    standoff_m: float = 0.6  # over the highest position seen, until a fit exists
    sink_m_s: float = 0.005  # the target sinks this fast once the vehicle holds it (a crest fitted high)
    settle_m: float = 0.05
    slow_deck_m_s: float = 0.35  # a deck never faster than this over 1 s (its period too long to fit)...
    creep_m_s: float = 0.1  # ...is met creeping down at this speed
    dt_s: float = 0.1
    name: str = "fit"

    def __post_init__(self) -> None:
        self.size = int(round(self.memory_s / self.dt_s))
        self.buf = np.full((self.size, self.n), np.nan)  # pad up positions, newest first
        self.filled = np.zeros(self.n, dtype=int)
        self.held_s = np.zeros(self.n)  # time spent within settle_m of the target
        self._pinv: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}

    def reset(self, index: np.ndarray | slice) -> None:
        self.buf[:, index] = np.nan
        self.filled[index] = 0
        self.held_s[index] = 0.0

    def target_up_m(self, k: Kinematics, dt_s: float) -> np.ndarray:
        """The crest hover's target, sinking by ``sink_m_s`` while the vehicle holds it."""
        target = super().target_up_m(k, dt_s) - self.sink_m_s * self.held_s
        self.held_s += dt_s * (np.abs(target + k.vehicle_pos_ned_m[:, D]) < self.settle_m)
        return target

    def rate_up_m_s(self, k: Kinematics, rate: np.ndarray) -> np.ndarray:
        """Over a slow deck a creep down instead."""
        one_s = int(round(1.0 / self.dt_s))
        moved = np.abs(self.buf[:-one_s] - self.buf[one_s:])
        speed = np.max(np.where(np.isnan(moved), 0.0, moved), axis=0)
        slow = (self.filled * self.dt_s >= self.min_fit_s) & (speed < self.slow_deck_m_s)
        height = k.pad_pos_ned_m[:, D] - k.vehicle_pos_ned_m[:, D]
        creep = -np.clip(self.kp_1_s * np.maximum(height - 1.0, 0.0) + self.creep_m_s, 0.0, self.max_rate_m_s)
        return np.where(slow, creep, rate)

    def _steps_basis(self, length: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per grid frequency: the steps of [t, cos wt, sin wt, cos 2wt, sin 2wt] over
        ``length`` samples (newest first) and their pseudo-inverse."""
        if length not in self._pinv:
            t = -self.dt_s * np.arange(length)
            mats = []
            for w in FIT_OMEGAS_RAD_S:
                b = np.stack([t, np.cos(w * t), np.sin(w * t), np.cos(2 * w * t), np.sin(2 * w * t)], axis=1)
                steps = b[:-1] - b[1:]
                mats.append((steps, np.linalg.pinv(steps)))
            self._pinv[length] = mats
        return self._pinv[length]

    def rise_m(self, samples_up_m: np.ndarray) -> np.ndarray:
        """How far above its newest sample ``(L, r)`` (newest first) the fitted wave's crest is."""
        y = samples_up_m[:-1] - samples_up_m[1:]
        best = np.full(y.shape[1], np.inf)
        rise = np.zeros(y.shape[1])
        theta = np.linspace(0.0, 2 * np.pi, 72, endpoint=False)[:, None]
        for steps, pinv in self._steps_basis(len(samples_up_m)):
            c = pinv @ y
            res = np.mean((y - steps @ c) ** 2, axis=0)
            better = res < best
            wave = c[1] * np.cos(theta) + c[2] * np.sin(theta) + c[3] * np.cos(2 * theta) + c[4] * np.sin(2 * theta)
            rise = np.where(better, wave.max(axis=0) - wave[0], rise)
            best = np.minimum(res, best)
        return rise

    def crest_up_m(self, k: Kinematics) -> np.ndarray:
        pad_up = -k.pad_pos_ned_m[:, D]
        self.buf = np.roll(self.buf, 1, axis=0)
        self.buf[0] = pad_up
        self.filled = np.minimum(self.filled + 1, self.size)
        crest = np.nanmax(self.buf, axis=0) + self.standoff_m
        for length in np.unique(self.filled):
            if length * self.dt_s >= self.min_fit_s:
                rows = np.flatnonzero(self.filled == length)
                crest[rows] = pad_up[rows] + self.rise_m(self.buf[:length, rows])
        return crest


def evaluate(law: str, scenario: str, episodes: int, seed: int) -> dict:
    """The ``vsqp-eval`` summary of one law on one scenario's episodes."""
    cfg = replace(scenario_config(scenario), observation="deckhistcmd26-v1")
    if law == "fit":
        infos, _ = run_episodes(lambda n: FitHover(n), cfg, episodes, seed)
    elif law == "oracle":
        made: list[OracleHover] = []

        def factory(n: int) -> OracleHover:
            made.append(OracleHover(n))
            return made[-1]

        def observe(core: LandingCore) -> Kinematics:
            made[-1].crest = oracle_crest_up_m(core)
            return core.seen()

        infos, _ = run_episodes(factory, cfg, episodes, seed, observe=observe)
    else:
        raise ValueError(f"unknown law {law!r}: use oracle or fit")
    return summarise(infos, guidance=law, scenario=scenario, seed=seed)


def crest_error_m(scenario: str, episodes: int, seed: int, watch_s: float = 16.0) -> tuple[np.ndarray, np.ndarray]:
    """The fit's crest minus the oracle's after watching the pad for ``watch_s`` (the
    vehicle held 20 m up, out of the way), per episode, and each episode's frequency (Hz)."""
    cfg = replace(scenario_config(scenario), observation="deckhistcmd26-v1", start_height_m=20.0)
    core = LandingCore(episodes, cfg, seeds=[seed + i for i in range(episodes)])
    core.reset_envs(np.arange(episodes))
    law = FitHover(episodes)
    for _ in range(int(round(watch_s / cfg.dt_s))):
        law.crest_up_m(core.seen())
        core.step(accel_to_action(-core.vehicle.vel_ned_m_s))  # the vehicle's speed damped out: it stays put
    crest = law.crest_up_m(core.seen())
    return crest - oracle_crest_up_m(core), core.ship.omega_rad_s[0, :, D] / (2 * np.pi)


def row(s: dict) -> str:
    """One markdown table row of a summary (``-`` where nothing touched down)."""
    o = s["outcomes"]

    def num(metric: str, stat: str, digits: int) -> str:
        value = s[metric][stat]
        return "-" if value is None else f"{value:.{digits}f}"

    return (
        f"| {s['guidance']} | {s['scenario']} | {100 * s['success_rate']:.1f} % | {o['crashed']} / {o['timeout']} "
        f"| {num('v_dz', 'mean', 3)} | {num('v_dz', 'max', 3)} | {num('v_rel_z', 'mean', 3)} "
        f"| {num('ttc', 'mean', 1)} |"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--laws", nargs="+", default=["oracle", "fit"], choices=["oracle", "fit"])
    p.add_argument("--scenarios", nargs="+", default=["paper"])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--crest-error", action="store_true", help="the fit's crest against the oracle's instead")
    args = p.parse_args(argv)
    if args.crest_error:
        for scenario in args.scenarios:
            err, freq = crest_error_m(scenario, args.episodes, args.seed)
            for label, pick in (("below 0.12 Hz", freq < 0.12), ("0.12 Hz and above", freq >= 0.12)):
                if pick.any():
                    p10, p50, p90 = np.percentile(err[pick], [10, 50, 90])
                    print(
                        f"{scenario}, decks {label} ({pick.sum()}): fit minus oracle crest, "
                        f"median {p50:+.3f} m, p10 {p10:+.3f}, p90 {p90:+.3f}"
                    )
        return 0
    print("| law | scenario | success | crashed / timeout | mean v_dz | max v_dz | mean v_rel_z | mean ttc |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for scenario in args.scenarios:
        for law in args.laws:
            print(row(evaluate(law, scenario, args.episodes, args.seed)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
