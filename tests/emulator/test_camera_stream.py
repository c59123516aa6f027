"""The camera over HTTP: PNG is exact, JPEG close enough not to move a colour pixel count."""

from __future__ import annotations

import asyncio
import urllib.error
import urllib.request
from collections.abc import AsyncIterator

import numpy as np
import pytest

from controller.features import extract_features
from sim_backend.arena import load_arena
from sim_backend.camera_stream import CameraStream, decode_image
from sim_backend.world import World

OBSERVED = 100  # pixels of an object's colour that mean "observed" (the chapter)


def fetch(url: str) -> tuple[str, bytes]:
    with urllib.request.urlopen(url, timeout=5) as response:
        return response.headers["Content-Type"], response.read()


@pytest.fixture
async def stream() -> AsyncIterator[CameraStream]:
    server = CameraStream("127.0.0.1", 0)
    await server.start()
    yield server
    await server.close()


def red_object_frame(distance: float) -> np.ndarray:
    world = World(load_arena("efsm"), seed=2)
    red = next(o for o in world.arena.objects if o.colour[0] > 200 and o.colour[1] < 100)
    world.set_pose(red.x - distance, red.y, 0.0)
    return world.camera()


async def test_png_is_exactly_the_rendered_frame(stream: CameraStream) -> None:
    frame = red_object_frame(150)
    stream.publish(frame)
    kind, data = await asyncio.to_thread(fetch, f"http://127.0.0.1:{stream.port}/frame.png")
    assert kind == "image/png"
    assert np.array_equal(decode_image(data), frame)


@pytest.mark.parametrize("distance", [150, 300, 400])
async def test_jpeg_colour_error_keeps_pixel_counts(stream: CameraStream,
                                                    distance: float) -> None:
    frame = red_object_frame(distance)
    stream.publish(frame)
    kind, data = await asyncio.to_thread(fetch, f"http://127.0.0.1:{stream.port}/frame.jpg")
    assert kind == "image/jpeg"
    jpeg = decode_image(data)
    error = np.abs(jpeg.astype(np.int16) - frame.astype(np.int16))
    # Measured at quality 95, 4:4:4: mean 2.7, max 15..17 (camera noise is σ 4).
    assert error.mean() < 4.0 and error.max() <= 30
    exact = extract_features(frame).blobs["red"].count
    lossy = extract_features(jpeg).blobs["red"].count
    assert exact > 0
    # Far below the 100-pixel "observed" threshold's sensitivity: at most 2 % of it.
    assert abs(lossy - exact) <= 0.02 * OBSERVED


async def test_mjpeg_stream_sends_each_published_frame(stream: CameraStream) -> None:
    frames = [red_object_frame(d) for d in (150, 300)]
    stream.publish(frames[0])
    reader, writer = await asyncio.open_connection("127.0.0.1", stream.port)
    writer.write(b"GET /stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n")
    header = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), 5)
    assert b"multipart/x-mixed-replace; boundary=frame" in header
    received = []
    for index in range(2):
        part = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), 5)
        assert part.startswith(b"--frame\r\nContent-Type: image/jpeg\r\n")
        length = int(part.split(b"Content-Length: ")[1].split(b"\r\n")[0])
        received.append(decode_image(await reader.readexactly(length)))
        assert await reader.readexactly(2) == b"\r\n"
        if index == 0:
            stream.publish(frames[1])
    writer.close()
    for got, sent in zip(received, frames, strict=True):
        assert np.abs(got.astype(np.int16) - sent.astype(np.int16)).mean() < 4.0


async def test_unknown_path_is_404(stream: CameraStream) -> None:
    with pytest.raises(urllib.error.HTTPError, match="404"):
        await asyncio.to_thread(fetch, f"http://127.0.0.1:{stream.port}/video")
    with pytest.raises(urllib.error.HTTPError, match="503"):
        await asyncio.to_thread(fetch, f"http://127.0.0.1:{stream.port}/frame.png")


async def test_closing_with_a_stream_client_connected_logs_no_error(
        caplog: pytest.LogCaptureFixture) -> None:
    server = CameraStream("127.0.0.1", 0)
    await server.start()
    server.publish(red_object_frame(300))
    reader, writer = await asyncio.open_connection("127.0.0.1", server.port)
    writer.write(b"GET /stream.mjpg HTTP/1.0\r\n\r\n")
    # the stream's header: the client is being served
    await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), 5)
    with caplog.at_level("ERROR"):
        await asyncio.wait_for(server.close(), 5)
        await asyncio.sleep(0.05)  # asyncio reports a failed client task from a callback
    assert [r for r in caplog.records if r.levelname == "ERROR"] == []
    await asyncio.wait_for(reader.read(), 5)  # to the end: the server closed the connection
    writer.close()
