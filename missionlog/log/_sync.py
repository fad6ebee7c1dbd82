"""A recording's background fsync: the steps reach the disk during the mission, not all at its end.

Private to ``missionlog.log``. :class:`MissionWriter` hands each step to the OS itself (one
``os.write`` a step, on the mission's thread: what a SIGKILL leaves is unchanged); this thread
only asks the OS to put what was handed over on the disk (``os.fsync``, which releases the GIL),
at most one at a time and at most one every ``interval_s``, so that the ``fsync`` before the
rename at :meth:`MissionWriter.finish` finds little left to write (measured on this VM's ext4:
2.5-10 ms for a 100-step POMCP recording at the end, about 0.1 ms after a background one). An
error of a background fsync is kept and raised by :meth:`BackgroundSync.close` (the writer's
finish names the file), never lost: Linux reports a write-back error to one fsync only.
"""

from __future__ import annotations

import os
import threading
import time


class BackgroundSync:
    """fsyncs ``fd`` in a daemon thread when :meth:`kick` is called (coalesced, rate-limited); :meth:`close` joins it."""

    def __init__(self, fd: int, *, interval_s: float = 0.02) -> None:
        self._fd = fd
        self._interval_s = interval_s
        self._wake = threading.Event()
        self._closed = threading.Event()
        self._error: OSError | None = None
        self._thread = threading.Thread(target=self._run, name="missionlog-fsync", daemon=True)
        self._thread.start()

    def kick(self) -> None:
        """Something new was handed to the OS: sync it soon (a no-op while a sync is pending)."""
        self._wake.set()

    def _run(self) -> None:
        while True:
            self._wake.wait()
            if self._closed.is_set():
                return
            self._wake.clear()
            t0 = time.monotonic()
            try:
                os.fsync(self._fd)
            except OSError as exc:  # kept for close(): the final fsync might not see it again
                self._error = self._error or exc
                return
            rest = self._interval_s - (time.monotonic() - t0)
            if rest > 0 and self._closed.wait(rest):
                return

    def close(self) -> None:
        """Stop the thread (waiting for a sync in progress, never starting one); raise a background error."""
        self._closed.set()
        self._wake.set()
        self._thread.join()
        if self._error is not None:
            raise self._error
