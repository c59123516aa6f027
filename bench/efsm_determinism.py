"""Is the arena, as the robot experiences it, an EFSM? Per (true state, decision): the next
state, symbol and d under several fresh noise seeds, from one saved world per state.

Run: .venv/bin/python bench/efsm_determinism.py [--arena efsm] [--seed 101] [--points 40]
A run of `--points` BPs with random decisions (seed) finds the states; from the first BP of
each state, both decisions are rolled out `--repeats` times with the world's and the
firmware's noise generators re-seeded (1000 + k, 2000 + k), the world restored in between.

Or `--visits N --seeds S …`: over one run of N random BPs per seed, the outcomes each (true
state, decision) pair had on its visits, which come from different poses within the state and
different histories (what a state's name leaves out). One JSON line per seed: the share of
transitions that were not their pair's most frequent outcome, and the pairs with several.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import time
from collections import Counter, defaultdict

import _bench  # first: takes bench/ off sys.path
import numpy as np

from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.evaluation.heldout import held_out_run
from controller.efsm.explore.agent import BranchingTimeout
from controller.efsm.explore.run import dataset_meta, explore, random_decider
from controller.efsm.truth.sim import Saved
from controller.experiments.efsm import sim_truth
from drivers.sim import SimRobot


async def main(arena: str, seed: int, points: int, repeats: int) -> None:
    t0 = time.perf_counter()
    scheme = SymbolScheme()
    truth = sim_truth(arena, seed)
    robot = truth.sim
    assert isinstance(robot, SimRobot)
    async with truth.agent:
        held = await held_out_run(truth, points, seed, f"sim:{arena}")
        first: dict[str | None, Saved] = {}
        for p, saved in zip(held.data.points, held.saved, strict=True):
            first.setdefault(p.state, saved)
        same_symbol = same_state = pairs = 0
        for state, saved in sorted(first.items(), key=lambda kv: str(kv[0])):
            for a in (0, 1):
                outs = []
                for k in range(repeats):
                    truth.load(saved)
                    robot.world.rng.bit_generator.state = \
                        np.random.default_rng(1000 + k).bit_generator.state
                    robot.firmware.rng.bit_generator.state = \
                        np.random.default_rng(2000 + k).bit_generator.state
                    try:
                        ev = await truth.agent.next_bp(a)
                    except BranchingTimeout:
                        outs.append(("timeout", "-", 1.0))
                        continue
                    outs.append((truth.label(ev)[0], scheme.symbol(ev.s), round(ev.d, 3)))
                truth.load(saved)
                states, symbols = Counter(o[0] for o in outs), Counter(o[1] for o in outs)
                pairs += 1
                same_symbol += len(symbols) == 1
                same_state += len(states) == 1
                print(f"{state:>6} {a} → {dict(states)} {dict(symbols)} d {[o[2] for o in outs]}")
    print(f"{arena}, seed {seed}, {points} BPs: {len(first)} states; same next symbol "
          f"{same_symbol}/{pairs}, same next state {same_state}/{pairs} "
          f"({repeats} noise seeds each; {time.perf_counter() - t0:.0f} s)")


async def visits(arena: str, seed: int, n: int) -> dict[str, object]:
    t0 = time.perf_counter()
    truth = sim_truth(arena, seed)
    async with truth.agent:
        data = await explore(truth.agent, n, random_decider(np.random.default_rng(seed)),
                             dataset_meta(truth.agent, f"sim:{arena}", seed),
                             labeller=truth.label)
    outcomes: dict[tuple[str, int], Counter[str]] = defaultdict(Counter)
    for here, there in zip(data.points, data.points[1:], strict=False):
        outcomes[(str(here.state), here.a)][str(there.state)] += 1
    minority = sum(c.total() - max(c.values()) for c in outcomes.values())
    return {"arena": arena, "seed": seed, "branching_points": n,
            "states": len({q for q, _ in outcomes}), "pairs": len(outcomes),
            "minority_share": round(minority / (n - 1), 4),
            "several_outcomes": {f"{q}/{a}": dict(c) for (q, a), c in sorted(outcomes.items())
                                 if len(c) > 1},
            "seconds": round(time.perf_counter() - t0, 1)}


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--arena", default="efsm")
    ap.add_argument("--seed", type=int, default=101)
    ap.add_argument("--points", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--visits", type=int, default=0, metavar="N",
                    help="only: outcomes per pair over N random BPs of each of --seeds")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6])
    args = ap.parse_args()
    if args.visits:
        print(f"# machine: {_bench.machine()}")
        for sd in args.seeds:
            print(json.dumps(asyncio.run(visits(args.arena, sd, args.visits))), flush=True)
    else:
        asyncio.run(main(args.arena, args.seed, args.points, args.repeats))
