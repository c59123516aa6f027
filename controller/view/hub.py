"""Latest-value fan-out from the control loop to any number of pages.

The loop's side (`Hub.publish`, called from a `StepObserver`) never awaits and never encodes:
it stores a builder for the newest snapshot and wakes the senders. Each page's sender
(`Hub.wait_newer`) takes whatever is newest when it is ready to send, so a slow page skips
snapshots instead of queueing them, and the JSON text is built once per snapshot for every
page that sends it. With no page open a step costs storing one reference.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable
from typing import Any

from controller.view.state import Json

Builder = Callable[[], Json]
#: what a hook adds to every snapshot, by key (e.g. "efsm", "sim"); None leaves the key out
Panel = Callable[[], Any]


class Hub:
    """One robot's stream: its scene and its newest snapshot, with a version number."""

    def __init__(self, scene: Json) -> None:
        self.scene = scene
        self.scene_version = 0
        self.panels: dict[str, Panel] = {}
        self.version = 0
        self.clients = 0  # pages connected now
        self.sent = 0  # snapshots sent, all pages together
        self._builder: Builder | None = None
        self._text: tuple[int, str] | None = None
        self._changed = asyncio.Event()

    def publish(self, builder: Builder) -> None:
        """Make `builder()` the newest snapshot (called at most when a page wants it)."""
        self._builder = builder
        self.version += 1
        self._wake()

    def set_scene(self, scene: Json) -> None:
        """A new scene (another arena, a restarted simulator): every page redraws."""
        self.scene = scene
        self.scene_version += 1
        self._wake()

    def touch(self) -> None:
        """A panel changed without a new step (e.g. the simulator paused): resend."""
        if self._builder is not None:
            self.version += 1
            self._wake()

    def text(self) -> tuple[int, str] | None:
        """The newest snapshot as JSON text with its version; None before the first."""
        if self._builder is None:
            return None
        if self._text is None or self._text[0] != self.version:
            snapshot = dict(self._builder())
            snapshot["seq"] = self.version
            for key, panel in self.panels.items():
                value = panel()
                if value is not None:
                    snapshot[key] = value
            self._text = (self.version, json.dumps(snapshot, allow_nan=False,
                                                   default=_jsonable))
        return self._text

    async def wait_newer(self, version: int, scene_version: int) -> None:
        """Until there is a snapshot newer than `version` or a scene newer than
        `scene_version`."""
        while self.version <= version and self.scene_version <= scene_version:
            await self._changed.wait()

    def _wake(self) -> None:
        # Every waiter wakes on set(); a fresh event for the next round.
        self._changed.set()
        self._changed = asyncio.Event()


def _jsonable(value: Any) -> Any:
    """numpy scalars and arrays, tuples of them: plain JSON."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")
