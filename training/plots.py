"""Figures of the paper's kind, with matplotlib (Agg backend, files only).

- :func:`box_plots`: v_dz, d_xy and ttc per configuration (paper Figs. 5, 6, 8).
- :func:`seed_spread_plot`: per-seed means per configuration with median and IQR.
- :func:`trajectory_plot`: height above the pad over time, coloured by the vehicle's
  vertical speed, the touchdown marked with its impact velocity (paper Fig. 9).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

BOX_METRICS = (("v_dz", "touchdown |v_dz| (m/s)"), ("d_xy", "deviation d_xy (m)"), ("ttc", "time to touchdown (s)"))


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def touchdown_values(infos: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    return np.array([i[key] for i in infos if i["outcome"] in ("landed", "crashed")], dtype=float)


def box_plots(groups: Mapping[str, Sequence[Mapping[str, Any]]], path: Path, title: str = "") -> Path:
    """One panel per metric, one box per configuration (episode infos per label)."""
    fig, axes = plt.subplots(1, len(BOX_METRICS), figsize=(4.2 * len(BOX_METRICS), 4.0))
    labels = list(groups)
    for ax, (key, ylabel) in zip(axes, BOX_METRICS, strict=True):
        data = [touchdown_values(groups[label], key) for label in labels]
        ax.boxplot([d if d.size else [np.nan] for d in data], tick_labels=labels, showfliers=True)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.tick_params(axis="x", rotation=30)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def seed_spread_plot(per_seed: Mapping[str, Mapping[str, Sequence[float]]], path: Path, title: str = "") -> Path:
    """Across seeds: each seed's mean per configuration (dots), the median (bar) and the
    inter-quartile range (whisker); ``per_seed[label][metric]`` holds one mean per seed."""
    fig, axes = plt.subplots(1, len(BOX_METRICS), figsize=(4.2 * len(BOX_METRICS), 4.0))
    labels = list(per_seed)
    x = np.arange(len(labels))
    for ax, (key, ylabel) in zip(axes, BOX_METRICS, strict=True):
        for i, label in enumerate(labels):
            v = np.array([m for m in per_seed[label].get(key, []) if m is not None and np.isfinite(m)], dtype=float)
            if not v.size:
                continue
            q1, med, q3 = np.percentile(v, [25, 50, 75])
            ax.errorbar([i], [med], yerr=[[med - q1], [q3 - med]], fmt="_", markersize=18, capsize=6, color="k")
            ax.plot(np.full(v.size, i) + np.linspace(-0.12, 0.12, v.size), v, "o", alpha=0.6)
        ax.set_xticks(x, labels, rotation=30)
        ax.set_ylabel(f"per-seed mean {ylabel}")
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def trajectory_plot(
    traj: Mapping[str, np.ndarray],
    infos: Sequence[Mapping[str, Any]],
    path: Path,
    title: str = "",
    max_lines: int = 6,
    vmax_m_s: float = 1.0,
) -> Path:
    """Height above the pad against time for the first ``max_lines`` episodes, coloured
    by |vertical velocity| (green slow, red fast), impact velocity written at touchdown."""
    t, h, v = traj["t_s"], traj["height_m"], traj["vel_d_m_s"]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    norm = plt.Normalize(0.0, vmax_m_s)
    for i in range(min(max_lines, h.shape[1])):
        ok = np.isfinite(h[:, i])
        if ok.sum() < 2:
            continue
        pts = np.column_stack([t[ok, i], h[ok, i]])
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        lc = LineCollection(segs, cmap="RdYlGn_r", norm=norm, linewidths=2)
        lc.set_array(np.abs(v[ok, i][:-1]))
        ax.add_collection(lc)
        info = infos[i]
        if info["outcome"] in ("landed", "crashed"):
            ax.plot(pts[-1, 0], pts[-1, 1], "kv")
            ax.annotate(f"{info['v_dz']:.2f} m/s", pts[-1], textcoords="offset points", xytext=(4, 6), fontsize=8)
    ax.autoscale()
    ax.set_xlabel("time (s)")
    ax.set_ylabel("height above pad (m)")
    ax.grid(True, alpha=0.3)
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap="RdYlGn_r"), ax=ax, label="|v_dz| (m/s)")
    if title:
        ax.set_title(title)
    return _save(fig, path)
