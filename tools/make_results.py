"""Write ``docs/results.md``: the Table 2 layout for every guidance law on every scenario.

    python -m tools.make_results [--policy companion/policies/default.npz] [--episodes 200]
        [--seed 0] [--records runs/ship] [--train-run runs/default ...] [--studies runs/studies]

Each row is a fresh ``vsqp-eval`` run (``training.eval_cli.run``): ppo, pid-rel and
pid-abs on the same episodes of (a) the paper's test case, (b) each measured record
(``make data`` imports them into ``runs/ship/``), (c) WMO sea states 3, 4 and 5. The
per-scenario JSON summaries and figures go to ``docs/results/``. Training cost comes
from the training runs' ``eval.json``, or where a run folder is not in this checkout
(``runs/`` is not committed) from ``docs/training_cost.json``, the record of its figures.
Study tables are copied in if present; where the studies are not in this checkout their
sections are carried over from the previous ``docs/results.md``, marked so: only a
retraining could measure them again.

Touchdowns are judged at the first 100 Hz physics step at the landing height (``vsqp-eval
--judge contact``, the default); ``--judge step-end`` gives the figures before 2026-12-16.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
import sys
from pathlib import Path

from companion.app import CompanionConfig
from companion.docking import WaveDock
from companion.guidance import PidAbs, PidRel, make_descent
from companion.policy import load_policy
from training.eval_cli import run as eval_run
from training.evaluate import JUDGES
from vsqp_common.files import write_json_atomic

GUIDANCE = ("ppo", "pid-rel", "pid-abs")
WATCH_S = CompanionConfig.dock_watch_s  # the deck the companion's approach hover watches before the descent
WATCHED = f"ppo watched {WATCH_S:g} s"  # the shipped file as the companion flies it (vsqp-eval --watch-s)
METRIC_ROWS = (("v_dz", "v_dz (m/s)"), ("v_rel_z", "v_rel_z (m/s)"), ("d_xy", "d_xy (m)"), ("ttc", "ttc (s)"))


def fmt(x) -> str:
    return "-" if x is None else f"{x:.4f}"


def success_interval(s: dict) -> str:
    """The success rate's 95 % Wilson interval over the summary's episodes, in percent: 200
    episodes tell 87 % from 93 % but not 98.5 % from 99 %."""
    from scipy.stats import binomtest

    n = s["episodes"]
    if not n:
        return "-"
    ci = binomtest(s["outcomes"]["landed"], n).proportion_ci(0.95, method="wilson")
    return f"{100 * ci.low:.1f}-{100 * ci.high:.1f} %"


def table(summaries: dict[str, dict]) -> list[str]:
    lines = ["| label | min | max | mean | std | median |", "|---|---:|---:|---:|---:|---:|"]
    for key, name in METRIC_ROWS:
        for g, s in summaries.items():
            st = s[key]
            lines.append(
                f"| {g} {name} | {fmt(st['min'])} | {fmt(st['max'])} | {fmt(st['mean'])} | "
                f"{fmt(st['std'])} | {fmt(st['median'])} |"
            )
    lines.append("")
    lines.append("| guidance | success | its 95 % interval | outcomes |")
    lines.append("|---|---:|---:|---|")
    for g, s in summaries.items():
        outcomes = ", ".join(f"{k} {v}" for k, v in s["outcomes"].items() if v)
        lines.append(f"| {g} | {100 * s['success_rate']:.1f} % | {success_interval(s)} | {outcomes} |")
    return lines


def target_table(all_summaries: dict[str, dict], stages: list[dict] | None = None) -> list[str]:
    """The issue's targets for ppo, measured here: met or missed, with the figure; with the
    shipped file's training ``stages`` (:func:`training_stages`), its cost from scratch too."""
    rows = ["| scenario | target | measured (ppo) | |", "|---|---|---:|---|"]

    def row(scenario, what, value, ok):
        rows.append(f"| `{scenario}` | {what} | {value} | {'met' if ok else '**missed**'} |")

    for scenario, s in all_summaries.items():
        for label, prefix in (("ppo", ""), (WATCHED, f"{WATCHED}: ")):
            if label not in s:
                continue
            ppo, pid = s[label], s["pid-rel"]
            rate = f"{100 * ppo['success_rate']:.1f} % ({success_interval(ppo)})"
            if scenario.startswith("seastate"):
                row(scenario, f"{prefix}success >= 95 %", rate, ppo["success_rate"] >= 0.95)
                ratio = (pid["v_rel_z"]["mean"] or 0) / (ppo["v_rel_z"]["mean"] or float("inf"))
                row(scenario, f"{prefix}mean v_rel_z 3x lower than pid-rel", f"{ratio:.2f}x", ratio >= 3.0)
                continue
            row(scenario, f"{prefix}success >= 99 %", rate, ppo["success_rate"] >= 0.99)
            mean_v, max_v = ppo["v_dz"]["mean"], ppo["v_dz"]["max"]
            row(scenario, f"{prefix}mean v_dz <= 0.05 m/s", fmt(mean_v), (mean_v or 9) <= 0.05)
            row(scenario, f"{prefix}max v_dz <= 0.15 m/s", fmt(max_v), (max_v or 9) <= 0.15)
            row(scenario, f"{prefix}mean d_xy <= 0.05 m", fmt(ppo["d_xy"]["mean"]), (ppo["d_xy"]["mean"] or 9) <= 0.05)
            row(scenario, f"{prefix}mean ttc <= 15 s", fmt(ppo["ttc"]["mean"]), (ppo["ttc"]["mean"] or 99) <= 15)
    if stages:
        wall = sum(r["wall_s"] for r in stages)
        what = (
            "the shipped file trained from scratch in <= 15 min (training time: start-up, trim, evaluation not counted)"
        )
        row("training", what, f"{wall / 60:.1f} min", wall <= 15 * 60)
    return rows


def baseline_gains() -> list[str]:
    """The PID baselines' gains as shipped (their dataclass defaults), one line each."""
    lines = []
    for law in (PidRel, PidAbs):
        gains = {f.name: f.default for f in dataclasses.fields(law) if f.name not in ("n", "name")}
        lines.append(f"- `{law.name}`: " + ", ".join(f"`{k}` {v}" for k, v in gains.items()))
    return lines


def previous_sections(path: Path) -> dict[str, list[str]]:
    """The ``## `` sections of an earlier report, title -> body lines (empty if none)."""
    sections: dict[str, list[str]] = {}
    try:
        text = path.read_text()
    except OSError:
        return sections
    title = None
    for line in text.splitlines():
        if line.startswith("## "):
            title = line[3:]
            sections[title] = []
        elif title is not None:
            sections[title].append(line)
    return sections


def carried(title: str, body: list[str], why: str) -> list[str]:
    """A section of the previous report, marked as carried over (why: what is missing)."""
    note = f"*Carried over from the previous report, not measured again: {why}.*"
    body = [line for line in body if line != note]  # carried before: marked once, not once a run
    while body and not body[-1].strip():
        body = body[:-1]
    while len(body) > 1 and not body[0].strip() and not body[1].strip():
        body = body[1:]
    return ["", f"## {title}", "", note] + body


COST_FILE = "training_cost.json"


def training_stages(train_runs: list[Path], record: Path) -> list[dict]:
    """Each training run's cost (env steps, wall seconds, command), in order: from its
    ``eval.json`` where the run folder is here, else from ``record``, the committed copy
    of the runs' own figures (written back with what the folders gave). Empty if a run
    is in neither."""
    try:
        known = {r["run"]: r for r in json.loads(record.read_text())}
    except (OSError, ValueError):
        known = {}
    stages = []
    for run in train_runs:
        try:
            summary = json.loads((run / "eval.json").read_text())
        except OSError:
            if str(run) not in known:
                return []
            stages.append({**known[str(run)], "from_record": True})
            continue
        stage = {"run": str(run), "steps": summary["steps_this_run"], "wall_s": summary["wall_s"]}
        stages.append({**stage, "command": _command(run), "from_record": False})
    write_json_atomic(record, [{k: v for k, v in r.items() if k != "from_record"} for r in stages])
    return stages


def _command(run: Path) -> str:
    """The command a training run was started with (its ``command.txt``), as markdown."""
    try:
        command = (run / "command.txt").read_text().strip()
    except OSError:
        return f"(no command.txt in {run})"
    here = f"{Path.cwd()}/"
    words = [w.removeprefix(here) for w in command.split()]  # this checkout's paths, relative
    command = " ".join(words)
    if "--out" in words[:-1] and Path(words[words.index("--out") + 1]).resolve() != run.resolve():
        return f"`{command}` (its output since renamed {run})"
    return f"`{command}`"


def describe_law(law) -> str:
    """One descent law of a policy file, in a phrase for the report's Policy line."""
    if isinstance(law, WaveDock):
        text = (
            f"`companion.docking.{type(law).__name__}`: a model-predictive touchdown in the next trough of a deck "
            f"whose two-harmonic fit forecasts {law.test_s:g} s within {law.predictable_m:g} m rms"
        )
        if math.isfinite(law.long_predictable_m):
            text += f" and {law.long_test_s:g} s within {law.long_predictable_m:g} m"
        if law.min_sigma_m > 0:
            text += f", its heave deviating at least {law.min_sigma_m:g} m"
        if law.slow_accel_m_s2 > 0:
            text += f" (at any phase where it accelerates under {law.slow_accel_m_s2:g} m/s^2)"
        if math.isfinite(law.max_start_gap_m):
            text += f", started within {law.max_start_gap_m:g} m of touchdown"
        if law.start_rising:
            text += " (also while the deck still rises, for the trough after its crest)"
        if law.follow:
            text += (
                f"; a deck that fit refuses but an order-{law.follow_order} linear predictor forecasts "
                f"{law.follow_test_s:g} s within {law.follow_predictable_m:g} m (the median of its last "
                f"{law.follow_sustain} tests), moving at least {law.follow_min_sigma_m:g} m and not accelerating over "
                f"{law.follow_max_accel_m_s2:g} m/s^2, is followed down on that forecast, closing at "
                f"{law.follow_close_m_s:g} m/s on average"
            )
        if law.watch_s > 0:
            text += f"; over MAVLink it is given the {law.watch_s:g} s of deck seen before the descent"
        return text
    return (
        f"`companion.guidance.{type(law).__name__}`: a braking curve to {law.handover_m:g} m over a deck "
        f"whose heave deviates less than {law.calm_sigma_m:g} m"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", type=Path, default=Path("companion/policies/default.npz"))
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--records", type=Path, default=Path("runs/ship"))
    p.add_argument(
        "--train-run",
        type=Path,
        nargs="+",
        # the shipped file's runs, from scratch at its commit, alone (docs/training_log.md, 2026-12-17, eighth session)
        default=[Path("runs/s22/repro68") / name for name in ("crest", "crest_tune", "crest_contact")],
        help="the training run directories of the policy, in order (their costs add up)",
    )
    p.add_argument("--out", type=Path, default=Path("docs"))
    p.add_argument("--studies", type=Path, default=Path("runs/studies"), help="vsqp-study output folders")
    p.add_argument("--judge", choices=JUDGES, default="contact", help="where a touchdown is judged (vsqp-eval's)")
    args = p.parse_args(argv)
    before = previous_sections(args.out / "results.md")
    judged = (
        "judged at its first instant on 100 Hz physics steps, `--judge contact`. Before 2026-12-16 the "
        "reports judged it at the end of the 0.1 s guidance step, which reads impacts about 0.07 m/s soft"
        if args.judge == "contact"
        else "judged at the end of the 0.1 s guidance step (`--judge step-end`: about 0.07 m/s soft)"
    )

    scenarios = [("paper", "(a) the paper's test case (Eq. 19)")]
    for rec in sorted(args.records.glob("*.csv")):
        scenarios.append((f"csv:{rec}", f"(b) measured record `{rec.name}`"))
    scenarios += [(f"seastate:{k}", f"(c) spectral sea, WMO sea state {k}") for k in (3, 4, 5)]

    fig_dir = args.out / "results"
    lines = ["# Results: the shipped policy against the paper's PID baselines", ""]
    shipped = load_policy(args.policy)
    trim = shipped.trim_rel_pos_m
    trimmed = f", horizontal trim N {trim[0]:+.4f} E {trim[1]:+.4f} m (`training/trim.py`)" if any(trim) else ""
    law = make_descent(shipped.descent, 1)
    if law is not None:  # flight laws, not the network's: the report says they flew
        parts = "; ".join(describe_law(x) for x in getattr(law, "laws", [law]))
        trimmed += f", descent law `{law.name}` ({parts}; `training/descent.py`)"
    lines.append(
        f"Policy: `{args.policy}`{trimmed}. {args.episodes} episodes per scenario, seed {args.seed}; every "
        "guidance law meets the same episodes. Metrics as DESIGN.md (touchdown at <= 0.1 m above "
        f"the pad, {judged}. Statistics over every episode that touched down, crashes included)."
    )
    lines.append("")
    lines.append(
        "Reproduce: `make data && python -m tools.make_results`; one row: "
        f"`vsqp-eval --guidance ppo --scenario paper --episodes {args.episodes} --seed {args.seed} "
        f"--judge {args.judge} --json out.json`."
    )
    lines += [
        "",
        f"The rows `{WATCHED}` fly the shipped file as the companion flies it: its approach hover watches "
        f"the deck {WATCH_S:g} s before the descent and gives it to the dock (`dock_watch_s`; "
        f"`vsqp-eval --watch-s {WATCH_S:g}`). The gym's episodes, as in training, start with nothing watched; "
        "the issue's targets are judged on those (`ppo`), and on the watched rows beside them.",
    ]
    followers = [x for x in getattr(law, "laws", [law]) if isinstance(x, WaveDock) and x.follow]
    if followers:
        lines += [
            "",
            "Over the spectral sea states the dock follows most decks down (`follow`). Their decks are "
            "noise-free sums of harmonics, seen in the beacon's whole millimetres of height; its linear predictor "
            "forecasts them within 2 cm over 1 s. With 1 and 3 mm of noise on top it follows fewer (sea state 4: "
            "mean v_rel_z 0.20 and 0.25 against 0.15, the network 0.29; docs/training_log.md, "
            '"Following a sea\'s deck"). On the measured records it follows few decks.',
        ]
    lines += [
        "",
        "The baselines' gains (`companion/guidance.py`), chosen by `python -m tools.tune_baselines` on the "
        "training ship distribution only, judged as here:",
        "",
        *baseline_gains(),
    ]
    all_summaries = {}
    for scenario, title in scenarios:
        tag = scenario.replace("csv:", "").replace("/", "_").replace(":", "_").replace(".csv", "")
        summaries = {}
        for g in (*GUIDANCE, WATCHED):
            guidance = f"ppo:{args.policy}" if g in ("ppo", WATCHED) else g
            s = eval_run(
                guidance,
                scenario,
                args.episodes,
                args.seed,
                fig_dir / f"{tag}_{g.replace(' ', '_')}.json",
                plots=fig_dir / f"{tag}_{g}" if g in ("ppo", "pid-rel") else None,
                judge=args.judge,
                watch_s=WATCH_S if g == WATCHED else 0.0,
            )
            summaries[g] = s
            print(
                f"{scenario:<32} {g:<8} success {100 * s['success_rate']:5.1f} %  "
                f"v_dz mean {fmt(s['v_dz']['mean'])} max {fmt(s['v_dz']['max'])}  "
                f"v_rel_z mean {fmt(s['v_rel_z']['mean'])}",
                flush=True,
            )
        all_summaries[scenario] = summaries
        lines += ["", f"## {title}", "", f"Scenario `{scenario}`.", ""] + table(summaries)
        ratio = None
        if summaries["ppo"]["v_rel_z"]["mean"] and summaries["pid-rel"]["v_rel_z"]["mean"]:
            ratio = summaries["pid-rel"]["v_rel_z"]["mean"] / summaries["ppo"]["v_rel_z"]["mean"]
            lines += ["", f"Mean `v_rel_z`: pid-rel / ppo = {ratio:.2f}."]
        lines += [
            "",
            f"![ppo trajectories](results/{tag}_ppo/trajectories.png)",
            f"![pid-rel trajectories](results/{tag}_pid-rel/trajectories.png)",
        ]
    stages = training_stages(args.train_run, args.out / COST_FILE)
    if stages:
        steps = sum(r["steps"] for r in stages)
        wall = sum(r["wall_s"] for r in stages)
        parts = " + ".join(f"{r['steps']:,} steps in {r['wall_s']:.0f} s" for r in stages)
        recorded = [r["run"] for r in stages if r["from_record"]]
        lines += [
            "",
            "## Training cost",
            "",
            f"{steps:,} env steps in {wall:.0f} s wall ({steps / wall:,.0f} steps/s) on this 2-core machine "
            f"({parts}; run directories {', '.join(r['run'] for r in stages)}). "
            "Reproduce from scratch, in order: "
            + "; then ".join(r["command"] for r in stages)
            + ". The shipped file is the last run's `policy.npz`, trimmed (`python -m training.trim --policy "
            "FILE`, 12 s). The runs "
            "were made at the commit that docs/training_log.md names for the shipped file; at this commit "
            "`vsqp-train --config training/configs/shipped.chain.yaml` runs the same recipe in one command. "
            "Since the crest fit's rewrite it gives a sibling of the shipped file, not the file "
            '(docs/training_log.md, "The shipped recipe run again on the faster fit").',
        ]
        if recorded:
            lines += [
                "",
                f"The figures of {', '.join(recorded)} come from `docs/{COST_FILE}`, the record of those runs "
                "(their folders are not in this checkout).",
            ]
    rows = [
        (f, json.loads(f.read_text()))
        for f in (args.out / "agreement.json", args.out / "agreement_x10.json")
        if f.exists()
    ]
    if rows:
        lines += [
            "",
            "## SITL loop against the offline evaluation",
            "",
            "`python -m tools.agreement --record runs/ship/usv.csv --episodes 50 --speedup K --json FILE`: the "
            "companion over MAVLink against the SITL (6th-order model, 100 Hz physics), and `vsqp-eval` "
            "(4th-order model) on the same record, 50 episodes each.",
            "",
            "Each SITL landing is judged by the SITL's truth as `vsqp-eval` judges an episode: at the first "
            "instant over the deck and within 0.1 m of the pad (the env's touchdown, the paper's landing "
            "condition), its `ttc` from the first guidance step. The row *at contact* is the physical "
            "touchdown below that. Files written before 2026-12-25 have no such rows: their SITL row is the "
            "companion's own estimate of its contact, which read the SITL's soft touchdowns late, as the "
            "deck carried the vehicle (0.00 against a truth of 0.09 m/s, 2026-12-25).",
            "",
            "| file | policy | speed-up | loop | success | mean v_rel_z | mean v_dz | mean ttc | gap in mean v_rel_z |",
            "|---|---|---:|---|---:|---:|---:|---:|---:|",
        ]
        shipped_digest = shipped.identity
        for f, a in rows:
            judged = "sitl_contact" in a  # by the SITL's truth (2026-12-25 on); before, the companion's estimate
            loops = [("SITL + companion, its own estimate", "sitl", "gap_v_rel_z")]
            if judged:
                loops = [
                    ("SITL + companion, at 0.1 m", "sitl", "gap_v_rel_z"),
                    ("SITL + companion, at contact", "sitl_contact", "gap_v_rel_z_contact"),
                ]
            for name, key, gap_key in (*loops, ("vsqp-eval", "eval", None)):
                x = a[key]
                gap = f"{a[gap_key]:+.3f}" if gap_key and a.get(gap_key) is not None else ""
                speedup = f"{a['speedup']:g}" if key == "sitl" and "speedup" in a else ""
                flown = "this one" if a.get("policy_digest") == shipped_digest else "**an earlier one**"
                lines.append(
                    f"| `{f.name}` | {flown if key == 'sitl' else ''} | {speedup} | {name} | "
                    f"{100 * x['success_rate']:.1f} % | {fmt(x['v_rel_z']['mean'])} | {fmt(x['v_dz']['mean'])} | "
                    f"{fmt(x['ttc']['mean'])} | {gap} |"
                )
        lines += [
            "",
            "`agreement.json` flies the SITL in real time (`--speedup 1`), `agreement_x10.json` at `--speedup "
            "10`: a faster SITL stretches every wall-clock delay of the loop (docs/reliability.md). At "
            "`--speedup 50` (`python -m tools.agreement --episodes 20 --speedup 50`) it landed 14 of 20, with 3 "
            "crashes and 3 aborts, and a mean v_rel_z of 0.33 m/s against `vsqp-eval`'s 0.13 on the same 20: "
            "there each wall-clock delay counts fifty times. Until the companion's clock followed a SITL that "
            "cannot keep its speed-up, every landing there ended in an abort on a falsely stale state (4 of 4, "
            "2026-12-16). On the paper's model compare the clean-link cell of `docs/reliability.md` with (a) "
            "above. The policy column says whether the file was flown with the shipped policy (its config "
            "digest, trim and descent law, which `tools.agreement` records) or an earlier one: a real-time run "
            "of 50 landings took 1,177 s on 2026-12-17.",
        ]
        if any("judge" not in a["eval"] for _, a in rows):
            note = "The `vsqp-eval` rows of a file without a `judge` field judge the touchdown at the step's end."
            lines += ["", note]
    studies = sorted(d for d in args.studies.glob("*") if (d / "table.md").exists()) if args.studies.exists() else []
    if not studies:
        why = (
            f"the study folders ({args.studies}) are not in this checkout. Its policies were evaluated with "
            "the touchdown judged at the step's end"
        )
        for title, body in before.items():
            if title.startswith("Study "):
                lines += carried(title, body, why)
    for study_dir in studies:
        lines += ["", f"## Study `{study_dir.name}`", "", (study_dir / "table.md").read_text().strip()]
        if (study_dir / "box.png").exists():
            fig_dir.mkdir(parents=True, exist_ok=True)
            shutil.copy(study_dir / "box.png", fig_dir / f"study_{study_dir.name}.png")
            lines += ["", f"![study {study_dir.name}](results/study_{study_dir.name}.png)"]
    lines[3:3] = (
        ["", "## Against the targets", ""]
        + target_table(all_summaries, stages)
        + [
            "",
            "A success rate comes with its 95 % Wilson interval over the episodes (scipy's `binomtest`); "
            "the verdict is on the rate itself.",
        ]
        + ["", "What was tried to get there, and what each attempt gave: [training_log.md](training_log.md).", ""]
    )
    (args.out / "results.json").write_text(json.dumps(all_summaries, indent=2))
    (args.out / "results.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out / 'results.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
