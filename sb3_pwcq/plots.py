"""Learning-curve plots: exploitation-trial steps against trial, with the time limit and reference lines."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")  # files only: never needs a display
import matplotlib.pyplot as plt
from matplotlib.axes import Axes

from sb3_pwcq.protocol import ExploitationTrial

REFERENCE_STYLE = {
    "sub_optimal": ("tab:orange", "sub-optimal controller"),
    "expert": ("tab:green", "expert"),
    "demonstrator": ("tab:orange", "demonstrator"),
}


def draw_references(ax: Axes, references: dict[str, float], time_limit: int | None) -> None:
    """The time limit and each reference controller's mean steps as horizontal lines."""
    if time_limit:
        ax.axhline(time_limit, color="tab:red", linestyle=":", linewidth=1, label=f"{time_limit}-step limit")
    for name, steps in references.items():
        color, label = REFERENCE_STYLE.get(name, ("grey", name))
        ax.axhline(steps, color=color, linestyle="--", linewidth=1, label=f"{label} ({steps:.0f})")


def plot_learning_curve(
    trials: Sequence[ExploitationTrial],
    references: dict[str, float],
    path: Path,
    title: str,
    time_limit: int | None = None,
) -> Path:
    """One run's exploitation-trial steps against trial, written as a PNG."""
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    ax.plot([t.index for t in trials], [t.steps for t in trials], marker="o", markersize=3, label="exploitation trial")
    draw_references(ax, references, time_limit)
    ax.set(xlabel="exploitation trial", ylabel="steps to the ball", title=title, ylim=(0, None))
    ax.legend(fontsize="small")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_performance_profiles(
    panels: Sequence[tuple[str, dict[str, np.ndarray], dict[str, np.ndarray]]],
    thresholds: np.ndarray,
    path: Path,
    references: Sequence[dict[str, float]] = (),
) -> Path:
    """rliable's performance profiles, one panel per env: the fraction of runs whose last-10 mean took fewer
    than τ steps, with its 95 % CI band.

    :param panels: (title, profiles, CIs) per panel, as :func:`sb3_pwcq.stats.performance_profiles` gives them
    :param references: per panel, reference controllers' mean steps drawn as vertical lines
    """
    from rliable import plot_utils

    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 3.8), squeeze=False, constrained_layout=True)
    for index, (title, profiles, cis) in enumerate(panels):
        ax = axes[0][index]
        plot_utils.plot_performance_profiles(
            profiles,
            thresholds,
            performance_profile_cis=cis,
            ax=ax,
            xlabel=r"last-10 mean steps ($\tau$)",
            ylabel=r"fraction of runs with fewer than $\tau$ steps" if index == 0 else "",
            labelsize="medium",
            ticklabelsize="small",
        )
        for name, steps in (references[index] if index < len(references) else {}).items():
            color, label = REFERENCE_STYLE.get(name, ("grey", name))
            ax.axvline(steps, color=color, linestyle="--", linewidth=1, label=f"{label} ({steps:.0f})")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=6, loc="lower right")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_interval_estimates(
    points: dict[str, np.ndarray], intervals: dict[str, np.ndarray], metric_names: Sequence[str], path: Path, title: str
) -> Path:
    """rliable's interval-estimate plot: per metric, each algorithm's point estimate and its 95 % CI."""
    from rliable import plot_utils

    fig, _ = plot_utils.plot_interval_estimates(
        points,
        intervals,
        metric_names,
        algorithms=list(points),
        xlabel="",
        subfigure_width=3.0,
        row_height=0.45,
        wspace=0.3,
    )
    fig.suptitle(title, y=1 + 0.7 / fig.get_figheight(), fontsize="x-large")  # above the metric titles
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
