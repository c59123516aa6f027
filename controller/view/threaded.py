"""A live view for callers that are not async: its server runs on its own thread and loop.

The Gymnasium environment's `render_mode="human"` steps from plain function calls and runs its
own event loop only inside `step` and `reset`, so a server on that loop would not answer a page
between steps. `ThreadedView` owns a daemon thread with an event loop that serves the page
(`ViewServer`) the whole time; `publish` hands it a snapshot from any thread. `Hub` is not
thread-safe (its wake-up is an `asyncio.Event`), so every touch of the hub runs on the view's
loop through `call_soon_threadsafe`.
"""

from __future__ import annotations

import asyncio
import threading
from concurrent.futures import Future
from typing import Any

from controller.view.hub import Builder, Hub
from controller.view.server import ViewServer, parse_view
from controller.view.state import Json

START_TIMEOUT_S = 10.0
CLOSE_TIMEOUT_S = 5.0


class ThreadedView:
    """One robot's page on `address` (HOST:PORT, port 0 = any free), served from a thread.

    `start()` returns the URL once the server listens (raises `ViewError` if it cannot);
    `publish(builder)` makes `builder()` the newest snapshot (called on the view's thread when a
    page asks, so it must not read state the caller goes on changing); `close()` stops the
    server and the thread.
    """

    def __init__(self, address: str, scene: Json) -> None:
        self.host, self.port = parse_view(address)
        self.scene = scene
        self.url: str | None = None
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run, name="khepera-view", daemon=True)
        self._hub: Hub | None = None
        self._server: ViewServer | None = None

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._loop.run_forever()

    def _submit(self, work: Any) -> Future[Any]:
        return asyncio.run_coroutine_threadsafe(work, self._loop)

    async def _start(self) -> str:
        self._hub = Hub(self.scene)
        self._server = ViewServer({"": self._hub}, self.host, self.port)
        return await self._server.start()

    def start(self) -> str:
        self._thread.start()
        try:
            self.url = self._submit(self._start()).result(START_TIMEOUT_S)
        except BaseException:
            self._stop_thread()
            raise
        return self.url

    def publish(self, builder: Builder) -> None:
        if self._hub is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(self._hub.publish, builder)

    def close(self) -> None:
        """Stop serving (open pages see the socket close) and end the thread. Idempotent."""
        if self._loop.is_closed():
            return
        if self._server is not None and self._thread.is_alive():
            try:
                self._submit(self._server.close()).result(CLOSE_TIMEOUT_S)
            finally:
                self._server = None
        self._stop_thread()

    def _stop_thread(self) -> None:
        if self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(CLOSE_TIMEOUT_S)
        if not self._thread.is_alive():
            self._loop.close()
