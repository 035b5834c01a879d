"""The Ray backend of ``vsqp-study``: each trial a Ray task (``pip install .[ray]``).

    vsqp-study --study training/studies/rewards.yaml --ray auto        # a local Ray instance
    vsqp-study --study training/studies/rewards.yaml --ray HOST:6379   # an existing cluster

``auto`` joins a Ray instance already running on this machine (``ray start --head``) or
starts one for the study, with ``--workers`` CPUs. Each trial is a task of one CPU that
runs :func:`training.study.run_trial`, so it writes the same run directory as
``vsqp-train``. A trial whose worker dies (killed, out of memory, node lost) is retried
by Ray up to ``max_retries`` times; one that still fails, or raises, comes back as an
error row: reported in the table and the exit status, never silently lost. A study run
again skips every trial whose ``eval.json`` exists (resume).

On a cluster every node needs this package installed and the study folder on a
filesystem all nodes share (the trial directories are written by the workers).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

Job = tuple[str, int, Path, int | None, Any]


def ray_backend(address: str = "auto", max_retries: int = 2) -> Callable[[list[Job], int], list[dict[str, Any]]]:
    """A ``run_study`` backend that runs the jobs as Ray tasks."""

    def backend(jobs: list[Job], workers: int) -> list[dict[str, Any]]:
        try:
            import ray
        except ImportError:
            raise RuntimeError("the Ray backend needs Ray: pip install '.[ray]'") from None
        from training.study import _trial_safe

        started = False
        if not ray.is_initialized():
            if address == "auto":
                try:
                    ray.init(address="auto", log_to_driver=False)  # a running local instance
                except (ConnectionError, RuntimeError):
                    ray.init(num_cpus=max(workers, 1), include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=address, log_to_driver=False)
            started = True
        task = ray.remote(num_cpus=1, max_retries=max_retries)(_trial_safe)
        absolute = [(str(Path(c).resolve()), s, Path(o).resolve(), n, e) for c, s, o, n, e in jobs]
        refs = {task.remote(job): (job, orig) for job, orig in zip(absolute, jobs, strict=True)}
        results: list[dict[str, Any]] = []
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    job, (config, seed, out, _, _) = refs[ref]
                    try:
                        row = ray.get(ref)
                        row["config"] = config  # as the study names it, not the resolved path
                    except ray.exceptions.RayError as exc:  # the worker died more than max_retries times
                        row = {"config": config, "seed": seed, "dir": str(out), "error": f"{type(exc).__name__}: {exc}"}
                    results.append(row)
        finally:
            if started:
                ray.shutdown()
        return results

    return backend
