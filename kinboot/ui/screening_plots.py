"""Figures of a screening against the reality gap (:func:`kinboot.transfer.screening.screen_run`) and of
cross-engine transfer (:mod:`kinboot.transfer.cross_engine`)."""
from __future__ import annotations

from typing import Any

import pandas as pd

__all__ = ["plot_cross_engine", "plot_screening"]


def plot_screening(table: pd.DataFrame, recommended: int | None = None, nominal_best: int | None = None,
                   title: str = "screening against the reality gap", axes: Any = None) -> Any:
    """Left: nominal fitness and the robust mean (+- std, min) per generation; right: success rate.

    A table of :func:`kinboot.transfer.cross_engine.cross_engine_screen` also shows the other engine's
    robust mean fitness and success rate (orange)."""
    import matplotlib.pyplot as plt

    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=(12, 3.8))
    ax0, ax1 = axes
    g = table["generation"].to_numpy()
    m, sd = table["robust_mean_fitness"].to_numpy(float), table["robust_std_fitness"].to_numpy(float)
    other = str(table["other_engine"].iloc[0]) if "other_engine" in table and len(table) else None
    own = f" in {table['engine'].iloc[0]}" if other is not None and "engine" in table else ""
    ax0.plot(g, table["nominal_fitness"], "-o", ms=3, color="C3", label="nominal (archived)")
    ax0.plot(g, m, "-o", ms=3, color="C0", label=f"robust mean{own}")
    ax0.fill_between(g, m - sd, m + sd, color="C0", alpha=0.2, label="robust mean +- std")
    ax0.plot(g, table["robust_min_fitness"], ":", color="C0", lw=1, label="robust min")
    if other is not None:
        ax0.plot(g, table["other_robust_mean_fitness"], "-s", ms=3, color="C1", label=f"robust mean in {other}")
    ax0.set_xlabel("generation"); ax0.set_ylabel("fitness"); ax0.set_title("fitness of each generation's best")
    ax1.plot(g, 100 * table["success_rate"], "-o", ms=3, color="C2", label=f"success in perturbed sims{own}")
    if "nominal_success" in table:
        ax1.plot(g, 100 * table["nominal_success"].astype(float), "x", color="C3", label="success in nominal sim")
    if other is not None:
        ax1.plot(g, 100 * table["other_success_rate"], "-s", ms=3, color="C1", label=f"success in perturbed {other}")
    ax1.set_ylim(-5, 105); ax1.set_xlabel("generation"); ax1.set_ylabel("success rate (%)")
    ax1.set_title("robust success rate")
    from matplotlib.ticker import MaxNLocator

    for ax in axes:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if recommended is not None:
            ax.axvline(recommended, color="C2", lw=1.2, ls="--", label=f"recommended ({recommended})")
        if nominal_best is not None:
            ax.axvline(nominal_best, color="C3", lw=1.0, ls=":", label=f"nominal best ({nominal_best})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig = ax0.figure
    fig.suptitle(title)
    fig.tight_layout()
    return fig


DIRECTION_ORDER = ("pybullet->mujoco", "mujoco->pybullet")


def _seed_lines(ax: Any, d: pd.DataFrame, column: str, color: str, ls: str, scale: float = 1.0,
                faint: bool = True) -> None:
    """The mean over seeds of ``column`` against generation (bold) and, if ``faint``, each seed's."""
    for _, ds in (d.groupby("seed") if faint else ()):
        ds = ds.sort_values("generation")
        ax.plot(ds["generation"], scale * ds[column].astype(float), ls, color=color, lw=0.8, alpha=0.3)
    mean = d.groupby("generation")[column].apply(lambda x: x.astype(float).mean())
    ax.plot(mean.index, scale * mean.to_numpy(), ls, color=color, lw=2.2)


def plot_cross_engine(long: pd.DataFrame, title: str = "cross-engine transfer", axes: Any = None) -> Any:
    """Success rate (left) and fitness (right) against generation, one row per direction of a
    :func:`kinboot.transfer.cross_engine.transfer_directions` table: the run's own engine (blue)
    beside the other engine (orange), perturbed simulators solid (success rate, robust mean fitness:
    the mean over seeds bold, each seed faint) and the nominal one dashed (the share of seeds that
    succeed, the mean nominal fitness; no faint lines, which would only add clutter)."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.ticker import MaxNLocator

    known = [d for d in DIRECTION_ORDER if d in set(long["direction"])]
    directions = known + sorted(set(long["direction"]) - set(known))
    if not directions:
        raise ValueError("plot_cross_engine: empty table")
    if axes is None:
        _, axes = plt.subplots(len(directions), 2, figsize=(13, 0.6 + 3.6 * len(directions)), squeeze=False,
                               sharex=True)
    for row, direction in zip(axes, directions):
        d = long[long["direction"] == direction]
        own, other = str(d["engine"].iloc[0]), str(d["other_engine"].iloc[0])
        ax0, ax1 = row
        for column, color, ls in (("success_rate", "C0", "-"), ("other_success_rate", "C1", "-"),
                                  ("nominal_success", "C0", "--"), ("other_nominal_success", "C1", "--")):
            _seed_lines(ax0, d, column, color, ls, 100, faint=ls == "-")
        ax0.set_ylim(-5, 105); ax0.set_ylabel("success (%)")
        for column, color, ls in (("robust_mean_fitness", "C0", "-"), ("other_robust_mean_fitness", "C1", "-"),
                                  ("nominal_fitness", "C0", "--"), ("other_nominal_fitness", "C1", "--")):
            _seed_lines(ax1, d, column, color, ls, faint=ls == "-")
        ax1.set_ylabel("fitness")
        n = d["seed"].nunique()
        for ax, what in ((ax0, "success"), (ax1, "fitness")):
            ax.set_title(f"evolved in {own} (blue), replayed in {other} (orange): {what}, {n} seed{'s' * (n > 1)}",
                         fontsize=10)
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("generation")
    fig = axes[0][0].figure
    handles = [Line2D([], [], color="C0", lw=2.2, label="own engine (evolved in)"),
               Line2D([], [], color="C1", lw=2.2, label="other engine"),
               Line2D([], [], color="k", lw=2.2, ls="-",
                      label="perturbed simulators: success rate / robust mean fitness"),
               Line2D([], [], color="k", lw=2.2, ls="--", label="nominal simulator: % of seeds that succeed / fitness"),
               Line2D([], [], color="k", lw=0.8, alpha=0.3, label="each seed, perturbed (bold: mean over seeds)")]
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=8, frameon=False)
    return fig
