"""Hover at the crest: how far a law that waits for the deck could go, and how far it gets.

    python -m tools.deck_wait_study [--laws oracle fit] [--scenarios paper seastate:3 seastate:5]
        [--episodes 200] [--seed 0]

A vehicle that hovers just over where the deck's next crest will be lets the deck come
up to it: its own vertical speed at touchdown (the paper's ``v_dz``) is near zero, and the
impact (``v_rel_z``) is the deck's speed a few centimetres short of its crest. Both laws
here fly the hover of ``companion.guidance.CrestHover`` (the crest-hover teacher) on every
deck, never its ride, on the ``vsqp-eval`` episodes (same seeds, judged at contact), and
differ only in how they know the crest:

======  ==================================================================================
law     the crest it hovers over
======  ==================================================================================
oracle  the model's own future: the highest the pad's sinusoids reach 2-12 s ahead, plus
        the random walk's level now (the walk's future is not used). An upper bound, not
        a guidance law: no vehicle can know it.
fit     the teacher's: :class:`vsqp_common.crest_fit.CrestTracker` (schedule ``v2``) on
        the pad's last 20 s of positions at 10 Hz, a fundamental and its second harmonic
        (the paper's model, Eq. 9) fitted to the steps between them. Uses only what the
        companion has (its beacon fixes).
======  ==================================================================================

Both hold ``margin_m`` over the crest plus the gym's 0.1 m touchdown height, sink while
held, creep down over a slow deck (``CrestHover``'s fields); horizontally pid-rel's loop.
Research code for ``docs/training_log.md`` ("Hovering at the crest"), not a shipped law.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field, replace

import numpy as np

from companion.guidance import CREST_SAMPLE_S, CrestHover, Kinematics
from companion.observation import accel_to_action
from training.env import LandingCore
from training.evaluate import run_episodes, scenario_config, summarise
from vsqp_common.crest_fit import SCHEDULES, CrestTracker

D = 2
ORACLE_LEAD_S, ORACLE_WINDOW_S = 2.0, 10.0
LAWS = ("oracle", "fit")


def fit_hover(n: int) -> CrestHover:
    """The teacher's hover on every deck: a fit that never reads as irregular."""
    return CrestHover(n, regular_rms_m=np.inf)


@dataclass
class OracleHover(CrestHover):
    """The teacher's hover over the model's future crest, set each step by the caller
    (:func:`oracle_crest_up_m`, up-positive). Its tracker is still fed: the slow-deck
    test reads the positions it keeps."""

    crest: np.ndarray = field(default=None)  # type: ignore[assignment]
    regular_rms_m: float = np.inf
    name: str = "oracle"

    def deck_crest(self, k: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        super().deck_crest(k)
        return self.crest + k.pad_pos_ned_m[:, D], np.zeros(self.n)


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


def evaluate(law: str, scenario: str, episodes: int, seed: int) -> dict:
    """The ``vsqp-eval`` summary of one law on one scenario's episodes."""
    cfg = scenario_config(scenario)
    if law == "fit":
        infos, _ = run_episodes(fit_hover, cfg, episodes, seed)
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
    cfg = replace(scenario_config(scenario), start_height_m=20.0)
    core = LandingCore(episodes, cfg, seeds=[seed + i for i in range(episodes)])
    core.reset_envs(np.arange(episodes))
    tracker = CrestTracker(episodes, CREST_SAMPLE_S, SCHEDULES[CrestHover.fit])
    for _ in range(int(round(watch_s / cfg.dt_s))):
        tracker.push(-core.seen().pad_pos_ned_m[:, D])
        core.step(accel_to_action(-core.vehicle.vel_ned_m_s))  # the vehicle's speed damped out: it stays put
    pad_up = -core.seen().pad_pos_ned_m[:, D]
    crest = pad_up + tracker.update(pad_up)[:, 0]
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
    p.add_argument("--laws", nargs="+", default=list(LAWS), choices=LAWS)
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
            if law == "oracle" and scenario.startswith("csv:"):
                print(f"| oracle | {scenario} | - | a record has no model whose future to know | | | | |", flush=True)
                continue
            print(row(evaluate(law, scenario, args.episodes, args.seed)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
