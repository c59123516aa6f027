"""The view's pieces without a browser: latest-value hub, snapshots, EFSM panel, controls."""

from __future__ import annotations

import asyncio
import json
from dataclasses import dataclass

import numpy as np
import pytest

from controller.view.hub import Hub
from controller.view.server import CONTROL, ControlRejected, Place
from controller.view.state import EfsmPanel, frame_json, rl_json


async def test_hub_builds_only_the_newest_snapshot_and_only_when_asked() -> None:
    hub = Hub({"type": "scene"})
    built: list[int] = []

    def builder(i: int) -> dict[str, int]:
        built.append(i)
        return {"i": i}

    for i in range(100):  # the loop publishes; nobody reads
        hub.publish(lambda i=i: builder(i))
    assert built == []  # no page: nothing encoded
    latest = hub.text()
    assert latest is not None
    assert json.loads(latest[1])["i"] == 99 and latest[0] == 100
    assert hub.text() == latest and built == [99]  # encoded once for every page


async def test_a_waiting_sender_wakes_for_a_newer_snapshot() -> None:
    hub = Hub({"type": "scene"})
    hub.publish(lambda: {"i": 1})
    waiter = asyncio.create_task(hub.wait_newer(hub.version, hub.scene_version))
    await asyncio.sleep(0.01)
    assert not waiter.done()  # nothing newer yet
    hub.publish(lambda: {"i": 2})
    await asyncio.wait_for(waiter, 1)


def test_efsm_panel_counts_replans_and_mispredictions() -> None:
    panel = EfsmPanel()
    panel.plan([1, 0], [{"symbol": "G", "d": 0.1}])
    assert panel.replans == 0  # the first plan is not a re-plan
    panel.bp("reached", "R", 0.2, None, {"symbol": "G", "d": 0.1}, True)
    panel.decided(1)
    panel.plan([0], [])
    shown = panel.as_json()
    assert shown["replans"] == 1 and shown["mispredictions"] == 1
    assert shown["bps"][-1]["decision"] == 1 and shown["bps"][-1]["symbol"] == "R"


@dataclass
class FakeDecision:
    action: int
    q_c: np.ndarray
    q_a: np.ndarray
    q: np.ndarray
    act_c: float
    act_a: float


def test_rl_snapshot_has_the_three_q_values_and_activations() -> None:
    d = FakeDecision(2, np.array([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0]),
                     np.array([-1.0, 0.5, 0.25]), 0.7, 0.2)
    out = rl_json(d)
    assert out is not None
    assert out["q"] == [-1.0, 0.5, 0.25] and out["action"] == 2 and out["act_c"] == 0.7
    # in the order of the policy's Q-values: Action.LEFT = 0, FORWARD = 1, RIGHT = 2
    assert out["actions"] == ["left", "forward", "right"]
    assert rl_json(None) is None and rl_json(object()) is None


def test_frame_is_sent_as_its_raw_rgb_bytes() -> None:
    frame = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    out = frame_json(frame)
    assert out is not None and (out["w"], out["h"]) == (3, 2)
    import base64
    assert base64.b64decode(out["rgb"]) == frame.tobytes()


def test_controls_are_validated_strictly() -> None:
    assert isinstance(CONTROL.validate_json('{"cmd": "place", "x": 1.5, "y": 2}'), Place)
    for bad in ('{"cmd": "place", "x": "1", "y": 2}', '{"cmd": "speed", "factor": -1}',
                '{"cmd": "jump"}'):
        with pytest.raises(ValueError):
            CONTROL.validate_json(bad)


def test_placing_the_robot_inside_a_wall_is_refused() -> None:
    from controller.view.sim import place
    from sim_backend.arena import load_arena
    from sim_backend.world import World

    world = World(load_arena("default"))
    x0, y0, _, _ = world.arena.bounds()
    before = world.pose
    with pytest.raises(ControlRejected, match=r"outside|inside"):
        place(world, Place(cmd="place", x=x0, y=y0))
    assert world.pose == before
    place(world, Place(cmd="place", x=before[0] + 30, y=before[1]))
    assert world.pose[0] == pytest.approx(before[0] + 30)


async def test_a_snapshot_that_is_not_json_is_skipped_and_the_next_one_sent() -> None:
    from aiohttp import ClientSession

    from controller.view.server import ViewServer

    hub = Hub({"type": "scene"})
    hub.publish(lambda: {"type": "step", "x": float("nan")})
    async with ViewServer({"": hub}, "127.0.0.1", 0) as server, ClientSession() as session, \
            session.ws_connect(server.url + "ws") as ws:
        assert json.loads((await ws.receive()).data)["type"] == "scene"
        hub.publish(lambda: {"type": "step", "x": 1.0})
        message = json.loads((await asyncio.wait_for(ws.receive(), 5)).data)
    assert message == {"type": "step", "x": 1.0, "seq": 2}
