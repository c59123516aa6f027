"""Do two `khepera demo` reports hold the same numbers, timings aside?

Run: .venv/bin/python bench/demo_same.py REPORT_A REPORT_B

Compares summary.json, evaluation.json, planning.json, plan.json, dataset_clean.json and
rl/evaluation.json value by value, skipping what measures wall time (keys named "seconds",
"train_seconds", "stage_seconds", the on-line rounds' durations), the summary's "parallel"
and the paths of files and figures. Prints each difference and, last, one JSON line
{"same": bool, "differences": n}.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

FILES = ("summary.json", "evaluation.json", "planning.json", "plan.json", "dataset_clean.json",
         "rl/evaluation.json")
CLOCKS = {"seconds", "train_seconds", "stage_seconds", "rounds", "parallel", "files", "figures"}


def differences(a: Any, b: Any, where: str) -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        odd = sorted((set(a) ^ set(b)) - CLOCKS)
        out = [f"{where}: keys {odd} in one only"] if odd else []
        for k in sorted(set(a) & set(b)):
            if k not in CLOCKS:
                out += differences(a[k], b[k], f"{where}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{where}: {len(a)} items against {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True))
                for d in differences(x, y, f"{where}[{i}]")]
    return [] if a == b else [f"{where}: {a!r} against {b!r}"]


def main() -> None:
    first, second = Path(sys.argv[1]), Path(sys.argv[2])
    found: list[str] = []
    for name in FILES:
        found += differences(json.loads((first / name).read_text()),
                             json.loads((second / name).read_text()), name)
    for line in found:
        print(line)
    print(json.dumps({"same": not found, "differences": len(found)}))


if __name__ == "__main__":
    main()
