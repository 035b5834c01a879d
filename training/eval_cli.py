"""`vsqp-eval`: fly a guidance law on seeded landing episodes; the DESIGN.md summary JSON.

    vsqp-eval --guidance ppo|ppo:PATH|pid-rel|pid-abs --scenario paper|spectral:HS,TP|csv:FILE
              --episodes N --seed K --json OUT [--plots DIR] [--env-config YAML]
              [--judge contact|step-end] [--watch-s S]

Every guidance law meets the very same episodes for the same scenario and seed. A
touchdown is judged where the vehicle reaches the landing height, at 100 Hz (``--judge
contact``, the default since 2026-12-16); ``--judge step-end`` judges it at the end of the
0.1 s guidance step as training does (about 0.07 m/s softer: the figures before). With
``--plots`` it also writes the box plots (v_dz, d_xy, ttc) and the height-over-time
trajectories of the first episodes. ``--watch-s S`` gives a deck dock that asks for it
(``wave-dock-v3`` and ``-v4``) the deck of the S s before the descent, as the companion's approach
hover does (its ``dock_watch_s``, 20 s); by default nothing is seen before the descent, as
in training, and v3 flies as v2. Errors (bad scenario, malformed CSV, unusable
policy file) are one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from companion.guidance import GUIDANCE_NAMES
from companion.policy import PolicyFileError
from sitl.ship import RecordFormatError
from training.env import env_config
from training.evaluate import JUDGES, check_watch_s, format_summary, run_episodes, scenario_config, summarise
from vsqp_common.files import write_json_atomic


def run(
    guidance: str,
    scenario: str,
    episodes: int,
    seed: int,
    json_path: Path | None,
    plots: Path | None = None,
    env_overrides: dict | None = None,
    judge: str = "contact",
    watch_s: float = 0.0,
) -> dict:
    from training.plots import box_plots, trajectory_plot

    cfg = scenario_config(scenario, env_config(env_overrides or {}), judge)
    infos, traj = run_episodes(guidance, cfg, episodes, seed, record_trajectories=plots is not None, watch_s=watch_s)
    watched = {"watch_s": watch_s} if watch_s else {}  # the field only where a deck was watched
    summary = summarise(infos, guidance=guidance, scenario=scenario, seed=seed, judge=judge, **watched)
    if json_path is not None:
        write_json_atomic(json_path, summary)
    if plots is not None:
        label = guidance.split(":")[0] if guidance.startswith("ppo:") else guidance
        box_plots({label: infos}, plots / "box.png", title=f"{guidance} on {scenario}")
        trajectory_plot(traj, infos, plots / "trajectories.png", title=f"{guidance} on {scenario}")
    return summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="vsqp-eval", description=__doc__.splitlines()[0])
    p.add_argument("--guidance", required=True, help=", ".join(GUIDANCE_NAMES))
    p.add_argument("--scenario", required=True, help="paper, spectral:HS,TP, seastate:N or csv:FILE")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, help="write the summary here")
    p.add_argument("--plots", type=Path, help="folder for box plots and trajectories")
    p.add_argument("--env-config", type=Path, help="YAML of env settings (the env block of a training config)")
    p.add_argument(
        "--judge",
        choices=JUDGES,
        default="contact",
        help="where a touchdown is judged: at the landing height, 100 Hz (default), or at the step's end",
    )
    p.add_argument(
        "--watch-s",
        type=float,
        default=0.0,
        metavar="S",
        help="the deck seen S s before the descent, given to a dock that asks for it (wave-dock-v3 and -v4), as the "
        "companion's approach hover gives it (dock_watch_s 20); 0 (default): none, as in training",
    )
    args = p.parse_args(argv)
    if args.episodes < 1:
        print("vsqp-eval: --episodes must be at least 1", file=sys.stderr)
        return 2
    try:
        check_watch_s(args.watch_s)
        overrides = {}
        if args.env_config is not None:
            data = yaml.safe_load(args.env_config.read_text()) or {}
            overrides = data.get("env", data) if isinstance(data, dict) else {}
            overrides.pop("ship", None)
        summary = run(
            args.guidance,
            args.scenario,
            args.episodes,
            args.seed,
            args.json,
            args.plots,
            overrides,
            args.judge,
            args.watch_s,
        )
    except (RecordFormatError, PolicyFileError, ValueError, OSError, yaml.YAMLError) as exc:
        print(f"vsqp-eval: {exc}", file=sys.stderr)
        return 2
    print(format_summary(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
