"""Small dense products kept below OpenBLAS's multithreading threshold.

OpenBLAS splits a GEMM over threads once m * n * k passes about 2.6e5; for the millisecond-sized
products of fusion, waking those threads on a shared, busy machine costs far more than the
product (measured: 0.1 ms single-threaded vs 2 ms threaded for a 36 x 4096 x 11 product).
Splitting the rows keeps every call single-threaded; the result is the same up to rounding.
"""

from __future__ import annotations

import numpy as np

_MAX_FLOPS = 200_000  # per BLAS call; below OpenBLAS's default threshold of 4 * 65536


def rowwise_matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for a (m, k) and b (k, n), computed in row blocks of a."""
    m, k = a.shape
    n = b.shape[1] if b.ndim == 2 else 1
    block = max(1, _MAX_FLOPS // max(1, k * n))
    if m <= block:
        return a @ b
    out = np.empty((m, *b.shape[1:]), dtype=np.result_type(a, b))
    for i in range(0, m, block):
        np.matmul(a[i : i + block], b, out=out[i : i + block])
    return out


def gram_matmul(at: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``at @ b`` for at (m, N) and b (N, n) with a long inner dimension N, summed in blocks of N."""
    m, big = at.shape
    n = b.shape[1]
    block = max(1, _MAX_FLOPS // max(1, m * n))
    if big <= block:
        return at @ b
    out = np.zeros((m, n), dtype=np.result_type(at, b))
    for i in range(0, big, block):
        out += at[:, i : i + block] @ b[i : i + block]
    return out
