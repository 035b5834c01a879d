"""Crash-safe outputs: a reader sees the old file or the new one, never half of one."""

from __future__ import annotations

import json
import os
import shlex
from pathlib import Path
from typing import Any


def write_text_atomic(path: str | Path, text: str, durable: bool = True) -> Path:
    """Write ``text`` to a temp file beside ``path``, fsync it, then rename it over ``path``.

    ``durable=False`` skips the fsync, for a file rewritten while a real-time loop waits on
    it (the SITL's report at each touchdown): a reader, and a process killed after the
    rename, still see the old file or the new one whole; only a power cut may lose the
    latest. Under disk load an fsync took 1.3 s, a stall the loop then made up flat out."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        if durable:
            os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def write_json_atomic(path: str | Path, data: Any, indent: int | None = 2, durable: bool = True) -> Path:
    return write_text_atomic(path, json.dumps(data, indent=indent, default=str) + "\n", durable)


def write_between(path: str | Path, begin: str, end: str, lines: list[str]) -> Path:
    """Replace what lies between two marker lines of a text file (appended if missing)."""
    path = Path(path)
    text = path.read_text() if path.exists() else ""
    if begin not in text or end not in text:
        text = text.rstrip("\n") + f"\n\n{begin}\n{end}\n"
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return write_text_atomic(path, head + "\n".join([begin, *lines, end]) + tail)


def write_table_between(path: str | Path, begin: str, end: str, module: str, argv: list[str], rows: list[str]) -> Path:
    """A tool's markdown table between two marker lines, under the command that made it
    (``python -m MODULE ARGV``, shell-quoted)."""
    command = shlex.join(["python", "-m", module, *argv])
    return write_between(path, begin, end, [f"Reproduce: `{command}`", "", *rows])
