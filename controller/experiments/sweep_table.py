"""A sweep's table and figures: per cell, each metric's mean over the seeds finished and its
95 % Student-t interval (`controller.rl.stats.mean_ci95`), as `DIR/results.csv` (one row per
cell: the grid's keys, `runs`, then `METRIC_mean`, `METRIC_lo`, `METRIC_hi`, `METRIC_n` per
metric) and `DIR/results.json`; a line figure per headline metric for a 1-D grid, a heat map
for a 2-D grid (`DIR/sweep_METRIC.png`). Parquet would need pyarrow, which the project does not
install; CSV and JSON carry the same table.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from controller.rl.stats import mean_ci95

if TYPE_CHECKING:
    from controller.experiments.sweep import Spec

TABLE_FORMAT, TABLE_VERSION = "khepera-sweep-results", 1


def cell_rows(spec: Spec, records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per cell of `spec` (in grid order): {"cell", "runs", "seeds", "metrics": {name:
    {"mean", "ci95", "n"}}}; a metric a run left undefined (None) counts for `n` only where
    defined, and a cell with no finished run has every mean None."""
    by_cell: dict[str, list[dict[str, Any]]] = {}
    for r in records:
        by_cell.setdefault(_key(_cell_of(spec, r)), []).append(r)
    names: list[str] = []
    for r in records:
        names += [m for m in r["metrics"] if m not in names]
    rows = []
    for cell in spec.cells():
        runs = sorted(by_cell.get(_key(cell), []), key=lambda r: int(r["seed"]))
        metrics: dict[str, Any] = {}
        for name in names:
            values = [float(r["metrics"][name]) for r in runs
                      if r["metrics"].get(name) is not None]
            metrics[name] = {**mean_ci95(values), "n": len(values)} if values else \
                {"mean": None, "ci95": None, "n": 0}
        rows.append({"cell": cell, "runs": len(runs), "seeds": [r["seed"] for r in runs],
                     "seconds": sum(float(r.get("seconds", 0.0)) for r in runs),
                     "metrics": metrics})
    return rows


def _cell_of(spec: Spec, record: dict[str, Any]) -> dict[str, Any]:
    """The record's cell from its settings, as a rerun finds it (`run_key`): a run finished by
    a sweep over other keys names that sweep's keys in its "cell"."""
    params = record.get("params")
    if params is None:
        return dict(record["cell"])
    return {k: params[k] for k in spec.grid if k in params}


def _key(cell: dict[str, Any]) -> str:
    return json.dumps(cell, sort_keys=True)


def csv_text(spec: Spec, rows: list[dict[str, Any]]) -> str:
    names = list(rows[0]["metrics"]) if rows else []
    header = [*spec.grid, "runs"]
    for name in names:
        header += [f"{name}_mean", f"{name}_lo", f"{name}_hi", f"{name}_n"]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        line: list[Any] = [_cell_text(row["cell"][k]) for k in spec.grid] + [row["runs"]]
        for name in names:
            m = row["metrics"][name]
            lo, hi = m["ci95"] if m["ci95"] is not None else ("", "")
            line += ["" if m["mean"] is None else m["mean"], lo, hi, m["n"]]
        writer.writerow(line)
    return buf.getvalue()


def _cell_text(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value)


def write_table(out: Path, spec: Spec, records: list[dict[str, Any]]) -> dict[str, Any]:
    """results.csv, results.json and the figures; returns what results.json holds."""
    from controller.experiments.sweep_runs import HEADLINE
    from controller.files import write_json_atomic, write_text_atomic

    rows = cell_rows(spec, records)
    names = list(rows[0]["metrics"]) if rows else []
    shown = [m for m in HEADLINE.get(spec.kind, ()) if m in names] or names[:4]
    table: dict[str, Any] = {
        "format": TABLE_FORMAT, "version": TABLE_VERSION, "kind": spec.kind,
        "grid": spec.grid, "seeds": spec.seeds, "fixed": spec.fixed,
        "runs": {"finished": len(records), "total": len(spec.cells()) * len(spec.seeds)},
        "interval": "95 % Student t over seeds", "cells": rows,
        "figures": write_figures(out, spec, rows, shown)}
    write_text_atomic(out / "results.csv", csv_text(spec, rows))
    write_json_atomic(out / "results.json", table)
    return table


def write_figures(out: Path, spec: Spec, rows: list[dict[str, Any]],
                  metrics: list[str]) -> list[str]:
    """Lines (1-D grid) or heat maps (2-D) of each metric's cell means; none for 3-D and up."""
    if len(spec.grid) > 2 or not any(r["runs"] for r in rows):
        return []
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from controller.files import save_figure_atomic

    written = []
    for name in metrics:
        fig, ax = plt.subplots(figsize=(5.5, 4))
        if len(spec.grid) == 1:
            _lines(ax, spec, rows, name)
        else:
            _heat(fig, ax, spec, rows, name)
        ax.set_title(f"{spec.kind}: {name} (mean over seeds)")
        fig.tight_layout()
        path = out / f"sweep_{name}.png"
        save_figure_atomic(fig, path)
        plt.close(fig)
        written.append(path.name)
    return written


def _positions(values: list[Any]) -> tuple[list[float], bool]:
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
    return ([float(v) for v in values] if numeric else list(map(float, range(len(values))))), \
        numeric


def _lines(ax: Any, spec: Spec, rows: list[dict[str, Any]], name: str) -> None:
    (key, values), = spec.grid.items()
    xs, numeric = _positions(values)
    pts = [(x, r["metrics"][name]) for x, r in zip(xs, rows, strict=True)
           if r["metrics"][name]["mean"] is not None]
    means = [m["mean"] for _, m in pts]
    lo = [m["mean"] - m["ci95"][0] for _, m in pts]
    hi = [m["ci95"][1] - m["mean"] for _, m in pts]
    ax.errorbar([x for x, _ in pts], means, yerr=[lo, hi], marker="o", capsize=4,
                label="mean, 95 % t-interval")
    if not numeric:
        ax.set_xticks(xs, [_cell_text(v) for v in values])
    ax.set_xlabel(key)
    ax.set_ylabel(name)
    ax.legend(fontsize=8)


def heat_grid(spec: Spec, rows: list[dict[str, Any]], name: str) -> Any:
    """The means of `name` as an array [index of the 2nd key's value, index of the 1st's]."""
    import numpy as np

    (_, vx), (_, vy) = spec.grid.items()
    grid = np.full((len(vy), len(vx)), np.nan)
    for i, row in enumerate(rows):  # cells are in product order: 1st key outer, 2nd inner
        mean = row["metrics"][name]["mean"]
        grid[i % len(vy), i // len(vy)] = math.nan if mean is None else mean
    return grid


def _heat(fig: Any, ax: Any, spec: Spec, rows: list[dict[str, Any]], name: str) -> None:
    import numpy as np

    (kx, vx), (ky, vy) = spec.grid.items()
    grid = heat_grid(spec, rows, name)
    image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    middle = np.nanmean(grid)
    for (y, x), v in np.ndenumerate(grid):
        if not math.isnan(v):  # dark text on viridis' bright half
            ax.text(x, y, f"{v:.3g}", ha="center", va="center", fontsize=8,
                    color="k" if v > middle else "w")
    ax.set_xticks(range(len(vx)), [_cell_text(v) for v in vx])
    ax.set_yticks(range(len(vy)), [_cell_text(v) for v in vy])
    ax.set_xlabel(kx)
    ax.set_ylabel(ky)
    fig.colorbar(image, ax=ax, label=name)
