"""Fusion's arithmetic with results that do not depend on the CPU: products, Cholesky, exp and log.

Why: a fused map is logged and must come out the same, to the last bit, on every machine that
replays it (a recording made on a field laptop is checked on the lab's server). numpy's ``@``,
``np.dot``, ``einsum`` and scipy's ``cho_factor`` go to BLAS/LAPACK, and OpenBLAS picks its
kernel for the CPU at run time (SSE, AVX2, AVX-512; with or without FMA), each summing in another
order: measured, three kernels give three different reward maps. ``np.exp``/``np.log`` are
dispatched too (numpy's own AVX-512 float64 exp and log, SVML elsewhere, glibc's libm with an FMA
variant and one without), and they differ in the last bits.

How: only operations IEEE 754 rounds exactly (``+ - * /`` and ``sqrt``, one numpy ufunc per
operation, so no compiler can fuse a multiply-add), numpy's ``rint``/``frexp``/``ldexp`` (exact),
and sums in a fixed order: every contraction is summed sequentially over its index,
``((p_0 + p_1) + p_2) + ...``, as numpy's ``add.reduce`` over the first axis of a contiguous array
does (and ``add.accumulate`` where that axis is all there is). ``exp`` and ``log`` are fdlibm's
algorithms (Sun Microsystems' freely distributable libm, the reference of Java's StrictMath),
written with those operations and vectorised; both are accurate to within one unit in the last
place. So every result is a function of the inputs alone on any machine with IEEE double
arithmetic. The systems solved are small (a few dozen features), so Python loops run over the
short axis and numpy over the long one.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "cho_solve",
    "cholesky",
    "dot",
    "exp",
    "log",
    "log1p",
    "log1pexp",
    "log2",
    "log_positive",
    "matmul",
    "matvec",
    "rowdot",
    "solve_lower",
    "solve_lower_t",
    "sum0",
    "vecmat",
]

# --------------------------------------------------------------------------------------------
# Sums and products in a fixed order
# --------------------------------------------------------------------------------------------

_BLOCK = 1 << 18  # largest (k, i, j) product of :func:`matmul` built at once (2 MB of float64)


def sum0(a: np.ndarray) -> np.ndarray | float:
    """Sum over axis 0 in index order, ``((a[0] + a[1]) + a[2]) + ...``; a float for 1-D input.

    ``add.reduce`` over the first axis adds whole rows one after another; when a row is a single
    element numpy would switch to pairwise summation, so ``add.accumulate`` (sequential by
    definition) is used then.
    """
    a = np.asarray(a, dtype=np.float64)
    if a.shape[0] == 0:
        return np.zeros(a.shape[1:]) if a.ndim > 1 else 0.0
    if a.ndim == 1 or a[0].size == 1:
        flat = np.add.accumulate(a.reshape(a.shape[0], -1)[:, 0])[-1]
        return float(flat) if a.ndim == 1 else np.full(a.shape[1:], flat)
    return np.add.reduce(np.ascontiguousarray(a), axis=0)


def _prod(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Elementwise a * b written C-contiguous (so :func:`sum0` needs no copy; numpy would follow the inputs' layout)."""
    return np.multiply(a, b, order="C")


def dot(a: np.ndarray, b: np.ndarray) -> float:
    """``a . b`` of two (n,) vectors, summed in index order."""
    return float(sum0(np.asarray(a, dtype=np.float64) * np.asarray(b, dtype=np.float64)))


def matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``A @ x`` for A (m, n) and x (n,): (m,), each row summed over n in index order."""
    A = np.asarray(A, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    return np.asarray(sum0(_prod(A.T, x[:, None]))).reshape(A.shape[0])


def vecmat(x: np.ndarray, A: np.ndarray) -> np.ndarray:
    """``x @ A`` for x (n,) and A (n, m): (m,), summed over n in index order."""
    A = np.asarray(A, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    return np.asarray(sum0(_prod(x[:, None], A))).reshape(A.shape[1])


def matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` for A (m, n) and B (n, p): (m, p), every entry summed over n in index order.

    The products (n, m, p) are laid out with the longer of m and p last (numpy is slow on short
    inner loops) and built in blocks, so that a long contraction (thousands of samples) does not
    need all of them in memory at once.
    """
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    m, n, p = A.shape[0], A.shape[1], B.shape[1]
    if n != B.shape[0]:
        raise ValueError(f"matmul: shapes {A.shape} and {B.shape} do not align")
    if m > p:  # (A @ B).T = B.T @ A.T, the same products summed in the same order
        return _matmul_rows(B.T, A.T).T
    return _matmul_rows(A, B)


def _matmul_rows(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """:func:`matmul` with products (n, m, p), p the inner axis, in blocks of rows of A."""
    m, n, p = A.shape[0], A.shape[1], B.shape[1]
    out = np.empty((m, p))
    At = A.T[:, :, None]  # (n, m, 1)
    Bv = B[:, None, :]  # (n, 1, p)
    step = max(1, _BLOCK // max(1, n * p))
    for i in range(0, m, step):
        out[i:i + step] = np.asarray(sum0(_prod(At[:, i:i + step], Bv))).reshape(-1, p)
    return out


def rowdot(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Row-wise ``sum_j A[i, j] B[i, j]`` of two (m, n) arrays: (m,), summed over j in index order."""
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    return np.asarray(sum0(_prod(A.T, B.T))).reshape(A.shape[0])


# --------------------------------------------------------------------------------------------
# Cholesky factorisation and triangular solves
# --------------------------------------------------------------------------------------------


def cholesky(A: np.ndarray) -> np.ndarray:
    """Lower-triangular L with ``L @ L.T = A`` for a symmetric positive definite A (n, n).

    Reads A's lower triangle. Right-looking: after column j, the trailing block loses the outer
    product of that column, so entry (i, l) is ``a_il - l_i0 l_l0 - l_i1 l_l1 - ...`` in index
    order. ``np.linalg.LinAlgError`` when a pivot is not positive (A is not positive definite).
    """
    a = np.tril(np.asarray(A, dtype=np.float64))
    a = a + np.tril(a, -1).T  # symmetric from the lower triangle
    n = a.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = float(a[j, j])
        if not d > 0.0:
            raise np.linalg.LinAlgError(f"cholesky: the matrix is not positive definite (pivot {j} is {d!r})")
        ljj = math.sqrt(d)  # IEEE sqrt, correctly rounded like np.sqrt
        L[j, j] = ljj
        if j + 1 < n:
            col = a[j + 1:, j] / ljj
            L[j + 1:, j] = col
            a[j + 1:, j + 1:] -= np.multiply.outer(col, col)
    return L


def solve_lower(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with ``L x = b`` (forward substitution) for lower-triangular L (n, n), b (n,) or (n, k)."""
    x = np.array(b, dtype=np.float64)
    n = L.shape[0]
    for k in range(n):
        x[k] /= L[k, k]
        if k + 1 < n:
            x[k + 1:] -= np.multiply.outer(L[k + 1:, k], x[k]) if x.ndim > 1 else L[k + 1:, k] * x[k]
    return x


def solve_lower_t(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with ``L.T x = b`` (back substitution) for lower-triangular L (n, n), b (n,) or (n, k)."""
    x = np.array(b, dtype=np.float64)
    for k in range(L.shape[0] - 1, -1, -1):
        x[k] /= L[k, k]
        if k:
            x[:k] -= np.multiply.outer(L[k, :k], x[k]) if x.ndim > 1 else L[k, :k] * x[k]
    return x


def cho_solve(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with ``(L L^T) x = b`` for the Cholesky factor L of :func:`cholesky`."""
    return solve_lower_t(L, solve_lower(L, b))


# --------------------------------------------------------------------------------------------
# exp and log (fdlibm's e_exp.c and e_log.c, vectorised)
# --------------------------------------------------------------------------------------------

_LN2_HI = 6.93147180369123816490e-01  # ln 2 with its low 32 bits zero: k * _LN2_HI is exact
_LN2_LO = 1.90821492927058770002e-10  # ln 2 - _LN2_HI
_INV_LN2 = 1.44269504088896338700e00
_EXP_OVER = 7.09782712893383973096e02  # exp(x) overflows above this
_EXP_UNDER = -7.45133219101941108420e02  # exp(x) rounds to 0 below this
_EXP_NORMAL = -7.08396418532264106224e02  # ln(2**-1022): exp(x) is subnormal below this
_P1, _P2, _P3, _P4, _P5 = (1.66666666666666019037e-01, -2.77777777770155933842e-03, 6.61375632143793436117e-05,
                           -1.65339022054652515390e-06, 4.13813679705723846039e-08)
_LG1, _LG2, _LG3, _LG4, _LG5, _LG6, _LG7 = (6.666666666666735130e-01, 3.999999999940941908e-01,
                                            2.857142874366239149e-01, 2.222219843214978396e-01,
                                            1.818357216161805012e-01, 1.531383769920937332e-01,
                                            1.479819860511658591e-01)
_SQRT_HALF = 0.70710678118654752440


def exp(x: np.ndarray | float) -> np.ndarray:
    """e**x elementwise (float64 array), within 1 ulp: x = k ln2 + r, |r| <= ln2/2, exp(r) by a
    rational approximation, times 2**k. Overflow gives inf, underflow 0 (gradually), NaN stays NaN.

    2**k is one exact power of two while the result is normal; below the normal range
    (x < -708.4, computed apart: subnormal arithmetic is slow on x86) and near overflow it is
    applied as two, ``(y * 2**h) * 2**(k - h)``: the first product is exact, so the result is the
    single rounding of ``y * 2**k``, as ``ldexp`` would give.
    """
    x = np.asarray(x, dtype=np.float64)
    normal = x >= _EXP_NORMAL  # False for NaN too
    if normal.all():
        return _exp_kernel(np.minimum(x, _EXP_OVER + 1.0))  # beyond: inf all the same
    nan = np.isnan(x)
    out = _exp_kernel(np.minimum(np.where(normal, x, _EXP_NORMAL), _EXP_OVER + 1.0))
    low = ~normal & ~nan
    if low.any():
        out[low] = _exp_kernel(np.maximum(x[low], _EXP_UNDER - 1.0))  # -> subnormal or 0; -inf -> 0
    out[nan] = np.nan
    return out


def _exp_kernel(xs: np.ndarray) -> np.ndarray:
    """:func:`exp` for x in [_EXP_UNDER - 1, _EXP_OVER + 1] (fdlibm's steps, in place where it can be)."""
    kf = xs * _INV_LN2
    np.rint(kf, out=kf)
    hi = kf * _LN2_HI
    np.subtract(xs, hi, out=hi)  # hi = x - k ln2_hi (exact)
    lo = kf * _LN2_LO
    r = hi - lo
    t = r * r
    c = t * _P5  # c = r - t (P1 + t (P2 + t (P3 + t (P4 + t P5))))
    for coef in (_P4, _P3, _P2, _P1):
        c += coef
        c *= t
    np.subtract(r, c, out=c)
    y = r * c  # y = 1 - ((lo - r c / (2 - c)) - hi)
    np.subtract(2.0, c, out=c)
    y /= c
    np.subtract(lo, y, out=y)
    y -= hi
    np.subtract(1.0, y, out=y)
    k = kf.astype(np.int64)
    with np.errstate(over="ignore", under="ignore"):
        if k.size == 0 or (k.min() >= -1022 and k.max() <= 1023):
            y *= _pow2(k)
            return y
        h = k >> 1
        y *= _pow2(h)
        y *= _pow2(k - h)
        return y


def _pow2(k: np.ndarray) -> np.ndarray:
    """2.0**k for integers -1022 <= k <= 1023, built from the exponent bits."""
    return ((k + 1023) << 52).view(np.float64)


def log(x: np.ndarray | float) -> np.ndarray:
    """Natural log elementwise (float64 array), within 1 ulp: x = 2**k (1 + f), sqrt(2)/2 <= 1 + f
    < sqrt(2), log(1 + f) from s = f / (2 + f) and a polynomial in s**2. log(0) = -inf,
    log(x < 0) = NaN, log(inf) = inf."""
    x = np.asarray(x, dtype=np.float64)
    bad = ~(x > 0.0) | ~np.isfinite(x)
    m, e = np.frexp(np.where(bad, 1.0, x))  # m in [0.5, 1), exact for subnormals too
    low = m < _SQRT_HALF
    m = np.where(low, m * 2.0, m)  # exact: a power of two
    k = (e - low).astype(np.float64)
    f = m - 1.0  # exact (Sterbenz)
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    R = t2 + t1
    hfsq = 0.5 * f * f
    out = k * _LN2_HI - ((hfsq - (s * (hfsq + R) + k * _LN2_LO)) - f)
    if bad.any():
        special = np.where(x == 0.0, -np.inf, np.where(x == np.inf, np.inf, np.nan))
        out = np.where(bad, special, out)
    return out


def log_positive(x: np.ndarray) -> np.ndarray:
    """:func:`log` of an array of positive finite float64 values, bit for bit, in a few buffers.

    The same operations in the same order as :func:`log` (each ``+ - * /`` rounds exactly, so
    doing it in place changes no bit), without its masks for zero, negative and non-finite
    input: the caller guarantees there are none (a belief's nonzero cells: the recording's
    ``entropy_nats`` once a step). About half the time of :func:`log` on a 44 x 59 grid.
    """
    m, e = np.frexp(np.asarray(x, dtype=np.float64))
    low = m < _SQRT_HALF
    np.multiply(m, 2.0, out=m, where=low)  # exact: a power of two
    k = e.astype(np.float64)
    k -= low  # (e - low) as float64: small integers, exact
    f = m
    f -= 1.0  # exact (Sterbenz)
    s = f + 2.0
    np.divide(f, s, out=s)
    z = s * s
    w = z * z
    t1 = w * _LG6  # w (LG2 + w (LG4 + w LG6))
    t1 += _LG4
    t1 *= w
    t1 += _LG2
    t1 *= w
    r = w * _LG7  # z (LG1 + w (LG3 + w (LG5 + w LG7)))
    r += _LG5
    r *= w
    r += _LG3
    r *= w
    r += _LG1
    r *= z
    r += t1  # R = t2 + t1
    hfsq = np.multiply(f, 0.5, out=z)  # 0.5 f f
    hfsq *= f
    r += hfsq  # s (hfsq + R) + k LN2_LO
    r *= s
    r += np.multiply(k, _LN2_LO, out=t1)
    np.subtract(hfsq, r, out=r)
    r -= f
    k *= _LN2_HI
    k -= r  # k LN2_HI - ((hfsq - (s (hfsq + R) + k LN2_LO)) - f)
    return k


def log1p(x: np.ndarray | float) -> np.ndarray:
    """log(1 + x) elementwise for x > -1, accurate for small x: log(u) for u = 1 + x plus the first-order
    correction (x - (u - 1)) / u for the rounding of u. log1p(-1) = -inf."""
    x = np.asarray(x, dtype=np.float64)
    u = 1.0 + x
    with np.errstate(divide="ignore", invalid="ignore"):
        out = log(u) + (x - (u - 1.0)) / u
    return np.where(u == 0.0, -np.inf, out)


def log1pexp(z: np.ndarray | float) -> np.ndarray:
    """log(1 + e**z) elementwise without overflow: max(z, 0) + log1p(exp(-|z|))."""
    z = np.asarray(z, dtype=np.float64)
    return np.maximum(z, 0.0) + log1p(exp(-np.abs(z)))


def log2(x: np.ndarray | float) -> np.ndarray:
    """log2 elementwise for x > 0: x = m 2**e, e + log(m) / ln 2 (exact for powers of two)."""
    x = np.asarray(x, dtype=np.float64)
    m, e = np.frexp(x)
    return e.astype(np.float64) + log(m) / _LN2


_LN2 = 6.93147180559945286227e-01  # the double nearest ln 2 (log(0.5) == -_LN2, so log2(0.5) == -1)
