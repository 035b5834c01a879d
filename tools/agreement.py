"""SITL loop against the offline evaluation on the same ship record.

Runs ``--episodes`` landings of ``vsqp-companion`` (in this process) against
``sitl/vsqp_sitl.py --ship csv:RECORD --seed i`` (6th-order model, MAVLink over loopback,
at ``--speedup``), and ``vsqp-eval`` (4th-order model, no transport) on the same
record with the same number of episodes, and prints both summaries and the gap in mean
``v_rel_z`` (target: within 0.05 m/s).

    python -m tools.agreement [--record runs/ship/usv.csv] [--episodes 50] [--guidance ppo]
        [--speedup 1] [--json docs/agreement.json]

Real time by default: a faster SITL stretches every wall-clock delay of the loop
(docs/reliability.md); at ``--speedup 50`` a 2-core machine lands 14 of 20 (docs/results.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from companion.app import CompanionConfig
from companion.cli import run as fly
from companion.guidance import guidance_policy
from tools.demo import free_port, start_sitl
from training.evaluate import run_episodes, scenario_config, summarise
from vsqp_common.files import write_json_atomic

REPO = Path(__file__).resolve().parents[1]


def sitl_episode(record: Path, seed: int, guidance: str, speedup: float, extra: tuple[str, ...] = ()) -> dict:
    port = free_port()
    sitl = start_sitl(
        port, "--ship", f"csv:{record}", "--seed", str(seed), "--speedup", str(speedup), *extra, quiet=True
    )
    try:
        return fly(
            CompanionConfig(guidance=guidance),
            f"udp:127.0.0.1:{port}",
            None,
            None,
            None,
            None,
            wall_timeout_s=120,
            quiet=True,
        )
    finally:
        sitl.terminate()
        sitl.wait(timeout=10)


def policy_digest(guidance: str) -> str | None:
    """The identity (``Policy.identity``: config digest, trim and descent law) of the policy file a
    ``ppo`` guidance flies (None for the baselines): which policy a saved agreement was
    measured on."""
    policy = guidance_policy(guidance)
    return None if policy is None else policy.identity


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--record", type=Path, default=REPO / "runs" / "ship" / "usv.csv")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--guidance", default="ppo")
    p.add_argument("--speedup", type=float, default=1.0)
    p.add_argument("--json", type=Path)
    p.add_argument("--model", type=int, choices=(4, 6), default=6, help="the SITL's vehicle model order")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    loop = []
    for i in range(args.episodes):
        s = sitl_episode(args.record, i, args.guidance, args.speedup, ("--model", str(args.model)))
        loop.append(s)
        print(f"SITL episode {i:3d}: {s['outcome']:<9} v_rel_z {s['v_rel_z']}  v_dz {s['v_dz']}", flush=True)
    infos = [
        {
            "outcome": s["outcome"],
            **{k: (s[k] if s[k] is not None else float("nan")) for k in ("v_dz", "v_rel_z", "d_xy", "ttc")},
        }
        for s in loop
    ]
    sitl_summary = summarise(infos, guidance=args.guidance, scenario=f"csv:{args.record} (SITL loop)")
    offline, _ = run_episodes(args.guidance, scenario_config(f"csv:{args.record}"), args.episodes, 0)
    eval_summary = summarise(
        offline, guidance=args.guidance, scenario=f"csv:{args.record} (vsqp-eval)", judge="contact"
    )
    gap = None
    if sitl_summary["v_rel_z"]["mean"] is not None and eval_summary["v_rel_z"]["mean"] is not None:
        gap = sitl_summary["v_rel_z"]["mean"] - eval_summary["v_rel_z"]["mean"]
    for name, s in (("SITL loop", sitl_summary), ("vsqp-eval", eval_summary)):
        print(
            f"{name:<10} success {100 * s['success_rate']:5.1f} %  mean v_rel_z {s['v_rel_z']['mean']}  "
            f"mean v_dz {s['v_dz']['mean']}  mean ttc {s['ttc']['mean']}"
        )
    print(f"gap in mean v_rel_z (SITL - eval): {gap}  ({time.perf_counter() - t0:.0f} s)")
    if args.json:
        write_json_atomic(
            args.json,
            {
                "sitl": sitl_summary,
                "eval": eval_summary,
                "gap_v_rel_z": gap,
                "speedup": args.speedup,
                "policy_digest": policy_digest(args.guidance),
            },
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
