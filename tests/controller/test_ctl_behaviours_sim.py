"""The behaviours in simulation, with the issue's numbers, over several seeds and start poses.

Ground truth (collisions, true pose) comes from the world; the behaviours only see sensors.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from controller.behaviours import Behaviour, make_behaviour
from controller.loop import ControlLoop, StepRecord
from drivers.sim import SimCamera, SimRobot
from sim_backend.arena import load_arena
from sim_backend.world import World
from tests.controller.helpers import free_pose, right_clearance

pytestmark = pytest.mark.slow


class Track:
    def __init__(self, world: World) -> None:
        self.world = world
        self.poses: list[tuple[float, float, float]] = []
        self.phases: list[str] = []

    def on_step(self, record: StepRecord) -> None:
        self.poses.append(self.world.pose)
        self.phases.append(record.phase)

    def on_end(self, summary: object) -> None:
        return None


async def drive(arena: str, behaviour: str, steps: int, seed: int,
                pose: tuple[float, ...] | None = None,
                camera: bool = False) -> tuple[World, Track, Behaviour]:
    world = World(load_arena(arena), seed=seed)
    if pose is None:
        pose = free_pose(world.arena, world.model.body_radius_mm, np.random.default_rng(seed), 10)
    world.set_pose(*pose)
    robot = SimRobot(world, seed=seed)
    chosen = make_behaviour(behaviour, robot.model)
    track = Track(world)
    await ControlLoop(robot, chosen, camera=SimCamera(world) if camera else None,
                      observers=[track]).run(steps=steps)
    return world, track, chosen


def path_length(poses: list[tuple[float, float, float]]) -> float:
    return sum(math.dist(a[:2], b[:2]) for a, b in itertools.pairwise(poses))


def object_distance(world: World, colour: str) -> float:
    """Centre-to-surface distance from the robot to the nearest object of that colour."""
    x, y, _ = world.pose
    return min(math.hypot(o.x - x, o.y - y) - o.radius for o in world.arena.objects
               if _colour_name(o.colour) == colour)


def _colour_name(rgb: tuple[int, int, int]) -> str:
    r, g, b = rgb
    return "red" if r > max(g, b) else "green" if g > max(r, b) else "blue"


@pytest.mark.parametrize("seed", [0, 1, 2])
async def test_braitenberg_5000_steps_in_e2_without_collision(seed: int) -> None:
    world, track, _ = await drive("e2", "braitenberg", 5000, seed)
    assert world.collisions == 0
    path = path_length(track.poses)
    assert path > 5000  # it explores (about 10 m), rather than sitting still
    xy = np.array(track.poses)[:, :2]
    assert np.ptp(xy[:, 0]) > 200 and np.ptp(xy[:, 1]) > 150  # of the 400 × 300 room


# (seed, start pose): along the outer wall, round the inner box (outside corners), and along
# the darker box whose walls reflect 60 %.
WALL_STARTS = [(0, (500.0, 70.0, 0.0)), (1, (360.0, 190.0, math.pi)),
               (2, (700.0, 440.0, math.pi))]


@pytest.mark.parametrize(("seed", "pose"), WALL_STARTS)
async def test_wall_following_keeps_the_wall_on_the_right(seed: int,
                                                          pose: tuple[float, ...]) -> None:
    world, track, _ = await drive("default", "wall-follow", 3000, seed, pose)
    assert world.collisions == 0
    gaps = np.array([right_clearance(p, world.arena, world.model.body_radius_mm)
                     for p in track.poses])
    in_band = float(((gaps >= 10) & (gaps <= 60)).mean())  # mm between body and wall
    assert in_band >= 0.95, f"wall on the right 10..60 mm for only {in_band:.1%} of steps"
    path = path_length(track.poses)
    assert path > 4000  # about 40 mm/s for 150 s


# From the far side of the default room (1000 × 800) to the red post at (250, 600).
APPROACH_STARTS = [(0, (900.0, 120.0, 0.0)), (1, (900.0, 700.0, -math.pi / 2)),
                   (2, (700.0, 100.0, math.pi))]


@pytest.mark.parametrize(("seed", "pose"), APPROACH_STARTS)
async def test_approach_reaches_the_red_object(seed: int, pose: tuple[float, ...]) -> None:
    start = math.dist(pose[:2], (250.0, 600.0))
    world, track, behaviour = await drive("default", "approach-red", 1500, seed, pose,
                                          camera=True)
    assert start > 500
    assert behaviour.done and track.phases[-1] == "reached"
    assert object_distance(world, "red") < 200  # 600 of 4800 pixels: close to it
    assert world.collisions == 0


async def test_approach_turns_to_a_target_beside_it_instead_of_circling_it() -> None:
    """Blue (400, 780) 84 mm from the robot's centre, 90° to its left: out of the camera's 60°,
    in the left IR sensors' range. Avoiding it kept the robot circling it out of view."""
    bearing = math.atan2(780.0 - 731.0, 400.0 - 468.0)
    world, track, behaviour = await drive("efsm", "approach-blue", 400, 0,
                                          (468.0, 731.0, bearing - math.pi / 2), camera=True)
    assert behaviour.done and track.phases[-1] == "reached"
    assert path_length(track.poses) < 20  # turned on the spot
    assert world.collisions == 0


def room_arena(tmp_path: Path, name: str, width: float, height: float,
               objects: list[tuple[int, str, float, float, list[int]]], **look: object) -> str:
    """A rectangular room of posts (id, name, x, y, RGB; radius 20, height 60) as a file."""
    corners = [(0.0, 0.0), (width, 0.0), (width, height), (0.0, height)]
    arena = {
        "version": 1, "name": name, "robot": "khepera2", **look,
        "walls": [{"x1": a[0], "y1": a[1], "x2": b[0], "y2": b[1], "reflectivity": 1.0}
                  for a, b in zip(corners, corners[1:] + corners[:1], strict=True)],
        "objects": [{"id": i, "name": n, "x": x, "y": y, "radius": 20.0, "height": 60.0,
                     "colour": c, "reflectivity": 1.0} for i, n, x, y, c in objects],
        "lamps": [], "start": {"x": 150.0, "y": 75.0, "theta_deg": 0.0}}
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(arena))
    return str(path)


def post_and_target_arena(tmp_path: Path) -> str:
    """The room `bench/scale.py` generated for N = 3, K = 3, seed 1 (1.5 × 1 m): green post at
    (949, 249), blue beyond it at (1262, 601), red at (650, 793)."""
    return room_arena(tmp_path, "post-and-target", 1500.0, 1000.0,
                      [(1, "1 green", 949.3, 249.0, [30, 200, 40]),
                       (2, "2 red", 650.0, 793.2, [220, 30, 30]),
                       (3, "3 blue", 1261.5, 600.8, [30, 60, 220])],
                      wall_height=50.0, wall_colour=[150, 150, 150], floor_colour=[90, 90, 90],
                      background_colour=[200, 200, 200])


@pytest.mark.parametrize("heading_deg", [0, 15, 52, 180])
async def test_approach_goes_round_a_post_between_it_and_the_target(tmp_path: Path,
                                                                    heading_deg: int) -> None:
    """6 mm from the green post with blue beyond it, 30° to the post's left: where the post
    stopped the approach, avoidance turned the robot until blue left the frame, the search
    turned left a full turn back to blue with the post ahead, and that went on for 8,000
    steps without moving (a generated arena's exploration got stuck so)."""
    world, track, behaviour = await drive(post_and_target_arena(tmp_path), "approach-blue",
                                          3000, 0, (889.0, 236.0, math.radians(heading_deg)),
                                          camera=True)
    assert behaviour.done and track.phases[-1] == "reached"
    assert object_distance(world, "blue") < 200
    assert world.collisions == 0


def hidden_target_arena(tmp_path: Path) -> str:
    """The room `bench/scale.py` generated for N = 5, K = 3, seed 2 (1.9 × 1.25 m), its two
    landmarks that matter: the green post at (973, 1044) and red 800 mm beyond it."""
    return room_arena(tmp_path, "hidden-target", 1900.0, 1250.0,
                      [(1, "2 green", 972.8, 1043.9, [30, 200, 40]),
                       (2, "5 red", 231.7, 831.5, [220, 30, 30])])


@pytest.mark.parametrize("heading_deg", [0, 90, 200])
async def test_approach_moves_when_a_post_beside_it_hides_the_target(tmp_path: Path,
                                                                     heading_deg: int) -> None:
    """17 mm from the post, which covers red (at 197°) from here: a search turning on the spot
    never sees red, and an exploration turned there for 8,000 steps. After a full turn the
    robot moves away, and the next search finds red."""
    world, track, behaviour = await drive(hidden_target_arena(tmp_path), "approach-red",
                                          4000, 0, (1030.7, 1073.0, math.radians(heading_deg)),
                                          camera=True)
    assert behaviour.done and track.phases[-1] == "reached"
    assert object_distance(world, "red") < 200
    assert world.collisions == 0


# Near red (the first landmark of the EFSM room); the other two are green and blue.
FIND_ANOTHER_STARTS = [(0, (620.0, 220.0, 0.0)), (1, (980.0, 220.0, math.pi))]


@pytest.mark.parametrize(("seed", "pose"), FIND_ANOTHER_STARTS)
async def test_find_another_leaves_red_for_another_colour(seed: int,
                                                          pose: tuple[float, ...]) -> None:
    world, track, behaviour = await drive("efsm", "find-another", 2500, seed, pose,
                                          camera=True)
    assert track.phases[0] == "turn-left" and behaviour.done
    assert track.phases[-1] == "reached"
    other = min(object_distance(world, "green"), object_distance(world, "blue"))
    assert other < 200 and object_distance(world, "red") > 300
    assert world.collisions == 0


FIND_WALL_STARTS = [(0, (620.0, 220.0, 0.0)), (1, (800.0, 400.0, -math.pi / 2)),
                    (2, (300.0, 500.0, math.pi))]


@pytest.mark.parametrize(("seed", "pose"), FIND_WALL_STARTS)
async def test_find_wall_turns_right_then_follows_a_wall(seed: int,
                                                         pose: tuple[float, ...]) -> None:
    world, track, behaviour = await drive("efsm", "find-wall", 2500, seed, pose)
    phases = list(zip(track.poses, track.phases, strict=True))
    turned = [p for p, phase in phases if phase == "turn-right"]
    heading_change = (turned[-1][2] - pose[2] + math.pi) % (2 * math.pi) - math.pi
    assert heading_change == pytest.approx(-math.pi / 2, abs=math.radians(12))
    assert behaviour.done and "braitenberg" in track.phases
    follow = [p for p, phase in phases if phase == "wall-follow"]
    assert len(follow) > 1000
    gaps = np.array([right_clearance(p, world.arena, world.model.body_radius_mm,
                                     include_objects=False) for p in follow])
    assert float(((gaps >= 10) & (gaps <= 60)).mean()) >= 0.95
    assert world.collisions == 0
    assert behaviour.breakaways == 0  # type: ignore[attr-defined]  # a wall is not a post


# Poses from which find-wall used to catch a post (radius 20) on its right and circle it for
# the whole run: 90–130 mm from the red and green posts of the EFSM room, post to the right.
POST_STARTS = [(0, (890.0, 220.0, 5.012)), (1, (800.0, 310.0, 0.3)),
               (2, (1216.0, 664.0, 1.085))]


def post_distance(world: World, pose: tuple[float, float, float]) -> float:
    return min(math.hypot(o.x - pose[0], o.y - pose[1]) - o.radius for o in world.arena.objects)


@pytest.mark.parametrize(("seed", "pose"), POST_STARTS)
async def test_find_wall_leaves_a_post_it_circles_and_follows_a_wall(
        seed: int, pose: tuple[float, ...]) -> None:
    world, track, behaviour = await drive("efsm", "find-wall", 2500, seed, pose)
    assert behaviour.breakaways == 1  # type: ignore[attr-defined]
    assert "break-away" in track.phases and track.phases[-1] == "wall-follow"
    tail = track.poses[-1000:]
    # Circling, the centre stays about 80 mm (body 35 + gap 42) from the post's surface.
    assert min(post_distance(world, p) for p in tail) > 100
    gaps = np.array([right_clearance(p, world.arena, world.model.body_radius_mm,
                                     include_objects=False) for p in tail])
    assert float(((gaps >= 10) & (gaps <= 60)).mean()) >= 0.95  # a wall of the room instead
    assert world.collisions == 0


async def test_find_wall_passes_an_object_its_leg_aims_at() -> None:
    """From (400, 300) facing west the leg after the right turn heads north, straight at the
    blue post (400, 780). Taken for a wall, the post was followed, circled and left (one
    break-away), and where the robot then stood decided the next BP. With the camera it now
    arcs right of the post while the post is near and ahead, and meets a wall of the room."""
    pose = (400.0, 300.0, math.pi)
    world, track, behaviour = await drive("efsm", "find-wall", 2500, 0, pose, camera=True)
    assert behaviour.breakaways == 0  # type: ignore[attr-defined]
    blue = min(math.hypot(p[0] - 400.0, p[1] - 780.0) - 20.0 for p in track.poses)
    assert blue > 60  # never within the wall follower's reach of the post (gap 42 + margin)
    follow = [p for p, phase in zip(track.poses, track.phases, strict=True)
              if phase == "wall-follow"]
    assert len(follow) > 1000
    gaps = np.array([right_clearance(p, world.arena, world.model.body_radius_mm,
                                     include_objects=False) for p in follow[-1000:]])
    assert float(((gaps >= 10) & (gaps <= 60)).mean()) >= 0.95  # a wall of the room
    assert world.collisions == 0


async def test_find_wall_hands_an_object_close_ahead_to_the_wall_follower() -> None:
    """From (400, 700) facing west the turn leaves the blue post (400, 780) 25 mm ahead of the
    body, near and ahead in the frame as well. The arc that passes far objects is open loop
    and used to win over the IR sensors here; the wall follower, which sees the post, must."""
    world, track, _ = await drive("efsm", "find-wall", 300, 0, (400.0, 700.0, math.pi),
                                  camera=True)
    turned = max(i for i, phase in enumerate(track.phases) if phase == "turn-right")
    assert track.phases[turned + 1] == "wall-follow", track.phases[turned:turned + 5]
    assert world.collisions == 0


@pytest.mark.parametrize("seed", range(8))
async def test_find_wall_turns_ninety_degrees_whatever_the_wheels_slip(seed: int) -> None:
    """The turn stops on the encoders' heading. At full rate one step turns ~4.3° (5 speed
    units), so where slip made the odometry cross 90° one step late the robot turned ~94°:
    seeds 1, 2, 5, 7 did. The last step now turns only what remains; it can be off by at most
    half of one speed unit's step (0.43°) plus the slip of that step."""
    start = 1.0
    _, track, _ = await drive("efsm", "find-wall", 60, seed, (750.0, 500.0, start))
    heading = track.poses[track.phases.index("braitenberg")][2]
    turned = (heading - start + math.pi) % (2 * math.pi) - math.pi
    assert math.degrees(turned) == pytest.approx(-90.0, abs=1.0)
