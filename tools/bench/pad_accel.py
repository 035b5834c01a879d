"""Pad acceleration estimators on beacon velocities: RMS error against the model's exact value.

The beacon gives the pad velocity in whole cm/s at 10 Hz (on the paper's model it carries
the random walk's velocity noise). Both estimators run on the same velocities of the
same episodes, side by side:

- ``difference``: what the companion did before: successive differences, low-passed by
  0.5 (the first difference taken as is). Kept here only as the baseline.
- ``filter``: :class:`companion.estimator.PadAccelFilter` (what the env and the companion
  run now).

Printed per scenario: the signal's RMS, each estimator's RMS error (vertical axis, after
the first 3 s), and the ratio baseline / filter.

    python tools/bench/pad_accel.py [--episodes 200] [--seconds 40] [--scenarios paper,seastate:3,seastate:5]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402

from companion.estimator import PadAccelFilter  # noqa: E402
from sitl.ship import make_ship  # noqa: E402

DT_S = 0.1
SKIP_S = 3.0


def beacon_series(scenario: str, episodes: int, seconds: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Quantised vertical-and-horizontal velocities ``(T, n, 3)`` and exact accelerations."""
    ship = make_ship(scenario, episodes, seconds + 5.0)
    rng = np.random.default_rng(seed)
    pad = ship.reset(np.arange(episodes), rng.random((episodes, ship.n_uniforms)))
    vel, acc = [np.round(pad.vel_ned_m_s * 100) / 100], [pad.acc_ned_m_s2]
    for _ in range(int(round(seconds / DT_S))):
        pad = ship.advance(DT_S)
        vel.append(np.round(pad.vel_ned_m_s * 100) / 100)
        acc.append(pad.acc_ned_m_s2)
    return np.array(vel), np.array(acc)


def differenced(vel: np.ndarray) -> np.ndarray:
    out = np.zeros_like(vel)
    for k in range(1, len(vel)):
        raw = (vel[k] - vel[k - 1]) / DT_S
        out[k] = raw if k == 1 else 0.5 * out[k - 1] + 0.5 * raw
    return out


def filtered(vel: np.ndarray) -> np.ndarray:
    f = PadAccelFilter(vel.shape[1:])
    f.reset(slice(None), vel[0])
    out = np.zeros_like(vel)
    for k in range(1, len(vel)):
        out[k] = f.update(vel[k], DT_S)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seconds", type=float, default=40.0)
    p.add_argument("--scenarios", default="paper,seastate:3,seastate:5")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    skip = int(round(SKIP_S / DT_S))
    print(f"{'scenario':<28} {'signal rms':>10} {'difference':>10} {'filter':>8} {'ratio':>6}   (m/s^2, vertical)")
    for scenario in args.scenarios.split(","):
        vel, acc = beacon_series(scenario, args.episodes, args.seconds, args.seed)
        truth = acc[skip:, :, 2]
        base, new = (float(np.sqrt(np.mean((e[skip:, :, 2] - truth) ** 2))) for e in (differenced(vel), filtered(vel)))
        signal = float(np.sqrt(np.mean(truth**2)))
        print(f"{scenario:<28} {signal:>10.3f} {base:>10.3f} {new:>8.3f} {base / new:>5.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
