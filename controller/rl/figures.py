"""The chapter's figures as PNG: test paths with time marks, Q over 200 steps, Gaussians."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle

from controller.files import save_figure_atomic
from controller.rl.evaluate import Comparison, Trace

ACTION_LABELS = ("0 left", "1 forward", "2 right")


class WallLike(Protocol):
    x1: float
    y1: float
    x2: float
    y2: float


class ObjectLike(Protocol):
    x: float
    y: float
    radius: float
    colour: tuple[int, int, int]


class ArenaLike(Protocol):
    @property
    def name(self) -> str: ...

    @property
    def walls(self) -> list[Any]: ...

    @property
    def objects(self) -> list[Any]: ...


def plot_path(path: Path, arena: ArenaLike, trace: Trace, mark_every: int = 50) -> None:
    """The true path (from the simulator's probe) with the step number every `mark_every`."""
    if not trace.truth:
        raise ValueError("a path figure needs a trace recorded with a probe")
    fig, ax = plt.subplots(figsize=(6, 5))
    for w in arena.walls:
        ax.plot([w.x1, w.x2], [w.y1, w.y2], color="black", lw=2)
    for o in arena.objects:
        red = o.colour[0] > 1.6 * max(o.colour[1], o.colour[2])
        ax.add_patch(Circle((o.x, o.y), o.radius, facecolor="#d33" if red else "none",
                                edgecolor="black", alpha=0.8 if red else 1.0))
    xs = np.array([s.x for s in trace.truth])
    ys = np.array([s.y for s in trace.truth])
    ax.plot(xs, ys, color="tab:blue", lw=1)
    for i in range(0, len(xs), mark_every):
        ax.plot(xs[i], ys[i], "o", color="tab:blue", ms=3)
        ax.annotate(str(i), (xs[i], ys[i]), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_aspect("equal")
    ax.set_title(f"Test path in {arena.name}, {len(xs) - 1} steps (numbers: time step)")
    fig.tight_layout()
    try:
        save_figure_atomic(fig, path, dpi=120)
    finally:
        plt.close(fig)


def plot_q(path: Path, trace: Trace, which: str, steps: int = 200) -> None:
    """`which` is "q_c", "q_a" or "q" (joint) for the first `steps` greedy steps."""
    decisions = [d for d in trace.decisions[:steps] if d is not None]
    if not decisions:
        raise ValueError("a Q figure needs a trace of the learned policy")
    q = np.array([getattr(d, which) for d in decisions])
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for a in range(q.shape[1]):
        ax.plot(q[:, a], label=ACTION_LABELS[a], lw=1)
    titles = {"q_c": "Q-values of module C", "q_a": "Q-values of module A", "q": "Joint Q-values"}
    ax.set_title(f"{titles[which]} over {len(decisions)} test steps")
    ax.set_xlabel("step")
    ax.legend(fontsize=8)
    fig.tight_layout()
    try:
        save_figure_atomic(fig, path, dpi=120)
    finally:
        plt.close(fig)


def plot_gaussians(path: Path, gaussians_c: list[int], gaussians_a: list[int]) -> None:
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(gaussians_c, label="module C")
    ax.plot(gaussians_a, label="module A")
    ax.set_xlabel("exploration step")
    ax.set_ylabel("Gaussians allocated")
    ax.legend()
    fig.tight_layout()
    try:
        save_figure_atomic(fig, path, dpi=120)
    finally:
        plt.close(fig)


def write_figures(folder: Path, arena: ArenaLike, result: Comparison,
                  meta: dict[str, Any]) -> list[str]:
    """The figures of one evaluation (first seed's learned run); returns their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    trace = result.traces["learned"][0]
    out = [folder / f"path_{arena.name}.png", folder / "q_c.png", folder / "q_a.png",
           folder / "q_joint.png"]
    plot_path(out[0], arena, trace)
    plot_q(out[1], trace, "q_c")
    plot_q(out[2], trace, "q_a")
    plot_q(out[3], trace, "q")
    if meta.get("gaussians_c") and meta.get("gaussians_a"):
        out.append(folder / "gaussians.png")
        plot_gaussians(out[-1], list(meta["gaussians_c"]), list(meta["gaussians_a"]))
    return [str(p) for p in out]
