"""MAVLink 2 signing, as both ends of our links apply it.

- The key: the SHA-256 of a passphrase (the first line of a key file), as MAVProxy's
  ``signing setup PASSPHRASE`` derives it, so a ground station can join with the same words.
- The check: pymavlink's ``check_signature`` records a packet's timestamp for its stream
  *before* it verifies the signature, so one forged packet stamped far in the future makes
  every later genuine packet of that stream look like a replay (a denial of service).
  :func:`harden` replaces it on one ``MAVLink`` object with a check that verifies the
  signature first and only then applies the replay rules: a timestamp must grow per
  ``(link id, system, component)`` stream, and a new stream must be no more than one
  minute behind our own clock.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
import types
from pathlib import Path

SIGNATURE_LEN = 6  # bytes of truncated SHA-256 at the end of a signed frame
TIMESTAMP_LEN = 6  # 48-bit timestamp, 10 microsecond units since 2015-01-01
NEW_STREAM_SLACK = 60 * 100_000  # one minute in timestamp units


class KeyFileError(ValueError):
    """A signing key file that cannot be used; the message names the file."""


def passphrase_key(passphrase: str) -> bytes:
    if not passphrase.strip():
        raise ValueError("empty signing passphrase")
    return hashlib.sha256(passphrase.strip().encode()).digest()


def read_key_file(path: str | Path) -> bytes:
    """The 32-byte key from the first line of ``path``."""
    try:
        lines = Path(path).read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise KeyFileError(f"{path}: cannot read a signing passphrase ({exc})") from None
    if not lines or not lines[0].strip():
        raise KeyFileError(f"{path}: empty signing passphrase")
    return passphrase_key(lines[0])


def frame_timestamp(msgbuf: bytes) -> int:
    """The 48-bit signing timestamp of a signed frame."""
    ts = msgbuf[-(SIGNATURE_LEN + TIMESTAMP_LEN) : -SIGNATURE_LEN]
    low, high = struct.unpack("<IH", bytes(ts))
    return low | (high << 32)


def _check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    signing = self.signing
    digest = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-SIGNATURE_LEN])).digest()[:SIGNATURE_LEN]
    if not hmac.compare_digest(digest, bytes(msgbuf[-SIGNATURE_LEN:])):
        return False  # forged or corrupted: it changes nothing
    link_id = msgbuf[-(SIGNATURE_LEN + TIMESTAMP_LEN + 1)]
    timestamp = frame_timestamp(msgbuf)
    stream = (link_id, src_system, src_component)
    last = signing.stream_timestamps.get(stream)
    if last is not None and timestamp <= last:
        signing.replay_count = getattr(signing, "replay_count", 0) + 1
        return False  # a replay of an older packet
    if last is None and timestamp + NEW_STREAM_SLACK < signing.timestamp:
        signing.replay_count = getattr(signing, "replay_count", 0) + 1
        return False  # a new stream that starts in the past: a replay from an old session
    signing.stream_timestamps[stream] = timestamp
    signing.timestamp = max(signing.timestamp, timestamp)
    return True


def _refuse_unsigned(mav, msg_id: int) -> bool:
    return False  # pymavlink counts the refusal (``reject_count``) only when a callback says no


def harden(mav) -> None:
    """Make ``mav`` (a pymavlink ``MAVLink`` object with signing set up) verify first and
    refuse, and count, every unsigned packet."""
    mav.signing.replay_count = 0
    mav.signing.allow_unsigned_callback = _refuse_unsigned
    mav.check_signature = types.MethodType(_check_signature, mav)


def counters(mav) -> dict[str, int]:
    """Signing counters of one ``MAVLink`` object (all zero when signing is off).

    pymavlink counts a failed signature in ``badsig_count`` and again in ``reject_count``
    (the callback refuses it too); an unsigned packet only in ``reject_count``."""
    s = mav.signing
    bad = int(getattr(s, "badsig_count", 0))
    replays = int(getattr(s, "replay_count", 0))
    return {
        "good_signatures": int(getattr(s, "goodsig_count", 0)),
        "bad_signatures": bad - replays,
        "replays": replays,
        "unsigned_rejected": int(getattr(s, "reject_count", 0)) - bad,
    }
