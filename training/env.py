"""VSQPShipLanding-v0: land the VSQP (hover mode, ANDI inner loop) on a heaving ship deck.

The environment owns the episode: start state, the 10 Hz guidance step, termination,
reward and the landing metrics. Dynamics come from ``sitl.vehicle`` and ``sitl.ship``,
the observation and action scaling from ``companion.observation`` (the contract the
companion shares), the reward from ``training.rewards``. One batched core steps all
episodes; :class:`VSQPShipLandingEnv` is that core with N = 1 and
:class:`VSQPShipLandingVecEnv` the SB3 VecEnv over N, so both give the same
trajectories for the same seeds.

Observation (``observation: paper9-v1``, paper Eq. 11; float32)
----------------------------------------------------------------
=====  ===================================  ======  ==================  =========
index  value                                unit    typical range       bound
=====  ===================================  ======  ==================  =========
0-2    vehicle minus pad position N, E, D   m       +-10, +-10, -25..0  +-100
3-5    vehicle minus pad velocity N, E, D   m/s     +-3                 +-50
6-8    vehicle achieved acceleration N,E,D  m/s^2   +-2.5               +-20
=====  ===================================  ======  ==================  =========

``observation: deck12-v1`` appends pad vertical velocity (m/s), pad vertical
acceleration (m/s^2) and vehicle vertical velocity (m/s), all down-positive.
``observation: deckhist20-v1`` appends to those the pad's down position 0.5, 1.0, ...
4.0 s ago minus now (m); before the episode's start it comes from the ship model's
past (a record's first sample at the earliest), as the companion has tracked the
beacon before it starts a landing. ``deckcmd18-v1`` and ``deckhistcmd26-v1`` append
the last two commands the env was given (m/s^2, N E D, newest first; zero at the start).
``deckhistcmdt27-v1`` appends the episode's time (s, at most 40).

Action (paper Eq. 12; float32 in [-1, 1]^3)
--------------------------------------------
=====  =====================================  ==========================
index  value                                  scaled to (m/s^2)
=====  =====================================  ==========================
0      desired acceleration north             +-2.0
1      desired acceleration east              +-2.0
2      desired acceleration down              +-2.5
=====  =====================================  ==========================

The command is held for the step (0.1 s) and passed through the vehicle model
(4th-order by default; ``model_order: 6`` gives Eq. 1).

Starting state (paper Eq. 17)
-----------------------------
The pad moves from t = 0 by the chosen ship model. The vehicle starts at the pad's
position plus U(-1, 1) m per axis and 10 m up, velocity U(-0.5, 0.5) m/s and
acceleration U(-0.05, 0.05) m/s^2 per axis, higher model states zero.

Domain randomisation (per episode, off by default)
-------------------------------------------------
===================  ==============================================================
setting              what it draws
===================  ==============================================================
model_gain_spread    vehicle response gain U(1 - s, 1 + s)
model_lag_max_s      extra first-order lag on the command, U(0, max) s
obs_delay_s          age of the observation, U(lo, hi) s (interpolated between steps)
accel_age_s          extra age of the vehicle's acceleration in it, U(lo, hi) s (a 5th uniform)
action_delay_s       transport delay of the command, U(lo, hi) s
action_loss          probability that a step's command is lost (the last one stays)
beacon_loss          probability that a step's beacon fix is lost (the last one, predicted)
gust_m_s2            gust strength (Gauss-Markov, 2 s; the SITL's ``--wind``)
===================  ==============================================================

The link and gust settings draw 4 more uniforms per episode only when one is set, so
configs without them keep their episodes. A curriculum stage may change any of them
(``training.train.STAGE_ENV_KEYS``).

Episode end
-----------
=================  ===========================================================  ==========
condition          test (after each step)                                       outcome
=================  ===========================================================  ==========
touchdown          over the deck (|n|, |e| <= 4 m) and height <= 0.1 m          ``landed``
                   (paper's landing condition), with v_rel_z <= 0.5 m/s and     or
                   d_xy <= 0.5 m for ``landed``                                 ``crashed``
water              off the deck and 1.5 m (freeboard) below the pad             ``crashed``
leaves the area    |n| or |e| > 10 m from the pad, or height > 25 m             ``out_of_bounds``
step limit         40 s (400 steps), truncation (termination with the          ``timeout``
                   ``t`` layouts: they observe the time, so the limit is part
                   of the task and SB3 must not bootstrap past it)
=================  ===========================================================  ==========

With ``physics_substeps`` above 1 the touchdown is tested at every physics step, so it
is judged at its first instant (the pad between guidance steps by ``_hermite``); with 1,
only at the step's end, after the vehicle has gone on into the deck (about 0.07 m/s soft
on the shipped policy). Training uses 1 for speed; evaluation (``training.evaluate``,
``vsqp-eval --judge contact``) uses 10.

At the end ``info`` carries ``outcome`` and the DESIGN.md metrics ``v_dz``,
``v_rel_z``, ``d_xy``, ``ttc`` (NaN without a touchdown), and ``episode`` (return,
length, time) as SB3's Monitor writes it.

Reward: ``training.rewards`` (``reward.combination``: R1-R5 or R_final, coefficients).

Version history: v0, first release.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from types import MappingProxyType
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from companion.estimator import PadAccelFilter, ShipEstimator
from companion.guidance import CREST_SAMPLE_S, Kinematics, add_base, make_base
from companion.observation import (
    ACTION_DIM,
    CMD_HISTORY,
    HEAVE_LAGS_S,
    action_to_accel,
    build_observation,
    check_base,
    check_horizontal,
    fly_horizontal,
    get_layout,
)
from sitl.ship import PadState, PaperShipConfig, make_ship
from sitl.vehicle import VehicleBatch
from training.rewards import POS_H, RewardConfig, distances, step_reward
from vsqp_common.config import strict_from_dict
from vsqp_common.crest_fit import SCHEDULES, CrestTracker

_NO_INFO = MappingProxyType({})
OUTCOMES = ("landed", "crashed", "out_of_bounds", "timeout", "aborted")
METRICS = ("v_dz", "v_rel_z", "d_xy", "ttc")
N, E, D = 0, 1, 2
MAX_DELAY_STEPS = 2  # the longest observation or command delay, in guidance steps
MAX_CLOSING_M_S = 10.0  # faster than vehicle and deck can close: slots farther than a step of it cannot touch down
GUST_TAU_S = 2.0  # correlation time of the gusts (as the SITL's SIM_WIND_SPD)
# Columns of LandingCore.step_noise: the gust's three normals, then the loss uniforms.
GUST_NOISE, CMD_LOSS_U, BEACON_LOSS_U = slice(0, 3), 3, 4
NOISE_COLUMNS = 5


def beacon_velocity(vel_ned_m_s: np.ndarray) -> np.ndarray:
    """A velocity as GLOBAL_POSITION_INT carries it: whole cm/s."""
    return np.round(vel_ned_m_s * 100.0) / 100.0


def beacon_height(height_m: np.ndarray) -> np.ndarray:
    """A height as GLOBAL_POSITION_INT carries it (``alt``): whole mm."""
    return np.round(np.asarray(height_m, dtype=float) * 1000.0) / 1000.0


def beacon_position(pos_ned_m: np.ndarray) -> np.ndarray:
    """A position as GLOBAL_POSITION_INT carries its height (:func:`beacon_height`). Its
    latitude and longitude (1e-7 degrees, about 1 cm) are left exact. The mm matter: the
    deck dock's follow plans (``wave-dock-v5``) fit a linear predictor to the deck's heave
    that a millimetre of noise defeats (docs/training_log.md, "Following a sea's deck")."""
    out = np.array(pos_ned_m, dtype=float, copy=True)
    out[..., D] = beacon_height(out[..., D])
    return out


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an episode. Units in the names; defaults as documented."""

    ship: str | tuple[str, ...] = "paper-train"
    """Ship scenario (see :func:`make_ship`), or several to draw from per episode."""
    observation: str = "paper9-v1"
    horizontal: str = "policy"
    """Who flies N and E (``companion.observation.HORIZONTAL_LAWS``): ``policy``, the
    action's N and E; ``pd-v1``, the PD on what the policy observed, its N and E ignored
    (the policy file it exports says so, and the companion flies it the same way)."""
    base: str = "none"
    """A guidance law the action is added to (``companion.observation.BASE_LAWS``): the
    policy learns a residual on it, and its exported file names it so the companion flies
    the same sum."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    paper_ship: PaperShipConfig = field(default_factory=PaperShipConfig)
    model_order: int = 4
    dt_s: float = 0.1
    physics_substeps: int = 1
    """Vehicle-model steps per guidance step. Above 1 the command delay is a transport
    delay at that resolution (the SITL's: the old command until the new one arrives),
    and a touchdown is judged at the first physics step that reaches the deck, as the
    SITL judges it at contact; at 1 the vehicle flies the delayed command averaged over
    the step, and a touchdown is judged at the step's end."""
    max_episode_s: float = 40.0
    start_height_m: float = 10.0
    start_pos_spread_m: float = 1.0
    start_vel_spread_m_s: float = 0.5
    start_acc_spread_m_s2: float = 0.05
    landing_height_m: float = 0.1
    max_impact_m_s: float = 0.5
    max_offset_m: float = 0.5
    deck_half_width_m: float = 4.0
    area_half_width_m: float = 10.0
    max_height_m: float = 25.0
    freeboard_m: float = 1.5
    model_gain_spread: float = 0.0
    """Domain randomisation: per-episode gain of the vehicle response, U(1 - s, 1 + s)."""
    model_lag_max_s: float = 0.0
    """Domain randomisation: per-episode extra first-order lag on the command, U(0, max) s."""
    pad_observation: str = "beacon"
    """``beacon``: the policy sees the pad velocity as the ship beacon sends it (1 cm/s
    steps) and the pad acceleration as the companion estimates it from those velocities
    (``companion.estimator.PadAccelFilter``, as ``ShipEstimator`` runs it, fed at the
    guidance rate). ``exact``: the model's exact values (what the policy can never have in flight)."""
    obs_delay_s: tuple[float, float] = (0.0, 0.0)
    """Domain randomisation: per-episode age of everything the policy sees (link latency
    and stream phase), U(lo, hi) s, at most ``MAX_DELAY_STEPS`` steps; the vehicle and pad
    states are interpolated between the last guidance steps."""
    accel_age_s: tuple[float, float] = (0.0, 0.0)
    """Domain randomisation: per-episode extra age of the vehicle's measured acceleration
    beyond ``obs_delay_s``, U(lo, hi) s (the sum at most ``MAX_DELAY_STEPS`` steps). The
    companion reads it from 20 Hz IMU samples that it does not extrapolate: against the
    SITL's truth it is 15-20 ms older than the position on a clean link and 45-75 ms older
    on a 50 ms link with jitter (docs/reliability.md, "What the companion sees")."""
    action_delay_s: tuple[float, float] = (0.0, 0.0)
    """Domain randomisation: per-episode transport delay of the command, U(lo, hi) s, at
    most ``MAX_DELAY_STEPS`` steps; over each step the vehicle flies the average of the
    command history shifted by it."""
    action_loss: tuple[float, float] = (0.0, 0.0)
    """Domain randomisation: per-episode probability, U(lo, hi), that a step's command is
    lost on the link; the vehicle keeps flying the previous one."""
    beacon_loss: tuple[float, float] = (0.0, 0.0)
    """Domain randomisation: per-episode probability, U(lo, hi), that a step's beacon fix
    is lost (``pad_observation`` beacon). The policy then sees the last fix predicted as
    ``ShipEstimator`` predicts it (with the filter's acceleration for up to 0.3 s), and
    the filter is fed the next fix that arrives, over the longer interval. Over the SITL a
    10 % lossy link leaves about 12 % of the guidance steps on a fix 100-150 ms old, whose
    pad velocity is 0.16 m/s off: the paper model's random walk changes it every 0.1 s
    (docs/reliability.md, "The beacon fix a lost packet leaves"). Drawn (a 6th uniform)
    only when set. The heave history stays exact."""
    gust_m_s2: tuple[float, float] = (0.0, 0.0)
    """Domain randomisation: per-episode strength of wind gusts, U(lo, hi) m/s^2 of
    standard deviation, as the SITL's ``--wind``: a first-order Gauss-Markov acceleration
    (``GUST_TAU_S``) per axis added to the vehicle model's input."""

    def __post_init__(self) -> None:
        get_layout(self.observation)
        check_horizontal(self.horizontal)
        check_base(self.base, self.observation, self.horizontal)
        if self.base != "none" and abs(self.dt_s - CREST_SAMPLE_S) > 1e-12:
            raise ValueError(
                f"base {self.base} samples the deck every {CREST_SAMPLE_S} s, as the companion; dt_s is {self.dt_s}"
            )
        if self.pad_observation not in ("beacon", "exact"):
            raise ValueError(f"pad_observation must be 'beacon' or 'exact', got {self.pad_observation!r}")
        if not (self.dt_s > 0 and self.max_episode_s >= self.dt_s):
            raise ValueError("dt_s must be positive and max_episode_s at least one step")
        if self.physics_substeps < 1:
            raise ValueError(f"physics_substeps must be >= 1, got {self.physics_substeps}")
        top = MAX_DELAY_STEPS * self.dt_s
        limits = (
            ("obs_delay_s", top),
            ("accel_age_s", top),
            ("action_delay_s", top),
            ("action_loss", 1.0),
            ("beacon_loss", 1.0),
            ("gust_m_s2", 5.0),
        )
        for name, top_value in limits:
            lo, hi = getattr(self, name)
            if not (0.0 <= lo <= hi <= top_value):
                raise ValueError(f"{name} must be a range 0 <= lo <= hi <= {top_value:g}, got {(lo, hi)}")
        if self.beacon_loss[1] > 0 and self.pad_observation != "beacon":
            raise ValueError("beacon_loss needs pad_observation 'beacon' (the exact pad has no fixes to lose)")
        n_ships = 1 if isinstance(self.ship, str) else len(self.ship)
        if self.reward.k_vdz_ship and len(self.reward.k_vdz_ship) != n_ships:
            raise ValueError(
                f"reward.k_vdz_ship needs one value per ship ({n_ships}), got {len(self.reward.k_vdz_ship)}"
            )

    @property
    def link_randomised(self) -> bool:
        """Whether any link fault (delay, loss) is configured."""
        return any(hi > 0 for _, hi in (self.obs_delay_s, self.accel_age_s, self.action_delay_s, self.action_loss))

    def without_faults(self) -> EnvConfig:
        """The same episodes with no link faults and no gusts (how a policy trained with
        them is evaluated: vsqp-eval's scenarios are clean)."""
        return replace(
            self,
            obs_delay_s=(0.0, 0.0),
            accel_age_s=(0.0, 0.0),
            action_delay_s=(0.0, 0.0),
            action_loss=(0.0, 0.0),
            beacon_loss=(0.0, 0.0),
            gust_m_s2=(0.0, 0.0),
        )

    @property
    def disturbed(self) -> bool:
        """Whether any link fault or gust is configured; without one, none is drawn."""
        return self.link_randomised or self.gust_m_s2[1] > 0

    @property
    def max_steps(self) -> int:
        return int(round(self.max_episode_s / self.dt_s))


def env_config(data: dict[str, Any] | EnvConfig | None = None, **overrides: Any) -> EnvConfig:
    """An EnvConfig from a (YAML-style) dict; unknown keys raise naming the key."""
    if isinstance(data, EnvConfig):
        data = asdict(data)
    merged = {**(data or {}), **overrides}
    for key in ("reward", "paper_ship"):
        if isinstance(merged.get(key), RewardConfig | PaperShipConfig):
            merged[key] = asdict(merged[key])
    if isinstance(merged.get("ship"), list):
        merged["ship"] = tuple(merged["ship"])
    return strict_from_dict(EnvConfig, merged, "env config")


def reached_deck(cfg: EnvConfig, rel_pos: np.ndarray) -> np.ndarray:
    """The touchdown test of vehicles at ``rel_pos`` (N, 3) from the pad: over the deck and
    at the landing height, or off it and in the water ("Episode end" above)."""
    over_deck = (np.abs(rel_pos[:, N]) <= cfg.deck_half_width_m) & (np.abs(rel_pos[:, E]) <= cfg.deck_half_width_m)
    height = -rel_pos[:, D]
    return (over_deck & (height <= cfg.landing_height_m)) | (height <= -cfg.freeboard_m)


class LandingCore:
    """N landing episodes stepped together: the whole environment logic, no auto-reset."""

    def __init__(self, n: int, cfg: EnvConfig, seeds: Sequence[int | None] | None = None):
        self.n = int(n)
        self.cfg = cfg
        self.layout = get_layout(cfg.observation)
        self.vehicle = VehicleBatch(self.n, cfg.model_order, cfg.dt_s / cfg.physics_substeps)
        self.ship = make_ship(cfg.ship, self.n, cfg.max_episode_s + 2 * cfg.dt_s, cfg.paper_ship)
        self.t_s = np.zeros(self.n)
        self.steps = np.zeros(self.n, dtype=np.int64)
        self.returns = np.zeros(self.n)
        self.dist = np.zeros((4, self.n))  # training.rewards.distances of the last step
        self.gain = np.ones(self.n)  # per-episode vehicle-model perturbations
        self.lag_alpha = np.ones(self.n)  # first-order lag factor per physics step, dt / (tau + dt); 1 = no lag
        self.command = np.zeros((self.n, 3))  # the lagged command
        self.obs = np.zeros((self.n, self.layout.size), dtype=np.float32)
        # Link faults (cfg.link_randomised): histories, newest first, and per-slot weights over them.
        hist = MAX_DELAY_STEPS + 1
        self.seen_hist = np.zeros((hist, 6, self.n, 3))  # vehicle pos, vel, acc; pad seen pos, vel, acc
        self.cmd_hist = np.zeros((hist, self.n, 3))  # commands as sent
        self.obs_weights = np.zeros((hist, self.n))
        self.acc_weights = np.zeros((hist, self.n))  # the vehicle acceleration's (accel_age_s)
        self.cmd_weights = np.zeros((hist, self.n))
        self.cmd_delay_steps = np.zeros(self.n)  # the command's transport delay, in guidance steps
        self.obs_delay_s = np.zeros(self.n)  # the observation's age
        self.obs_weights[0] = self.acc_weights[0] = self.cmd_weights[0] = 1.0
        self.loss_p = np.zeros(self.n)
        self.gust_std = np.zeros(self.n)
        self.gust = np.zeros((self.n, 3))
        # Each episode's per-step draws, made at its reset from the slot's generator (one draw
        # per episode, not one per slot and step): gust normals (3), the command's loss and
        # the beacon fix's loss uniforms. Where an episode drew none, its gust_std, loss_p
        # and beacon_p are zero, so nothing reads what is left there.
        self.step_noise = np.zeros((cfg.max_steps, self.n, NOISE_COLUMNS))
        # Pad kinematics at the slots' current times (for guidance laws and logging).
        self.pad = PadState(np.zeros((self.n, 3)), np.zeros((self.n, 3)), np.zeros((self.n, 3)))
        # The pad as the companion sees it (pad_observation: beacon): quantised velocity, estimated acceleration.
        self.pad_vel_seen = np.zeros((self.n, 3))
        self.pad_acc_filter = PadAccelFilter((self.n, 3))  # its ``acc`` is the estimate
        # The last beacon fix that arrived (beacon_loss): pad position, velocity, and its age.
        self.beacon_p = np.zeros(self.n)
        self.fix_pos = np.zeros((self.n, 3))
        self.fix_age_s = np.zeros(self.n)
        # The pad's down position over the last seconds, newest first (deckhist layouts only).
        self.heave_lags = np.zeros(0, dtype=np.intp)
        if self.layout.has("pad_heave_hist_d"):
            lags = np.array(HEAVE_LAGS_S) / cfg.dt_s
            if not np.allclose(lags, np.round(lags)):
                raise ValueError(f"{self.layout.name} needs dt_s to divide the lags {HEAVE_LAGS_S}, got {cfg.dt_s}")
            self.heave_lags = np.round(lags).astype(np.intp)
        depth = int(self.heave_lags.max()) + MAX_DELAY_STEPS + 1 if self.heave_lags.size else 0
        self.heave_buf = np.zeros((depth, self.n))
        self.sent = np.zeros((self.n, CMD_HISTORY, 3)) if self.layout.has("prev_cmd_ned") else None  # newest first
        # The deck's last 20 s, fitted for the next crest (the deckcrest layouts).
        has_crest = self.layout.has("deck_crest")
        self.crest = CrestTracker(self.n, cfg.dt_s, SCHEDULES[self.layout.crest_fit]) if has_crest else None
        self.crest_now = np.zeros((self.n, 2))  # the crest features of the last observation
        self.base = make_base(cfg.base, self.n, self.crest)  # the law the action is added to (None: none)
        self.rngs: list[np.random.Generator] = []
        self.seed(seeds)

    def seed(self, seeds: Sequence[int | None] | None) -> None:
        """One generator per episode slot: ``default_rng(seed)`` (fresh entropy for None)."""
        seeds = [None] * self.n if seeds is None else list(seeds)
        if len(seeds) != self.n:
            raise ValueError(f"need {self.n} seeds, got {len(seeds)}")
        self.rngs = [np.random.default_rng(s) for s in seeds]

    def reset_envs(self, index: np.ndarray, ship_uniforms: np.ndarray | None = None) -> None:
        """Start new episodes in slots ``index``: ship motion first, then the vehicle.

        ``ship_uniforms`` ``(len(index), ship.n_uniforms)`` replaces the ship's share of
        the draws (evaluation uses it to spread episodes over a record); the slots'
        generators advance exactly as without it."""
        index = np.atleast_1d(np.asarray(index, dtype=np.intp))
        if index.size == 0:
            return
        cfg = self.cfg
        # One draw per episode: the ship's uniforms, 9 for the vehicle's start, 2 for the
        # model perturbations (drawn whether used or not, so seeds mean the same motion).
        n_ship = self.ship.n_uniforms
        # 4 more for link faults and gusts, drawn only when configured (older configs keep their
        # episodes), and a 5th for the acceleration's extra age, only when that is
        n_link = (5 if cfg.accel_age_s[1] > 0 else 4) if cfg.disturbed else 0
        n_beacon = 1 if cfg.beacon_loss[1] > 0 else 0  # and one for the beacon's loss, only when set
        draws = np.array([self.rngs[i].random(n_ship + 11 + n_link + n_beacon) for i in index])
        pad = self.ship.reset(index, draws[:, :n_ship] if ship_uniforms is None else ship_uniforms)
        for mine, new in zip(self.pad, pad, strict=True):
            mine[index] = new
        u = 2.0 * draws[:, n_ship : n_ship + 9] - 1.0
        self.gain[index] = 1.0 + cfg.model_gain_spread * (2.0 * draws[:, n_ship + 9] - 1.0)
        tau = cfg.model_lag_max_s * draws[:, n_ship + 10]
        dt_physics = cfg.dt_s / cfg.physics_substeps
        self.lag_alpha[index] = dt_physics / (tau + dt_physics)
        self.command[index] = 0.0
        if self.sent is not None:
            self.sent[index] = 0.0
        self.beacon_p[index] = _uniform(cfg.beacon_loss, draws[:, -1]) if n_beacon else 0.0
        self._draw_step_noise(index)
        if n_link:
            link = draws[:, n_ship + 11 : n_ship + 11 + n_link]
            obs_delay = self.obs_delay_s[index] = _uniform(cfg.obs_delay_s, link[:, 0])
            self.obs_weights[:, index] = _delay_weights(obs_delay / cfg.dt_s)
            extra = _uniform(cfg.accel_age_s, link[:, 4]) if link.shape[1] > 4 else 0.0
            self.acc_weights[:, index] = _delay_weights((obs_delay + extra) / cfg.dt_s)
            self.cmd_delay_steps[index] = _uniform(cfg.action_delay_s, link[:, 1]) / cfg.dt_s
            self.cmd_weights[:, index] = _delay_weights(self.cmd_delay_steps[index])
            self.loss_p[index] = _uniform(cfg.action_loss, link[:, 2])
            self.gust_std[index] = _uniform(cfg.gust_m_s2, link[:, 3])
            self.cmd_hist[:, index] = 0.0
        else:
            self.loss_p[index] = self.gust_std[index] = self.obs_delay_s[index] = 0.0
        self.gust[index] = 0.0
        start = np.array([0.0, 0.0, -cfg.start_height_m])
        pos = pad.pos_ned_m + start + cfg.start_pos_spread_m * u[:, 0:3]
        vel = cfg.start_vel_spread_m_s * u[:, 3:6]
        acc = cfg.start_acc_spread_m_s2 * u[:, 6:9]
        self.vehicle.set_state(index, pos, vel, acc)
        self.t_s[index] = 0.0
        self.steps[index] = 0
        self.returns[index] = 0.0
        self.dist[:, index] = distances(pos - pad.pos_ned_m, vel - pad.vel_ned_m_s)
        self.pad_vel_seen[index] = beacon_velocity(pad.vel_ned_m_s)
        self.pad_acc_filter.reset(index, self.pad_vel_seen[index])
        self.fix_pos[index] = beacon_position(pad.pos_ned_m)
        self.fix_age_s[index] = 0.0
        if self.heave_lags.size:
            depth = len(self.heave_buf)
            self.heave_buf[:, index] = self.ship.past_heave_m(cfg.dt_s * np.arange(depth), index)
        if n_link:
            self.seen_hist[:, :, index] = self._now()[:, index][None]
        sent = None if self.sent is None else self.sent[index]
        k = self.seen(index)
        crest = None
        if self.crest is not None:
            self.crest.reset(index)
            crest = self.crest_now[index] = self.crest.update(-k.pad_pos_ned_m[:, D], index)
        if self.base is not None:
            self.base.reset(index)
        self.obs[index] = build_observation(self.layout, *k, sent, self.t_s[index], deck_crest=crest)

    def _draw_step_noise(self, index: np.ndarray) -> None:
        """Slots ``index``'s per-step draws for the whole episode (``step_noise``), after
        its start's: only the columns the config uses, so an undisturbed episode draws none."""
        cfg, steps = self.cfg, self.cfg.max_steps
        gusts, loss, beacon = cfg.gust_m_s2[1] > 0, cfg.action_loss[1] > 0, cfg.beacon_loss[1] > 0
        if not (gusts or loss or beacon):
            return  # nothing reads them (gust_std, loss_p and beacon_p are zero): the table stays untouched
        self.step_noise[:, index] = 0.0
        for i in index:
            rng = self.rngs[i]
            if gusts:
                self.step_noise[:, i, GUST_NOISE] = rng.standard_normal((steps, 3))
            if loss:
                self.step_noise[:, i, CMD_LOSS_U] = rng.random(steps)
            if beacon:
                self.step_noise[:, i, BEACON_LOSS_U] = rng.random(steps)

    def _noise(self, column: int | slice) -> np.ndarray:
        """This step's draws of ``column`` for every slot (a finished episode still stepped
        reuses its draws from the start)."""
        return self.step_noise[self.steps % self.cfg.max_steps, np.arange(self.n), column]

    def seen(self, rows: np.ndarray | None = None) -> Kinematics:
        """What the policy sees this step: the vehicle and the pad as observed
        (``pad_observation``), as old as each slot's observation delay; of every slot, or
        of the slots ``rows`` only."""
        sel = slice(None) if rows is None else rows
        if not self.cfg.link_randomised:
            v = self.vehicle
            now = (v.pos_ned_m, v.vel_ned_m_s, v.accel_ned_m_s2, *self.pad_seen())
            return Kinematics(*(x[sel] for x in now), self._heave_hist(rows))
        weights, hist = self.obs_weights[:, sel], self.seen_hist[:, :, sel]
        seen = np.einsum("hn,hknc->knc", weights, hist)
        if self.cfg.accel_age_s[1] > 0:  # the acceleration older still
            seen[2] = np.einsum("hn,hnc->nc", self.acc_weights[:, sel], hist[:, 2])
        return Kinematics(*seen, self._heave_hist(rows))

    def _heave_hist(self, rows: np.ndarray | None = None) -> np.ndarray | None:
        """The pad's down position at each heave lag minus now ``(n, lags)``, as old as the
        observation (of the slots ``rows`` only, if given)."""
        if not self.heave_lags.size:
            return None
        sel = slice(None) if rows is None else rows
        buf = self.heave_buf[:, sel]
        if not self.cfg.link_randomised:
            return (buf[self.heave_lags] - buf[0]).T
        h = np.arange(MAX_DELAY_STEPS + 1)
        diff = buf[h[:, None] + self.heave_lags] - buf[h][:, None, :]  # (delay, lag, n)
        return np.einsum("hn,hkn->nk", self.obs_weights[:, sel], diff)

    def _now(self) -> np.ndarray:
        """The newest entry of ``seen_hist``: vehicle p, v, a and the pad as observed, ``(6, n, 3)``."""
        v = self.vehicle
        return np.stack([v.pos_ned_m, v.vel_ned_m_s, v.accel_ned_m_s2, *self.pad_seen()])

    def _push_seen(self) -> None:
        self.seen_hist[1:] = self.seen_hist[:-1]
        self.seen_hist[0] = self._now()

    def _gusts(self) -> np.ndarray:
        """This step's gust (first-order Gauss-Markov, the SITL's model), per slot."""
        dt, tau = self.cfg.dt_s, GUST_TAU_S
        noise = self._noise(GUST_NOISE)
        self.gust += -self.gust * dt / tau + self.gust_std[:, None] * np.sqrt(2 * dt / tau) * noise
        return self.gust

    def _link_commands(self, accel_des: np.ndarray) -> np.ndarray:
        """The commands the vehicle flies over this step's physics steps ``(substeps, n, 3)``:
        lost ones replaced by the previous, then shifted by the slot's delay. With one
        physics step, the delayed command averaged over the step; with more, at each
        physics step's middle the newest command that has arrived."""
        self.cmd_hist[1:] = self.cmd_hist[:-1]
        self.cmd_hist[0] = accel_des
        if self.cfg.action_loss[1] > 0:
            lost = self._noise(CMD_LOSS_U) < self.loss_p
            self.cmd_hist[0, lost] = self.cmd_hist[1, lost]
        substeps = self.cfg.physics_substeps
        if substeps == 1:
            return np.einsum("hn,hnc->nc", self.cmd_weights, self.cmd_hist)[None]
        middles = (np.arange(substeps) + 0.5) / substeps  # in guidance steps after this one's start
        back = np.ceil(self.cmd_delay_steps[None, :] - middles[:, None])  # steps back the newest arrived one was sent
        back = np.clip(back, 0, MAX_DELAY_STEPS).astype(np.intp)
        return self.cmd_hist[back, np.arange(self.n)[None, :]]

    def loop_delay_s(self) -> np.ndarray:
        """Per slot, the link's delay a guidance law sees: the observation's age plus the
        command's lateness (what the companion's TIMESYNC round trip measures)."""
        return self.obs_delay_s + self.cmd_delay_steps * self.cfg.dt_s

    def pad_seen(self) -> PadState:
        """The pad as the policy observes it (``pad_observation``)."""
        if self.cfg.pad_observation == "exact":
            return self.pad
        # a copy: the filter updates its estimate in place, a PadState handed out must not change
        acc = self.pad_acc_filter.acc.copy()
        if self.cfg.beacon_loss[1] == 0:
            return PadState(beacon_position(self.pad.pos_ned_m), self.pad_vel_seen, acc)
        # the last fix that arrived, predicted as ShipEstimator.state does
        age = self.fix_age_s[:, None]
        t_acc = np.minimum(age, ShipEstimator.ACCEL_HORIZON_S)
        vel = self.pad_vel_seen + acc * t_acc
        pos = self.fix_pos + self.pad_vel_seen * t_acc + 0.5 * acc * t_acc**2 + vel * (age - t_acc)
        return PadState(pos, vel, np.where(age > ShipEstimator.ACCEL_HORIZON_S, 0.0, acc))

    def _beacon_update(self) -> None:
        """One beacon fix per guidance step, estimated as ShipEstimator does; with
        ``beacon_loss``, the lost ones leave the last fix and the filter as they were."""
        vel = beacon_velocity(self.pad.vel_ned_m_s)
        if self.cfg.beacon_loss[1] == 0:
            self.pad_vel_seen = vel
            self.pad_acc_filter.update(vel, self.cfg.dt_s)
            return
        got = self._noise(BEACON_LOSS_U) >= self.beacon_p
        self.pad_acc_filter.update(vel, self.fix_age_s + self.cfg.dt_s, rows=got)
        self.pad_vel_seen = np.where(got[:, None], vel, self.pad_vel_seen)
        self.fix_pos[got] = beacon_position(self.pad.pos_ned_m[got])
        self.fix_age_s = np.where(got, 0.0, self.fix_age_s + self.cfg.dt_s)

    def step(self, action: np.ndarray) -> dict[str, np.ndarray]:
        """Advance every slot by one guidance step; returns the per-slot step result."""
        cfg = self.cfg
        accel_des = action_to_accel(np.reshape(action, (self.n, ACTION_DIM)))
        fly_horizontal(cfg.horizontal, self.obs, accel_des)  # on what the policy saw: the last observation
        if self.base is not None:  # the law on what the policy saw, as the companion's PpoGuidance flies it
            accel_des = add_base(accel_des, self.base.accel_on(self.seen(), *self.crest_now.T, cfg.dt_s))
        if self.sent is not None:
            self.sent[:, 1:] = self.sent[:, :-1]
            self.sent[:, 0] = accel_des
        commands = self._link_commands(accel_des) if cfg.link_randomised else accel_des[None]
        gust = self._gusts() if cfg.gust_m_s2[1] > 0 else None
        substeps = cfg.physics_substeps
        contact = np.zeros(self.n, dtype=bool)  # reached the deck before the step's end (substeps > 1)
        at_contact = np.zeros((4, self.n, 3))  # vehicle p, v and pad p, v there
        near = np.zeros(0, dtype=np.intp)  # the slots that can reach the deck within this step
        if substeps > 1:
            height = self.pad.pos_ned_m[:, D] - self.vehicle.pos_ned_m[:, D]
            near = np.flatnonzero(height <= cfg.landing_height_m + MAX_CLOSING_M_S * cfg.dt_s)
        pad_before = self.pad
        pad = self.pad = self.ship.advance(cfg.dt_s)
        gain = self.gain if cfg.model_gain_spread > 0 and gust is None else None  # with gusts, applied before them
        for i in range(substeps):
            u = commands[min(i, len(commands) - 1)]
            if cfg.model_lag_max_s > 0:
                self.command += self.lag_alpha[:, None] * (u - self.command)
                u = self.command
            if gust is not None:
                u = u * self.gain[:, None] + gust
            self.vehicle.step(u, input_gain=gain)
            if near.size and i < substeps - 1:
                pad_p, pad_v = _hermite(pad_before, pad, near, (i + 1) / substeps, cfg.dt_s)
                v_pos, v_vel = self.vehicle.pos_ned_m[near], self.vehicle.vel_ned_m_s[near]
                new = ~contact[near] & reached_deck(self.cfg, v_pos - pad_p)
                if new.any():
                    at = np.stack([v_pos, v_vel, pad_p, pad_v])[:, new]
                    at_contact[:, near[new]] = at
                    contact[near[new]] = True
        if self.heave_lags.size:
            self.heave_buf[1:] = self.heave_buf[:-1]
            self.heave_buf[0] = pad.pos_ned_m[:, D]
        if cfg.pad_observation == "beacon":
            self._beacon_update()
        self.t_s += cfg.dt_s
        self.steps += 1
        v_pos, v_vel, pad_pos, pad_vel = (
            self.vehicle.pos_ned_m,
            self.vehicle.vel_ned_m_s,
            pad.pos_ned_m,
            pad.vel_ned_m_s,
        )
        if contact.any():  # judged where it reached the deck
            v_pos, v_vel, pad_pos, pad_vel = (
                np.where(contact[:, None], c, x)
                for c, x in zip(at_contact, (v_pos, v_vel, pad_pos, pad_vel), strict=True)
            )
        rel_pos = v_pos - pad_pos
        rel_vel = v_vel - pad_vel
        dist = distances(rel_pos, rel_vel)
        height = -rel_pos[:, D]
        abs_n, abs_e = np.abs(rel_pos[:, N]), np.abs(rel_pos[:, E])
        over_deck = (abs_n <= cfg.deck_half_width_m) & (abs_e <= cfg.deck_half_width_m)
        touchdown = contact | reached_deck(self.cfg, rel_pos)
        d_xy = dist[POS_H]
        v_rel_z = np.abs(rel_vel[:, D])
        landed = touchdown & over_deck & (v_rel_z <= cfg.max_impact_m_s) & (d_xy <= cfg.max_offset_m)
        crashed = touchdown & ~landed
        area = cfg.area_half_width_m
        out = ~touchdown & ((abs_n > area) | (abs_e > area) | (height > cfg.max_height_m))
        terminated = touchdown | out
        timed_out = ~terminated & (self.steps >= cfg.max_steps)
        if self.layout.has("elapsed_s"):  # the time is in the state, so its limit ends the task (no bootstrap)
            terminated, truncated = terminated | timed_out, np.zeros_like(timed_out)
        else:
            truncated = timed_out
        reward = step_reward(
            cfg.reward,
            self.dist,
            dist,
            height,
            rel_vel,
            v_vel[:, D],
            pad_vel[:, D],
            touchdown,
            landed,
            crashed,
            out,
            timed_out,
            np.asarray(cfg.reward.k_vdz_ship)[self.ship.component] if cfg.reward.k_vdz_ship else None,
        )
        self.returns += reward
        self.dist = dist
        if cfg.link_randomised:
            self._push_seen()
        k = self.seen()
        crest = None
        if self.crest is not None:
            crest = self.crest_now = self.crest.update(-k.pad_pos_ned_m[:, D])
        build_observation(self.layout, *k, self.sent, self.t_s, out=self.obs, deck_crest=crest)
        return {
            "reward": reward,
            "terminated": terminated,
            "truncated": truncated,
            "touchdown": touchdown,
            "landed": landed,
            "out_of_bounds": out,
            "v_dz": np.abs(v_vel[:, D]),
            "v_rel_z": v_rel_z,
            "d_xy": d_xy,
            "offset_ne_m": rel_pos[:, :D],  # a view of this step's own array
        }

    def episode_infos(self, index: np.ndarray, result: dict[str, np.ndarray]) -> list[dict[str, Any]]:
        """End-of-episode infos of the slots ``index``: ``outcome``, the DESIGN.md metrics
        (NaN without a touchdown), ``offset_ne_m`` (the vehicle's N and E from the pad centre
        at touchdown, NaN without one) and SB3's ``episode`` (return, length, time)."""
        touched = result["touchdown"][index]
        outcome = np.where(
            touched,
            np.where(result["landed"][index], "landed", "crashed"),
            np.where(result["out_of_bounds"][index], "out_of_bounds", "timeout"),
        ).tolist()
        nan = np.where(touched, 0.0, np.nan)
        columns = {key: (result[key][index] + nan).tolist() for key in ("v_dz", "v_rel_z", "d_xy")}
        t = self.t_s[index]
        columns["ttc"] = (t + nan).tolist()
        offsets = (result["offset_ne_m"][index] + nan[:, None]).tolist()
        rows = zip(
            outcome,
            *columns.values(),
            self.returns[index].tolist(),
            self.steps[index].tolist(),
            t.tolist(),
            offsets,
            strict=True,
        )
        return [
            {
                "outcome": o,
                "v_dz": vdz,
                "v_rel_z": vrz,
                "d_xy": dxy,
                "ttc": ttc,
                "offset_ne_m": off,
                "episode": {"r": r, "l": n, "t": tt},
            }
            for o, vdz, vrz, dxy, ttc, r, n, tt, off in rows
        ]


def _hermite(a: PadState, b: PadState, index: np.ndarray, f: float, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The pad's position and velocity of slots ``index`` a fraction ``f`` of a step from
    state ``a`` to ``b``: the cubic through both positions and velocities (the ship
    models' closed forms are dear at arbitrary times, the random walk's above all)."""
    p0, v0, p1, v1 = a.pos_ned_m[index], a.vel_ned_m_s[index] * dt_s, b.pos_ned_m[index], b.vel_ned_m_s[index] * dt_s
    f2, f3 = f * f, f * f * f
    pos = (2 * f3 - 3 * f2 + 1) * p0 + (f3 - 2 * f2 + f) * v0 + (3 * f2 - 2 * f3) * p1 + (f3 - f2) * v1
    vel = ((6 * f2 - 6 * f) * p0 + (3 * f2 - 4 * f + 1) * v0 + (6 * f - 6 * f2) * p1 + (3 * f2 - 2 * f) * v1) / dt_s
    return pos, vel


def _uniform(bounds: tuple[float, float], u: np.ndarray) -> np.ndarray:
    lo, hi = bounds
    return lo + (hi - lo) * u


def _delay_weights(delay_steps: np.ndarray) -> np.ndarray:
    """Weights ``(MAX_DELAY_STEPS + 1, n)`` over a newest-first history that give its
    value ``delay_steps`` steps back, linearly interpolated."""
    delay = np.clip(delay_steps, 0.0, MAX_DELAY_STEPS)
    k = np.minimum(np.floor(delay).astype(np.intp), MAX_DELAY_STEPS - 1)
    f = delay - k
    w = np.zeros((MAX_DELAY_STEPS + 1, delay.size))
    cols = np.arange(delay.size)
    w[k, cols] = 1.0 - f
    w[k + 1, cols] += f
    return w


def _spaces(cfg: EnvConfig) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    bounds = get_layout(cfg.observation).bounds.astype(np.float32)
    obs = gym.spaces.Box(-bounds, bounds, dtype=np.float32)
    act = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), dtype=np.float32)
    return obs, act


class VSQPShipLandingEnv(gym.Env):
    """The single gymnasium environment (the module docstring is its specification)."""

    metadata = {"render_modes": []}

    def __init__(self, config: EnvConfig | dict[str, Any] | None = None, render_mode: str | None = None, **kw: Any):
        self.cfg = env_config(config, **kw)
        self.observation_space, self.action_space = _spaces(self.cfg)
        self.render_mode = render_mode
        self.core = LandingCore(1, self.cfg)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.core.rngs[0] = self.np_random
        self.core.reset_envs(np.array([0]))
        return self.core.obs[0].copy(), {}

    def step(self, action):
        result = self.core.step(np.asarray(action, dtype=np.float32)[None])
        terminated = bool(result["terminated"][0])
        truncated = bool(result["truncated"][0])
        info = self.core.episode_infos(np.array([0]), result)[0] if terminated or truncated else {}
        return self.core.obs[0].copy(), float(result["reward"][0]), terminated, truncated, info


class VSQPShipLandingVecEnv(VecEnv):
    """N landing episodes in one numpy step with auto-reset (SB3 VecEnv semantics).

    Slot ``i`` seeded with ``seed + i`` (``seed()``, as SB3 seeds its VecEnvs) follows
    the same trajectory as ``VSQPShipLandingEnv`` reset with ``seed + i``.
    """

    def __init__(self, n_envs: int, config: EnvConfig | dict[str, Any] | None = None, **kw: Any):
        self.cfg = env_config(config, **kw)
        self.core = LandingCore(n_envs, self.cfg)
        self.render_mode = None
        obs_space, act_space = _spaces(self.cfg)
        super().__init__(n_envs, obs_space, act_space)
        self._actions: np.ndarray | None = None

    def reset(self):
        if any(s is not None for s in self._seeds):
            self.core.seed(self._seeds)
        self._reset_seeds()
        self._reset_options()
        self.core.reset_envs(np.arange(self.num_envs))
        return self.core.obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        result = self.core.step(self._actions)
        terminated, truncated = result["terminated"], result["truncated"]
        done = terminated | truncated
        # Episodes still running share one read-only empty info (SB3 only reads them).
        infos: list[Any] = [_NO_INFO] * self.num_envs
        finished = np.flatnonzero(done)
        if finished.size:
            final_obs = self.core.obs[finished]
            ended = self.core.episode_infos(finished, result)
            for i, info, obs, trunc in zip(
                finished.tolist(), ended, final_obs, truncated[finished].tolist(), strict=True
            ):
                info["terminal_observation"] = obs
                info["TimeLimit.truncated"] = trunc
                infos[i] = info
            self.core.reset_envs(finished)
        return self.core.obs.copy(), result["reward"].astype(np.float32), done, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        raise NotImplementedError("the batched env has no per-env methods")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def _get_indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)


def make_vec_env(n_envs: int, **config: Any) -> VSQPShipLandingVecEnv:
    """The batched training env: ``make_vec_env(1024, ship="paper-train", reward={...})``."""
    return VSQPShipLandingVecEnv(n_envs, env_config(config))
