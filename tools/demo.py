"""`make demo`: the SITL (airborne over the heaving pad, faster than real time) and the
companion with the shipped policy, over loopback; prints the landing summary, stops both.

    python -m tools.demo [--ship paper] [--speedup 20] [--guidance ppo] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def free_port() -> int:
    """A free loopback UDP port (for a SITL's ``--out``)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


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
    p.add_argument("--speedup", type=float, default=20.0)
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
        print(
            f"demo: {s['outcome']}  v_dz {s['v_dz']}  v_rel_z {s['v_rel_z']}  d_xy {s['d_xy']}  ttc {s['ttc']}"
            f"  (summary: {summary})"
        )
    return 0 if rc in (0, 1) else rc  # a crash landing is a result, not a demo failure


if __name__ == "__main__":
    sys.exit(main())
