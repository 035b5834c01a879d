"""`make demo-offline`: fly the shipped policy and the baseline guidance laws in the landing
environment on the paper's test case and on a measured record, the same episodes for
each, and print the metrics (no SITL, no MAVLink).

    python -m training.demo [--episodes 100] [--seed 0] [--record runs/ship/usv.csv]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from training.evaluate import format_summary, run_episodes, scenario_config, summarise


def run(episodes: int, seed: int, record: Path | None) -> list[dict]:
    scenarios = ["paper"] + ([f"csv:{record}"] if record is not None and record.exists() else [])
    summaries = []
    for scenario in scenarios:
        for guidance in ("ppo", "pid-rel", "pid-abs"):
            t0 = time.perf_counter()
            infos, _ = run_episodes(guidance, scenario_config(scenario), episodes, seed)
            summary = summarise(infos, guidance=guidance, scenario=scenario, seed=seed)
            print(format_summary(summary))
            print(f"  ({time.perf_counter() - t0:.2f} s)\n")
            summaries.append(summary)
    return summaries


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="the shipped policy's and the baselines' landings in the VSQP env")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--record",
        type=Path,
        default=Path("runs/ship/usv.csv"),
        help="recorded-motion CSV to fly on as well (skipped if absent)",
    )
    args = parser.parse_args(argv)
    run(args.episodes, args.seed, args.record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
