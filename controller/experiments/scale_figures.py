"""The figures of `bench/scale.py`, drawn from its JSON lines alone (so a saved JSONL redraws
them): symbol accuracy against horizon per model and arena, accuracy at horizons 5 and 10
against N, and the BPs the exploration needed against N."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from controller.experiments.scale import MODELS


def read_lines(path: Path) -> list[dict[str, Any]]:
    """The arena lines of a saved JSONL (the summary line and blank lines skipped)."""
    lines = [json.loads(t) for t in path.read_text().splitlines() if t.strip()]
    return [line for line in lines if "accuracy" in line]


def draw_scale(lines: Sequence[dict[str, Any]], folder: Path) -> list[Path]:
    """Write scale_horizon.png, scale_vs_n.png and scale_bps.png into `folder`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from controller.files import save_figure_atomic

    folder.mkdir(parents=True, exist_ok=True)
    lines = sorted(lines, key=lambda line: (line["K"], line["N"]))
    written = []

    fig, axes = plt.subplots(1, max(1, len(lines)), figsize=(4.2 * max(1, len(lines)), 3.8),
                             sharey=True, squeeze=False)
    for ax, line in zip(axes[0], lines, strict=False):
        for i, name in enumerate(MODELS):
            acc = line["accuracy"][name]
            hs = sorted(int(h) for h in acc)
            mean = [acc[str(h)]["mean"] for h in hs]
            ax.plot(hs, mean, color=f"C{i}", marker="o", ms=3, label=name)
            ax.fill_between(hs, [acc[str(h)]["lo"] for h in hs],
                            [acc[str(h)]["hi"] for h in hs], color=f"C{i}", alpha=0.15)
        if line.get("ceiling"):  # the best a predictor that knows the state can do
            hs = sorted(int(h) for h in line["ceiling"])
            ax.plot(hs, [line["ceiling"][str(h)] for h in hs], "k:", label="ceiling")
        if line.get("history_ceiling"):  # the best one that knows only the history's symbols
            hs = sorted(int(h) for h in line["history_ceiling"])
            ax.plot(hs, [line["history_ceiling"][str(h)] for h in hs], "k--", lw=0.8,
                    label="history ceiling")
        ax.set_title(f"N = {line['N']}, K = {line['K']}: {line['true_graph']['states']} states "
                     f"from the start, {line['test_graph_states']} held out; {line['bps']} BPs",
                     fontsize=8)
        ax.set_xlabel("horizon (decisions)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("symbol accuracy (95 % bootstrap band)")
    axes[0][-1].legend(fontsize=8)
    written.append(_save(fig, folder / "scale_horizon.png", save_figure_atomic, plt))

    fig, ax = plt.subplots(figsize=(5.5, 4))
    ns = [line["N"] for line in lines]
    ks = sorted({line["K"] for line in lines})
    for k, marker in zip(ks, "osD^v<>", strict=False):  # one line per K (sorted by N within)
        group = [line for line in lines if line["K"] == k]
        tag = f", K = {k}" if len(ks) > 1 else ""
        for i, name in enumerate(MODELS):
            for h, style in (("5", "-"), ("10", "--")):
                ys = [line["accuracy"][name].get(h, {}).get("mean") for line in group]
                if any(y is not None for y in ys):
                    ax.plot([line["N"] for line in group], ys, style, color=f"C{i}",
                            marker=marker, label=f"{name} h{h}{tag}")
    ax.set_xlabel("landmarks N")
    ax.set_ylabel("symbol accuracy")
    ax.set_xticks(sorted(set(ns)))
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:  # no line when no arena reached horizon 5
        ax.legend(fontsize=7, ncol=2)
    written.append(_save(fig, folder / "scale_vs_n.png", save_figure_atomic, plt))

    fig, ax = plt.subplots(figsize=(5.5, 4))
    for k, marker in zip(ks, "osD^v<>", strict=False):
        group = [line for line in lines if line["K"] == k]
        ax.plot([line["N"] for line in group], [line["bps"] for line in group], marker=marker,
                label="BPs explored" + (f", K = {k}" if len(ks) > 1 else ""))
    for line in lines:
        ax.annotate(line["stopped_by"],
                    (line["N"], line["bps"]), textcoords="offset points", xytext=(4, 4),
                    fontsize=8)
    ceilings = sorted({(line["N"], line["max_bps"]) for line in lines})
    ax.plot([n for n, _ in ceilings], [m for _, m in ceilings], ":", color="grey",
            label="ceiling")
    ax.set_xlabel("landmarks N")
    ax.set_ylabel("branching points")
    ax.set_xticks(sorted(set(ns)))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    written.append(_save(fig, folder / "scale_bps.png", save_figure_atomic, plt))
    return written


def _save(fig: Any, path: Path, save: Any, plt: Any) -> Path:
    fig.tight_layout()
    save(fig, path)
    plt.close(fig)
    return path
