"""Generated arenas are kept only when the simulated robot observes and reaches every landmark."""

from __future__ import annotations

import json
from importlib import resources

import pytest

from controller.experiments.arenas import check_arena, generate_validated
from sim_backend.arena import parse_arena


@pytest.mark.slow
async def test_a_generated_arena_is_checked_by_the_robot() -> None:
    arena, check, tried = await generate_validated(4, 2, rooms=1, seed=3, attempts=3)
    assert check.ok and check.complete and not check.missing_observed
    # every landmark observed and reached: at least two true states each
    assert check.states >= 2 * len(arena.objects) and check.transitions == 2 * check.states
    assert tried[-1]["ok"] and all(not t["ok"] for t in tried[:-1])


@pytest.mark.slow
async def test_a_landmark_the_robot_cannot_see_fails_the_check() -> None:
    data = json.loads(resources.files("sim_backend").joinpath("arenas/efsm.json").read_text())
    # a closed box in the middle of the room with a fourth landmark inside it
    x0, y0, x1, y1 = 650.0, 420.0, 850.0, 580.0
    data["walls"] += [{"x1": x0, "y1": y0, "x2": x1, "y2": y0},
                      {"x1": x1, "y1": y0, "x2": x1, "y2": y1},
                      {"x1": x1, "y1": y1, "x2": x0, "y2": y1},
                      {"x1": x0, "y1": y1, "x2": x0, "y2": y0}]
    data["objects"].append({"id": 4, "name": "4 red", "x": 750, "y": 500, "radius": 20,
                            "height": 60, "colour": "red"})
    check = await check_arena(parse_arena(data, "boxed"))
    assert not check.ok
    assert 4 in check.missing_observed and 4 in check.missing_reached
    assert {1, 2, 3}.isdisjoint(check.missing_observed)
