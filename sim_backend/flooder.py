"""A misbehaving TCP client for the emulator's back-pressure checks (tests and `bench/flood.py`).

It sends `N\\r` as fast as the socket takes it and never reads a reply, the way a stuck or
hostile client would; the emulator must pause it without stalling anyone else.
"""

from __future__ import annotations

import socket
import threading
import time


class Flooder:
    """Floods `address` from a background thread until `close()`; `sent` counts the bytes."""

    def __init__(self, address: tuple[str, int], rcvbuf: int | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf is not None:  # a small buffer fills sooner, so the emulator pauses it sooner
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.connect(address)
        self.sock.setblocking(False)
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        chunk = b"N\r" * 2048
        while not self._stop.is_set():
            try:
                self.sent += self.sock.send(chunk)
            except BlockingIOError:
                time.sleep(0.0005)
            except OSError:
                return

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.sock.close()
