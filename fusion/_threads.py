"""Single-threaded BLAS for the duration of one fusion.

Fusion's products and solves are small (at most a few thousand by a few dozen); OpenBLAS
still splits some of them over its threads, and on a shared, busy machine waking those threads
costs more than the work (measured: 100 ms against 41 ms for a 36-feature fusion, and a 36 x
4096 x 11 product 2 ms against 0.1 ms). The limit is process-wide while it holds (threadpoolctl).
"""

from __future__ import annotations

from contextlib import AbstractContextManager

from threadpoolctl import ThreadpoolController

_controller: ThreadpoolController | None = None


def single_threaded_blas() -> AbstractContextManager[object]:
    """A context manager limiting every loaded BLAS to one thread, restoring it on exit."""
    global _controller
    if _controller is None:  # finds the loaded BLAS libraries once (a few ms), not a result cache
        _controller = ThreadpoolController()
    return _controller.limit(limits=1, user_api="blas")
