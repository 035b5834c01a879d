"""Grid-search the PID baselines' gains on the *training* ship distribution (never the
measured records): 200 episodes per candidate on ``paper-train`` plus sea states 2-5,
ranked by success rate, then mean ``v_rel_z``, then mean ``v_dz``.

    python -m tools.tune_baselines [--episodes 200] [--seed 4242]
"""

from __future__ import annotations

import argparse
import itertools
import sys

from companion.guidance import PidAbs, PidRel
from training.evaluate import run_episodes, scenario_config, summarise

SCENARIOS = ("paper-train", "seastate:2", "seastate:3", "seastate:4", "seastate:5")
# Judged at contact (vsqp-eval's default). The grid of 2026-12-13 (descent gains 0.2-0.4,
# kp 1-3) chose gains at its edge for both laws; this one goes past them.
GRIDS = {
    PidRel: {
        "descent_gain_1_s": (0.1, 0.15, 0.2, 0.3),
        "descent_max_m_s": (1.0, 1.5),
        "kp_vz_1_s": (2.0, 3.0, 4.0, 5.0),
        "ki_vz_1_s2": (0.0, 0.5),
    },
    PidAbs: {
        "descent_gain_1_s": (0.1, 0.15, 0.2, 0.3),
        "descent_max_m_s": (1.0, 1.5),
        "kp_vel_1_s": (2.0, 3.0, 4.0, 5.0),
        "ki_vel_1_s2": (0.0, 0.5),
    },
}


def score(law_cls, gains: dict, episodes: int, seed: int) -> tuple[float, float, float]:
    succ, vrel, vdz = [], [], []
    for sc in SCENARIOS:
        infos, _ = run_episodes(lambda n: law_cls(n, **gains), scenario_config(sc), episodes, seed)
        s = summarise(infos)
        succ.append(s["success_rate"])
        vrel.append(s["v_rel_z"]["mean"] or 9.0)
        vdz.append(s["v_dz"]["mean"] or 9.0)
    return sum(succ) / len(succ), sum(vrel) / len(vrel), sum(vdz) / len(vdz)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=4242)
    args = p.parse_args(argv)
    for law_cls, grid in GRIDS.items():
        rows = []
        for values in itertools.product(*grid.values()):
            gains = dict(zip(grid, values, strict=True))
            rows.append((score(law_cls, gains, args.episodes, args.seed), gains))
        rows.sort(key=lambda r: (-r[0][0], r[0][1], r[0][2]))
        print(f"{law_cls.__name__}: best of {len(rows)} (success, mean v_rel_z, mean v_dz over {SCENARIOS})")
        for (succ, vrel, vdz), gains in rows[:5]:
            print(f"  success {succ:.3f}  v_rel_z {vrel:.3f}  v_dz {vdz:.3f}  {gains}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
