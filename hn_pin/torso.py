"""Torso (T1) kinematics from head kinematics: the seed thesis's equation (1) and its smoothing.

Published cadaver tests give the head's motion in the ground frame and the head's motion relative to
the torso (T1), but not the T1 motion the model needs as its input. Section 5.1 of the seed thesis
(000_793e76bb2ffbee84, "Cadaver Tests") rebuilds T1 from them; this module does the same, in the
project's conventions (SI; x anterior, z up; rotation about +y, flexion positive).

Frames and symbols (seed, Figure 13): F0 ground (inertial), F1 torso (T1), F2 head.

* ``phi`` head rotation in the ground frame, ``theta`` head rotation relative to the torso, so the
  torso rotation is ``gamma = phi - theta``.
* ``X, Z`` head (CG) position in the ground frame.
* ``X_T, Z_T`` head position relative to the torso, expressed in the torso frame, as a displacement
  from its initial value; ``(X_T)_i, (Z_T)_i`` the initial head-CG-to-T1 offset (torso frame).

Equation (1), in vector form (what :func:`torso_from_head` implements)::

    r_T/G = r_H/G - R_y(gamma) r_H/T,    r_H/T = (X_T + (X_T)_i,  Z_T + (Z_T)_i)   (torso frame)

    R_y(gamma) = [[ cos g, sin g],        acting on (x, z): the torso axes seen in the ground frame,
                  [-sin g, cos g]]        u1(1) = (cos g, -sin g), u3(1) = (sin g, cos g)

This R_y is the seed's C^(0,1) = exp(u2~ gamma): the seed writes ``C u1(1/0) = u1(0) cos g - u3(0) sin g``
and ``C u3(1/0) = u3(0) cos g + u1(0) sin g``, exactly the two columns above. It is the rotation about
+y by gamma (the x-z block of the 3-D R_y), so positive gamma turns the torso's z axis forward, i.e.
flexion positive, as in the project's convention. Component-wise::

    x_T1 = X - cos g (X_T + (X_T)_i) - sin g (Z_T + (Z_T)_i)
    z_T1 = Z + sin g (X_T + (X_T)_i) - cos g (Z_T + (Z_T)_i)

which is the seed's printed equation (1) term for term, except that the seed prints ``(Z_T - (Z_T)_i)``
where the x offset has ``+``. Its derivatives in 5.1.1 keep that sign throughout, so the seed's
results are the clean form above with its z offset read as ``(Z_T)_i,seed = -(Z_T)_i``: a head-CG
height above T1 enters this module as a *positive* ``offset_z`` (about +0.19 m for a 50th-percentile
male), whatever sign the seed's figure 14 uses. The seed's offset terms in the acceleration
(5.1.1) are, in this form, ``-d2/dt2 [R_y(gamma) r_i]``::

    x: (cos g gd^2 + sin g gdd) X_i + (sin g gd^2 - cos g gdd) Z_i
    z: (cos g gdd - sin g gd^2) X_i + (cos g gd^2 + sin g gdd) Z_i     (gd = dgamma/dt, gdd = d2gamma/dt2)

They vanish without torso rotation (a constant shift of position only) and are of size
``|r_i| sqrt(gd^4 + gdd^2)`` with it: the seed's point that the initial offsets change the derived T1
acceleration (5.1.1).

Smoothing (seed, end of 5.1): the derived T1 displacements and rotation are differentiated twice, the
acceleration is SAE J211 filtered, and integrated twice back from the initial value and velocity
(:func:`smoothed`, :func:`torso_kinematics`).

Positions: all positions passed to one call must be in one ground frame (any origin). The seed's ground
frame has its origin at the head's initial position ("head frame and inertial frame coincident at initial
time"), i.e. ``X, Z`` are the head's displacements; T1 then starts at ``-R_y(gamma_0) r_i`` and its
displacement is ``x - x[0]``. The accelerations do not depend on the origin.

:func:`head_relative_to_torso` is the inverse (what a publication reports), and :func:`verify_nbdl`
checks the round trip and the smoothing on the NBDL volunteer runs, whose head *and* T1 motion were
both measured.

Notes on the smoothing, from the NBDL check. The J211 filter's start-up reflects the signal about its
end values (:mod:`hn_pin.j211`), and a zero-phase filter keeps a signal that is point-symmetric about an
end point symmetric, so the filtered acceleration at the first and last samples equals the raw
finite-difference value there. Jitter in a record's last samples (NBDL: steps of up to 0.47 mm in
0.5 ms) therefore comes out as thousands of m/s² in the last few ms of the smoothed acceleration, and
a quantization staircase at a record's start (NBDL t1_z: ~30-45 um steps held ~10 ms) as a small
velocity error carried through the record. Trim the ends (the last ~10 ms) before using the smoothed
acceleration as an input, or give v0 when the initial rate is known.

Arrays: time along axis 0; every signal is 1-D (n,) or 2-D (n, m) (m tests side by side); scalars and
arrays broadcast against each other.
"""

from __future__ import annotations

import math

import numpy as np

from .checks import time_vector
from .errors import UserError
from .io import DataError
from .j211 import cfc_filter
from .planar import rotate_y


class TorsoError(UserError):
    """Head or torso signals that cannot be turned into torso kinematics: one line naming the signal."""


#: Default initial head-CG-to-T1 offset in the torso frame (m), for a 50th-percentile male: head CG about
#: 19 cm above the T1 origin and near it fore-aft. The height agrees with the Vasavada et al. (1998)
#: neck geometry (occipital condyles (16.2, 134.9) mm from the T1-C7 joint centre, head CG (16.4, 59.6) mm
#: from the condyles: (32.6, 194.5) mm); the fore-aft value depends on where the T1 origin is taken
#: (joint centre, vertebral body or a posterior instrument mount) and is a nominal choice, not a datum.
DEFAULT_OFFSET = (-0.007, 0.19)

#: Default CFC for smoothing; the seed used "SAE J211" without a class. CFC 60 (-3 dB at 100 Hz) is the
#: class for displacements and the only one a 2 kHz record (NBDL, 0.5 ms) allows.
DEFAULT_CFC = 60

#: Relative tolerance on the uniformity of the time step.
DT_RTOL = 1e-6


def torso_from_head(t, head_x, head_z, head_pitch, rel_x, rel_z, rel_pitch, offset_x, offset_z):
    """Equation (1): T1 rotation and position in the ground frame from the head's motion.

    t: times (s), shape (n,). head_x, head_z: head (CG) position in the ground frame (m), X and Z;
    head_pitch: head rotation in the ground frame (rad), phi. rel_x, rel_z: head position relative to
    the torso in the torso frame, displacement from its initial value (m), X_T and Z_T; rel_pitch: head
    rotation relative to the torso (rad), theta. offset_x, offset_z: initial head position relative to
    the torso, torso frame (m), (X_T)_i and (Z_T)_i; a head above T1 has offset_z > 0 (see the module
    docstring for the seed's opposite-sign z offset).

    Returns ``dict(gamma, x, z)``: T1 rotation (rad, gamma = phi - theta) and T1 position in the same
    ground frame as head_x, head_z (m), each of shape (n,) or (n, m).
    """
    t, (hx, hz, phi, rx, rz, th, ox, oz) = _signals(
        t, head_x=head_x, head_z=head_z, head_pitch=head_pitch, rel_x=rel_x, rel_z=rel_z,
        rel_pitch=rel_pitch, offset_x=offset_x, offset_z=offset_z)
    gamma = phi - th
    gx, gz = rotate_y(gamma, rx + ox, rz + oz)  # r_H/T from the torso frame to the ground
    return {"gamma": gamma, "x": hx - gx, "z": hz - gz}


def head_relative_to_torso(t, head_x, head_z, head_pitch, t1_x, t1_z, t1_pitch, offset_x, offset_z):
    """Inverse of :func:`torso_from_head`: head motion relative to T1, as a publication would give it.

    head_x, head_z, t1_x, t1_z: head (CG) and T1 positions in one ground frame (m); head_pitch,
    t1_pitch: their rotations in the ground frame (rad); offset_x, offset_z: the initial head-CG-to-T1
    offset in the torso frame (m). For the result to start at zero, the positions must agree with it:
    ``r_H(0) - r_T(0) = R_y(t1_pitch(0)) (offset_x, offset_z)``.

    Returns ``dict(rel_x, rel_z, rel_pitch)``: ``R_y(gamma)^T (r_H - r_T) - offset`` (m, torso frame,
    displacement from the initial offset) and ``head_pitch - t1_pitch`` (rad); the keys are the
    arguments of :func:`torso_from_head`, which returns the T1 motion back.
    """
    t, (hx, hz, phi, tx, tz, gamma, ox, oz) = _signals(
        t, head_x=head_x, head_z=head_z, head_pitch=head_pitch, t1_x=t1_x, t1_z=t1_z,
        t1_pitch=t1_pitch, offset_x=offset_x, offset_z=offset_z)
    lx, lz = rotate_y(-gamma, hx - tx, hz - tz)  # r_H/T from the ground to the torso frame
    return {"rel_x": lx - ox, "rel_z": lz - oz, "rel_pitch": phi - gamma}


def second_derivative(y, dt):
    """d2y/dt2 by second-order finite differences along axis 0.

    Inside, the 3-point central ``(y[k+1] - 2 y[k] + y[k-1]) / dt^2``; at each end the 4-point one-sided
    ``(2 y0 - 5 y1 + 4 y2 - y3) / dt^2`` (both O(dt^2)).
    """
    y = _at_least(y, 4, "second_derivative")
    dt = float(dt)
    a = np.empty_like(y)
    a[1:-1] = (y[2:] - 2.0 * y[1:-1] + y[:-2]) / dt**2
    a[0] = (2.0 * y[0] - 5.0 * y[1] + 4.0 * y[2] - y[3]) / dt**2
    a[-1] = (2.0 * y[-1] - 5.0 * y[-2] + 4.0 * y[-3] - y[-4]) / dt**2
    return a


def smoothed(t, y, cfc=DEFAULT_CFC, y0=None, v0=None):
    """The seed's smoothing of a derived trajectory: differentiate twice, J211-filter, integrate twice.

    t: uniform times (s), shape (n,), n >= 4; y: signal (n,) or (n, m) (any unit, e.g. m or rad).
    cfc: J211 channel frequency class of the acceleration filter (:func:`hn_pin.j211.cfc_filter`; the
    sampling rate must allow it). y0, v0: initial value and rate to integrate from (scalar or per column);
    by default the data's own, ``y[0]`` and the second-order one-sided difference
    ``(-3 y0 + 4 y1 - y2) / (2 dt)``.

    Returns ``(y_s, v_s, a_s)``: the smoothed signal, its rate and the filtered second derivative, each
    the shape of y. ``a_s = cfc_filter(second_derivative(y))``; ``v_s``, ``y_s`` its cumulative trapezoid
    integrals from v0, y0.
    """
    t = _time(t)
    y = np.asarray(y, dtype=float)
    if y.ndim not in (1, 2) or y.shape[0] != t.size:
        raise TorsoError(f"smoothed: y must have shape ({t.size},) or ({t.size}, m) to match t, got {y.shape}")
    _finite(y, "y")
    dt = float(t[1] - t[0])
    a_s = cfc_filter(second_derivative(y, dt), dt, cfc)
    y0 = y[0] if y0 is None else np.broadcast_to(np.asarray(y0, dtype=float), y.shape[1:])
    v0 = (-3.0 * y[0] + 4.0 * y[1] - y[2]) / (2.0 * dt) if v0 is None else \
        np.broadcast_to(np.asarray(v0, dtype=float), y.shape[1:])
    v_s = v0 + _running_integral(a_s, dt)
    y_s = y0 + _running_integral(v_s, dt)
    return y_s, v_s, a_s


def _running_integral(f, dt: float) -> np.ndarray:
    """The trapezoidal running integral of samples f (rows) at step dt from 0 (scipy.integrate's
    cumulative_trapezoid(f, dx=dt, axis=0, initial=0), the same sums; scipy.integrate's import costs a
    pipeline about 0.7 s)."""
    return np.concatenate([np.zeros((1,) + f.shape[1:]), np.cumsum(dt * (f[1:] + f[:-1]) / 2.0, axis=0)])


def torso_kinematics(t, head_x, head_z, head_pitch, rel_x, rel_z, rel_pitch, offset_x, offset_z,
                     cfc=DEFAULT_CFC, v0=None):
    """T1 motion from head motion (:func:`torso_from_head`), raw and smoothed (:func:`smoothed`).

    Arguments as for :func:`torso_from_head`, plus cfc (the acceleration filter's class) and v0: initial
    rates ``(v_gamma, v_x, v_z)`` (rad/s, m/s; each a scalar, per column, or None), by default each the
    derived signal's own at t0 (so are the initial values).

    Returns a dict of arrays of shape (n,) or (n, m):

    * ``gamma, x, z``: T1 rotation (rad) and position (m, ground frame of head_x, head_z), equation (1);
    * ``a_gamma, a_x, a_z``: their second derivatives by finite differences, unfiltered (rad/s², m/s²);
    * ``gamma_s, x_s, z_s``, ``v_gamma_s, v_x_s, v_z_s``, ``a_gamma_s, a_x_s, a_z_s``: the smoothed
      trajectory, its rates and the J211-filtered accelerations, the seed's "smoothed" data;
      ``a_x_s, a_z_s`` are T1's acceleration in the ground frame (relative to whatever frame the head
      positions are given in; add that frame's own acceleration if it is not inertial), the input to
      apply at T1;

    and ``t`` (s), ``cfc``.
    """
    raw = torso_from_head(t, head_x, head_z, head_pitch, rel_x, rel_z, rel_pitch, offset_x, offset_z)
    t = _time(t)
    dt = float(t[1] - t[0])
    v0 = (None, None, None) if v0 is None else tuple(v0)
    if len(v0) != 3:
        raise TorsoError(f"torso_kinematics: v0 must be (v_gamma, v_x, v_z) or None, got {v0!r}")
    out = {"t": t, "cfc": cfc, **raw}
    for key, v in zip(("gamma", "x", "z"), v0):
        out[f"a_{key}"] = second_derivative(raw[key], dt)
        out[f"{key}_s"], out[f"v_{key}_s"], out[f"a_{key}_s"] = smoothed(t, raw[key], cfc=cfc, v0=v)
    return out


# --------------------------------------------------------------------------------------------- NBDL
NBDL_CHANNELS = ("head_x", "head_z", "head_pitch", "t1_x", "t1_z", "t1_pitch")

#: End of the NBDL record (s) left out of the "interior" errors (2 kHz; a few CFC 60 time constants and
#: the jittery last samples).
NBDL_EDGE = 0.01


def verify_nbdl(case, offset_x=DEFAULT_OFFSET[0], offset_z=DEFAULT_OFFSET[1], cfc=DEFAULT_CFC, v0=None,
                edge=NBDL_EDGE):
    """Check equation (1) and the seed's smoothing on the NBDL runs, where both head and T1 were measured.

    case: a loaded case (:func:`hn_pin.cases.load_case`) with the runs channels head_x, head_z,
    head_pitch, t1_x, t1_z, t1_pitch (NBDL: displacements and rotations relative to the sled, each
    starting at 0). offset_x, offset_z: the assumed initial head-CG-to-T1 offset (m, torso frame; NBDL
    does not give one). cfc, v0: as for :func:`torso_kinematics`. edge: length (s) of the record's end
    left out of the "interior" figures (the finite differences and the filter's end treatment turn the
    last samples' jitter into large accelerations there; see the notes in the module docstring).

    For each test: the head and T1 positions are put in one frame with its origin at T1's initial
    position (head = its displacement + R_y(t1_pitch(0)) offset); :func:`head_relative_to_torso` gives
    the head-relative-to-T1 channels; :func:`torso_kinematics` rebuilds T1 from the head channels and
    those; the rebuilt T1 x, z, pitch are compared with the measured ones: "raw" (equation (1) only,
    exact up to rounding), "smoothed" (the filtered and twice-integrated trajectory) and
    "smoothed_interior" (the same without the last ``edge`` seconds).
    The offset-omission effect (seed 5.1.1): T1 rebuilt again with zero offsets (the relative channels
    unchanged) and the change of the derived T1 acceleration and position recorded.

    Returns a dict:

    * ``tests``: test -> {``raw``, ``smoothed``, ``smoothed_interior``: {``x``, ``z``, ``pitch``:
      {``rms``, ``max``}} (m, rad);
      ``offset_omission``: {``a_max``: max |change of the smoothed (filtered) T1 acceleration vector|,
      ``a_x_max``, ``a_z_max`` (its components), ``a_raw_max``: the same for the unfiltered finite-
      difference acceleration, ``a_estimate_max``: ``|r_i| max sqrt(gd^4 + gdd^2)`` from the smoothed
      rotation's rate and acceleration (m/s²), ``disp_max``: max |change of T1 displacement from t0|
      (m; the position itself moves by the constant-length vector R_y(gamma) r_i), ``a_t1_max``,
      ``a_t1_max_interior``: max |smoothed T1 acceleration| with offsets over the whole record and
      without its last ``edge`` seconds, for scale (m/s², relative to the sled)}};
    * ``mean``, ``worst``: the same numbers averaged over and maximised over the tests;
    * ``offset``, ``cfc``, ``edge``, ``n_tests``, ``dt``.
    """
    runs = {}
    for name in NBDL_CHANNELS:
        try:
            runs[name] = case.channel(name)
        except KeyError:
            raise DataError(f"verify_nbdl: case {case.id!r} has no channel {name!r} "
                            f"(needs {', '.join(NBDL_CHANNELS)})", path=case.path) from None
    t = runs["head_x"].time
    tests = runs["head_x"].tests
    inner = t <= t[-1] - edge + 1e-12
    if inner.sum() < 2:
        raise TorsoError(f"verify_nbdl: edge {edge!r} s leaves no interior in a {t[-1] - t[0]:.4g} s record")
    results = {}
    for test in tests:
        ch = {k: r.runs[test] for k, r in runs.items()}
        g0 = ch["t1_pitch"][0]
        ox0, oz0 = rotate_y(g0, offset_x, offset_z)
        hx = ch["head_x"] - ch["head_x"][0] + ch["t1_x"][0] + ox0
        hz = ch["head_z"] - ch["head_z"][0] + ch["t1_z"][0] + oz0
        head = dict(head_x=hx, head_z=hz, head_pitch=ch["head_pitch"])
        rel = head_relative_to_torso(t, **head, t1_x=ch["t1_x"], t1_z=ch["t1_z"], t1_pitch=ch["t1_pitch"],
                                     offset_x=offset_x, offset_z=offset_z)
        kin = torso_kinematics(t, **head, **rel, offset_x=offset_x, offset_z=offset_z, cfc=cfc, v0=v0)
        bare = torso_kinematics(t, **head, **rel, offset_x=0.0, offset_z=0.0, cfc=cfc, v0=v0)
        meas = {"x": ch["t1_x"], "z": ch["t1_z"], "pitch": ch["t1_pitch"]}
        res = {}
        for path, sfx, m in (("raw", "", slice(None)), ("smoothed", "_s", slice(None)),
                             ("smoothed_interior", "_s", inner)):
            res[path] = {}
            for q, key in (("x", "x"), ("z", "z"), ("pitch", "gamma")):
                err = (kin[key + sfx] - meas[q])[m]
                res[path][q] = {"rms": float(np.sqrt(np.mean(err**2))), "max": float(np.max(np.abs(err)))}
        da_x, da_z = kin["a_x_s"] - bare["a_x_s"], kin["a_z_s"] - bare["a_z_s"]
        r_i = math.hypot(offset_x, offset_z)
        res["offset_omission"] = {
            "a_max": float(np.max(np.hypot(da_x, da_z))),
            "a_x_max": float(np.max(np.abs(da_x))),
            "a_z_max": float(np.max(np.abs(da_z))),
            "a_raw_max": float(np.max(np.hypot(kin["a_x"] - bare["a_x"], kin["a_z"] - bare["a_z"]))),
            "a_estimate_max": float(r_i * np.max(np.sqrt(kin["v_gamma_s"]**4 + kin["a_gamma_s"]**2))),
            "disp_max": float(np.max(np.hypot(kin["x"] - kin["x"][0] - bare["x"] + bare["x"][0],
                                              kin["z"] - kin["z"][0] - bare["z"] + bare["z"][0]))),
            "a_t1_max": float(np.max(np.hypot(kin["a_x_s"], kin["a_z_s"]))),
            "a_t1_max_interior": float(np.max(np.hypot(kin["a_x_s"], kin["a_z_s"])[inner])),
        }
        results[test] = res
    return {"tests": results, "mean": _reduce(results, np.mean), "worst": _reduce(results, np.max),
            "offset": (float(offset_x), float(offset_z)), "cfc": cfc, "edge": float(edge), "n_tests": len(tests),
            "dt": float(t[1] - t[0])}


def format_nbdl(result) -> str:
    """A plain-text table of :func:`verify_nbdl`'s result (x, z in mm, pitch in deg, accelerations m/s²)."""
    ox, oz = result["offset"]
    lines = [f"NBDL T1 rebuilt from head channels, offset ({ox:+.3f}, {oz:+.3f}) m, CFC {result['cfc']}; "
             f"interior = without the last {result['edge'] * 1e3:g} ms",
             f"{'test':<12} {'path':<17} {'x rms':>9} {'x max':>9} {'z rms':>9} {'z max':>9} "
             f"{'pitch rms':>10} {'pitch max':>10}   (mm, mm, mm, mm, deg, deg)"]
    rows = [*result["tests"].items(), ("mean", result["mean"]), ("worst", result["worst"])]
    for name, res in rows:
        for path in ("raw", "smoothed", "smoothed_interior"):
            r = res[path]
            lines.append(f"{name:<12} {path:<17} {r['x']['rms'] * 1e3:9.4g} {r['x']['max'] * 1e3:9.4g} "
                         f"{r['z']['rms'] * 1e3:9.4g} {r['z']['max'] * 1e3:9.4g} "
                         f"{math.degrees(r['pitch']['rms']):10.4g} {math.degrees(r['pitch']['max']):10.4g}")
    lines.append("offset omission (seed 5.1.1): max change of derived T1 acceleration, m/s^2 "
                 "(filtered |a|, a_x, a_z; unfiltered |a|; estimate |r_i| sqrt(gd^4+gdd^2)); displacement, mm; "
                 "peak filtered |a_T1|, all / interior, m/s^2")
    for name, res in rows:
        o = res["offset_omission"]
        lines.append(f"{name:<12} {o['a_max']:9.4g} {o['a_x_max']:9.4g} {o['a_z_max']:9.4g} "
                     f"{o['a_raw_max']:9.4g} {o['a_estimate_max']:9.4g} {o['disp_max'] * 1e3:9.4g} "
                     f"{o['a_t1_max']:9.4g} {o['a_t1_max_interior']:9.4g}")
    return "\n".join(lines)


def _reduce(results, fn):
    first = next(iter(results.values()))
    return {grp: {q: ({m: float(fn([r[grp][q][m] for r in results.values()])) for m in v}
                      if isinstance(v, dict) else float(fn([r[grp][q] for r in results.values()])))
                  for q, v in d.items()} for grp, d in first.items()}


# ------------------------------------------------------------------------------------------ checks
def _time(t):
    """t checked by the one validator (hn_pin.checks): >= 4 samples, finite, increasing, uniform."""
    return time_vector(t, "t", min_len=4, uniform_rtol=DT_RTOL)


def _signals(t, **signals):
    t = _time(t)
    arrays = [np.asarray(v, dtype=float) for v in signals.values()]
    for (name, _), a in zip(signals.items(), arrays):
        if a.ndim > 2 or (a.ndim >= 1 and a.shape[0] != t.size):
            raise TorsoError(f"{name}: expected a scalar or an array of shape ({t.size},) or ({t.size}, m) "
                             f"matching t, got shape {a.shape}")
        _finite(a, name)
    wide = any(a.ndim == 2 for a in arrays)
    arrays = [a[:, None] if (wide and a.ndim == 1) else a for a in arrays]
    try:
        arrays = np.broadcast_arrays(np.zeros(t.size if not wide else (t.size, 1)), *arrays)[1:]
    except ValueError:
        raise TorsoError("signals of shapes " + ", ".join(f"{n} {np.shape(v)}" for n, v in signals.items())
                         + " do not broadcast") from None
    return t, [np.array(a) for a in arrays]


def _finite(a, name):
    if not np.all(np.isfinite(a)):
        first = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise TorsoError(f"{name} contains NaN or inf (first at index {first})")


def _at_least(y, n, who):
    y = np.asarray(y, dtype=float)
    if y.ndim == 0 or y.shape[0] < n:
        raise TorsoError(f"{who}: needs at least {n} samples along axis 0, got shape {y.shape}")
    return y


def main(argv=None):
    """``python -m hn_pin.torso [DATA_DIR] [--offset X Z] [--cfc N]``: print the NBDL verification."""
    import argparse
    import os
    from pathlib import Path

    from .cases import load_case

    p = argparse.ArgumentParser(description=main.__doc__)
    p.add_argument("data", nargs="?", default=os.environ.get("HN_PIN_DATA"),
                   help="validation-data folder (default $HN_PIN_DATA)")
    p.add_argument("--offset", nargs=2, type=float, default=DEFAULT_OFFSET, metavar=("X", "Z"))
    p.add_argument("--cfc", type=int, default=DEFAULT_CFC)
    a = p.parse_args(argv)
    if not a.data:
        p.error("give the validation-data folder or set HN_PIN_DATA")
    case = load_case(Path(a.data) / "nbdl-15g-frontal")
    print(format_nbdl(verify_nbdl(case, *a.offset, cfc=a.cfc)))


if __name__ == "__main__":
    main()
