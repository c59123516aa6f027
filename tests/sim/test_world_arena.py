"""Arena files: shipped arenas load and make sense, bad files name the field."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pytest

from protocol.robot_model import load_robot_model
from sim_backend.arena import SHIPPED_ARENAS, ArenaError, load_arena, parse_arena
from sim_backend.world import World


@pytest.mark.parametrize("name", SHIPPED_ARENAS)
def test_shipped_arenas_load_and_start_clear(name: str) -> None:
    arena = load_arena(name)
    world = World(arena, seed=0)
    xmin, ymin, xmax, ymax = arena.bounds()
    x, y, _ = world.pose
    r = world.model.body_radius_mm
    assert xmin + r < x < xmax - r and ymin + r < y < ymax - r
    world.step(0.05)
    assert not world.in_contact  # the start pose touches nothing


def test_arena_presets_and_contents() -> None:
    assert load_arena("default").robot == "khepera2"
    e1, e2 = load_arena("e1"), load_arena("e2")
    assert e1.robot == e2.robot == "chapter-rl"
    assert sum(o.is_red for o in e1.objects) >= 1
    assert sum(o.is_red for o in e2.objects) >= 2
    assert sum(not o.is_red for o in e2.objects) + len(e2.walls) - 4 >= 2
    for a in (e1, e2):
        xmin, _, xmax, _ = a.bounds()
        assert 150 <= xmax - xmin <= 600  # "a room of a few hundred units"
    efsm = load_arena("efsm")
    assert efsm.robot == "khepera2"
    assert [(o.id, o.colour) for o in efsm.objects] == [
        (1, (220, 30, 30)), (2, (30, 200, 40)), (3, (30, 60, 220))]


def test_efsm_landmarks_stand_near_walls_beside_the_wall_followers_path() -> None:
    """Each landmark stands 150..300 mm from its nearest wall: a right-wall follower (its
    centre ~75 mm from the wall) passes beside it without touching, seeing it ahead."""
    efsm = load_arena("efsm")
    xmin, ymin, xmax, ymax = efsm.bounds()
    for o in efsm.objects:
        gap = min(o.x - xmin, xmax - o.x, o.y - ymin, ymax - o.y)
        assert 150 <= gap <= 300
        assert gap - o.radius - 75 > 35  # clear of the follower's body


def write(tmp_path: Path, data: object) -> Path:
    path = tmp_path / "arena.json"
    path.write_text(json.dumps(data))
    return path


def good() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(json.dumps(load_arena("efsm").model_dump()))
    return data


@pytest.mark.parametrize(("change", "field"), [
    (lambda d: d["objects"][1].update(radius=-5), "objects[1].radius"),
    (lambda d: d["objects"][0].update(colour="purple"), "objects[0].colour"),
    (lambda d: d["objects"][0].update(colour=[300, 0, 0]), "objects[0].colour"),
    (lambda d: d["walls"][2].pop("x2"), "walls[2].x2"),
    (lambda d: d["walls"].clear(), "walls"),
    (lambda d: d.pop("start"), "start"),
    (lambda d: d["start"].update(theta_deg="north"), "start.theta_deg"),
    (lambda d: d.update(colour_of_sky=1), "colour_of_sky"),
    (lambda d: d["objects"][2].update(id=1), "duplicate ids"),
    (lambda d: d.update(version=7), "version"),
])
def test_bad_arena_names_the_field(tmp_path: Path, change, field: str) -> None:  # type: ignore[no-untyped-def]
    data = good()
    change(data)
    with pytest.raises(ArenaError, match=re.escape(field)):
        load_arena(write(tmp_path, data))


def test_user_arena_file_and_broken_files(tmp_path: Path) -> None:
    data = good()
    data["name"] = "mine"
    assert load_arena(write(tmp_path, data)).name == "mine"
    broken = tmp_path / "broken.json"
    broken.write_text('{"version": 1, "walls": [')
    with pytest.raises(ArenaError, match="not valid JSON"):
        load_arena(broken)
    with pytest.raises(ArenaError, match="unknown arena 'nowhere'"):
        load_arena("nowhere")
    with pytest.raises(ArenaError, match="cannot read"):
        load_arena(tmp_path / "missing.json")


def test_zero_length_wall_rejected(tmp_path: Path) -> None:
    data = good()
    data["walls"][0].update(x2=data["walls"][0]["x1"], y2=data["walls"][0]["y1"])
    with pytest.raises(ArenaError, match=r"walls\[0\].*zero length"):
        load_arena(write(tmp_path, data))


def test_ambient_light_near_a_lamp() -> None:
    """About 500 in the dark (noise σ 5); lower facing the default arena's lamp."""
    world = World(load_arena("default"), seed=0)
    lamp = world.arena.lamps[0]
    world.set_pose(200.0, 200.0, 0.0)
    dark = [world.ambient() for _ in range(50)]
    assert all(abs(float(sum(d)) / 8 - 500) < 15 for d in dark)
    world.set_pose(lamp.x - 120, lamp.y, 0.0)  # facing the lamp, 120 mm away
    lit = world.ambient()
    assert lit[2] < 300 and lit[3] < 300  # the front sensors face it
    assert lit[6] > 480 and lit[7] > 480  # the rear ones do not
    assert math.isclose(float(lamp.strength), 400.0)


# --- issue 12: numbers that are not numbers, absurd sizes, a start pose that is not free ------

def write_text(tmp_path: Path, text: str | bytes) -> Path:
    path = tmp_path / "arena.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e400"])
@pytest.mark.parametrize("where", ["wall", "start"])
def test_non_finite_numbers_are_refused_naming_the_file(tmp_path: Path, literal: str,
                                                         where: str) -> None:
    text = json.dumps(good())
    if where == "wall":
        x1 = good()["walls"][2]["x1"]
        text = text.replace(f'"x1": {json.dumps(x1)}', f'"x1": {literal}', 1)
    else:
        text = text.replace('"theta_deg": 0.0', f'"theta_deg": {literal}')
    assert literal in text
    path = write_text(tmp_path, text)
    with pytest.raises(ArenaError, match=re.escape(str(path))) as err:
        load_arena(path)
    assert "\n" not in str(err.value) and literal.lstrip("-") in str(err.value)


def test_non_finite_values_from_python_name_the_field() -> None:
    data = good()
    data["walls"][2]["x1"] = math.nan
    with pytest.raises(ArenaError, match=re.escape("e.json: walls[2].x1: Input should be a "
                                                   "finite number")):
        parse_arena(data, "e.json")
    data = good()
    data["start"]["y"] = math.inf
    with pytest.raises(ArenaError, match=re.escape("start.y: Input should be a finite number")):
        parse_arena(data, "e.json")


@pytest.mark.parametrize(("change", "field"), [
    (lambda d: d["objects"][0].update(radius=1e308), "objects[0].radius"),
    (lambda d: d["objects"][0].update(height=1e12), "objects[0].height"),
    (lambda d: d["walls"][1].update(y2=1e300), "walls[1].y2"),
    (lambda d: d["start"].update(theta_deg=1e20), "start.theta_deg"),
    (lambda d: d.update(wall_height=1e9), "wall_height"),
])
def test_absurd_sizes_are_refused(tmp_path: Path, change, field: str) -> None:  # type: ignore[no-untyped-def]
    data = good()
    change(data)
    with pytest.raises(ArenaError, match=re.escape(field) + ".*less than or equal"):
        load_arena(write(tmp_path, data))


def test_start_pose_must_leave_the_body_free(tmp_path: Path) -> None:
    data = good()
    post = data["objects"][0]
    data["start"].update(x=post["x"] + post["radius"], y=post["y"])  # body half in the post
    with pytest.raises(ArenaError, match=r"start: .*inside objects\[0\]"):
        load_arena(write(tmp_path, data))
    data = good()
    wall = data["walls"][0]
    data["start"].update(x=(wall["x1"] + wall["x2"]) / 2 + 1, y=(wall["y1"] + wall["y2"]) / 2 + 1)
    with pytest.raises(ArenaError, match=r"start: .*(inside walls\[0\]|outside the arena)"):
        load_arena(write(tmp_path, data))
    data = good()
    _, _, xmax, _ = parse_arena(good()).bounds()
    data["start"].update(x=xmax + 500)
    with pytest.raises(ArenaError, match=r"start: .*outside the arena"):
        load_arena(write(tmp_path, data))


def test_a_wall_inside_the_room_is_checked_with_the_body_radius(tmp_path: Path) -> None:
    data = good()
    s = data["start"]
    # A short wall 20 mm from the start: clear of a point, not of a Khepera II (r = 35 mm).
    data["walls"].append({"x1": s["x"] + 20, "y1": s["y"] - 10, "x2": s["x"] + 20,
                          "y2": s["y"] + 10})
    with pytest.raises(ArenaError, match=r"inside walls\[4\].*body radius 35"):
        load_arena(write(tmp_path, data))
    data["walls"][-1].update(x1=s["x"] + 40, x2=s["x"] + 40)
    assert len(load_arena(write(tmp_path, data)).walls) == 5


def test_a_robot_given_instead_of_the_arenas_preset_is_checked_at_the_start(
        tmp_path: Path) -> None:
    data = good()
    s = data["start"]
    data["walls"].append({"x1": s["x"] + 40, "y1": s["y"] - 10, "x2": s["x"] + 40,
                          "y2": s["y"] + 10})
    arena = load_arena(write(tmp_path, data))  # 40 mm clears the preset's 35 mm body
    big = load_robot_model("khepera2").model_copy(update={"body_radius_mm": 60.0})
    with pytest.raises(ArenaError, match=r"robot 'khepera2'.*inside walls\[4\].*body radius 60"):
        World(arena, big)
    assert World(arena, load_robot_model("khepera2")).pose[0] == pytest.approx(s["x"])


def test_binary_and_deeply_nested_files_are_one_line(tmp_path: Path) -> None:
    path = write_text(tmp_path, bytes(range(256)) * 4)
    with pytest.raises(ArenaError, match=re.escape(f"{path}: not a text file")):
        load_arena(path)
    path = write_text(tmp_path, "[" * 200_000 + "]" * 200_000)
    with pytest.raises(ArenaError, match=re.escape(f"{path}: JSON nested too deeply")):
        load_arena(path)
    (tmp_path / "dir.json").mkdir()
    with pytest.raises(ArenaError, match="is a folder"):
        load_arena(tmp_path / "dir.json")
