"""`vsqp-companion`: land the VSQP on the ship over MAVLink.

    vsqp-companion --connect udp:127.0.0.1:14550 [--guidance ppo|pid-rel|pid-abs] [--policy PATH]
                   [--vehicle-sysid 1] [--ship-sysid 17] [--rate 10] [--takeoff] [--engage]
                   [--signing-key FILE] [--log DIR] [--trace CSV] [--summary-json FILE] [--config YAML]

It identifies itself (compid 191, MAV_TYPE_ONBOARD_CONTROLLER heartbeat at 1 Hz, sent
before anything is awaited, so an autopilot forwards the beacon to it), requests its
streams, waits on the start-up gates, then lands (see ``companion.app``). Guidance and
watchdogs run in vehicle time (``SIM_SPEEDUP`` read when the vehicle has it). Prints a
live status line and a summary; ``--summary-json`` writes it (DESIGN.md run summary),
atomically. Exit status 0 only for ``landed``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from dataclasses import fields, replace
from pathlib import Path

import yaml

from companion.app import TRACE_FIELDS, Companion, CompanionConfig
from companion.guidance import CREST_SAMPLE_S, make_guidance
from companion.link import LinkError, MavlinkLink
from companion.observation import get_layout
from companion.policy import SHIPPED_POLICY, PolicyFileError, load_policy
from vsqp_common.config import strict_from_dict
from vsqp_common.files import write_json_atomic
from vsqp_common.signing import counters, read_key_file

HANDBACK_WALL_S = 15.0  # s past --timeout: a climb-out (6 s), the hand-back (3 s), GUID_TIMEOUT put back (3 wall s)


def plot_landing(trajectory: list[tuple[float, float, float]], summary: dict, path: Path) -> None:
    """Height above the pad over time, coloured by vertical speed (matplotlib, on request)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, h, v = (list(x) for x in zip(*trajectory, strict=True))
    fig, ax = plt.subplots(figsize=(7, 4))
    sc = ax.scatter(t, h, c=[abs(x) for x in v], cmap="RdYlGn_r", vmin=0, vmax=1.0, s=8)
    fig.colorbar(sc, ax=ax, label="|v_dz| (m/s)")
    ax.set_xlabel("time since guidance start (s)")
    ax.set_ylabel("height above pad (m)")
    ax.set_title(f"{summary['guidance']}: {summary['outcome']}, v_rel_z {summary['v_rel_z']}")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def load_config(path: Path | None, overrides: dict) -> CompanionConfig:
    data = {}
    if path is not None:
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise ValueError(f"{path}: {exc}") from None
        if not isinstance(data, dict):
            raise ValueError(f"{path}: expected a mapping of companion settings")
    origin = str(path) if path is not None else "companion settings"
    try:
        cfg = strict_from_dict(CompanionConfig, data, origin)
    except ValueError as exc:  # a value CompanionConfig refuses: name the file
        text = str(exc)
        raise ValueError(text if text.startswith(f"{origin}:") else f"{origin}: {text}") from None
    names = {f.name for f in fields(CompanionConfig)}
    try:
        return replace(cfg, **{k: v for k, v in overrides.items() if k in names and v is not None})
    except ValueError as exc:
        raise ValueError(f"command line: {exc}") from None


def run(
    cfg: CompanionConfig,
    url: str,
    policy_path: Path | None,
    key: bytes | None,
    log_dir: Path | None,
    summary_json: Path | None,
    wall_timeout_s: float = 600.0,
    quiet: bool = False,
    plot: Path | None = None,
    trace_csv: Path | None = None,
) -> dict:
    policy = None
    if cfg.guidance == "ppo":
        policy = load_policy(policy_path or SHIPPED_POLICY)
    if (
        policy is not None
        and get_layout(policy.layout).has("deck_crest")
        and abs(cfg.rate_hz * CREST_SAMPLE_S - 1.0) > 1e-9
    ):
        raise ValueError(
            f"{policy.path}: layout {policy.layout} fits the deck on samples {CREST_SAMPLE_S} s apart; "
            f"guidance at {cfg.rate_hz} Hz would feed it others (use --rate {1 / CREST_SAMPLE_S:g})"
        )
    law = make_guidance(cfg.guidance, 1, policy=policy)
    logf = None
    if log_dir is not None:
        log_dir.mkdir(parents=True, exist_ok=True)
        logf = open(log_dir / "companion.log", "a", buffering=1)  # noqa: SIM115

    def log(text: str) -> None:
        if logf is not None:
            logf.write(f"{time.time():.3f} {text}\n")
        if not quiet and not text.startswith("vehicle:"):
            print(f"\r{text:<78}", flush=True)

    trace, tracef = None, None
    if trace_csv is None and log_dir is not None:
        trace_csv = log_dir / "guidance.csv"
    if trace_csv is not None:
        tracef = open(trace_csv, "a", buffering=1, newline="")  # noqa: SIM115
        writer = csv.DictWriter(tracef, fieldnames=("wall_s", *TRACE_FIELDS))
        if tracef.tell() == 0:
            writer.writeheader()

        def trace(row: dict[str, float]) -> None:
            writer.writerow({"wall_s": f"{time.time():.4f}", **{k: f"{v:.6g}" for k, v in row.items()}})

    link = MavlinkLink(url, cfg.vehicle_sysid, key=key, tlog=str(log_dir / "flight.tlog") if log_dir else None)
    comp = Companion(cfg, law, link, log, trace)
    start = time.monotonic()
    next_heartbeat_s = -math.inf  # vehicle time (wall time until the clock syncs)
    next_request_mono = start
    next_tick_s: float | None = None
    last_status = 0.0
    try:
        link.heartbeat()
        timed_out = False
        while comp.outcome is None or comp.winding_up:  # then until the hand-back is shown, the timeout put back
            mono = time.monotonic()
            if mono - start > wall_timeout_s and not timed_out:
                timed_out = True
                comp.time_out(f"no result after {wall_timeout_s:.0f} s")  # a climb-out, a hand-back
            # time for a climb-out and its hand-back, however slow the vehicle's clock
            if timed_out and mono - start > wall_timeout_s + HANDBACK_WALL_S / min(comp.clock.speedup, 1.0):
                if comp.outcome is None:
                    comp._finish("aborted", f"no result after {wall_timeout_s:.0f} s")
                comp.give_up_handback()
                comp.give_up_restore()
                break
            for msg, read_mono in link.poll():
                comp.on_message(msg, read_mono)
            mono = time.monotonic()
            now = comp.clock.now(mono)
            beat_clock = now if math.isfinite(now) else mono
            if beat_clock >= next_heartbeat_s or beat_clock + 5 < next_heartbeat_s:
                link.heartbeat()
                next_heartbeat_s = beat_clock + 1.0
            if comp.supervisor.phase.value == "gates" and mono >= next_request_mono:
                link.request_streams(comp.streams())
                next_request_mono = mono + 2.0
            if math.isfinite(now):
                if next_tick_s is None or now + 1.0 < next_tick_s:
                    next_tick_s = now
                if now >= next_tick_s:
                    comp.tick(mono)
                    next_tick_s += 1.0 / cfg.rate_hz
                    if now > next_tick_s + 0.5:  # fell far behind: skip, do not burst
                        next_tick_s = now + 1.0 / cfg.rate_hz
            elif comp.supervisor.phase.value == "gates" or comp.outcome is not None:
                comp.tick(mono)  # the gate timeout before any vehicle message; the winding-up after the end
            if not quiet and comp.status_line and mono - last_status > 0.2:
                print(f"\r{comp.status_line}", end="", flush=True)
                last_status = mono
            wait = (
                0.05
                if next_tick_s is None or not math.isfinite(now)
                else (next_tick_s - now) / max(comp.clock.speedup, 1e-3)
            )
            link.wait(min(max(wait, 0.0), 0.05))
    finally:
        try:  # stopped early (a signal, an error): a last request for the old setpoint timeout, or a word
            comp.give_up_restore()
        except Exception as exc:  # noqa: BLE001 - the summary and the logs come first
            log(f"companion: the setpoint timeout not put back: {exc!r}")
        summary = comp.summary(policy=str(policy.path) if policy is not None else "")
        summary["signing"] = counters(link.conn.mav) if key is not None else None
        if summary_json is not None:
            write_json_atomic(summary_json, summary)
        if log_dir is not None:
            write_json_atomic(log_dir / "summary.json", summary)
        link.close()
        for f in (logf, tracef):
            if f is not None:
                f.close()
        if plot is not None and comp.trajectory:
            plot_landing(comp.trajectory, summary, plot)
    if not quiet:
        print()
        shown = {k: summary[k] for k in ("outcome", "v_dz", "v_rel_z", "d_xy", "ttc", "reason")}
        print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in shown.items()}))
    return summary


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vsqp-companion", description=__doc__.splitlines()[0])
    p.add_argument("--connect", required=True, help="pymavlink connection string, e.g. udp:127.0.0.1:14550")
    p.add_argument("--guidance", choices=("ppo", "pid-rel", "pid-abs"))
    p.add_argument("--policy", type=Path, help=f"policy file (default {SHIPPED_POLICY.name}, shipped)")
    p.add_argument("--vehicle-sysid", type=int)
    p.add_argument("--ship-sysid", type=int)
    p.add_argument("--rate", type=float, dest="rate_hz")
    p.add_argument(
        "--latency-lead",
        type=float,
        metavar="F",
        help="fly guidance on the state F times the measured round trip ahead (0: off; 0.5: a symmetric downlink)",
    )
    p.add_argument(
        "--accel-model",
        choices=("on", "off"),
        help="carry the IMU acceleration to each step's instant with the inner-loop model (default off)",
    )
    p.add_argument("--takeoff", action="store_true", default=None, help="take off from the deck first")
    p.add_argument(
        "--engage",
        action="store_true",
        default=None,
        help="ask for GUIDED (PX4: OFFBOARD) once the gates pass, instead of waiting for the pilot's switch",
    )
    p.add_argument("--handback-mode", help="the mode an abort hands back in, Copter's name (LOITER, BRAKE, RTL...)")
    p.add_argument("--signing-key", type=Path)
    p.add_argument("--log", type=Path, help="folder for the flight tlog, log, summary, guidance.csv")
    p.add_argument("--summary-json", type=Path)
    p.add_argument("--trace", type=Path, help="write guidance.csv here (without --log's other files)")
    p.add_argument("--plot", type=Path, help="write a height-over-time plot of the landing (needs matplotlib)")
    p.add_argument("--config", type=Path)
    p.add_argument("--timeout", type=float, default=600.0, help="give up after this many wall seconds")
    p.add_argument("--quiet", action="store_true")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.accel_model is not None:
        args.accel_model = args.accel_model == "on"
    try:
        cfg = load_config(args.config, vars(args))
        key = read_key_file(args.signing_key) if args.signing_key else None  # KeyFileError is a ValueError
        summary = run(
            cfg,
            args.connect,
            args.policy,
            key,
            args.log,
            args.summary_json,
            args.timeout,
            args.quiet,
            args.plot,
            args.trace,
        )
    except (ValueError, PolicyFileError, LinkError) as exc:
        print(f"vsqp-companion: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0 if summary["outcome"] == "landed" else 1


if __name__ == "__main__":
    sys.exit(main())
