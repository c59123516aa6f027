"""`render_mode="human"` of the registered environments: the live web view, served from its own
thread while an ordinary (not async) caller steps the environment."""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from typing import Any

import gymnasium
import numpy as np
import pytest

import controller.rl  # noqa: F401  (registers the ids)
from controller.experiments.rl_gym import ArenaEnv
from controller.rl.registration import EnvOptionError
from controller.view.server import ViewError
from tests.view.conftest import dataset, wait_for

E2 = "controller.rl:khepera/E2-v0"


def snapshot(url: str) -> dict[str, Any]:
    with urllib.request.urlopen(url + "snapshot", timeout=5) as answer:
        data: dict[str, Any] = json.load(answer)
    return data


@pytest.fixture
def human() -> Iterator[ArenaEnv]:
    made = gymnasium.make(E2, render_mode="human", max_steps=50)
    try:
        assert isinstance(made.unwrapped, ArenaEnv)
        yield made.unwrapped
    finally:
        made.close()


def view_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "khepera-view"]


def test_the_page_serves_each_step_as_the_env_took_it(human: ArenaEnv,
                                                      capfd: pytest.CaptureFixture[str]) -> None:
    human.reset(seed=4)
    assert human.view_url is not None
    assert f"view: {human.view_url}" in capfd.readouterr().err
    first = snapshot(human.view_url)
    assert (first["step"], first["phase"]) == (0, "reset")
    for action in (1, 1, 0, 1, 2):
        human.step(action)
    time.sleep(0.1)  # the publish is handed to the view's thread
    shown = snapshot(human.view_url)
    sensed = human._sensed
    assert sensed is not None
    assert shown["step"] == 5 and shown["phase"] == "right"
    assert tuple(shown["ir"]) == sensed.obs.proximity
    assert shown["pose"] == pytest.approx(list(human.pose()))
    assert shown["pose_kind"] == "true"  # the simulator's probe, not odometry
    frame = shown["frame"]
    assert (frame["h"], frame["w"]) == sensed.frame.shape[:2]
    assert human.render() is None  # as Gymnasium's human mode: every step is already shown


def test_steps_are_paced_to_render_fps(human: ArenaEnv) -> None:
    human.reset(seed=0)
    started = time.monotonic()
    for _ in range(10):
        human.step(1)
    # a sleep fills each frame: 10 steps take at least 10 frames (a lower bound, not a timing)
    assert time.monotonic() - started >= 10 / human.metadata["render_fps"] - 0.02


def test_close_stops_the_server_and_its_thread() -> None:
    made = gymnasium.make(E2, render_mode="human", max_steps=5)
    made.reset(seed=1)
    url = made.unwrapped.view_url  # type: ignore[attr-defined]
    assert snapshot(url)["step"] == 0
    made.close()
    with pytest.raises(urllib.error.URLError):
        snapshot(url)
    assert view_threads() == []
    made.close()  # twice is harmless


def test_one_page_for_the_whole_life_of_the_env(human: ArenaEnv) -> None:
    human.reset(seed=0)
    url = human.view_url
    human.step(1)
    human.reset(seed=1)  # a fresh world, the same page
    assert human.view_url == url and len(view_threads()) == 1
    time.sleep(0.1)
    assert snapshot(url or "")["step"] == 0


def test_a_taken_port_is_a_view_error_and_nothing_is_left_running() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        made = gymnasium.make(E2, render_mode="human", view=f"127.0.0.1:{port}")
        try:
            with pytest.raises(ViewError, match=f"127.0.0.1:{port}.*cannot listen"):
                made.reset(seed=0)
        finally:
            made.close()
    assert view_threads() == []


@pytest.mark.parametrize(("options", "named"), [
    ({"view": "127.0.0.1:0"}, "render_mode 'human'"),  # a page only in human mode
    ({"view": "127.0.0.1:0", "render_mode": "rgb_array"}, "render_mode 'human'"),
    ({"view": "nowhere", "render_mode": "human"}, "HOST:PORT"),
    ({"view": "127.0.0.1:70000", "render_mode": "human"}, "HOST:PORT"),
    ({"view": 8765, "render_mode": "human"}, "expected 'HOST:PORT'"),
])
def test_bad_view_options_are_named(options: dict[str, Any], named: str) -> None:
    with pytest.raises(EnvOptionError, match=f"option view: .*{named}"):
        gymnasium.make(E2, **options)


@pytest.mark.slow
async def test_a_browser_shows_the_env_s_robot_and_camera(browser: Any) -> None:
    made = gymnasium.make(E2, render_mode="human", max_steps=200)
    env = made.unwrapped
    assert isinstance(env, ArenaEnv)
    try:
        # the env runs its own loop inside step/reset, so not on the test's loop's thread
        await asyncio.to_thread(env.reset, seed=2)
        page = await browser.new_page()
        assert env.view_url is not None
        await page.goto(env.view_url)
        await wait_for(page, "d.connected === '1' && d.step === '0'")
        for _ in range(15):
            await asyncio.to_thread(env.step, 1)
        await wait_for(page, "d.step === '15' && d.drawnX !== undefined")
        shown = await dataset(page)
        assert env._sensed is not None
        x, y, _ = env.pose()
        assert (float(shown["poseX"]), float(shown["poseY"])) == pytest.approx((x, y))
        assert tuple(int(v) for v in shown["ir"].split(",")) == env._sensed.obs.proximity
        # the camera panel draws the env's frame, 3 canvas pixels per camera pixel
        frame = env._sensed.frame
        row, col = frame.shape[0] // 2, frame.shape[1] // 2
        await page.wait_for_function(
            "() => !document.getElementById('camera-box').hidden")
        await asyncio.sleep(0.3)  # the frame is drawn on the next animation frame
        drawn = await page.evaluate(
            f"""() => Array.from(document.getElementById('camera').getContext('2d')
                .getImageData({3 * col + 1}, {3 * row + 1}, 1, 1).data.slice(0, 3))""")
        assert drawn == [int(v) for v in np.asarray(frame[row, col, :3])]
        for _ in range(10):  # and the drawn robot moves as the env steps
            await asyncio.to_thread(env.step, 1)
        await wait_for(page, "d.step === '25'")
        later = await dataset(page)
        assert (later["drawnX"], later["drawnY"]) != (shown["drawnX"], shown["drawnY"])
    finally:
        await asyncio.to_thread(made.close)
