"""RL sensitivity: one-parameter sweeps (`khepera sweep rl`) gathered into one table and figure.

Each folder is the OUT of one `khepera sweep rl --grid KEY=V1,V2,... --set arena=A` run, named
A_KEY (e.g. e2_epsilon). Prints a Markdown table per arena (each cell: mean over the seeds and
the 95 % t-interval the sweep wrote) and draws, with --figure, a grid of panels: one column per
parameter, one row per metric, a line per arena with its interval.

Run (after the sweeps; commands in bench/RESULTS.md):
    .venv/bin/python bench/rl_sensitivity.py SWEEPS_DIR [--figure bench/figures/rl_sensitivity.png]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import _bench  # noqa: F401  (first: takes bench/ off sys.path)

METRICS = {"collisions_per_1000_world": "contacts /1000 (world)",
           "collisions_per_1000": "contacts /1000 (robot)",
           "near_red_fraction": "near red", "distinct_objects": "red objects visited",
           "forward_per_step": "mm forward /step"}


def load(folder: Path) -> tuple[str, list[dict[str, str]]]:
    """The swept key and the rows of a sweep's results.csv."""
    with (folder / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{folder}/results.csv: no rows")
    return next(iter(rows[0])), rows


def cell(row: dict[str, str], metric: str) -> str:
    mean, lo, hi = (float(row[f"{metric}_{k}"]) for k in ("mean", "lo", "hi"))
    return f"{mean:.3g} [{lo:.3g}, {hi:.3g}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweeps", type=Path)
    ap.add_argument("--figure", type=Path)
    args = ap.parse_args()
    found = sorted(p for p in args.sweeps.iterdir() if (p / "results.csv").exists())
    data = {p.name: load(p) for p in found}
    arenas = sorted({name.split("_", 1)[0] for name in data})
    keys = list(dict.fromkeys(name.split("_", 1)[1] for name in data))
    for arena in arenas:
        print(f"\n{arena}\n")
        print("| parameter | value | runs | " + " | ".join(METRICS.values()) + " |")
        print("|---|---|---|" + "---|" * len(METRICS))
        for key in keys:
            if f"{arena}_{key}" not in data:
                continue
            column, rows = data[f"{arena}_{key}"]
            for row in rows:
                print(f"| {column} | {row[column]} | {row['runs']} | "
                      + " | ".join(cell(row, m) for m in METRICS) + " |")
    if args.figure is None:
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = ("collisions_per_1000_world", "near_red_fraction", "distinct_objects")
    fig, axes = plt.subplots(len(shown), len(keys), figsize=(2.6 * len(keys), 2.2 * len(shown)),
                             squeeze=False, sharey="row")
    for j, key in enumerate(keys):
        for arena in arenas:
            if f"{arena}_{key}" not in data:
                continue
            column, rows = data[f"{arena}_{key}"]
            xs = [float(r[column]) for r in rows]
            for i, metric in enumerate(shown):
                mean = [float(r[f"{metric}_mean"]) for r in rows]
                lo = [float(r[f"{metric}_lo"]) for r in rows]
                hi = [float(r[f"{metric}_hi"]) for r in rows]
                axes[i][j].plot(xs, mean, marker="o", label=arena)
                axes[i][j].fill_between(xs, lo, hi, alpha=0.2)
        axes[-1][j].set_xlabel(key)
    for i, metric in enumerate(shown):
        axes[i][0].set_ylabel(METRICS[metric])
    axes[0][0].legend()
    fig.tight_layout()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=90)
    print(f"\nwrote {args.figure}")


if __name__ == "__main__":
    main()
