"""`vsqp-study`: train and evaluate a list of configs over several seeds, then compare.

    vsqp-study --study training/studies/rewards.yaml [--out runs/studies/rewards] [--workers 2]
               [--total-timesteps N] [--seeds 0,1,2] [--ray auto|ADDRESS]

The study YAML::

    name: rewards
    configs: [training/configs/r1.yaml, ...]   # training configs (see vsqp-train)
    seeds: [0, 1, 2]
    total_timesteps: 3000000                   # optional: overrides each config's budget
    workers: 2                                 # local processes
    eval: {scenario: paper, episodes: 200, seed: 1000000}

Each trial (config x seed) is a ``vsqp-train`` run directory under the study folder;
a trial whose ``eval.json`` exists is skipped, so a study resumes where it stopped.
Every trial is evaluated on the very same episodes. Trials run in local processes by
default, or as Ray tasks with ``--ray`` (:mod:`training.ray_backend`, the ``ray`` extra).
The study writes ``table.md`` and ``table.json`` (per config: median and inter-quartile
range across seeds of each metric), ``box.png`` (episodes of all seeds pooled per
config: the paper's Figs. 5 and 6) and ``seeds.png`` (each seed's mean per config, with
the median and inter-quartile range across seeds: the seed spread).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from training.train import ConfigError, load_train_config
from vsqp_common.config import strict_from_dict
from vsqp_common.files import write_json_atomic, write_text_atomic


@dataclass(frozen=True)
class EvalSpec:
    scenario: str = "paper"
    episodes: int = 200
    seed: int = 1_000_000


@dataclass(frozen=True)
class Study:
    name: str
    configs: tuple[str, ...]
    seeds: tuple[int, ...] = (0,)
    total_timesteps: int | None = None
    workers: int = 2
    eval: EvalSpec = field(default_factory=EvalSpec)


def load_study(path: Path) -> Study:
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: {exc}") from None
    study = strict_from_dict(Study, data, str(path), ConfigError)
    for cfg in study.configs:
        load_train_config(cfg)  # fail early, naming the bad file
    return study


def _read(path: Path) -> str:
    try:
        return path.read_text()
    except OSError:
        return ""


def trial_name(config: str, seed: int) -> str:
    return f"{Path(config).stem}_s{seed}"


def run_trial(config: str, seed: int, out: Path, total_timesteps: int | None, ev: EvalSpec) -> dict[str, Any]:
    """Train one config with one seed (skipped if already done) and evaluate its policy."""
    from training.evaluate import run_episodes, scenario_config, summarise
    from training.train import run

    done = out / "eval.json"
    if not done.exists():
        out.mkdir(parents=True, exist_ok=True)  # one line per training attempt: the process that ran it
        write_text_atomic(out / "attempts.log", _read(out / "attempts.log") + f"{os.getpid()}\n")
        cfg = load_train_config(config)
        run_cfg = replace(
            cfg.run,
            seed=seed,
            eval_scenarios=(ev.scenario,),
            eval_episodes=ev.episodes,
            eval_seed=ev.seed,
            **({"total_timesteps": total_timesteps} if total_timesteps else {}),
        )
        cfg = replace(cfg, run=run_cfg)
        run(cfg, out, progress_bar=False, command=f"vsqp-study trial {config} seed {seed}")
    cfg = load_train_config(out / "config.yaml")
    infos, _ = run_episodes(f"ppo:{out / 'policy.npz'}", scenario_config(ev.scenario, cfg.env), ev.episodes, ev.seed)
    write_json_atomic(out / "episodes.json", infos, indent=None)
    return {
        "config": config,
        "seed": seed,
        "dir": str(out),
        "summary": summarise(infos, guidance=f"ppo:{out / 'policy.npz'}", scenario=ev.scenario, seed=ev.seed),
    }


def _trial_safe(args) -> dict[str, Any]:
    config, seed, out, steps, ev = args
    try:
        return run_trial(config, seed, out, steps, ev)
    except Exception as exc:  # a crashed trial is reported, never silently lost
        return {
            "config": config,
            "seed": seed,
            "dir": str(out),
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(),
        }


def local_backend(jobs: list[tuple], workers: int) -> list[dict[str, Any]]:
    if workers <= 1:
        return [_trial_safe(job) for job in jobs]
    results = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(_trial_safe, job) for job in jobs]
        for fut in as_completed(futures):
            results.append(fut.result())
    return results


def _iqr_stats(values: list[float]) -> dict[str, float | None]:
    v = np.array([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if v.size == 0:
        return {"median": None, "q1": None, "q3": None}
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {"median": float(med), "q1": float(q1), "q3": float(q3)}


def compare(results: list[dict[str, Any]], study: Study, out: Path) -> dict[str, Any]:
    """Per config, across seeds: median and IQR of success rate and each metric's mean."""
    from training.plots import box_plots, seed_spread_plot

    table: dict[str, Any] = {}
    pooled: dict[str, list] = {}
    for config in study.configs:
        rows = [r for r in results if r["config"] == config and "summary" in r]
        label = Path(config).stem
        entry = {"seeds": len(rows), "failed": [r for r in results if r["config"] == config and "error" in r]}
        entry["success_rate"] = _iqr_stats([r["summary"]["success_rate"] for r in rows])
        for key in ("v_dz", "v_rel_z", "d_xy", "ttc"):
            entry[key] = _iqr_stats([r["summary"][key]["mean"] for r in rows])
            entry[key + "_max"] = _iqr_stats([r["summary"][key]["max"] for r in rows])
        table[label] = entry
        pooled[label] = [ep for r in rows for ep in json.loads(Path(r["dir"], "episodes.json").read_text())]
    write_json_atomic(out / "table.json", table)

    def cell(s):
        if s["median"] is None:
            return "-"
        return f"{s['median']:.3f} [{s['q1']:.3f}, {s['q3']:.3f}]"

    lines = [
        f"Study `{study.name}`: {len(study.seeds)} seed(s) per config, evaluated on {study.eval.episodes} "
        f"`{study.eval.scenario}` episodes (seed {study.eval.seed}). Median [IQR] across seeds of each "
        "seed's mean.",
        "",
        "| config | seeds | success | v_dz | v_dz max | v_rel_z | d_xy | ttc |",
        "|---|---:|---|---|---|---|---|---|",
    ]
    for label, e in table.items():
        lines.append(
            f"| {label} | {e['seeds']} | {cell(e['success_rate'])} | {cell(e['v_dz'])} | "
            f"{cell(e['v_dz_max'])} | {cell(e['v_rel_z'])} | {cell(e['d_xy'])} | {cell(e['ttc'])} |"
        )
    write_text_atomic(out / "table.md", "\n".join(lines) + "\n")
    if any(pooled.values()):
        box_plots(pooled, out / "box.png", title=f"study {study.name} on {study.eval.scenario}")
        per_seed = {
            Path(c).stem: {
                k: [r["summary"][k]["mean"] for r in results if r["config"] == c and "summary" in r]
                for k in ("v_dz", "d_xy", "ttc")
            }
            for c in study.configs
        }
        seed_spread_plot(per_seed, out / "seeds.png", title=f"study {study.name}: spread across seeds")
    return table


def run_study(
    study: Study, out: Path, workers: int | None = None, total_timesteps: int | None = None, backend=local_backend
) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    steps = total_timesteps or study.total_timesteps
    jobs = [
        (cfg, seed, out / trial_name(cfg, seed), steps, study.eval) for cfg in study.configs for seed in study.seeds
    ]
    results = backend(jobs, workers or study.workers)
    write_json_atomic(out / "trials.json", results)
    table = compare(results, study, out)
    failed = [r for r in results if "error" in r]
    for r in failed:
        print(f"vsqp-study: trial {trial_name(r['config'], r['seed'])} failed: {r['error']}", file=sys.stderr)
    print((out / "table.md").read_text())
    return {"table": table, "failed": len(failed)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="vsqp-study", description=__doc__.splitlines()[0])
    p.add_argument("--study", type=Path, required=True)
    p.add_argument("--out", type=Path)
    p.add_argument("--workers", type=int)
    p.add_argument("--total-timesteps", type=int)
    p.add_argument("--seeds", help="comma-separated seeds, overriding the study's")
    p.add_argument("--ray", metavar="auto|ADDRESS", help="run the trials as Ray tasks (pip install '.[ray]')")
    args = p.parse_args(argv)
    try:
        study = load_study(args.study)
        if args.seeds:
            study = replace(study, seeds=tuple(int(x) for x in args.seeds.split(",")))
    except (ConfigError, ValueError) as exc:
        print(f"vsqp-study: {exc}", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / "studies" / study.name
    write_text_atomic(out / "command.txt", "vsqp-study " + shlex.join(sys.argv[1:] if argv is None else argv) + "\n")
    backend = local_backend
    if args.ray:
        from training.ray_backend import ray_backend

        backend = ray_backend(args.ray)
    try:
        result = run_study(study, out, args.workers, args.total_timesteps, backend=backend)
    except RuntimeError as exc:
        print(f"vsqp-study: {exc}", file=sys.stderr)
        return 2
    return 1 if result["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
