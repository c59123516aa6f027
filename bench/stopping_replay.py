"""Where would another stopping rule have stopped? Recorded prequential curves, replayed.

`bench/explore_online.py` writes each run's prequential symbol errors (per BP and horizon)
into its JSON lines. Nothing a run does before it stops depends on the rule (the rule only
ends it), so the BP another rule would have stopped at is read off the recorded curve of a run
that went on at least that far. The squared errors are not recorded: the clean test's MSE
condition is taken as met (the rule may stop later than shown, never earlier), and the
plateau test does not use it. A rule that would stop after the recorded run ended prints "-".

Run: .venv/bin/python bench/stopping_replay.py RUNS.jsonl [...] [--windows 50 100] [--z 1.0]
One line per run and rule, a JSON summary last.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

import _bench  # noqa: F401  (first: takes bench/ off sys.path)

from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.explore.prequential import Prequential, StoppingRule


def stop_at(errors: list[list[int | None]], rule: StoppingRule) -> int | None:
    """The first BP count at which `rule` says "rule" on the recorded curve, or None."""
    curve = Prequential(SymbolScheme(), len(errors[0]) if errors else rule.horizon)
    for row in errors:
        curve.errors.append(list(row))
        curve.squared.append([None if e is None else 0.0 for e in row])
        n = len(curve.errors)
        if n >= rule.min_bps and rule.holds(curve):
            return n
    return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--windows", type=int, nargs="+", default=[50, 100])
    ap.add_argument("--z", type=float, default=StoppingRule().plateau_z)
    args = ap.parse_args()
    rules = {f"{test}/{w}": StoppingRule(window=w, test=test, plateau_z=args.z)
             for test in ("clean", "plateau") for w in args.windows}
    stops: dict[str, list[int | None]] = {name: [] for name in rules}
    for path in args.runs:
        for line in path.read_text().splitlines():
            run: dict[str, Any] = json.loads(line)
            if "prequential" not in run:
                continue
            cells = []
            for name, rule in rules.items():
                n = stop_at(run["prequential"], rule)
                stops[name].append(n)
                cells.append(f"{name} {'-' if n is None else n:>4}")
            print(f"{path.name:28s} seed {run['seed']:>5} {run['policy']:9s} "
                  f"recorded {run['bps']:>3} ({run['stopped_by']:6s})  " + "  ".join(cells))
    print(json.dumps({"z": args.z, "median_stop": {
        name: statistics.median(v) if (v := [n for n in ns if n is not None]) else None
        for name, ns in stops.items()}, "runs_without_stop": {
        name: sum(n is None for n in ns) for name, ns in stops.items()}}))


if __name__ == "__main__":
    main()
