"""Run guidance laws on landing episodes and summarise the DESIGN.md landing metrics.

``run_episodes`` plays every episode of an evaluation in one batch of the landing
core: slot ``i`` is seeded ``seed + i``, so every guidance law meets the very same
ship motion and start states. On recorded motion the episodes are spread over the
record (stratified offsets), so they start at distinct places.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from companion.docking import MAX_WATCH_S, WaveDock
from companion.docking import STEP_S as DOCK_STEP_S
from companion.guidance import GuidanceLaw, Kinematics, PpoGuidance, dock_of, make_guidance
from companion.observation import accel_to_action
from sitl.ship import RecordedShip
from training.env import METRICS, OUTCOMES, EnvConfig, LandingCore, beacon_height, env_config

GuidanceFactory = Callable[[int], GuidanceLaw]


EVAL_PHYSICS_SUBSTEPS = 10
"""Physics steps per guidance step in an evaluation judged at ``contact``: the touchdown is
the first 100 Hz step at the landing height (DESIGN.md's "first instant"), where the SITL
judges it too. Training keeps the config's own (1: the step's end, which reads impacts
about 0.07 m/s soft) for speed."""
JUDGES = ("contact", "step-end")


def scenario_config(scenario: str, base: EnvConfig | None = None, judge: str = "contact") -> EnvConfig:
    """The env config of an evaluation scenario (``paper``, ``spectral:HS,TP``, ``csv:FILE``...).

    ``judge="contact"`` (the default) flies at least :data:`EVAL_PHYSICS_SUBSTEPS` physics
    steps per guidance step, so the touchdown is judged where the vehicle reaches the
    landing height; ``"step-end"`` keeps ``base``'s substeps (1 by default: judged at the
    end of the 0.1 s step, the figures before 2026-12-16)."""
    if judge not in JUDGES:
        raise ValueError(f"unknown judge {judge!r}: use one of {', '.join(JUDGES)}")
    if base is not None and base.reward.k_vdz_ship:  # weights of the training ship list, not of this one
        base = replace(base, reward=replace(base.reward, k_vdz_ship=()))
    cfg = env_config(base, ship=scenario)
    if judge == "contact" and cfg.physics_substeps < EVAL_PHYSICS_SUBSTEPS:
        cfg = replace(cfg, physics_substeps=EVAL_PHYSICS_SUBSTEPS)
    return cfg


def run_episodes(
    guidance: str | GuidanceFactory,
    cfg: EnvConfig,
    episodes: int,
    seed: int,
    record_trajectories: bool = False,
    observe: Callable[[LandingCore], Kinematics] | None = None,
    watch_s: float = 0.0,
) -> tuple[list[dict[str, Any]], dict[str, np.ndarray] | None]:
    """Play ``episodes`` episodes with a guidance law; the end-of-episode infos in slot
    order and, optionally, the trajectories (time, height above pad, vehicle vertical
    velocity; NaN after each episode's end). ``observe`` replaces what the law is shown
    each step (default: the vehicle, and the pad as the policy observes it); the
    sensitivity study ``tools/obs_sensitivity.py`` perturbs it. ``watch_s``: the deck seen
    this long before the descent, given to a policy's dock that asks for it
    (:func:`watch_deck`), as the companion's approach hover gives it (``dock_watch_s``);
    0, the default, as in training: nothing is seen before the first step."""
    observe = observe or _kinematics
    law = make_guidance(guidance, episodes) if isinstance(guidance, str) else guidance(episodes)
    if isinstance(law, PpoGuidance):  # the env keeps what the policy's layout needs (the deck's history)
        cfg = replace(cfg, observation=law.policy.layout)
    # the law flies every axis (a pd-v1 file's law its PD, a base law's file the sum)
    cfg = replace(cfg, horizontal="policy", base="none")
    core = LandingCore(episodes, cfg, seeds=[seed + i for i in range(episodes)])
    index = np.arange(episodes)
    uniforms = None
    if isinstance(core.ship, RecordedShip):
        strata = np.random.default_rng(seed).random(episodes)
        uniforms = ((index + strata) / episodes)[:, None]
    core.reset_envs(index, ship_uniforms=uniforms)
    law.reset(index)
    dock = dock_of(law.descent) if isinstance(law, PpoGuidance) else None
    if dock is not None:  # the loop delay the companion measures (TIMESYNC): here the env's own
        dock.set_loop_delay(index, core.loop_delay_s())
        watch_deck(dock, core, index, watch_s)
    infos: list[dict[str, Any] | None] = [None] * episodes
    active = np.ones(episodes, dtype=bool)
    traj: dict[str, list[np.ndarray]] = {"t_s": [], "height_m": [], "vel_d_m_s": []}
    if record_trajectories:
        _record(traj, core, active)
    for _ in range(cfg.max_steps):
        accel = law.accel(observe(core), cfg.dt_s)
        result = core.step(accel_to_action(accel))
        if record_trajectories:
            _record(traj, core, active)  # the slots' final (touchdown) states included
        ended = np.flatnonzero(active & (result["terminated"] | result["truncated"]))
        for i, info in zip(ended.tolist(), core.episode_infos(ended, result), strict=True):
            infos[i] = info
        active[ended] = False
        if not active.any():
            break
    trajectories = {k: np.array(v) for k, v in traj.items()} if record_trajectories else None
    return [info for info in infos if info is not None], trajectories


def check_watch_s(watch_s: float) -> float:
    """``watch_s`` if it is a deck watch the companion could fly (0 to ``MAX_WATCH_S``), else
    a ValueError naming the command-line option that gave it."""
    if not (math.isfinite(watch_s) and 0.0 <= watch_s <= MAX_WATCH_S):
        raise ValueError(f"--watch-s must be within 0-{MAX_WATCH_S:g} s, got {watch_s}")
    return watch_s


def watch_deck(dock: WaveDock, core: LandingCore, index: np.ndarray, watch_s: float) -> None:
    """Give ``dock`` the deck of the slots ``index`` over the ``watch_s`` before their
    descent (at most the dock's own ``watch_s``; nothing if either is 0): the pad's heave
    at the dock's step, the newest one step before the descent (as
    old as each slot's observations are, in the beacon's whole mm), as the companion gives
    the beacon's track at the landing's start (``Companion._watched_deck``)."""
    span = min(watch_s, dock.watch_s)
    count = int(round(span / DOCK_STEP_S))
    if count <= 0:
        return
    steps = DOCK_STEP_S * np.arange(count, 0, -1)  # oldest first
    age = core.obs_delay_s[index]
    for delay in np.unique(age):
        rows = index[age == delay]
        up = -core.ship.past_heave_m(steps + delay, rows)
        if core.cfg.pad_observation == "beacon":  # the beacon's height in whole mm, as the live deck's
            up = beacon_height(up)
        dock.watch_deck(rows, up)


def _kinematics(core: LandingCore) -> Kinematics:
    """What a guidance law sees: the vehicle, and the pad as the policy observes it."""
    return core.seen()


def _record(traj: dict[str, list[np.ndarray]], core: LandingCore, active: np.ndarray) -> None:
    height = core.pad.pos_ned_m[:, 2] - core.vehicle.pos_ned_m[:, 2]
    traj["t_s"].append(core.t_s.copy())
    traj["height_m"].append(np.where(active, height, np.nan))
    traj["vel_d_m_s"].append(np.where(active, core.vehicle.vel_ned_m_s[:, 2], np.nan))


def summarise(infos: Sequence[dict[str, Any]], **header: Any) -> dict[str, Any]:
    """The DESIGN.md evaluation JSON: header fields, success rate, outcome counts, and
    min/max/mean/std/median of each metric over every episode that touched down."""
    counts = Counter(info["outcome"] for info in infos)
    n = len(infos)
    out: dict[str, Any] = dict(header)
    out["episodes"] = n
    out["success_rate"] = counts["landed"] / n if n else 0.0
    out["outcomes"] = {name: counts.get(name, 0) for name in OUTCOMES}
    touched = [info for info in infos if info["outcome"] in ("landed", "crashed")]
    for key in METRICS:
        values = np.array([info[key] for info in touched], dtype=float)
        out[key] = _stats(values)
    return out


def _stats(values: np.ndarray) -> dict[str, float | None]:
    if values.size == 0:
        return {"min": None, "max": None, "mean": None, "std": None, "median": None}
    return {
        "min": float(values.min()),
        "max": float(values.max()),
        "mean": float(values.mean()),
        "std": float(values.std()),
        "median": float(np.median(values)),
    }


def format_summary(summary: dict[str, Any]) -> str:
    """A short human-readable table of a summary (Table 2 layout)."""
    lines = [
        f"{summary.get('guidance', '?')} on {summary.get('scenario', '?')}: "
        f"{summary['episodes']} episodes, success {100 * summary['success_rate']:.1f} %, "
        + ", ".join(f"{k} {v}" for k, v in summary["outcomes"].items() if v)
    ]
    lines.append(f"  {'metric':<8}{'min':>9}{'max':>9}{'mean':>9}{'std':>9}{'median':>9}")
    for key in METRICS:
        s = summary[key]
        cells = "".join(
            f"{'-':>9}" if s[c] is None or math.isnan(s[c]) else f"{s[c]:>9.3f}"
            for c in ("min", "max", "mean", "std", "median")
        )
        lines.append(f"  {key:<8}{cells}")
    return "\n".join(lines)
