"""The report's PNG figures (matplotlib, extra ``plot``), paper beside ours."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from console import require
from teleop_papers import paper


def _plt():
    require("matplotlib", "teleop-console[plot]")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plane(points: np.ndarray) -> np.ndarray:
    """The path in its own principal plane, centred (m)."""
    c = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    return c @ vt[:2].T


def fig6(paths: dict, file: Path) -> None:
    """Fig. 6: the EEF path at each pair over the hand's (each in its principal plane,
    divided by the hand path's RMS radius)."""
    plt = _plt()
    hand = _plane(paths["hand"])
    unit = float(np.sqrt((hand ** 2).sum(axis=1).mean()))
    pairs = [p for p in paths if p != "hand"]
    fig, axes = plt.subplots(3, 5, figsize=(12, 7.5))
    for ax, p in zip(axes.flat, pairs, strict=False):
        e = _plane(paths[p]) / unit
        ax.plot(*(hand / unit).T, color="0.6", lw=1, label="hand")
        ax.plot(*e.T, color="C0", lw=1, label="EEF")
        ax.set_title(f"{p[0]}:{p[1]}", fontsize=9)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
    for ax in list(axes.flat)[len(pairs):]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=6)
    fig.suptitle("Fig. 6: EEF path per ε_l:ε_a over the operator's hand path (hand RMS = 1)")
    fig.tight_layout()
    fig.savefig(file, dpi=60)
    plt.close(fig)


def tables_4_5(rows: list[dict], file: Path) -> None:
    """Tables 4–5: size and shape per pair, paper against both of our definitions."""
    plt = _plt()
    by = {r["pair"]: r for r in rows}
    groups = [("Table 4", list(paper.TABLE_4)), ("Table 5 (ε_a 5)", paper.TABLE_5_ROWS[0]),
              ("Table 5 (ε_a 6)", paper.TABLE_5_ROWS[1])]
    fig, axes = plt.subplots(2, 3, figsize=(11, 5.5))
    for col, (title, pairs) in enumerate(groups):
        x = np.arange(len(pairs))
        for row, (key, k) in enumerate((("size", 0), ("shape", 1))):
            ax = axes[row, col]
            ref = [(paper.TABLE_5.get(p) or paper.TABLE_4[p])[k] for p in pairs]
            ax.plot(x, ref, "ks-", label="paper")
            ax.plot(x, [by[p][f"extent_{key}"] for p in pairs], "o-", label="ours (extent)")
            ax.plot(x, [by[p][f"rms_{key}"] for p in pairs], "^--", label="ours (rms)")
            ax.set_xticks(x, [f"{a}:{b}" for a, b in pairs], fontsize=7)
            ax.set_title(f"{title} {key} ratio", fontsize=9)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(file, dpi=60)
    plt.close(fig)


def table_6(t6: dict, file: Path) -> None:
    """Table 6 as a scoreboard: mean time per ratio and the violation shares."""
    plt = _plt()
    pairs = list(paper.TABLE_6)
    x = np.arange(len(pairs))
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.5))
    theirs = [np.mean(paper.TABLE_6[p][0]) for p in pairs]
    ours = [np.mean([r["total_time_s"] for r in t6[p] if r.get("total_time_s")] or [np.nan])
            for p in pairs]
    a.bar(x - 0.2, theirs, 0.4, color="0.5", label="paper")
    a.bar(x + 0.2, ours, 0.4, color="C0", label="ours")
    a.set_xticks(x, [f"{p[0]}:{p[1]}" for p in pairs])
    a.set_ylabel("mean time (s)")
    a.legend(fontsize=7)
    touch = [paper.TABLE_6[p][1] / 4 for p in pairs]
    outs = [paper.TABLE_6[p][2] / 4 for p in pairs]
    for off, theirs_share, key, lab, col in (
            (-0.3, touch, "touch_violations", "touch", ("0.5", "C0")),
            (0.1, outs, "boundary_violation", "out", ("0.8", "C1"))):
        b.bar(x + off, theirs_share, 0.2, color=col[0], label=f"paper {lab}")
        b.bar(x + off + 0.2, [np.mean([bool(r[key]) for r in t6[p]]) for p in pairs], 0.2,
              color=col[1], label=f"ours {lab}")
    b.set_xticks(x, [f"{p[0]}:{p[1]}" for p in pairs])
    b.set_ylabel("share of trials")
    b.legend(fontsize=6)
    fig.suptitle("Table 6: pick-and-place per ε_l:ε_a")
    fig.tight_layout()
    fig.savefig(file, dpi=60)
    plt.close(fig)


def fig_11(reports: list[dict], file: Path) -> None:
    """Fig. 11: phase times, paper (mean ± SD) beside ours."""
    plt = _plt()
    names = list(paper.FIG_11)
    ok = [r for r in reports if r.get("success") is True] or reports
    ours = [[r["phases"].get(k, np.nan) for r in ok] for k in names]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.bar(x - 0.2, [paper.FIG_11[k][0] for k in names], 0.4,
           yerr=[paper.FIG_11[k][1] for k in names], color="0.5", label="paper")
    ax.bar(x + 0.2, [np.mean(v) for v in ours], 0.4, yerr=[np.std(v) for v in ours],
           color="C0", label="ours")
    ax.set_xticks(x, names)
    ax.set_ylabel("time (s)")
    ax.legend(fontsize=7)
    ax.set_title("Fig. 11: peg-in-hole phase times")
    fig.tight_layout()
    fig.savefig(file, dpi=60)
    plt.close(fig)
