"""OpenCVCamera against an MJPEG-over-HTTP server written here (the emulator's stream format)."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import cv2
import numpy as np
import pytest

from drivers import CameraError
from drivers.camera import OpenCVCamera


class MjpegServer:
    """Serves `GET /stream.mjpg` (multipart/x-mixed-replace, boundary=frame) at 50 fps."""

    def __init__(self) -> None:
        self.rgb = (200, 30, 10)  # what the frames show; the test changes it
        self.size = (120, 160)  # rows, columns: the driver must resize to 60×80
        self.running = True
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: object) -> None:
                return None

            def do_GET(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
                self.end_headers()
                try:
                    while server.running:
                        frame = np.zeros((*server.size, 3), np.uint8)
                        frame[:] = server.rgb[::-1]  # the wire carries BGR-encoded JPEG
                        jpeg = cv2.imencode(".jpg", frame)[1].tobytes()
                        self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\n"
                                         + f"Content-Length: {len(jpeg)}\r\n\r\n".encode()
                                         + jpeg + b"\r\n")
                        time.sleep(0.02)
                except OSError:
                    return

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.httpd.server_port}/stream.mjpg"
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self.running = False
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def mjpeg() -> Iterator[MjpegServer]:
    server = MjpegServer()
    yield server
    server.stop()


def mean_rgb(frame: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in frame.reshape(-1, 3).mean(axis=0))


async def test_stream_frames_arrive_as_rgb_at_the_configured_size(mjpeg: MjpegServer) -> None:
    async with OpenCVCamera(mjpeg.url, width=80, height=60) as camera:
        frame = await camera.grab()
        assert frame.shape == (60, 80, 3) and frame.dtype == np.uint8
        r, g, b = mean_rgb(frame)
        assert abs(r - 200) < 8 and abs(g - 30) < 8 and abs(b - 10) < 8


async def test_grab_returns_the_latest_frame_not_a_buffered_one(mjpeg: MjpegServer) -> None:
    async with OpenCVCamera(mjpeg.url) as camera:
        await camera.grab()
        time.sleep(0.5)  # block the loop, as a busy control step would; frames pile up
        mjpeg.rgb = (10, 220, 40)
        time.sleep(0.2)
        # A reader that only reads when asked would now return the oldest buffered red frame.
        r, g, _ = mean_rgb(await camera.grab())
        assert g > 200 and r < 20
        assert camera.frames > 20  # the thread kept reading while the loop was blocked


async def test_a_stream_that_stops_raises_camera_error_naming_it(mjpeg: MjpegServer) -> None:
    async with OpenCVCamera(mjpeg.url, stale_after=0.3) as camera:
        await camera.grab()
        mjpeg.stop()
        deadline = time.monotonic() + 3.0
        with pytest.raises(CameraError, match="stopped delivering frames") as info:
            while time.monotonic() < deadline:
                await camera.grab()
                time.sleep(0.02)
        assert mjpeg.url in str(info.value)


async def test_nothing_listening_is_a_clear_error_quickly() -> None:
    with socket.socket() as probe:  # a port that was free a moment ago
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    url = f"http://127.0.0.1:{port}/stream.mjpg"
    start = time.monotonic()
    with pytest.raises(CameraError, match=f"cannot open camera '{url}'"):
        await OpenCVCamera(url, open_timeout=2.0).open()
    assert time.monotonic() - start < 3.0


async def test_missing_device_is_a_clear_error() -> None:
    with pytest.raises(CameraError, match="/dev/video-missing"):
        await OpenCVCamera("/dev/video-missing").open()


def test_size_must_be_positive() -> None:
    with pytest.raises(ValueError, match="0x60"):
        OpenCVCamera(0, width=0, height=60)
