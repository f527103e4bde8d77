"""Learning-curve plots: exploitation-trial steps against trial, with the time limit and reference lines."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: never needs a display
import matplotlib.pyplot as plt
from matplotlib.axes import Axes

from sb3_pwcq.protocol import ExploitationTrial

REFERENCE_STYLE = {"sub_optimal": ("tab:orange", "sub-optimal controller"), "expert": ("tab:green", "expert")}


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
