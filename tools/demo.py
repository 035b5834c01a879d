"""`make demo`: the SITL (airborne over the heaving pad, faster than real time) and the
companion with the shipped policy, over loopback; prints the landing summary, stops both.

    python -m tools.demo [--ship paper] [--speedup 2] [--guidance ppo] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import random
import socket
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


PORTS = range(20000, 32768)
"""Where free_port looks: under Linux's ephemeral range (32768-60999), from which the
sockets that send without binding (pymavlink's ``udpout``, a relay's) take theirs. A port
the kernel handed out (bind to 0) was from that range, so between this check and the
process that binds it later (seconds, on a busy machine) one of those could take it."""
_handed: set[int] = set()


def free_port() -> int:
    """A loopback port free for UDP and TCP now (for a SITL's ``--out``, or a server), not
    handed out before by this process."""
    rng = random.Random()
    for _ in range(200):
        port = rng.choice(PORTS)
        if port in _handed:
            continue
        try:
            for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM):
                with socket.socket(socket.AF_INET, kind) as s:
                    s.bind(("127.0.0.1", port))
        except OSError:
            continue
        _handed.add(port)
        return port
    raise RuntimeError(f"no free loopback port in {PORTS.start}-{PORTS.stop - 1}")


def start_sitl(port: int, *args: str, quiet: bool = False) -> subprocess.Popen:
    """``sitl/vsqp_sitl.py`` sending to ``udp:127.0.0.1:port`` with more options ``args``."""
    out = subprocess.DEVNULL if quiet else None
    return subprocess.Popen(
        [sys.executable, str(REPO / "sitl" / "vsqp_sitl.py"), "--out", f"udp:127.0.0.1:{port}", *args],
        cwd=REPO,
        stdout=out,
        stderr=out,
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ship", default="paper")
    # 2x: at 20x the three processes' wall-clock delays on 2 cores count twenty times in
    # vehicle time, and seeds 0 and 1 crashed there (1.1-1.7 m/s); at 2x seeds 0-4 landed
    # (docs/reliability.md, "The demo's speed-up")
    p.add_argument("--speedup", type=float, default=2.0)
    p.add_argument("--guidance", default="ppo")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=REPO / "runs" / "demo")
    args = p.parse_args(argv)
    port = free_port()
    args.out.mkdir(parents=True, exist_ok=True)
    sitl = start_sitl(
        port,
        "--ship",
        args.ship,
        "--speedup",
        str(args.speedup),
        "--seed",
        str(args.seed),
        "--start",
        "airborne",
        "--tlog",
        str(args.out / "sitl.tlog"),
    )
    summary = args.out / "summary.json"
    try:
        rc = subprocess.call(
            [
                sys.executable,
                "-m",
                "companion.cli",
                "--connect",
                f"udp:127.0.0.1:{port}",
                "--guidance",
                args.guidance,
                "--summary-json",
                str(summary),
                "--log",
                str(args.out / "log"),
                "--timeout",
                "300",
            ],
            cwd=REPO,
        )
    finally:
        sitl.terminate()
        sitl.wait(timeout=10)
    if summary.exists():
        s = json.loads(summary.read_text())
        shown = {k: "-" if s[k] is None else f"{s[k]:.3f}" for k in ("v_dz", "v_rel_z", "d_xy", "ttc")}
        print(
            f"demo: {s['outcome']}  v_rel_z {shown['v_rel_z']} m/s  d_xy {shown['d_xy']} m  "
            f"v_dz {shown['v_dz']} m/s  ttc {shown['ttc']} s  (summary: {summary})\n"
            "  a landing: v_rel_z (the touchdown speed against the deck) <= 0.5 m/s and d_xy (off the pad "
            "centre) <= 0.5 m; v_dz is the vehicle's own speed (DESIGN.md's metrics)"
        )
    return 0 if rc in (0, 1) else rc  # a crash landing is a result, not a demo failure


if __name__ == "__main__":
    sys.exit(main())
