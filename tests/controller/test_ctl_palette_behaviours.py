"""Camera behaviours among colours beyond red, green and blue: `khepera run --sim ARENA` takes
the arena's colours, so approach-orange goes to orange, not to the red beside it (which the
default dominance rule would take orange for)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from controller.behaviours import make_behaviour
from controller.config import KheperaSettings
from controller.experiments.rigs import build_rig
from controller.features import FeatureConfig, HueThreshold
from controller.loop import ControlLoop
from sim_backend.arena import Arena

pytestmark = pytest.mark.slow


def two_posts(name: str) -> Arena:
    h = 800.0
    return Arena.model_validate({
        "version": 1, "name": name, "robot": "khepera2",
        "walls": [{"x1": -h, "y1": -h, "x2": h, "y2": -h}, {"x1": h, "y1": -h, "x2": h, "y2": h},
                  {"x1": h, "y1": h, "x2": -h, "y2": h}, {"x1": -h, "y1": h, "x2": -h, "y2": -h}],
        "objects": [{"id": 1, "x": 400.0, "y": 120.0, "radius": 20.0, "height": 60.0,
                     "colour": "red"},
                    {"id": 2, "x": 400.0, "y": -120.0, "radius": 20.0, "height": 60.0,
                     "colour": "orange"}],
        "start": {"x": -200.0, "y": 0.0, "theta_deg": 0.0}})


async def test_approach_orange_in_a_room_of_red_and_orange(tmp_path: Path) -> None:
    path = tmp_path / "posts.json"
    path.write_text(two_posts("posts").model_dump_json())
    rig = build_rig(str(path), KheperaSettings(), robot_given=False, seed=0, want_camera=True)
    assert rig.features == FeatureConfig.for_colours({"red", "orange"})
    assert rig.features.thresholds["orange"] == HueThreshold(hue=27)
    behaviour = make_behaviour("approach-orange", rig.robot.model)
    async with rig.opened():
        await ControlLoop(rig.robot, behaviour, camera=rig.camera, open_drivers=False,
                          features=rig.features).run(steps=1500)
    assert behaviour.done
    x, y, _ = rig.world.pose
    assert math.hypot(x - 400.0, y + 120.0) < 200 < math.hypot(x - 400.0, y - 120.0)
    assert rig.world.collisions == 0


async def test_approach_of_a_colour_the_camera_lacks_is_named() -> None:
    rig = build_rig("efsm", KheperaSettings(), robot_given=False, seed=0, want_camera=True)
    assert rig.features == FeatureConfig()
    behaviour = make_behaviour("approach-orange", rig.robot.model)
    async with rig.opened():
        with pytest.raises(ValueError, match="approach-orange: the camera features have no "
                                             "orange"):
            await ControlLoop(rig.robot, behaviour, camera=rig.camera, open_drivers=False,
                              features=rig.features).run(steps=5)


def test_colours_set_by_the_user_beat_the_arenas(tmp_path: Path) -> None:
    path = tmp_path / "posts.json"
    path.write_text(two_posts("posts").model_dump_json())
    settings = KheperaSettings(colours=("orange", "red", "green"))
    rig = build_rig(str(path), settings, robot_given=False, seed=0, want_camera=False)
    assert rig.features == FeatureConfig(colours=("orange", "red", "green"))
