"""ISO/TS 18571 objective rating of one signal against a reference, in plain vectorised numpy.

The four sub-ratings and the overall rating R = 0.4 Z + 0.2 E_P + 0.2 E_M + 0.2 E_S (each 0..1) of
ISO/TS 18571:2014 with its default parameters, for two curves sampled on one 10 kHz grid (the caller,
:func:`hn_pin.scoring.iso18571`, resamples them). The reference implementation is the
``objective-rating-metrics`` package (TU Graz, class ``ISO18571``); this module reproduces it, and the
tests compare every sub-rating and R with it to 1e-6. The dynamic time warping has two kernels giving the
same paths: numpy (several pairs in lockstep) and numba (hn_pin._jit, compiled once per installation
into numba's on-disk cache, not in every process), taken for batches and wherever numba runs already.

Definitions (r = reference, c = comparison/model, N samples):

* **corridor Z**: inner/outer half-widths a_0 = 0.05 and b_0 = 0.5 times max|r| around r; per sample 1
  inside the inner corridor, 0 outside the outer one, ((b - |c - r|)/(b - a))^k_z in between (k_z = 2);
  Z is the mean over the samples.
* **phase E_P**: c is shifted against r by n samples, |n| < floor(0.2 N) + 1, both truncated to their
  overlap; n is the shift of largest Pearson correlation, left shifts (c advanced) tried before right
  ones at each |n|, the smallest |n| kept on ties. E_P = 1 for n = 0, 0 when |n| >= 0.2 N, else
  ((0.2 N - |n|)/(0.2 N))^k_p (k_p = 1). For a curve constant over the window the correlation is 0/0:
  np.corrcoef, as the package calls it, gives NaN when the curve's mean rounds exactly (no shift is then
  ever taken: n = 0, E_P = 1, e.g. a model at exactly 0) and rounding noise otherwise (an arbitrary n);
  this module reproduces both by evaluating every shift the same way in that case.
* **magnitude E_M**: dynamic time warping of the shifted curves (squared-difference local cost, steps
  (1,0), (0,1), (1,1) of weight 1, Sakoe-Chiba band |i - j| <= ceil(0.1 N') - 1 for N' shifted samples);
  along the warping path, e_M = ||c_w - r_w||_1 / ||r_w||_1; E_M = ((0.5 - e_M)/0.5)^k_m (k_m = 1),
  0 beyond 0.5, 1 at e_M = 0. The path is backtracked from the end, preferring on equal cumulative
  cost the step from (i-1, j), then (i, j-1), then (i-1, j-1), as dtwalign does; the cumulative cost is
  computed with the same floating-point operations (X + min of three), so ties resolve identically.
* **slope E_S**: derivatives of the shifted curves by central differences (numpy.gradient, dt = 1e-4 s),
  smoothed by a 9-point moving average (1, 3, 5, 7 points at the ends); e_S = ||c' - r'||_1 / ||r'||_1,
  E_S = (2 - e_S)/2, clipped to 0..1.

Where the package's choices could differ from the standard's text, this module follows the package
(the reference the tests compare to) and says so: the slope's central differences and end averages,
the rounding of the 10 % DTW band to ceil(0.1 N') - 1 samples, the DTW's tie order, the 20 % phase
limit as round(1 - 0.8, 2), and the phase of a constant curve (rated as above, not refused).

Public: :func:`rate` (all ratings), :func:`rate_pairs` (many pairs in one lockstep pass), :data:`DEFAULTS`.
"""
from __future__ import annotations

import sys

import numpy as np

from .errors import ScoringError

__all__ = ["DEFAULTS", "rate", "rate_pairs", "corridor", "phase_shift", "magnitude", "slope"]

#: The standard's default parameters (those of objective_rating_metrics.ISO18571).
DEFAULTS = {"k_z": 2.0, "k_p": 1, "k_m": 1, "eps_m": 0.5, "e_s": 2.0, "init_min": 0.8, "a_0": 0.05, "b_0": 0.5,
            "w_z": 0.4, "w_p": 0.2, "w_m": 0.2, "w_s": 0.2, "dt": 1e-4}

_MAX_SHIFT = round(1.0 - DEFAULTS["init_min"], 2)  # eps_p = 0.2: the largest allowed shift, share of N
_DTW_WINDOW = 0.1  # Sakoe-Chiba band, share of the shifted length
_CANDIDATE_TOL = 1e-9  # correlations within this of the vectorised maximum are recomputed exactly


def rate(ref, cmp, dt: float = DEFAULTS["dt"]) -> dict:
    """ISO/TS 18571 ratings of `cmp` (model) against `ref` (test), both 1-D on one grid of step dt (s).

    Returns a dict ``R``, ``corridor``, ``phase``, ``magnitude``, ``slope`` (floats 0..1) and ``shift``
    (the phase shift n in samples, > 0 when the model lags: c is advanced). Not rounded.
    """
    return rate_pairs([(ref, cmp)], dt)[0]


def rate_pairs(pairs, dt: float = DEFAULTS["dt"]) -> list[dict]:
    """:func:`rate` of every ``(ref, cmp)`` in `pairs` (each pair of one length, which may differ between
    pairs; one grid step dt, s), in one pass: the magnitude ratings' dynamic time warping of all pairs runs
    in lockstep (:func:`_dtw_paths`), which is where a single rating spends its time. Each result is the
    one :func:`rate` gives for that pair alone (the same operations, so equal to the last bit)."""
    d = DEFAULTS
    prepared = []
    for ref, cmp in pairs:
        r, c = np.asarray(ref, dtype=float), np.asarray(cmp, dtype=float)
        if r.ndim != 1 or r.shape != c.shape or r.size < 10:
            raise ScoringError(f"iso18571: reference and comparison must be 1-D of equal length >= 10, got "
                               f"{r.shape} and {c.shape}")
        n = r.size
        shift = phase_shift(r, c)
        thr = n * _MAX_SHIFT
        if shift == 0:
            e_p = 1.0
        elif abs(shift) >= thr:
            e_p = 0.0
        else:
            e_p = ((thr - abs(shift)) / thr) ** d["k_p"]
        rs, cs = _shifted(r, c, shift)
        prepared.append((corridor(r, c), e_p, shift, rs, cs))
    paths = _dtw_paths([(cs, rs) for _, _, _, rs, cs in prepared])
    out = []
    for (z, e_p, shift, rs, cs), path in zip(prepared, paths):
        e_m = _magnitude_on_path(rs, cs, path)
        e_s = slope(rs, cs, dt)
        R = d["w_z"] * z + d["w_p"] * e_p + d["w_m"] * e_m + d["w_s"] * e_s
        out.append({"R": float(R), "corridor": float(z), "phase": float(e_p), "magnitude": float(e_m),
                    "slope": float(e_s), "shift": int(shift)})
    return out


def corridor(r, c) -> float:
    """Corridor rating Z (0..1) of c against r (same length)."""
    d = DEFAULTS
    t_norm = np.max(np.abs(r))
    inner, outer = d["a_0"] * t_norm, d["b_0"] * t_norm
    diff = np.abs(r - c)
    with np.errstate(invalid="ignore", divide="ignore"):
        ci = ((outer - diff) / (outer - inner)) ** d["k_z"]
    ci[diff < inner] = 1.0
    ci[diff > outer] = 0.0
    return float(np.sum(ci) / diff.size)


def phase_shift(r, c) -> int:
    """The phase shift n (samples) of largest correlation: > 0 compares r[:-n] with c[n:] (c advanced,
    the package's "left" shift), < 0 compares r[|n|:] with c[:-|n|]. See the module docstring."""
    n = r.size
    rho0 = _corr(r, c)
    if not np.isfinite(rho0):
        return 0
    m = int(np.floor(n * _MAX_SHIFT) + 1)  # shifts 1 .. m-1
    if m <= 1:
        return 0
    left, right = _shift_correlations(r, c, m - 1)
    order = np.empty(2 * (m - 1), dtype=int)  # the package's order: 1, -1, 2, -2, ...
    order[0::2], order[1::2] = np.arange(1, m), -np.arange(1, m)
    vals = np.empty(2 * (m - 1))
    vals[0::2], vals[1::2] = left, right
    if np.isnan(vals).any():
        # a curve constant over some shifted window: correlation 0/0, which np.corrcoef turns into NaN or,
        # when the mean does not round exactly, into rounding noise; to stay equal to the package, every
        # shift is then evaluated exactly as it does
        cand = order
    else:
        # the exact maximum and its tie order: only the near-best shifts are recomputed as the package does
        best = max(rho0, float(vals.max()))
        cand = order[vals >= best - _CANDIDATE_TOL]
    ccr, shift = rho0, 0
    for s in cand:
        rs, cs = _shifted(r, c, int(s))
        v = _corr(rs, cs)
        if v > ccr:
            ccr, shift = v, int(s)
    return shift


def magnitude(r, c) -> float:
    """Magnitude rating E_M (0..1) of the (shifted) curves via DTW; see the module docstring."""
    return _magnitude_on_path(r, c, _dtw_paths([(c, r)])[0])


def _magnitude_on_path(r, c, path) -> float:
    d = DEFAULTS
    ic, ir = path
    cw, rw = c[ic], r[ir]
    e = np.linalg.norm(cw - rw, ord=1) / np.linalg.norm(rw, ord=1)
    if e == 0:
        return 1.0
    if e > d["eps_m"]:
        return 0.0
    return float(((d["eps_m"] - e) / d["eps_m"]) ** d["k_m"])


def slope(r, c, dt: float = DEFAULTS["dt"]) -> float:
    """Slope rating E_S (0..1) of the (shifted) curves; see the module docstring."""
    rd, cd = _smooth_slope(r, dt), _smooth_slope(c, dt)
    e = np.linalg.norm(cd - rd, ord=1) / np.linalg.norm(rd, ord=1)
    e_s = DEFAULTS["e_s"]
    if e <= 0:
        return 1.0
    if e >= e_s:
        return 0.0
    return float((e_s - e) / e_s)


# --- helpers -------------------------------------------------------------------------------------------

def _corr(a, b) -> float:
    return float(np.corrcoef(a, b)[0][-1])


def _shifted(r, c, s):
    if s > 0:
        return r[:-s], c[s:]
    if s < 0:
        return r[-s:], c[:s]
    return r, c


def _shift_correlations(r, c, k):
    """Pearson correlations for the shifts 1..k: (left[s-1] = corr(r[:-s], c[s:]), right[s-1] =
    corr(r[s:], c[:-s])), from prefix sums and one cross-correlation of the lags -k..k by FFT, zero-padded
    to a power of two >= n + k so that no lag wraps round (accurate to ~1e-12 after removing the means, as
    a direct sum; undefined ones are NaN)."""
    n = r.size
    r0, c0 = r - r.mean(), c - c.mean()
    s = np.arange(1, k + 1)
    m = n - s  # overlap lengths
    nfft = 1 << int(n + k - 1).bit_length()
    xc = np.fft.irfft(np.fft.rfft(r0, nfft) * np.conj(np.fft.rfft(c0, nfft)), nfft)  # xc[L] = sum_i r0[i+L] c0[i]
    cr, cc = np.concatenate([[0.0], np.cumsum(r0)]), np.concatenate([[0.0], np.cumsum(c0)])
    cr2, cc2 = np.concatenate([[0.0], np.cumsum(r0 * r0)]), np.concatenate([[0.0], np.cumsum(c0 * c0)])

    def corr(sxy, sx, sy, sxx, syy):
        with np.errstate(invalid="ignore", divide="ignore"):
            cov = sxy - sx * sy / m
            vx, vy = sxx - sx * sx / m, syy - sy * sy / m
            out = cov / np.sqrt(vx * vy)
        out[~((vx > 1e-6 * sxx) & (vy > 1e-6 * syy))] = np.nan  # near 0/0: left to the exact loop
        return out

    # left: r[0:n-s] with c[s:n]: sum r0[i] c0[i+s] = xc[-s]
    left = corr(xc[nfft - s], cr[n - s], cc[n] - cc[s], cr2[n - s], cc2[n] - cc2[s])
    # right: r[s:n] with c[0:n-s]: sum r0[i+s] c0[i] = xc[s]
    right = corr(xc[s], cr[n] - cr[s], cc[n - s], cr2[n] - cr2[s], cc2[n - s])
    return left, right


#: Most DP cells (pairs x anti-diagonals x band, 8 bytes each) held at once by :func:`_dtw_paths`: 128 MB,
#: the seven 0.3 s channels of a frontal run in one lockstep pass. The buffer is allocated once per call and
#: reused by its chunks (fresh memory costs a page fault per 4 kB, as much as the arithmetic).
_MAX_CELLS = 16_000_000


def _chunk_cells(pairs):
    nmax = max(x.size for x, _ in pairs)
    wmax = max(max(int(np.ceil(_DTW_WINDOW * x.size)) - 1, 0) for x, _ in pairs)
    return (2 * nmax + 1) * len(pairs) * (wmax + 4)


#: Pairs from which :func:`_dtw_paths` uses the compiled kernel (hn_pin._jit) in a process where numba has
#: not started: its start-up (~0.5 s) against ~20 ms saved per pair of 0.3 s at 10 kHz. Where numba runs
#: already (the process has simulated or filtered: :func:`_numba_started`), loading the cached DTW
#: costs some 10 ms and the compiled kernel is taken for any number of pairs.
JIT_MIN_PAIRS = 32
_compiled = [None]


def _numba_started() -> bool:
    """Whether this process has loaded machine code of hn-pin's compiled kernels (a numba dispatcher of
    hn_pin.kernels or hn_pin.j211 with an overload): numba's start-up is then paid."""
    for name in ("hn_pin.kernels", "hn_pin.j211"):
        module = sys.modules.get(name)
        if module is not None and any(getattr(v, "overloads", None) for v in vars(module).values()):
            return True
    return False


def compiled_kernels(worth_loading: bool = False):
    """The compiled kernels of the rating and the criteria (module hn_pin._jit) if loaded already, if numba
    runs already (:func:`_numba_started`) or if the caller finds them worth loading, else None (the caller
    takes its numpy form)."""
    if _compiled[0] is None and (worth_loading or _numba_started()):
        from . import _jit as compiled
        _compiled[0] = compiled
    return _compiled[0]


def _jit_kernel(n_pairs: int):
    """compiled_kernels for the DTW of n_pairs pairs: worth loading from JIT_MIN_PAIRS pairs."""
    return compiled_kernels(n_pairs >= JIT_MIN_PAIRS)


def _dtw_paths(pairs, jit: bool | None = None):
    """Warping paths [(ix, iy), ...] for pairs [(x, y), ...] (each x and y of one length N, which may differ
    between pairs). Two kernels of the same recursion, floating-point operations and tie order, hence the
    same paths (tested): numba's (hn_pin._jit, one pair at a time) when `jit` is True, or by default
    (None) when it is loaded already, numba runs already or there are at least JIT_MIN_PAIRS pairs
    (:func:`_jit_kernel`); otherwise numpy's, several pairs in lockstep (arrays of pairs x band), described
    here.

    For one pair: cumulative cost D[i, j] = (x_i - y_j)^2 + min(D[i-1, j], D[i, j-1], D[i-1, j-1]) inside
    the Sakoe-Chiba band |i - j| <= w, w = ceil(0.1 N) - 1, D[0, 0] = (x_0 - y_0)^2, +inf outside: the
    same floating-point operations as dtwalign, so equal costs tie exactly as there. Computed one
    anti-diagonal k = i + j at a time (it needs only the two before it), stored as A[k, u] with
    i = b(k) + u, b(k) = floor((k - W)/2), W the widest band of the batch; then backtracked from
    (N-1, N-1), preferring on equal cost (i-1, j), then (i, j-1), then (i-1, j-1) (dtwalign's order)."""
    if jit is None:
        kernel = _jit_kernel(len(pairs))
    else:
        kernel = _jit_kernel(JIT_MIN_PAIRS) if jit else None
    if kernel is not None:  # one pair at a time (numba's prange cost ~30 ms a call here, more than a pair)
        out = []
        for x, y in pairs:
            x, y = np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(y, dtype=float)
            ix, iy = kernel.dtw_path(x, y, max(int(np.ceil(_DTW_WINDOW * x.size)) - 1, 0))
            if ix.size == 0:
                raise ScoringError("iso18571: no warping path found")
            out.append((ix, iy))
        return out
    chunks, i0 = [], 0
    while i0 < len(pairs):  # chunks that fit the memory budget
        i1 = i0 + 1
        while i1 < len(pairs) and _chunk_cells(pairs[i0:i1 + 1]) <= _MAX_CELLS:
            i1 += 1
        chunks.append(pairs[i0:i1])
        i0 = i1
    buf = np.empty(max((_chunk_cells(c) for c in chunks), default=0))
    out = []
    for c in chunks:
        out += _dtw_chunk(c, buf)
    return out


def _dtw_chunk(pairs, buf):
    N = len(pairs)
    ns = [x.size for x, _ in pairs]
    ws = [max(int(np.ceil(_DTW_WINDOW * n)) - 1, 0) for n in ns]
    nmax, W = max(ns), max(ws)
    nu = W + 2
    K = 2 * nmax - 1
    L = nu + 2  # columns u + 1, padded with +inf on both sides
    R = N * L  # one anti-diagonal of every pair: a flat row of the buffer
    a = buf[:(K + 2) * R]
    A = a.reshape(K + 2, N, L)  # rows k + 2, padded with +inf all round
    A[:2] = np.inf
    A[:, :, 0] = A[:, :, -1] = np.inf
    # cost of every cell first, into A: the anti-diagonal k with (k - W) % 2 == p, k = W + p + 2t, has
    # b(k) = t, i = t + u, j = W + p + t - u
    P = 2 * nmax + W + 4  # padding: x with +inf, y with -inf, so an out-of-range pair costs +inf (never NaN)
    u = np.arange(nu)
    for p in (0, 1):
        k0 = (W + p) % 2
        t0 = (k0 - W) // 2
        rows = A[2 + k0:K + 2:2, :, 1:nu + 1]  # (n_t, N, nu)
        ts = t0 + np.arange(rows.shape[0])
        for c, ((x, y), w) in enumerate(zip(pairs, ws)):
            xp = np.concatenate([np.full(P, np.inf), x, np.full(P + nmax - x.size, np.inf)])
            yp = np.concatenate([np.full(P, -np.inf), y, np.full(P + nmax - y.size, -np.inf)])
            xv = np.lib.stride_tricks.sliding_window_view(xp, nu)  # xv[q, v] = xp[q + v]
            # yv[q, v] = yp[q + nu - 1 - v], as windows of the reversed copy (unit stride along v)
            yv = np.lib.stride_tricks.sliding_window_view(yp[::-1].copy(), nu)[::-1]
            cc = rows[:, c, :]
            np.subtract(xv[ts[0] + P:ts[-1] + P + 1], yv[W + p + ts[0] + P - nu + 1:W + p + ts[-1] + P - nu + 2],
                        out=cc)
            np.multiply(cc, cc, out=cc)
            out_of_band = np.nonzero(np.abs(2 * u - W - p) > w)[0]  # |i - j| > w for this pair
            cc[:, out_of_band] = np.inf
    # The recursion on flat rows: one anti-diagonal of all pairs is one contiguous slice, so each step is
    # three ufunc calls on 1-D slices. A slice shifted by s columns reads, for u < nu, the pair's own
    # cells; its last two positions of each pair land on the +inf pads, and an output pad stays +inf
    # (its cost is +inf and the minimum added is never -inf or NaN).
    M = R - 2
    tmp = np.empty(M)
    mn, add = np.minimum, np.add
    for k in range(1, K):
        o0, o1, o2 = k * R, (k + 1) * R, (k + 2) * R + 1  # rows of diagonals k - 2, k - 1 and k
        if (k - W) % 2 == 0:  # b(k-1) = b - 1: (i-1, j) is u, (i, j-1) is u + 1 on k - 1
            mn(a[o1 + 1:o1 + 1 + M], a[o1 + 2:o1 + 2 + M], out=tmp)
        else:  # b(k-1) = b: (i-1, j) is u - 1, (i, j-1) is u
            mn(a[o1:o1 + M], a[o1 + 1:o1 + 1 + M], out=tmp)
        mn(tmp, a[o0 + 1:o0 + 1 + M], out=tmp)  # (i-1, j-1): u on k - 2
        out = a[o2:o2 + M]
        add(out, tmp, out=out)
    m = memoryview(a)  # fast scalar reads: A[r, c, v] is m[(r * N + c) * L + v]
    inf = np.inf
    paths = []
    for c, n in enumerate(ns):
        i = j = n - 1
        k = 2 * n - 2
        if not np.isfinite(m[((k + 2) * N + c) * L + i - (k - W) // 2 + 1]):
            raise ScoringError("iso18571: no warping path found")
        pi, pj = [i], [j]
        while i or j:
            k = i + j - 1  # the diagonal of (i-1, j) and (i, j-1); (i-1, j-1) is on k - 1
            r1 = ((k + 2) * N + c) * L + i - (k - W) // 2 + 1  # (i, j-1); (i-1, j) is the cell before
            up = m[r1 - 1] if i else inf
            left = m[r1] if j else inf
            diag = m[((k + 1) * N + c) * L + i - (k - 1 - W) // 2] if i and j else inf
            if up <= left and up <= diag:  # np.argmin over (up, left, diag): the first minimum
                i -= 1
            elif left <= diag:
                j -= 1
            else:
                i -= 1
                j -= 1
            pi.append(i)
            pj.append(j)
        paths.append((np.array(pi[::-1]), np.array(pj[::-1])))
    return paths


def _smooth_slope(y, dt):
    g = np.gradient(y, dt)
    out = np.zeros_like(g)
    for idx, nr in enumerate((1, 3, 5, 7)):
        out[idx] = np.sum(g[:nr]) / nr
        out[-idx - 1] = np.sum(g[-nr:]) / nr
    out[4:-4] = np.convolve(g, np.ones(9) / 9, mode="valid")
    return out
