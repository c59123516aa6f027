"""The EFSM figures as PNG: the true graph (the chapter's Figure 12), the tree of predicted
programs (Figure 13: length 5, beginning with 1, 16 leaves, unclear outputs E) and an executed
path drawn on the arena. Written atomically."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, FancyArrowPatch

from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.models.forecaster import FloatArray, Forecaster
from controller.efsm.truth.graph import EfsmGraph
from controller.files import save_figure_atomic

_RGB = {"R": "tab:red", "G": "tab:green", "B": "tab:blue", "E": "0.5"}


def _save(fig: Figure, path: Path) -> None:
    try:
        save_figure_atomic(fig, path)
    finally:
        plt.close(fig)


def _arena(ax: Any, arena: Any) -> None:
    for w in arena.walls:
        ax.plot([w.x1, w.x2], [w.y1, w.y2], color="0.3", lw=2)
    for o in arena.objects:
        ax.add_patch(Circle((o.x, o.y), o.radius, color=np.array(o.colour) / 255))
        ax.annotate(str(o.id), (o.x, o.y + o.radius + 12), ha="center", fontsize=8)
    ax.set_aspect("equal")


def draw_graph(graph: EfsmGraph, positions: dict[str, tuple[float, float, float]],
               path: Path, arena: Any | None = None) -> None:
    """States at the robot's position when it met them; arcs labelled 'decision/d'."""
    fig, ax = plt.subplots(figsize=(9, 6.5))
    if arena is not None:
        _arena(ax, arena)
    for (src, a), tr in sorted(graph.transitions.items()):
        p, q = positions[src][:2], positions[tr.target][:2]
        arrow = FancyArrowPatch(p, q, arrowstyle="-|>", mutation_scale=10, lw=0.8,
                                connectionstyle=f"arc3,rad={0.25 if a else -0.25}",
                                color="tab:orange" if a else "tab:purple", alpha=0.8)
        ax.add_patch(arrow)
        mid = (np.array(p) + np.array(q)) / 2
        ax.annotate(f"{a}/{tr.d:.2f}", mid, fontsize=6, color=arrow.get_edgecolor())
    for state, (x, y, _) in positions.items():
        sym = graph.symbol(state)
        ax.plot(x, y, "o", ms=11, mfc=_RGB[sym[0]] if not sym.endswith("o") else "white",
                mec=_RGB[sym[0]], mew=2)
        ax.annotate(state, (x, y), xytext=(6, 6), textcoords="offset points", fontsize=7)
    ax.set_title("true EFSM graph (arc: decision/d; purple 0, orange 1; filled = reached)")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    _save(fig, path)


@dataclass(frozen=True)
class TreeNode:
    """One arc of the tree of predicted programs: the program up to it and what it predicts."""

    program: tuple[int, ...]
    d: float  # predicted distance of the arc's last decision
    symbol: str  # predicted output; E = unclear


def program_tree(model: Forecaster, history: FloatArray, current: FloatArray,
                 scheme: SymbolScheme, depth: int = 5, first: int = 1) -> list[TreeNode]:
    """Every prefix of the 2^(depth−1) programs of length `depth` beginning with `first`,
    predicted closed loop, in breadth-first order (the chapter's Figure 13: depth 5, 16
    leaves)."""
    if depth < 1 or first not in (0, 1):
        raise ValueError(f"depth {depth} must be ≥ 1 and first {first} 0 or 1")
    n_s = len(scheme.channels)
    roll = model.start(history, current)
    progs: list[tuple[int, ...]] = [(first,)]
    y = roll.step(np.array([first], dtype=np.int64))
    nodes = [TreeNode((first,), float(y[0, n_s]), scheme.symbol(y[0, :n_s]))]
    for _ in range(2, depth + 1):
        n = len(progs)
        roll = roll.select(np.repeat(np.arange(n), 2))
        dec = np.tile(np.array([0, 1], dtype=np.int64), n)
        y = roll.step(dec)
        progs = [(*progs[i // 2], int(dec[i])) for i in range(2 * n)]
        nodes += [TreeNode(p, float(row[n_s]), scheme.symbol(row[:n_s]))
                  for p, row in zip(progs, y, strict=True)]
    return nodes


def draw_tree(model: Forecaster, history: FloatArray, current: FloatArray,
              scheme: SymbolScheme, path: Path, depth: int = 5, first: int = 1,
              title: str = "") -> list[TreeNode]:
    """The chapter's Figure 13: programs of length `depth` beginning with `first`, each arc
    labelled with the motor command and the predicted distance, each node with the predicted
    output (Ro, R, Go, G, Bo, B; E = unclear). Returns the tree drawn."""
    nodes = program_tree(model, history, current, scheme, depth, first)
    leaves = 2 ** (depth - 1)
    fig, ax = plt.subplots(figsize=(3 + 2.4 * depth, 1.5 + 0.5 * leaves))

    def row(program: tuple[int, ...]) -> float:
        """Vertical place: the leaves of a node's subtree centred on it, 1 apart."""
        rest = depth - len(program)
        index = int("".join(map(str, program[1:])) or "0", 2) if len(program) > 1 else 0
        return float((index + 0.5) * 2.0 ** rest - leaves / 2)

    ax.plot(0, 0, "ks", ms=8)
    for node in nodes:
        level, yy = len(node.program), row(node.program)
        parent = row(node.program[:-1]) if level > 1 else 0.0
        ax.plot([level - 1, level], [parent, yy], color="0.4", lw=1)
        ax.plot(level, yy, "o", color=_RGB.get(node.symbol[0], "0.5"), ms=9)
        ax.annotate(node.symbol, (level, yy), xytext=(7, -3), textcoords="offset points",
                    fontsize=8, fontweight="bold" if node.symbol == "E" else "normal")
        ax.annotate(f"{node.program[-1]}, {node.d:.2f}", (level - 0.5, (parent + yy) / 2),
                    fontsize=7, ha="center", va="bottom")
    ax.set_xlim(-0.3, depth + 0.6)
    ax.set_xlabel("branching points ahead")
    ax.set_yticks([])
    ax.set_title(title or f"predicted programs of length {depth} beginning with {first} "
                 "(arc: command, distance; E = unclear)")
    _save(fig, path)
    return nodes


def draw_path(arena: Any, poses: Sequence[tuple[float, float, float]], path: Path,
              bps: Sequence[tuple[float, float, str]] = (), title: str = "") -> None:
    """The robot's track on the arena, branching points marked with their symbols."""
    fig, ax = plt.subplots(figsize=(9, 6.5))
    _arena(ax, arena)
    if poses:
        xy = np.array([p[:2] for p in poses])
        ax.plot(xy[:, 0], xy[:, 1], color="k", lw=1)
        ax.plot(*xy[0], "k^", ms=9)
    for x, y, label in bps:
        ax.plot(x, y, "o", ms=7, mfc="yellow", mec="k")
        ax.annotate(label, (x, y), xytext=(5, 5), textcoords="offset points", fontsize=8)
    ax.set_title(title or "executed path")
    _save(fig, path)


_POLICY_COLOURS = {"random": "tab:gray", "balanced": "tab:blue", "uncertain": "tab:orange"}


def draw_online(runs: Sequence[dict[str, Any]], path: Path, smooth: int = 20,
                title: str = "On-line exploration of the efsm arena") -> None:
    """On-line exploration runs (as `bench/explore_online.py` records them): above, the
    prequential symbol error (mean over horizons 1–5, moving mean over `smooth` BPs); below,
    the true held-out symbol accuracy (mean of h1–h5) of the model at each checkpoint, a star
    at the model returned at the stop. One line per run, a colour per policy."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    seen: set[str] = set()
    for run in runs:
        colour = _POLICY_COLOURS.get(run["policy"], "k")
        label = run["policy"] if run["policy"] not in seen else None
        seen.add(run["policy"])
        err = np.array([np.nanmean([np.nan if e is None else e for e in row])
                        if any(e is not None for e in row) else np.nan
                        for row in run["prequential"]])
        ok = ~np.isnan(err)
        if ok.any():
            bps = np.flatnonzero(ok) + 1
            mean = np.convolve(err[ok], np.ones(smooth) / smooth, mode="valid") \
                if ok.sum() >= smooth else err[ok]
            top.plot(bps[len(bps) - len(mean):], mean, color=colour, lw=1, alpha=0.8,
                     label=label)
        cps = sorted((int(n), float(np.mean([v["symbol_accuracy"] for v in h.values()])))
                     for n, h in run.get("checkpoints", {}).items())
        if cps:
            bottom.plot(*zip(*cps, strict=True), color=colour, lw=1, marker=".", alpha=0.8,
                        label=label)
        final = float(np.mean([v["symbol_accuracy"] for v in run["horizons"].values()]))
        bottom.plot([run["bps"]], [final], marker="*", ms=10, color=colour)
    top.set_ylabel(f"prequential symbol error\n(mean of k=1..5, last {smooth} BPs)")
    top.set_ylim(bottom=0)
    top.legend(loc="upper right")
    bottom.axhline(0.97, color="k", lw=0.8, ls="--")
    bottom.set_ylabel("held-out symbol accuracy\n(mean of h1–h5; ★ at the stop)")
    bottom.set_xlabel("branching points explored")
    bottom.set_ylim(top=1.0)
    bottom.legend(loc="lower right")
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)
