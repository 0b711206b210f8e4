"""Parameter sweeps: the spec file, the design of the runs, one Dask task (a batch of runs), and the seam
to the scored cases.

A sweep varies numbers of a parameter set (``hn_pin/params``) by dotted path: ``damping.c_active``,
``muscle.k_reflex`` in the parameter file, ``joints.c4_c3.af`` (or ``joints.C3-C4.af``, any spelling of
:func:`hn_pin.names.level`) in the spring file it names. A quantity ``{value, unit, source}`` has its value
replaced, in its own unit. Each variant is built from the edited in-memory documents by
:func:`hn_pin.passive.passive_from_doc`, so the parameter file's own checks apply (a variant they refuse is
a failed run, with its message, not a stopped sweep).

The spec (TOML; a complete example in the README and :func:`demo_spec`)::

    [sweep]
    params = "volunteer.toml"   # the base parameter set: relative to the spec, or one of hn_pin/params
    cases = ["nbdl-15g-frontal", "frontal-default"]
    data = "/path/to/validation-data"  # optional (else --data, else $HN_PIN_DATA)
    design = "lhs"              # "grid", "random", "lhs" (Latin hypercube, latin_hypercube) or "morris"
    runs = 64                   # random and lhs: number of parameter points
    trajectories = 10           # morris: elementary-effect trajectories (each k + 1 runs for k parameters)
    seed = 1                    # random, lhs and morris
    batch = 16                  # runs per Dask task (at most: fewer if a worker would get none)
    dt = 1e-4                   # integration step, s
    peaks = ["head_t1_angle", "upper_my"]  # channels (hn_pin.channels.C names) whose peaks are listed
    [parameters."damping.c_active"]
    range = [32.0, 128.0]       # random / lhs; with points = N also a grid (linspace)
    scale = "log"               # optional: "linear" (default) or "log"
    [parameters."muscle.k_reflex"]
    values = [200.0, 400.0, 800.0]   # grid only: the values themselves

Cases: a validation-data case the frontal or cadaver pipeline scores (``nbdl-15g-frontal``,
``stemper-2004-rear-2.6``), rated as that pipeline rates it (ISO/TS 18571 per channel and their mean); or
``frontal-default``, the frontal pipeline's embedded pulse, needing no data, on which each run's channels
are rated against the run of the unmodified base parameter set (columns ``iso_vs_nominal_*``: a
sensitivity measure, not a validation).

:func:`prepare` is the seam to the pipelines (which the cases helper is restructuring): the only place
that knows how a case is driven and scored.
"""
from __future__ import annotations

import functools
import itertools
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Callable, NamedTuple

import numpy as np

from . import channels as chn
from .errors import UserError
from .names import level
from .params import load_toml
from .passive import PARAMS_DIR, passive_from_doc

__all__ = ["SpecError", "Spec", "Prepared", "load_spec", "spec_from_doc", "design", "prepare", "run_task",
           "variant_passive", "unit_design", "latin_hypercube", "morris_problem", "MORRIS_LEVELS", "DEMO",
           "demo_spec", "nominal_run", "FRONTAL_DEFAULT", "DESIGNS", "CRITERIA", "DEFAULT_PEAKS", "NOMINAL_CODES"]

FRONTAL_DEFAULT = "frontal-default"
DATA_CASES = ("nbdl-15g-frontal", "stemper-2004-rear-2.6")
DESIGNS = ("grid", "random", "lhs", "morris")
#: Morris designs: grid levels of each parameter's (log-)range (SALib's default; Saltelli et al. 2004, ch. 3).
MORRIS_LEVELS = 4
#: Injury criteria listed per run (keys of hn_pin.criteria.summary).
CRITERIA = ("HIC15", "Nij", "Nkm", "NIC_m2_s2")
DEFAULT_PEAKS = ("head_t1_angle", "head_ar", "upper_fx", "upper_fz", "upper_my", "lower_my")
#: Channels rated against the nominal run where a case has no test data.
NOMINAL_CODES = ("head_t1_angle", "head_t1_x", "head_t1_z", "head_ax", "upper_fz", "upper_my")
_CRITERIA_CODES = ("head_ar", "upper_fz", "upper_my", "upper_fx", "oc_t1_x")

#: The built-in sweep of ``pipelines.sweep --demo``: Latin-hypercube points on the frontal default pulse (no
#: data needed) of four parameters of the default volunteer set, each over a range of factors on its value
#: in that set (:func:`demo_spec`), so the demo follows the set wherever an identification moves it.
DEMO = {"runs": 256, "seed": 2026, "batch": 64, "params": "volunteer.toml",
        "factors": {"damping.c_active": ([0.5, 2.0], "log"), "muscle.k_reflex": ([0.5, 2.0], "log"),
                    "muscle.k_tone": ([0.5, 1.5], "linear"), "damping.t_delay": ([0.6, 1.6], "linear")}}


def demo_spec() -> dict:
    """The spec document of ``pipelines.sweep --demo`` (see :data:`DEMO`), ranges in the parameter file's
    units; a parameter the default set no longer has is the one-line error of any spec."""
    doc = load_toml(PARAMS_DIR / DEMO["params"])
    springs = load_toml(PARAMS_DIR / doc["springs"]) if isinstance(doc.get("springs"), str) else {}
    parameters = {}
    for key, (factors, scale) in DEMO["factors"].items():
        node, leaf, _ = _locate(key, doc, springs, Path("<demo>"), PARAMS_DIR / DEMO["params"])
        v = node[leaf]["value"] if isinstance(node[leaf], dict) else node[leaf]
        parameters[key] = {"range": [float(v) * f for f in factors], "scale": scale}
    return {"sweep": {"params": DEMO["params"], "cases": [FRONTAL_DEFAULT], "design": "lhs", "runs": DEMO["runs"],
                      "seed": DEMO["seed"], "batch": DEMO["batch"], "dt": 1e-4}, "parameters": parameters}


class SpecError(UserError):
    """A sweep spec that cannot be run: the message names the spec file and key."""


class Spec(NamedTuple):
    path: Path  # the spec file (or "<demo>")
    params: Path  # base parameter file
    doc: dict  # its parsed document
    springs_doc: dict  # its spring file's parsed document
    cases: tuple
    data: str | None
    design: str
    runs: int | None
    seed: int | None
    batch: int
    dt: float
    peaks: tuple
    parameters: dict  # dotted path -> {"values" | "range", "scale", "points", "unit"}


class Prepared(NamedTuple):
    """How one case is run and scored. base: the T1 motion (BaseMotion); passive_adjust: the case's change
    to a parameter set (e.g. the frontal reflex clock starts with the pulse); score_fn(t, channels, q0s) ->
    [{response name: ISO/TS 18571 R}, ...] for many runs on one time grid t at once (one lockstep rating
    pass, hn_pin.runner.score_many), channels [{code: (n_t,)}, ...], q0s each run's initial full
    configuration (score_fn None where there are no test data: rated against the nominal run instead);
    settings: keyword arguments of simulate_batch (tone, initial, t_end); codes: the channel codes score_fn
    reads."""
    base: object
    passive_adjust: Callable
    score_fn: Callable | None
    settings: dict
    codes: tuple


# --- the spec ------------------------------------------------------------------------------------------

def load_spec(path) -> Spec:
    """Read and check a sweep spec file (see the module docstring)."""
    path = Path(path)
    try:
        doc = load_toml(path, what="sweep spec")
    except UserError as exc:
        raise SpecError(str(exc)) from None
    return spec_from_doc(doc, path)


def spec_from_doc(doc: dict, path) -> Spec:
    path = Path(path)
    sw = doc.get("sweep")
    if not isinstance(sw, dict):
        raise SpecError(f"{path}: [sweep]: missing section (params, cases, design, ...)")
    known = {"params", "cases", "data", "design", "runs", "trajectories", "seed", "batch", "dt", "peaks"}
    for k in sw:
        if k not in known:
            raise SpecError(f"{path}: [sweep] {k}: unknown key; expected one of {', '.join(sorted(known))}")
    p = sw.get("params")
    if not isinstance(p, str):
        raise SpecError(f"{path}: [sweep] params: expected the base parameter file (a string)")
    params = (path.parent / p) if (path.parent / p).is_file() else PARAMS_DIR / p
    if not params.is_file():
        raise SpecError(f"{path}: [sweep] params: no file '{p}' next to the spec or in {PARAMS_DIR}")
    pdoc = load_toml(params)
    springs = pdoc.get("springs")
    if not isinstance(springs, str):
        raise SpecError(f"{path}: [sweep] params: '{params}' names no spring file (top-level 'springs')")
    springs_doc = load_toml(params.parent / springs)
    cases = sw.get("cases", [FRONTAL_DEFAULT])
    if not isinstance(cases, list) or not cases or not all(isinstance(c, str) for c in cases):
        raise SpecError(f"{path}: [sweep] cases: expected a non-empty list of case ids")
    for c in cases:
        if c != FRONTAL_DEFAULT and (not c or "/" in c or c.startswith(".")):
            raise SpecError(f"{path}: [sweep] cases: '{c}' is not a case id; expected '{FRONTAL_DEFAULT}' or the "
                            "name of a case folder in the validation-data folder (e.g. " + ", ".join(DATA_CASES) + ")")
    design_name = sw.get("design", "grid")
    if design_name not in DESIGNS:
        raise SpecError(f"{path}: [sweep] design: '{design_name}'; expected one of {', '.join(DESIGNS)}")
    if design_name == "morris":
        if "runs" in sw:
            raise SpecError(f"{path}: [sweep] runs: a morris design is sized by trajectories = R "
                            "(R x (parameters + 1) runs), not runs")
        runs = _int(sw, "trajectories", path, 0)
    elif "trajectories" in sw:
        raise SpecError(f"{path}: [sweep] trajectories: only a morris design takes trajectories")
    else:
        runs = _int(sw, "runs", path, None if design_name == "grid" else 0)
    seed = _int(sw, "seed", path, 0) if "seed" in sw else None
    if design_name != "grid" and seed is None:
        raise SpecError(f"{path}: [sweep] seed: required for design '{design_name}' (reproducible points)")
    batch = _int(sw, "batch", path, 16)
    dt = sw.get("dt", 1e-4)
    if not isinstance(dt, (int, float)) or isinstance(dt, bool) or not (0 < dt <= 1e-3):
        raise SpecError(f"{path}: [sweep] dt: {dt!r}; expected an integration step in s, 0 < dt <= 1e-3")
    peaks = sw.get("peaks", list(DEFAULT_PEAKS))
    if not isinstance(peaks, list) or any(k not in chn.C for k in peaks):
        bad = next((k for k in peaks if k not in chn.C), peaks) if isinstance(peaks, list) else peaks
        raise SpecError(f"{path}: [sweep] peaks: unknown channel {bad!r}; expected names of hn_pin.channels.C")
    data = sw.get("data")
    if data is not None:
        data = str(path.parent / data)
    pars = doc.get("parameters")
    if not isinstance(pars, dict) or not pars:
        raise SpecError(f"{path}: [parameters]: missing; expected one [parameters.\"dotted.path\"] table per "
                        "parameter to vary")
    parameters = {}
    for key, t in pars.items():
        parameters[key] = _parameter(key, t, design_name, path, pdoc, springs_doc, params)
    _check_size(path, design_name, runs, parameters, cases)
    return Spec(path, params, pdoc, springs_doc, tuple(cases), data, design_name, runs, seed, batch, float(dt),
                tuple(peaks), parameters)


#: The most runs a sweep may have (all cases): every run's row is held in memory until results.csv is
#: written (a few kB each), and the design is built before the first run.
MAX_RUNS = 100_000


def _check_size(path, design_name, runs, parameters, cases) -> None:
    """SpecError naming the key that sizes the design if the sweep would exceed MAX_RUNS runs."""
    if design_name == "grid":
        per_case, key = math.prod(len(p["values"]) for p in parameters.values()), "[parameters] values / points"
    elif design_name == "morris":
        per_case, key = runs * (len(parameters) + 1), "[sweep] trajectories"
    else:
        per_case, key = runs, "[sweep] runs"
    if per_case * len(cases) > MAX_RUNS:
        raise SpecError(f"{path}: {key}: the design has {per_case * len(cases):.4g} runs ({per_case:.4g} per case, "
                        f"{len(cases)} case(s)); expected at most {MAX_RUNS} (split the sweep)")


def _int(table, key, path, default):
    v = table.get(key, default)
    if v is None:
        return None
    if not isinstance(v, int) or isinstance(v, bool) or v < 1:
        raise SpecError(f"{path}: [sweep] {key}: {v!r}; expected a positive integer")
    return v


def _parameter(key, t, design_name, path, pdoc, springs_doc, params):
    where = f'{path}: [parameters."{key}"]'
    if not isinstance(t, dict):
        raise SpecError(f"{where}: expected a table (values = [...] or range = [lo, hi])")
    unit = _locate(key, pdoc, springs_doc, path, params)[2]
    for k in t:
        if k not in ("values", "range", "scale", "points"):
            raise SpecError(f"{where} {k}: unknown key; expected values, range, scale or points")
    scale = t.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise SpecError(f"{where} scale: '{scale}'; expected 'linear' or 'log'")
    out = {"scale": scale, "unit": unit}
    if "values" in t:
        v = t["values"]
        if design_name != "grid":
            raise SpecError(f"{where} values: only a grid takes values; design '{design_name}' needs range = [lo, hi]")
        if not isinstance(v, list) or not v or not all(_number(x) for x in v):
            raise SpecError(f"{where} values: expected a non-empty list of numbers (in {unit or 'the file’s unit'})")
        out["values"] = [float(x) for x in v]
        return out
    r = t.get("range")
    if not (isinstance(r, list) and len(r) == 2 and all(_number(x) for x in r) and r[0] <= r[1]):
        raise SpecError(f"{where} range: expected [lo, hi] with lo <= hi (in {unit or 'the file’s unit'})")
    if scale == "log" and r[0] <= 0:
        raise SpecError(f"{where} range: a log scale needs lo > 0")
    out["range"] = [float(r[0]), float(r[1])]
    if design_name == "grid":
        n = t.get("points")
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise SpecError(f"{where} points: a grid over a range needs points = N (a positive integer)")
        out["values"] = [float(v) for v in (np.geomspace(*r, n) if scale == "log" else np.linspace(*r, n))]
    return out


def _number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _locate(key, pdoc, springs_doc, spec_path, params):
    """(container, leaf key, unit) of a dotted path: into the spring document for joints.*, else the
    parameter document. Raises SpecError naming the spec file and the key."""
    parts = key.split(".")
    doc, fname = pdoc, params.name
    if parts[0] == "joints" and len(parts) >= 2:
        doc, fname = springs_doc, str(pdoc.get("springs"))
        try:
            parts = ["joints", level(parts[1]).joint] + parts[2:]
        except (ValueError, KeyError, UserError):
            pass  # left as written: reported below as unknown
    node = doc
    for i, p in enumerate(parts[:-1]):
        if not isinstance(node, dict) or p not in node or not isinstance(node[p], dict):
            raise SpecError(f'{spec_path}: [parameters."{key}"]: no table \'{".".join(parts[:i + 1])}\' in {fname}')
        node = node[p]
    leaf = parts[-1]
    if leaf not in node:
        raise SpecError(f'{spec_path}: [parameters."{key}"]: no key \'{key}\' in {fname}; expected one of '
                        f'{", ".join(sorted(node))}')
    v = node[leaf]
    if isinstance(v, dict) and _number(v.get("value")):
        return node, leaf, v.get("unit")
    if _number(v):
        return node, leaf, None
    raise SpecError(f'{spec_path}: [parameters."{key}"]: \'{key}\' in {fname} is not a number or a quantity '
                    '{value, unit, source}')


# --- the runs ------------------------------------------------------------------------------------------

def design(spec: Spec) -> list[dict]:
    """The parameter points: a list of {dotted path: value}, in the spec's parameter order."""
    keys = list(spec.parameters)
    if spec.design == "grid":
        return [dict(zip(keys, combo)) for combo in itertools.product(*(spec.parameters[k]["values"] for k in keys))]
    points = []
    for row in unit_design(spec):
        pt = {}
        for k, x in zip(keys, row):
            lo, hi = spec.parameters[k]["range"]
            pt[k] = float(np.exp(np.log(lo) + x * (np.log(hi) - np.log(lo))) if spec.parameters[k]["scale"] == "log"
                          else lo + x * (hi - lo))
        points.append(pt)
    return points


def unit_design(spec: Spec) -> np.ndarray:
    """(runs, parameters) points in the unit cube of a random, lhs or morris design (each column then maps
    to its parameter's range, on a log scale where the spec says so). Morris: ``spec.runs`` trajectories
    of SALib's sampler on a grid of MORRIS_LEVELS levels, rows in trajectory order (k + 1 rows each)."""
    k = len(spec.parameters)
    if spec.design == "random":
        return np.random.default_rng(spec.seed).random((spec.runs, k))
    if spec.design == "lhs":
        return latin_hypercube(spec.runs, k, spec.seed)
    if spec.design == "morris":
        from SALib.sample import morris
        return morris.sample(morris_problem(spec), spec.runs, num_levels=MORRIS_LEVELS, seed=spec.seed)
    raise ValueError(f"no unit design for a {spec.design} design")


def latin_hypercube(n: int, d: int, seed: int | None) -> np.ndarray:
    """(n, d) points of a random Latin hypercube in the unit cube (McKay, Beckman, Conover 1979,
    Technometrics 21:239): each column holds one point in each of the n strata [i/n, (i+1)/n), in a random
    order, at a uniform random place inside its stratum. numpy's seeded generator, so the same seed gives
    the same points. (scipy.stats.qmc.LatinHypercube draws the same kind of design, but importing
    scipy.stats costs a sweep some 0.7-1 s of start-up, with the second core idle: issue 16.)"""
    rng = np.random.default_rng(seed)
    strata = np.argsort(rng.random((d, n)), axis=1).T  # column j: a random permutation of 0 .. n-1
    return (strata + rng.random((n, d))) / n


def morris_problem(spec: Spec) -> dict:
    """SALib's problem of a spec: its parameters over the unit cube (their ranges are mapped by design())."""
    return {"num_vars": len(spec.parameters), "names": list(spec.parameters), "bounds": [[0.0, 1.0]] * len(spec.parameters)}


def _copy_doc(node):
    """A copy of a parsed TOML document: its tables and arrays copied, its leaves (str, numbers, bool, dates:
    immutable) shared. copy.deepcopy's memo and dispatch made it a few ms of every sweep run."""
    if isinstance(node, dict):
        return {k: _copy_doc(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_copy_doc(v) for v in node]
    return node


def variant_passive(spec_path, params, doc, springs_doc, point: dict):
    """The parameter set of one point: copies of the documents with the point's values, built by
    passive_from_doc (its checks apply: a refused value raises its ParamError)."""
    doc, springs_doc = _copy_doc(doc), _copy_doc(springs_doc)
    for key, value in point.items():
        node, leaf, _ = _locate(key, doc, springs_doc, spec_path, Path(params))
        if isinstance(node[leaf], dict):
            node[leaf]["value"] = float(value)
        else:
            node[leaf] = float(value)
    return passive_from_doc(doc, params, springs_doc)


@functools.lru_cache(maxsize=8)
def prepare(case_id: str, data_dir, dt: float = 1e-4) -> Prepared:
    """How case `case_id` is driven and scored: the case folder DATA/case_id (any case in the validation-data
    layout; its [case] direction picks the frontal or cadaver kind) or ``frontal-default`` (the frontal
    kind's embedded pulse, no data), built by hn_pin.runner exactly as its pipeline builds it. Cached per
    process (a Dask worker prepares each case once)."""
    from . import runner
    from .cases import load_case_reference, parse_reference

    if case_id == FRONTAL_DEFAULT:
        case, kind = None, "frontal"
    else:
        _case_folder(data_dir, parse_reference(case_id)[0])
        case = load_case_reference(data_dir, case_id)   # ID, ID[T1,T2] or ID[-T] (leave-one-out)
        kind = runner.kind_of(case)
    setup = runner.build(case, kind, dt=dt)

    def adjust(p):
        return runner.case_reflex(p, setup.settings)
    settings = {"tone": setup.tone, "initial": setup.initial, "t_end": setup.t_end, "contact": setup.contact,
                "muscles": setup.muscles}
    if case is None:
        return Prepared(setup.base, adjust, None, settings, ())

    def score(t, channels, q0s):
        runs = [SimpleNamespace(t=t, channels=ch, q0=q0, warnings=[], settings={}) for ch, q0 in zip(channels, q0s)]
        return [{k: v["iso18571"] for k, v in s["channels"].items()} for s in runner.score_many(setup, runs)]
    return Prepared(setup.base, adjust, score, settings, runner.needed_codes(setup))


def _q0(base, qn0) -> np.ndarray:
    """The full initial configuration (T1 x, z, pitch, then the neck) of a run of `base` whose neck starts at qn0."""
    return np.concatenate([base(base.t0)[0], qn0])


def _case_folder(data_dir, case_id):
    from .io import DataError
    if data_dir is None:
        raise SpecError(f"case '{case_id}' needs the validation data: give [sweep] data, --data or $HN_PIN_DATA")
    folder = Path(data_dir) / case_id
    if not folder.is_dir():
        raise DataError(f"no case folder '{case_id}' in the validation-data folder", path=data_dir)
    return folder


def run_task(task: dict) -> list[dict]:
    """One Dask task: a batch of runs of one case. task: case, data, dt, spec_path, params, doc,
    springs_doc, points [(run, {path: value}), ...], peaks and optionally threads (the batch engine's, default
    all CPUs; 1 on a Dask worker, which is one thread of one core). A case without test data is rated
    against its nominal run (:func:`nominal_run`, made here once per process). Returns one row per run (a
    dict: run, case, the parameters, the ratings, peaks, criteria, error)."""
    from .batch import simulate_batch
    from .criteria import summary

    prep = prepare(task["case"], task["data"], task["dt"])
    nominal = nominal_run(task) if prep.score_fn is None else None
    rows, passives, live = [], [], []
    for run, point in task["points"]:
        row = {"run": run, "case": task["case"], **point, "error": ""}
        try:
            passives.append(prep.passive_adjust(variant_passive(task["spec_path"], task["params"], task["doc"],
                                                                task["springs_doc"], point)))
            live.append(len(rows))
        except UserError as exc:
            row["error"] = f"parameters: {exc}"
        rows.append(row)
    peaks = {k: chn.C[k] for k in task["peaks"]}
    codes = sorted(set(prep.codes) | set(peaks.values()) | {chn.C[k] for k in _CRITERIA_CODES}
                   | ({chn.C[k] for k in NOMINAL_CODES} if nominal is not None else set()))
    if passives:
        res = simulate_batch(prep.base, passives, codes=codes, dt=task["dt"], threads=task.get("threads"),
                             **prep.settings)
        done = []  # (row, channels, q0) of the runs that simulated
        for i, r in enumerate(live):
            if res.errors[i] is not None:
                rows[r]["error"] = res.errors[i]
            else:
                done.append((rows[r], {c: res.channels[c][i] for c in codes}, _q0(prep.base, res.q[i, 0])))
        for (row, ch, _), iso in zip(done, _ratings(prep, nominal, res.t, done)):
            if isinstance(iso, str):
                row["error"] = iso
                continue
            try:
                row.update(iso)
                mean_key = "iso_mean" if prep.score_fn is not None else "iso_vs_nominal_mean"
                row[mean_key] = float(np.mean(list(iso.values())))
                for k, c in peaks.items():
                    j = int(np.argmax(np.abs(ch[c])))
                    row[f"peak_{k}_{_unit(c)}"] = float(ch[c][j])
                crit = summary(ch, res.t)
                row.update({k: crit[k] for k in CRITERIA})
            except (ValueError, UserError, FloatingPointError) as exc:
                row["error"] = f"scoring: {exc}"
    return rows


def _ratings(prep, nominal, t, done) -> list:
    """The ISO/TS 18571 columns of every simulated run ``(row, channels, q0)`` in `done`, all rated in one
    lockstep pass: against the case's test data (prep.score_fn) or against the nominal run. Should that
    pass refuse some run, each run is rated alone, so the refusal lands in that run's row ("scoring: ...")
    and the others keep theirs (the same numbers either way)."""
    from .scoring import iso18571_many

    def rate(batch):
        if prep.score_fn is not None:
            got = prep.score_fn(t, [ch for _, ch, _ in batch], [q0 for _, _, q0 in batch])
            return [{f"iso_{k}": v for k, v in g.items()} for g in got]
        items = [(nominal["t"], nominal["channels"][chn.C[k]], t, ch[chn.C[k]], None, None)
                 for _, ch, _ in batch for k in NOMINAL_CODES]
        rs = iter(iso18571_many(items))
        return [{f"iso_vs_nominal_{k}": next(rs)["R"] for k in NOMINAL_CODES} for _ in batch]

    if not done:
        return []
    try:
        return rate(done)
    except (ValueError, UserError, FloatingPointError):
        out = []
        for one in done:
            try:
                out += rate([one])
            except (ValueError, UserError, FloatingPointError) as exc:
                out.append(f"scoring: {exc}")
        return out


def _unit(code):
    return chn.CHANNELS[code][1].replace("/", "_per_").replace("^", "").replace(".", "")


#: The nominal runs this process has made (:func:`nominal_run`), by case, data, step and base documents: one
#: per sweep a worker serves, which the sweep's tasks share.
NOMINAL_RUNS: dict = {}


def nominal_run(task: dict) -> dict:
    """The run of the unmodified base parameter set (task's doc and springs_doc) on the task's case, the
    reference of the ``iso_vs_nominal_*`` ratings ({"t", "channels"}): made once per process and kept, so
    each worker of a sweep makes it once and the client makes none. Raises SpecError if it fails."""
    import json

    from .batch import simulate_batch
    key = (task["case"], task["data"], task["dt"], task["params"],
           json.dumps([task["doc"], task["springs_doc"]], sort_keys=True, default=str))
    if key not in NOMINAL_RUNS:
        prep = prepare(task["case"], task["data"], task["dt"])
        passive = prep.passive_adjust(passive_from_doc(task["doc"], task["params"], task["springs_doc"]))
        codes = [chn.C[k] for k in NOMINAL_CODES]
        res = simulate_batch(prep.base, [passive], codes=codes, dt=task["dt"], threads=task.get("threads"),
                             **prep.settings)
        if res.errors[0] is not None:
            raise SpecError(f"{task['spec_path']}: the nominal run ({task['params']}) failed: {res.errors[0]}")
        NOMINAL_RUNS[key] = {"t": res.t, "channels": {c: res.channels[c][0] for c in codes}}
    return NOMINAL_RUNS[key]
