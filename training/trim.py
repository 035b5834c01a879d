"""A policy file's horizontal trim: where its network settles over the pad, measured and
moved onto the pad centre.

A trained network can hold the vehicle a few centimetres off the centre. The shipped file
touches down 4-5 cm south and 2-6 cm east of it on every ship it trained on (its actor's
N and E outputs cancel there, not at zero), a mean ``d_xy`` of 0.067-0.075 m where the
target is 0.05. Its file now carries a trim (``companion.policy``, ``trim_rel_pos_m``): the
network is shown the relative position plus the offset it settles at, so it settles on
the centre and sees there what it saw at its own equilibrium in training.

The offset is the median touchdown position relative to the pad (N, E) over the ships the
file trained on (its config's ``env.ship``), on episodes of their own seeds
(:data:`TRIM_SEED`: neither the Table 2 episodes, seed 0, nor the validation ones, 10000),
flown without faults as ``vsqp-eval`` flies them, with the file's trim set to zero.

    python -m training.trim --policy runs/NAME/policy.npz [--out FILE] [--episodes 200]

``vsqp-train`` trims its export when ``run.trim_episodes`` is above zero.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from companion.guidance import PpoGuidance
from companion.policy import NO_TRIM, Policy, PolicyFileError, load_policy, save_policy

TRIM_SEED = 500_000
DEFAULT_SHIPS = ("paper-train",)


@dataclass(frozen=True)
class ShipOffsets:
    """One ship's touchdowns: the median offset (m, N E) and the mean ``d_xy`` (m)."""

    ship: str
    touchdowns: int
    median_ne_m: tuple[float, float]
    mean_d_xy_m: float


def training_ships(policy: Policy) -> tuple[str, ...]:
    """The ships in the file's training config (``env.ship``), else :data:`DEFAULT_SHIPS`."""
    try:
        ship = json.loads(policy.config_json).get("env", {}).get("ship")
    except (json.JSONDecodeError, AttributeError):
        ship = None
    if isinstance(ship, str):
        return (ship,)
    if isinstance(ship, list) and ship and all(isinstance(s, str) for s in ship):
        return tuple(ship)
    return DEFAULT_SHIPS


def touchdown_offsets(policy: Policy, ship: str, episodes: int, seed: int) -> np.ndarray:
    """``(k, 2)``: the vehicle's N and E from the pad centre at each of the ``k`` touchdowns
    of ``episodes`` episodes of ``ship`` flown by ``policy`` (its trim as it is)."""
    from training.evaluate import run_episodes, scenario_config

    infos, _ = run_episodes(lambda n: PpoGuidance(policy, n), scenario_config(ship), episodes, seed)
    offsets = np.array([info["offset_ne_m"] for info in infos], dtype=np.float64).reshape(-1, 2)
    return offsets[np.all(np.isfinite(offsets), axis=1)]


def ship_rows(policy: Policy, ships: Sequence[str], episodes: int, seed: int) -> tuple[list[ShipOffsets], np.ndarray]:
    """Each ship's offsets as :class:`ShipOffsets`, and all of them pooled ``(k, 2)``."""
    rows, pooled = [], []
    for ship in ships:
        off = touchdown_offsets(policy, ship, episodes, seed)
        pooled.append(off)
        median = tuple(np.median(off, axis=0).tolist()) if len(off) else (float("nan"),) * 2
        d_xy = float(np.mean(np.hypot(off[:, 0], off[:, 1]))) if len(off) else float("nan")
        rows.append(ShipOffsets(ship, len(off), median, d_xy))
    return rows, np.concatenate(pooled) if pooled else np.zeros((0, 2))


def measure_trim(
    policy: Policy, episodes: int = 200, seed: int = TRIM_SEED, ships: Sequence[str] | None = None
) -> tuple[tuple[float, float], list[ShipOffsets]]:
    """The trim for ``policy`` (its own trim ignored) and the per-ship rows it came from.
    A ValueError where no episode touched down, or where the network does not fly N and E
    (a ``pd-v1`` file)."""
    if policy.horizontal != "policy":
        raise ValueError(f"{policy.path}: its N and E are flown by {policy.horizontal}: nothing to trim")
    if policy.base != "none":
        raise ValueError(f"{policy.path}: its base law {policy.base} centres N and E on the pad itself: not trimmed")
    untrimmed = replace(policy, trim_rel_pos_m=NO_TRIM)
    rows, pooled = ship_rows(untrimmed, ships or training_ships(policy), episodes, seed)
    if not len(pooled):
        raise ValueError(f"{policy.path}: no touchdown in {episodes} episodes of each ship: nothing to trim on")
    trim = np.median(pooled, axis=0)
    return (float(trim[0]), float(trim[1])), rows


def _print_rows(title: str, rows: Sequence[ShipOffsets]) -> None:
    print(title)
    for r in rows:
        n, e = r.median_ne_m
        where = f"median N {n:+.4f} E {e:+.4f} m"
        print(f"  {r.ship:<14} {r.touchdowns:4d} touchdowns  {where}  mean d_xy {r.mean_d_xy_m:.4f} m")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.trim", description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", required=True, type=Path, help="the policy file to trim")
    ap.add_argument("--out", type=Path, help="where to write the trimmed file (default: over --policy)")
    ap.add_argument("--episodes", type=int, default=200, help="episodes per training ship (default 200)")
    ap.add_argument("--seed", type=int, default=TRIM_SEED, help=f"first episode seed (default {TRIM_SEED})")
    ap.add_argument("--ships", nargs="+", help="ships to measure on (default: the file's training ships)")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be at least 1")
    try:
        policy = load_policy(args.policy)
        trim, rows = measure_trim(policy, args.episodes, args.seed, args.ships)
    except (PolicyFileError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    _print_rows(f"{args.policy}, untrimmed:", rows)
    trimmed = replace(policy, trim_rel_pos_m=trim)
    after, _ = ship_rows(trimmed, [r.ship for r in rows], args.episodes, args.seed)
    _print_rows(f"trimmed by N {trim[0]:+.4f} E {trim[1]:+.4f} m:", after)
    out = save_policy(args.out or args.policy, trimmed)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
