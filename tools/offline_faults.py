"""Link faults and wind offline: success of guidance laws on the same episodes with the
env's fault settings fixed (not drawn), side by side.

Cells (``--cells``, separated by ``;``):

====================  ================================================================
``clean``             no fault
``link:L,P``          a link of L ms each way (observation L ms old, command L ms late)
                      and P % of commands lost
``obs:L``             the observation L ms old only (a slow downlink)
``act:L``             the command L ms late only (a slow uplink)
``gust:S``            wind gusts of S m/s^2 (the SITL's ``--wind``)
``beacon:P``          P % of the beacon's fixes lost (the last one predicted, as the companion)
``A+B``               both, e.g. ``link:50,10+beacon:10`` (the SITL's 10 % + 50 ms cell)
====================  ================================================================

``--contact`` ends a landing at contact with the deck within 60 s, as the SITL does,
instead of at the paper's 0.1 m within 40 s. ``--sitl`` also flies the vehicle as the
SITL does: Eq. 1's 6th-order model at 100 Hz, so a command delay is a transport delay
(the previous command until the new one arrives) instead of the step's average, and
the touchdown is judged where the vehicle reaches the deck (``vsqp-eval --judge
contact``); without it, at the end of the guidance step (``--judge step-end``).

The SITL's fault matrix (``tools/fault_matrix.py``) flies the same faults through a
relay in real MAVLink; this is the cheap offline version a training change is judged by
first (``docs/training_log.md``).

    python -m tools.offline_faults [--guidance ppo pid-rel] [--scenario paper]
           [--episodes 200] [--seed 0] [--cells "clean;link:50,10;link:100,0;gust:0.5"]
           [--contact | --sitl] [--watch-s S] [--doc docs/training_log.md]

``--watch-s 20`` flies a watching dock (``wave-dock-v3``, the shipped ``-v4``) as the companion does, given
the 20 s of deck before the descent (``vsqp-eval --watch-s``).

With ``--doc`` the table goes into that markdown file between
``<!-- offline-faults:begin -->`` and ``<!-- offline-faults:end -->``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.guidance import make_guidance  # noqa: E402
from training.env import env_config  # noqa: E402
from training.evaluate import check_watch_s, run_episodes, scenario_config, summarise  # noqa: E402
from vsqp_common.files import write_table_between  # noqa: E402

BEGIN, END = "<!-- offline-faults:begin -->", "<!-- offline-faults:end -->"
DEFAULT_CELLS = "clean;link:50,10;link:100,0;gust:0.5"
CONTACT = {"landing_height_m": 0.0, "max_episode_s": 60.0}  # the SITL's end of a landing
SITL = {**CONTACT, "model_order": 6, "physics_substeps": 10}  # and its vehicle model and physics rate


def cell_settings(cell: str) -> dict[str, Any]:
    """The env settings of a cell name (see the module docstring); ``+`` joins cells."""
    if "+" in cell:
        return {k: v for part in cell.split("+") for k, v in cell_settings(part).items()}
    kind, _, arg = cell.partition(":")
    try:
        if kind == "clean" and not arg:
            return {}
        if kind == "link":
            latency_ms, loss_pct = (float(x) for x in arg.split(","))
            lat = latency_ms / 1000.0
            return {"obs_delay_s": (lat, lat), "action_delay_s": (lat, lat), "action_loss": (loss_pct / 100,) * 2}
        if kind in ("obs", "act"):
            lat = float(arg) / 1000.0
            return {"obs_delay_s" if kind == "obs" else "action_delay_s": (lat, lat)}
        if kind == "gust":
            return {"gust_m_s2": (float(arg), float(arg))}
        if kind == "beacon":
            return {"beacon_loss": (float(arg) / 100,) * 2}
    except ValueError:
        pass
    raise ValueError(f"unknown cell {cell!r}: use clean, link:MS,PCT, obs:MS, act:MS, gust:S or beacon:PCT")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    p.add_argument("--guidance", nargs="+", default=["ppo", "pid-rel"], help="ppo, ppo:POLICY_FILE, pid-rel...")
    p.add_argument("--scenario", default="paper")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cells", default=DEFAULT_CELLS, help="cells separated by ';'")
    p.add_argument("--contact", action="store_true", help="end at contact within 60 s (the SITL's rule)")
    p.add_argument("--sitl", action="store_true", help="--contact, and the SITL's vehicle model and physics rate")
    p.add_argument(
        "--watch-s",
        type=float,
        default=0.0,
        metavar="S",
        help="the deck seen S s before the descent, given to a dock that asks (vsqp-eval's --watch-s)",
    )
    p.add_argument("--doc", type=Path, help="write the table into this markdown file between the markers")
    args = p.parse_args(argv)
    cells = args.cells.split(";")
    try:
        ending = SITL if args.sitl else CONTACT if args.contact else {}
        judge = "contact" if args.sitl else "step-end"
        configs = [
            scenario_config(args.scenario, env_config({**cell_settings(cell), **ending}), judge) for cell in cells
        ]
        for law in args.guidance:  # a missing or bad policy file: one line, before any episode
            make_guidance(law, 1)
        check_watch_s(args.watch_s)
    except ValueError as exc:  # (a PolicyFileError is one)
        print(f"offline_faults: {exc}", file=sys.stderr)
        return 2
    how = ", as the SITL" if args.sitl else ", to contact" if args.contact else ""
    how += f", {args.watch_s:g} s of deck watched" if args.watch_s else ""
    print(f"{args.scenario}, {args.episodes} episodes, seed {args.seed}{how}")
    rows = ["| cell | guidance | success | mean v_rel_z | mean d_xy | mean ttc |", "|---|---|---:|---:|---:|---:|"]
    print("\n".join(rows), flush=True)
    for cell, cfg in zip(cells, configs, strict=True):
        for law in args.guidance:
            s = summarise(run_episodes(law, cfg, args.episodes, args.seed, watch_s=args.watch_s)[0])
            means = {k: s[k]["mean"] for k in ("v_rel_z", "d_xy", "ttc")}
            text = {k: "-" if v is None else f"{v:.{1 if k == 'ttc' else 3}f}" for k, v in means.items()}
            success = f"{100 * s['success_rate']:.1f} %"
            line = f"| `{cell}` | {law} | {success} | {text['v_rel_z']} | {text['d_xy']} | {text['ttc']} |"
            print(line, flush=True)
            rows.append(line)
    if args.doc:
        write_table_between(
            args.doc, BEGIN, END, "tools.offline_faults", argv if argv is not None else sys.argv[1:], rows
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
