"""How large could translational (shear and axial) compliance between the vertebrae be? (issue 11, item 6)

    python -m validation.translation [--data DIR] [--out validation/TRANSLATION.md]

The rigid rotational model (hn-pin's default) is run through :mod:`hn_pin.runner` on NBDL 15 g frontal
(volunteer set) and Stemper 2004 rear impact 2.6 m/s (cadaver set), exactly as pipelines.frontal and
pipelines.cadaver run them. For every intervertebral joint the force the upper body exerts on the lower one
(hn-pin's neck-load convention: Fz > 0 tension, Fx > 0 the upper body drives the lower one anteriorly) is
taken from the Newton-Euler wrenches of :mod:`hn_pin.channels` (``_section_wrenches``, the same computation
as the neck-load channels, equal to Pinocchio's RNEA at every joint) and expressed in the *joint frame of the lower body*: the frame
fixed to the lower body at the joint centre whose axes are the upper body's at q = 0 (the disc frame; x
shear, z axial).

A translational spring of stiffness k in that frame would let the upper body move, quasi-statically, by
``d = F / k`` relative to the lower one (the upper body is pulled along the force it transmits: tension
lengthens the joint). Carried to the head through the rigid chain above the joint (a pure translation, no
change of any rotation), joint k's deflection moves every head-fixed point (head CG, OC, the NBDL head
point) by ``R_k(t) d_k(t)``, R_k the rotation of that joint frame (T1 frame for the relative channels,
ground for the ground channels). The displacement channels are from t = 0, so the shift is
``s(t) - s(0)``. This is the first-order change: the forces are the rigid model's, and the rotations do not
respond to the changed geometry.

Is quasi-static valid? Each translational mode (joint k with the rest locked) has the mass of all bodies
above it, natural frequency ``f_n = sqrt(k / m) / 2 pi``, compared with the frequency below which 95 % of
the joint force's (detrended) energy lies; and an undamped single-degree-of-freedom oscillator driven by
the joint's force history gives its dynamic amplification (peak dynamic / peak static deflection; no
damping, so an upper bound).

Stiffnesses (N/m, two sets, :data:`STIFFNESS`): "nominal" and "soft" (a lower bound: how large could it
be). The sources are in :data:`SOURCES`. Both sets use one value for all levels: the shear data are of
C6-C7 (and pooled C2-T1) segments; no segment shear or axial tests of C0-C1 and C1-C2 were found, so they
take the subaxial values (assumption).

The perturbed head paths are re-scored with :func:`hn_pin.runner.score` (the pipeline's own ISO/TS 18571
rating); the shift is compared with the rigid model's residual against the data (|peak model - peak
test| of the scored channel). Part B of the brief (a translational model option) is worth building if the
effect moves a scored channel's rating by more than 0.02 or the head point by more than 10 % of the
residual: :func:`verdict` applies that rule.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy import linalg, signal

from hn_pin import channels as chn
from hn_pin import runner
from hn_pin.cases import load_case
from hn_pin.io import DataError, data_root
from hn_pin.model import HeadNeck, load_model
from hn_pin.names import LEVELS
from hn_pin.params import FILE_KEYS, ParamError, absolute_files, load_toml
from hn_pin.passive import PARAMS_DIR, load_passive
from hn_pin.planar import rotate_y
from hn_pin.translation import Translation

__all__ = ["CASES", "NOMINAL_SET", "SOURCES", "STIFFNESS", "analyse", "chain_modes", "deflections", "frequencies",
           "complete_set", "head_shift", "joint_frames", "joint_loads", "loads_at", "main", "part_b",
           "rescore", "verdict", "write_report"]

#: (case id, runner kind, the responses the shift can change) of the two cases.
CASES = (("nbdl-15g-frontal", "frontal", ("head_t1_x", "head_t1_z")),
         ("stemper-2004-rear-2.6", "cadaver", ("head_t1_retraction",)))


#: Where each value comes from (the report prints these).
SOURCES = {
    "shear_nominal": "C6-C7 functional spinal units in pure anterior/posterior shear, 39 specimens at 1, 10 and "
                     "100 mm/s (the 'Noninjurious C6C7 Shear Data' set, github.com/luidias/ShearND_C67, Test "
                     "Info.csv, read for this report): the phase II (beyond the breakpoint, ~0.1-0.4 mm anterior, "
                     "~0.2-2 mm posterior) stiffness at 100 mm/s lies between about 180 and 360 N/mm anterior and "
                     "130 and 270 N/mm posterior; 250 and 180 N/mm taken (about the middle of those spreads). "
                     "The peak loads of those tests (~200-340 N at 1-2.5 mm) cover the forces computed here.",
    "shear_soft": "the same data's phase I (toe region) stiffness at 100 mm/s, most specimens 30-160 N/mm, and "
                  "Moroney S.P. et al. (1988) J Biomech 21:769-779, C2-T1 motion segments loaded to only 39 N "
                  "in shear, shear stiffness of the order of 50-60 N/mm (as recalled, unverified): 50 N/mm taken "
                  "as the soft bound, both directions.",
    "compression": "Moroney et al. (1988): compression stiffness of intact cervical motion segments similar to "
                   "thoracic and lumbar ones (abstract, verified), about 1300 N/mm (as recalled, unverified); "
                   "soft bound 500 N/mm (near the low end of the 0.44-2.42 kN/mm of disc axial stiffness "
                   "collected by the review table at pmc.ncbi.nlm.nih.gov/articles/PMC4844119, mostly lumbar "
                   "data).",
    "tension": "no per-segment tensile stiffness was confirmed. Yoganandan N. et al. (1996) Med Eng Phys "
               "18:289-294 give the failure loads in tension (disc units 569 +- 54 N, skull-T3 1555 +- 459 N; "
               "abstract, verified) but their stiffness was not found; tension is taken softer than "
               "compression, 250 N/mm nominal and 100 N/mm soft (assumptions, unverified).",
    "levels": "one value for all eight joints: the shear data are of C6-C7 and pooled C2-T1 segments; no "
              "segment tests of C0-C1 or C1-C2 in shear or axially were found (assumption).",
}

#: The parameter file whose [translation] section holds the nominal laws (one source: Part B runs it).
NOMINAL_SET = PARAMS_DIR / "volunteer_translational.toml"

#: The two stiffness sets (N/m), the same at every level (hn_pin.translation.Translation; the damping is
#: not used here: quasi-static).
STIFFNESS = {
    "nominal": load_passive(NOMINAL_SET).translation,
    "soft": Translation(anterior=50e3, posterior=50e3, tension=100e3, compression=500e3, source="soft bound"),
}


def _model_for(setup, hn: HeadNeck) -> HeadNeck:
    """The model the runner simulated the setup on ([case] gravity = false: its own model, gravity off)."""
    if setup.gravity:
        return hn
    hn = load_model(hn.urdf)
    hn.model.gravity.linear = np.zeros(3)
    return hn


def joint_loads(setup, run, hn: HeadNeck) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At every output sample of the run, each joint's force and its frame's pitch.

    Returns (F, rel, ground): F (n, 8, 2) the force (N) the upper body exerts on the lower one at the joint
    centre, components (x shear, z axial) in the lower body's joint frame (hn_pin.channels' Newton-Euler
    wrenches, equal to Pinocchio's RNEA, turned from the upper body's axes by the joint angle); rel, ground (n, 8)
    the pitch (rad, flexion +) of that joint frame relative to T1 and in the ground. Joints torso to head
    (hn_pin.names.LEVELS order).
    """
    hn = _model_for(setup, hn)
    t = np.asarray(run.t, float)
    qn, vn = np.asarray(run.traj.q, float), np.asarray(run.traj.v, float)
    an = getattr(run.traj, "a", None)
    if an is None or np.shape(an) != qn.shape:
        raise ValueError("joint_loads needs the integrator's accelerations (Trajectory.a)")
    base = setup.base
    qb, vb, ab = base.sample(np.clip(t, base.t0, base.t_end))
    rel, ground = joint_frames(hn, qb, qn)
    return loads_at(hn, qb, vb, ab, qn, vn, np.asarray(an, float)), rel, ground


def loads_at(hn: HeadNeck, qb, vb, ab, qn, vn, an) -> np.ndarray:
    """(n, 8, 2) each joint's force (N) the upper body exerts on the lower one, (x shear, z axial) in the
    lower body's joint frame, at the states given (base qb, vb, ab (n, 3); neck qn, vn, an (n, 8)):
    hn_pin.channels' Newton-Euler wrenches give the lower body's force on the upper one in the upper body's
    axes; negated and turned by the joint angle."""
    f = chn._section_wrenches(hn, qb, vb, ab, qn, vn, an)  # (8, n, 3): lower on upper, upper body's axes
    fx, fz = rotate_y(np.asarray(qn, float).T, -f[:, :, 0], -f[:, :, 1])
    return np.stack([fx.T, fz.T], axis=-1)


def joint_frames(hn: HeadNeck, qb: np.ndarray, qn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rel, ground) (n, 8): the pitch (rad, flexion +) of each joint's lower-body joint frame relative to
    T1 and in the ground, at base coordinates qb (n, 3) and neck angles qn (n, 8) (the chain's geometry as
    Pinocchio's model holds it, hn_pin.channels._Planar)."""
    z = np.zeros_like(qn)
    kin = chn._planar(hn).kinematics(qb, np.zeros_like(qb), None, qn, z)
    ground = np.stack([kin["phi"][k] - qn[:, k] for k in range(qn.shape[1])], axis=1)
    return ground - qb[:, 2:3], ground


def deflections(F: np.ndarray, k: Translation) -> np.ndarray:
    """(n, 8, 2) quasi-static deflections (m) of each joint, x shear and z axial, in its lower body's joint
    frame, from the forces F of :func:`joint_loads`."""
    dx, dz = k.deflection(F[..., 0], F[..., 1])
    return np.stack([dx, dz], axis=-1)


def head_shift(d: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(n, 2) first-order shift (x, z) (m) of every head-fixed point from the joints' deflections d (n, 8, 2)
    in frames pitched by ``angle`` (n, 8) (rad, relative to the frame the shift is wanted in), as a
    displacement from t = 0: sum_k R(angle_k) d_k, minus its value at the first sample."""
    sx, sz = rotate_y(angle, d[..., 0], d[..., 1])
    s = np.stack([sx.sum(1), sz.sum(1)], axis=1)
    return s - s[0]


def rescore(setup, run, hn: HeadNeck, shift_t1: np.ndarray, shift_ground: np.ndarray) -> dict:
    """scores.json content of the run with every head-fixed point's path shifted (hn_pin.runner.score: the
    pipeline's rating). shift_t1 / shift_ground (n, 2): x, z in the T1 frame / the ground (m)."""
    c = dict(run.channels)
    C = chn.C
    for pt in ("head", "oc"):
        for j, ax in enumerate("xz"):
            c[C[f"{pt}_t1_{ax}"]] = c[C[f"{pt}_t1_{ax}"]] + shift_t1[:, j]
            c[C[f"{pt}_{ax}"]] = c[C[f"{pt}_{ax}"]] + shift_ground[:, j]
    return runner.score(setup, replace(run, channels=c), hn)


def chain_modes(masses, k) -> np.ndarray:
    """Natural frequencies (Hz, ascending) of the one-dimensional translational chain with the rotations
    locked: bodies of masses ``masses`` (kg, C7 .. head) in series, joint j's spring k[j] (N/m) between body
    j - 1 (T1, held, for j = 0) and body j."""
    M, K = _chain(masses, k)
    w2 = linalg.eigh(K, M, eigvals_only=True)
    return np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi)


def _chain(masses, k):
    m, k = np.asarray(masses, float), np.broadcast_to(np.asarray(k, float), np.shape(masses))
    n = len(m)
    K = np.zeros((n, n))
    for j in range(n):
        K[j, j] += k[j]
        if j:
            K[j - 1, j - 1] += k[j]
            K[j - 1, j] -= k[j]
            K[j, j - 1] -= k[j]
    return np.diag(m), K


def chain_response(t, masses, k, y_static) -> np.ndarray:
    """Dynamic body displacements (n, n_bodies) (m) of the 1-D chain (:func:`chain_modes`), undamped,
    starting at rest in its quasi-static position, driven so that its quasi-static solution is
    ``y_static`` (n, n_bodies): M y'' + K y = K y_static(t). For the rigid run's constraint forces P this
    is the exact linear chain (M (a_rigid + y'') = springs + loads, minus M a_rigid = B'P), so the ratio of
    its peak to y_static's says whether quasi-static holds."""
    M, K = _chain(masses, k)
    n = len(M)
    MiK = np.linalg.solve(M, K)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-MiK, np.zeros((n, n))]])
    B = np.vstack([np.zeros((n, n)), MiK])
    sys_ = signal.StateSpace(A, B, np.hstack([np.eye(n), np.zeros((n, n))]), np.zeros((n, n)))
    y0 = np.asarray(y_static, float)
    _, y, _ = signal.lsim(sys_, y0, t - t[0], X0=np.concatenate([y0[0], np.zeros(n)]))
    return np.asarray(y).reshape(len(t), n)


def frequencies(t, F: np.ndarray, masses: np.ndarray, body_masses: np.ndarray, k: Translation) -> dict:
    """The translational modes against the motion, per direction x (shear) and z (axial), each with the
    smaller of its two signs' stiffnesses (the conservative one):

    - per joint j: f_n (Hz) of joint j's mode with the rest locked (the mass of all bodies above it),
      and f95 (Hz), the frequency below which 95 % of the joint force's detrended energy lies;
    - the chain: its three lowest mode frequencies (Hz, :func:`chain_modes`) and the dynamic amplification
      of the head's shift (peak of the undamped :func:`chain_response` over the quasi-static peak, one
      dimension per direction: an estimate, the frames' rotations between joints left out).
    """
    out = {"joint": {}, "chain": {}}
    for i, (ax, kk) in enumerate((("x", min(k.anterior, k.posterior)), ("z", min(k.tension, k.compression)))):
        for j in range(F.shape[1]):
            out["joint"][(j, ax)] = {"f_n": float(np.sqrt(kk / masses[j]) / (2 * np.pi)),
                                     "f95": _f95(t, F[:, j, i])}
        d = (F[:, :, i] - F[0, :, i]) / kk
        ys = np.cumsum(d, axis=1)
        y = chain_response(np.asarray(t, float), body_masses, kk, ys)
        peak_s = np.max(np.abs(ys[:, -1]))
        out["chain"][ax] = {"modes": chain_modes(body_masses, kk)[:3].tolist(),
                            "amplification": float(np.max(np.abs(y[:, -1])) / peak_s) if peak_s > 0 else 1.0}
    return out


def _f95(t, y) -> float:
    """Frequency (Hz) below which 95 % of the detrended signal's energy lies (one-sided spectrum)."""
    y = np.asarray(y, float) - y[0]
    dt = float(np.mean(np.diff(t)))
    p = np.abs(np.fft.rfft(y - np.linspace(0, y[-1], len(y)))) ** 2
    fr = np.fft.rfftfreq(len(y), dt)
    c = np.cumsum(p) / np.sum(p) if np.sum(p) > 0 else np.ones_like(p)
    return float(fr[np.searchsorted(c, 0.95)])


def _residual(scores: dict, name: str) -> float:
    ch = scores["channels"][name]
    return abs(ch["peak_model"] - ch["peak_test"])


def analyse(data: Path, hn: HeadNeck | None = None, dt: float = 1e-4) -> dict:
    """Part A on every case of :data:`CASES` found in `data`: per case the rigid run's scores, the joint
    forces' peaks, and per stiffness set the deflections, the head shift, the re-scored channels and the
    mode frequencies. A missing case folder is a DataError naming it."""
    hn = hn or load_model()
    out = {}
    for case_id, kind, names in CASES:
        folder = Path(data) / case_id
        if not folder.is_dir():
            raise DataError(f"case folder {folder} not found (expected the {case_id} case in --data)")
        setup = runner.build(load_case(folder), kind, dt=dt)
        run = runner.simulate(setup, hn)
        base = runner.score(setup, run, hn)
        F, rel, ground = joint_loads(setup, run, hn)
        body = chn._planar(hn).mass  # C7 .. head (kg)
        masses = np.array([body[j:].sum() for j in range(F.shape[1])])
        res = {"setup": setup, "run": run, "scores": base, "F": F, "masses": masses, "names": names, "sets": {}}
        for label, k in STIFFNESS.items():
            d = deflections(F, k)
            s_t1, s_g = head_shift(d, rel), head_shift(d, ground)
            res["sets"][label] = {"d": d, "shift": s_t1, "scores": rescore(setup, run, hn, s_t1, s_g),
                                  "freq": frequencies(run.t, F, masses, body, k)}
        out[case_id] = res
    return out


def verdict(results: dict) -> tuple[bool, list[str]]:
    """The brief's rule: Part B is worth building if, for some case, stiffness set and scored channel, the
    rating moves by more than 0.02 or the head point's peak shift exceeds 10 % of the rigid residual."""
    why = []
    for case_id, r in results.items():
        for label, s in r["sets"].items():
            for name in r["names"]:
                d_rating = s["scores"]["channels"][name]["iso18571"] - r["scores"]["channels"][name]["iso18571"]
                j = 1 if name.endswith("_z") else 0
                peak = float(np.max(np.abs(s["shift"][:, j])))
                resid = _residual(r["scores"], name)
                if abs(d_rating) > 0.02 or peak > 0.1 * resid:
                    why.append(f"{case_id} {name} ({label}): rating {d_rating:+.3f}, shift {peak * 1e3:.1f} mm "
                               f"vs residual {resid * 1e3:.1f} mm")
    return bool(why), why


def part_b(data: Path, hn: HeadNeck | None = None, dt: float = 1e-4) -> dict:
    """Part B's measurement: each case of :data:`CASES` through the runner (the pipelines' path) with its
    subject's default set (rigid), with the translational set ``<subject>_translational.toml`` (the same
    set plus the nominal [translation]), and with the soft bound's stiffness (same damping): per case
    {label: scores.json content}."""
    hn = hn or load_model()
    out = {}
    for case_id, kind, _ in CASES:
        case = load_case(Path(data) / case_id)
        subject = "volunteer" if kind == "frontal" else "cadaver"
        rigid = runner.build(case, kind, dt=dt)
        trans = runner.build(case, kind, dt=dt, params=PARAMS_DIR / f"{subject}_translational.toml")
        tr = trans.passive.translation
        soft = replace(trans, passive=replace(trans.passive, translation=replace(
            STIFFNESS["soft"], c_shear=tr.c_shear, c_axial=tr.c_axial)))
        out[case_id] = {label: runner.score(st, runner.simulate(st, hn), hn)
                        for label, st in (("rigid", rigid), ("translational (nominal)", trans),
                                          ("translational (soft)", soft))}
    return out


def complete_set(path: Path) -> str:
    """A complete parameter-set file (TOML text) equal to the set ``path`` names with ``base = ...`` plus
    [translation]: the base file's text with its spring and contact files' paths made absolute, then the [translation]
    section. For tools that read a parameter file's own keys (hn_pin.identify's spaces)."""
    path = Path(path)
    doc = load_toml(path)
    if "base" not in doc:
        raise ParamError(f"{path}: expected a file with base = \"<set>\" and a [translation] section")
    load_passive(path)  # every check of the file
    base = path.parent / doc["base"]
    named = absolute_files({k: v for k, v in load_toml(base).items() if k in FILE_KEYS and isinstance(v, str)},
                           base.parent)
    lines = []
    for ln in base.read_text().splitlines():
        key = ln.split("=")[0].strip()
        if key in named:  # the files it names, from wherever the copy lies
            ln = f"{key} = {json.dumps(named[key])}"
        lines.append(ln)
    text = path.read_text()
    return ("\n".join(lines) + "\n\n# translational compliance, from " + str(path) + "\n"
            + text[text.index("[translation]"):])


def _table(rows, head):
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def write_report(results: dict, path: Path, part_b_scores: dict | None = None) -> str:
    """validation/TRANSLATION.md: the sources, and per case the per-joint table, the shift against the
    residual, the ratings with and without, the mode frequencies, and the verdict."""
    k_rows = [(label, f"{k.anterior / 1e3:g}", f"{k.posterior / 1e3:g}", f"{k.tension / 1e3:g}",
               f"{k.compression / 1e3:g}") for label, k in STIFFNESS.items()]
    txt = ["# Translational compliance between the vertebrae: how large could it be? (issue 11, item 6)", "",
           "Written by `python -m validation.translation` (module docstring: the method). The rigid rotational "
           "model's joint forces (Newton-Euler of the bodies above each joint, hn_pin.channels; equal to Pinocchio's "
           "RNEA), turned into "
           "quasi-static deflections d = F/k in each joint's lower-body frame, carried to the head through the "
           "chain above (first order: forces and rotations of the rigid run), re-scored with the pipeline's own "
           "ISO/TS 18571 rating. Forces: the upper body's on the lower one, x shear (+ anterior), z axial "
           "(+ tension).", "",
           "## Stiffness (N/mm, every level)", "", _table(k_rows, ("set", "shear anterior", "shear posterior",
                                                                    "tension", "compression")), ""]
    txt += [f"- **{k}**: {v}" for k, v in SOURCES.items()] + [""]
    for case_id, r in results.items():
        setup, F, t = r["setup"], r["F"], r["run"].t
        txt += [f"## {case_id} ({setup.title}; parameter set {Path(setup.passive.source).name if getattr(setup.passive, 'source', None) else 'default'})", ""]
        rows = []
        for j, lv in enumerate(LEVELS):
            fq = r["sets"]["nominal"]["freq"]["joint"]
            row = [lv.anatomical, f"{r['masses'][j]:.2f}",
                   f"{F[:, j, 0].min():.0f} / {F[:, j, 0].max():.0f}", f"{F[:, j, 1].min():.0f} / {F[:, j, 1].max():.0f}",
                   f"{fq[(j, 'x')]['f95']:.0f} / {fq[(j, 'z')]['f95']:.0f}"]
            for label, s in r["sets"].items():
                d = s["d"][:, j] - s["d"][0, j]
                fq = s["freq"]["joint"]
                row += [f"{np.max(np.abs(d[:, 0])) * 1e3:.2f} / {np.max(np.abs(d[:, 1])) * 1e3:.2f}",
                        f"{fq[(j, 'x')]['f_n']:.0f} / {fq[(j, 'z')]['f_n']:.0f}"]
            rows.append(row)
        head = ["joint", "mass above (kg)", "Fx min / max (N)", "Fz min / max (N)", "force f95 x / z (Hz)"]
        for label in r["sets"]:
            head += [f"{label}: peak deflection x / z (mm)", f"{label}: f_n x / z (Hz)"]
        chain = [(label, " / ".join(f"{f:.0f}" for f in s["freq"]["chain"]["x"]["modes"]),
                  " / ".join(f"{f:.0f}" for f in s["freq"]["chain"]["z"]["modes"]),
                  f"{s['freq']['chain']['x']['amplification']:.2f}", f"{s['freq']['chain']['z']['amplification']:.2f}")
                 for label, s in r["sets"].items()]
        txt += [_table(rows, head), "",
                "Deflections are from t = 0 (the displacement channels are); the static load at t = 0 "
                "(gravity) is left out. f_n: the joint's translational mode with everything else locked (the "
                "mass above it on the joint's spring); f95: 95 % of the joint force's detrended energy lies "
                "below it.", "",
                "The joints are in series, so the chain's lowest translational mode (head on eight springs) is "
                "well below the per-joint f_n. Its modes and the dynamic amplification of the head's shift "
                "(undamped chain driven by the rigid run's forces, peak over the quasi-static peak; 1 = "
                "quasi-static holds; one dimension per direction, an estimate):", "",
                _table(chain, ("set", "chain modes x (Hz)", "chain modes z (Hz)", "amplification x",
                               "amplification z")), ""]
        rows = []
        for name in r["names"]:
            ch = r["scores"]["channels"][name]
            j = 1 if name.endswith("_z") else 0
            row = [name, f"{ch['peak_model'] * 1e3:.1f}", f"{ch['peak_test'] * 1e3:.1f}",
                   f"{_residual(r['scores'], name) * 1e3:.1f}", f"{ch['iso18571']:.3f}"]
            for label, s in r["sets"].items():
                sh = s["shift"][:, j]
                i = int(np.argmax(np.abs(sh)))
                new = s["scores"]["channels"][name]
                row += [f"{sh[i] * 1e3:+.1f} at {t[i] * 1e3:.0f} ms", f"{new['peak_model'] * 1e3:.1f}",
                        f"{new['iso18571']:.3f} ({new['iso18571'] - ch['iso18571']:+.3f})"]
            rows.append(row)
        head = ["channel", "rigid peak (mm)", "test peak (mm)", "residual |peak| (mm)", "rigid rating"]
        for label in r["sets"]:
            head += [f"{label}: largest shift (mm)", f"{label}: peak (mm)", f"{label}: rating (change)"]
        means = " / ".join(f"{label} {s['scores']['iso18571_mean']:.3f}" for label, s in r["sets"].items())
        txt += [_table(rows, head), "",
                f"Mean rating over the case's scored channels: rigid {r['scores']['iso18571_mean']:.3f}, "
                f"with the shift: {means}.", ""]
    build, why = verdict(results)
    txt += ["## Verdict", "",
            ("**Not negligible** by the brief's rule (a rating moved by > 0.02, or a shift > 10 % of the residual): "
             if build else "**Negligible** by the brief's rule (no rating moved by > 0.02, no shift > 10 % of the "
             "residual).")]
    txt += [f"- {w}" for w in why]
    if part_b_scores:
        txt += ["", "## Part B: the model option, measured", "",
                "The same cases through the pipelines' runner: the subject's default set (rigid), the same set "
                "with the nominal [translation] section (`hn_pin/params/<subject>_translational.toml`: "
                "two prismatic coordinates per joint, linear springs and dampers, hn_pin/translation.py), and "
                "with the soft bound's stiffness. Every number is a prediction of the translational option: "
                "no parameter was fitted with it (the rotational sets were calibrated on NBDL without it).", ""]
        for case_id, by in part_b_scores.items():
            labels = list(by)
            names = [n for n in by[labels[0]]["channels"] if "humm" not in n]
            rows = [[n] + [f"{by[lb]['channels'][n]['iso18571']:.3f}" for lb in labels] for n in names]
            rows.append(["**mean (all scored channels)**"] + [f"**{by[lb]['iso18571_mean']:.3f}**" for lb in labels])
            txt += [f"### {case_id}", "", _table(rows, ["channel"] + labels), ""]
    txt += ["", "## Does it help predictions?", "",
            "Leaving one NBDL volunteer out with and without the translational laws (the default volunteer model, "
            "the same folds, budget and seed): `validation/CROSSVAL.md` (`python -m validation.crossval`), which "
            "the validation report takes in.", ""]
    out = "\n".join(txt) + "\n"
    Path(path).write_text(out)
    return out


def main(argv=None) -> int:
    from pipelines.common import main_guard
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="folder holding the cases (default: $HN_PIN_DATA)")
    ap.add_argument("--out", default=str(Path(__file__).with_name("TRANSLATION.md")), help="report file to write")
    ap.add_argument("--complete", type=Path, default=None, metavar="SET",
                    help="instead: print the complete parameter set equal to SET (a file with base = ... and "
                    "[translation]) to stdout, for tools that need a set's own keys (identification spaces)")
    args = ap.parse_args(argv)

    def go():
        if args.complete is not None:
            sys.stdout.write(complete_set(args.complete))
            return 0
        root = data_root(args.data)
        if root is None:
            raise DataError("no data folder (give --data DIR or set HN_PIN_DATA); expected the NBDL and Stemper cases")
        results = analyse(root)
        write_report(results, Path(args.out), part_b(root))
        build, why = verdict(results)
        print(f"translation: wrote {args.out}; {'not negligible' if build else 'negligible'}")
        for w in why:
            print("  " + w)
        return 0
    return main_guard(go)


if __name__ == "__main__":
    sys.exit(main())
