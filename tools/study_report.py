"""docs/studies.md from finished ``vsqp-study`` folders: tables, figures, and which config wins.

    python -m tools.study_report [--studies runs/studies/rewards runs/studies/coefficients]
                                 [--out docs/studies.md] [--resamples 5000]

For each study: its table (median [IQR] across seeds), its box plots (episodes of all
seeds pooled, the paper's Figs. 5 and 6) and seed-spread plots, copied next to the
report. The winner is the config with the highest median success rate across seeds
(ties: lower median mean v_rel_z). Its margin over the runner-up comes with a 95 %
bootstrap interval: every trial is evaluated on the same episodes, so the resampling
draws seeds and episodes, and compares the two configs on the very same draws.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np

from vsqp_common.files import write_between, write_text_atomic

METRICS = ("v_dz", "v_rel_z", "d_xy", "ttc")
BEGIN, END = "<!-- study-report:begin -->", "<!-- study-report:end -->"


def load_trials(study_dir: Path) -> dict[str, list[list[dict]]]:
    """Per config label: one list of episode infos per seed (trials with a result only)."""
    trials = json.loads((study_dir / "trials.json").read_text())
    out: dict[str, list[list[dict]]] = {}
    for t in trials:
        if "summary" not in t:
            continue
        label = Path(t["config"]).stem
        out.setdefault(label, []).append(json.loads(Path(t["dir"], "episodes.json").read_text()))
    return out


def success_matrix(seeds: list[list[dict]]) -> np.ndarray:
    """(seeds, episodes) of 1 for a landed episode, else 0."""
    n = min(len(eps) for eps in seeds)
    return np.array([[ep["outcome"] == "landed" for ep in eps[:n]] for eps in seeds], dtype=float)


def bootstrap_margin(a: np.ndarray, b: np.ndarray, resamples: int, rng: np.random.Generator) -> tuple[float, float]:
    """95 % interval of mean success of ``a`` minus ``b`` over paired draws of seeds and episodes."""
    s = min(a.shape[0], b.shape[0])
    e = min(a.shape[1], b.shape[1])
    a, b = a[:s, :e], b[:s, :e]
    diffs = np.empty(resamples)
    for i in range(resamples):
        si = rng.integers(0, s, s)
        ei = rng.integers(0, e, e)
        diffs[i] = a[np.ix_(si, ei)].mean() - b[np.ix_(si, ei)].mean()
    lo, hi = np.percentile(diffs, [2.5, 97.5])
    return float(lo), float(hi)


def rank(table: dict) -> list[str]:
    def key(label):
        e = table[label]
        success = e["success_rate"]["median"] if e["success_rate"]["median"] is not None else -1.0
        v = e["v_rel_z"]["median"] if e["v_rel_z"]["median"] is not None else np.inf
        return (-success, v)

    return sorted(table, key=key)


def report(study_dirs: list[Path], out: Path, resamples: int = 5000) -> str:
    rng = np.random.default_rng(0)
    fig_dir = out.parent / "studies"
    fig_dir.mkdir(parents=True, exist_ok=True)
    lines = [
        "# The paper's studies: reward combinations and coefficients",
        "",
        "Each trial is a `vsqp-train` run of one config with one seed, evaluated on the same 200 `paper` "
        "episodes (the paper's test case, Eq. 19). Tables: median [inter-quartile range] across seeds of each "
        "seed's success rate and mean metrics. Regenerate with `python -m tools.study_report` after the "
        "studies (commands below).",
        "",
    ]
    for d in study_dirs:
        table = json.loads((d / "table.json").read_text())
        trials = load_trials(d)
        name = d.name
        lines += [f"## Study `{name}`", ""]
        if (d / "command.txt").exists():
            lines += [f"Run: `{(d / 'command.txt').read_text().strip()}`", ""]
        lines += [(d / "table.md").read_text().strip(), ""]
        for fig in ("box.png", "seeds.png"):
            if (d / fig).exists():
                shutil.copyfile(d / fig, fig_dir / f"{name}_{fig}")
                lines.append(f"![{name} {fig[:-4]}](studies/{name}_{fig})")
        ranked = rank(table)
        if len(ranked) >= 2 and ranked[0] in trials and ranked[1] in trials:
            win, second = ranked[0], ranked[1]
            a, b = success_matrix(trials[win]), success_matrix(trials[second])
            lo, hi = bootstrap_margin(a, b, resamples, rng)
            sw, ss = table[win]["success_rate"], table[second]["success_rate"]
            sure = "the interval excludes zero" if lo > 0 else "the interval includes zero: not a sure win"
            lines += [
                "",
                f"**Winner: `{win}`**, median success {sw['median']:.1%} across {table[win]['seeds']} seeds "
                f"(IQR {sw['q1']:.1%}-{sw['q3']:.1%}), against `{second}` at {ss['median']:.1%} "
                f"(IQR {ss['q1']:.1%}-{ss['q3']:.1%}). Margin in pooled success: "
                f"{a.mean() - b.mean():+.1%}, 95 % bootstrap interval [{lo:+.1%}, {hi:+.1%}] "
                f"(seeds and episodes resampled together, {resamples} draws): {sure}.",
            ]
            lines += ["", f"| config | pooled success | `{win}` minus it, 95 % interval |", "|---|---:|---|"]
            for other in ranked[1:]:
                if other not in trials:
                    continue
                o = success_matrix(trials[other])
                lo2, hi2 = bootstrap_margin(a, o, resamples, rng)
                lines.append(f"| {other} | {o.mean():.1%} | {a.mean() - o.mean():+.1%} [{lo2:+.1%}, {hi2:+.1%}] |")
            failed = [lbl for lbl in table if table[lbl]["seeds"] == 0 or table[lbl]["failed"]]
            if failed:
                lines.append(f"Failed trials: {', '.join(failed)} (see `trials.json`).")
        lines.append("")
    text = "\n".join(lines) + "\n"
    if not out.exists():
        write_text_atomic(out, "# The paper's studies: reward combinations and coefficients\n")
    write_between(out, BEGIN, END, lines[2:])  # what is outside the markers (a written conclusion) stays
    return text


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--studies", type=Path, nargs="+", default=[Path("runs/studies/rewards"), Path("runs/studies/coefficients")]
    )
    p.add_argument("--out", type=Path, default=Path("docs/studies.md"))
    p.add_argument("--resamples", type=int, default=5000)
    args = p.parse_args(argv)
    print(report(args.studies, args.out, args.resamples))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
