"""The SITL's report write, durable (fsync) against not, side by side, under disk load.

The SITL rewrites its ``--report-json`` at each touchdown inside its physics loop; an
fsync there once took 1.3 s under disk load, a stall the 10x loop made up flat out
(docs/reliability.md, "The SITL's report and the disk"). This times
``vsqp_common.files.write_json_atomic`` on a report-sized document, alternating
``durable=True`` and ``durable=False``, while a thread writes ``--load-mb`` blocks of
1 MiB to a scratch file (dirty pages for the fsync to wait on; 0: idle). Prints the
medians and the worst of each, and their ratios.

    python tools/bench/report_write.py [--writes 40] [--load-mb 3000] [--dir /tmp]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from vsqp_common.files import write_json_atomic  # noqa: E402

REPORT = {
    "t_s": 38.1,
    "touchdowns": [{"time_s": 38.08, "impact_m_s": 0.13, "vel_d_m_s": 0.95, "offset_m": 0.06, "crashed": False}] * 3,
    "counters": {name: 1234 for name in ("bad_packets", "foreign_packets", "setpoints", "commands")},
    "stalls": 0,
}


def _load(path: Path, megabytes: int, stop: threading.Event) -> None:
    block = b"\0" * (1 << 20)
    while not stop.is_set():
        with open(path, "wb") as f:
            for _ in range(megabytes):
                if stop.is_set():
                    break
                f.write(block)
        path.unlink(missing_ok=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--writes", type=int, default=40, help="writes of each kind")
    p.add_argument("--load-mb", type=int, default=3000, help="MiB per pass of the background writer (0: none)")
    p.add_argument("--dir", type=Path, default=Path(tempfile.gettempdir()))
    args = p.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="report_write_", dir=args.dir))
    stop = threading.Event()
    loader = None
    if args.load_mb > 0:
        loader = threading.Thread(target=_load, args=(work / "load.bin", args.load_mb, stop), daemon=True)
        loader.start()
        time.sleep(1.0)  # let the dirty pages pile up before the first write
    times: dict[bool, list[float]] = {True: [], False: []}
    try:
        for i in range(2 * args.writes):
            durable = i % 2 == 0
            t0 = time.perf_counter()
            write_json_atomic(work / "report.json", REPORT, durable=durable)
            times[durable].append(time.perf_counter() - t0)
            time.sleep(0.05)
    finally:
        stop.set()
        if loader is not None:
            loader.join()
        for f in work.iterdir():
            f.unlink()
        os.rmdir(work)
    med = {k: statistics.median(v) * 1e3 for k, v in times.items()}
    worst = {k: max(v) * 1e3 for k, v in times.items()}
    print(f"background writer: {args.load_mb} MiB passes; {args.writes} writes of each kind, alternated")
    for label, durable in (("durable (fsync):", True), ("no fsync:", False)):
        print(f"{label:<17}median {med[durable]:8.2f} ms  worst {worst[durable]:8.1f} ms")
    print(f"ratio durable / not: median {med[True] / med[False]:.1f}x, worst {worst[True] / worst[False]:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
