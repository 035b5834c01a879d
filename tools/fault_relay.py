"""A fault-injecting MAVLink relay: put it between an autopilot (or the SITL) and the companion.

    python -m tools.fault_relay --listen 127.0.0.1:14560 --to 127.0.0.1:14550 \\
        [--spec faults.yaml] [--loss 0.1] [--latency 0.05] [--jitter 0.01] \\
        [--beacon-dropout 6:3] [--speedup 10] [--seed 0] [--stats-json FILE]

The autopilot side sends to ``--listen`` (the SITL's ``--out udp:127.0.0.1:14560``); the
relay forwards to the companion at ``--to`` (``vsqp-companion --connect udp:127.0.0.1:14550``)
and sends the companion's replies back to whoever last sent from the autopilot side.

Faults are set per *channel*: direction ``down`` (autopilot side to companion) split by
system, ``down.vehicle`` and ``down.ship`` (the ship beacon, sysid 17), and ``up``
(companion to autopilot). Each channel takes a :class:`Faults`:

=============== =====================================================================
``loss``        probability that a packet is dropped, independently
``burst_s``     bursty loss: mean length of a burst in which every packet is dropped
``burst_every_s`` mean time between bursts (two-state Markov chain in time)
``latency_s``   added one-way delay
``jitter_s``    extra delay, uniform in ``[0, jitter_s]`` (packets may overtake)
``duplicate``   probability that a packet is sent twice
``reorder``     probability that a packet is held back ``reorder_s`` (0.05 s) so later ones pass it
``corrupt``     probability that 1-3 random bytes of a packet are flipped
``silent``      windows ``[start_s, duration_s]`` in which the channel drops everything
=============== =====================================================================

Times are *vehicle* seconds: with ``--speedup K`` (the SITL's) a 50 ms latency is
50/K ms of wall time. The clock of ``silent`` windows starts at the first acceleration
setpoint the companion sends (``--trigger guidance``, the default) or at relay start
(``--trigger start``). A YAML ``--spec`` has the keys ``down``, ``down_vehicle``,
``down_ship`` and ``up`` (``down`` applies to both systems unless one is given); unknown
keys are an error that names them.
"""

from __future__ import annotations

import argparse
import heapq
import math
import random
import select
import signal
import socket
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml
from pymavlink import mavutil

from vsqp_common.config import strict_from_dict
from vsqp_common.files import write_json_atomic

mavlink = mavutil.mavlink
SHIP_SYSID = 17
SETPOINT_ID = mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED
CHANNELS = ("down_vehicle", "down_ship", "up")


class FaultSpecError(ValueError):
    """A bad relay option or spec file; the message names it."""


@dataclass(frozen=True)
class Faults:
    loss: float = 0.0
    burst_s: float = 0.0
    burst_every_s: float = 10.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    reorder_s: float = 0.05
    corrupt: float = 0.0
    silent: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder", "corrupt"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0.0 <= v <= 1.0):
                raise FaultSpecError(f"{name} must be a probability in [0, 1], got {v!r}")
        for name in ("burst_s", "burst_every_s", "latency_s", "jitter_s", "reorder_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and 0.0 <= v <= 60.0):
                raise FaultSpecError(f"{name} must be in [0, 60] s, got {v!r}")
        if self.burst_s > 0 and self.burst_every_s <= 0:
            raise FaultSpecError("burst_every_s must be positive when burst_s is set")
        for w in self.silent:
            if len(w) != 2 or not all(math.isfinite(x) and x >= 0 for x in w):
                raise FaultSpecError(f"silent windows are [start_s, duration_s] pairs, got {w!r}")


def parse_spec(data: Any, origin: str = "spec") -> dict[str, Faults]:
    """Channel faults from a mapping ``{down, down_vehicle, down_ship, up}``."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise FaultSpecError(f"{origin}: expected a mapping of channels")
    unknown = set(data) - {"down", *CHANNELS}
    if unknown:
        raise FaultSpecError(f"{origin}: unknown channel(s): {', '.join(sorted(map(str, unknown)))}")
    out: dict[str, Faults] = {}
    for ch in ("down", *CHANNELS):
        if data.get(ch) is not None:
            out[ch] = strict_from_dict(Faults, data[ch], f"{origin}: {ch}", FaultSpecError)
    down = out.pop("down", Faults())
    return {ch: out.get(ch, down if ch.startswith("down") else Faults()) for ch in CHANNELS}


def load_spec(path: str | Path) -> dict[str, Faults]:
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise FaultSpecError(f"{path}: {exc}") from None
    return parse_spec(data, str(path))


def frame_source(packet: bytes) -> tuple[int | None, int | None]:
    """(sysid, msgid) of the first MAVLink frame of a datagram, or (None, None)."""
    if len(packet) >= 10 and packet[0] == 0xFD:
        return packet[5], packet[7] | packet[8] << 8 | packet[9] << 16
    if len(packet) >= 6 and packet[0] == 0xFE:
        return packet[3], packet[5]
    return None, None


@dataclass
class ChannelStats:
    packets: int = 0
    dropped_loss: int = 0
    dropped_burst: int = 0
    dropped_silent: int = 0
    duplicated: int = 0
    reordered: int = 0
    corrupted: int = 0
    delivered: int = 0


@dataclass
class Channel:
    """The faults of one channel, applied to one packet at a time (pure, seeded)."""

    faults: Faults
    rng: random.Random
    stats: ChannelStats = field(default_factory=ChannelStats)
    in_burst: bool = False
    last_s: float | None = None

    def offer(self, packet: bytes, now_s: float, silent_clock_s: float | None) -> list[tuple[float, bytes]]:
        """Packets to deliver, each with its vehicle-time delay, for one arriving packet."""
        f, st, rng = self.faults, self.stats, self.rng
        st.packets += 1
        if f.burst_s > 0:  # two-state Markov chain in time: good (mean burst_every_s) / bad (mean burst_s)
            dt = 0.0 if self.last_s is None else max(now_s - self.last_s, 0.0)
            mean = f.burst_s if self.in_burst else f.burst_every_s
            if rng.random() < 1.0 - math.exp(-dt / mean):
                self.in_burst = not self.in_burst
        self.last_s = now_s
        if silent_clock_s is not None and any(a <= silent_clock_s < a + d for a, d in f.silent):
            st.dropped_silent += 1
            return []
        if self.in_burst:
            st.dropped_burst += 1
            return []
        if f.loss > 0 and rng.random() < f.loss:
            st.dropped_loss += 1
            return []
        if f.corrupt > 0 and rng.random() < f.corrupt and packet:
            buf = bytearray(packet)
            for _ in range(rng.randint(1, 3)):
                buf[rng.randrange(len(buf))] ^= 1 << rng.randrange(8)
            packet = bytes(buf)
            st.corrupted += 1
        copies = 2 if f.duplicate > 0 and rng.random() < f.duplicate else 1
        st.duplicated += copies - 1
        out = []
        for _ in range(copies):
            delay = f.latency_s + (rng.uniform(0.0, f.jitter_s) if f.jitter_s > 0 else 0.0)
            if f.reorder > 0 and rng.random() < f.reorder:
                delay += f.reorder_s
                st.reordered += 1
            out.append((delay, packet))
        st.delivered += len(out)
        return out


def parse_addr(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    try:
        return host or "127.0.0.1", int(port)
    except ValueError:
        raise FaultSpecError(f"bad address {text!r}: use HOST:PORT") from None


class Relay:
    """Two UDP sockets and a schedule; ``run`` until stopped."""

    def __init__(
        self,
        listen: tuple[str, int],
        to: tuple[str, int],
        spec: dict[str, Faults],
        speedup: float = 1.0,
        seed: int = 0,
        trigger: str = "guidance",
    ):
        if not 0.1 <= speedup <= 1000:
            raise FaultSpecError(f"--speedup must be in [0.1, 1000], got {speedup}")
        self.ap_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.ap_sock.bind(listen)
        self.comp_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.comp_sock.bind((listen[0], 0))
        self.to = to
        self.ap_addr: tuple[str, int] | None = None
        self.speedup = speedup
        self.channels = {ch: Channel(spec[ch], random.Random(f"{seed}:{ch}")) for ch in CHANNELS}
        self.trigger = trigger
        self.t0_mono = time.monotonic()
        self.silent_t0_s: float | None = 0.0 if trigger == "start" else None
        self.queue: list[tuple[float, int, socket.socket, tuple[str, int], bytes]] = []
        self.seq = 0
        self.stop = False

    def now_s(self) -> float:
        """Relay time in vehicle seconds."""
        return (time.monotonic() - self.t0_mono) * self.speedup

    def handle(self, packet: bytes, from_ap: bool) -> None:
        now = self.now_s()
        sysid, msgid = frame_source(packet)
        if from_ap:
            ch = "down_ship" if sysid == SHIP_SYSID else "down_vehicle"
            sock, dest = self.comp_sock, self.to
        else:
            ch = "up"
            if self.silent_t0_s is None and msgid == SETPOINT_ID:
                self.silent_t0_s = now
            if self.ap_addr is None:
                return  # nobody to send to yet
            sock, dest = self.ap_sock, self.ap_addr
        clock = None if self.silent_t0_s is None else now - self.silent_t0_s
        for delay_s, out in self.channels[ch].offer(packet, now, clock):
            due = time.monotonic() + delay_s / self.speedup
            self.seq += 1
            heapq.heappush(self.queue, (due, self.seq, sock, dest, out))

    def flush(self) -> None:
        now = time.monotonic()
        while self.queue and self.queue[0][0] <= now:
            _, _, sock, dest, data = heapq.heappop(self.queue)
            try:
                sock.sendto(data, dest)
            except OSError:
                pass

    def run(self) -> None:
        socks = [self.ap_sock, self.comp_sock]
        while not self.stop:
            timeout = 0.05 if not self.queue else max(self.queue[0][0] - time.monotonic(), 0.0)
            try:
                ready, _, _ = select.select(socks, [], [], timeout)
            except (OSError, ValueError):
                ready = []
            for s in ready:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if s is self.ap_sock:
                    self.ap_addr = addr
                self.handle(data, s is self.ap_sock)
            self.flush()

    def stats(self) -> dict[str, Any]:
        return {ch: asdict(c.stats) for ch, c in self.channels.items()}

    def close(self) -> None:
        self.ap_sock.close()
        self.comp_sock.close()


def spec_from_args(args: argparse.Namespace) -> dict[str, Faults]:
    spec = load_spec(args.spec) if args.spec else {ch: Faults() for ch in CHANNELS}
    common = {k: v for k, v in (("loss", args.loss), ("latency_s", args.latency), ("jitter_s", args.jitter)) if v}
    if common:
        spec = {ch: replace(f, **common) for ch, f in spec.items()}
    for text in args.beacon_dropout or []:
        try:
            start, duration = (float(x) for x in text.split(":"))
        except ValueError:
            raise FaultSpecError(f"--beacon-dropout {text!r}: use START:DURATION in seconds") from None
        f = spec["down_ship"]
        spec["down_ship"] = replace(f, silent=(*f.silent, (start, duration)))
    return spec


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fault_relay", description=__doc__.splitlines()[0])
    p.add_argument("--listen", required=True, help="HOST:PORT the autopilot side sends to")
    p.add_argument("--to", required=True, help="HOST:PORT of the companion")
    p.add_argument("--spec", type=Path, help="YAML with per-channel faults")
    p.add_argument("--loss", type=float, help="random loss on every channel")
    p.add_argument("--latency", type=float, help="one-way latency on every channel, s")
    p.add_argument("--jitter", type=float, help="jitter on every channel, s")
    p.add_argument("--beacon-dropout", action="append", help="START:DURATION of beacon silence, s (repeatable)")
    p.add_argument("--trigger", choices=("guidance", "start"), default="guidance")
    p.add_argument("--speedup", type=float, default=1.0, help="the SITL's speed-up (fault times are vehicle time)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--stats-json", type=Path, help="per-channel counts, written at exit")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        spec = spec_from_args(args)
        relay = Relay(parse_addr(args.listen), parse_addr(args.to), spec, args.speedup, args.seed, args.trigger)
    except (FaultSpecError, OSError) as exc:
        print(f"fault_relay: {exc}", file=sys.stderr)
        return 2

    def _stop(signum, frame):
        relay.stop = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    try:
        relay.run()
    finally:
        relay.close()
        if args.stats_json:
            write_json_atomic(args.stats_json, relay.stats())
    return 0


__all__ = ["CHANNELS", "Channel", "Faults", "FaultSpecError", "Relay", "load_spec", "parse_spec"]

if __name__ == "__main__":
    sys.exit(main())
