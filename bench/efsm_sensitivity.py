"""EFSM sensitivity: `khepera sweep efsm` folders gathered into Markdown tables and one figure.

Each SWEEP folder is the OUT of one `khepera sweep efsm --grid ...` run (e.g. BPs × camera
noise, or hidden units). The numbers are recomputed here from the runs themselves
(`SWEEP/runs/*.json`, the records that belong to the grid, seeds and fixed settings of
`SWEEP/results.json`, placed in a cell by their settings), so that a run copied from another
sweep with the same settings counts, as it does for the sweep's own rerun.
Per cell: mean over the seeds finished and 95 % Student-t interval of symbol accuracy at h1 and
at the last horizon, MSE at h1 on the held-out run and the final training MSE (the gap between
them is what overfitting would widen) and the BPs explored; "missing" is seeds asked minus seeds
finished: a run that ended in an expected error (e.g. BranchingTimeout) leaves no record, nor
does one not run yet (interrupted); the sweep's `error:` lines tell the two apart.

With --figure: one row per sweep, columns accuracy h1 and accuracy at the last horizon against
the sweep's first grid key (log2 axis), one line per value of its second key, shaded interval.

Run (after the sweeps; commands in bench/RESULTS.md):
    .venv/bin/python bench/efsm_sensitivity.py SWEEP [SWEEP ...] [--figure PNG]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import _bench  # noqa: F401  (first: takes bench/ off sys.path)

from controller.rl.stats import mean_ci95


class Sweep:
    """One sweep folder: its grid, seeds, fixed settings and the finished runs per cell."""

    def __init__(self, folder: Path) -> None:
        table = json.loads((folder / "results.json").read_text())
        if table.get("kind") != "efsm":
            raise SystemExit(f"{folder}/results.json: kind {table.get('kind')!r}, not efsm")
        self.name = folder.name
        self.grid: dict[str, list[Any]] = table["grid"]
        self.seeds: list[int] = table["seeds"]
        self.fixed: dict[str, Any] = table["fixed"]
        self.cells = [row["cell"] for row in table["cells"]]
        self.runs: dict[str, dict[int, dict[str, Any]]] = {_key(c): {} for c in self.cells}
        for path in sorted((folder / "runs").glob("*.json")):
            record = json.loads(path.read_text())
            params = record.get("params", {})
            # the cell from the run's settings, not its "cell": a run copied from a sweep over
            # other keys (the same settings, so the same run) names that sweep's keys
            cell = {k: params[k] for k in self.grid if k in params}
            belongs = (record.get("kind") == "efsm" and _key(cell) in self.runs
                       and record.get("seed") in self.seeds
                       and all(params.get(k) == v for k, v in self.fixed.items()))
            if belongs:
                self.runs[_key(cell)][int(record["seed"])] = record

    def summary(self, cell: dict[str, Any], metric: str) -> dict[str, Any] | None:
        """{"mean", "ci95"} over the cell's finished seeds where `metric` is defined."""
        values = [float(r["metrics"][metric]) for r in self.runs[_key(cell)].values()
                  if r["metrics"].get(metric) is not None]
        return mean_ci95(values) if values else None

    def seconds(self, cell: dict[str, Any]) -> float | None:
        runs = self.runs[_key(cell)].values()
        return sum(float(r["seconds"]) for r in runs) / len(runs) if runs else None


def _key(cell: dict[str, Any]) -> str:
    return json.dumps(cell, sort_keys=True)


def interval(s: dict[str, Any] | None, digits: int = 3) -> str:
    if s is None:
        return "—"
    lo, hi = s["ci95"]
    return f"{s['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def markdown(sweep: Sweep) -> str:
    last = f"h{sweep.fixed.get('horizon', 'last')}"
    keys = list(sweep.grid)
    lines = [f"| {' | '.join(keys)} | seeds finished | missing | accuracy h1 | accuracy {last} "
             "| MSE h1 | train MSE | BPs explored | s / run |",
             "|" + "---|" * (len(keys) + 8)]
    for cell in sweep.cells:
        done = sorted(sweep.runs[_key(cell)])
        secs = sweep.seconds(cell)
        lines.append(
            "| " + " | ".join(json.dumps(cell[k]) for k in keys)
            + f" | {','.join(map(str, done)) or '—'} | {len(sweep.seeds) - len(done)} | "
            + " | ".join([interval(sweep.summary(cell, "symbol_accuracy_h1")),
                          interval(sweep.summary(cell, "symbol_accuracy_last")),
                          interval(sweep.summary(cell, "mse_h1"), 4),
                          interval(sweep.summary(cell, "train_mse"), 5),
                          interval(sweep.summary(cell, "branching_points"), 1),
                          "—" if secs is None else f"{secs:.0f}"]) + " |")
    return "\n".join(lines)


def per_seed(sweep: Sweep) -> str:
    """Every finished run: accuracy h1 / last horizon and MSE h1, one cell per line."""
    lines = [f"| {' | '.join(sweep.grid)} | seed: accuracy h1 / h{sweep.fixed.get('horizon')}, "
             "MSE h1 |", "|" + "---|" * (len(sweep.grid) + 1)]
    for cell in sweep.cells:
        runs = sweep.runs[_key(cell)]
        text = "; ".join(
            f"{seed}: {m['symbol_accuracy_h1']:.3f} / {m['symbol_accuracy_last']:.3f}, "
            f"{m['mse_h1']:.4f}" for seed, m in ((s, runs[s]["metrics"]) for s in sorted(runs)))
        lines.append("| " + " | ".join(json.dumps(cell[k]) for k in sweep.grid)
                     + f" | {text or '—'} |")
    return "\n".join(lines)


def draw(sweeps: list[Sweep], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = ("symbol_accuracy_h1", "symbol_accuracy_last")
    fig, axes = plt.subplots(len(sweeps), 2, figsize=(9, 3.4 * len(sweeps)), squeeze=False)
    for row, sweep in zip(axes, sweeps, strict=True):
        x_key, *rest = list(sweep.grid)
        line_key = rest[0] if rest else None
        groups = sweep.grid[line_key] if line_key else [None]
        for ax, metric in zip(row, metrics, strict=True):
            for n, value in enumerate(groups):
                cells = [c for c in sweep.cells if line_key is None or c[line_key] == value]
                pts = [(float(c[x_key]), s) for c in cells
                       if (s := sweep.summary(c, metric)) is not None]
                if not pts:
                    continue
                xs = [x for x, _ in pts]
                label = f"{line_key} = {value}" if line_key else "mean, 95 % t-interval"
                # equal lines (σ 4 and 8 can be) stay visible: each its own dash and marker
                ax.plot(xs, [s["mean"] for _, s in pts], marker="os^Dv"[n % 5],
                        linestyle=("-", "--", ":", "-.")[n % 4], label=label)
                ax.fill_between(xs, [s["ci95"][0] for _, s in pts],
                                [s["ci95"][1] for _, s in pts], alpha=0.15)
            ax.set_xscale("log", base=2)
            ticks = [float(v) for v in sweep.grid[x_key]]
            ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
            ax.set_xlabel(x_key)
            horizon = "h1" if metric.endswith("h1") else f"h{sweep.fixed.get('horizon')}"
            ax.set_ylabel(f"symbol accuracy {horizon}")
            ax.set_ylim(top=1.0)
            ax.set_title(f"{sweep.name}: {horizon}, mean over seeds", fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("sweeps", type=Path, nargs="+")
    ap.add_argument("--figure", type=Path)
    ap.add_argument("--per-seed", action="store_true", help="also every run's numbers")
    args = ap.parse_args()
    sweeps = [Sweep(folder) for folder in args.sweeps]
    for sweep in sweeps:
        fixed = {k: v for k, v in sweep.fixed.items()
                 if k in ("branching_points", "camera_noise", "hidden", "members",
                          "iterations", "horizon", "test_branching_points")}
        print(f"\n{sweep.name}: grid {', '.join(sweep.grid)}; seeds "
              f"{','.join(map(str, sweep.seeds))}; fixed {json.dumps(fixed)}\n")
        print(markdown(sweep))
        if args.per_seed:
            print("\n" + per_seed(sweep))
    if args.figure is not None:
        draw(sweeps, args.figure)
        print(f"\nwrote {args.figure}")


if __name__ == "__main__":
    main()
