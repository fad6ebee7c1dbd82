"""Line feeds of a live mission: where operator inputs and detections arrive from while the UAS flies.

Each feed reads in a daemon thread into a queue, and :meth:`drain` returns what came since the
last call without blocking. Sources: a text stream (stdin, a FIFO), a regular file (played one
line per step: a detector's recorded output), a UDP port on 127.0.0.1 (each datagram one or
more lines; ``udp:PORT`` or ``udp:HOST:PORT``), or lines pushed by a live viewer
(:class:`PushFeed`, fed by the Foxglove server's Publish panel).

Every read is bounded and no byte stops a feed: lines are split on bytes, cut at
:data:`~missionlog.limits.MAX_LINE_CHARS` (the rest of an over-long line is skipped), and each is
decoded on its own with ``surrogateescape``, so a line that is not UTF-8 reaches the parser
(which rejects that line alone, with its reason) and its neighbours are kept.
"""

from __future__ import annotations

import os
import queue
import socket
import stat
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import IO, Protocol

from missionlog.core.errors import InputError
from missionlog.core.limits import MAX_DETECTIONS_FILE_BYTES, MAX_LINE_CHARS, read_bounded
from missionlog.live.detections import ReportLine

MAX_DATAGRAM = 65_507


def decode_line(data: bytes) -> str:
    """One line's bytes as text; undecodable bytes become lone surrogates that the parsers reject."""
    return data.decode("utf-8", "surrogateescape")


def bounded_lines(read: Callable[[], bytes], limit: int = MAX_LINE_CHARS) -> Iterator[str]:
    """Lines of the byte blocks ``read()`` returns until it returns ``b""``, each cut at ``limit`` bytes.

    An over-long line is yielded once, cut (its parser rejects it as too long), and the rest of
    it up to the next newline is skipped; memory stays within ``limit`` plus one block.
    """
    buf = bytearray()
    skipping = False
    while True:
        block = read()
        if not block:
            if buf and not skipping:
                yield decode_line(bytes(buf))
            return
        buf += block
        while True:
            nl = buf.find(b"\n")
            if nl < 0:
                if len(buf) > limit:
                    if not skipping:
                        yield decode_line(bytes(buf[: limit + 1]))
                    skipping = True
                    buf.clear()
                break
            line = bytes(buf[:nl])
            del buf[: nl + 1]
            if skipping:
                skipping = False  # the end of an over-long line, already reported
                continue
            yield decode_line(line[: limit + 1])


class Feed(Protocol):
    """Lines arriving during a mission."""

    source: str
    paced: bool  # True: one line per step (a regular file), False: whatever has arrived

    def drain(self) -> list[ReportLine]:
        """Every line received since the last call (paced feeds: at most one); never blocks."""
        ...

    def wait(self, timeout_s: float) -> bool:
        """Sleep until a line may be there or ``timeout_s`` passes; True when one arrived."""
        ...

    def close(self) -> None: ...


class _QueueFeed:
    """The queue and waits shared by the feeds."""

    paced = False

    def __init__(self, source: str) -> None:
        self.source = source
        self._queue: queue.SimpleQueue[ReportLine] = queue.SimpleQueue()
        self._arrived = threading.Event()
        self._lineno = 0
        self.eof = threading.Event()

    def _put(self, text: str) -> None:
        self._lineno += 1
        self._queue.put(ReportLine(self.source, self._lineno, time.time_ns(), text.rstrip("\r\n")))
        self._arrived.set()

    def drain(self) -> list[ReportLine]:
        self._arrived.clear()
        out = []
        while True:
            try:
                out.append(self._queue.get_nowait())
            except queue.Empty:
                return [r for r in out if r.text.strip()]

    def wait(self, timeout_s: float) -> bool:
        return self._arrived.wait(max(0.0, timeout_s))

    def close(self) -> None:
        return None


class StreamFeed(_QueueFeed):
    """A text stream read line by line (stdin, a FIFO)."""

    def __init__(self, stream: IO[str], source: str) -> None:
        super().__init__(source)
        self._stream = stream
        threading.Thread(target=self._read, name=f"missionlog-feed-{source}", daemon=True).start()

    def _read(self) -> None:
        try:
            for text in self._stream:
                self._put(text)
        except (OSError, ValueError, UnicodeDecodeError):
            pass  # a closed or undecodable stream ends the feed; lines read so far are kept
        finally:
            self.eof.set()


class FifoFeed(_QueueFeed):
    """A named pipe, opened in the reader thread (opening blocks until a writer comes) and reopened
    after each writer closes, so that ``echo '{...}' > fifo`` can be run again and again."""

    def __init__(self, path: Path, source: str) -> None:
        super().__init__(source)
        self._path = path
        self._halt = threading.Event()
        self._thread = threading.Thread(target=self._read, name=f"missionlog-feed-{source}", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._halt.is_set():
            try:
                with open(self._path, "rb", buffering=0) as fh:
                    for text in bounded_lines(lambda fh=fh: fh.read(65536)):
                        self._put(text)
            except OSError:
                self._halt.wait(0.5)

    def close(self, timeout_s: float = 1.0) -> None:
        """Stop the reader: a reader blocked in ``open`` waiting for a writer is released by a
        non-blocking open for writing (which fails at once when nobody reads); bounded by ``timeout_s``."""
        self._halt.set()
        deadline = time.monotonic() + timeout_s
        while self._thread.is_alive() and time.monotonic() < deadline:
            try:
                os.close(os.open(self._path, os.O_WRONLY | os.O_NONBLOCK))
            except OSError:
                pass  # ENXIO: the reader is not in open() (yet, or any more)
            self._thread.join(0.02)


class PacedFileFeed(_QueueFeed):
    """A regular file played back one line per step (blank lines are steps without a report)."""

    paced = True

    def __init__(self, path: Path, source: str, flag: str = "--detections") -> None:
        super().__init__(source)
        data = read_bounded(path, MAX_DETECTIONS_FILE_BYTES, label=flag, what="detections file")
        chunks = data.split(b"\n")
        if chunks and chunks[-1] == b"":
            chunks.pop()
        # each line decoded alone: one that is not UTF-8 is rejected by the report parser, the rest play on
        self._lines = [decode_line(c[: MAX_LINE_CHARS + 1].removesuffix(b"\r")) for c in chunks]
        self._next = 0

    def drain(self) -> list[ReportLine]:
        if self._next >= len(self._lines):
            self.eof.set()
            return []
        text = self._lines[self._next]
        self._next += 1
        return [ReportLine(self.source, self._next, time.time_ns(), text)] if text.strip() else []

    def wait(self, timeout_s: float) -> bool:
        return self._next < len(self._lines)


class UdpFeed(_QueueFeed):
    """Datagrams on a UDP port (127.0.0.1 unless a host is given); each may hold several lines."""

    def __init__(self, host: str, port: int, source: str) -> None:
        super().__init__(source)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise InputError(f"{source}: cannot listen on UDP {host}:{port} ({exc.strerror or exc})") from None
        self._sock.settimeout(0.2)
        self._halt = threading.Event()
        threading.Thread(target=self._read, name=f"missionlog-feed-{source}", daemon=True).start()

    @property
    def port(self) -> int:
        return int(self._sock.getsockname()[1])

    @property
    def address(self) -> str:
        """Where to send: ``udp:HOST:PORT`` (the real port when 0 was asked)."""
        host, port = self._sock.getsockname()[:2]
        return f"udp:{host}:{port}"

    def _read(self) -> None:
        while not self._halt.is_set():
            try:
                data, _ = self._sock.recvfrom(MAX_DATAGRAM)
            except TimeoutError:
                continue
            except OSError:
                return
            for line in data.split(b"\n"):
                self._put(decode_line(line))

    def close(self) -> None:
        self._halt.set()
        self._sock.close()


class PushFeed(_QueueFeed):
    """Lines handed in by another part of the program (a live viewer's publish panel)."""

    def push(self, text: str) -> None:
        """Queue one line (thread-safe)."""
        self._put(text)


class MergedFeed:
    """Several feeds read as one (stdin or a FIFO, plus what a live viewer publishes)."""

    def __init__(self, *feeds: Feed) -> None:
        self.feeds = [f for f in feeds if f is not None]
        self.source = "+".join(f.source for f in self.feeds)
        self.paced = any(f.paced for f in self.feeds)

    def drain(self) -> list[ReportLine]:
        return [r for f in self.feeds for r in f.drain()]

    def wait(self, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while True:
            if any(f.wait(0.0) for f in self.feeds):
                return True
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            time.sleep(min(left, 0.01))

    def close(self) -> None:
        for f in self.feeds:
            f.close()


class AircraftFeed:
    """One aircraft's own feed (``--detections NAME=SPEC``): its lines are that aircraft's reports."""

    def __init__(self, feed: Feed, aircraft: str) -> None:
        self.feed, self.aircraft = feed, aircraft
        self.source = f"{aircraft}={feed.source}"
        self.paced = feed.paced

    def drain(self) -> list[ReportLine]:
        return [replace(r, aircraft=self.aircraft) for r in self.feed.drain()]

    def wait(self, timeout_s: float) -> bool:
        return self.feed.wait(timeout_s)

    def close(self) -> None:
        self.feed.close()

    @property
    def address(self) -> str | None:
        """The address it bound (a UDP feed), or None."""
        return getattr(self.feed, "address", None)


def _udp(value: str, flag: str) -> tuple[str, int]:
    rest = value.removeprefix("udp:")
    host, sep, port_text = rest.rpartition(":")
    host = host if sep else "127.0.0.1"
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise InputError(f"{flag}: {value!r} needs a UDP port 0..65535 (udp:PORT or udp:HOST:PORT)")
    return host or "127.0.0.1", int(port_text)


def open_feed(value: str, flag: str, *, stdin: IO[str] | None = None) -> Feed:
    """The feed ``value`` names: ``stdin``, ``udp:[HOST:]PORT``, a FIFO, or a regular file (paced)."""
    if value == "stdin":
        return StreamFeed(stdin if stdin is not None else sys.stdin, "stdin")
    if value.startswith("udp:"):
        host, port = _udp(value, flag)
        return UdpFeed(host, port, value)
    path = Path(value)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise InputError(f"{flag}: {value!r} is neither stdin, udp:PORT nor an existing file or FIFO") from None
    except OSError as exc:
        raise InputError(f"{flag}: cannot read {value!r} ({exc.strerror or exc})") from None
    if stat.S_ISFIFO(mode):
        if not os.access(path, os.R_OK):
            raise InputError(f"{flag}: FIFO {value!r} is not readable")
        return FifoFeed(path, f"fifo:{value}")
    if stat.S_ISREG(mode):
        return PacedFileFeed(path, f"file:{value}", flag)
    raise InputError(f"{flag}: {value!r} is not a regular file or a FIFO")
