"""The report's figures, each from plain arrays of one library (matplotlib, Agg backend)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from graspdb.builder.grasp_render import LEGEND, draw_grasp
from graspdb.hands.model import HandModel


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _empty(out_png, text: str, size=(6.0, 3.0)) -> None:
    plt = _plt()
    fig = plt.figure(figsize=size)
    fig.text(0.5, 0.5, text, ha="center", va="center", fontsize=11, wrap=True)
    fig.savefig(out_png, dpi=90)
    plt.close(fig)


@dataclass(frozen=True)
class Panel:
    """One gallery panel: a grasp (row of /grasps) and its title."""

    row: int
    title: str


def gallery(out_png, panels: Sequence[Panel], grasps, hand: HandModel, surface_tris, radius: float,
            heading: str, columns: int = 5) -> int:
    """One 3-D panel per grasp; returns the number of panels drawn."""
    if not panels:
        _empty(out_png, f"{heading}\n\nno verified grasps to draw")
        return 0
    plt = _plt()
    ncol = min(columns, len(panels))
    nrow = math.ceil(len(panels) / ncol)
    fig = plt.figure(figsize=(3.3 * ncol, 3.3 * nrow + 0.9))
    for k, p in enumerate(panels):
        ax = fig.add_subplot(nrow, ncol, k + 1, projection="3d", computed_zorder=False)
        i = p.row
        draw_grasp(ax, surface_tris, hand, grasps.joint_positions[i], grasps.palm_position[i],
                   grasps.palm_quaternion_xyzw[i], grasps.contact_points[i],
                   grasps.contact_normals[i], grasps.contact_forces[i], radius=radius,
                   title=p.title)
    fig.suptitle(heading, fontsize=11)
    fig.text(0.5, 0.005, LEGEND, ha="center", va="bottom", fontsize=7, wrap=True)
    fig.subplots_adjust(left=0.01, right=0.99, top=1 - 0.95 / fig.get_figheight(),
                        bottom=0.5 / fig.get_figheight(), wspace=0.02, hspace=0.12)
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return len(panels)


def yield_vs_mu(out_png, mu, weight, verified, ratio_of, title: str) -> int:
    """Verified grasps against μ, one line per weight (paper Figs. 10, 15); returns lines."""
    mu, weight = np.asarray(mu, float), np.asarray(weight, float)
    verified = np.asarray(verified, bool)
    if len(mu) == 0:
        _empty(out_png, f"{title}\n\nno trials")
        return 0
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    weights = np.unique(np.round(weight, 9))
    per_cell = []
    for w in weights:
        sel = np.isclose(weight, w, rtol=0, atol=1e-9)
        mus = np.unique(mu[sel])
        won = [int(verified[sel & (mu == m)].sum()) for m in mus]
        per_cell += [int((sel & (mu == m)).sum()) for m in mus]
        ax.plot(mus, won, marker="o", label=f"weight {w:.3g} N (ratio {ratio_of(w):.2f})")
    lo, hi = min(per_cell), max(per_cell)
    ax.set_xlabel("friction coefficient μ")
    ax.set_ylabel("verified grasps")
    ax.set_ylim(bottom=0)
    ax.yaxis.get_major_locator().set_params(integer=True)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{title}\n{lo if lo == hi else f'{lo}–{hi}'} trials per (μ, weight) cell",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return len(weights)


def solve_times(out_png, seconds, verified, title: str) -> None:
    """Histogram of solve times, verified against rejected trials, log x axis."""
    t = np.asarray(seconds, float)
    verified = np.asarray(verified, bool)
    good = np.isfinite(t) & (t > 0)
    if not good.any():
        _empty(out_png, f"{title}\n\nno solve times")
        return
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    lo, hi = t[good].min(), t[good].max()
    bins = np.geomspace(lo / 1.05, hi * 1.05, 30)
    for sel, label, colour in ((verified, "verified", "tab:green"),
                               (~verified, "rejected", "tab:red")):
        x = t[good & sel]
        if len(x):
            ax.hist(x, bins=bins, histtype="stepfilled", alpha=0.45, color=colour,
                    label=f"{label} ({len(x)}, median {np.median(x) * 1e3:.0f} ms)")
            ax.axvline(np.median(x), color=colour, ls="--", lw=1)
    ax.set_xscale("log")
    ticks = [m * 10.0 ** k for k in range(-6, 4) for m in (1, 2, 5)]
    below = [x for x in ticks if x <= bins[0]][-1:]  # one tick either side of the data
    above = [x for x in ticks if x >= bins[-1]][:1]
    ticks = below + [x for x in ticks if bins[0] < x < bins[-1]] + above
    ax.set_xticks(ticks, [f"{x * 1e3:.4g} ms" for x in ticks])
    ax.set_xlim(ticks[0], ticks[-1])
    ax.set_xticks([], minor=True)
    ax.set_xlabel("solve time per trial")
    ax.set_ylabel("trials")
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)


def quality_bars(out_png, cluster_ids, columns: dict, title: str) -> int:
    """One bar chart per numeric per-cluster column; returns the number of charts."""
    numeric = {k: np.asarray(v, float) for k, v in columns.items()
               if np.asarray(v).dtype.kind in "biuf"}
    if not numeric:
        _empty(out_png, f"{title}\n\nno numeric cluster columns")
        return 0
    plt = _plt()
    n = len(numeric)
    ncol = min(3, n)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 2.8 * nrow + 0.5), squeeze=False)
    x = np.arange(len(cluster_ids))
    for ax, (name, v) in zip(axes.ravel(), numeric.items()):
        ax.bar(x, np.where(np.isfinite(v), v, 0.0), color="tab:blue")
        ax.set_title(name, fontsize=9)
        ax.set_xticks(x, [str(c) for c in cluster_ids], fontsize=7)
        ax.set_xlabel("cluster", fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return n
