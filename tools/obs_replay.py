"""What the policy made of what the companion saw: one kept landing's guidance steps,
replayed against the SITL's truth.

    python sitl/vsqp_sitl.py --truth-log truth.csv ...        # the SITL's state at every physics step
    vsqp-companion --guidance ppo --log DIR ...               # DIR: flight.tlog, guidance.csv, summary.json
    python -m tools.obs_replay --log DIR --truth truth.csv [--policy FILE] [--json OUT]

At each guidance step of ``DIR/guidance.csv``:

- **the companion's observation**, rebuilt by feeding the tlog's received messages, in
  the order and at the wall times they arrived, through :class:`companion.app.Companion`
  (its estimators, its clock) and building it at the step's vehicle time with the
  commands logged before it. The replay is checked by the policy's command on it, which
  must be the one logged (``replayed_command_rms``; its down axis over the steps the
  network flew it, not those the file's descent law flew, ``descent_law_steps``, which
  ``guidance.csv`` marks);
- **the env's observation of the same instant**, from the truth: the vehicle and the pad
  at that vehicle time, the pad's velocity in whole cm/s, its acceleration from the env's
  ``PadAccelFilter`` fed every 0.1 s, the heave history from the truth, the same commands;
- the policy's command on each (``command_rms``: companion minus env, per axis), and what
  is left of that difference when one field of the env's observation replaces the
  companion's (``swapped``): which input moves the command;
- the down command's gain on each field (a small nudge to all its values, on the env's
  observation: 10, 50, 90 % of the steps);
- the age of the newest beacon fix at each step and the pad's vertical velocity error
  against the truth by that age (``pad_velocity_by_fix_age``).

Both files stamp rows with the wall clock, so SITL and companion must share a machine,
as the fault matrix flies them (``--keep`` keeps each landing's folder). The figures of
docs/reliability.md ("What the policy does with what it sees") come from here.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink import mavutil

from companion.app import Companion, CompanionConfig
from companion.estimator import PadAccelFilter
from companion.guidance import CREST_SAMPLE_S, Kinematics, PpoGuidance
from companion.observation import (
    ACCEL_LIMIT_NED_M_S2,
    CMD_HISTORY,
    HEAVE_LAGS_S,
    action_to_accel,
    build_observation,
    fly_horizontal,
    get_layout,
)
from companion.policy import Policy, PolicyFileError, load_policy
from tools.loop_check import LoopCheckError, read_rows, report
from vsqp_common.crest_fit import SCHEDULES, CrestTracker

AXES = "ned"
DT_S = 0.1  # the env's guidance step: its beacon fix and filter update
FIX_AGE_BINS_S = (0.0, 0.05, 0.1, 0.15, 0.25, math.inf)
GAIN_NUDGE = 0.1  # added to a field to measure the down command's gain on it
FILTER_WARMUP_S = 5.0  # the env-like pad filter runs this long on the truth before the first step


class _Silent:
    """An outbox that sends nothing: the replay only listens."""

    def __getattr__(self, name: str):
        return lambda *args, **kwargs: None


def received_messages(tlog: Path, systems: tuple[int, int]) -> list[Any]:
    """The tlog's messages from the vehicle and the ship, each with its arrival ``_timestamp``."""
    try:
        reader = mavutil.mavlink_connection(str(tlog))
    except OSError as exc:
        raise LoopCheckError(f"{tlog}: {exc.strerror}") from None
    out = []
    while (m := reader.recv_msg()) is not None:
        if m.get_type() != "BAD_DATA" and m.get_srcSystem() in systems:
            out.append(m)
    reader.close()
    if not out:
        raise LoopCheckError(f"{tlog}: no messages from systems {systems}")
    return out


def command_of(policy: Policy, obs: np.ndarray) -> np.ndarray:
    """The acceleration the ``ppo`` law sends for ``obs`` (N, size), within the limits."""
    accel = fly_horizontal(policy.horizontal, obs, action_to_accel(policy.act(obs)))
    return np.clip(accel, -ACCEL_LIMIT_NED_M_S2, ACCEL_LIMIT_NED_M_S2)


def _truth_vec(tr: dict[str, np.ndarray], name: str, t: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t, tr["t_s"], tr[f"{name}_{a}"]) for a in AXES])


def env_like_kinematics(tr: dict[str, np.ndarray], t_s: np.ndarray) -> Kinematics:
    """What the env would give the policy at vehicle times ``t_s`` (K,), from the truth."""
    beacon = lambda t: np.round(_truth_vec(tr, "pad_vel", t) * 100.0) / 100.0  # noqa: E731
    filt = PadAccelFilter((1, 3))
    pre = np.arange(t_s[0] - FILTER_WARMUP_S, t_s[0], DT_S)
    filt.reset(slice(None), beacon(pre[:1]))
    for t in pre[1:]:
        filt.update(beacon(np.array([t])), DT_S)
    pad_acc, last = np.zeros((len(t_s), 3)), pre[-1]
    for k, t in enumerate(t_s):
        pad_acc[k] = filt.update(beacon(np.array([t])), max(t - last, 1e-3))[0]
        last = t
    heave_now = np.interp(t_s, tr["t_s"], tr["pad_pos_d"])
    heave = np.column_stack([np.interp(t_s - lag, tr["t_s"], tr["pad_pos_d"]) - heave_now for lag in HEAVE_LAGS_S])
    return Kinematics(
        _truth_vec(tr, "pos", t_s),
        _truth_vec(tr, "vel", t_s),
        _truth_vec(tr, "acc", t_s),
        _truth_vec(tr, "pad_pos", t_s),
        beacon(t_s),
        pad_acc,
        heave,
    )


def replay(log_dir: Path, truth_csv: Path, policy: Policy | None = None) -> dict[str, Any]:
    """The comparison of the module docstring for one landing."""
    log_dir = Path(log_dir)
    try:
        summary = json.loads((log_dir / "summary.json").read_text())
    except (OSError, ValueError) as exc:
        raise LoopCheckError(f"{log_dir / 'summary.json'}: {exc}") from None
    if summary.get("guidance") != "ppo":
        raise LoopCheckError(f"{log_dir}: guidance {summary.get('guidance')!r}; only a ppo landing can be replayed")
    if policy is None:
        policy = load_policy(summary["policy"]) if summary.get("policy") else load_policy()
    if policy.base != "none":
        raise LoopCheckError(
            f"{policy.path}: a policy on the base law {policy.base}; the replay flies the network alone"
        )
    tr = read_rows(truth_csv, ("t_s", *(f"{q}_{a}" for q in ("pos", "vel", "acc", "pad_pos", "pad_vel") for a in AXES)))
    trace = log_dir / "guidance.csv"
    if not trace.exists() and (log_dir.parent / "guidance.csv").exists():
        trace = log_dir.parent / "guidance.csv"  # a fault-matrix landing kept: --trace beside --log
    g = read_rows(trace, ("wall_s", "t_s", *(f"cmd_{a}" for a in AXES)), optional=("descent_law",))
    cfg = CompanionConfig(guidance="ppo", accel_model=bool(summary.get("accel_model")))
    comp = Companion(cfg, PpoGuidance(policy), _Silent())
    msgs = received_messages(log_dir / "flight.tlog", (cfg.vehicle_sysid, cfg.ship_sysid))
    rtt = summary.get("round_trip_s") or 0.0
    logged = np.column_stack([g[f"cmd_{a}"] for a in AXES])
    lay = get_layout(policy.layout)
    # the commands logged before each step, newest first: what the ppo law remembers
    sent = np.zeros((len(logged), CMD_HISTORY, 3))
    for j in range(CMD_HISTORY):
        sent[j + 1 :, j] = logged[: len(logged) - j - 1]
    rows, seen_obs, fix_age, pad_err = [], [], [], []
    # the steps whose vertical axis a descent law flew, as the companion logged them (older logs: none)
    law_flew = g["descent_law"] > 0.5 if "descent_law" in g else np.zeros(len(logged), dtype=bool)
    crest = lay.has("deck_crest")
    seen_deck = CrestTracker(1, CREST_SAMPLE_S, SCHEDULES[lay.crest_fit]) if crest else None  # as PpoGuidance keeps it
    i = 0
    for k, (wall, now) in enumerate(zip(g["wall_s"], g["t_s"], strict=True)):
        while i < len(msgs) and msgs[i]._timestamp <= wall:
            comp.on_message(msgs[i], msgs[i]._timestamp)
            i += 1
        kin = comp.kinematics(now)
        if kin is not None:
            rows.append(k)
            fitted = None if seen_deck is None else seen_deck.update(-kin.pad_pos_ned_m[:, 2])
            seen_obs.append(build_observation(lay, *kin, sent[k : k + 1], np.array([DT_S * k]), deck_crest=fitted)[0])
            fix_age.append(now - comp.ship.last.t_s)
            pad_err.append(kin.pad_vel_ned_m_s[0, 2] - np.interp(now, tr["t_s"], tr["pad_vel_d"]))
        if comp.vehicle.model is not None:
            comp.vehicle.model.command(now + rtt, logged[k])
    if len(rows) < 2:
        raise LoopCheckError(f"{log_dir}: fewer than two guidance steps could be replayed")
    idx = np.array(rows)
    t = g["t_s"][idx]
    env_k = env_like_kinematics(tr, t)
    env_fitted = None
    if crest:  # the env's tracker, fed the truth's pad at the same steps
        env_deck = CrestTracker(1, CREST_SAMPLE_S, SCHEDULES[lay.crest_fit])
        env_fitted = np.zeros((len(idx), 2))
        for j, up in enumerate(-env_k.pad_pos_ned_m[:, 2]):
            env_fitted[j] = env_deck.update(np.array([up]))[0]
    env_obs = build_observation(lay, *env_k, sent[idx], DT_S * idx.astype(float), deck_crest=env_fitted)
    obs = np.array(seen_obs, dtype=np.float32)
    cmd_seen, cmd_env = command_of(policy, obs), command_of(policy, env_obs)
    rms = lambda x: dict(zip(AXES, np.sqrt(np.mean(x**2, axis=0)).round(4).tolist(), strict=True))  # noqa: E731
    replayed = cmd_seen - logged[idx]
    replayed[law_flew[idx], 2] = np.nan  # the descent law's vertical commands are not the network's
    replayed_rms = {
        a: None if np.isnan(col).all() else round(float(np.sqrt(np.nanmean(col**2))), 4)
        for a, col in zip(AXES, replayed.T, strict=True)
    }
    swapped = {}
    for name, _, _ in lay.fields:
        mixed = obs.copy()
        mixed[:, lay.slice(name)] = env_obs[:, lay.slice(name)]
        swapped[name] = rms(command_of(policy, mixed) - cmd_env)
    gains = {}  # how far the vertical command moves per unit of each field (all its values at once)
    for name, _, _ in lay.fields:
        nudged = env_obs.copy()
        nudged[:, lay.slice(name)] += GAIN_NUDGE
        g_d = (command_of(policy, nudged) - cmd_env)[:, 2] / GAIN_NUDGE
        gains[name] = [round(float(x), 3) for x in np.percentile(g_d, [10, 50, 90])]
    fix_age, pad_err = np.array(fix_age), np.array(pad_err)
    by_age = []
    for lo, hi in zip(FIX_AGE_BINS_S[:-1], FIX_AGE_BINS_S[1:], strict=True):
        sel = (fix_age >= lo) & (fix_age < hi)
        if sel.any():
            by_age.append(
                {
                    "age_s": [lo, hi if math.isfinite(hi) else None],
                    "share": round(float(sel.mean()), 4),
                    "rms_m_s": round(float(np.sqrt(np.mean(pad_err[sel] ** 2))), 4),
                }
            )
    return {
        "steps": len(idx),
        "policy": policy.path,
        "accel_model": cfg.accel_model,
        "replayed_command_rms": replayed_rms,  # the down axis over the steps the network flew it
        "descent_law_steps": int(np.count_nonzero(law_flew[idx])),
        "command_rms": rms(cmd_seen - cmd_env),
        "field_rms": {
            name: round(float(np.sqrt(np.mean((obs - env_obs)[:, lay.slice(name)] ** 2))), 4)
            for name, _, _ in lay.fields
        },
        "swapped": swapped,
        "down_command_gain_10_50_90": gains,
        "pad_velocity_by_fix_age": by_age,
    }


def format_report(r: dict[str, Any]) -> str:
    f3 = lambda d: " ".join(f"{a} {d[a]:.3f}" for a in AXES)  # noqa: E731
    f3n = lambda d: " ".join(f"{a} {'-' if d[a] is None else format(d[a], '.3f')}" for a in AXES)  # noqa: E731
    lines = [
        f"{r['steps']} guidance steps replayed (accel model {'on' if r['accel_model'] else 'off'})",
        f"replayed command against the logged one, rms m/s^2: {f3n(r['replayed_command_rms'])}"
        + (f" (down: not the descent law's {r['descent_law_steps']} steps)" if r["descent_law_steps"] else ""),
        f"policy's command, companion's observation minus the env's, rms m/s^2: {f3(r['command_rms'])}",
        "left when the env's value of one field is swapped in (rms m/s^2), and the field's own rms difference:",
    ]
    lines += [f"  {name:18s} {f3(left)}   field {r['field_rms'][name]:.3f}" for name, left in r["swapped"].items()]
    lines.append("the down command's gain on each field (per unit, 10/50/90 % of steps, the env's observation):")
    lines += [
        f"  {name:18s} {lo:+.2f} {mid:+.2f} {hi:+.2f}"
        for name, (lo, mid, hi) in r["down_command_gain_10_50_90"].items()
    ]
    lines.append("the pad's vertical velocity against the truth, by the age of the newest beacon fix:")
    for b in r["pad_velocity_by_fix_age"]:
        hi = "" if b["age_s"][1] is None else f"{b['age_s'][1] * 1000:.0f}"
        lines.append(
            f"  {b['age_s'][0] * 1000:4.0f}-{hi:>4s} ms: {b['share']:6.1%} of steps, rms {b['rms_m_s']:.3f} m/s"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m tools.obs_replay", description=" ".join(__doc__.split("\n\n")[0].split())
    )
    p.add_argument("--log", type=Path, required=True, help="the companion's --log folder of a ppo landing")
    p.add_argument("--truth", type=Path, required=True, help="the SITL's --truth-log CSV")
    p.add_argument("--policy", type=Path, help="the policy file flown (default: the one its summary names)")
    p.add_argument("--json", type=Path, help="also write the figures here")
    args = p.parse_args(argv)

    def compute() -> dict[str, Any]:
        return replay(args.log, args.truth, load_policy(args.policy) if args.policy else None)

    return report("obs_replay", compute, format_report, args.json, (PolicyFileError,))


if __name__ == "__main__":
    sys.exit(main())
