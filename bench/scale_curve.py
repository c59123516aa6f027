"""Learning curve of a generated arena (issue 15): accuracy against BPs explored.

Run: nice -n 10 .venv/bin/python bench/scale_curve.py --landmarks 10 --colours 3 --seed S
--bps 1600 --prefixes 200 400 800 1200 1600 [--hidden 32] [--horizon 10] [--out DIR]
[--jsonl FILE]

One exploration of --bps BPs (fixed budget, balanced policy, on-line learner as in
`bench/scale.py`), cut at each --prefixes length; the Elman network (the pipeline's training)
and the baselines are trained on each prefix and scored on one held-out run of seed S + 1.
One JSON line per prefix (`controller.experiments.scale_curve.learning_curve`), as it is
scored.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import _bench

from controller.efsm.models.heads import HEADS
from controller.experiments.scale import ScaleSize
from controller.experiments.scale_curve import learning_curve


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--landmarks", type=int, default=10)
    p.add_argument("--colours", type=int, default=3)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--bps", type=int, default=1600)
    p.add_argument("--prefixes", type=int, nargs="+", default=[200, 400, 800, 1200, 1600])
    p.add_argument("--hidden", type=int, default=ScaleSize.hidden)
    p.add_argument("--head", choices=HEADS, default=ScaleSize.head,
                   help="the final model's output layer (the on-line learner's is sigmoid)")
    p.add_argument("--horizon", type=int, default=10)
    p.add_argument("--out", type=Path, default=Path("/tmp/scale_curve"))
    p.add_argument("--jsonl", type=Path, help="also append every line to this file")
    a = p.parse_args()
    print(json.dumps({"machine": _bench.machine(), "load": os.getloadavg()}), flush=True)
    size = ScaleSize(horizon=a.horizon, hidden=a.hidden, head=a.head)
    try:
        lines = learning_curve(a.landmarks, a.colours, a.seed, a.bps, a.prefixes, a.out, size,
                               on_stage=lambda t: print(t, file=sys.stderr, flush=True))
    except ValueError as exc:
        p.error(str(exc))
    for line in lines:
        line["load"] = os.getloadavg()
        _bench.emit(line, a.jsonl)


if __name__ == "__main__":
    main()
