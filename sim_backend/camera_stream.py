"""The simulated camera served over HTTP, as a networked camera would serve it.

Paths (kept fixed: `drivers/camera.py` opens the stream with OpenCV):
- `GET /stream.mjpg`: `multipart/x-mixed-replace; boundary=frame`, one JPEG per published frame
  (the emulator publishes one per control period of simulated time);
- `GET /frame.jpg`: the current frame as JPEG;
- `GET /frame.png`: the current frame, lossless (for tests).

Frames are RGB; JPEG is encoded once per frame, on first request, at high quality with no
chroma subsampling (4:4:4): colour at object edges is what the pixel counts measure, and 4:2:0
would smear it over neighbouring pixels of an 80×60 image.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

import cv2
import numpy as np
import numpy.typing as npt

log = logging.getLogger(__name__)

JPEG_QUALITY = 95
BOUNDARY = b"frame"
_CLIENT_TIMEOUT_S = 5.0


def encode_jpeg(rgb: npt.NDArray[np.uint8], quality: int = JPEG_QUALITY) -> bytes:
    params = [cv2.IMWRITE_JPEG_QUALITY, quality,
              cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444]
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), params)
    if not ok:
        raise ValueError(f"JPEG encoding failed for a frame of shape {rgb.shape}")
    return bytes(data)


def encode_png(rgb: npt.NDArray[np.uint8]) -> bytes:
    ok, data = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError(f"PNG encoding failed for a frame of shape {rgb.shape}")
    return bytes(data)


def decode_image(data: bytes) -> npt.NDArray[np.uint8]:
    """JPEG or PNG bytes to an RGB array."""
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"not a decodable image ({len(data)} bytes)")
    return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), dtype=np.uint8)


class CameraStream:
    """An HTTP server of the latest published frame. `port` 0 picks a free port."""

    def __init__(self, host: str, port: int, quality: int = JPEG_QUALITY) -> None:
        self.host = host
        self.port = port
        self.quality = quality
        self.frame: npt.NDArray[np.uint8] | None = None
        self._seq = 0
        self._jpeg: tuple[int, bytes] | None = None
        self._new_frame = asyncio.Condition()
        self._server: asyncio.Server | None = None
        self._clients: set[asyncio.Task[None]] = set()
        self._closing = False

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/stream.mjpg"

    async def start(self) -> None:
        self._server = await asyncio.start_server(self._serve, self.host, self.port)
        self.port = self._server.sockets[0].getsockname()[1]

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
            self._closing = True
            for task in list(self._clients):
                task.cancel()
            await asyncio.gather(*self._clients, return_exceptions=True)
            await self._server.wait_closed()
            self._server = None
            self._closing = False

    def publish(self, frame: npt.NDArray[np.uint8]) -> None:
        """Make `frame` (H×W×3 RGB) the current one and wake the stream clients."""
        self.frame = np.array(frame, dtype=np.uint8, copy=True)
        self._seq += 1
        asyncio.get_running_loop().create_task(self._notify())

    async def _notify(self) -> None:
        async with self._new_frame:
            self._new_frame.notify_all()

    def jpeg(self) -> bytes:
        if self.frame is None:
            raise LookupError("no frame published yet")
        if self._jpeg is None or self._jpeg[0] != self._seq:
            self._jpeg = (self._seq, encode_jpeg(self.frame, self.quality))
        return self._jpeg[1]

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._clients.add(task)
        try:
            request = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), _CLIENT_TIMEOUT_S)
            parts = request.split(b"\r\n", 1)[0].split()
            path = parts[1].decode("ascii", "replace") if len(parts) >= 2 else ""
            if parts[:1] != [b"GET"]:
                await self._respond(writer, b"405 Method Not Allowed", b"text/plain", b"GET only\n")
            elif path == "/stream.mjpg":
                await self._stream(writer)
            elif path in ("/frame.jpg", "/frame.png") and self.frame is None:
                await self._respond(writer, b"503 Service Unavailable", b"text/plain",
                                    b"no frame yet\n")
            elif path == "/frame.jpg":
                await self._respond(writer, b"200 OK", b"image/jpeg", self.jpeg())
            elif path == "/frame.png":
                assert self.frame is not None
                await self._respond(writer, b"200 OK", b"image/png", encode_png(self.frame))
            else:
                await self._respond(writer, b"404 Not Found", b"text/plain",
                                    b"paths: /stream.mjpg /frame.jpg /frame.png\n")
        except (TimeoutError, ConnectionError, asyncio.IncompleteReadError,
                asyncio.LimitOverrunError) as exc:
            log.debug("camera client gone: %s", exc)
        except asyncio.CancelledError:
            # Our own close() ends the client: finish normally, because on Python 3.11
            # asyncio's start_server callback logs a cancelled client task as an error.
            if not self._closing:
                raise
        finally:
            self._clients.discard(task)
            writer.close()
            with contextlib.suppress(ConnectionError, RuntimeError):
                await writer.wait_closed()

    @staticmethod
    async def _respond(writer: asyncio.StreamWriter, status: bytes, kind: bytes,
                       body: bytes) -> None:
        writer.write(b"HTTP/1.0 " + status + b"\r\nContent-Type: " + kind +
                     b"\r\nContent-Length: " + str(len(body)).encode() +
                     b"\r\nCache-Control: no-cache\r\nConnection: close\r\n\r\n" + body)
        await asyncio.wait_for(writer.drain(), _CLIENT_TIMEOUT_S)

    async def _stream(self, writer: asyncio.StreamWriter) -> None:
        writer.write(b"HTTP/1.0 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=" +
                     BOUNDARY + b"\r\nCache-Control: no-cache\r\nConnection: close\r\n\r\n")
        sent = -1
        while True:
            if self.frame is None or sent == self._seq:
                async with self._new_frame:
                    await self._new_frame.wait()
                continue
            sent = self._seq
            jpeg = self.jpeg()
            writer.write(b"--" + BOUNDARY + b"\r\nContent-Type: image/jpeg\r\nContent-Length: " +
                         str(len(jpeg)).encode() + b"\r\n\r\n" + jpeg + b"\r\n")
            # A client that stops reading is dropped rather than slowing the emulator.
            await asyncio.wait_for(writer.drain(), _CLIENT_TIMEOUT_S)
