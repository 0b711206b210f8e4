"""Fit the joint spring laws to the cervical segment tests and rewrite the spring parameter files.

    python -m hn_pin.fit_springs --data DIR [--out DIR]

DIR (default $HN_PIN_DATA) holds cervical-flexibility/panjabi_2001.csv and nightingale_2007.csv. Writes
<out>/springs_fitted.toml and <out>/springs_uniform.toml (out defaults to the package's hn_pin/params/)
and refreshes the generated tables of <out>/README.md when that file has the markers.

Method (see params/README.md): each branch of the "exp" law is fitted separately by least squares on
rotation, residual = law rotation at the tested moment - tested rotation, over the loaded points
(|M| >= M_MIN) of the joint's level: Panjabi 2001 (+/-0.33, 0.67, 1 N.m) plus Nightingale 2007's average
curve where it tested that single segment (C4-C5, C6-C7). The zero-moment Panjabi points (neutral-zone
ends) are not fitted: a single-valued law through the origin cannot carry the loop's residual rotation.
theta_f / theta_e = the largest tested rotation of the branch. C7-T1 (no data) takes C6-C7's law.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import re
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import brentq, least_squares

from .io import write_text_atomic
from .names import JOINT_LEVEL, NECK_JOINTS
from .passive import PARAMS_DIR, SpringLaws, branch_rotation, load_springs

M_MIN = 0.1  # N.m; smaller |moments| are the zero-load (neutral-zone) points
NIGHTINGALE_LEVEL = {"C4-C5": "C45", "C6-C7": "C67"}  # single segments Nightingale 2007 tested
SUBSTITUTE = {"C7-T1": "C6-C7"}  # levels without data -> level whose law they take
POOLED = ("C2-C3", "C3-C4", "C4-C5", "C5-C6", "C6-C7")  # data pooled for the uniform (seed) curve
CITE = ("Panjabi M.M. et al. 2001, Spine 26:2692-2700; Nightingale R.W. et al. 2007, J Biomech 40:535-542; "
        "as digitized by the SAFER HBM validation catalogue")
PANJABI_SRC = "Panjabi et al. 2001 (Spine 26:2692)"
NIGHTINGALE_SRC = "Nightingale et al. 2007 (J Biomech 40:535) average curve"


# ---------------------------------------------------------------- data
def read_data(data_dir) -> list[dict]:
    """All test points of DIR/cervical-flexibility as dicts: set ('panjabi_2001' | 'nightingale_2007'),
    level (Panjabi's or Nightingale's name), curve ('average' for Panjabi), moment (N.m), rotation (rad)."""
    d = Path(data_dir) / "cervical-flexibility"
    rows = []
    with open(d / "panjabi_2001.csv", newline="") as f:
        for r in csv.DictReader(f):
            rows.append(dict(set="panjabi_2001", level=r["level"], curve="average",
                             moment=float(r["moment_Nm"]), rotation=float(r["rotation_rad"])))
    with open(d / "nightingale_2007.csv", newline="") as f:
        for r in csv.DictReader(f):
            rows.append(dict(set="nightingale_2007", level=r["level"], curve=r["curve"],
                             moment=float(r["moment_Nm"]), rotation=float(r["rotation_rad"])))
    return rows


def fit_points(rows, levels) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Loaded points (|M| >= M_MIN) of the given Panjabi levels plus Nightingale's average curve of those
    levels it tested as single segments: moments (N.m), rotations (rad), and the data tags used."""
    want = {("panjabi_2001", lv) for lv in levels} | {("nightingale_2007", NIGHTINGALE_LEVEL[lv])
                                                      for lv in levels if lv in NIGHTINGALE_LEVEL}
    tags = [f"{s}:{lv}" for s, lv in sorted(want, key=lambda w: (w[0] != "panjabi_2001", w[1]))]
    return (*fitted_points(rows, tags), tags)


# ---------------------------------------------------------------- fit
def fit_branch(m, u) -> tuple[float, float, float]:
    """Least-squares fit (on rotation) of one branch to moments m > 0 (N.m) at rotations u > 0 (rad).
    Returns a (N.m), b (1/rad), u_max (rad) = max(u). Deterministic multi-start over b."""
    u_max = float(np.max(u))
    m_top = float(m[np.argmax(u)])
    res = lambda p: branch_rotation(m, np.exp(p[0]), np.exp(p[1]), u_max) - u
    lo, hi = [-200.0, np.log(0.1)], [np.log(100.0), np.log(600.0 / u_max)]  # keep exp(b u_max) finite
    best = None
    for b0 in np.geomspace(2.0, 400.0, 12):
        a0 = m_top / np.expm1(b0 * u_max)
        x0 = np.clip([np.log(a0), np.log(b0)], lo, hi)
        sol = least_squares(res, x0, bounds=(lo, hi), xtol=1e-15, ftol=1e-15, gtol=1e-15)
        if best is None or sol.cost < best.cost - 1e-18:
            best = sol
    return float(np.exp(best.x[0])), float(np.exp(best.x[1])), u_max


def fit_law(m, theta) -> dict:
    """Both branches of the exp law, and the RMS rotation error (rad) over all points given."""
    flex, ext = m > 0, m < 0
    af, bf, thf = fit_branch(m[flex], theta[flex])
    ae, be, the = fit_branch(-m[ext], -theta[ext])
    law = dict(law="exp", af=af, bf=bf, theta_f=thf, ae=ae, be=be, theta_e=the, n_points=int(m.size))
    return law | dict(rms_error=_rms_of(law, m, theta))


# ---------------------------------------------------------------- the two-stage ("exp2") fit
M1 = 1.0  # N.m: end of Panjabi 2001's range (+/-1 N.m); the first stage ends there or before
MS_MIN = 0.2  # N.m: the first stage ends at a fitted moment in [MS_MIN, M1] where large-moment data exist
#: levels without large-moment data -> the Nightingale single segments whose relative stiffening (beta) they take
SHAPE_DONOR = {"C2-C3": ("C4-C5",), "C3-C4": ("C4-C5",), "C5-C6": ("C4-C5", "C6-C7")}
OC2_JOINTS = ("c1_c0", "c2_c1")  # C0-C1, C1-C2: in series, Nightingale's OC2 specimen

# ---------------------------------------------------------------- the end of range (law exp2's third stage)
#: N.m: the end of a level's physiological range is where its law carries this moment: the largest moment of
#: in-vitro flexibility protocols that keep a segment within its physiological range (Wheeldon et al. 2006,
#: J Biomech 39:375, loaded C2-T1 segments to 2 N.m; Panjabi's protocols stop at 1-1.5 N.m). Beyond it the
#: ligaments and facets take over and the segment stiffens toward its stop.
M_ROM = 2.0
#: (N.m, rad): beyond its end of range a level carries M_LIMIT, the order of the moments the ligamentous
#: cervical spine carries before it fails (failure moments of isolated segments and the O-C2 complex of some
#: 10-50 N.m: Nightingale et al. 2002, J Biomech 35:725; 2007, J Biomech 40:535), within DELTA_LIMIT more
#: rotation: 4 deg, about a third of a mid-cervical segment's representative range (White and Panjabi 1990:
#: 10-20 deg), so that under crash loads a segment ends within its anatomical range.
M_LIMIT, DELTA_LIMIT = 20.0, float(np.radians(4.0))
def rom_source(m_rom: float) -> str:
    """The source text of an end of range that starts at the law's rotation under m_rom (N.m)."""
    why = (f"{M_ROM:g} N.m, the largest moment of in-vitro flexibility protocols that keep a segment within its "
           "physiological range (Wheeldon et al. 2006, J Biomech 39:375; hn_pin.fit_springs.M_ROM)" if m_rom == M_ROM
           else f"{m_rom:.3g} N.m, the largest moment of the data this law was fitted to (beyond {M_ROM:g} N.m, the "
           "physiological end of range of hn_pin.fit_springs.M_ROM: the stage does not change the law where data "
           "constrain it)")
    return f"end of range: the rotation of this level's law at {why}"
BETA_ROM_SOURCE = (f"relative stiffening of the end-of-range stage: the level carries {M_LIMIT:g} N.m, the order of "
                   "the ligamentous cervical spine's failure moments (Nightingale et al. 2002, J Biomech 35:725; 2007, "
                   f"J Biomech 40:535), {np.degrees(DELTA_LIMIT):g} deg beyond its end of range "
                   "(hn_pin.fit_springs.M_LIMIT, DELTA_LIMIT); the second stage's beta where that alone does it")


def end_of_range(a, b, um, beta, m_rom=M_ROM, m_limit=M_LIMIT, delta=DELTA_LIMIT) -> tuple[float, float]:
    """(rom, beta_rom) of one exp2 branch (a N.m, b 1/rad, um rad, beta 1/N.m): the end-of-range stage
    starts at the rotation where the law carries m_rom (N.m) and stiffens at the rate (1/N.m) that puts
    m_limit (N.m) delta (rad) beyond it; where the second stage alone already does, at its own rate beta (the
    rate the law takes for any beta_rom <= beta: hn_pin.kernels.branch)."""
    rom = float(branch_rotation(m_rom, a, b, um, beta))
    past = lambda rate: float(branch_rotation(m_limit, a, b, um, beta, rom, rate)) - rom - delta  # noqa: E731
    if past(beta) <= 0:
        return rom, float(beta)
    return rom, float(brentq(past, beta, 1e6, xtol=1e-12, rtol=1e-12))


def with_end_of_range(law: dict, rows) -> dict:
    """An exp2 law dict with its end-of-range stage (rom_f, beta_rom_f, rom_e, beta_rom_e) added: it starts
    at the rotation of M_ROM, or where the law's own data end if they reach further (Nightingale's curves,
    to 3.5 N.m: its own level's, or OC2 for C0-C1 and C1-C2, fitted in series to it), so that the stage never
    changes the law where data constrain it. `rows`: the test points, as read_data gives them."""
    out = dict(law)
    tags = list(law["fit_data"]) + [t for t in law.get("shape_data", []) if t.endswith(":OC2")]
    m, _ = fitted_points(rows, tags)
    for k, sign in (("f", 1.0), ("e", -1.0)):
        m_rom = max(M_ROM, float(np.max(sign * m)))
        out["rom_" + k], out["beta_rom_" + k] = end_of_range(law["a" + k], law["b" + k], law["theta_" + k],
                                                            law["beta_" + k], m_rom)
        out["m_rom_" + k] = m_rom
    out["rms_error"] = _rms_of(out, *fitted_points(rows, law["fit_data"]))  # the fit's residual, stage included
    return out


def fitted_points(rows, tags) -> tuple[np.ndarray, np.ndarray]:
    """The loaded points (|M| >= M_MIN; moment N.m, rotation rad, flexion +) of the data series `tags`
    ("panjabi_2001:C6-C7", "nightingale_2007:C67", ...; Nightingale's average curves)."""
    pts = [r for r in rows if f"{r['set']}:{r['level']}" in tags and r["curve"] == "average" and abs(r["moment"]) >= M_MIN]
    return np.array([p["moment"] for p in pts]), np.array([p["rotation"] for p in pts])


def stage_end(a, b, ms=M1):
    """Rotation magnitude (rad) at which a first stage a (exp(b u) - 1) carries ms (N.m)."""
    return np.log1p(ms / a) / b


def law2_rotation(m, a, b, beta, ms=M1):
    """Rotation magnitude (rad) of an exp2 branch (a N.m, b 1/rad, beta 1/N.m; first stage ending at the
    moment ms, N.m) under moment magnitudes m (N.m)."""
    return branch_rotation(m, a, b, stage_end(a, b, ms), beta)


def beta_at(beta, ms, m=M1):
    """The relative stiffening (dk/dM) / k at moment m (N.m) of a second stage that starts at ms with
    relative stiffening beta (1/N.m): dk/dM is constant, k grows linearly with M."""
    return beta / (1.0 + beta * (m - ms))


def _starts(m, u):
    """Deterministic first-stage starting points (log a, log b) through the point nearest M1."""
    i = int(np.argmin(np.abs(m - M1)))
    out = []
    for b0 in np.geomspace(2.0, 400.0, 10):
        a0 = m[i] / np.expm1(min(b0 * u[i], 600.0))
        out.append((np.log(max(a0, 1e-80)), np.log(b0)))
    return out


_LO_A, _HI_A, _LO_B, _HI_B = -180.0, np.log(100.0), np.log(0.1), np.log(5000.0)
_LO_BETA, _HI_BETA = np.log(1e-3), np.log(50.0)


def fit_branch2(m, u, beta=None, ms=M1) -> tuple[float, float, float]:
    """Least-squares fit (on rotation) of one exp2 branch to moment magnitudes m (N.m) at rotations u (rad),
    its first stage ending at the moment ms (N.m). beta (1/N.m): given (then a, b alone are fitted: the
    first stage and, through C1, the second stage's starting stiffness) or None (fitted too).
    Returns a, b, beta."""
    free = beta is None
    best = None
    for la, lb in _starts(m, u):
        for lbeta in (np.log([0.2, 1.0, 5.0]) if free else [None]):
            x0 = [la, lb] + ([lbeta] if free else [])
            lo, hi = [_LO_A, _LO_B] + ([_LO_BETA] if free else []), [_HI_A, _HI_B] + ([_HI_BETA] if free else [])
            x0 = np.clip(x0, np.array(lo) + 1e-9, np.array(hi) - 1e-9)
            res = lambda x: law2_rotation(m, np.exp(x[0]), np.exp(x[1]), np.exp(x[2]) if free else beta, ms) - u
            sol = least_squares(res, x0, bounds=(lo, hi), xtol=1e-15, ftol=1e-15, gtol=1e-15)
            if best is None or sol.cost < best.cost - 1e-18:
                best = sol
    x = best.x
    return float(np.exp(x[0])), float(np.exp(x[1])), float(np.exp(x[2]) if free else beta)


def _law2(branches: dict, fit_data, data_level, n_points, rms, **extra) -> dict:
    """A law dict (as fit_all returns) from {'f': (a, b, beta, tested[, ms]), 'e': (...)} (ms: the moment
    ending the first stage, N.m, default M1)."""
    (af, bf, betaf, tf, msf), (ae, be, betae, te, mse) = ((tuple(branches[k]) + (M1,))[:5] for k in ("f", "e"))
    return dict(law="exp2", af=af, bf=bf, theta_f=float(stage_end(af, bf, msf)), beta_f=betaf, tested_f=tf, ms_f=msf,
                ae=ae, be=be, theta_e=float(stage_end(ae, be, mse)), beta_e=betae, tested_e=te, ms_e=mse,
                rms_error=rms, n_points=n_points, fit_data=fit_data, data_level=data_level, **extra)


def _rms_of(law: dict, m, th) -> float:
    """The fits' residual: RMS (rad) of the law's rotation at the tested moments m (N.m) minus the tested
    rotations th (rad). law: a law dict ("exp": no beta_f / beta_e, i.e. 0; "exp2", with or without its
    end-of-range stage)."""
    opt = {k: np.array([law[k]]) for k in ("beta_f", "beta_e", "rom_f", "rom_e", "beta_rom_f", "beta_rom_e") if k in law}
    s = SpringLaws(("j",), (law.get("law", "exp2"),), *(np.array([law[k]]) for k in ("af", "bf", "theta_f", "ae", "be", "theta_e")),
                   **opt)
    return float(np.sqrt(np.mean((s.rotation(m[:, None])[:, 0] - th) ** 2)))


def fit_level2(m, th, tags, data_level, betas=None, mss=None, **extra) -> dict:
    """exp2 law of one level: both branches fitted to (m, th) (N.m, rad; flexion +), beta fitted (betas
    None) or given {'f': beta_f, 'e': beta_e}, first stages ending at mss {'f': N.m, 'e': N.m} (default M1)."""
    br = {}
    for key, sign in (("f", 1), ("e", -1)):
        sel = sign * m > 0
        ms = M1 if mss is None else mss[key]
        a, b, beta = fit_branch2(sign * m[sel], sign * th[sel], None if betas is None else betas[key], ms)
        br[key] = (a, b, beta, float(np.max(sign * th[sel])), ms)
    law = _law2(br, tags, data_level, int(m.size), 0.0, **extra)
    law["rms_error"] = _rms_of(law, m, th)
    return law


def _curve_points(rows, level, sign):
    """Nightingale 2007 average curve of `level` (OC2, C45, C67), one mode (sign +1 flexion, -1 extension):
    moment and rotation magnitudes (N.m, rad) of its loaded points, by moment."""
    pts = sorted((sign * r["moment"], sign * r["rotation"]) for r in rows if r["set"] == "nightingale_2007"
                 and r["level"] == level and r["curve"] == "average" and sign * r["moment"] >= M_MIN)
    return np.array(pts).T


def fit_series(own, curve) -> tuple[list, float]:
    """One mode of n joints in series (n = 1: a single segment) against a large-moment test curve.

    own: per joint, its own points (moment and rotation magnitudes, N.m and rad), fitted absolutely;
    curve: (moments, rotations) of the test of the whole series (Nightingale 2007 average). Beyond the
    curve's point nearest M1 (M_ref) its increments are fitted: series(M) - series(M_ref) against
    tested(M) - tested(M_ref), so the joints' own data set their level at 1 N.m and the curve the
    shape beyond. One beta for all joints (they stiffen in the same proportion in the second stage); each
    joint's first stage ends at its own fitted moment ms in [MS_MIN, M1] (the second stage then covers
    the rest of Panjabi's range too, so its shape rests on data from ms on). Least squares on rotation,
    equally weighted points, deterministic multi-start. Returns [(a, b, ms)] per joint, beta."""
    mn, tn = curve
    r = int(np.argmin(np.abs(mn - M1)))
    beyond = mn > mn[r]
    n = len(own)

    def res(x):
        out, series = [], 0.0
        beta = np.exp(x[-1])
        for i, (m, u) in enumerate(own):
            a, b, ms = np.exp(x[3 * i:3 * i + 3])
            out.append(law2_rotation(m, a, b, beta, ms) - u)
            series = series + law2_rotation(mn, a, b, beta, ms)
        out.append((series[beyond] - series[r]) - (tn[beyond] - tn[r]))
        return np.concatenate(out)

    first = [fit_branch2(m, u, beta=1.0) for m, u in own]
    lo = [_LO_A, _LO_B, np.log(MS_MIN)] * n + [_LO_BETA]
    hi = [_HI_A, _HI_B, np.log(M1)] * n + [_HI_BETA]
    best = None
    for lbeta in np.log([0.1, 0.3, 1.0, 3.0]):
        for ms0 in (0.35, 0.7, 1.0):
            x0 = [v for a, b, _ in first for v in (np.log(a), np.log(b), np.log(ms0))] + [lbeta]
            sol = least_squares(res, np.clip(x0, np.array(lo) + 1e-9, np.array(hi) - 1e-9), bounds=(lo, hi),
                                xtol=1e-15, ftol=1e-15, gtol=1e-15)
            if best is None or sol.cost < best.cost - 1e-18:
                best = sol
    x = np.exp(best.x)
    return [tuple(float(v) for v in x[3 * i:3 * i + 3]) for i in range(n)], float(x[-1])


def fit_group(rows, joints, curve_level) -> dict:
    """exp2 laws of `joints` (in series: C0-C1 + C1-C2 against OC2; or one joint against its own single-
    segment curve, C45 or C67), both modes, by `fit_series`. A joint's own points: its Panjabi 2001 level,
    plus, for a single segment, the curve's points up to M_ref. Returns {joint: law dict}; rms_error is
    over all of the joint's own-level points (fit_data), the curve's points beyond M_ref included."""
    data = {j: fit_points(rows, [JOINT_LEVEL[j]]) for j in joints}
    single = len(joints) == 1
    br = {j: {} for j in joints}
    for key, sign in (("f", 1), ("e", -1)):
        mn, tn = _curve_points(rows, curve_level, sign)
        r = int(np.argmin(np.abs(mn - M1)))
        own = []
        for j in joints:
            m, th, _ = data[j]
            sel = (sign * m > 0) & (sign * m <= mn[r] + 1e-12) if single else sign * m > 0
            pts = [(sign * m[sel], sign * th[sel])]
            if single:  # the panjabi points only: the curve's own points are in curve
                pan = [p for p in rows if p["set"] == "panjabi_2001" and p["level"] == JOINT_LEVEL[j]
                       and sign * p["moment"] >= M_MIN]
                pts = [(np.array([sign * p["moment"] for p in pan] + list(mn[:r + 1])),
                        np.array([sign * p["rotation"] for p in pan] + list(tn[:r + 1])))]
            own += pts
        abm, beta = fit_series(own, (mn, tn))
        for (a, b, ms), j, (m, u) in zip(abm, joints, own):
            tested = float(np.max(tn)) if single else float(np.max(u))
            br[j][key] = (a, b, beta, tested, ms)
    out = {}
    for j in joints:
        m, th, tags = data[j]
        extra = {} if single else dict(shape_data=[f"nightingale_2007:{curve_level}"],
                                       shape_note=f"beta shared by {' and '.join(JOINT_LEVEL[k] for k in joints)}, "
                                       f"fitted to the increments of Nightingale 2007's {curve_level} curve beyond 1 N.m")
        law = _law2(br[j], tags, JOINT_LEVEL[j], int(m.size), 0.0, **extra)
        law["rms_error"] = _rms_of(law, m, th)
        out[j] = law
    return out


def fit_all(rows) -> tuple[dict, dict]:
    """Per-joint exp2 fits {joint: law dict} and the uniform (pooled C2-C7) exp fit, each with its data tags.

    C4-C5, C6-C7: Panjabi 2001 + Nightingale 2007 average, all three parameters per branch fitted.
    C0-C1, C1-C2: `fit_group` against OC2. C2-C3, C3-C4, C5-C6: first stage fitted to Panjabi 2001, beta taken from the
    SHAPE_DONOR level(s) (mean). C7-T1: C6-C7's law."""
    fitted = {}
    by_level = {}
    for lv, nl in NIGHTINGALE_LEVEL.items():
        joint = next(j for j in NECK_JOINTS if JOINT_LEVEL[j] == lv)
        by_level[lv] = fit_group(rows, [joint], nl)[joint]
    fitted.update(fit_group(rows, list(OC2_JOINTS), "OC2"))
    for lv, donors in SHAPE_DONOR.items():
        m, th, tags = fit_points(rows, [lv])
        mss = {k: float(np.mean([by_level[d][f"ms_{k}"] for d in donors])) for k in ("f", "e")}
        betas = {k: float(np.mean([beta_at(by_level[d][f"beta_{k}"], by_level[d][f"ms_{k}"], mss[k]) for d in donors]))
                 for k in ("f", "e")}
        by_level[lv] = fit_level2(m, th, tags, lv, betas, mss, shape_data=[f"nightingale_2007:{NIGHTINGALE_LEVEL[d]}" for d in donors],
                                  shape_note=f"second stage from the moment ms and with the relative stiffening beta of {' and '.join(donors)} "
                                  f"({'mean; ' if len(donors) > 1 else ''}nearest level(s) Nightingale 2007 tested), not fitted")
    for name in NECK_JOINTS:
        level = JOINT_LEVEL[name]
        if name in fitted:
            continue
        src = SUBSTITUTE.get(level, level)
        fitted[name] = dict(by_level[src])
    fitted = {name: with_end_of_range(fitted[name], rows) for name in NECK_JOINTS}  # joint order, as the files list them
    m, th, tags = fit_points(rows, POOLED)
    uniform = dict(fit_law(m, th), fit_data=tags, data_level="C2-C7 pooled", law="exp")
    return fitted, uniform


def oc2_comparison(springs: SpringLaws, rows) -> dict:
    """Series C0-C1 + C1-C2 of `springs` against Nightingale 2007's OC2 (C0-C2) average curve, per mode:
    moments (N.m), tested and series rotations (rad), rms and max |error| (rad)."""
    i0, i1 = springs.joint_names.index("c1_c0"), springs.joint_names.index("c2_c1")
    out = {}
    for mode, sign in (("flex", 1), ("ext", -1)):
        pts = [r for r in rows if r["set"] == "nightingale_2007" and r["level"] == "OC2"
               and r["curve"] == "average" and sign * r["moment"] >= M_MIN]
        m = np.array([p["moment"] for p in pts])
        th = np.array([p["rotation"] for p in pts])
        rot = springs.rotation(np.repeat(m[:, None], len(springs.joint_names), axis=1))
        series = rot[:, i0] + rot[:, i1]
        err = series - th
        out[mode] = dict(moment=m, tested=th, series=series, rms=float(np.sqrt(np.mean(err**2))),
                         max_abs=float(np.max(np.abs(err))))
    return out


# ---------------------------------------------------------------- files
def _q(value, unit, source) -> str:
    return f"{{ value = {value!r}, unit = {json.dumps(unit)}, source = {json.dumps(source)} }}"


def _data_text(tags) -> str:
    parts = []
    for t in tags:
        s, lv = t.split(":")
        parts.append(f"{PANJABI_SRC} {lv}" if s == "panjabi_2001" else f"{NIGHTINGALE_SRC} {lv}")
    return " + ".join(parts)


def _shape_text(p) -> str:
    if "shape_data" not in p:
        return ""
    return f"; {p['shape_note']}"


def spring_toml(laws: dict, title: str, method: str, note: str = "") -> str:
    """TOML text of a spring file with one [joints.<name>] section per joint; laws: {joint: law dict}
    (law "exp" or "exp2")."""
    lines = [f"# {title}", "# GENERATED by `python -m hn_pin.fit_springs` - do not edit by hand; refit instead.",
             f"# Data: {CITE}.", f"# Method: {method}", ""]
    for name in NECK_JOINTS:
        p = laws[name]
        level = JOINT_LEVEL[name]
        law = p.get("law", "exp")
        data = _data_text(p["fit_data"])
        fit = note + f"fitted by least squares on rotation (hn_pin.fit_springs) to {data}, loaded points |M| >= {M_MIN} N.m"
        if law == "exp2" and "shape_data" in p and p["shape_data"] != ["nightingale_2007:OC2"]:
            fit = note + f"fitted by least squares on rotation (hn_pin.fit_springs) to {data}, loaded points |M| >= {M_MIN} N.m, with the second stage's start and beta given"
        elif law == "exp2" and "shape_data" in p:
            fit += f", together with {'C1-C2' if level == 'C0-C1' else 'C0-C1'} against the increments of {NIGHTINGALE_SRC} OC2 beyond 1 N.m"
        elif law == "exp2":
            fit += " (beyond the curve's point nearest 1 N.m: its increments)"
        if p["data_level"] != level and p["data_level"] in JOINT_LEVEL.values():
            fit = f"no {level} data: {p['data_level']}'s law substituted; " + fit
        lines += [f"[joints.{name}]", f"level = {json.dumps(level)}", f"law = {json.dumps(law)}",
                  f"data_level = {json.dumps(p['data_level'])}",
                  "fit_data = [" + ", ".join(json.dumps(t) for t in p["fit_data"]) + "]"]
        if "shape_data" in p:
            lines.append("shape_data = [" + ", ".join(json.dumps(t) for t in p["shape_data"]) + "]")
        lines.append(f"n_points = {p['n_points']}")
        for key, unit, what in (("af", "N.m", "flexion scale"), ("bf", "1/rad", "flexion exponent"),
                                ("ae", "N.m", "extension scale"), ("be", "1/rad", "extension exponent")):
            lines.append(f"{key} = {_q(p[key], unit, f'{what}, {fit}')}")
        if law == "exp2":
            for k, mode in (("f", "flexion"), ("e", "extension")):
                ms = p.get("ms_" + k, M1)
                donor = "shape_data" in p and "not fitted" in p.get("shape_note", "")
                where = (f"{M1} N.m (end of Panjabi 2001 range)" if ms == M1 else
                         f"{ms:.3f} N.m (the shape donor's, see beta_{k})" if donor else
                         f"{ms:.3f} N.m (fitted within Panjabi 2001 range, {MS_MIN} to {M1} N.m)")
                lines.append(f"theta_{k} = {_q(p['theta_' + k], 'rad', f'end of the first stage: the {mode} rotation at {where} of the fitted law')}")
            for k, mode in (("f", "flexion"), ("e", "extension")):
                src = (f"relative stiffening of the second stage in {mode} (dk/dM / k at theta_{k}), " +
                       (p["shape_note"] if "shape_data" in p and "not fitted" in p["shape_note"]
                        else fit + _shape_text(p)))
                lines.append(f"beta_{k} = {_q(p['beta_' + k], '1/N.m', src)}")
            for k, mode in (("f", "flexion"), ("e", "extension")):
                lines.append(f"tested_{k} = {_q(p['tested_' + k], 'rad', f'largest tested {mode} rotation (magnitude) of the data of this level ({data}); beyond it the law is extrapolated')}")
            for k, mode in (("f", "flexion"), ("e", "extension")):
                if "rom_" + k in p:
                    src = f"{mode} {rom_source(p['m_rom_' + k])}"
                    lines.append(f"rom_{k} = {_q(p['rom_' + k], 'rad', src)}")
                    lines.append(f"beta_rom_{k} = {_q(p['beta_rom_' + k], '1/N.m', f'{mode} {BETA_ROM_SOURCE}')}")
        else:
            lines.append(f"theta_f = {_q(p['theta_f'], 'rad', f'largest tested flexion rotation of the fitted points ({data}); linear beyond')}")
            lines.append(f"theta_e = {_q(p['theta_e'], 'rad', f'largest tested extension rotation (magnitude) of the fitted points ({data}); linear beyond')}")
        n = p["n_points"]
        lines.append(f"rms_error = {_q(p['rms_error'], 'rad', f'RMS of (law rotation at tested moment - tested rotation) over the {n} fitted points, both branches')}")
        lines.append("")
    return "\n".join(lines)


def _k1(p, k):
    a, b, th = p["a" + k], p["b" + k], p["theta_" + k]
    return a * b * np.exp(b * th)


def fit_table(laws: dict) -> str:
    """Markdown table of the fitted laws (one row per joint)."""
    head = ("| joint | level | law | data | af (N.m) | bf (1/rad) | ae (N.m) | be (1/rad) | θf (rad) | θe (rad) "
            "| kf (N.m/rad) | ke (N.m/rad) | βf (1/N.m) | βe (1/N.m) | RMS error (rad) | n |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = [head]
    for name, p in laws.items():
        data = ", ".join(t.replace("panjabi_2001:", "P ").replace("nightingale_2007:", "N ") for t in p["fit_data"])
        if "shape_data" in p:
            data += "; shape " + ", ".join(t.replace("nightingale_2007:", "N ") for t in p["shape_data"])
        if p["data_level"] != JOINT_LEVEL.get(name, p["data_level"]):
            data = f"{data} (substituted)" if p["data_level"] in JOINT_LEVEL.values() else data
        bf, be = (f"{p['beta_f']:.3g}", f"{p['beta_e']:.3g}") if p.get("law") == "exp2" else ("0 (linear)", "0 (linear)")
        rows.append(f"| {name} | {JOINT_LEVEL.get(name, '')} | {p.get('law', 'exp')} | {data} | {p['af']:.4g} | {p['bf']:.4g} "
                    f"| {p['ae']:.4g} | {p['be']:.4g} | {p['theta_f']:.4f} | {p['theta_e']:.4f} "
                    f"| {_k1(p, 'f'):.1f} | {_k1(p, 'e'):.1f} | {bf} | {be} | {p['rms_error']:.4f} | {p['n_points']} |")
    return "\n".join(rows)


def oc2_table(comps: dict) -> str:
    """Markdown table of the OC2 comparisons {spring-file label: oc2_comparison(...)}."""
    rows = ["| springs | mode | M (N.m) | tested (rad) | C0-C1 + C1-C2 (rad) | RMS (rad) | max abs (rad) |",
            "|---|---|---|---|---|---|---|"]
    for label, comp in comps.items():
        for mode, c in comp.items():
            f = lambda a: " ".join(f"{x:.3f}" for x in a)
            rows.append(f"| {label} | {mode} | {f(c['moment'])} | {f(c['tested'])} | {f(c['series'])} "
                        f"| {c['rms']:.3f} | {c['max_abs']:.3f} |")
    return "\n".join(rows)


def extrapolation_check(rows, fitted=None) -> str:
    """Markdown table: the extrapolation rule of the levels without large-moment data, tried where the
    answer is known. C4-C5 and C6-C7 built the Panjabi-only way (fitted to Panjabi 2001 alone, to 1 N.m)
    with the other Nightingale level's second-stage start ms and beta (leave-one-out), and as the old
    linear continuation beyond 1 N.m (beta = 0), against the level's own Nightingale 2007 average curve
    (to 3.5 N.m)."""
    if fitted is None:
        fitted = fit_all(rows)[0]
    by_level = {p["data_level"]: p for p in fitted.values()}
    out = ["| level | mode | beta from | RMS vs Nightingale (rad) | error at the largest moment (rad) "
           "| linear continuation (beta 0): RMS, error at the largest moment (rad) |", "|---|---|---|---|---|---|"]
    other = {"C4-C5": "C6-C7", "C6-C7": "C4-C5"}
    for lv, nl in NIGHTINGALE_LEVEL.items():
        m, th, _ = fit_points([r for r in rows if r["set"] == "panjabi_2001"], [lv])
        for key, sign, mode in (("f", 1, "flex"), ("e", -1, "ext")):
            sel = sign * m > 0
            mn, tn = _curve_points(rows, nl, sign)
            cells = []
            d = by_level[other[lv]]
            for beta, ms in ((d[f"beta_{key}"], d[f"ms_{key}"]), (0.0, M1)):
                a, b, _ = fit_branch2(sign * m[sel], sign * th[sel], beta, ms)
                err = law2_rotation(mn, a, b, beta, ms) - tn
                cells.append((np.sqrt(np.mean(err**2)), err[-1], mn[-1]))
            (r1, e1, m1), (r0, e0, _) = cells
            out.append(f"| {lv} | {mode} | {other[lv]} (ms {d[f'ms_{key}']:.2f} N.m, beta {d[f'beta_{key}']:.3g} 1/N.m) | {r1:.4f} "
                       f"| {e1:+.4f} at {sign * m1:+.2f} N.m | {r0:.4f}, {e0:+.4f} |")
    return "\n".join(out)


def range_table(springs: SpringLaws, rows) -> str:
    """Markdown table: per joint and mode, the stiffness (N.m/rad) at 1 and 3 N.m and the rotation (deg) at
    1, 2, 3 N.m of the laws in `springs`, against the level's own tests (Panjabi 2001 at its +-1 N.m point,
    Nightingale 2007's average curve interpolated where it tested the single segment)."""
    out = ["| joint | level | mode | k at 1 N.m | k at 3 N.m | θ at 1 N.m: law / test | θ at 2 N.m: law / test "
           "| θ at 3 N.m: law / test |", "|---|---|---|---|---|---|---|---|"]
    n = len(springs.joint_names)
    inv = {v: k for k, v in NIGHTINGALE_LEVEL.items()}
    for j, name in enumerate(springs.joint_names):
        level = JOINT_LEVEL[name]
        for mode, sign in (("flex", 1), ("ext", -1)):
            th = {M: springs.rotation(np.full(n, sign * M))[j] for M in (1.0, 2.0, 3.0)}
            k = {M: springs.stiffness(np.full(n, th[M]))[j] for M in (1.0, 3.0)}
            test = {}
            pan = [r for r in rows if r["set"] == "panjabi_2001" and r["level"] == level and sign * r["moment"] > 0.9]
            if pan:
                test[1.0] = pan[0]["rotation"]
            if level in NIGHTINGALE_LEVEL:
                mn, tn = _curve_points(rows, NIGHTINGALE_LEVEL[level], sign)
                test.update({M: sign * float(np.interp(M, mn, tn)) for M in (2.0, 3.0)})
                test[1.0] = f"{np.degrees(test[1.0]):.1f} (P), {np.degrees(sign * np.interp(1.0, mn, tn)):.1f} (N)"
            cell = lambda M: (f"{np.degrees(th[M]):.1f} / " + (test[M] if isinstance(test.get(M), str) else
                              f"{np.degrees(test[M]):.1f}" if M in test else "—"))
            out.append(f"| {name} | {level} | {mode} | {k[1.0]:.0f} | {k[3.0]:.0f} | {cell(1.0)} | {cell(2.0)} | {cell(3.0)} |")
    return "\n".join(out)


def _replace_block(text: str, tag: str, body: str) -> str:
    pat = re.compile(rf"(<!-- {tag}:begin -->\n).*?(<!-- {tag}:end -->)", re.S)
    return pat.sub(lambda mo: mo.group(1) + body + "\n" + mo.group(2), text)


METHOD_FITTED = ("law exp2 (two stages, the second keeps stiffening beyond 1 N.m, and an end-of-range stage beyond the "
                 f"rotation at {M_ROM:g} N.m); flexion and extension "
                 "branches separately. C4-C5, C6-C7: Panjabi 2001 + Nightingale 2007 (its increments beyond 1 N.m). "
                 "C0-C1, C1-C2: each its own Panjabi 2001 level, one shared stiffening beta to the increments of "
                 "Nightingale 2007 OC2 beyond 1 N.m. C2-C3, C3-C4, C5-C6: Panjabi 2001, beta of the nearest "
                 "Nightingale single segment(s) (extrapolation, not fitted). C7-T1 takes C6-C7's law (no data).")
METHOD_UNIFORM = ("the seed's choice, one curve for every joint (its Fig. 9 curve is not tabulated), "
                  "fitted to the pooled C2-C3...C6-C7 points.")

UNIFORM_NOTE = ("one curve for every joint (seed ch. 3; its Fig. 9 curve is not tabulated, so it is refitted here) "
                "applied to this joint whatever its level; ")


def write_all(data_dir, out_dir=PARAMS_DIR) -> dict:
    """Fit and write springs_fitted.toml and springs_uniform.toml into out_dir; refresh out_dir/README.md
    tables if the file exists. Returns {'fitted': ..., 'uniform': ..., 'oc2': ...}."""
    rows = read_data(data_dir)
    fitted, uniform = fit_all(rows)
    out_dir = Path(out_dir)
    write_text_atomic(out_dir / "springs_fitted.toml", spring_toml(
        fitted, "Joint spring laws fitted per spinal level (law 'exp2', see README.md).", METHOD_FITTED))
    write_text_atomic(out_dir / "springs_uniform.toml", spring_toml(
        {n: uniform for n in NECK_JOINTS}, "One spring law for every joint (law 'exp', see README.md).",
        METHOD_UNIFORM, note=UNIFORM_NOTE))
    oc2 = {f: oc2_comparison(load_springs(out_dir / f), rows) for f in ("springs_fitted.toml", "springs_uniform.toml")}
    readme = out_dir / "README.md"
    if readme.exists():
        text = _replace_block(readme.read_text(), "fit-table", fit_table(fitted | {"uniform (all)": uniform}))
        text = _replace_block(text, "oc2-table", oc2_table(oc2))
        text = _replace_block(text, "extrapolation-table", extrapolation_check(rows, fitted))
        write_text_atomic(readme, _replace_block(text, "range-table",
                                                 range_table(load_springs(out_dir / "springs_fitted.toml"), rows)))
    return dict(fitted=fitted, uniform=uniform, oc2=oc2)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hn_pin.fit_springs", description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=os.environ.get("HN_PIN_DATA"),
                    help="validation-data directory holding cervical-flexibility/ (default: $HN_PIN_DATA)")
    ap.add_argument("--out", default=str(PARAMS_DIR), help="where to write the spring files (default: %(default)s)")
    args = ap.parse_args(argv)
    if not args.data:
        ap.error("no data directory: pass --data DIR or set HN_PIN_DATA")
    if not (Path(args.data) / "cervical-flexibility").is_dir():
        ap.error(f"{args.data}: no cervical-flexibility/ folder")
    if not Path(args.out).is_dir():
        ap.error(f"--out {args.out}: no such folder (expected the folder to write springs_fitted.toml and "
                 "springs_uniform.toml into)")
    res = write_all(args.data, args.out)
    print(fit_table(res["fitted"] | {"uniform (all)": res["uniform"]}))
    print()
    print(oc2_table(res["oc2"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
