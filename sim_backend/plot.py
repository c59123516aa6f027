"""Pictures of the simulator for people: an arena map and camera frames, written as PNG files.

Files are written atomically (a temporary file in the same folder, then `os.replace`).
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, never a window

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle

from protocol.robot_model import RobotModel, load_robot_model
from sim_backend.arena import Arena
from sim_backend.camera import Frame


def _atomic_png(path: Path, write: object) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)  # type: ignore[operator]
        # mkstemp makes the file 0600; give it the mode any file the user writes gets.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def draw_arena(arena: Arena, out: Path, model: RobotModel | None = None) -> None:
    """A top view: walls, objects in their colours with their ids, lamps, the start pose."""
    model = model if model is not None else load_robot_model(arena.robot)
    fig, ax = plt.subplots(figsize=(7, 7 * _aspect(arena)), dpi=110)
    r, g, b = (c / 255 * 0.5 + 0.5 for c in arena.floor_colour)
    ax.set_facecolor((r, g, b))
    for w in arena.walls:
        ax.plot([w.x1, w.x2], [w.y1, w.y2], color="0.25", lw=2.5 * min(1.0, w.reflectivity) + 0.5,
                solid_capstyle="round")
    for o in arena.objects:
        ax.add_patch(Circle((o.x, o.y), o.radius, facecolor=np.array(o.colour) / 255,
                            edgecolor="black", lw=0.8))
        ax.annotate(f"{o.id}", (o.x, o.y), ha="center", va="center", fontsize=8,
                    color="black" if sum(o.colour) > 450 else "white")
    for la in arena.lamps:
        ax.plot(la.x, la.y, marker="*", markersize=16, color="gold", markeredgecolor="black")
    s = arena.start
    r = model.body_radius_mm
    ax.add_patch(Circle((s.x, s.y), r, facecolor="none", edgecolor="black", lw=1.2))
    ax.arrow(s.x, s.y, 1.6 * r * math.cos(s.theta), 1.6 * r * math.sin(s.theta),
             width=r * 0.12, color="black", length_includes_head=True)
    ax.set_aspect("equal")
    xmin, ymin, xmax, ymax = arena.bounds()
    pad = 0.04 * max(xmax - xmin, ymax - ymin)
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    unit = "units" if model.name == "chapter-rl" else "mm"
    ax.set_xlabel(f"x ({unit})")
    ax.set_ylabel(f"y ({unit})")
    ax.set_title(f"arena {arena.name!r} — robot {model.name} (start pose shown)")
    fig.tight_layout()
    _atomic_png(out, lambda tmp: fig.savefig(tmp, format="png"))
    plt.close(fig)


def _aspect(arena: Arena) -> float:
    xmin, ymin, xmax, ymax = arena.bounds()
    return float(min(1.4, max(0.6, (ymax - ymin) / max(xmax - xmin, 1e-9))))


def save_frame(frame: Frame, out: Path, scale: int = 1) -> None:
    """A camera frame as PNG, each pixel enlarged to scale × scale."""
    if scale < 1:
        raise ValueError(f"scale must be >= 1, got {scale}")
    big = np.repeat(np.repeat(frame, scale, axis=0), scale, axis=1)
    _atomic_png(out, lambda tmp: plt.imsave(tmp, big, format="png"))
