"""Scaling benchmark (issue 15): generated arenas end to end, one JSON line per arena.

Run: nice -n 10 .venv/bin/python bench/scale.py [--landmarks 3 5 10 10] [--colours 3 3 3 10]
[--seeds 1 [2 ...]] [--max-bps 600 | --max-bps 600 600 400 600] [--bps B] [--hidden 32] [--goals 60]
[--horizon 10] [--out DIR] [--jsonl FILE] [--figures DIR] [--jobs 2]; or `--from-jsonl FILE
[--figures DIR]`: redraw only.

--jobs J runs J arenas at once, each in a process of its own on one core (default 2 on a
machine of 2 cores or more, else 1); the lines are the same as with --jobs 1, seconds aside,
and come in the arenas' order.

The arenas: by default the issue's four, N = 3, 5, 10 with K = 3 and N = 10 with K = 10 (the
ten-colour palette, `protocol.palette`). `--landmarks` alone gives those N with K = 3;
`--colours` one value for all arenas or one per arena (`--landmarks 10 --colours 10`: the
N = 10, K = 10 arena alone).

Each seed is another layout of every arena as well as another run (all arenas of the first
seed, then of the next); with more than one, the summary line's `across_seeds` and the figures
give each arena's mean and min–max over the seeds.

Per arena (`controller.experiments.scale.scale_arena`): generate and validate, explore with the
stopping rule (ceiling --max-bps, one value for all or one per arena; --bps: a fixed
budget instead), train (defaults),
evaluate the Elman network and the lookup, GRU and CSCG baselines against the simulator's
truth to --horizon, plan --goals cases (held-out start BPs × goal symbols) executed with
re-planning. Arena, dataset and model files stay in --out; the figures go to --figures
(default: --out).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

#: (landmarks, colours) of the issue's arenas: N in {3, 5, 10} with K = 3, and N = 10, K = 10
DEFAULT_ARENAS = ((3, 5, 10, 10), (3, 3, 3, 10))


def main() -> None:
    # Imported here, not at the top: --jobs' spawned workers run this file again as
    # `__mp_main__`, and there `_bench` (whose folder it took off sys.path) is not found.
    import _bench

    from controller.efsm.models.heads import HEADS
    from controller.experiments.scale import ScaleSize, run_scale, summary
    from controller.experiments.scale_figures import draw_scale, read_lines

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--landmarks", type=int, nargs="+")
    p.add_argument("--colours", type=int, nargs="+")
    p.add_argument("--seeds", type=int, nargs="+", default=[1])
    p.add_argument("--max-bps", type=int, nargs="+", default=[600])
    p.add_argument("--bps", type=int,
                   help="a fixed exploration budget instead of the stopping rule")
    p.add_argument("--hidden", type=int, default=ScaleSize.hidden,
                   help="Elman hidden units (on-line learner and final model)")
    p.add_argument("--head", choices=HEADS, default=ScaleSize.head,
                   help="the final model's output layer (the on-line learner's is sigmoid)")
    p.add_argument("--goals", type=int, default=60)
    p.add_argument("--horizon", type=int, default=10)
    p.add_argument("--out", type=Path, default=Path("/tmp/scale"))
    p.add_argument("--jsonl", type=Path, help="also append every line to this file")
    p.add_argument("--figures", type=Path, help="folder of the figures (default: --out)")
    p.add_argument("--from-jsonl", type=Path, help="only redraw the figures from this file")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                   help="arenas run at once, one process and core each (default: 2 where "
                        "there are 2 cores)")
    a = p.parse_args()
    figures = a.figures or a.out
    if a.from_jsonl is not None:
        for path in draw_scale(read_lines(a.from_jsonl), figures):
            print(path)
        return
    if a.landmarks is None and a.colours is None:
        a.landmarks, a.colours = list(DEFAULT_ARENAS[0]), list(DEFAULT_ARENAS[1])
    landmarks, colours = a.landmarks or [3, 5, 10], a.colours or [3]
    n = len(landmarks)
    if len(colours) not in (1, n):
        p.error(f"--colours: give one value or one per arena ({n})")
    if len(a.max_bps) not in (1, n):
        p.error(f"--max-bps: give one value or one per arena ({n})")
    ceilings = a.max_bps * n if len(a.max_bps) == 1 else a.max_bps
    colours = colours * n if len(colours) == 1 else colours
    print(json.dumps({"machine": _bench.machine(), "load": os.getloadavg()}), flush=True)
    size = ScaleSize(horizon=a.horizon, goals=a.goals, bps=a.bps, hidden=a.hidden,
                     head=a.head)
    arenas = list(zip(landmarks, colours, ceilings, strict=True))
    lines = []
    if a.jobs < 1:
        p.error(f"--jobs {a.jobs}: at least 1")
    t0 = time.perf_counter()
    runs = run_scale(arenas, a.seeds, a.out, size, jobs=a.jobs,
                     on_stage=lambda text: print(text, file=sys.stderr, flush=True))
    for line in runs:
        line["load"] = os.getloadavg()
        lines.append(line)
        _bench.emit(line, a.jsonl)
    _bench.emit(summary(lines) | {"jobs": a.jobs,
                                  "wall_seconds": round(time.perf_counter() - t0, 1)}, a.jsonl)
    for path in draw_scale(lines, figures):
        print(path, file=sys.stderr)


if __name__ == "__main__":
    main()
