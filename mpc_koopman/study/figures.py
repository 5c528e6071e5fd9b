"""The study's figures (PNG, matplotlib's Agg back end): measures by paradigm with error bars,
agreement, ergodicity, and the heat-map grid of paradigm by outcome."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from mpc_koopman.core.io import StrPath, save_figure
from mpc_koopman.rollout import PARADIGMS

if TYPE_CHECKING:  # matplotlib is imported when a figure is drawn, not with the module
    from matplotlib.figure import Figure

__all__ = ["plot_all"]

COLORS = {"user": "#7f7f7f", "individual": "#1f77b4", "general": "#2ca02c", "expert": "#d62728"}
LABELS = {
    "success": "success rate",
    "time_s": "time to success (s)",
    "path_length": "path length (m)",
    "cost": "running cost",
    "agreement": "agreement",
    "ergodicity": "ergodic metric (lower = closer to goal)",
}


# Fixed margins rather than tight_layout: the layout solver took much of the report's time.


def _pyplot() -> ModuleType:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _bars(ax: Any, comp: Mapping[str, Any], measure: str) -> None:
    summary, a = comp["summary"], comp["anova"]
    mean = [np.nan if g["mean"] is None else g["mean"] for g in summary.values()]
    sem = [0.0 if g["sem"] is None else g["sem"] for g in summary.values()]
    ax.bar(list(summary), mean, yerr=sem, capsize=4, color=[COLORS[n] for n in summary])
    title = LABELS[measure]
    if a["F"] is not None and a["p"] is not None:
        title += f"\nF({a['df_between']},{a['df_within']}) = {a['F']:.2f}, p = {a['p']:.3g}"
    ax.set_title(title, fontsize=9)
    ax.tick_params(axis="x", labelsize=8)


def plot_all(
    results: Mapping[str, Any],
    maps: Mapping[tuple[str, str], np.ndarray],
    extent: Sequence[float],
    out: StrPath,
    goal: ArrayLike | None = None,
    goal_radius: float = 1.0,
) -> list[Path]:
    """Write ``measures.png``, ``agreement.png``, ``ergodicity.png``, ``heatmaps.png`` (and
    ``online.png`` when the results hold learning while flying) to ``out``; returns their
    paths. Error bars are standard errors of the mean; ``goal`` (x, y)
    is drawn on the heat maps as a circle of ``goal_radius``."""
    plt = _pyplot()
    folder = Path(out)
    comps = results["comparisons"]
    paths: list[Path] = []

    def save(fig: Figure, name: str) -> None:
        paths.append(save_figure(fig, folder / f"{name}.png"))
        plt.close(fig)

    fig, axes = plt.subplots(2, 2, figsize=(9, 7))
    for ax, m in zip(axes.flat, ["success", "time_s", "path_length", "cost"]):
        _bars(ax, comps[m], m)
    fig.suptitle("Measures by paradigm (mean +- s.e.m.; time, path, cost on successful trials)")
    fig.subplots_adjust(left=0.08, right=0.98, top=0.87, bottom=0.06, hspace=0.42, wspace=0.22)
    save(fig, "measures")

    for m in ("agreement", "ergodicity"):
        fig, ax = plt.subplots(figsize=(5, 4))
        _bars(ax, comps[m], m)
        fig.subplots_adjust(left=0.16, right=0.97, top=0.86, bottom=0.09)
        save(fig, m)

    fig, axes = plt.subplots(
        2, len(PARADIGMS), figsize=(3.2 * len(PARADIGMS), 5.2), sharex=True, sharey=True
    )
    vmax = max(float(H.max()) for H in maps.values()) or 1.0
    for j, p in enumerate(PARADIGMS):
        for i, o in enumerate(("success", "failure")):
            ax = axes[i, j]
            H = maps[(p, o)]
            ax.imshow(
                np.log1p(H.T),
                origin="lower",
                extent=extent,
                aspect="auto",
                cmap="magma",
                vmin=0,
                vmax=np.log1p(vmax),
            )
            if goal is not None:
                ax.add_patch(plt.Circle(goal, goal_radius, fill=False, color="#3c3", lw=1))
            ax.set_title(f"{p} / {o} ({H.sum():.0f} s)", fontsize=9)
    fig.suptitle("Time spent in the (x, y) plane, log(1 + seconds)")
    fig.subplots_adjust(left=0.04, right=0.99, top=0.87, bottom=0.06, wspace=0.06, hspace=0.3)
    save(fig, "heatmaps")
    if results.get("online"):
        fig = online_figure(results["online"], plt)
        save(fig, "online")
    return paths


def online_figure(online: Mapping[str, Any], plt: ModuleType) -> Figure:
    """Learning while flying: each paradigm's mean prediction errors (one-step and
    ``horizon``-step) on every trial of its blocks, before the model learnt that trial
    (solid), and the batch model's on the same trials (dotted)."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.8))
    whats = ("1 step", f"{online['horizon']} steps")
    for ax, key, what in zip(axes, ("error_1", "error_50"), whats):
        for paradigm, curve in online["by_trial"].items():
            for prefix, style, label in (("error", "o-", paradigm), ("batch", ":", None)):
                name = prefix + key[5:]  # error_1 -> batch_1
                points = [(c["trial"] + 1, c[name]) for c in curve if c[name] is not None]
                if points:
                    ax.plot(*zip(*points), style, ms=4, color=COLORS[paradigm], label=label)
        ax.set_xlabel("trial of the block")
        ax.set_title(f"prediction error over {what}", fontsize=9)
    axes[0].set_ylabel("RMS error / batch data's spread (mean)")
    axes[1].plot([], [], "k:", label="batch model")
    axes[1].legend(fontsize=8)
    fig.suptitle(f"Learning while flying (refresh {online['schedule']}, forgetting "
                 f"{online['forgetting']:g})", fontsize=10)
    fig.subplots_adjust(left=0.09, right=0.98, top=0.84, bottom=0.13, wspace=0.25)
    return fig
