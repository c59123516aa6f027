"""The `chapter` arena's camera sometimes overlooks blue ("find another" from red reached ends at
green), as the chapter's did, and which it does depends on where the robot stopped at red.

The poses are where "red reached" ended in chapter-regime explorations (seeds 0–5, rounded).
The approach from red's first sighting (O1w, following the south wall from the start) stops
west-south-west of red (A1), ~490 mm from blue; the approach from its re-observation a few
centimetres on (O1sw, refractory off) stops ~40 mm further south-east (A2), ~520 mm from blue;
approaches from green stop north of red. From A1 blue's image is well over the observed
threshold (100 pixels); from A2 it peaks within a column of it, so the exact pose and frame
decide: under it, the left turn goes on until green (taller than the others, so larger in the
image) is in view and the robot ends at green. With the layout before (blue at (703, 548),
430–460 mm from A1 and A2; green as tall as the others) blue's image was 130–165 pixels from
both: find-another from red never ended at green."""

import asyncio
import math

import pytest

from controller.efsm.explore.agent import AgentState, BPEvent, BranchingAgent
from controller.efsm.explore.detector import DetectorConfig
from controller.features import extract_features
from drivers.sim import SimCamera, SimRobot
from sim_backend.arena import load_arena
from sim_backend.world import World

Pose = tuple[float, float, float]


def _pose(x: float, y: float, heading_deg: float) -> Pose:
    return x, y, math.radians(heading_deg)


A1 = [_pose(512, 163, 18), _pose(515, 163, 18)]
A2 = [_pose(538, 116, 34), _pose(546, 103, 38), _pose(545, 108, 36)]
NORTH = [_pose(602, 401, 298), _pose(643, 422, 284)]
OBSERVED_PX = DetectorConfig().observed_px


def _largest_while_turning(world: World, pose: Pose, colour: str) -> int:
    """The most pixels of `colour` in any frame of a full turn on the spot at `pose`."""
    x, y, theta = pose
    best = 0
    for k in range(180):
        world.set_pose(x, y, theta + math.radians(2.0 * k))
        best = max(best, extract_features(world.camera()).blobs[colour].count)
    return best


def test_blue_is_observed_from_a1_and_at_the_threshold_from_a2() -> None:
    world = World(load_arena("chapter"), seed=0)
    a1 = [_largest_while_turning(world, pose, "blue") for pose in A1]
    assert min(a1) >= 1.1 * OBSERVED_PX  # observed with a margin: the robot goes to blue
    for pose in A2:
        # within a column of the threshold, so the exact pose and frame decide
        assert abs(_largest_while_turning(world, pose, "blue") - OBSERVED_PX) <= 0.15 * OBSERVED_PX
        assert abs(_largest_while_turning(world, pose, "green") - OBSERVED_PX) <= 0.15 * OBSERVED_PX


async def _find_another_from_red(pose: Pose, seed: int = 0) -> str:
    world = World(load_arena("chapter"), seed=seed)
    agent = BranchingAgent(SimRobot(world, seed=seed), SimCamera(world))
    world.set_pose(*pose)
    # the state right after "red reached": red in view and disarmed, decision 1 to come
    agent.load(AgentState(BPEvent("reached", "red", (1.0, 0.0, 0.0), 0.0, 0.0, 0), {"red"}))
    async with agent:
        return (await agent.next_bp(1)).colour


@pytest.mark.timeout(120)
def test_find_another_from_red_overlooks_blue_from_some_poses() -> None:
    ends = {pose: asyncio.run(_find_another_from_red(pose)) for pose in A1 + A2 + NORTH}
    assert all(ends[p] == "blue" for p in A1 + NORTH)
    assert any(ends[p] == "green" for p in A2)
    colours = list(ends.values())
    assert colours.count("blue") > colours.count("green")
