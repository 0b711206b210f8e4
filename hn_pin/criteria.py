"""Injury criteria of the head and neck: HIC, Nij, Nkm, NIC, and a JSON-ready summary of a run.

All inputs and outputs are SI (s, m, m/s^2, N, N.m) except HIC, which by definition takes the acceleration in g
(converted here with G = 9.80665 m/s^2). Neck loads follow hn-pin's convention (hn_pin/channels.py): the force and
moment the upper body exerts on the lower one at the joint centre, in the upper body's frame, x anterior, z up:
Fz > 0 tension, My > 0 flexion, Fx > 0 the upper body (head) drives the lower one (C1) anteriorly. The upper neck
load is taken at the occipital condyles, so no load-cell moment correction (My - D.Fx) is applied.

Relation to SAE J211-1 / J1733 (the polarity every criterion below was defined in): J211 neck load cells read
positive when "the dummy is sectioned below the load cell and positive loads are applied to the bottom surface",
i.e. the load of the lower part on the upper one, in the dummy axes x forward, y right, z down. Passing from those
axes to hn-pin's (a half turn about x) and from "lower on upper" to "upper on lower" (a sign change) leaves Fz and
My unchanged and reverses Fx: Fz_J211 = Fz, My_J211 = My, Fx_J211 = -Fx. Nij uses only Fz and My, so it takes
hn-pin's loads as they are; Nkm converts the shear (see :func:`nkm`).

The criteria were defined for crash-test dummies (HIC also for cadavers); applied to a human model they are a
reference scale, not a validated injury prediction.
"""
from __future__ import annotations

import math

import numpy as np

from .checks import time_vector
from .errors import UserError
from .names import GRAVITY


class CriteriaError(UserError):
    """Signals an injury criterion cannot be computed from (mis-shaped, NaN, non-uniform time, bad window)."""

G = GRAVITY  # m/s^2 per g (standard gravity, the conversion used for HIC)

#: FMVSS No. 208 (49 CFR 571.208, S6.6) Nij critical intercepts of the Hybrid III 50th percentile male dummy, in
#: position: axial force (N) and moment at the occipital condyles (N.m).
HYBRID_III_50M = {"tension": 6806.0, "compression": 6160.0, "flexion": 310.0, "extension": 135.0}

#: Nkm intercepts (Schmitt et al. 2001/2002, as used in the Euro NCAP whiplash protocol): shear (N, both
#: directions), flexion and extension moment at the occipital condyles (N.m).
NKM_INTERCEPTS = {"shear": 845.0, "flexion": 88.1, "extension": 47.5}

#: Reference thresholds (the criterion value at which the usual limit or risk reference sits).
THRESHOLDS = {
    "HIC15": 700.0,     # FMVSS 208 limit for the 50th male with HIC15 (HIC36: 1000)
    "Nij": 1.0,         # FMVSS 208: no mode may exceed 1.0
    "Nkm": 1.0,         # Schmitt et al.: the intercepts are the Nkm = 1 load levels
    "NIC_m2_s2": 15.0,  # Bostrom et al. 1996 proposed tolerance for AIS 1 neck injury (rear impact)
}


def _as_1d(name, x):
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise CriteriaError(f"{name} must be one-dimensional, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise CriteriaError(f"{name} contains NaN or inf")
    return a


def _uniform_step(t, rtol=1e-6):
    """The sample step of a strictly increasing, uniform time grid; CriteriaError otherwise."""
    t = time_vector(t, "t", error=CriteriaError)
    dt = np.diff(t)
    h = (t[-1] - t[0]) / (t.size - 1)
    if np.max(np.abs(dt - h)) > rtol * h:
        raise CriteriaError("t must be uniformly sampled (resample first)")
    return h


def hic(t, a_res, max_window=0.015):
    """Head Injury Criterion: (value, t1, t2).

    HIC = max over t1 < t2, t2 - t1 <= max_window, of
          (t2 - t1) * [ 1/(t2 - t1) * integral_{t1}^{t2} a(t) dt ] ^ 2.5,
    with a the resultant head CG acceleration in g (here a_res / 9.80665) and t in s. Definition: Versace (1971),
    as codified in FMVSS No. 208 S6.2 (49 CFR 571.208) and SAE J885; HIC15 (max_window = 0.015 s, limit 700
    for the Hybrid III 50th male) is the default, HIC36 (max_window = 0.036 s, limit 1000) the older variant.

    Exact on the sample grid: every window whose ends are samples is evaluated, the integral is the cumulative
    trapezoid, so the result is the maximum over all (t_i, t_j) with 0 < t_j - t_i <= max_window. Cost
    O(n * max_window / dt) (:func:`hic_windows`): a loop over the window lengths in samples, vectorised over
    the start times, or where numba runs already (a process that has simulated) the same loop compiled. Per
    length the power 2.5 (most of the cost) is taken only where the mean acceleration is within 1e-12 of
    its maximum: the value rises with the mean, and pow is accurate to < 1 ulp, so no other start can reach
    the maximum (2.5e-12 is ~10^4 ulp); the result and its window are the full evaluation's, bit for bit
    (the compiled loop's: the same window, and the value to the ulp of the C library's pow where numpy's
    is a SIMD one).

    t: uniform, strictly increasing sample times (s); a_res: resultant acceleration (m/s^2, >= 0).
    Returns HIC (dimensionless by convention, g^2.5 s) and the window ends t1, t2 (s).
    """
    t = _as_1d("t", t)
    a = _as_1d("a_res", a_res)
    if a.shape != t.shape:
        raise CriteriaError("t and a_res must have the same length")
    max_window = float(max_window)
    if not math.isfinite(max_window) or max_window <= 0:
        raise CriteriaError("max_window must be a positive number of seconds")
    if np.any(a < 0):
        raise CriteriaError("a_res is a resultant: it must be non-negative")
    h = _uniform_step(t)
    kmax = min(int(math.floor(max_window / h * (1 + 1e-9))), t.size - 1)
    if kmax < 1:
        raise CriteriaError("max_window is shorter than one sample step")
    ag = a / G
    cum = np.concatenate(([0.0], np.cumsum(0.5 * (ag[1:] + ag[:-1]) * h)))  # integral from t[0], g.s
    from .iso18571 import compiled_kernels
    compiled = compiled_kernels()  # the same loop compiled (hn_pin._jit), ~10x faster, where numba runs already
    best, i1, i2 = (compiled.hic_windows if compiled is not None else hic_windows)(cum, h, kmax)
    return float(best), float(t[i1]), float(t[i2])


def hic_windows(cum, h, kmax) -> tuple[float, int, int]:
    """hic's search, numpy form: (HIC, i1, i2) over the windows (i1, i1 + k), k = 1 ... kmax samples, of
    the cumulative integral cum (g.s, cum[0] = 0; step h, s). hn_pin._jit.hic_windows is the same loop
    compiled (the same operations and tie order: the same value and window, tested)."""
    best, i1, i2 = -1.0, 0, 1
    for k in range(1, kmax + 1):
        w = k * h
        avg = (cum[k:] - cum[:-k]) / w
        top = float(avg.max())
        if top > 0.0:  # the first start of largest value among those whose mean can give it
            near = np.flatnonzero(avg >= top * (1.0 - 1e-12))
            val = w * avg[near] ** 2.5
            j = int(np.argmax(val))
            i, v = int(near[j]), float(val[j])
        else:  # no positive mean: every value is 0, the first start taken
            i, v = 0, w * 0.0
        if v > best:
            best, i1, i2 = v, i, i + k
    return best, i1, i2


def _modes(x, y, xpos, xneg, ypos, yneg, names):
    """N(t) = x/x_int + y/y_int with the intercept chosen by each sign; the max of each sign quadrant.

    names: the quadrant labels in the order (x>=0, y>=0), (x>=0, y<0), (x<0, y>=0), (x<0, y<0). A zero component
    counts as positive (it adds nothing to N, so only the label is affected).
    """
    n = np.abs(x) / np.where(x >= 0, xpos, xneg) + np.abs(y) / np.where(y >= 0, ypos, yneg)
    masks = [(x >= 0) & (y >= 0), (x >= 0) & (y < 0), (x < 0) & (y >= 0), (x < 0) & (y < 0)]
    out = {name: float(n[m].max()) if m.any() else 0.0 for name, m in zip(names, masks)}
    i = int(np.argmax(n))
    out["max"] = float(n[i])
    out["mode"] = next(name for name, m in zip(names, masks) if m[i])
    out["index"] = i
    return out


def nij(fz, my, intercepts=HYBRID_III_50M):
    """Neck injury predictor Nij (FMVSS No. 208 S6.6; Eppinger et al. 1999, NHTSA): dict of mode maxima.

    Nij(t) = Fz(t)/Fint + My(t)/Mint, with Fint the tension or compression intercept by the sign of Fz and Mint
    the flexion or extension intercept by the sign of My (both taken positive, magnitudes added). Each sample
    belongs to one of four modes: NTE (tension-extension), NTF (tension-flexion), NCE (compression-extension),
    NCF (compression-flexion); the result holds each mode's maximum (0 if the mode never occurs), the overall
    "max", the "mode" it occurs in and its sample "index". Limit: 1.0 for every mode.

    fz: axial force at the occipital condyles (N, > 0 tension); my: moment at the occipital condyles (N.m,
    > 0 flexion) -- hn-pin's upper-neck channels as they are (same signs as SAE J211 for these two).
    Default intercepts: FMVSS 208 Hybrid III 50th male in position (tension 6806 N, compression 6160 N, flexion
    310 N.m, extension 135 N.m). These are dummy intercepts; for a human model they serve only as a reference
    scale, not as a human tolerance.
    """
    fz = _as_1d("fz", fz)
    my = _as_1d("my", my)
    if fz.shape != my.shape or fz.size == 0:
        raise CriteriaError("fz and my must be non-empty and the same length")
    c = {k: float(intercepts[k]) for k in ("tension", "compression", "flexion", "extension")}
    if min(c.values()) <= 0:
        raise CriteriaError("intercepts must be positive")
    return _modes(fz, my, c["tension"], c["compression"], c["flexion"], c["extension"],
                  ("NTF", "NTE", "NCF", "NCE"))


def nkm(fx, my, intercepts=NKM_INTERCEPTS, fx_convention="hn-pin"):
    """Nkm neck criterion (Schmitt, Muser, Walz, Niederer, IRCOBI 2001; Traffic Inj. Prev. 3 (2002) 117-126).

    Nkm(t) = Fx(t)/Fint + My(t)/Mint, the shear force and the flexion/extension moment at the occipital condyles,
    with Fint = 845 N for both shear directions and Mint = 88.1 N.m in flexion, 47.5 N.m in extension (magnitudes
    added). Four modes: NFA (flexion, anterior shear), NFP (flexion, posterior shear), NEA (extension, anterior),
    NEP (extension, posterior). Result: each mode's maximum (0 if absent), "max", its "mode" and "index".
    Reference value 1.0 (the intercepts are the Nkm = 1 loads); used for rear impacts (BioRID / Hybrid III).

    Shear sign. The definition is stated in SAE J211/J1733 polarity, where the upper-neck Fx > 0 is the load of
    the neck on the head pointing anteriorly (the neck pushes the head forward: the head lags rearward relative
    to the torso, as in the retraction phase of a rear impact). Adopted here: "anterior" = Fx_J211 > 0. With
    fx_convention="hn-pin" (default) fx is hn-pin's Fx (the head on C1, > 0 anterior), so Fx_J211 = -fx: an
    hn-pin Fx < 0 is anterior shear. Pass fx_convention="j211" for data already in J211 polarity. The shear
    intercept is the same in both directions, so the overall max does not depend on this choice -- only which
    of the A/P labels it carries.

    my: moment at the occipital condyles (N.m, > 0 flexion; same sign in hn-pin and J211).
    """
    fx = _as_1d("fx", fx)
    my = _as_1d("my", my)
    if fx.shape != my.shape or fx.size == 0:
        raise CriteriaError("fx and my must be non-empty and the same length")
    if fx_convention == "hn-pin":
        fx = -fx
    elif fx_convention != "j211":
        raise CriteriaError("fx_convention must be 'hn-pin' or 'j211'")
    c = {k: float(intercepts[k]) for k in ("shear", "flexion", "extension")}
    if min(c.values()) <= 0:
        raise CriteriaError("intercepts must be positive")
    # quadrants (my>=0, fx>=0), (my>=0, fx<0), (my<0, fx>=0), (my<0, fx<0)
    return _modes(my, fx, c["flexion"], c["extension"], c["shear"], c["shear"], ("NFA", "NFP", "NEA", "NEP"))


def nic(t, x_oc_rel_t1, window=None):
    """Neck Injury Criterion, rear impact (Bostrom et al., IRCOBI 1996): (max NIC in m^2/s^2, its time in s).

    NIC(t) = 0.2 * a_rel(t) + v_rel(t)^2, with a_rel = a_x(T1) - a_x(head at C1/OC) and v_rel its time
    integral, the x (anterior) components in the T1 frame. Here they come from the OC x displacement relative to
    T1, in the T1 frame (m; hn-pin channel "oc_t1_x"), differentiated numerically with second-order central
    differences (np.gradient, edge_order=2): v_rel = -dx/dt, a_rel = -d2x/dt2. The sign follows the published
    definition (T1 relative to the head, positive while the torso pushes forward under a lagging head); it
    changes 0.2*a_rel, not v_rel^2.

    Usual use: the maximum during the retraction phase of a rear impact (until the head's rearward motion
    relative to T1 is stopped, e.g. by head-restraint contact; Euro NCAP takes it before head restraint
    contact ends). Since that phase has to be identified from the motion, the default window is the whole record;
    pass window=(t_start, t_end) in s to restrict the maximum. Proposed tolerance: 15 m^2/s^2 (AIS 1).
    Numerical differentiation amplifies noise: filter measured x first (model output is smooth).
    """
    t = _as_1d("t", t)
    x = _as_1d("x_oc_rel_t1", x_oc_rel_t1)
    if x.shape != t.shape:
        raise CriteriaError("t and x_oc_rel_t1 must have the same length")
    if t.size < 3:
        raise CriteriaError("need at least three samples")
    _uniform_step(t)  # np.gradient handles non-uniform grids, but we hold all criteria to the same input rule
    v_rel = -np.gradient(x, t, edge_order=2)
    a_rel = np.gradient(v_rel, t, edge_order=2)
    val = 0.2 * a_rel + v_rel**2
    if window is None:
        m = np.ones(t.size, dtype=bool)
    else:
        t0, t1 = (float(w) for w in window)
        if not (math.isfinite(t0) and math.isfinite(t1)) or t1 < t0:
            raise CriteriaError("window must be (t_start, t_end) with t_start <= t_end")
        m = (t >= t0) & (t <= t1)
        if not m.any():
            raise CriteriaError("window contains no sample")
    i = np.flatnonzero(m)[int(np.argmax(val[m]))]
    return float(val[i]), float(t[i])


def summary(channels: dict, t, nic_window=None) -> dict:
    """All criteria of one run from hn-pin channels (dict code -> array, codes from hn_pin.channels.C).

    Uses head_ar (m/s^2), upper_fz, upper_fx (N), upper_my (N.m) and oc_t1_x (m). Returns plain floats,
    JSON-ready: HIC15 and its window, Nij and Nkm with their mode maxima, NIC and its time, and the thresholds.
    """
    from .channels import C

    t = _as_1d("t", t)
    ch = {k: _as_1d(k, channels[C[k]]) for k in ("head_ar", "upper_fz", "upper_my", "upper_fx", "oc_t1_x")}
    h, t1, t2 = hic(t, ch["head_ar"], 0.015)
    nj = nij(ch["upper_fz"], ch["upper_my"])
    nk = nkm(ch["upper_fx"], ch["upper_my"])
    n, tn = nic(t, ch["oc_t1_x"], nic_window)
    return {
        "HIC15": h,
        "HIC15_window_s": [t1, t2],
        "Nij": nj["max"],
        "Nij_modes": {k: nj[k] for k in ("NTE", "NTF", "NCE", "NCF")},
        "Nkm": nk["max"],
        "Nkm_modes": {k: nk[k] for k in ("NFA", "NFP", "NEA", "NEP")},
        "NIC_m2_s2": n,
        "NIC_time_s": tn,
        "thresholds": dict(THRESHOLDS),
    }
