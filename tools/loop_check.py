"""How faithfully the companion sees the world and acts on it: its guidance steps against
the SITL's ground truth, one landing.

    python sitl/vsqp_sitl.py --truth-log truth.csv ...     # the SITL's state at every physics step
    vsqp-companion --log DIR ...                           # DIR/guidance.csv: every guidance step
    python -m tools.loop_check --log DIR --truth truth.csv [--json OUT]

Both files stamp each row with the wall clock (``time.time()``), so with the SITL and the
companion on one machine (as the fault matrix flies them) a guidance step is placed in
simulated time by the truth's own wall-to-simulated mapping. For each quantity the law
was given (the vehicle's position and velocity relative to the pad, its acceleration,
the pad's vertical velocity and acceleration) it prints:

- the error against the truth at the instant the step was computed (bias and rms);
- the **age**: the delay that best aligns the companion's value with the truth's
  (least squares over 0-0.5 s), and the rms left there. On a link with latency the
  state a guidance step is built on is this old; the env models it as ``obs_delay_s``.

And for the loop: the steps' spacing in simulated time, the companion's vehicle clock
against the truth, and each command's latency: from the step that computed it to the
first physics step the autopilot flew it (the env's ``action_delay_s``).

The figures of ``docs/reliability.md`` ("What the companion sees") come from here.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

from vsqp_common.files import write_json_atomic
from vsqp_common.trace import STATE_FIELDS

AXES = "ned"
MAX_AGE_S = 0.5
AGE_STEP_S = 0.005
CMD_MATCH = 1e-3  # m/s^2: a command found in the truth log (both print 6 significant digits)
CMD_SEARCH_S = 1.0  # simulated seconds after its guidance step a command is looked for


class LoopCheckError(ValueError):
    """A log that cannot be compared (missing, empty, or without the columns needed)."""


def read_rows(path: Path, need: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """The ``need`` columns of a CSV with a header, as floats, and those of ``optional`` it
    has (a log from before them lacks them); the other columns are not read."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as exc:
        raise LoopCheckError(f"{path}: {exc.strerror}") from None
    if not rows:
        raise LoopCheckError(f"{path}: no rows")
    missing = [c for c in need if c not in rows[0]]
    if missing:
        raise LoopCheckError(f"{path}: no column {', '.join(missing)}")
    try:
        return {c: np.array([float(r[c]) for r in rows]) for c in (*need, *(c for c in optional if c in rows[0]))}
    except (ValueError, TypeError) as exc:  # a blank or short row: one error, not columns of unequal length
        raise LoopCheckError(f"{path}: {exc}") from None


KIN = STATE_FIELDS


def seen_quantities(r: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The quantities a guidance law is given, from either log's columns."""
    return {
        **{f"rel_pos_{a}": r[f"pos_{a}"] - r[f"pad_pos_{a}"] for a in AXES},
        **{f"rel_vel_{a}": r[f"vel_{a}"] - r[f"pad_vel_{a}"] for a in AXES},
        **{f"acc_{a}": r[f"acc_{a}"] for a in AXES},
        **{name: r[name] for name in ("pad_vel_d", "pad_acc_d", "vel_d")},
    }


def check(guidance_csv: Path, truth_csv: Path) -> dict:
    """The comparison of one landing (see the module docstring)."""
    g = read_rows(guidance_csv, ("wall_s", "t_s", *KIN))
    tr = read_rows(truth_csv, ("wall_s", "t_s", *KIN))
    inside = (g["wall_s"] >= tr["wall_s"][0]) & (g["wall_s"] <= tr["wall_s"][-1])
    if inside.sum() < 2:
        raise LoopCheckError(f"{guidance_csv}: fewer than 2 guidance steps inside the truth log's time")
    g = {k: v[inside] for k, v in g.items()}
    t_true = np.interp(g["wall_s"], tr["wall_s"], tr["t_s"])  # simulated time of each guidance step
    seen, truth = seen_quantities(g), seen_quantities(tr)
    ages = np.arange(0.0, MAX_AGE_S + AGE_STEP_S / 2, AGE_STEP_S)
    fields = {}
    for name, value in seen.items():
        err_now = value - np.interp(t_true, tr["t_s"], truth[name])
        rms = [math.sqrt(np.mean((value - np.interp(t_true - age, tr["t_s"], truth[name])) ** 2)) for age in ages]
        best = int(np.argmin(rms))
        fields[name] = {
            "bias": float(np.mean(err_now)),
            "rms": float(math.sqrt(np.mean(err_now**2))),
            "age_s": float(ages[best]),
            "rms_at_age": float(rms[best]),
        }
    spacing = np.diff(t_true)
    clock = g["t_s"] - t_true
    latency = command_latency(g, tr, t_true)
    return {
        "steps": int(len(t_true)),
        "fields": fields,
        "step_spacing_s": _stats(spacing),
        "clock_minus_truth_s": _stats(clock),
        "command_latency_s": {**_stats(latency), "found": int(len(latency))},
    }


def command_latency(g: dict[str, np.ndarray], tr: dict[str, np.ndarray], t_true: np.ndarray) -> np.ndarray:
    """Simulated seconds from each guidance step to the first physics step that flew its
    command, searched over the next ``CMD_SEARCH_S`` (a command lost on the way is not found)."""
    sent = np.column_stack([g[f"cmd_{a}"] for a in AXES])
    flown = np.column_stack([tr[f"cmd_{a}"] for a in AXES])
    out = []
    for w, t, cmd in zip(g["wall_s"], t_true, sent, strict=True):
        j0 = int(np.searchsorted(tr["wall_s"], w))
        j1 = int(np.searchsorted(tr["t_s"], t + CMD_SEARCH_S))
        match = np.flatnonzero(np.all(np.abs(flown[j0:j1] - cmd) <= CMD_MATCH, axis=1))
        if match.size:
            out.append(tr["t_s"][j0 + match[0]] - t)
    return np.array(out)


def _stats(x: np.ndarray) -> dict[str, float | None]:
    if x.size == 0:
        return {"median": None, "p5": None, "p95": None, "max": None}
    return {
        "median": float(np.median(x)),
        "p5": float(np.percentile(x, 5)),
        "p95": float(np.percentile(x, 95)),
        "max": float(np.max(x)),
    }


def format_report(r: dict) -> str:
    ms = lambda x: "-" if x is None else f"{1000 * x:.1f}"  # noqa: E731
    lines = [
        f"{r['steps']} guidance steps",
        "",
        "| quantity | bias | rms | age (ms) | rms at that age |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, f in r["fields"].items():
        lines.append(
            f"| {name} | {f['bias']:+.4f} | {f['rms']:.4f} | {1000 * f['age_s']:.0f} | {f['rms_at_age']:.4f} |"
        )
    lines.append("")
    for key, label in (
        ("step_spacing_s", "step spacing"),
        ("clock_minus_truth_s", "companion clock minus truth"),
        ("command_latency_s", "command latency"),
    ):
        s = r[key]
        extra = f", {s['found']} of {r['steps']} commands found" if "found" in s else ""
        lines.append(
            f"{label} (ms): median {ms(s['median'])}, 5-95 % {ms(s['p5'])} to {ms(s['p95'])}, max {ms(s['max'])}{extra}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--log", type=Path, required=True, help="the companion's --log folder (guidance.csv)")
    p.add_argument("--truth", type=Path, required=True, help="the SITL's --truth-log CSV")
    p.add_argument("--json", type=Path, help="also write the figures here")
    args = p.parse_args(argv)
    return report("loop_check", lambda: check(args.log / "guidance.csv", args.truth), format_report, args.json)


def report(prog: str, compute, fmt, json_path: Path | None, errors: tuple[type[Exception], ...] = ()) -> int:
    """A report tool's ending: the figures printed (and written to ``json_path``), or one
    clear error and exit 2 for a log it cannot read."""
    try:
        r = compute()
    except (LoopCheckError, *errors) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    print(fmt(r))
    if json_path is not None:
        write_json_atomic(json_path, r)
    return 0


if __name__ == "__main__":
    sys.exit(main())
