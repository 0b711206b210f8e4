"""Compiled kernels of the rating and the criteria (numba): the magnitude rating's dynamic time warping and the
HIC window search, each with the same recursion, floating-point operations and tie order as its numpy form
(:func:`hn_pin.iso18571._dtw_chunk`, some 20x slower per pair; :func:`hn_pin.criteria.hic_windows`, ~10x).

Used for batches (a sweep, the batch scorer) and wherever numba is started already (a process that has
simulated: :func:`hn_pin.iso18571.compiled_kernels`), where numba's start-up in a new process (its import and
loading the cached machine code, ~0.5 s) is paid; the compiled code is cached on disk (``cache=True``: next
to this file, or numba's user cache folder when that is not writable), so it is compiled once per
installation, not per process. The tests check that both forms give the same warping paths and the same HIC
and window.
"""
from __future__ import annotations

import numpy as np
from numba import njit, uint64

__all__ = ["dtw_path", "hic_windows"]


@njit(cache=True, boundscheck=False)
def dtw_path(x, y, w):  # pragma: no cover - compiled; tested through hn_pin.iso18571 against the numpy kernel
    """Warping path (ix, iy) of x and y (1-D float64, one length n) in the Sakoe-Chiba band |i - j| <= w.

    D[i, j] = (x_i - y_j)^2 + min(D[i-1, j], D[i, j-1], D[i-1, j-1]) one anti-diagonal k = i + j at a time,
    three rotating rows indexed by i + 1 (+inf at the two ends of each diagonal's range), and per cell
    the predecessor the backtrack takes: (i-1, j) on equal cost before (i, j-1), before (i-1, j-1) - the
    first minimum, as dtwalign's argmin. Returns (ix, iy) from (0, 0) to (n-1, n-1); empty arrays if the
    end cannot be reached (D = +inf there).

    The cells of one diagonal do not depend on each other, so its loop runs on slices with an unsigned
    counter (no negative-index wrap-around to check) and without branches: min() for the values (equal
    candidates are equal numbers, so which one min returns does not matter; no NaN can occur) and the
    predecessor as 2 * (diag strictly below the other two) + (i, j-1) strictly below (i-1, j), which LLVM
    turns into SIMD instructions."""
    n = x.size
    inf = np.inf
    yr = y[::-1].copy()  # y[j] = yr[n - 1 - j]: unit stride along a diagonal
    code = np.empty((2 * n - 1, w + 2), np.uint8)  # code[k, i - b(k)], b(k) = (k - w + 1) // 2
    d0 = np.full(n + 2, inf)
    d1 = np.full(n + 2, inf)
    d2 = np.full(n + 2, inf)
    e = x[0] - y[0]
    d0[1] = e * e
    for k in range(1, 2 * n - 1):
        d0, d1, d2 = d2, d0, d1  # d1: diagonal k - 1, d2: k - 2, d0: the one written now
        lo = max(0, k - n + 1, (k - w + 1) // 2)
        hi = min(k, n - 1, (k + w) // 2)
        b = (k - w + 1) // 2
        off = n - 1 - k
        xs, ys = x[lo:hi + 1], yr[lo + off:hi + 1 + off]
        up, left, diag, out = d1[lo:hi + 1], d1[lo + 1:hi + 2], d2[lo:hi + 1], d0[lo + 1:hi + 2]
        ck = code[k, lo - b:hi + 1 - b]
        for t in range(uint64(hi - lo + 1)):
            e = xs[t] - ys[t]
            u, le, g = up[t], left[t], diag[t]
            m1 = min(le, u)
            to_left = np.int64(le < u)
            to_diag = np.int64(g < m1)
            out[t] = e * e + min(g, m1)
            ck[t] = np.uint8(2 * to_diag + to_left)
        d0[lo] = inf
        d0[hi + 2] = inf
    if not np.isfinite(d0[n]):
        return np.empty(0, np.int64), np.empty(0, np.int64)
    ix = np.empty(2 * n - 1, np.int64)
    iy = np.empty(2 * n - 1, np.int64)
    i = j = n - 1
    m = 0
    ix[0] = i
    iy[0] = j
    while i > 0 or j > 0:
        k = i + j
        c = code[k, i - (k - w + 1) // 2]
        if c >= 2:
            i -= 1
            j -= 1
        elif c == 1:
            j -= 1
        else:
            i -= 1
        m += 1
        ix[m] = i
        iy[m] = j
    return ix[m::-1].copy(), iy[m::-1].copy()


@njit(cache=True, boundscheck=False)
def hic_windows(cum, h, kmax):  # pragma: no cover - compiled; tested against hn_pin.criteria's numpy form
    """(HIC, i1, i2) over the windows (i1, i2 = i1 + k), k = 1 ... kmax samples, of the cumulative integral
    cum (g.s, cum[0] = 0) on a grid of step h (s): :func:`hn_pin.criteria.hic_windows`'s loop, each window
    length's mean (cum[i + k] - cum[i]) / (k h), the power 2.5 taken only within 1e-12 of that length's
    largest mean, the first start of the largest value kept, and a length replacing the best only if
    strictly larger.

    Divisions are saved, not changed: the largest mean is the largest difference divided by w = k h
    (rounded division by w > 0 is monotone), and a start whose difference is below (1 - 2e-12) times the
    largest has a mean below the 1e-12 margin whatever the rounding (a few ulp against 1e-12), so only the
    others are divided and compared as numpy compares them."""
    n = cum.size
    best, i1, i2 = -1.0, 0, 1
    for k in range(1, kmax + 1):
        w = k * h
        dmax = -np.inf
        for i in range(n - k):
            d = cum[i + k] - cum[i]
            if d > dmax:
                dmax = d
        top = dmax / w
        if top > 0.0:
            near = top * (1.0 - 1e-12)
            dthr = dmax * (1.0 - 2e-12)
            v, j = -1.0, 0
            for i in range(n - k):
                d = cum[i + k] - cum[i]
                if d >= dthr:
                    m = d / w
                    if m >= near:
                        x = w * m ** 2.5
                        if x > v:
                            v, j = x, i
        else:
            v, j = w * 0.0, 0
        if v > best:
            best, i1, i2 = v, j, j + k
    return best, i1, i2
