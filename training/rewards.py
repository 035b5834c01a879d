"""Rewards of the paper (Eq. 13-16, Table 1, Eq. 20), as pure functions of one step.

All terms act on the vehicle-minus-pad state before (``old``) and after (``new``) a
step, batched over episodes. Vertical means the down component, horizontal the norm of
north/east. ``h`` is the height above the pad after the step, ``h_t`` the paper's
scaling height.

=========  ==========================================================================
term       definition
=========  ==========================================================================
R_p        k1 (|p_old_v| - |p_new_v|) + k2 (||p_old_h|| - ||p_new_h||)          (Eq. 13)
R_v        [k1 (|v_old_v| - |v_new_v|) + k2 (||v_old_h|| - ||v_new_h||)] (h_t + h) / h_t
                                                                                (Eq. 14)
R_c1       k3 |v_rel_v|^2 + k4 ||v_rel_h||^2 at touchdown                       (Eq. 15)
R_c2       k5 |v_d,z|^2 + k6 |v_p,z|^2 at touchdown (vehicle and pad vertical)  (Eq. 16)
=========  ==========================================================================

Combinations (Table 1): R1 = R_p, R2 = R_p + R_c1, R3 = R_p + R_c2, R4 = R_p + R_v + R_c1,
R5 = R_p + R_v + R_c2; R_final (Eq. 20) = R5 with k1 = 1, k2 = 2, k5 = k6 = 25.

Two readings of the paper made explicit:
- The collision terms are *penalties* (subtracted). Eq. 20 prints them with a plus
  sign, which would reward hard impacts; the text calls them penalties.
- Eq. 13's text says k1 = 2, k2 = 1, but Eq. 20 weights the vertical terms 1 and the
  horizontal ones 2. The defaults follow Eq. 20; both are config.

Extensions beyond the paper, all zero by default (so the paper's rewards are exact):
``landing_bonus`` on a successful landing, ``crash_penalty`` on a crash,
``out_of_bounds_penalty``, ``timeout_penalty`` when the step limit ends an episode,
``time_penalty`` per step, and linear touchdown penalties ``k_vdz_lin |v_dz|``,
``k_vrel_lin |v_rel_z|`` and ``k_dxy_lin d_xy``: unlike the quadratic R_c terms they keep
a gradient near zero speed without making a hard landing so costly that not landing
at all looks better (the hover trap). ``soft_bonus`` rewards a landing at near-zero
vertical speed; ``near_deck_k`` is a dense penalty on the vehicle's vertical speed
that grows near the deck (slow down close to it, move freely far from it). FINDINGS.md explains why the
paper's reward alone falls into a hover trap.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

TERMS = ("R_p", "R_v", "R_c1", "R_c2")
COMBINATIONS: dict[str, tuple[str, ...]] = {
    "R1": ("R_p",),
    "R2": ("R_p", "R_c1"),
    "R3": ("R_p", "R_c2"),
    "R4": ("R_p", "R_v", "R_c1"),
    "R5": ("R_p", "R_v", "R_c2"),
    "R_final": ("R_p", "R_v", "R_c2"),
}
D = 2  # down axis
H = slice(0, 2)  # north, east


@dataclass(frozen=True)
class RewardConfig:
    """Reward choice and coefficients. ``combination`` names a row of Table 1 or R_final."""

    combination: str = "R_final"
    k1: float = 1.0  # vertical weight of R_p and R_v
    k2: float = 2.0  # horizontal weight of R_p and R_v
    k3: float = 1.0  # R_c1, vertical relative velocity
    k4: float = 1.0  # R_c1, horizontal relative velocity
    k5: float = 25.0  # R_c2, vehicle vertical velocity
    k6: float = 25.0  # R_c2, pad vertical velocity
    h_t_m: float = 10.0  # R_v height scale
    landing_bonus: float = 0.0
    crash_penalty: float = 0.0
    out_of_bounds_penalty: float = 0.0
    timeout_penalty: float = 0.0
    time_penalty: float = 0.0
    k_vdz_lin: float = 0.0  # touchdown: linear penalty on |v_dz| (vehicle vertical speed)
    k_vdz_ship: tuple[float, ...] = ()
    """Touchdown: a linear penalty on |v_dz| added to ``k_vdz_lin``, one per ship of the env's
    ``ship`` list in its order (empty: none). Lets the v_dz cost differ by deck, e.g. high on
    the regular paper decks, where a hover under the crest can be soft, and low on seas."""
    k_vrel_lin: float = 0.0  # touchdown: linear penalty on |v_rel_z| (impact speed)
    k_dxy_lin: float = 0.0  # touchdown: linear penalty on the offset from the pad centre
    soft_bonus: float = 0.0  # touchdown: extra bonus soft_bonus * exp(-(v_dz / soft_scale)^2) if landed
    soft_scale_m_s: float = 0.1
    near_deck_k: float = 0.0  # every step: -near_deck_k |v_d,z| exp(-h / near_deck_height_m)
    near_deck_height_m: float = 1.0
    near_deck_rel_k: float = 0.0  # every step: -near_deck_rel_k |v_rel_z| exp(-h / near_deck_height_m)
    high_time_penalty: float = 0.0  # every step the vehicle is over high_height_m above the pad: -this
    high_height_m: float = 2.0  # (the time of the descent alone, not of the approach to the deck)

    def __post_init__(self) -> None:
        if self.combination not in COMBINATIONS:
            raise ValueError(f"unknown reward combination {self.combination!r}; known: {', '.join(COMBINATIONS)}")
        if not self.h_t_m > 0:
            raise ValueError(f"h_t_m must be positive, got {self.h_t_m}")
        if not all(np.isfinite(k) and k >= 0 for k in self.k_vdz_ship):
            raise ValueError(f"k_vdz_ship must be finite and non-negative, got {list(self.k_vdz_ship)}")

    @property
    def terms(self) -> tuple[str, ...]:
        return COMBINATIONS[self.combination]


def paper_reward(combination: str, **overrides: float) -> RewardConfig:
    """The paper's configuration of a combination: R1-R5 with k = 1 for the collision
    terms (section 6: "previously given a value of 1"), R_final as Eq. 20."""
    base = RewardConfig(combination=combination)
    if combination != "R_final":
        base = replace(base, k3=1.0, k4=1.0, k5=1.0, k6=1.0)
    return replace(base, **overrides)


# Rows of the distance block of :func:`distances`.
POS_V, POS_H, VEL_V, VEL_H = range(4)


def distances(rel_pos: np.ndarray, rel_vel: np.ndarray) -> np.ndarray:
    """``(4, N)``: |p_v|, ||p_h||, |v_v|, ||v_h|| of vehicle-minus-pad position and
    velocity ``(N, 3)``. The env computes it once per step and keeps it for the next."""
    out = np.empty((4, rel_pos.shape[0]))
    np.abs(rel_pos[:, D], out=out[POS_V])
    np.abs(rel_vel[:, D], out=out[VEL_V])
    np.sqrt(rel_pos[:, 0] ** 2 + rel_pos[:, 1] ** 2, out=out[POS_H])
    np.sqrt(rel_vel[:, 0] ** 2 + rel_vel[:, 1] ** 2, out=out[VEL_H])
    return out


def r_p(cfg: RewardConfig, old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """Eq. 13, position tracking, ``(N,)``, from :func:`distances` before and after."""
    return cfg.k1 * (old[POS_V] - new[POS_V]) + cfg.k2 * (old[POS_H] - new[POS_H])


def r_v(cfg: RewardConfig, old: np.ndarray, new: np.ndarray, height_m: np.ndarray) -> np.ndarray:
    """Eq. 14, velocity tracking scaled by (h_t + h) / h_t, ``(N,)``."""
    change = cfg.k1 * (old[VEL_V] - new[VEL_V]) + cfg.k2 * (old[VEL_H] - new[VEL_H])
    return change * (1.0 + np.maximum(height_m, 0.0) / cfg.h_t_m)


def r_c1(cfg: RewardConfig, rel_vel: np.ndarray) -> np.ndarray:
    """Eq. 15, relative-velocity collision penalty (positive number, subtracted)."""
    return cfg.k3 * rel_vel[:, D] ** 2 + cfg.k4 * np.sum(rel_vel[:, H] ** 2, axis=1)


def r_c2(cfg: RewardConfig, vehicle_vel_d: np.ndarray, pad_vel_d: np.ndarray) -> np.ndarray:
    """Eq. 16, absolute-velocity collision penalty (positive number, subtracted)."""
    return cfg.k5 * vehicle_vel_d**2 + cfg.k6 * pad_vel_d**2


def step_reward(
    cfg: RewardConfig,
    old_dist: np.ndarray,
    new_dist: np.ndarray,
    height_m: np.ndarray,
    rel_vel: np.ndarray,
    vehicle_vel_d: np.ndarray,
    pad_vel_d: np.ndarray,
    touchdown: np.ndarray,
    landed: np.ndarray,
    crashed: np.ndarray,
    out_of_bounds: np.ndarray,
    timed_out: np.ndarray | None = None,
    k_vdz_slot: np.ndarray | None = None,
) -> np.ndarray:
    """The reward of one step for every episode, ``(N,)``.

    ``old_dist`` and ``new_dist`` are :func:`distances` before and after the step,
    ``rel_vel`` the relative velocity after it. ``touchdown`` marks episodes that
    reached the deck (or water) this step; ``landed`` and ``crashed`` split them by the
    damage limits; ``out_of_bounds`` those that left the area; ``timed_out`` those
    whose step limit ran out; ``k_vdz_slot`` each episode's ``k_vdz_ship`` entry (its ship's).
    """
    terms = cfg.terms
    reward = r_p(cfg, old_dist, new_dist)
    if cfg.near_deck_k or cfg.near_deck_rel_k:
        near = np.exp(-np.maximum(height_m, 0.0) / cfg.near_deck_height_m)
        reward -= (cfg.near_deck_k * np.abs(vehicle_vel_d) + cfg.near_deck_rel_k * new_dist[VEL_V]) * near
    if "R_v" in terms:
        reward += r_v(cfg, old_dist, new_dist, height_m)
    hit = np.flatnonzero(touchdown)
    if hit.size:
        if "R_c1" in terms:
            reward[hit] -= r_c1(cfg, rel_vel[hit])
        if "R_c2" in terms:
            reward[hit] -= r_c2(cfg, vehicle_vel_d[hit], pad_vel_d[hit])
        if cfg.k_vdz_lin:
            reward[hit] -= cfg.k_vdz_lin * np.abs(vehicle_vel_d[hit])
        if k_vdz_slot is not None:
            reward[hit] -= k_vdz_slot[hit] * np.abs(vehicle_vel_d[hit])
        if cfg.k_vrel_lin:
            reward[hit] -= cfg.k_vrel_lin * np.abs(rel_vel[hit, D])
        if cfg.k_dxy_lin:
            reward[hit] -= cfg.k_dxy_lin * new_dist[POS_H, hit]
        if cfg.soft_bonus:
            soft = cfg.soft_bonus * np.exp(-((vehicle_vel_d[hit] / cfg.soft_scale_m_s) ** 2))
            reward[hit] += soft * landed[hit]
    if cfg.landing_bonus:
        reward += cfg.landing_bonus * landed
    if cfg.crash_penalty:
        reward -= cfg.crash_penalty * crashed
    if cfg.out_of_bounds_penalty:
        reward -= cfg.out_of_bounds_penalty * out_of_bounds
    if cfg.timeout_penalty and timed_out is not None:
        reward -= cfg.timeout_penalty * timed_out
    if cfg.time_penalty:
        reward -= cfg.time_penalty
    if cfg.high_time_penalty:
        reward -= cfg.high_time_penalty * (height_m > cfg.high_height_m)
    return reward
