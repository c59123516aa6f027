"""The figures of `bench/scale.py`, drawn from its JSON lines alone (so a saved JSONL redraws
them): symbol accuracy against horizon per model and arena, accuracy at horizons 5 and 10
against N, and the BPs the exploration needed against N. An arena run with several seeds
(`--seeds`) is drawn as the seeds' mean with their min–max range (`scale.across_seeds`); one
seed keeps its 95 % bootstrap band over starts."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from controller.experiments.scale import MODELS, across_seeds


def read_lines(path: Path) -> list[dict[str, Any]]:
    """The arena lines of a saved JSONL (the summary line and blank lines skipped)."""
    lines = [json.loads(t) for t in path.read_text().splitlines() if t.strip()]
    return [line for line in lines if "accuracy" in line]


def _hs(values: dict[str, Any]) -> list[int]:
    return sorted(int(h) for h, v in values.items() if v is not None)


def draw_scale(lines: Sequence[dict[str, Any]], folder: Path) -> list[Path]:
    """Write scale_horizon.png, scale_vs_n.png and scale_bps.png into `folder`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from controller.files import save_figure_atomic

    folder.mkdir(parents=True, exist_ok=True)
    lines = sorted(lines, key=lambda line: (line["K"], line["N"], line["seed"]))
    groups = across_seeds(lines)
    by_arena = {(g["N"], g["K"]): [line for line in lines if (line["N"], line["K"]) ==
                                   (g["N"], g["K"])] for g in groups}
    written = []

    fig, axes = plt.subplots(1, max(1, len(groups)), figsize=(4.2 * max(1, len(groups)), 3.8),
                             sharey=True, squeeze=False)
    for ax, group in zip(axes[0], groups, strict=False):
        seeded = by_arena[(group["N"], group["K"])]
        one = seeded[0] if len(seeded) == 1 else None
        for i, name in enumerate(MODELS):
            if one is not None:
                acc = one["accuracy"][name]
                hs = _hs(acc)
                mid = [acc[str(h)]["mean"] for h in hs]
                lo, hi = [acc[str(h)]["lo"] for h in hs], [acc[str(h)]["hi"] for h in hs]
            else:
                spread = group["accuracy"][name]
                hs = _hs(spread)
                mid = [spread[str(h)]["mean"] for h in hs]
                lo, hi = [spread[str(h)]["min"] for h in hs], [spread[str(h)]["max"] for h in hs]
            ax.plot(hs, mid, color=f"C{i}", marker="o", ms=3, label=name)
            ax.fill_between(hs, lo, hi, color=f"C{i}", alpha=0.15)
        ceiling = group["ceiling"]
        if _hs(ceiling):  # the best a predictor that knows the state can do
            hs = _hs(ceiling)
            ax.plot(hs, [ceiling[str(h)]["mean"] for h in hs], "k:", label="ceiling")
        if one is not None and one.get("history_ceiling"):  # knows only the history
            hc = one["history_ceiling"]
            hs = sorted(int(h) for h in hc)
            ax.plot(hs, [hc[str(h)] for h in hs], "k--", lw=0.8, label="history ceiling")
        if one is not None:
            title = (f"N = {one['N']}, K = {one['K']}: {one['true_graph']['states']} states "
                     f"from the start, {one['test_graph_states']} held out; {one['bps']} BPs")
        else:
            title = (f"N = {group['N']}, K = {group['K']}: {len(seeded)} seeds (layouts), "
                     f"{group['bps']['mean']:.0f} BPs (mean)")
        ax.set_title(title, fontsize=8)
        ax.set_xlabel("horizon (decisions)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("symbol accuracy (band: 95 % CI; seeds: range)")
    axes[0][-1].legend(fontsize=8)
    written.append(_save(fig, folder / "scale_horizon.png", save_figure_atomic, plt))

    fig, ax = plt.subplots(figsize=(5.5, 4))
    ns = sorted({g["N"] for g in groups})
    ks = sorted({g["K"] for g in groups})
    for k, marker in zip(ks, "osD^v<>", strict=False):  # one line per K (sorted by N within)
        of_k = [g for g in groups if g["K"] == k]
        tag = f", K = {k}" if len(ks) > 1 else ""
        for i, name in enumerate(MODELS):
            for h, style in (("5", "-"), ("10", "--")):
                points = [(g["N"], g["accuracy"][name].get(h)) for g in of_k]
                points = [(n, v) for n, v in points if v is not None]
                if points:
                    ax.errorbar([n for n, _ in points], [v["mean"] for _, v in points],
                                yerr=[[v["mean"] - v["min"] for _, v in points],
                                      [v["max"] - v["mean"] for _, v in points]],
                                fmt=style, color=f"C{i}", marker=marker, capsize=3,
                                label=f"{name} h{h}{tag}")
    ax.set_xlabel("landmarks N")
    ax.set_ylabel("symbol accuracy (bars: the seeds' range)")
    ax.set_xticks(ns)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:  # no line when no arena reached horizon 5
        ax.legend(fontsize=7, ncol=2)
    written.append(_save(fig, folder / "scale_vs_n.png", save_figure_atomic, plt))

    fig, ax = plt.subplots(figsize=(5.5, 4))
    for k, marker in zip(ks, "osD^v<>", strict=False):
        of_k = [g for g in groups if g["K"] == k]
        ax.errorbar([g["N"] for g in of_k], [g["bps"]["mean"] for g in of_k],
                    yerr=[[g["bps"]["mean"] - g["bps"]["min"] for g in of_k],
                          [g["bps"]["max"] - g["bps"]["mean"] for g in of_k]],
                    marker=marker, capsize=3,
                    label="BPs explored" + (f", K = {k}" if len(ks) > 1 else ""))
    for line in lines:
        if len(by_arena[(line["N"], line["K"])]) == 1:
            ax.annotate(line["stopped_by"], (line["N"], line["bps"]),
                        textcoords="offset points", xytext=(4, 4), fontsize=8)
        else:
            ax.plot([line["N"]], [line["bps"]], ".", color="grey")  # each seed's own
    ceilings = sorted({(line["N"], line["max_bps"]) for line in lines})
    ax.plot([n for n, _ in ceilings], [m for _, m in ceilings], ":", color="grey",
            label="ceiling")
    ax.set_xlabel("landmarks N")
    ax.set_ylabel("branching points")
    ax.set_xticks(ns)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    written.append(_save(fig, folder / "scale_bps.png", save_figure_atomic, plt))
    return written


def _save(fig: Any, path: Path, save: Any, plt: Any) -> Path:
    fig.tight_layout()
    save(fig, path)
    plt.close(fig)
    return path
