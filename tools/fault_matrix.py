"""The fault matrix: landings over the SITL through the fault relay, per fault cell.

    python -m tools.fault_matrix [--episodes 20] [--guidance ppo pid-rel] [--cells all]
        [--speedup 1] [--jobs 8] [--out runs/fault_matrix] [--doc docs/reliability.md]
    python -m tools.fault_matrix --reduced --speedup 10    # the CI size: 3 cells, 2 episodes, ppo

Each landing is three processes on loopback: the SITL (``--report-json``: the ground
truth of every touchdown), ``tools.fault_relay`` with the cell's faults, and
``vsqp-companion``. Episode ``i`` uses SITL seed ``seed + i`` for every guidance law and
cell, so the laws fly the same ship motion. Each landing appends one JSON line to
``OUT/landings.jsonl`` as it finishes (a killed run resumes where it stopped);
``OUT/table.md`` and, with ``--doc``, the table between the markers in the doc follow.
A blind descent's files (summary, guidance trace, SITL truth) are kept in ``OUT/blind/``
(every landing's, with the flight log, under ``OUT/landings/`` with ``--keep``).

Per cell and law: success (the SITL saw a touchdown in GUIDED at <= 0.5 m/s relative
to the deck and <= 0.5 m off the pad), mean and max ``v_rel_z`` (the SITL's impact speed),
aborts (the companion gave up: hold, abort, hand-back), unsafe touchdowns (> 0.5 m/s),
of those in GUIDED the blind descents (the companion's last command was guidance built
on data older than the stale limits, or it never saw the contact coming) and those in a
hold (it knew its data were stale and held, and the deck still rose into the vehicle),
and non-finite setpoints the SITL received, and the loop's median TIMESYNC round trip.
The last column is ``tools.loop_check`` on each landing (the SITL's ``--truth-log`` against
the companion's ``guidance.csv``), medians over the cell: how old the state guidance was
given was (its height over the pad), and how long its commands took to be flown.

Real time (``--speedup 1``) is the default: a speed-up stretches every wall-clock delay
of the three processes by its factor (at 10 the loop's round trip was 16-21 ms of vehicle
time instead of 5, and a vehicle state at contact up to 0.1 s old), which cost the clean
cell 10-25 points. Real-time landings leave the CPU mostly idle, so several fly at once
(``--jobs``); the round-trip column shows whether the machine kept up.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from statistics import mean, median

from companion.supervisor import Limits
from tools.demo import REPO, free_port
from tools.loop_check import LoopCheckError, check
from vsqp_common.files import write_between, write_text_atomic

UNSAFE_M_S = 0.5
LIMITS = Limits()  # the companion's stale limits: older data at touchdown is "blind"
BEGIN, END = "<!-- fault-matrix:begin -->", "<!-- fault-matrix:end -->"


@dataclass(frozen=True)
class Cell:
    name: str
    relay: tuple[str, ...] = ()  # tools.fault_relay options
    sitl: tuple[str, ...] = ()  # vsqp-sitl options
    companion: tuple[str, ...] = ()  # vsqp-companion options


def _link(loss: float, latency_s: float) -> Cell:
    relay: tuple[str, ...] = ()
    if loss:
        relay += ("--loss", str(loss))
    if latency_s:
        relay += ("--latency", str(latency_s), "--jitter", str(latency_s / 5))
    return Cell(f"loss {loss:.0%} latency {latency_s * 1000:.0f} ms", relay)


CELLS: list[Cell] = [
    *(_link(loss, lat) for loss in (0.0, 0.1, 0.3) for lat in (0.0, 0.05, 0.15)),
    Cell("bursty loss (0.5 s bursts, 10 %)", ("--spec", "tools/faults/bursty.yaml")),
    Cell("duplicate, reorder, corrupt 5 %", ("--spec", "tools/faults/chaos.yaml")),
    Cell("beacon dropout 1 s", ("--beacon-dropout", "6:1")),
    Cell("beacon dropout 3 s", ("--beacon-dropout", "6:3")),
    Cell("beacon dropout 10 s", ("--beacon-dropout", "6:10")),
    Cell("vehicle gain +20 %", sitl=("--model-gain", "1.2")),
    Cell("vehicle gain -20 %", sitl=("--model-gain", "0.8")),
    Cell("vehicle lag +50 ms", sitl=("--model-lag", "0.05")),
    Cell("wind gusts 0.5 m/s^2", sitl=("--wind", "0.5")),
]
REDUCED = ("loss 10% latency 50 ms", "beacon dropout 3 s", "vehicle gain -20 %")
# Not in "all": the 50 ms cell taken apart, one direction or one system at a time, and the
# companion's latency lead and its acceleration model (docs/reliability.md, "The 50 ms cell taken apart").
_JITTER = ("--jitter", "0.01")
DIAGNOSTIC_CELLS: list[Cell] = [
    Cell("latency 50 ms, uplink only", ("--spec", "tools/faults/up50.yaml")),
    Cell("latency 50 ms, downlink only", ("--spec", "tools/faults/down50.yaml")),
    Cell("latency 50 ms, vehicle downlink only", ("--spec", "tools/faults/down_vehicle50.yaml")),
    Cell("latency 50 ms, beacon downlink only", ("--spec", "tools/faults/down_ship50.yaml")),
    Cell("latency 50 ms, downlink only, lead 1", ("--spec", "tools/faults/down50.yaml"), (), ("--latency-lead", "1")),
    Cell("loss 0% latency 50 ms, lead 0.5", ("--latency", "0.05", *_JITTER), (), ("--latency-lead", "0.5")),
    Cell("loss 0% latency 50 ms, no jitter", ("--latency", "0.05")),
    Cell("jitter 10 ms, no latency", _JITTER),
    # the acceleration carried to each step's instant by the inner-loop model
    *(
        Cell(f"{c.name}, accel model", c.relay, c.sitl, ("--accel-model", "on"))
        for c in (_link(0, 0), _link(0.1, 0.05))
    ),
    # the beacon's pad a little below the deck (a survey or lever-arm error): a vehicle on the
    # deck reads as just above it (docs/reliability.md, "The companion's impact estimate")
    *(Cell(f"beacon {cm} cm low", sitl=("--beacon-offset-d", str(cm / 100))) for cm in (1, 3)),
    # the SITL speaking PX4 (OFFBOARD, COM_OF_LOSS_T), the companion engaging OFFBOARD itself
    *(Cell(f"{c.name}, px4", c.relay, ("--autopilot", "px4"), ("--engage",)) for c in (_link(0, 0), _link(0.1, 0.05))),
]


def run_landing(
    cell: Cell,
    guidance: str,
    seed: int,
    speedup: float,
    ship: str,
    timeout_s: float,
    keep: Path | None = None,
    keep_blind: Path | None = None,
) -> dict:
    """One landing through the relay; the row of the matrix's table. With ``keep``, the
    landing's summary, SITL report, relay counts and companion log stay in that folder.
    With ``keep_blind``, a blind descent's files (summary, guidance trace, SITL truth, relay
    counts; no flight log) are copied there, so that a rare one can be read afterwards."""
    name = f"{cell.name}-{guidance}-{seed}".replace(" ", "_").replace("/", "_")  # a policy's path: one folder
    with tempfile.TemporaryDirectory(prefix="vsqp-fault-") as tmp:
        tmp = Path(tmp)
        if keep is not None:
            tmp = keep / name
            tmp.mkdir(parents=True, exist_ok=True)
        relay_port, comp_port = free_port(), free_port()
        py = sys.executable
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "cwd": REPO}
        relay = subprocess.Popen(
            [py, "-m", "tools.fault_relay", "--listen", f"127.0.0.1:{relay_port}", "--to", f"127.0.0.1:{comp_port}"]
            + ["--speedup", str(speedup), "--seed", str(seed), "--stats-json", str(tmp / "relay.json"), *cell.relay],
            **quiet,
        )
        sitl = subprocess.Popen(
            [py, "sitl/vsqp_sitl.py", "--out", f"udp:127.0.0.1:{relay_port}", "--speedup", str(speedup)]
            + ["--seed", str(seed), "--ship", ship, "--report-json", str(tmp / "sitl.json"), "--wait-for-client"]
            + ["--truth-log", str(tmp / "truth.csv")]
            + list(cell.sitl),
            **quiet,
        )
        t0 = time.monotonic()
        errf = open(tmp / "companion.err", "w")  # noqa: SIM115 (closed below)
        try:
            law = ["--guidance", guidance]
            if guidance.startswith("ppo:"):  # a candidate policy file
                law = ["--guidance", "ppo", "--policy", guidance[4:]]
            rc = subprocess.call(
                [py, "-m", "companion.cli", "--connect", f"udp:127.0.0.1:{comp_port}", *law]
                + ["--quiet", "--summary-json", str(tmp / "summary.json"), "--timeout", str(timeout_s)]
                + list(cell.companion)
                + ["--trace", str(tmp / "guidance.csv")]  # for the loop column; the flight log only if kept
                + (["--log", str(tmp / "log")] if keep is not None else []),
                timeout=timeout_s + 30,
                stdout=subprocess.DEVNULL,
                stderr=errf,
                cwd=REPO,
            )
        except subprocess.TimeoutExpired:
            rc = -9
        finally:
            errf.close()
            for proc in (sitl, relay):
                proc.terminate()
            for proc in (sitl, relay):
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
        wall = time.monotonic() - t0

        def read(name: str) -> dict:
            try:
                return json.loads((tmp / name).read_text())
            except (OSError, ValueError):
                return {}

        summary, truth, relay_stats = read("summary.json"), read("sitl.json"), read("relay.json")
        try:  # what a companion that failed said (a start-up error exits 2 before any summary)
            error = (tmp / "companion.err").read_text().strip().splitlines()[-1:] if rc not in (0, 1) else []
        except OSError:
            error = []
        loop = _loop(tmp)
        touchdowns = truth.get("touchdowns", [])
        first = touchdowns[0] if touchdowns else None
        impact = abs(first["impact_m_s"]) if first else None
        unsafe_guided = bool(first and impact > UNSAFE_M_S and first["mode"] == "GUIDED")
        blind = unsafe_guided and _blind(summary)
        if blind and keep is None and keep_blind is not None:
            shutil.copytree(tmp, keep_blind / name, dirs_exist_ok=True)
    return {
        "cell": cell.name,
        "guidance": guidance,
        "seed": seed,
        "companion_rc": rc,
        "companion_outcome": summary.get("outcome", "none"),
        "companion_error": error[0][-300:] if error else "",
        "reason": summary.get("reason", ""),
        "touchdown": first is not None,
        "v_rel_z": impact,
        "d_xy": first["offset_m"] if first else None,
        "touchdown_mode": first["mode"] if first else None,
        "success": bool(first and first["mode"] == "GUIDED" and impact <= UNSAFE_M_S and first["offset_m"] <= 0.5),
        "unsafe": bool(first and impact > UNSAFE_M_S),
        "unsafe_guided": unsafe_guided,
        "blind": blind,
        "unsafe_in_hold": unsafe_guided and _in_hold(summary),
        "aborted": summary.get("outcome") == "aborted",
        # the autopilot's word on the companion's touchdown (None: unconfirmed, or no touchdown)
        "confirmed_by": summary.get("touchdown_confirmed_by"),
        "disarm_refusals": summary.get("disarm", {}).get("refusals", 0),
        "holds": summary.get("safety_events", {}).get("hold", 0),
        "nonfinite_setpoints": truth.get("counters", {}).get("nonfinite_setpoints", 0),
        "round_trip_s": summary.get("round_trip_s"),  # TIMESYNC, vehicle seconds: the loop's own delay
        "descent_law_s": summary.get("descent_law_s"),  # seconds the policy file's descent law flew
        "dock_s": summary.get("dock_s"),  # of those, its deck dock's
        "follow_s": summary.get("follow_s"),  # of those, on follow plans (wave-dock-v5)
        # the SITL's own stalls (a busy machine: more than 50 ms behind its speed-up)
        "sitl_stalls": truth.get("stalls"),
        "sitl_stalled_s": truth.get("stalled_wall_s"),
        **loop,
        "relay": relay_stats,
        "wall_s": wall,
    }


def _loop(folder: Path) -> dict:
    """The landing's loop as ``tools.loop_check`` measures it against the SITL's truth: the
    age of the state guidance was given (its height over the pad) and the median latency
    of its commands (None without guidance steps)."""
    try:
        r = check(folder / "guidance.csv", folder / "truth.csv")
    except LoopCheckError:
        return {"state_age_s": None, "command_latency_s": None}
    return {"state_age_s": r["fields"]["rel_pos_d"]["age_s"], "command_latency_s": r["command_latency_s"]["median"]}


def _blind(summary: dict) -> bool:
    """A blind descent: the companion's last command before contact was a guidance
    command built on stale data (older than the stale limits), or it never saw the
    contact coming. A contact while it held is counted apart (:func:`_in_hold`)."""
    at = summary.get("at_touchdown")
    if not at:
        return True  # the companion never saw the touchdown coming
    if _in_hold(summary):
        return False
    vehicle, ship = at.get("vehicle_age_s"), at.get("ship_age_s")
    lim = LIMITS
    return vehicle is None or ship is None or vehicle > lim.vehicle_stale_s or ship > lim.ship_stale_s


def _in_hold(summary: dict) -> bool:
    """The companion knew its data were stale and was holding (or aborting) at contact:
    the deck rose into a vehicle that had stopped or was climbing away."""
    at = summary.get("at_touchdown")
    return bool(at) and at.get("verdict") in ("hold", "abort")


def table(rows: list[dict], cells: list[Cell], laws: list[str]) -> list[str]:
    lines = [
        "| cell | guidance | n | success | mean v_rel_z | max v_rel_z | aborts | unsafe | unsafe, blind descent "
        "| unsafe, in a hold | non-finite sent | loop round trip | state age, command latency |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for cell in cells:
        for law in laws:
            rs = [r for r in rows if r["cell"] == cell.name and r["guidance"] == law]
            if not rs:
                continue
            v = [r["v_rel_z"] for r in rs if r["v_rel_z"] is not None]
            rtt = [r["round_trip_s"] for r in rs if r.get("round_trip_s") is not None]
            age = [r["state_age_s"] for r in rs if r.get("state_age_s") is not None]
            lat = [r["command_latency_s"] for r in rs if r.get("command_latency_s") is not None]
            lines.append(
                f"| {cell.name} | {law} | {len(rs)} | {sum(r['success'] for r in rs) / len(rs):.0%} | "
                + (f"{mean(v):.2f} | {max(v):.2f}" if v else "- | -")
                + f" | {sum(r['aborted'] for r in rs)} | {sum(r['unsafe'] for r in rs)} "
                f"| {sum(r['blind'] for r in rs)} | {sum(r.get('unsafe_in_hold', 0) for r in rs)} "
                f"| {sum(r['nonfinite_setpoints'] for r in rs)} "
                + (f"| {1000 * median(rtt):.0f} ms " if rtt else "| - ")
                + (f"| {1000 * median(age):.0f} / {1000 * median(lat):.0f} ms |" if age and lat else "| - |")
            )
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--guidance", nargs="+", default=["ppo", "pid-rel"])
    p.add_argument("--cells", default="all", help="all, or cell names separated by ';' (also the diagnostic cells)")
    p.add_argument("--reduced", action="store_true", help="the CI size: 3 cells, 2 episodes, ppo only")
    p.add_argument("--speedup", type=float, default=1.0, help="SITL speed-up (1: real time, as in flight)")
    p.add_argument("--ship", default="paper")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=8, help="landings flown at once")
    p.add_argument("--timeout", type=float, default=240.0, help="wall seconds per landing")
    p.add_argument("--out", type=Path, default=REPO / "runs" / "fault_matrix")
    p.add_argument("--keep", action="store_true", help="keep each landing's files under OUT/landings/")
    p.add_argument("--doc", type=Path, help="write the table into this markdown file between the markers")
    args = p.parse_args(argv)
    if args.reduced:
        cells = [c for c in CELLS if c.name in REDUCED]
        args.episodes, args.guidance = min(args.episodes, 2), ["ppo"]
    elif args.cells == "all":
        cells = CELLS
    else:
        names = [n.strip() for n in args.cells.split(";")]
        known = CELLS + DIAGNOSTIC_CELLS
        unknown = set(names) - {c.name for c in known}
        if unknown:
            p.error(f"unknown cell(s): {sorted(unknown)}; known: {[c.name for c in known]}")
        cells = [c for c in known if c.name in names]
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / "landings.jsonl"
    keep = args.out / "landings" if args.keep else None
    done: list[dict] = []
    if log.exists():
        for line in log.read_text().splitlines():
            try:
                done.append(json.loads(line))
            except ValueError:
                continue  # a line cut short by a kill
    have = {(r["cell"], r["guidance"], r["seed"]) for r in done}
    todo = [
        (cell, law, args.seed + i)
        for cell in cells
        for i in range(args.episodes)
        for law in args.guidance
        if (cell.name, law, args.seed + i) not in have
    ]
    print(f"fault matrix: {len(todo)} landings to fly ({len(have)} already in {log})", flush=True)
    with open(log, "a") as f, ThreadPoolExecutor(max(args.jobs, 1)) as pool:
        run = (args.speedup, args.ship, args.timeout, keep, args.out / "blind")
        futures = [pool.submit(run_landing, c, law, s, *run) for c, law, s in todo]
        for i, fut in enumerate(futures, 1):
            row = fut.result()
            f.write(json.dumps(row) + "\n")
            f.flush()
            done.append(row)
            truth = "success" if row["success"] else "unsafe" if row["unsafe"] else "no success"
            v_rel = "-" if row["v_rel_z"] is None else f"{row['v_rel_z']:.3f}"
            print(  # the SITL's verdict and impact (the table's), then the companion's own reading
                f"[{i}/{len(todo)}] {row['cell']:<34} {row['guidance']:<8} seed {row['seed']:<3} "
                f"{truth:<10} v_rel_z {v_rel} (companion: {row['companion_outcome']})  ({row['wall_s']:.1f} s)",
                flush=True,
            )
    keys = {(c.name, law, args.seed + i) for c in cells for law in args.guidance for i in range(args.episodes)}
    rows = [r for r in done if (r["cell"], r["guidance"], r["seed"]) in keys]
    lines = table(rows, cells, args.guidance)
    command = "python -m tools.fault_matrix " + " ".join(argv if argv is not None else sys.argv[1:])
    write_text_atomic(args.out / "table.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    if args.doc:
        write_between(args.doc, BEGIN, END, [f"Reproduce: `{command.strip()}`", "", *lines])
    unsafe, blind = sum(r["unsafe"] for r in rows), sum(r["blind"] for r in rows)
    in_hold = sum(r.get("unsafe_in_hold", 0) for r in rows)
    nonfinite = sum(r["nonfinite_setpoints"] for r in rows)
    print(
        f"unsafe touchdowns: {unsafe}, blind descents: {blind}, in a hold: {in_hold}; "
        f"non-finite setpoints received: {nonfinite}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
