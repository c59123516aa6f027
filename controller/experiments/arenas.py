"""Generated arenas checked by the simulated robot: `khepera arena generate`.

A layout from `sim_backend.generate` is kept only when the EFSM agent, run in it, observes
every landmark from the wall-following path and reaches every one of them by its decisions:
the true EFSM graph built from the start pose (every decision from every state met, breadth
first) must hold an "observed" and a "reached" state of each object. A layout that fails is
redrawn from the next seed of a fixed sequence, so the same seed always gives the same arena.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from controller.efsm.explore.agent import BranchingTimeout
from controller.experiments.errors import InputError
from protocol.files import write_json_atomic

if TYPE_CHECKING:
    from sim_backend.arena import Arena

_STATE = re.compile(r"^([OR])(\d+)")


@dataclass(frozen=True)
class ArenaCheck:
    ok: bool
    states: int
    transitions: int
    complete: bool  # every state's two decisions explored (within the state cap)
    missing_observed: list[int]
    missing_reached: list[int]
    problem: str | None = None  # why the robot could not even build the graph


async def check_arena(arena: Arena, seed: int = 0, max_states: int = 200) -> ArenaCheck:
    """Build the true EFSM graph of `arena` from its start pose and check every landmark."""
    from controller.experiments.efsm import sim_truth

    truth = sim_truth(arena, seed)
    ids = sorted(o.id for o in arena.objects)
    try:
        async with truth.agent:
            await truth.agent.next_bp(None)
            await truth.explore_from_here(max_states)
    except BranchingTimeout as exc:
        return ArenaCheck(False, len(truth.outputs), len(truth.transitions), False, ids, ids,
                          f"the agent got stuck: {exc}")
    seen: dict[str, set[int]] = {"O": set(), "R": set()}
    for state in truth.outputs:
        if (m := _STATE.match(state)) is not None:
            seen[m.group(1)].add(int(m.group(2)))
    missing_o = [i for i in ids if i not in seen["O"]]
    missing_r = [i for i in ids if i not in seen["R"]]
    return ArenaCheck(not missing_o and not missing_r, len(truth.outputs),
                      len(truth.transitions), truth.complete(), missing_o, missing_r)


async def generate_validated(landmarks: int, colours: int, rooms: int = 1, seed: int = 0,
                             attempts: int = 10, max_states: int = 200
                             ) -> tuple[Arena, ArenaCheck, list[dict[str, Any]]]:
    """The first layout of seeds seed·1000, seed·1000 + 1, … that the robot validates; every
    attempt's check is returned too. `InputError` when none of `attempts` passes."""
    from sim_backend.generate import generate_arena

    if attempts < 1:
        raise InputError(f"--attempts {attempts}: expected at least 1")
    tried: list[dict[str, Any]] = []
    for k in range(attempts):
        layout = seed * 1000 + k
        arena = generate_arena(landmarks, colours, rooms, layout,
                               name=f"generated-n{landmarks}-k{colours}-r{rooms}-s{seed}")
        check = await check_arena(arena, seed, max_states)
        tried.append({"layout_seed": layout, **asdict(check)})
        if check.ok:
            return arena, check, tried
    last = tried[-1]
    why = f"; {last['problem']}" if last["problem"] else ""
    raise InputError(
        f"no valid layout in {attempts} attempts for {landmarks} landmarks, {colours} colours, "
        f"{rooms} room(s), seed {seed} (last: observed missing {last['missing_observed']}, "
        f"reached missing {last['missing_reached']}{why}); try another --seed or more "
        f"--attempts")


def write_arena(arena: Arena, out: Path) -> None:
    write_json_atomic(out, arena.model_dump(mode="json"))
