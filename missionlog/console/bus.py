"""The console's message bus: frames published from any thread, fanned out to every WebSocket client.

A frame is one JSON text ``{"topic": ..., "step": ..., "data": ...}``: a mission message as
logged (same topic and JSON as in the recording) or a console event (``/console/...``). The
mission runs in its own thread; each client has an asyncio queue on the server's event loop,
fed with ``call_soon_threadsafe``. A client that falls too far behind is dropped (its socket is
closed) rather than slowing the mission down.
"""

from __future__ import annotations

import asyncio
import json
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

MAX_QUEUED_FRAMES = 2000  # per client; past that the client is too slow and is dropped


def frame_text(topic: str, step: int | None, data: Any) -> str:
    """One frame as JSON text (``data`` already a JSON-ready object)."""
    return json.dumps({"topic": topic, "step": step, "data": data}, separators=(",", ":"), allow_nan=False)


def frame_from_json(topic: str, step: int | None, data_json: bytes | str) -> str:
    """One frame around message JSON that is already encoded (the recording's own bytes)."""
    body = data_json.decode() if isinstance(data_json, bytes) else data_json
    step_text = "null" if step is None else str(int(step))
    return f'{{"topic":{json.dumps(topic)},"step":{step_text},"data":{body}}}'


@dataclass
class _Client:
    loop: asyncio.AbstractEventLoop
    queue: asyncio.Queue[str | None]
    dropped: bool = False


@dataclass
class Bus:
    """Publish frames from any thread; each subscriber gets them in order on its own event loop."""

    _clients: list[_Client] = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def subscribe(self, snapshot: Callable[[], list[str]]) -> tuple[asyncio.Queue[str | None], list[str]]:
        """A new client's queue and the snapshot frames it starts from, taken atomically with the subscription."""
        client = _Client(loop=asyncio.get_running_loop(), queue=asyncio.Queue(maxsize=MAX_QUEUED_FRAMES + 1))
        with self._lock:
            frames = snapshot()
            self._clients.append(client)
        return client.queue, frames

    def unsubscribe(self, queue: asyncio.Queue[str | None]) -> None:
        """Forget a client (its socket closed)."""
        with self._lock:
            self._clients = [c for c in self._clients if c.queue is not queue]

    @property
    def lock(self) -> threading.Lock:
        """Held while publishing: state updates under it stay consistent with snapshots."""
        return self._lock

    def publish_locked(self, frame: str) -> None:
        """Send ``frame`` to every client; the caller holds :attr:`lock`."""
        for client in self._clients:
            if client.dropped:
                continue
            try:
                client.loop.call_soon_threadsafe(_put, client, frame)
            except RuntimeError:  # its event loop has closed (the server is shutting down)
                client.dropped = True

    def publish(self, frame: str) -> None:
        """Send ``frame`` to every client."""
        with self._lock:
            self.publish_locked(frame)

    def close(self) -> None:
        """Tell every client the stream has ended."""
        with self._lock:
            for client in self._clients:
                try:
                    client.loop.call_soon_threadsafe(_put, client, None)
                except RuntimeError:
                    client.dropped = True


def _put(client: _Client, frame: str | None) -> None:
    """On the client's loop: queue the frame, or drop the client when it is too far behind."""
    if client.dropped:
        return
    if frame is not None and client.queue.qsize() >= MAX_QUEUED_FRAMES:
        client.dropped = True
        frame = None
    try:
        client.queue.put_nowait(frame)
    except asyncio.QueueFull:
        client.dropped = True
