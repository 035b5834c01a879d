"""What each observation error costs a guidance law: success on the same episodes with
one part of what it is shown replaced.

Variants (comma-separated ``--variants``):

==================  ==================================================================
``filter``          as shipped: the pad acceleration from ``PadAccelFilter`` (beacon)
``exact``           the model's exact pad acceleration (what no companion can have)
``delay:N``         the exact pad acceleration N guidance steps old
``noise:S``         the exact pad acceleration plus white noise of S m/s^2 (seeded)
``zero``            no pad acceleration at all
``vdelay:F``        the vehicle's own measured acceleration F guidance steps old
                    (linear between steps: an IMU sample older than the tick)
==================  ==================================================================

Every variant plays the same episodes (``--seed``), so the differences are the
variant's alone. Used to find why the policy loses on the paper's case what it has with
the exact pad acceleration (``docs/training_log.md``).

    python -m tools.obs_sensitivity [--guidance ppo] [--scenario paper] [--episodes 200]
           [--variants filter,exact,delay:2,noise:0.2,vdelay:1] [--judge contact|step-end]
           [--doc docs/training_log.md]

``--judge`` as ``vsqp-eval``'s (the figures in ``docs/`` before 2026-12-16: ``step-end``).

With ``--doc`` the table goes into that markdown file between
``<!-- obs-sensitivity:begin -->`` and ``<!-- obs-sensitivity:end -->``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.guidance import Kinematics  # noqa: E402
from training.env import LandingCore, env_config  # noqa: E402
from training.evaluate import JUDGES, run_episodes, scenario_config, summarise  # noqa: E402
from vsqp_common.files import write_table_between  # noqa: E402

BEGIN, END = "<!-- obs-sensitivity:begin -->", "<!-- obs-sensitivity:end -->"


class Observer:
    """``observe`` for :func:`training.evaluate.run_episodes`: the kinematics the law is
    shown, with one part replaced per the variant. Keeps its own history of the exact
    values its variant needs (one entry per guidance step; evaluation never resets a slot
    mid-run)."""

    def __init__(self, variant: str, seed: int = 0):
        self.kind, _, arg = variant.partition(":")
        if self.kind not in ("filter", "exact", "delay", "noise", "zero", "vdelay"):
            raise ValueError(f"unknown variant {variant!r}")
        self.arg = float(arg) if arg else 0.0
        self.rng = np.random.default_rng(seed)
        self.pad_acc: list[np.ndarray] = []
        self.veh_acc: list[np.ndarray] = []

    def __call__(self, core: LandingCore) -> Kinematics:
        v, seen, exact = core.vehicle, core.pad_seen(), core.pad.acc_ned_m_s2
        if self.kind == "delay":
            self.pad_acc.append(exact.copy())
        elif self.kind == "vdelay":
            self.veh_acc.append(v.accel_ned_m_s2.copy())
        pad_acc, veh_acc = seen.acc_ned_m_s2, v.accel_ned_m_s2
        if self.kind == "exact":
            pad_acc = exact
        elif self.kind == "delay":
            pad_acc = self.pad_acc[max(0, len(self.pad_acc) - 1 - int(self.arg))]
        elif self.kind == "noise":
            pad_acc = exact + self.arg * self.rng.standard_normal(exact.shape)
        elif self.kind == "zero":
            pad_acc = np.zeros_like(exact)
        elif self.kind == "vdelay":
            whole, frac = divmod(self.arg, 1.0)
            i = len(self.veh_acc) - 1 - int(whole)
            a0, a1 = self.veh_acc[max(0, i)], self.veh_acc[max(0, i - 1)]
            veh_acc = (1.0 - frac) * a0 + frac * a1
        # the rest as guidance is shown it (the deck's history included)
        return core.seen()._replace(vehicle_accel_ned_m_s2=veh_acc, pad_accel_ned_m_s2=pad_acc)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--guidance", default="ppo", help="ppo, ppo:POLICY_FILE, pid-rel, pid-abs")
    p.add_argument("--scenario", default="paper")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variants", default="filter,exact,delay:1,delay:2,noise:0.2,noise:0.4,zero,vdelay:0.5,vdelay:1")
    p.add_argument("--judge", choices=JUDGES, default="contact", help="where a touchdown is judged (vsqp-eval's)")
    p.add_argument("--doc", type=Path, help="write the table into this markdown file between the markers")
    args = p.parse_args(argv)
    cfg = scenario_config(args.scenario, env_config({}), args.judge)
    print(f"{args.guidance} on {args.scenario}, {args.episodes} episodes, seed {args.seed}")
    print(f"{'variant':<12} {'success':>8} {'mean v_rel_z':>13} {'vs filter':>10}")
    rows = ["| variant | success | mean v_rel_z | vs filter |", "|---|---:|---:|---:|"]
    variants = args.variants.split(",")
    try:
        observers = [Observer(variant, args.seed) for variant in variants]
    except ValueError as exc:
        print(f"obs_sensitivity: {exc}", file=sys.stderr)
        return 2
    base = None
    for variant, observer in zip(variants, observers, strict=True):
        infos, _ = run_episodes(args.guidance, cfg, args.episodes, args.seed, observe=observer)
        s = summarise(infos)
        success = s["success_rate"]
        base = success if variant == "filter" else base
        delta = "" if base is None else f"{100 * (success - base):+9.1f}%"
        print(f"{variant:<12} {100 * success:>7.1f}% {s['v_rel_z']['mean']:>13.3f} {delta:>10}")
        rows.append(f"| `{variant}` | {100 * success:.1f} % | {s['v_rel_z']['mean']:.3f} | {delta.strip()} |")
    if args.doc:
        write_table_between(
            args.doc, BEGIN, END, "tools.obs_sensitivity", argv if argv is not None else sys.argv[1:], rows
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
