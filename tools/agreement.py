"""SITL loop against the offline evaluation on the same ship record.

Runs ``--episodes`` landings of ``vsqp-companion`` (in this process) against
``sitl/vsqp_sitl.py --ship csv:RECORD --seed i`` (6th-order model, MAVLink over loopback,
at ``--speedup``), and ``vsqp-eval`` (4th-order model, no transport) on the same
record with the same number of episodes, and prints the summaries and the gap in mean
``v_rel_z`` (target: within 0.05 m/s).

Each SITL landing is judged by the SITL's ground truth, two ways:

- ``sitl``: as ``vsqp-eval`` judges an episode, at the first instant the vehicle is over
  the deck and at most the env's ``landing_height_m`` (0.1 m, the paper's landing
  condition) above the pad, from the SITL's ``--truth-log`` (every physics step); ``ttc``
  from the companion's first guidance step. The gap is this one's.
- ``sitl_contact``: at the physical contact, from its ``--report-json``. Below 0.1 m the
  policy flies where training never took it: on the USV record it took 2.5 s more and
  touched down at half the speed (docs/results.md, "SITL loop against the offline
  evaluation").

The companion's own estimate of the impact (its summary's) is kept as
``companion_v_rel_z_mean``: it is what a flight without a SITL would have.

    python -m tools.agreement [--record runs/ship/usv.csv] [--episodes 50] [--guidance ppo]
        [--speedup 1] [--json docs/agreement.json]

Real time by default: a faster SITL stretches every wall-clock delay of the loop
(docs/reliability.md); at ``--speedup 50`` a 2-core machine lands 14 of 20 (docs/results.md).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from companion.app import CompanionConfig
from companion.cli import run as fly
from companion.guidance import guidance_policy
from tools.demo import free_port, start_sitl
from tools.loop_check import LoopCheckError, read_rows
from training.env import EnvConfig, reached_deck
from training.evaluate import run_episodes, scenario_config, summarise
from vsqp_common.files import write_json_atomic

REPO = Path(__file__).resolve().parents[1]
ENV = EnvConfig()  # the gym's landing test: its height, impact and offset limits, the deck's size
NAN = float("nan")
NO_TOUCHDOWN = {"v_dz": NAN, "v_rel_z": NAN, "d_xy": NAN, "ttc": NAN}
TRUTH_COLUMNS = ("t_s", *(f"{q}_{a}" for q in ("pos", "vel", "pad_pos", "pad_vel") for a in ("n", "e", "d")))


def sitl_episode(record: Path, seed: int, guidance: str, speedup: float, extra: tuple[str, ...] = ()) -> dict:
    """One landing: the companion's summary, with ``contact`` and ``landing_height`` (its
    truth at the physical contact and at the env's landing height: :func:`at_contact`,
    :func:`at_landing_height`)."""
    port = free_port()
    with tempfile.TemporaryDirectory(prefix="vsqp-agree-") as tmp:
        tmp = Path(tmp)
        report, truth_log, trace = tmp / "sitl.json", tmp / "truth.csv", tmp / "guidance.csv"
        args = ("--ship", f"csv:{record}", "--seed", str(seed), "--speedup", str(speedup))
        sitl = start_sitl(port, *args, "--report-json", str(report), "--truth-log", str(truth_log), *extra, quiet=True)
        try:
            cfg = CompanionConfig(guidance=guidance)
            summary = fly(
                cfg, f"udp:127.0.0.1:{port}", None, None, None, None, wall_timeout_s=120, quiet=True, trace_csv=trace
            )
        finally:
            sitl.terminate()
            sitl.wait(timeout=10)
        try:
            contact = at_contact(json.loads(report.read_text()), summary)
        except (OSError, ValueError):
            contact = {"outcome": summary["outcome"], **NO_TOUCHDOWN}
        try:
            start_s = float(read_rows(trace, ("t_s",))["t_s"][0])
            crossing = at_landing_height(read_rows(truth_log, TRUTH_COLUMNS), start_s)
        except LoopCheckError:  # no guidance step (an abort before the landing) or no truth
            crossing = None
    return {
        **summary,
        "contact": contact,
        "landing_height": crossing or {"outcome": summary["outcome"], **NO_TOUCHDOWN},
    }


def at_contact(report: dict, summary: dict) -> dict:
    """The first physical contact of the SITL's report, judged as the gym judges a
    touchdown (landed: on the deck, in the companion's mode, within the impact and offset
    limits; crashed otherwise); ``ttc`` the companion's. Without one, its outcome."""
    touchdowns = report.get("touchdowns", [])
    if not touchdowns:
        return {"outcome": summary["outcome"], **NO_TOUCHDOWN}
    first = touchdowns[0]
    v_rel_z, d_xy = abs(first["impact_m_s"]), first["offset_m"]
    soft = first["on_deck"] and first["mode"] == "GUIDED" and v_rel_z <= ENV.max_impact_m_s and d_xy <= ENV.max_offset_m
    ttc = summary["ttc"] if summary["ttc"] is not None else NAN
    return {
        "outcome": "landed" if soft else "crashed",
        "v_dz": abs(first["vel_d_m_s"]),
        "v_rel_z": v_rel_z,
        "d_xy": d_xy,
        "ttc": ttc,
    }


def at_landing_height(truth: dict[str, np.ndarray], start_s: float) -> dict | None:
    """The first truth row from ``start_s`` (the first guidance step) that passes the env's
    touchdown test (``training.env.reached_deck``: over the deck and at most
    ``landing_height_m`` above the pad, or in the water), judged as the env judges one.
    None: never there."""
    rel = np.column_stack([truth[f"pos_{a}"] - truth[f"pad_pos_{a}"] for a in ("n", "e", "d")])
    hit = np.flatnonzero((truth["t_s"] >= start_s) & reached_deck(ENV, rel))
    if not hit.size:
        return None
    i = int(hit[0])
    v_rel_z = abs(float(truth["vel_d"][i] - truth["pad_vel_d"][i]))
    d_xy = math.hypot(float(rel[i, 0]), float(rel[i, 1]))  # within max_offset_m: over the deck
    soft = v_rel_z <= ENV.max_impact_m_s and d_xy <= ENV.max_offset_m
    return {
        "outcome": "landed" if soft else "crashed",
        "v_dz": abs(float(truth["vel_d"][i])),
        "v_rel_z": v_rel_z,
        "d_xy": d_xy,
        "ttc": float(truth["t_s"][i]) - start_s,
    }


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
        h, c = s["landing_height"], s["contact"]
        print(
            f"SITL episode {i:3d}: at 0.1 m {h['outcome']:<9} v_rel_z {h['v_rel_z']:.3f} ttc {h['ttc']:.1f}  "
            f"at contact v_rel_z {c['v_rel_z']:.3f} ttc {c['ttc']:.1f}  (companion: {s['outcome']}, {s['v_rel_z']})",
            flush=True,
        )
    scenario = f"csv:{args.record}"
    sitl = summarise([s["landing_height"] for s in loop], guidance=args.guidance, scenario=f"{scenario} (SITL loop)")
    contact = summarise([s["contact"] for s in loop], guidance=args.guidance, scenario=f"{scenario} (SITL, contact)")
    own = [s["v_rel_z"] for s in loop if s["v_rel_z"] is not None]
    contact["companion_v_rel_z_mean"] = sum(own) / len(own) if own else None  # the companion's own estimate
    offline, _ = run_episodes(args.guidance, scenario_config(scenario), args.episodes, 0)
    eval_summary = summarise(offline, guidance=args.guidance, scenario=f"{scenario} (vsqp-eval)", judge="contact")

    def gap(a: dict) -> float | None:
        x, y = a["v_rel_z"]["mean"], eval_summary["v_rel_z"]["mean"]
        return None if x is None or y is None else x - y

    for name, s in (("SITL loop", sitl), ("SITL, contact", contact), ("vsqp-eval", eval_summary)):
        print(
            f"{name:<14} success {100 * s['success_rate']:5.1f} %  mean v_rel_z {s['v_rel_z']['mean']}  "
            f"mean v_dz {s['v_dz']['mean']}  mean ttc {s['ttc']['mean']}"
        )
    print(f"gap in mean v_rel_z (SITL - eval): {gap(sitl)}; at the contact {gap(contact)}")
    print(f"({time.perf_counter() - t0:.0f} s)")
    if args.json:
        write_json_atomic(
            args.json,
            {
                "sitl": sitl,
                "sitl_contact": contact,
                "eval": eval_summary,
                "gap_v_rel_z": gap(sitl),
                "gap_v_rel_z_contact": gap(contact),
                "judge": f"SITL truth at {ENV.landing_height_m} m over the pad, as vsqp-eval",
                "speedup": args.speedup,
                "policy_digest": policy_digest(args.guidance),
            },
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
