"""A chain of training configs in one command: each stage resumes from the policy file the
stage before it exported. The shipped policy's recipe is such a chain
(``training/configs/shipped.chain.yaml``)::

    vsqp-train --config training/configs/shipped.chain.yaml --out runs/shipped

A chain file is YAML with two keys, nothing else (an unknown key is refused, naming it):

- ``chain``: the stage configs in order, paths relative to the chain file. Every one is
  loaded and checked (as ``vsqp-train`` checks a config) before the first trains, and a
  stage after the first must be able to resume (no ``run.warm_start``). Whether the file a
  stage resumes from fits it (its layout, its base law) is known only once that file
  exists: a misfit stops the chain there, after the stages before it.
- ``evaluate_stages`` (default false): evaluate every stage's export. False evaluates the
  last one only: the stages before it are trained on, not shipped.

The run directory gets one directory per stage (named after its config, as a single
``vsqp-train`` run's, its ``command.txt`` the single command that trains it so),
``chain.json`` (rewritten atomically after each stage: the stages, their training time,
and the chain's wall time from its start to the last stage's files; null until then) and
the last stage's ``policy.npz`` and ``eval.json``. A chain run again into the same
directory keeps the leading stages that a chain finished with the same config (digest:
changing the evaluation counts), the same file to start from and their policy file as
written, and trains the rest: a chain stopped midway goes on where it stopped, without
the earlier product until it ends. The code is not compared: after a change to it,
delete the stage folders to train them again.
"""

from __future__ import annotations

import hashlib
import json
import shlex
import shutil
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import yaml

from training.train import ConfigError, TrainConfig, load_train_config
from vsqp_common.files import write_json_atomic

CHAIN_KEYS = frozenset({"chain", "evaluate_stages"})


@dataclass(frozen=True)
class Chain:
    path: Path
    stages: tuple[tuple[Path, TrainConfig], ...]
    evaluate_stages: bool = False


def is_chain_file(path: str | Path) -> bool:
    """Whether ``path`` holds a chain (a mapping with ``chain``) rather than one config.
    A file that cannot be read or parsed is not: the config loader reports it."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError):
        return False
    return isinstance(data, dict) and "chain" in data


def load_chain(path: str | Path, seed: int | None = None) -> Chain:
    """The chain of ``path`` with every stage's config loaded (``seed`` replacing each
    stage's ``run.seed``); errors name the chain file, and the stage's file where it is bad."""
    path = Path(path)
    data = yaml.safe_load(path.read_text())
    unknown = set(data) - CHAIN_KEYS
    if unknown:
        raise ConfigError(f"{path}: unknown key(s): {', '.join(sorted(unknown))} (use {', '.join(sorted(CHAIN_KEYS))})")
    names, evaluate = data["chain"], data.get("evaluate_stages", False)
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise ConfigError(f"{path}: chain: expected a non-empty list of config paths, got {names!r}")
    if not isinstance(evaluate, bool):
        raise ConfigError(f"{path}: evaluate_stages: expected true or false, got {evaluate!r}")
    stages = []
    for i, name in enumerate(names):
        stage_path = path.parent / name
        if not stage_path.is_file():
            raise ConfigError(f"{path}: chain: {name}: no such file ({stage_path})")
        cfg = load_train_config(stage_path)
        if seed is not None:
            cfg = replace(cfg, run=replace(cfg.run, seed=seed))
        if i and cfg.run.warm_start is not None:
            raise ConfigError(
                f"{path}: chain: {name}: run.warm_start starts a fresh actor; a stage after the first resumes"
            )
        stages.append((stage_path, cfg))
    stems = [p.stem for p, _ in stages]
    if len(set(stems)) != len(stems):
        raise ConfigError(f"{path}: chain: each stage needs its own config name (its run directory), got {stems}")
    return Chain(path, tuple(stages), evaluate)


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def stage_command(path: Path, stage_out: Path, resume: Path | None, seed: int | None) -> str:
    """The single ``vsqp-train`` command that trains the stage as the chain does."""
    words = ["vsqp-train", "--config", str(path), "--out", str(stage_out)]
    words += ["--resume", str(resume)] if resume is not None else []
    return shlex.join(words + (["--seed", str(seed)] if seed is not None else []))


def run_chain(
    chain: Chain, out: Path, progress_bar: bool = True, command: str = "", seed: int | None = None
) -> dict[str, Any]:
    """Train the stages in order into ``out/<config name>``; returns ``chain.json``'s content.
    Each stage's ``command.txt`` is its own single command (:func:`stage_command`)."""
    from training.train import run

    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    record: dict[str, Any] = {"chain": str(chain.path), "command": command, "stages": [], "wall_s": None}
    resume, reusing = None, True
    for i, (path, cfg) in enumerate(chain.stages):
        last = i == len(chain.stages) - 1
        if not (last or chain.evaluate_stages):
            cfg = replace(cfg, run=replace(cfg.run, eval_episodes=0))
        stage_out = out / path.stem
        start = {"config": str(path), "resume": None if resume is None else str(resume)}
        start["resume_digest"] = None if resume is None else _digest(resume)
        done = _finished(stage_out, cfg, start) if reusing else None
        if done is not None:
            print(f"chain stage {i + 1}/{len(chain.stages)}: {path.name} finished before in {stage_out}, kept")
            summary = done
        else:
            if reusing:  # the product of an earlier chain is not this one's: gone until this one ends
                for name in ("policy.npz", "eval.json"):
                    (out / name).unlink(missing_ok=True)
            reusing = False
            (stage_out / "chain_stage.json").unlink(missing_ok=True)  # a stage cut short is never taken as finished
            print(f"chain stage {i + 1}/{len(chain.stages)}: {path.name} -> {stage_out}", flush=True)
            stage = stage_command(path, stage_out, resume, seed)
            summary = run(cfg, stage_out, resume=resume, progress_bar=progress_bar, command=stage)
            finished = {**start, "config_digest": cfg.digest(), "policy_digest": _digest(stage_out / "policy.npz")}
            write_json_atomic(stage_out / "chain_stage.json", finished)
        record["stages"].append(
            {
                **start,
                "out": str(stage_out),
                "kept": done is not None,
                "steps_this_run": summary["steps_this_run"],
                "train_wall_s": summary["wall_s"],
            }
        )
        resume = stage_out / "policy.npz"
        write_json_atomic(out / "chain.json", record)
    for name in ("policy.npz", "eval.json"):  # the chain's product, where a single run's would be
        shutil.copyfile(resume.parent / name, out / f"{name}.tmp")
        (out / f"{name}.tmp").replace(out / name)
    record["wall_s"] = time.perf_counter() - t0
    record["steps"] = sum(s["steps_this_run"] for s in record["stages"])
    write_json_atomic(out / "chain.json", record)
    kept = sum(s["kept"] for s in record["stages"])
    note = f" ({kept} stage(s) kept from before, not timed)" if kept else ""
    print(f"chain: {record['steps']:,} steps, {record['wall_s']:.0f} s wall{note} -> {out / 'policy.npz'}")
    return record


def _finished(stage_out: Path, cfg: TrainConfig, start: dict[str, Any]) -> dict[str, Any] | None:
    """A stage's summary if ``stage_out`` holds that stage, finished by a chain: the same
    config, started from the same file, and its policy file the one that run wrote (all
    by digest; a run or a trim into the folder since is not the chain's)."""
    try:
        summary = json.loads((stage_out / "eval.json").read_text())
        began = json.loads((stage_out / "chain_stage.json").read_text())
        same = (
            summary["config_digest"] == began["config_digest"] == cfg.digest()
            and began["resume_digest"] == start["resume_digest"]
            and began["policy_digest"] == _digest(stage_out / "policy.npz")
        )
    except (OSError, ValueError, TypeError, KeyError):
        return None
    return summary if same else None
