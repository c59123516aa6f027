"""bench/efsm_sensitivity.py on a hand-made sweep folder: the means and 95 % t-intervals it
prints are the ones worked out by hand, runs of other settings or seeds are left out, a run
copied from another sweep counts by its settings, and a
cell with no finished run counts its seeds as missing. No Ray: the folder is written here."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

SCRIPT = Path(__file__).resolve().parents[2] / "bench" / "efsm_sensitivity.py"
FIXED = {"arena": "efsm", "hidden": 8, "members": 8, "iterations": 5000, "horizon": 5}


def _run(runs: Path, name: str, cell: dict[str, Any], seed: int, h1: float, h5: float,
         mse: float, bps: float, fixed: dict[str, Any] = FIXED) -> None:
    record = {"format": "khepera-sweep-run", "version": 1, "kind": "efsm",
              "params": {**fixed, **cell}, "cell": cell, "seed": seed, "seconds": 100.0,
              "metrics": {"symbol_accuracy_h1": h1, "symbol_accuracy_last": h5,
                          "mse_h1": mse, "train_mse": mse / 10, "branching_points": bps}}
    (runs / f"{name}.json").write_text(json.dumps(record))


def _sweep(folder: Path) -> None:
    grid: dict[str, list[Any]] = {"branching_points": [50, 100], "camera_noise": [4.0, 8.0]}
    cells = [{"branching_points": b, "camera_noise": n} for b in grid["branching_points"]
             for n in grid["camera_noise"]]
    # the tool's own means are deliberately wrong: the script must recompute from the runs
    rows = [{"cell": c, "runs": 0, "metrics": {}} for c in cells]
    (folder / "runs").mkdir(parents=True)
    (folder / "results.json").write_text(json.dumps(
        {"format": "khepera-sweep-results", "version": 1, "kind": "efsm", "grid": grid,
         "seeds": [0, 1, 2], "fixed": FIXED, "cells": rows}))
    runs = folder / "runs"
    a, b, d = cells[0], cells[2], cells[3]  # cells[1] (50 BPs, σ 8) has no run at all
    for seed, (h1, h5) in enumerate([(0.5, 0.2), (0.6, 0.4), (0.7, 0.3)]):
        _run(runs, f"a{seed}", a, seed, h1, h5, 0.01 * (seed + 1), 50 + seed)
    _run(runs, "b0", b, 0, 0.8, 0.5, 0.002, 100)
    _run(runs, "b1", b, 1, 0.9, 0.7, 0.004, 102)  # seed 2 of this cell failed
    # copied from a sweep over other keys: its "cell" names them, its settings are this cell's
    _run(runs, "d0", {"hidden": 8}, 0, 0.75, 0.6, 0.003, 101, {**FIXED, **d})
    # neither belongs: another hidden size, and a seed outside the sweep's
    _run(runs, "other", a, 0, 0.0, 0.0, 9.0, 1, {**FIXED, "hidden": 16})
    _run(runs, "seed9", a, 9, 0.0, 0.0, 9.0, 1)


def test_table_has_hand_computed_means_and_intervals(tmp_path: Path) -> None:
    folder = tmp_path / "bp_noise"
    _sweep(folder)
    figure = tmp_path / "fig.png"
    out = subprocess.run([sys.executable, str(SCRIPT), str(folder), "--figure", str(figure),
                          "--per-seed"],
                         capture_output=True, text=True, check=True).stdout
    rows = {tuple(cols[1:3]): cols[3:] for line in out.splitlines()
            if line.startswith("| ") and (cols := [c.strip() for c in line.split("|")])
            and cols[1].isdigit() and len(cols) > 8}  # the summary table, not --per-seed
    # 0.5, 0.6, 0.7: mean 0.6, s = 0.1, half-width t(0.975, 2) · s / √3 = 4.303 · 0.1 / 1.732
    assert rows[("50", "4.0")][:4] == ["0,1,2", "0", "0.600 [0.352, 0.848]",
                                       "0.300 [0.052, 0.548]"]
    # mse 0.01, 0.02, 0.03: half-width 4.303 · 0.01 / √3 = 0.0248 (a tenth of it for the
    # training MSE); BPs 50, 51, 52
    assert rows[("50", "4.0")][4:7] == ["0.0200 [-0.0048, 0.0448]", "0.00200 [-0.00048, 0.00448]",
                                        "51.0 [48.5, 53.5]"]
    # 0.8, 0.9: mean 0.85, s = 0.0707, half-width 12.706 · 0.0707 / √2 = 0.635
    assert rows[("100", "4.0")][:4] == ["0,1", "1", "0.850 [0.215, 1.485]",
                                        "0.600 [-0.671, 1.871]"]
    assert rows[("50", "8.0")][:3] == ["—", "3", "—"]
    assert rows[("100", "8.0")][:3] == ["0", "2", "0.750 [0.750, 0.750]"]
    assert "accuracy h5" in out
    assert "| 100 | 4.0 | 0: 0.800 / 0.500, 0.0020; 1: 0.900 / 0.700, 0.0040 |" in out
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
