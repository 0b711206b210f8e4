"""A validation case: a folder holding ``case.toml`` and its channel CSVs, checked on load.

Layout (as in the validation data): ``case.toml`` lists channel names under ``[channels] inputs`` and
``responses``; each name is a file ``inputs/NAME.csv``, ``channels/NAME.csv`` or ``corridors/NAME.csv``.

* inputs/ and channels/ hold "runs": ``time_s`` then one column per test (SI units) -> :class:`Runs`.
  All runs channels in one folder share one time vector and one set of test columns (a single column
  named after the channel itself, like Stemper's ``t1_ax``, is one pulse and exempt from the latter).
  If ``[case] tests`` is given, the test columns must be exactly those.
* corridors/ hold digitized polygons ``time_s,value`` whose time runs back and forth -> :class:`Corridor`.
* or an ISO-MME data set (``[isomme] dataset``, a folder or .mme file relative to the case folder) gives a
  channel named in ``[isomme] channels`` (name -> 16-character ISO code): a :class:`Runs` with one test
  named after the data set's test number (the .mme file's stem), as a one-test CSV column gives it.

Values are checked against :data:`UNIT_RULES`, so a file in mm, degrees or mm/s² is rejected, unless
case.toml's ``[units]`` declares the unit (:data:`UNITS`): then it is converted to SI on load.

The schema (docs/cases.md): ``[case]``, ``[channels]``, ``[units]``, ``[input]``, ``[measured]`` and
``[responses.NAME]`` declare everything a run needs; :func:`resolve` turns a loaded case and a kind
("frontal", "cadaver") into a :class:`Spec`, the kind's defaults (:data:`KIND_DEFAULTS`,
:data:`DEFAULT_RESPONSES`, :data:`DERIVED_RESPONSES`) filling in what the file leaves unsaid; unknown
tables or keys are errors. :func:`seed_case_status` lists the seed's non-public cases.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import isomme, resources
from .checks import t1_angle_deg
from .io import TIME, DataError, read_csv
from .names import GRAVITY, MUSCLE_MODE_BY_SUBJECT, MUSCLE_MODES
from .params import load_toml

__all__ = ["Axis", "CONTACT_BY_SUBJECT", "Case", "Corridor", "DEFAULT_CASE_ID", "DEFAULT_RESPONSES", "DERIVED_RESPONSES", "KIND_DEFAULTS", "KIND_DIRECTION", "Runs", "SEED_CASES",
           "Spec", "UNITS", "UNIT_RULES", "check_impact_velocity", "contact_by_default", "load_case", "resolve",
           "seed_case_status", "subject_by_default"]

FOLDERS = ("inputs", "channels", "corridors")  # looked up in this order
ISOMME_GROUP = "[isomme]"  # the channels of the ISO-MME data set share one time vector, like a folder's
CORRIDOR_FOLDER = "corridors"

#: Unit sanity, by channel name: (regex, quantity, SI unit, largest plausible |value|, what more suggests);
#: the first rule whose regex matches a channel applies. Bounds sit well above these tests and well
#: below the same data in the wrong unit:
#: segmental angle 0.6 rad (34 deg, about twice a cervical segment's range of motion; Stemper's
#: corridors reach 0.32 rad; in degrees any segment rotating more than 0.6 deg trips);
#: displacement 2 m (NBDL head_x peaks at 0.33 m; in mm it would read hundreds);
#: head or T1 angle 2.5 rad (143 deg, beyond the head's anatomical range relative to T1 or the ground in a
#: seated test; NBDL head_pitch peaks at 1.63 rad; in degrees any angle above 2.5 deg trips);
#: linear acceleration 5000 m/s² ≈ 510 g (head/T1 peaks here ≤ 377 m/s², one noise spike in NBDL
#: t1_az reaches 1059 m/s², so ≈ 5x margin; in mm/s² any pulse above 5 m/s² trips; a pulse in g is
#: caught by the impact-velocity check, :func:`check_impact_velocity`);
#: angular acceleration 20000 rad/s² (NBDL head_alpha peaks at 2342 rad/s²; in deg/s², ×57.3, any
#: peak above 350 rad/s² trips).
UNIT_RULES = (
    (r"^c\d_c\d_angle", "angle", "rad", 0.6, "beyond a cervical segment's anatomical range: looks like degrees, "
     "expected radians"),
    (r"_[xz]$|retraction", "displacement", "m", 2.0, "looks like millimetres, expected metres"),
    (r"_pitch$|angle", "angle", "rad", 2.5, "beyond the head's anatomical range: looks like degrees, expected "
     "radians"),
    (r"_a[xz]$", "acceleration", "m/s²", 5000.0, "beyond 510 g: looks like mm/s² (expected m/s²), or not a "
     "crash pulse a head and neck survive"),
    (r"_alpha$", "angular acceleration", "rad/s²", 20000.0, "looks like deg/s², expected rad/s²"),
)
#: Units a case may declare per channel in its ``[units]`` table: unit -> (quantity, factor to SI). Values
#: in a declared non-SI unit are converted on load; a unit of the wrong quantity for the channel is an error.
UNITS = {
    "m": ("displacement", 1.0), "mm": ("displacement", 1e-3),
    "rad": ("angle", 1.0), "deg": ("angle", math.pi / 180),
    "m/s": ("velocity", 1.0), "rad/s": ("angular velocity", 1.0), "deg/s": ("angular velocity", math.pi / 180),
    "m/s^2": ("acceleration", 1.0), "m/s²": ("acceleration", 1.0), "g": ("acceleration", GRAVITY),
    "mm/s^2": ("acceleration", 1e-3),
    "rad/s^2": ("angular acceleration", 1.0), "rad/s²": ("angular acceleration", 1.0),
    "deg/s^2": ("angular acceleration", math.pi / 180),
    "N": ("force", 1.0), "kN": ("force", 1e3), "N.m": ("moment", 1.0), "N·m": ("moment", 1.0),
}
#: An input pulse's largest velocity change may differ from [case] impact_velocity_m_s by this fraction
#: (Stemper's pulse: 2.39 m/s for 2.6 m/s stated, 8 %; the same pulse in g gives 0.24 m/s, 91 %).
IMPACT_VELOCITY_RTOL = 0.5
#: Impact tests last well under a second; a time column reaching past this (s) is in milliseconds.
TIME_BOUND_S = 10.0


@dataclass(frozen=True)
class Runs:
    """A channel recorded in one or more tests: ``time`` (s) and ``runs`` (test name → values, SI)."""

    name: str
    path: Path
    time: np.ndarray
    runs: dict[str, np.ndarray]
    #: the ISO-MME channel code the values were read from (``path`` is then the data set's .mme file); None
    #: for a CSV file
    code: str | None = None

    @property
    def tests(self) -> tuple[str, ...]:
        return tuple(self.runs)

    @property
    def is_single(self) -> bool:
        """True for one column named after the channel itself (one pulse, e.g. Stemper's t1_ax, not tests)."""
        return self.tests == (self.name,)

    def array(self) -> np.ndarray:
        """Values as an array of shape (n_time, n_tests)."""
        return np.column_stack(list(self.runs.values()))

    def mean(self) -> np.ndarray:
        """Mean across tests at each time (same unit as the channel)."""
        return self.array().mean(axis=1)

    def sd(self) -> np.ndarray:
        """Sample standard deviation (ddof=1) across tests at each time; zeros for a single test."""
        a = self.array()
        return a.std(axis=1, ddof=1) if a.shape[1] > 1 else np.zeros(len(self.time))


@dataclass(frozen=True)
class Corridor:
    """A digitized corridor: points (``time`` s, ``value`` SI) in digitized order, time not monotonic."""

    name: str
    path: Path
    time: np.ndarray
    value: np.ndarray

    @property
    def is_polygon(self) -> bool:
        """False when time strictly increases, i.e. the file is a single curve (e.g. ``*_humm_average``)."""
        return not bool(np.all(np.diff(self.time) > 0))


@dataclass(frozen=True)
class Case:
    """A loaded case. ``meta`` is all of case.toml as parsed (``meta["case"]``, ``meta["source"]``, ...)."""

    id: str
    title: str
    direction: str
    folder: Path
    inputs: dict[str, Runs | Corridor]
    responses: dict[str, Runs | Corridor]
    meta: dict

    @property
    def path(self) -> Path:
        return self.folder / "case.toml"

    def channel(self, name: str) -> Runs | Corridor:
        """An input or response channel by name."""
        return {**self.inputs, **self.responses}[name]

    @property
    def tests(self) -> tuple[str, ...]:
        """Test names of the multi-test runs channels (empty if the case has none)."""
        chans = {**self.inputs, **self.responses}.values()
        return next((c.tests for c in chans if isinstance(c, Runs) and not c.is_single), ())


def with_tests(case: Case, keep) -> Case:
    """The case restricted to the tests ``keep`` (for leave-one-out cross-validation): every channel
    recorded per test keeps only those tests' columns, so that its mean (the input pulse, the reference)
    and SD are those of the kept tests; one-column channels (a single pulse) and corridors are unchanged.
    The id and title say which tests, e.g. ``nbdl-15g-frontal[1635]``. Raises DataError for a test the
    case does not have, or for no test at all."""
    keep = list(dict.fromkeys(keep))
    if not case.tests:
        raise DataError("the case has no per-test channels to choose tests from", path=case.path)
    bad = [t for t in keep if t not in case.tests]
    if bad or not keep:
        raise DataError(f"test {bad[0]!r} is not one of the case's tests {list(case.tests)}" if bad else
                        f"no test left (expected some of {list(case.tests)})", path=case.path)

    def cut(ch):
        if isinstance(ch, Runs) and not ch.is_single:
            return replace(ch, runs={t: ch.runs[t] for t in keep})
        return ch
    label = ",".join(keep)
    return replace(case, id=f"{case.id}[{label}]", title=f"{case.title} (tests {label})",
                               inputs={k: cut(v) for k, v in case.inputs.items()},
                               responses={k: cut(v) for k, v in case.responses.items()})


def parse_reference(ref: str) -> tuple[str, tuple[str, ...], bool]:
    """A case reference ``ID``, ``ID[T1,T2]`` (those tests only) or ``ID[-T1,-T2]`` (all tests but those):
    (id, tests, leave_out). Raises DataError for a malformed reference."""
    m = re.fullmatch(r"([A-Za-z0-9_.-]+)(?:\[([^\]]*)\])?", ref)
    if not m:
        raise DataError(f"case {ref!r}: expected ID, ID[TEST,...] or ID[-TEST,...]")
    if m.group(2) is None:
        return m.group(1), (), False
    items = [x.strip() for x in m.group(2).split(",")]
    out = {x.startswith("-") for x in items}
    if not items or any(not x.lstrip("-") for x in items) or len(out) != 1:
        raise DataError(f"case {ref!r}: expected tests all kept (ID[T1,T2]) or all left out (ID[-T1,-T2])")
    return m.group(1), tuple(x.lstrip("-") for x in items), out.pop()


def load_case_reference(data_dir, ref: str) -> Case:
    """The case of a reference (:func:`parse_reference`) in the validation-data folder ``data_dir``."""
    case_id, tests, leave_out = parse_reference(ref)
    folder = Path(data_dir) / case_id
    if not folder.is_dir():
        raise DataError(f"no case folder '{case_id}' in the validation-data folder", path=data_dir)
    case = load_case(folder)
    if not tests:
        return case
    bad = [t for t in tests if t not in case.tests]
    if bad:
        raise DataError(f"case {ref!r}: test {bad[0]!r} is not one of its tests {list(case.tests)}", path=case.path)
    return with_tests(case, [t for t in case.tests if (t not in tests) == leave_out])


def load_case(folder) -> Case:
    """Load and check the case in ``folder``; raises :class:`DataError` naming the file at fault."""
    folder = Path(folder)
    toml = folder / "case.toml"
    if not toml.is_file():
        raise DataError(f"no case.toml here (expected {toml})", path=folder)
    meta = load_toml(toml, error=lambda p, message: DataError(message, path=p), what="case file")
    head = {k: _key(meta, toml, "case", k, str) for k in ("id", "title", "direction")}
    roles = {r: _key(meta, toml, "channels", r, list) for r in ("inputs", "responses")}
    seen: set[str] = set()
    for role, names in roles.items():
        for n in names:
            if not isinstance(n, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", n):
                raise DataError(f"[channels] {role}: bad channel name {n!r} (expected a file stem)", path=toml)
            if n in seen:
                raise DataError(f"[channels] {role}: channel {n!r} is listed twice", path=toml)
            seen.add(n)

    _check_tables(meta, toml)
    units = meta.get("units", {})
    for name, unit in units.items():
        if name not in seen:
            raise DataError(f"[units] {name}: no such channel in [channels] (expected one of {sorted(seen)})", path=toml)
        if unit not in UNITS:
            raise DataError(f"[units] {name} = {unit!r}: unknown unit (expected one of {', '.join(UNITS)})", path=toml)
    listed_tests = meta["case"].get("tests")
    iso = _isomme_table(meta, toml, seen, units)
    first: dict[tuple[str, bool], Runs] = {}  # per folder, for time and for tests: the channel to match
    loaded = {}
    for role, names in roles.items():
        loaded[role] = {}
        for name in names:
            tried = [folder / d / f"{name}.csv" for d in FOLDERS]
            found = [p for p in tried if p.is_file()]
            if name in iso["channels"]:
                if found:
                    raise DataError(f"[isomme] channels: channel {name!r} is given by the ISO-MME data set and "
                                    f"also by {found[0]} (expected one source)", path=toml)
                ch, group = _read_isomme(name, iso, toml), ISOMME_GROUP
            else:
                folders = [p for p in tried if p.is_dir()]
                if not found and folders:
                    raise DataError(f"[channels] {role}: channel {name!r}: {folders[0]} is a folder, expected a CSV "
                                    "file", path=toml)
                if len(found) != 1:
                    what = "found in none of" if not found else "ambiguous, found in several of"
                    more = " (nor named in [isomme] channels)" if iso["channels"] or iso["dataset"] else ""
                    raise DataError(f"[channels] {role}: channel {name!r} {what}: {', '.join(map(str, tried))}"
                                    f"{more}", path=toml)
                path = found[0]
                ch = _read_corridor(name, path) if path.parent.name == CORRIDOR_FOLDER else _read_runs(name, path)
                ch, group = _declared_unit(ch, units.get(name), toml), path.parent.name
            _check_units(ch)
            if isinstance(ch, Runs):
                _check_same_time(first.setdefault((group, False), ch), ch)
                ref = ch if ch.is_single else first.setdefault((group, True), ch)
                if ref is not ch:
                    _check_same_tests(ref, ch)
                elif not ch.is_single and listed_tests is not None and list(ch.tests) != list(listed_tests):
                    odd = next((a for a in ch.tests if a not in listed_tests), ch.tests[0])
                    raise DataError(f"test columns {list(ch.tests)} differ from [case] tests {list(listed_tests)} "
                                    f"in {toml}", **_where(ch, odd, None))
            loaded[role][name] = ch
    return Case(**head, folder=folder, inputs=loaded["inputs"], responses=loaded["responses"], meta=meta)


def _isomme_table(meta: dict, toml: Path, listed: set[str], units: dict) -> dict:
    """case.toml's [isomme] table checked: {"dataset": Path or None, "channels": {name: CODE}}."""
    tbl = meta.get("isomme")
    if tbl is None:
        return {"dataset": None, "channels": {}}
    for k in ("dataset", "channels"):
        if k not in tbl:
            raise DataError(f"[isomme] {k}: missing (expected dataset = \"FOLDER or FILE.mme\" and channels = "
                            "{ NAME = \"16-character ISO code\", ... })", path=toml)
    ds = tbl["dataset"]
    if not isinstance(ds, str) or not ds:
        raise DataError(f"[isomme] dataset is {ds!r}, expected a folder or .mme file relative to the case folder",
                        path=toml)
    path = toml.parent / ds
    if not path.exists():
        raise DataError(f"[isomme] dataset = {ds!r}: no such ISO-MME data set ({path} does not exist)", path=toml)
    chans = tbl["channels"]
    if not isinstance(chans, dict) or not chans:
        raise DataError(f"[isomme] channels is {chans!r}, expected a table NAME = \"16-character ISO code\"",
                        path=toml)
    codes = {}
    for name, code in chans.items():
        if name not in listed:
            raise DataError(f"[isomme] channels.{name}: no such channel in [channels] (expected one of "
                            f"{sorted(listed)})", path=toml)
        if not (isinstance(code, str) and re.fullmatch(r"[0-9A-Za-z]{16}", code)):
            raise DataError(f"[isomme] channels.{name} is {code!r}, expected a 16-character ISO-MME channel code "
                            "(letters and digits, e.g. '11THSP0000GRACX0')", path=toml)
        if name in units:
            raise DataError(f"[units] {name}: the channel is read from the ISO-MME data set, whose channel file "
                            "states its unit (expected no [units] entry)", path=toml)
        codes[name] = code.upper()
    try:
        mme = isomme.mme_file(path)
    except isomme.IsoMmeError as e:
        raise DataError(f"[isomme] dataset = {ds!r}: {e}", path=toml) from None
    return {"dataset": path, "mme": mme, "test": mme.stem, "channels": codes}


def _read_isomme(name: str, iso: dict, toml: Path) -> Runs:
    """Channel ``name`` read from the case's ISO-MME data set: a one-test :class:`Runs` in SI, after checking
    that the channel file's unit is of the quantity the channel's name implies."""
    code = iso["channels"][name]
    try:
        ch = isomme.read_channels(iso["dataset"], [code])[code]
    except isomme.IsoMmeError as e:
        raise DataError(f"[isomme] channels.{name} = {code!r}: {e}", path=toml) from None
    quantity = UNITS.get(ch.unit, (None,))[0]
    rule = next((r for r in UNIT_RULES if re.search(r[0], name)), None)
    if quantity is None or (rule is not None and rule[1] != quantity):
        expected = f"a unit of {rule[1]} such as {rule[2]!r}" if rule else f"one of {', '.join(UNITS)}"
        raise DataError(f"[isomme] channels.{name} = {code!r}: the data set gives it in {ch.unit!r}, expected "
                        f"{expected}", path=toml)
    return Runs(name, iso["mme"], ch.t, {iso["test"]: ch.values}, code=code)


def _where(ch, column, k) -> dict:
    """DataError's location of sample k (0-based; None: the header) of column ``column`` of a channel: the
    CSV file's column and line, or the ISO-MME channel (its code) in the data set."""
    if getattr(ch, "code", None) is not None:
        return {"path": ch.path, "column": f"{ch.code} sample {k + 1}" if k is not None else ch.code}
    return {"path": ch.path, "column": column, "line": 1 if k is None else k + 2}


def _declared_unit(ch, unit, toml: Path):
    """The channel converted to SI from the unit case.toml's [units] declares for it (if any), after checking
    that the unit's quantity is the one the channel's name implies."""
    if unit is None:
        return ch
    quantity, factor = UNITS[unit]
    rule = next((r for r in UNIT_RULES if re.search(r[0], ch.name)), None)
    if rule is not None and rule[1] != quantity:
        raise DataError(f"[units] {ch.name} = {unit!r} is a unit of {quantity}, but the channel is a {rule[1]} "
                        f"(expected a unit such as {rule[2]!r})", path=toml)
    if factor == 1.0:
        return ch
    if isinstance(ch, Runs):
        return replace(ch, runs={k: v * factor for k, v in ch.runs.items()})
    return replace(ch, value=ch.value * factor)


def _key(meta: dict, toml: Path, table: str, key: str, kind: type):
    tbl = meta.get(table)
    value = tbl.get(key) if isinstance(tbl, dict) else None
    if not isinstance(value, kind):
        what = "missing" if value is None else f"is {value!r}"
        raise DataError(f"[{table}] {key} {what}, expected a {kind.__name__}", path=toml)
    return value


def _read_runs(name: str, path: Path) -> Runs:
    t = read_csv(path)
    if not t.columns:
        raise DataError("no data columns after time_s (expected one column per test)", path=path, column=TIME)
    return Runs(name, path, t.time, t.columns)


def _read_corridor(name: str, path: Path) -> Corridor:
    t = read_csv(path, increasing=False, min_rows=3)
    if list(t.columns) != ["value"]:
        raise DataError(f"columns {[TIME, *t.columns]}, expected exactly ['time_s', 'value']",
                        path=path, column=next((c for c in t.columns if c != "value"), "value"), line=1)
    _check_corridor_time(t.time, path)
    return Corridor(name, path, t.time, t.columns["value"])


#: A corridor polygon's time runs back over at least this share of its span (the return along the other bound).
POLYGON_RETURN = 0.5


def _check_corridor_time(time: np.ndarray, path: Path) -> None:
    """A corridor file is a curve (time strictly increasing, e.g. ``*_humm_average``) or a polygon traced
    forward along one bound and back along the other (its time runs back over at least POLYGON_RETURN of its
    span; digitizing jitter may turn it a few times more). Anything else, a curve with unsorted or duplicate
    times, is a DataError naming the first row out of order."""
    step = np.diff(time)
    if np.all(step > 0):
        return
    span = float(np.max(time) - np.min(time))
    back = float(np.sum(-step[step < 0]))
    if span > 0 and back >= POLYGON_RETURN * span:
        return
    k = int(np.argmax(step <= 0)) + 1
    what = "duplicate time" if step[k - 1] == 0 else "time goes backwards"
    raise DataError(f"{what}: {float(time[k])!r} s after {float(time[k - 1])!r} s, and time runs back over only "
                    f"{100 * back / span if span > 0 else 0:.0f} % of its span: expected a curve (time strictly "
                    "increasing) or a corridor polygon (forward along one bound, back along the other)",
                    path=path, column=TIME, line=k + 2)


def _check_units(ch: Runs | Corridor) -> None:
    cols = ch.runs if isinstance(ch, Runs) else {"value": ch.value}
    k = int(np.argmax(np.abs(ch.time)))
    if abs(ch.time[k]) > TIME_BOUND_S:
        raise DataError(f"time {ch.time[k]:g} s is beyond {TIME_BOUND_S:g} s: looks like milliseconds, "
                        "expected seconds", **_where(ch, TIME, k))
    for pattern, quantity, unit, bound, hint in UNIT_RULES:
        if re.search(pattern, ch.name):
            for col, v in cols.items():
                k = int(np.argmax(np.abs(v)))
                if abs(v[k]) > bound:
                    raise DataError(f"{quantity} {v[k]:g}: beyond ±{bound:g} {unit}, implausible for channel "
                                    f"{ch.name!r}; {hint}", **_where(ch, col, k))
            return


def _source(ch: Runs) -> str:
    """Where a channel's values come from: its CSV file, or the data set's .mme file and channel code."""
    return f"{ch.path} channel {ch.code}" if ch.code else str(ch.path)


def _check_same_time(ref: Runs, ch: Runs) -> None:
    both = f"{_source(ch)} vs {_source(ref)}"
    group = "of the ISO-MME data set" if ch.code else "in a folder"
    if len(ch.time) != len(ref.time):
        raise DataError(f"{len(ch.time)} samples vs {len(ref.time)} ({both}): expected one time vector "
                        f"for every channel {group}", **_where(ch, TIME, None))
    diff = np.abs(ch.time - ref.time)
    if diff.max() > 1e-9:
        k = int(np.argmax(diff > 1e-9))
        raise DataError(f"time {float(ch.time[k])!r} s vs {float(ref.time[k])!r} s ({both}): expected one "
                        f"time vector for every channel {group}", **_where(ch, TIME, k))


def _check_same_tests(ref: Runs, ch: Runs) -> None:
    both = f"{ch.path} vs {ref.path}"
    if ch.tests != ref.tests:
        odd = next((a for a in ch.tests if a not in ref.tests), None) or next(
            (a for a in ref.tests if a not in ch.tests), ch.tests[0])
        raise DataError(f"test columns {list(ch.tests)} vs {list(ref.tests)} ({both}): expected the same tests "
                        "in every channel of a folder", **_where(ch, odd, None))


# ------------------------------------------------------------------------------------------ the schema
#: Every table and key case.toml may hold (docs/cases.md explains each). [source] and [conventions] are
#: free text; everything else is checked, so a misspelt key is an error, not silently ignored.
TABLES = ("case", "source", "conventions", "channels", "units", "input", "measured", "responses", "isomme")
CASE_KEYS = ("id", "title", "direction", "subjects", "subject", "tests", "impact_velocity_m_s",
             "t1_inclination_deg", "initial_posture", "gravity", "t_end_s", "reflex_start", "chin_chest_contact",
             "muscles")
#: [case] chin_chest_contact's default by subject where the case does not describe its subjects (and for a
#: kind's embedded default): the volunteers are whole bodies (the chin meets the chest); Stemper's PMHS, the
#: cadaver kind's, are isolated head-neck complexes potted at T1 (no chest).
CONTACT_BY_SUBJECT = {"volunteer": True, "pmhs": False}
#: A [case] subjects text that describes an isolated head-neck specimen (no chest): "isolated", "head-neck
#: complex(es)".
ISOLATED = re.compile(r"\bisolated\b|\bhead[-\u2010-\u2013 ]?neck complex", re.I)


#: A [case] subjects text that names post-mortem subjects ("PMHS", "post-mortem", "cadaver(s|ic)") and one that
#: names volunteers: [case] subject's default where the case does not give it (:func:`subject_by_default`).
PMHS_TEXT = re.compile(r"\bPMHS\b|\bpost[-\u2010-\u2013 ]?mortem\b|\bcadaver", re.I)
VOLUNTEER_TEXT = re.compile(r"\bvolunteer", re.I)


def _subjects_text(subjects) -> str:
    """A [case] subjects value as one text (a list of texts read together; anything else: no text)."""
    if isinstance(subjects, list) and all(isinstance(x, str) for x in subjects):
        return "; ".join(subjects)
    return subjects if isinstance(subjects, str) else ""


def subject_by_default(subjects, kind_subject: str) -> str:
    """[case] subject's default: "pmhs" where the case's subjects text names post-mortem subjects and no
    volunteers (:data:`PMHS_TEXT`), "volunteer" where it names volunteers and no PMHS, else the kind's
    default `kind_subject` (a frontal case is a volunteer test, a rear one a PMHS test, unless it says)."""
    text = _subjects_text(subjects)
    pmhs, volunteer = PMHS_TEXT.search(text) is not None, VOLUNTEER_TEXT.search(text) is not None
    if pmhs != volunteer:
        return "pmhs" if pmhs else "volunteer"
    return kind_subject


def contact_by_default(subject: str, subjects) -> bool:
    """[case] chin_chest_contact's default: off for an isolated head-neck specimen (a [case] subjects text
    matching :data:`ISOLATED`), on for any other described subject (volunteers, and whole-body PMHS: a PMHS
    frontal sled test has a chest for the chin to meet), and by subject (:data:`CONTACT_BY_SUBJECT`) where
    the case does not describe its subjects (a text, or a list of texts read together)."""
    text = _subjects_text(subjects)
    if text.strip():
        return ISOLATED.search(text) is None
    return CONTACT_BY_SUBJECT[subject]


CHANNEL_KEYS = ("inputs", "responses")
INPUT_KEYS = ("x", "z", "pitch", "frame", "cfc", "after_end")
AXIS_KEYS = ("channel", "quantity")
MEASURED_KEYS = ("t1", "head", "head_point", "head_at")
HEAD_POINTS = ("head_cg", "oc", "head_point")
ISOMME_KEYS = ("dataset", "channels")
RESPONSE_KEYS = ("point", "at", "frame", "quantity", "direction", "channel", "data", "reference", "cfc",
                 "from_start", "window_s", "title")
DIRECTIONS = ("frontal", "rear")
SUBJECTS = ("volunteer", "pmhs")
POSTURES = ("neutral", "passive")
AXIS_QUANTITIES = {"x": ("acceleration", "displacement"), "z": ("acceleration", "displacement"),
                   "pitch": ("angular_acceleration", "angle")}
INPUT_FRAMES = ("ground", "t1")
AFTER_END = ("stop", "constant_velocity")
POINTS = ("head", "head_cg", "oc", "head_point", "t1", "upper_neck", "lower_neck")  # + vertebrae, levels
FRAMES = ("ground", "t1", "local", "none")
QUANTITIES = ("displacement", "angle", "velocity", "angular_velocity", "acceleration", "angular_acceleration",
              "force", "moment")
REFERENCES = ("band", "polygon", "curve")
RELATIVE_TO_T1 = "relative_to_t1"
CFC_CLASSES = (0, 60, 180, 600, 1000)

#: Where the NBDL head channels (head_x, head_z, head_pitch's point; head_ax, head_az) are, as [x, z] m in the
#: head frame from the head CG (x anterior, z superior at the neutral posture): the frontal kind's default
#: [measured] head_at. The distributor does not state the point (case.toml: "not stated by the distributor");
#: the data fix it: (1) the accelerations and the displacements are of one head-fixed point (the second
#: derivative of the head displacement relative to T1 matches the measured head acceleration relative to T1,
#: correlation 0.85-0.98 per run, and moving the acceleration's point away from the displacement's does not
#: improve it by more than 1 %); (2) taken as the head CG, the distributed path needs the distance from the
#: occipital condyles to T1 (131 mm in the model) to fall to 10-30 mm at peak flexion, which no neck does,
#: while a point 90 mm anterior of the CG keeps its minimum at 70-113 mm over the main flexion (t <= 0.2 s;
#: rms deviation from 131 mm over 0-0.25 s: 55 mm for the CG, 32 mm here; the best x is 0.09-0.10 m, the z
#: is weakly identified, -0.02 to +0.04 m within 1 mm of rms of each other). Primary sources: Ewing & Thomas (1972) instrumented the
#: head with a mouth mount (bite plate) and report kinematics of the head anatomical origin (between the
#: tragions, on the Frankfort plane) or of the mount (not re-read here: the NBDL reports were not at hand);
#: the head CG lies 22-43 mm above the Frankfort plane, almost exactly mid-sagittal (Beier et al. 1980, with
#: Ewing, Becker and Thomas), and near the tragion line fore-aft, so the anatomical origin would be within
#: about 50 mm of the CG and fit the data no better than the CG does; a mouth mount sits of order 80-100 mm
#: anterior of the tragion (an anatomical estimate, not a measured NBDL figure), which is where the data put
#: the point. Hence the mount's point, not the
#: anatomical origin: 0.09 m anterior, at the CG's height (the z the data identify best). tests/test_head_point.py
#: repeats the analysis on the data with the model geometry.
NBDL_HEAD_AT = (0.09, 0.0)
#: Largest |x|, |z| (m) of a [measured] head_at: a head-fixed point on or near the head.
HEAD_AT_BOUND = 0.3

#: The case folder (in the validation-data folder) each kind of case the shipped pipelines run is scored
#: against by default (hn_pin.runner.KINDS; here for the pipelines to find it before importing the runner).
DEFAULT_CASE_ID = {"frontal": "nbdl-15g-frontal", "cadaver": "stemper-2004-rear-2.6"}
#: The impact direction of each kind's cases (hn_pin.runner.KINDS; the generic runner's kind by direction).
KIND_DIRECTION = {"frontal": "frontal", "cadaver": "rear"}
#: The explicit defaults of the two kinds of case the shipped pipelines run: what a case.toml that says
#: nothing more than the shared NBDL and Stemper files means. Keys as in case.toml; a file's own value
#: always wins. "responses" as the end time means: the latest time of any response channel, rounded up
#: to the next millisecond.
KIND_DEFAULTS = {
    "frontal": {
        "case": {"subject": "volunteer", "t1_inclination_deg": 0.0, "initial_posture": "neutral", "gravity": True,
                 "reflex_start": "pulse"},
        "input": {"x": {"channel": "t1_ax", "quantity": "acceleration"},
                  "z": {"channel": "t1_z", "quantity": "displacement"},
                  "pitch": {"channel": "t1_pitch", "quantity": "angle"},
                  "frame": "ground", "cfc": 60, "after_end": "stop"},
        "measured": {"t1": {"x": "t1_x", "z": "t1_z", "pitch": "t1_pitch"},
                     "head": {"x": "head_x", "z": "head_z", "pitch": "head_pitch"}, "head_point": "head_point",
                     "head_at": list(NBDL_HEAD_AT)},
    },
    "cadaver": {
        "case": {"subject": "pmhs", "t1_inclination_deg": 0.0, "initial_posture": "neutral", "gravity": True,
                 "t_end_s": "responses"},
        "input": {"x": {"channel": "t1_ax", "quantity": "acceleration"}, "frame": "ground", "cfc": 60,
                  "after_end": "constant_velocity"},
        "measured": {},
    },
}
#: Default response entries by test-channel name (a ``_humm`` / ``_humm_average`` suffix is ignored):
#: applied to each listed response channel that case.toml's [responses] does not describe.
DEFAULT_RESPONSES = {
    "head_t1_angle": {"point": "head", "frame": "t1", "quantity": "angle", "from_start": True},
    "head_t1_retraction": {"point": "head_cg", "frame": "t1", "quantity": "displacement", "direction": "x"},
    "head_pitch": {"point": "head", "frame": "ground", "quantity": "angle"},
    "head_ax": {"point": "head_cg", "frame": "ground", "quantity": "acceleration", "direction": "x", "cfc": 60},
    "head_az": {"point": "head_cg", "frame": "ground", "quantity": "acceleration", "direction": "z", "cfc": 60},
    "head_alpha": {"point": "head", "frame": "ground", "quantity": "angular_acceleration", "cfc": 60},
}
#: With [measured] head and T1 channels, these responses compare the head relative to T1, the test values
#: computed from the measured sled-frame channels (data = "relative_to_t1").
DERIVED_RESPONSES = {
    "head_t1_angle": {"point": "head", "frame": "t1", "quantity": "angle", "data": RELATIVE_TO_T1},
    "head_t1_x": {"point": "head_cg", "frame": "t1", "quantity": "displacement", "direction": "x",
                  "data": RELATIVE_TO_T1},
    "head_t1_z": {"point": "head_cg", "frame": "t1", "quantity": "displacement", "direction": "z",
                  "data": RELATIVE_TO_T1},
}
SEGMENT_ANGLE = re.compile(r"(c\d_c\d)_angle")


@dataclass(frozen=True)
class Axis:
    """One driven T1 axis: the input channel and whether it is an acceleration or a displacement/angle."""

    channel: str
    quantity: str


@dataclass(frozen=True)
class Spec:
    """What a run of a case needs, resolved from case.toml and its kind's defaults (SI units).

    ``axes``: "x", "z", "pitch" -> :class:`Axis` (an absent axis does not move); ``frame``: "ground" or
    "t1" for the accelerations; ``cfc``: the input's SAE J211 class (0: unfiltered); ``after_end``:
    "stop" or "constant_velocity"; ``t_end``: s or None (the input's end); ``responses``: name -> the
    response's table (keys of :data:`RESPONSE_KEYS`, defaults applied); ``unscored``: listed response
    channels that no response uses, with why.
    """

    kind: str
    subject: str
    t1_inclination: float
    initial_posture: str
    gravity: bool
    reflex_start: str | float | None
    axes: dict
    frame: str
    cfc: int
    after_end: str
    t_end: float | None
    measured: dict
    responses: dict
    unscored: dict = field(default_factory=dict)
    #: the head-chest contact acts ([case] chin_chest_contact, default contact_by_default)
    contact: bool = False
    #: how a parameter set's Hill muscles act ([case] muscles: hn_pin.names.MUSCLE_MODES, default by subject)
    muscles: str = "active"


def _check_tables(meta: dict, toml: Path) -> None:
    def unknown(where, table, allowed):
        if not isinstance(table, dict):
            raise DataError(f"{where} is {table!r}, expected a table", path=toml)
        for k in table:
            if k not in allowed:
                raise DataError(f"{where}: unknown key {k!r} (allowed: {', '.join(allowed)})", path=toml)
    unknown("case.toml", meta, TABLES)
    unknown("[case]", meta.get("case", {}), CASE_KEYS)
    tests = meta.get("case", {}).get("tests")
    if tests is not None and not (isinstance(tests, list) and tests and all(isinstance(x, str) and x for x in tests)
                                  and len(set(tests)) == len(tests)):
        raise DataError(f"[case] tests is {tests!r}, expected a list of distinct test names (the test columns of "
                        'every runs file, e.g. ["nhtsa_1635", "nhtsa_1636"])', path=toml)
    unknown("[channels]", meta.get("channels", {}), CHANNEL_KEYS)
    unknown("[input]", meta.get("input", {}), INPUT_KEYS)
    for ax in ("x", "z", "pitch"):
        if ax in meta.get("input", {}):
            unknown(f"[input] {ax}", meta["input"][ax], AXIS_KEYS)
    unknown("[measured]", meta.get("measured", {}), MEASURED_KEYS)
    unknown("[isomme]", meta.get("isomme", {}), ISOMME_KEYS)
    for name, r in meta.get("responses", {}).items():
        unknown(f"[responses.{name}]", r, RESPONSE_KEYS)
    for name, u in meta.get("units", {}).items():
        if not isinstance(u, str):
            raise DataError(f"[units] {name} is {u!r}, expected a unit string", path=toml)


def _choice(toml, where, value, allowed):
    if value not in allowed:
        raise DataError(f"{where} is {value!r}, expected one of {', '.join(map(repr, allowed))}", path=toml)
    return value


def _number(toml, where, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise DataError(f"{where} is {value!r}, expected a finite number", path=toml)
    return float(value)


def resolve(case: Case, kind: str) -> Spec:
    """The case's :class:`Spec`: case.toml's own values, and the defaults of ``kind`` ("frontal" or
    "cadaver", :data:`KIND_DEFAULTS`) where it says nothing. Raises :class:`DataError` naming case.toml and
    the key for a bad value or a channel that is not listed."""
    toml, meta = case.path, case.meta
    d = KIND_DEFAULTS[_choice(toml, "kind", kind, tuple(KIND_DEFAULTS))]
    c = {**d["case"], **meta["case"]}
    if "subject" not in meta["case"] and c.get("direction") == KIND_DIRECTION[kind]:
        # a case run with its own direction's kind: what its subjects text says, else the kind's default; a
        # kind of the other direction (the generic runner's --kind, a what-if) keeps that kind's subject
        c["subject"] = subject_by_default(c.get("subjects"), d["case"]["subject"])
    _choice(toml, "[case] direction", c["direction"], DIRECTIONS)
    subject = _choice(toml, "[case] subject", c["subject"], SUBJECTS)
    posture = _choice(toml, "[case] initial_posture", c["initial_posture"], POSTURES)
    if posture == "passive" and subject == "volunteer":
        raise DataError("[case] initial_posture = 'passive' is the sagged posture without muscle tone; "
                        "expected 'neutral' for a volunteer", path=toml)
    if not isinstance(c["gravity"], bool):
        raise DataError(f"[case] gravity is {c['gravity']!r}, expected true or false", path=toml)
    reflex = c.get("reflex_start") if subject == "volunteer" else None
    if reflex is not None and reflex != "pulse":
        reflex = _number(toml, "[case] reflex_start (expected 'pulse' or a time in s)", reflex)
    if "impact_velocity_m_s" in c:
        _number(toml, "[case] impact_velocity_m_s", c["impact_velocity_m_s"])

    listed_in, listed_out = set(case.inputs), set(case.responses)
    listed = listed_in | listed_out
    given = meta.get("input", {})
    inp = {**d["input"], **given}
    if any(a in given for a in ("x", "z", "pitch")):  # a file that names its axes names all it drives
        inp = {k: v for k, v in inp.items() if k not in ("x", "z", "pitch") or k in given}
    axes = {}
    for a in ("x", "z", "pitch"):
        if a not in inp:
            continue
        t = inp[a]
        ch = t.get("channel")
        if ch not in listed_in:
            raise DataError(f"[input] {a}: channel {ch!r} is a required input but is not listed in [channels] "
                            f"inputs (listed: {sorted(listed_in)}; declare [input] to drive other or fewer axes)",
                            path=toml)
        axes[a] = Axis(ch, _choice(toml, f"[input] {a} quantity", t.get("quantity"), AXIS_QUANTITIES[a]))
    if not axes:
        raise DataError("[input]: no T1 channel drives the model (expected at least one of x, z, pitch)", path=toml)
    frame = _choice(toml, "[input] frame", inp["frame"], INPUT_FRAMES)
    if frame == "t1" and any(axes[a].quantity == "displacement" for a in ("x", "z") if a in axes):
        raise DataError("[input] frame = 't1' needs x and z as accelerations (accelerometers on T1)", path=toml)
    cfc = _choice(toml, "[input] cfc", inp["cfc"], CFC_CLASSES)
    after = _choice(toml, "[input] after_end", inp["after_end"], AFTER_END)
    t_end = c.get("t_end_s")
    if t_end == "responses":
        t_end = math.ceil(max(float(np.max(r.time)) for r in case.responses.values()) * 1e3 - 1e-6) / 1e3 \
            if case.responses else None
    elif t_end is not None:
        t_end = _number(toml, "[case] t_end_s", t_end)

    measured = {**d["measured"], **meta.get("measured", {})}
    have_measured = bool(measured.get("t1")) and bool(measured.get("head")) and all(
        ch in listed for part in ("t1", "head") for ch in measured[part].values())
    if "measured" in meta and not have_measured:
        missing = [ch for part in ("t1", "head") for ch in measured.get(part, {}).values() if ch not in listed]
        raise DataError(f"[measured]: needs t1 and head channels (x, z, pitch) listed in [channels]; missing "
                        f"{missing}", path=toml)
    if have_measured:
        point = _choice(toml, "[measured] head_point", measured.get("head_point", "head_cg"), HEAD_POINTS)
        if point == "head_point":
            measured["head_at"] = _head_at(toml, measured.get("head_at"))
        elif "head_at" in meta.get("measured", {}):
            raise DataError(f"[measured] head_at is given but head_point is {point!r}: a position is given for "
                            "head_point = 'head_point' only (expected that, or no head_at)", path=toml)
        else:
            measured.pop("head_at", None)
    measured = measured if have_measured else {}

    responses, unscored = {}, {}
    if "responses" in meta:  # the file says which responses: exactly those
        for name, r in meta["responses"].items():
            if "point" in r or "channel" in r:  # the table names its model quantity: nothing inherited
                base = {}
            elif r.get("data") == RELATIVE_TO_T1:
                base = DERIVED_RESPONSES.get(name, {})
            else:  # the default of its test channel's name, completed by the table's own keys
                base = _default_response(r.get("data", name))
            responses[name] = {**(base or {}), **r}
    else:
        consumed = set()
        if measured:
            consumed = set(measured["head"].values())
            responses.update({k: dict(v) for k, v in DERIVED_RESPONSES.items() if k not in listed_out})
        for name in case.responses:
            r = _default_response(name)
            if r is not None:
                responses[name] = r
            elif name not in consumed:
                unscored[name] = (f"case.toml does not say which model quantity '{name}' is and hn-pin has no "
                                  f"default for that name (declare [responses.{name}])")
    for name, r in responses.items():
        if measured and "point" not in meta.get("responses", {}).get(name, {}):
            _follow_head_point(name, r, measured)
        _check_response(case, toml, name, r, measured)
    contact = c.get("chin_chest_contact", contact_by_default(subject, c.get("subjects")))
    if not isinstance(contact, bool):
        raise DataError(f"[case] chin_chest_contact is {contact!r}, expected true (a whole-body subject: the chin "
                        "meets the chest) or false (an isolated head-neck specimen)", path=toml)
    muscles = _choice(toml, "[case] muscles", c.get("muscles", MUSCLE_MODE_BY_SUBJECT[subject]), MUSCLE_MODES)
    if muscles == "active" and subject == "pmhs":
        raise DataError("[case] muscles = 'active' for a PMHS; expected 'passive' (retained muscles: no tone, no "
                        "reflex) or 'none' (a ligamentous specimen)", path=toml)
    incl = t1_angle_deg(c["t1_inclination_deg"], "[case] t1_inclination_deg", lambda m: DataError(m, path=toml))
    return Spec(kind, subject, math.radians(incl),
                posture, c["gravity"], reflex, axes, frame, cfc, after, t_end, measured, responses, unscored,
                contact, muscles)


def _head_at(toml, at) -> list[float]:
    """[measured] head_at checked: [x, z] finite numbers in m, each within HEAD_AT_BOUND."""
    ok = (isinstance(at, list) and len(at) == 2
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in at))
    if not ok or max(abs(v) for v in at) > HEAD_AT_BOUND:
        raise DataError(f"[measured] head_at is {at!r}, expected [x, z] in m (head frame, from the head CG; each "
                        f"within ±{HEAD_AT_BOUND:g} m) for head_point = 'head_point'", path=toml)
    return [float(v) for v in at]


#: Responses that compare the [measured] head point: the head displacements relative to T1 (their test values
#: are computed at that point) and the head accelerations, which the same instrument measured.
HEAD_POINT_RESPONSES = ("head_t1_x", "head_t1_z", "head_ax", "head_az")


def _follow_head_point(name: str, r: dict, measured: dict) -> None:
    """A response of HEAD_POINT_RESPONSES whose model point is inherited (the head CG by default) compares
    the [measured] head point instead: "oc", or "head_point" at head_at."""
    key = name.removesuffix("_average").removesuffix("_humm")
    point = measured.get("head_point", "head_cg")
    if key not in HEAD_POINT_RESPONSES or r.get("point") != "head_cg" or point == "head_cg":
        return
    r["point"] = point
    if point == "head_point":
        r["at"] = list(measured["head_at"])
        x, z = (1e3 * v for v in r["at"])
        what = {"head_t1_x": "x displacement relative to T1, T1 frame", "head_t1_z": "z displacement relative to "
                "T1, T1 frame", "head_ax": "x acceleration, sled axes", "head_az": "z acceleration, sled axes"}[key]
        r.setdefault("title", f"head point ({x:+.0f}, {z:+.0f}) mm from the CG: {what}")


def _default_response(name: str) -> dict | None:
    key = name.removesuffix("_average").removesuffix("_humm")
    m = SEGMENT_ANGLE.fullmatch(key)
    if m:
        return {"point": m.group(1), "frame": "none", "quantity": "angle", "from_start": True}
    r = DEFAULT_RESPONSES.get(key)
    return dict(r) if r is not None else None


def _check_response(case, toml, name, r, measured) -> None:
    where = f"[responses.{name}]"
    r.setdefault("data", name)
    if r["data"] == RELATIVE_TO_T1:
        if not measured:
            raise DataError(f"{where} data = 'relative_to_t1' needs [measured] t1 and head channels", path=toml)
        if r.get("quantity") not in ("angle", "displacement"):
            raise DataError(f"{where} data = 'relative_to_t1' compares an angle or a displacement, got quantity "
                            f"{r.get('quantity')!r}", path=toml)
    elif r["data"] not in case.responses and r["data"] not in case.inputs:
        raise DataError(f"{where} data: channel {r['data']!r} is not listed in [channels] (listed responses: "
                        f"{sorted(case.responses)})", path=toml)
    if "channel" not in r:
        for k in ("point", "quantity"):
            if k not in r:
                raise DataError(f"{where}: no {k!r} (expected point, frame, quantity, direction, or a model "
                                "channel code as channel = '11...')", path=toml)
        if r["point"] not in POINTS and not _body_or_level(r["point"]):
            raise DataError(f"{where} point is {r['point']!r}, expected one of {', '.join(POINTS)}, a vertebra "
                            "(c1 ... c7) or a level (c2_c3, C2-C3, ...)", path=toml)
        _choice(toml, f"{where} quantity", r["quantity"], QUANTITIES)
        _choice(toml, f"{where} frame", r.setdefault("frame", "ground"), FRAMES)
        _choice(toml, f"{where} direction", r.setdefault("direction", "y" if r["quantity"] in (
            "angle", "angular_velocity", "angular_acceleration", "moment") else "x"), ("x", "y", "z", "r"))
        at = r.get("at")
        if r["point"] == "head_point" or at is not None:
            if r["point"] not in ("head_point", "t1"):
                raise DataError(f"{where} at = {at!r}: a position is given for a head point or a T1 load cell only",
                                path=toml)
            if not (isinstance(at, list) and len(at) == 2 and all(isinstance(v, (int, float)) for v in at)):
                raise DataError(f"{where} at is {at!r}, expected [x, z] in m (head_point: head frame, from the head "
                                "CG; t1: the load cell in the T1 frame, from T1's origin)", path=toml)
    elif not isinstance(r["channel"], str):
        raise DataError(f"{where} channel is {r['channel']!r}, expected a model channel code", path=toml)
    else:
        from .channels import ChannelError, describe
        try:
            describe(r["channel"])
        except ChannelError:
            raise DataError(f"{where} channel is {r['channel']!r}, not a channel hn-pin writes (expected a code of "
                            "hn_pin.channels.CHANNELS or a muscle's: docs/cases.md)", path=toml) from None
    if "reference" in r:
        _choice(toml, f"{where} reference", r["reference"], REFERENCES)
    _choice(toml, f"{where} cfc", r.setdefault("cfc", 0), CFC_CLASSES)
    if not isinstance(r.setdefault("from_start", False), bool):
        raise DataError(f"{where} from_start is {r['from_start']!r}, expected true or false", path=toml)
    w = r.get("window_s")
    if w is not None and not (isinstance(w, list) and len(w) == 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in w) and w[0] < w[1]):
        raise DataError(f"{where} window_s is {w!r}, expected [t_start, t_end] in s with t_start < t_end", path=toml)


def _body_or_level(point: str) -> bool:
    from .names import BODIES, level
    if point in BODIES:
        return True
    try:
        level(point)
        return True
    except KeyError:
        return False


def check_impact_velocity(case: Case, t, a, channel: str) -> None:
    """A pulse a (m/s², on the times t, s) whose largest velocity change disagrees with the case's stated
    impact velocity by more than :data:`IMPACT_VELOCITY_RTOL` is in the wrong unit (g, ...): DataError."""
    v = case.meta["case"].get("impact_velocity_m_s")
    if v is None:
        return
    dv = np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(t))])
    peak = float(np.max(np.abs(dv)))
    if abs(peak - abs(v)) > IMPACT_VELOCITY_RTOL * abs(v):
        raise DataError(f"velocity change {peak:.3g} m/s of the pulse disagrees with [case] impact_velocity_m_s "
                        f"= {v:g} m/s in {case.path} (expected within {IMPACT_VELOCITY_RTOL:.0%}): is the pulse in "
                        "g or another unit? expected m/s²", path=case.channel(channel).path, column=channel)


# ------------------------------------------------------------------ the seed's non-public cases
#: The seed's cases whose data are not public (title, pipeline, why unscored).
SEED_CASES = resources.path("seed-cases.toml")  # validation/seed-cases.toml, found by hn_pin.resources


def seed_case_status(pipeline: str) -> dict:
    """The seed's non-public cases of a pipeline (:data:`SEED_CASES`), as scores.json lists them."""
    cases = load_toml(SEED_CASES, what="seed-case list")["cases"]
    return {k: {"title": v["title"], "scored": False, "why": v["why_unscored"]}
            for k, v in cases.items() if v["pipeline"] == pipeline}
