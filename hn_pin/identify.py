"""Parameter identification: a parameter space, an objective (ISO/TS 18571 ratings plus the penalties that
keep the joint laws physical), a seeded differential evolution over whole-population batches, and the
identified parameter set written with its provenance.

The parameter space (TOML; the defaults are ``hn_pin/params/spaces/{cadaver,volunteer}.toml``)::

    [space]
    set = "cadaver"               # "cadaver" or "volunteer": the base set and the kind of subject
    params = "cadaver.toml"       # optional: base parameter file next to this space, or one of hn_pin/params
    description = "..."           # optional
    [objective]                   # optional; these are the defaults
    segment_tests = true          # penalise laws outside the segment tests they rest on
    segment_weight = 0.1          # w_seg (see below)
    stiffening_weight = 1.0       # w_stiff
    [parameters."damping.c"]      # a dotted path into the parameter file, as for hn_pin.sweep
    bounds = [0.78, 20.0]         # in `unit`
    scale = "log"                 # "lin" (default) or "log"
    unit = "N.m.s/rad"            # must be the file's unit of that quantity
    source = "..."                # where each bound comes from (required)
    [parameters."joints.*.ae"]    # joints.LEVEL.key in the spring file; "*" = every joint
    mode = "factor"               # "value" (default: the parameter is the value) or "factor"
    bounds = [0.5, 2.0]           # factor: a dimensionless multiplier on the base value(s), unit "1"
    unit = "1"
    source = "..."

A bound outside the physical range of its unit (:data:`PHYSICAL`: moments scales, exponents and
stiffening rates > 0, rotations in (0, pi], damping > 0, stiffness and times >= 0, factors > 0), an unknown
parameter, a data property (``rms_error``, ``tested_f``, ``tested_e``) or a unit that is not the file's is
one line naming the space file and the key (:class:`IdentifyError`, exit 2 in the pipeline).

Objective (minimised) of one parameter set x over the cases c = 1..n_c::

    f(x) = (1/n_c) sum_c (1 - R_c(x)) + w_seg P_seg(x) + w_stiff P_stiff(x)

- R_c: the mean ISO/TS 18571 rating over case c's scored channels, exactly as its pipeline scores them
  (``hn_pin.sweep.run_task`` -> ``hn_pin.runner.score``). A run that fails, or a variant the parameter
  file's own checks refuse, rates :data:`WORST_RATING` (0) on that case: it is kept, never dropped.
- P_seg (segment tests, :class:`SegmentTests`): for every group of test points a joint law rests on
  (Panjabi 2001 per level, +-1 N.m; Nightingale 2007 C4-C5 and C6-C7 single segments and the C0-C2 series
  "OC2", to +-3.5 N.m), the mean of e^2 over the points, e = max(0, |law rotation - tested| / SD - 1):
  zero within one SD, quadratic beyond; P_seg is the mean over the groups. Nightingale's SD is the
  half-width of its corridor (upper/lower curves) at that moment. Panjabi's SDs are not in the distributed
  data: his SD is taken as a fraction of the tested rotation, the median relative half-width of
  Nightingale's six corridors at their point nearest 1 N.m (computed from the data, about 0.35).
- P_stiff (stiffening toward the end of range): per joint and mode, the relative loss of stiffness
  max(0, 1 - min over |theta| >= tested of k / k(tested)) from the largest tested rotation to the joint's
  anatomical bound (``simulation.ANATOMICAL_LIMITS_DEG``), summed: zero for any law whose stiffness does
  not drop toward the end of range.
- Positive damping is a hard constraint: the damping bounds must be > 0 (:data:`PHYSICAL`), and a variant
  whose c(t) is not > 0 over the run is refused (rated as a failed run).
- Holding the resting posture is a hard constraint for a volunteer space's Hill-muscle neck (:func:`holds_rest`,
  ``hn_pin.simulation.REST_HOLD``): a controller whose reflex loop, with its delays, is unstable at rest (the
  head drifts off the posture after a small kick) is refused, however it rates on a crash run too short to
  show it.

Optimiser: ``scipy.optimize.differential_evolution(..., vectorized=True, updating="deferred")`` on the unit
cube (log or linear per parameter). Why: with ``updating="deferred"`` a whole generation's trial vectors
are known before any is evaluated, so the objective gets the whole population at once, and a population
is one call of ``hn_pin.batch.simulate_batch`` per case (the runs integrate in lockstep, or are farmed to
Dask in chunks); DE needs no gradient (the ISO rating is not smooth: its DTW and corridor parts are
piecewise), handles bounds natively, is global, and is reproducible from its seed. The initial population
is a seeded Latin hypercube with the base set as one member (when it lies in the space), so the best set is
never worse than the base set. ``polish=False`` and ``tol=0``: the budget (model runs) is spent as given,
no gradient polish outside it. :func:`identify` with ``method="lhs"`` is the alternative it is measured
against: the same budget as one seeded Latin hypercube.

Budget = model runs = evaluations x cases. Population S = min(10 d, max(5, budget // (3 n_c))) for d
parameters (at least three generations on small budgets), generations G = budget // (S n_c).
"""
from __future__ import annotations

import copy
import dataclasses
import datetime as _dt
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import sweep as sw
from .errors import UserError
from .names import JOINT_LEVEL, NECK_JOINTS, level as level_of
from .params import absolute_files, load_toml
from .passive import DEFAULT_CADAVER, DEFAULT_VOLUNTEER, PARAMS_DIR, SpringLaws

__all__ = ["evaluate_points", "IdentifyError", "Parameter", "Space", "SegmentTests", "Evaluation", "Result", "PHYSICAL", "SETS",
           "SPACES_DIR", "DEFAULT_SPACES", "WORST_RATING", "load_space", "space_from_doc", "population_plan",
           "stiffening_penalty", "damping_positive", "holds_rest", "REST_REFUSAL", "identify", "parameter_doc", "dump_toml", "rescore",
           "provenance", "shown_path", "today", "check_cases", "with_reflex_full_at"]

SPACES_DIR = PARAMS_DIR / "spaces"
SETS = {"cadaver": DEFAULT_CADAVER, "volunteer": DEFAULT_VOLUNTEER}
DEFAULT_SPACES = {k: SPACES_DIR / f"{k}.toml" for k in SETS}
#: The rating of a case whose run failed (or whose variant was refused): the worst ISO/TS 18571 rating.
WORST_RATING = 0.0
#: Physical range (lo, hi, lo_open) of a parameter by its unit.
PHYSICAL = {
    "N.m": (0.0, math.inf, True),        # moment scales af, ae: > 0
    "1/rad": (0.0, math.inf, True),      # exponents bf, be: > 0
    "1/N.m": (0.0, math.inf, True),      # stiffening rates beta_f, beta_e: > 0
    "rad": (0.0, math.pi, True),         # stage ends theta_f, theta_e: a rotation in (0, pi]
    "N.m.s/rad": (0.0, math.inf, True),  # damping: > 0 (positive damping)
    "N.m/rad": (0.0, math.inf, False),   # stiffness: >= 0
    "s": (0.0, math.inf, False),         # times of the reflex profile, delays: >= 0
    "1": (0.0, math.inf, True),          # factors, dimensionless gains: > 0
    "s/rad": (0.0, math.inf, False),     # the muscles' vestibular rate gain: >= 0
}
#: Keys of a joint section that describe its data, not the law: not identifiable.
DATA_KEYS = ("rms_error", "tested_f", "tested_e", "n_points")
OBJECTIVE_KEYS = {"segment_tests": bool, "segment_weight": float, "stiffening_weight": float}
OBJECTIVE_DEFAULTS = {"segment_tests": True, "segment_weight": 0.1, "stiffening_weight": 1.0}
PARAM_KEYS = ("bounds", "scale", "unit", "source", "mode")


class IdentifyError(UserError):
    """A parameter space, budget or case list that cannot be identified: one line naming the file and key."""


@dataclass(frozen=True)
class Parameter:
    """One dimension of the space: ``key`` as written; ``targets`` the concrete dotted paths it sets (one,
    or every joint for ``joints.*.KEY``); ``base`` their values in the base set; bounds (lo, hi) in
    ``unit``; scale "lin" | "log"; mode "value" | "factor"."""
    key: str
    targets: tuple
    base: tuple
    lo: float
    hi: float
    scale: str
    mode: str
    unit: str
    source: str

    def value(self, u: float) -> float:
        """The parameter at unit-cube coordinate u in [0, 1]."""
        if self.scale == "log":
            return float(math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo))))
        return float(self.lo + u * (self.hi - self.lo))

    def unit_coordinate(self, v: float) -> float:
        """The unit-cube coordinate of value v (not clipped)."""
        if self.scale == "log":
            return (math.log(v) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (v - self.lo) / (self.hi - self.lo)

    @property
    def initial(self) -> float:
        """The parameter's value in the base set: 1 for a factor; the (common) base value otherwise."""
        return 1.0 if self.mode == "factor" else self.base[0]

    def point(self, v: float) -> dict:
        """{concrete dotted path: value in the file's unit} for parameter value v."""
        if self.mode == "factor":
            return {t: b * v for t, b in zip(self.targets, self.base)}
        return {t: v for t in self.targets}


@dataclass(frozen=True)
class Space:
    path: Path
    set: str
    params: Path
    doc: dict
    springs_doc: dict
    parameters: tuple
    objective: dict
    description: str = ""

    @property
    def dim(self) -> int:
        return len(self.parameters)

    def values(self, u) -> dict:
        """{parameter key: value} at unit-cube coordinates u (d,)."""
        return {p.key: p.value(float(x)) for p, x in zip(self.parameters, u)}

    def point(self, u) -> dict:
        """{concrete dotted path: value} at unit-cube coordinates u: what hn_pin.sweep.variant_passive takes.
        Factors on the same quantity multiply (``joints.*.ae`` and ``joints.c1_c0.ae``)."""
        out = {}
        for p, x in zip(self.parameters, u):
            v = p.value(float(x))
            for t, b in zip(p.targets, p.base):
                out[t] = out.get(t, b) * v if p.mode == "factor" else v
        return out

    def initial_unit(self):
        """Unit-cube coordinates of the base set, or None if it lies outside the space."""
        u = np.array([p.unit_coordinate(p.initial) for p in self.parameters])
        return u if np.all((u >= 0) & (u <= 1)) else None

    def variant(self, u):
        """The PassiveJoints of unit-cube point u (the parameter file's checks apply: ParamError if refused)."""
        return sw.variant_passive(self.path, self.params, self.doc, self.springs_doc, self.point(u))

    def only(self, keys) -> "Space":
        """The same space with only the parameters named in `keys` (as written in the file), in the file's
        order: the others stay at their base values. IdentifyError for a key the space does not have."""
        keys = tuple(keys)
        have = [p.key for p in self.parameters]
        for k in keys:
            if k not in have:
                raise IdentifyError(f"{self.path}: parameter {k!r}: not in this space; it has {', '.join(have)}")
        return dataclasses.replace(self, parameters=tuple(p for p in self.parameters if p.key in keys))

    def with_params(self, params) -> "Space":
        """The same space on another base parameter file (its spring file too): IdentifyError if a parameter
        of the space has no quantity in it."""
        doc = dict(load_toml(self.path))
        rel = os.path.relpath(Path(params).resolve(), self.path.parent.resolve())
        doc["space"] = {**doc["space"], "params": rel}
        space = space_from_doc(doc, self.path)
        return space.only([p.key for p in self.parameters])


# --- the space file ------------------------------------------------------------------------------------

def load_space(path) -> Space:
    path = Path(path)
    try:
        doc = load_toml(path, what="identification space")
    except UserError as exc:
        raise IdentifyError(str(exc)) from None
    return space_from_doc(doc, path)


def space_from_doc(doc: dict, path) -> Space:
    path = Path(path)
    for k in doc:
        if k not in ("space", "objective", "parameters"):
            raise IdentifyError(f"{path}: [{k}]: unknown section; expected space, objective, parameters")
    sp = doc.get("space")
    if not isinstance(sp, dict):
        raise IdentifyError(f"{path}: [space]: missing section (set, params, description)")
    for k in sp:
        if k not in ("set", "params", "description"):
            raise IdentifyError(f"{path}: [space] {k}: unknown key; expected set, params or description")
    kind = sp.get("set")
    if kind not in SETS:
        raise IdentifyError(f"{path}: [space] set: {kind!r}; expected one of {', '.join(SETS)}")
    p = sp.get("params")
    if p is None:
        params = SETS[kind]
    elif not isinstance(p, str):
        raise IdentifyError(f"{path}: [space] params: expected a parameter file name (a string)")
    else:
        params = (path.parent / p) if (path.parent / p).is_file() else PARAMS_DIR / p
        if not params.is_file():
            raise IdentifyError(f"{path}: [space] params: no file '{p}' next to the space or in {PARAMS_DIR}")
    pdoc = load_toml(params)
    springs = pdoc.get("springs")
    if not isinstance(springs, str):
        raise IdentifyError(f"{path}: [space] params: '{params}' names no spring file (top-level 'springs')")
    springs_doc = load_toml(params.parent / springs)
    obj = dict(OBJECTIVE_DEFAULTS)
    o = doc.get("objective", {})
    if not isinstance(o, dict):
        raise IdentifyError(f"{path}: [objective]: expected a table")
    for k, v in o.items():
        if k not in OBJECTIVE_KEYS:
            raise IdentifyError(f"{path}: [objective] {k}: unknown key; expected one of {', '.join(OBJECTIVE_KEYS)}")
        want = OBJECTIVE_KEYS[k]
        ok = isinstance(v, bool) if want is bool else (_number(v) and v >= 0)
        if not ok:
            raise IdentifyError(f"{path}: [objective] {k}: {v!r}; expected "
                                + ("true or false" if want is bool else "a finite number >= 0"))
        obj[k] = v if want is bool else float(v)
    pars = doc.get("parameters")
    if not isinstance(pars, dict) or not pars:
        raise IdentifyError(f'{path}: [parameters]: missing; expected one [parameters."dotted.path"] table per '
                            "parameter to identify")
    out, seen = [], {}
    for key, t in pars.items():
        prm = _parameter(key, t, path, pdoc, springs_doc, params)
        for tgt in prm.targets:
            if tgt in seen and not (prm.mode == "factor" and seen[tgt][1] == "factor"):
                raise IdentifyError(f'{path}: [parameters."{key}"]: sets {tgt}, which [parameters."{seen[tgt][0]}"] '
                                    "sets already (a quantity takes one value parameter, or factors that multiply)")
            seen[tgt] = (key, prm.mode)
        out.append(prm)
    space = Space(path, kind, params, pdoc, springs_doc, tuple(out), obj, str(sp.get("description", "")))
    for corner in (np.zeros(space.dim), np.ones(space.dim)):  # the corners the file's checks refuse
        try:
            space.variant(corner)
        except UserError as exc:
            raise IdentifyError(f"{path}: the corner {space.values(corner)} of the space is refused by the "
                                f"parameter file's checks: {exc}") from None
    return space


def _number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _targets(key, path):
    parts = key.split(".")
    if parts[0] == "joints" and len(parts) == 3 and parts[1] == "*":
        return [f"joints.{j}.{parts[2]}" for j in NECK_JOINTS]
    if parts[0] == "joints" and len(parts) == 3:
        try:
            return [f"joints.{level_of(parts[1]).joint}.{parts[2]}"]
        except (ValueError, KeyError, UserError):
            raise IdentifyError(f'{path}: [parameters."{key}"]: unknown level {parts[1]!r}; expected "*" or a '
                                "level such as c4_c3, C3-C4 (hn_pin.names.level)") from None
    return [key]


def _parameter(key, t, path, pdoc, springs_doc, params) -> Parameter:
    where = f'{path}: [parameters."{key}"]'
    if not isinstance(t, dict):
        raise IdentifyError(f"{where}: expected a table (bounds, scale, unit, source)")
    for k in t:
        if k not in PARAM_KEYS:
            raise IdentifyError(f"{where} {k}: unknown key; expected one of {', '.join(PARAM_KEYS)}")
    leaf = key.split(".")[-1]
    if key.startswith("joints.") and leaf in DATA_KEYS:
        raise IdentifyError(f"{where}: '{leaf}' describes the segment-test data, not the law; it cannot be identified")
    mode = t.get("mode", "value")
    if mode not in ("value", "factor"):
        raise IdentifyError(f"{where} mode: {mode!r}; expected 'value' or 'factor'")
    targets, base, units = _targets(key, path), [], set()
    for tgt in targets:
        try:
            node, lf, unit = sw._locate(tgt, pdoc, springs_doc, path, params)
        except sw.SpecError as exc:
            raise IdentifyError(str(exc).replace(f'[parameters."{tgt}"]', f'[parameters."{key}"]')) from None
        v = node[lf]
        base.append(float(v["value"] if isinstance(v, dict) else v))
        units.add(unit)
    file_unit = units.pop() if len(units) == 1 else None
    unit = t.get("unit")
    want = "1" if mode == "factor" else file_unit
    if not isinstance(unit, str) or unit != want:
        raise IdentifyError(f"{where} unit: {unit!r}; expected {want!r} ("
                            + ("a factor is dimensionless" if mode == "factor" else "the unit of the file's quantity")
                            + ")")
    src = t.get("source")
    if not isinstance(src, str) or not src.strip():
        raise IdentifyError(f"{where} source: missing; expected where the bounds come from (a string)")
    scale = t.get("scale", "lin")
    if scale not in ("lin", "log"):
        raise IdentifyError(f"{where} scale: {scale!r}; expected 'lin' or 'log'")
    b = t.get("bounds")
    if not (isinstance(b, list) and len(b) == 2 and all(_number(x) for x in b) and b[0] < b[1]):
        raise IdentifyError(f"{where} bounds: {b!r}; expected [lo, hi], finite, lo < hi (in {unit})")
    lo, hi = float(b[0]), float(b[1])
    if unit not in PHYSICAL:
        raise IdentifyError(f"{where} unit: no physical range known for {unit!r} (known: {', '.join(PHYSICAL)})")
    plo, phi, open_lo = PHYSICAL[unit]
    if lo < plo or (open_lo and lo <= plo) or hi > phi:
        rng = f"{'(' if open_lo else '['}{plo:g}, {phi:g}]"
        raise IdentifyError(f"{where} bounds: [{lo:g}, {hi:g}] {unit} leave the physical range {rng} of a "
                            f"quantity in {unit}")
    if scale == "log" and lo <= 0:
        raise IdentifyError(f"{where} bounds: a log scale needs lo > 0")
    return Parameter(key, tuple(targets), tuple(base), lo, hi, scale, mode, unit, src.strip())


# --- the penalties ---------------------------------------------------------------------------------------

@dataclass
class SegmentTests:
    """The segment tests the joint laws rest on, as groups of points: (name, joint indices in series,
    moments (N.m), tested rotations (rad), SD (rad), source). Built from DATA/cervical-flexibility
    (hn_pin.fit_springs.read_data)."""
    groups: list
    panjabi_rel_sd: float

    @classmethod
    def from_data(cls, data_dir) -> "SegmentTests":
        from .fit_springs import M_MIN, read_data
        folder = Path(data_dir) / "cervical-flexibility"
        if not folder.is_dir():
            raise IdentifyError(f"{data_dir}: no folder cervical-flexibility (Panjabi 2001, Nightingale 2007): the "
                                "segment-test penalties need it (or set [objective] segment_tests = false)")
        rows = read_data(data_dir)
        J = {n: i for i, n in enumerate(NECK_JOINTS)}
        ng = {"OC2": ("c1_c0", "c2_c1"), "C45": ("c5_c4",), "C67": ("c7_c6",)}
        curves, rel = {}, []
        for lv in ng:
            for mode, s in (("flex", 1), ("ext", -1)):
                c = {}
                for cur in ("average", "upper", "lower"):
                    pts = sorted((s * r["moment"], s * r["rotation"]) for r in rows if r["set"] == "nightingale_2007"
                                 and r["level"] == lv and r["curve"] == cur and s * r["moment"] >= M_MIN)
                    c[cur] = np.array(pts).T
                m, th = c["average"]
                sd = np.abs(np.interp(m, *c["upper"]) - np.interp(m, *c["lower"])) / 2
                curves[(lv, mode)] = (s * m, s * th, sd)
                i = int(np.argmin(np.abs(m - 1.0)))
                rel.append(sd[i] / th[i])
        rel_sd = float(np.median(rel))
        groups = []
        for j, name in enumerate(NECK_JOINTS):
            lv = JOINT_LEVEL[name]
            for mode, s in (("flex", 1), ("ext", -1)):
                pts = [(r["moment"], r["rotation"]) for r in rows if r["set"] == "panjabi_2001" and r["level"] == lv
                       and s * r["moment"] >= M_MIN]
                if pts:
                    m, th = np.array(pts).T
                    groups.append((f"Panjabi 2001 {lv} {mode}", (j,), m, th, rel_sd * np.abs(th),
                                   f"Panjabi et al. 2001, SD taken as {rel_sd:.3f} of the rotation"))
        for (lv, mode), (m, th, sd) in curves.items():
            name = {"OC2": "C0-C2 (OC2)", "C45": "C4-C5", "C67": "C6-C7"}[lv]
            groups.append((f"Nightingale 2007 {name} {mode}", tuple(J[n] for n in ng[lv]), m, th, sd,
                           "Nightingale et al. 2007 average curve, SD = corridor half-width"))
        return cls(groups, rel_sd)

    def table(self, springs: SpringLaws) -> list[dict]:
        """Per group: name, joints, max and RMS of |law - tested| / SD, penalty term mean(e^2), inside (all
        points within 1 SD)."""
        out = []
        n = len(springs.joint_names)
        for name, js, m, th, sd, src in self.groups:
            rot = springs.rotation(np.repeat(m[:, None], n, axis=1))[:, list(js)].sum(axis=1)
            z = np.abs(rot - th) / sd
            e = np.maximum(0.0, z - 1.0)
            out.append({"group": name, "joints": [NECK_JOINTS[j] for j in js], "max_sd": float(np.max(z)),
                        "rms_sd": float(np.sqrt(np.mean(z ** 2))), "penalty": float(np.mean(e ** 2)),
                        "inside_1sd": bool(np.all(z <= 1.0)), "max_error_rad": float(np.max(np.abs(rot - th))),
                        "source": src})
        return out

    def penalty(self, springs: SpringLaws) -> float:
        """P_seg: the mean over the groups of mean(e^2), e = max(0, |law - tested| / SD - 1)."""
        return float(np.mean([g["penalty"] for g in self.table(springs)]))


def stiffening_penalty(springs: SpringLaws, n: int = 400) -> float:
    """P_stiff: sum over joints and modes of the relative loss of stiffness from the largest tested
    rotation to the anatomical bound (simulation.ANATOMICAL_LIMITS_DEG): max(0, 1 - min k / k(tested)).
    Zero for a law that does not soften toward the end of its range."""
    from .simulation import ANATOMICAL_LIMITS_DEG
    total = 0.0
    for sign, tested in ((1.0, springs.tested_f), (-1.0, springs.tested_e)):
        for j, name in enumerate(springs.joint_names):
            end = np.radians(ANATOMICAL_LIMITS_DEG[JOINT_LEVEL[name]])
            start = tested[j] if 0 < tested[j] < end else 0.5 * end
            u = np.linspace(start, end, n)
            theta = np.zeros((n, len(springs.joint_names)))
            theta[:, j] = sign * u
            k = springs.stiffness(theta)[:, j]
            if not (np.all(np.isfinite(k)) and k[0] > 0):
                total += 1.0
                continue
            total += max(0.0, 1.0 - float(np.min(k)) / float(k[0]))
    return total


#: How a candidate refused by the rest-hold constraint (`holds_rest`) begins its reason.
REST_REFUSAL = "the neck does not hold its resting posture"


def holds_rest(passive, hn=None):
    """True if an active Hill-muscle neck holds its resting posture (hn_pin.simulation.REST_HOLD: the head's
    rotation relative to T1 within its tolerance after a small kick, at each T1 inclination); otherwise the
    reason, one line."""
    from .simulation import REST_HOLD, rest_deviation_deg
    for incline in REST_HOLD["inclines_deg"]:
        dev = rest_deviation_deg(passive, hn, incline)
        if not dev <= REST_HOLD["tolerance_deg"]:
            return (f"{REST_REFUSAL}: at a T1 inclination of {incline:g} deg its head "
                    f"moves {dev:.3g} deg (more than {REST_HOLD['tolerance_deg']:g}) within {REST_HOLD['t_end_s']:g} s "
                    f"of a {REST_HOLD['kick_rad_s']:g} rad/s kick (its reflex loop is unstable at rest: "
                    "hn_pin.simulation.REST_HOLD)")
    return True


def damping_positive(passive, t_end: float, n: int = 2001) -> bool:
    """c(t) > 0 over [0, t_end] (positive damping)."""
    from .passive import _on_grid
    t = np.linspace(0.0, t_end, n)
    c = _on_grid(passive.damping, passive.damping_law, t)
    return bool(np.all(np.isfinite(c)) and np.all(c > 0))


# --- the optimisation ------------------------------------------------------------------------------------

@dataclass
class Evaluation:
    """One parameter set evaluated: unit coordinates, objective, score (mean over the cases of each case's
    mean rating), per-case mean ratings and channel ratings, the penalty terms, errors."""
    index: int
    generation: int
    u: np.ndarray
    values: dict
    objective: float
    score: float
    cases: dict
    channels: dict
    penalties: dict
    errors: dict


@dataclass
class Result:
    space: Space
    cases: tuple
    method: str
    budget: int
    seed: int
    population: int
    generations: int
    runs: int
    history: list = field(default_factory=list)
    base: Evaluation | None = None

    @property
    def best(self) -> Evaluation:
        return min(self.history, key=lambda e: (e.objective, e.index))


def population_plan(budget: int, dim: int, n_cases: int) -> tuple[int, int]:
    """(population S, generations G) for a budget of model runs: S = min(10 d, max(5, budget // (3 n_c))),
    G = budget // (S n_c) (>= 1). IdentifyError if the budget cannot pay one population of 5."""
    if not isinstance(budget, int) or isinstance(budget, bool) or budget < 1:
        raise IdentifyError(f"--budget {budget!r}: expected a whole number of model runs >= 1")
    if budget < 5 * n_cases:
        raise IdentifyError(f"--budget {budget}: too small; one population of 5 parameter sets on {n_cases} "
                            f"case(s) needs at least {5 * n_cases} model runs")
    s = min(10 * dim, max(5, budget // (3 * n_cases)))
    s = max(s, 5)
    return s, budget // (s * n_cases)


class _Objective:
    """The objective over a population: builds the variants, runs each case's batch (hn_pin.sweep.run_task,
    in-process or through `executor`), adds the penalties, records every evaluation."""

    def __init__(self, space, cases, data, dt, executor, chunks, segments, progress, preps):
        self.space, self.cases, self.data, self.dt = space, cases, data, dt
        self.executor, self.chunks, self.segments, self.progress = executor, chunks, segments, progress
        self.preps = preps
        self.history, self.generation = [], 0
        self.hn = None   # the chain of the rest-hold test (holds_rest), loaded on first use

    def evaluate(self, U) -> list[Evaluation]:
        sp, ob = self.space, self.space.objective
        n = len(U)
        pen, refused, points = [], {}, []
        for i, u in enumerate(U):
            point = sp.point(u)
            points.append(point)
            p = {"segment_tests": 0.0, "stiffening": 0.0}
            try:
                v = sp.variant(u)
                if not all(damping_positive(v, self.preps[c].settings["t_end"] or 1.0) for c in self.cases):
                    refused[i] = "parameters: damping c(t) not > 0 over the run (positive damping)"
                elif sp.set == "volunteer" and v.muscles is not None:
                    if self.hn is None:
                        from .model import load_model
                        self.hn = load_model()
                    held = holds_rest(v, self.hn)
                    if held is not True:
                        refused[i] = f"parameters: {held}"
                if ob["segment_tests"]:
                    p["segment_tests"] = self.segments.penalty(v.springs)
                p["stiffening"] = stiffening_penalty(v.springs)
            except UserError as exc:
                refused[i] = f"parameters: {exc}"
            pen.append(p)
        live = [i for i in range(n) if i not in refused]
        rows = {c: {} for c in self.cases}
        tasks = []
        for c in self.cases:
            k = max(1, min(self.chunks, len(live)))
            for part in np.array_split(np.array(live, int), k):
                if part.size:
                    tasks.append({"case": c, "data": self.data, "dt": self.dt, "spec_path": str(sp.path),
                                  "params": str(sp.params), "doc": sp.doc, "springs_doc": sp.springs_doc,
                                  "points": [(int(i), points[i]) for i in part], "peaks": []})
        results = self.executor(tasks) if self.executor is not None else [sw.run_task(t) for t in tasks]
        for t, part in zip(tasks, results):
            for r in part:
                rows[t["case"]][r["run"]] = r
        out = []
        for i, u in enumerate(U):
            per_case, channels, errors = {}, {}, {}
            for c in self.cases:
                r = rows[c].get(i)
                err = refused.get(i) or (r or {}).get("error") or ("" if r is not None else "not run")
                if err or r.get("iso_mean") is None:
                    errors[c] = err or "no scored channel"
                    per_case[c] = WORST_RATING
                    continue
                per_case[c] = float(r["iso_mean"])
                channels[c] = {k[4:]: float(v) for k, v in r.items() if k.startswith("iso_") and k != "iso_mean"}
            score = float(np.mean([per_case[c] for c in self.cases]))
            p = pen[i]
            f = (1.0 - score) + ob["segment_weight"] * p["segment_tests"] + ob["stiffening_weight"] * p["stiffening"]
            out.append(Evaluation(len(self.history), self.generation, np.array(u, float), sp.values(u), float(f),
                                  score, per_case, channels, p, errors))
            self.history.append(out[-1])
        if self.progress is not None:
            self.progress.update(n * len(self.cases))
            best = min(self.history, key=lambda e: e.objective)
            self.progress.set_postfix(best_score=f"{best.score:.4f}", best_objective=f"{best.objective:.4f}")
        self.generation += 1
        return out

    def __call__(self, X):
        """scipy's vectorized call: X (d, S) -> (S,) objectives."""
        X = np.atleast_2d(np.asarray(X, float))
        return np.array([e.objective for e in self.evaluate(np.clip(X.T, 0.0, 1.0))])


def evaluate_points(space: Space, cases, data, U, *, dt: float = 1e-4, executor=None, chunks: int = 1) -> list:
    """The space's unit points U (n, dim) evaluated as the identification evaluates them (one batch per
    case, the same ratings and penalties): one :class:`Evaluation` per point (for a sensitivity study or a
    cross-validation built on the same objective)."""
    cases = check_cases(cases, data)
    preps = {c: sw.prepare(c, str(data), dt) for c in cases}
    segments = SegmentTests.from_data(data) if space.objective["segment_tests"] else None
    obj = _Objective(space, cases, str(data), dt, executor, chunks, segments, None, preps)
    return obj.evaluate(np.atleast_2d(np.asarray(U, float)))


def check_cases(cases, data) -> tuple:
    """The case ids, checked: at least one, none twice, each a case folder (with case.toml) in `data`."""
    cases = tuple(cases)
    if not cases:
        raise IdentifyError("--cases: expected at least one case id")
    if len(set(cases)) != len(cases):
        raise IdentifyError(f"--cases: {','.join(cases)} names a case twice")
    from .cases import load_case_reference, parse_reference
    for c in cases:
        try:
            case_id = parse_reference(c)[0]   # ID, ID[T1,T2] (those tests) or ID[-T] (all but T)
        except UserError as exc:
            raise IdentifyError(f"--cases: {exc}") from None
        if data is None or not (Path(data) / case_id / "case.toml").is_file():
            raise IdentifyError(f"--cases: unknown case '{c}': no folder '{case_id}' with a case.toml in the "
                                f"validation-data folder ({data or 'none given: --data or $HN_PIN_DATA'})")
        if case_id != c:
            try:
                load_case_reference(data, c)
            except UserError as exc:
                raise IdentifyError(f"--cases: {exc}") from None
    return cases


def identify(space: Space, cases, data, *, budget: int, seed: int, dt: float = 1e-4, method: str = "de",
             executor=None, chunks: int = 1, progress=None) -> Result:
    """Identify the space's parameters on `cases` (ids of case folders in `data`) within `budget` model
    runs, seeded by `seed`. method "de" (differential evolution, see the module docstring) or "lhs" (the
    same budget as one Latin hypercube: the baseline). executor(tasks) -> [rows per task] farms the batches
    (e.g. to Dask; default in-process), each case's population split into `chunks` tasks. progress: an
    object with update(n) and set_postfix(**kw) (a tqdm bar) or None."""
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc
    cases = check_cases(cases, data)
    if method not in ("de", "lhs"):
        raise IdentifyError(f"method {method!r}: expected 'de' or 'lhs'")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise IdentifyError(f"--seed {seed!r}: expected a whole number >= 0")
    s, g = population_plan(budget, space.dim, len(cases))
    preps = {c: sw.prepare(c, str(data), dt) for c in cases}
    segments = SegmentTests.from_data(data) if space.objective["segment_tests"] else None
    obj = _Objective(space, cases, str(data), dt, executor, chunks, segments, progress, preps)
    res = Result(space, cases, method, budget, seed, s, g, 0)
    u0 = space.initial_unit()
    if method == "lhs":
        u = qmc.LatinHypercube(d=space.dim, seed=seed).random(s * g)
        if u0 is not None:
            u[0] = u0
        for k in range(g):
            obj.evaluate(u[k * s:(k + 1) * s])
    else:
        init = qmc.LatinHypercube(d=space.dim, seed=seed).random(s)
        if u0 is not None:
            init[0] = u0
        differential_evolution(obj, [(0.0, 1.0)] * space.dim, init=init, maxiter=g - 1, seed=seed,
                               vectorized=True, updating="deferred", polish=False, tol=0.0, atol=0.0)
    res.history = obj.history
    res.runs = len(obj.history) * len(cases)
    res.base = obj.history[0] if u0 is not None else None
    return res


# --- the identified parameter set --------------------------------------------------------------------------

def provenance(result: Result, date: str) -> str:
    b = result.best
    return (f"identified by hn_pin.identify on {date}: cases {', '.join(result.cases)}; objective mean over the "
            f"cases of (1 - mean ISO/TS 18571 rating over the case's scored channels) + "
            f"{result.space.objective['segment_weight']:g} P_seg (segment tests"
            f"{'' if result.space.objective['segment_tests'] else ', off'}) + "
            f"{result.space.objective['stiffening_weight']:g} P_stiff (stiffening), best objective "
            f"{b.objective:.6f} (mean rating {b.score:.6f} in the batch); optimiser "
            + ("scipy.optimize.differential_evolution (vectorized, updating='deferred', polish=False)"
               if result.method == "de" else "Latin hypercube (scipy.stats.qmc)")
            + f", population {result.population}, {result.generations} generations; budget {result.budget} "
            f"model runs ({result.runs} made); seed {result.seed}; space {shown_path(result.space.path)}"
            + ("" if len(result.space.parameters) == len(load_toml(result.space.path)["parameters"]) else
               f" (its parameters {', '.join(p.key for p in result.space.parameters)} only)"))


def shown_path(path) -> str:
    """A path as provenance shows it: relative to the repository (``hn_pin/params/...``) for the package's own
    files, so that a committed set does not name the machine it was made on; absolute otherwise."""
    p = Path(path).resolve()
    root = PARAMS_DIR.resolve().parent.parent
    try:
        return p.relative_to(root).as_posix()
    except ValueError:
        return str(p)


def parameter_doc(result: Result, u, date: str, springs_name: str = "springs.toml", segments=None,
                  data=None) -> tuple[dict, dict]:
    """(parameter-set document, spring document) of unit point u: the base documents with every identified
    quantity replaced, its source saying where it came from (provenance, bounds and their source, the base
    value), ``springs`` pointing at `springs_name`, a ``contact`` file named by its absolute path. The
    rms_error of a changed joint is recomputed against
    its own segment data when `data` is given (else it says it is the base law's)."""
    space = result.space
    doc, sdoc = copy.deepcopy(space.doc), copy.deepcopy(space.springs_doc)
    prov = provenance(result, date)
    values = space.values(u)
    changed_joints = set()
    for tgt, val in space.point(u).items():
        node, leaf, unit = sw._locate(tgt, doc, sdoc, space.path, space.params)
        old = node[leaf]["value"] if isinstance(node[leaf], dict) else node[leaf]
        how = "; ".join(f"parameter '{p.key}' = {values[p.key]!r} ({'factor on the base value' if p.mode == 'factor' else 'the value'}"
                        f"; bounds [{p.lo:g}, {p.hi:g}] {p.unit}, {p.scale}; bounds: {p.source})"
                        for p in space.parameters if tgt in p.targets)
        src = f"{prov}; {how}; base value {old!r}"
        if isinstance(node[leaf], dict):
            node[leaf] = {"value": float(val), "unit": node[leaf].get("unit", unit), "source": src}
        else:
            node[leaf] = float(val)
        if tgt.startswith("joints."):
            changed_joints.add(tgt.split(".")[1])
    if changed_joints and data is not None:
        from .fit_springs import fit_points, read_data
        from .passive import springs_from_doc
        rows = read_data(data)
        laws = springs_from_doc(sdoc, Path(springs_name))
        for j in sorted(changed_joints):
            sec = sdoc["joints"][j]
            lv = sec.get("data_level", JOINT_LEVEL[j])
            m, th, tags = fit_points(rows, [lv])
            if m.size == 0:
                continue
            k = NECK_JOINTS.index(j)
            rot = laws.rotation(np.repeat(m[:, None], len(NECK_JOINTS), axis=1))[:, k]
            sec["rms_error"] = {"value": float(np.sqrt(np.mean((rot - th) ** 2))), "unit": "rad",
                                "source": f"RMS of (law rotation at tested moment - tested rotation) over the "
                                          f"{m.size} loaded points (|M| >= 0.1 N.m) of {', '.join(tags)}, absolute, "
                                          "recomputed for the identified law by hn_pin.identify"}
    doc["springs"] = springs_name
    absolute_files(doc, Path(space.params).parent, ("contact",))  # the contact file, wherever doc is written
    return doc, sdoc


_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else _str(k)


def _str(s: str) -> str:
    import json
    return json.dumps(s, ensure_ascii=False)


def _val(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"cannot write {v!r} to TOML")
        return repr(v)
    if isinstance(v, str):
        return _str(v)
    if isinstance(v, list):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_val(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def with_reflex_full_at(doc: dict, data, cases) -> tuple[dict, str]:
    """(doc, what was done): a parameter set's document identified on `cases`, with reflex_full_at = the
    stimulus of its one case (its pulse's peak T1 acceleration, as hn_pin.runner.build drives it) in the
    section that holds its reflex, so the identified reflex is full at the severity it was identified at and
    weaker below it (hn_pin.passive.reflex_amplitude): [damping] for the lumped reflex (in proportion, as the
    default volunteer.toml's), [muscles] for the Hill muscles' (their ceiling, with the low anchor
    hn_pin.muscles.EMG_ANCHOR, as volunteer_muscles.toml's). Left as it is, and said why: a set without a
    reflex (a constant damping and no muscles: a cadaver set), a document that names reflex_full_at already
    (the identification ran with it), several cases (no one severity), a case without a stimulus."""
    section = ("muscles" if "muscles" in doc else
               "damping" if (doc.get("damping") or {}).get("model") in ("emg", "activation") else None)
    if section is None:
        return doc, "no reflex to scale (constant damping, no muscles)"
    table = doc[section]
    if "reflex_full_at" in table:
        return doc, "reflex_full_at kept from the base set (the identification ran with it)"
    if len(cases) != 1:
        return doc, (f"reflex_full_at not set: identified on {len(cases)} cases, no one severity; the reflex is "
                     "full at every severity (set it by hand to scale it, hn_pin/params/README.md)")
    from . import runner
    from .cases import load_case_reference
    case = load_case_reference(data, cases[0])
    kind = runner.kind_of(case)
    # the stimulus is the case's, not a set's: built with the cadaver set, whose constant damping has no reflex
    # that could refuse a case without one
    peak = runner.build(case, kind, params=DEFAULT_CADAVER).settings.get("reflex_stimulus_m_s2")
    if peak is None:
        return doc, f"reflex_full_at not set: {cases[0]} has no reflex clock or no T1 acceleration"
    stimulus = (f"the stimulus of {cases[0]}, the case the reflex was identified on: the peak T1 acceleration of its "
                "pulse as the pipeline drives it (hn_pin.runner.build's reflex_stimulus_m_s2), ")
    if section == "damping":
        keys = {"reflex_full_at": {"value": peak, "unit": "m/s^2", "source": stimulus + (
            "so the identified reflex is full at that severity and scales in proportion below it "
            "(hn_pin.passive.Damping.for_stimulus): a phenomenological severity law, hn-pin's assumption, for the "
            "NBDL volunteers' nearly severity-independent peak flexion; neck-muscle EMG grows with the acceleration "
            "of graded impacts (Kumar et al. 2004, Int J Crashworthiness 9:599; 2005, J NeuroEng Rehabil 2:11), but "
            "nears saturation there far below NBDL's stimulus, so the law's magnitude has no measured source")}}
    else:
        from .muscles import EMG_ANCHOR
        s0, c0, why = EMG_ANCHOR
        keys = {"reflex_full_at": {"value": peak, "unit": "m/s^2", "source": stimulus + (
                    "where the reflex's ceiling is full; below it the ceiling falls in proportion to the stimulus, "
                    "never below the low anchor's floor (hn_pin.muscles)")},
                "reflex_low_stimulus": {"value": s0, "unit": "m/s^2", "source": why},
                "reflex_low_ceiling": {"value": c0, "unit": "1", "source": why}}
    doc = {**doc, section: {**table, **keys}}
    return doc, f"[{section}] reflex_full_at = {peak:.6g} m/s^2, the stimulus of {cases[0]}"


def dump_toml(doc: dict, header: str = "") -> str:
    """TOML text of a parameter or spring document (tables as [sections], quantities {value, unit, source}
    inline, floats as repr: exact round trip through tomllib)."""
    lines = [f"# {ln}" if ln else "#" for ln in header.splitlines()]

    def table(d, prefix):
        for k, v in d.items():
            if not (isinstance(v, dict) and "value" not in v):
                lines.append(f"{_key(k)} = {_val(v)}")
        for k, v in d.items():
            if isinstance(v, dict) and "value" not in v:
                name = f"{prefix}.{_key(k)}" if prefix else _key(k)
                if any(not (isinstance(x, dict) and "value" not in x) for x in v.values()):
                    lines.append("")
                    lines.append(f"[{name}]")
                table(v, name)
    table(doc, "")
    return "\n".join(lines) + "\n"


def rescore(params_path, cases, data, dt: float = 1e-4) -> dict:
    """Each case scored through the pipelines' own path (hn_pin.runner.build with params=params_path,
    simulate, score): {case: scores dict (hn_pin.scores)}. What `python -m pipelines.<kind> --params
    params_path` computes."""
    from . import runner
    from .cases import load_case_reference
    from .model import load_model
    hn = load_model()
    out = {}
    for c in cases:
        case = load_case_reference(data, c)
        kind = runner.kind_of(case)
        setup = runner.build(case, kind, params=params_path, dt=dt)
        run = runner.simulate(setup, hn)
        out[c] = runner.score(setup, run, hn)
    return out


def today() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
