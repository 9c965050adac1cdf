"""The report's figures as PNG files (matplotlib, no display needed).

- :func:`plot_sorted_fscores`: F-score@5mm of every sequence sorted in increasing order, one curve
  per pose + reconstruction combination (the paper's Figure 12);
- :func:`plot_fscore_vs_threshold`: mean F-score over sequences against the threshold, 1-15 mm;
- :func:`plot_camera_paths`: GT and estimated camera centres of one sequence (after the alignment
  the evaluation used), in the object frame, cm.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from showme.report.tables import recon_groups


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_sorted_fscores(cells: list[dict], path: str | Path) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=110)
    for pm, rm, rows in recon_groups(cells):
        f = np.sort([c["metrics"].get("fscore_5mm") or 0.0 for c in rows])
        x = np.arange(1, len(f) + 1)
        ax.plot(x, f, marker="o", markersize=3, label=f"{pm} + {rm}")
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    return _percent_plot(plt, fig, ax, "sequence (sorted by F-score)", "F-score@5mm (%)",
                         "F-score@5mm per sequence, sorted", path)


def _percent_plot(plt, fig, ax, xlabel: str, ylabel: str, title: str, path) -> Path:
    """Labels, a 0-100 y axis, grid and legend; save to ``path`` and close."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def plot_fscore_vs_threshold(cells: list[dict], path: str | Path) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=110)
    for pm, rm, rows in recon_groups(cells):
        curves = [c["metrics"].get("fscore_curve") or {} for c in rows]
        ts = sorted({int(t) for cv in curves for t in cv})
        if not ts:
            continue
        mean = [np.mean([cv.get(str(t), 0.0) for cv in curves]) for t in ts]
        ax.plot(ts, mean, marker=".", label=f"{pm} + {rm}")
    return _percent_plot(plt, fig, ax, "threshold (mm)", "F-score (%), mean over sequences",
                         "F-score against the distance threshold", path)


def plot_camera_paths(gt: dict[str, np.ndarray], estimated: dict[str, dict[str, np.ndarray | None]],
                      path: str | Path, title: str = "") -> Path:
    """``gt``: fid -> GT cam_from_obj (may be empty: a user's video); ``estimated``: method -> (fid -> aligned
    cam_from_obj or None)."""
    from showme.geometry.transforms import camera_center

    plt = _pyplot()
    fig = plt.figure(figsize=(4.8, 4.2), dpi=110)
    ax = fig.add_subplot(projection="3d")
    frames = sorted(gt) if gt else sorted({f for poses in estimated.values() for f in poses})
    if gt:
        C = camera_center(np.stack([gt[f] for f in frames])) * 100
        ax.plot(C[:, 0], C[:, 1], C[:, 2], color="k", linewidth=2, label="GT")
    for name, poses in estimated.items():
        fs = [f for f in frames if poses.get(f) is not None]
        if not fs:
            continue
        E = camera_center(np.stack([poses[f] for f in fs])) * 100
        ax.plot(E[:, 0], E[:, 1], E[:, 2], marker=".", markersize=2, linewidth=0.8, label=name)
    ax.scatter([0], [0], [0], color="r", s=12, label="object origin")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    ax.set_zlabel("z (cm)")
    ax.legend(fontsize=6, loc="upper left")
    ax.set_title(title or "camera centres in the object frame", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
