"""ISO-MME (ISO/TS 13499) data sets: a small writer and reader of our own.

Layout written by :func:`write_dataset` (test number ``TEST``, e.g. the pipeline's name)::

    FOLDER/TEST.mme             test description: edition 1.6, laboratory "hn-pin simulation", title, timestamp,
                                date, case id, hn-pin version, parameter set and its sha256, test object
    FOLDER/Channel/TEST.chn     channel list: "Number of channels" and "Name of channel NNN :CODE / name"
    FOLDER/Channel/TEST.001 ... one file per channel: header lines "Label<padding>:value", then one value a line

Every header line is ``label`` left-aligned in 28 characters, a colon, the value (``NOVALUE`` when empty), as
ISO/TS 13499 lays them out. Each channel file carries its 16-character channel code, its name, unit,
dimension and direction (from the code), the filter class (the code's 16th character: ``0`` unfiltered, so
"Channel frequency class" NOVALUE; ``A``..``D`` CFC 1000/600/180/60), reference channel ``implicit``, time of
first sample (s), sampling interval (s), number of samples, and its extreme values. Values are written with
Python's ``repr`` (the shortest text that reads back to the identical float64), as timeseries.csv is.

Units. ISO/TS 13499 (RED B, table of physical dimensions) gives each dimension a default unit; hn-pin writes
every channel in that unit, which for hn-pin's SI channels is the same quantity under the standard's spelling:
``m/s^2`` -> ``m/(s*s)``, ``rad/s^2`` -> ``rad/(s*s)``, ``N.m`` -> ``Nm``; ``m``, ``rad``, ``rad/s``, ``N``,
``J`` unchanged. Angles stay in rad (the standard's default for AN; labs also write deg, which the reader
converts). No values are scaled on output.

:func:`read_channels` reads the channels a case needs from any ISO-MME data set (the folder holding one
``.mme`` file, or the ``.mme`` file itself; file and folder names matched without regard to case, as labs
write ``.MME``/``.CHN``) and returns each as ``(t_s, values_SI, unit)`` with the unit in hn-pin's SI
spelling; channels timed by an explicit time channel (``Reference channel :explicit``) are supported. Bad
data raise :class:`IsoMmeError` (a :class:`hn_pin.io.DataError`, so a UserError: one line, exit status 2)
naming the file, the field and what was expected.
"""
from __future__ import annotations

import hashlib
import math
import re
from datetime import datetime, timezone
from pathlib import Path
from typing import Mapping, NamedTuple

import numpy as np

from .io import DataError, float_texts, note_input

__all__ = ["EDITION", "LABORATORY", "ISO_UNIT", "TO_SI", "IsoMmeError", "IsoChannel", "write_dataset",
           "write_run_dataset", "read_channels", "read_test_info", "sha256_of", "mme_file"]

#: Data format edition written in the .mme file.
EDITION = "1.6"
#: The laboratory name every hn-pin data set carries.
LABORATORY = "hn-pin simulation"
#: Width of a header label (ISO/TS 13499 pads the label to 28 characters before the colon).
LABEL_WIDTH = 28
NOVALUE = "NOVALUE"

#: hn-pin's SI unit spelling -> the unit ISO/TS 13499 (RED B) gives the dimension; same quantity, same values.
ISO_UNIT = {"m": "m", "rad": "rad", "m/s^2": "m/(s*s)", "rad/s": "rad/s", "rad/s^2": "rad/(s*s)", "N": "N",
            "N.m": "Nm", "J": "J", "m/s": "m/s", "s": "s", "1": "1"}

#: A unit as ISO-MME files write it -> (hn-pin's SI unit, factor to SI). Matching ignores spaces.
TO_SI: dict[str, tuple[str, float]] = {}
_G0 = 9.80665  # m/s^2 per g (standard gravity, as ISO-MME's "g")
for _si, _factor, _names in (
        ("s", 1.0, ("s",)), ("s", 1e-3, ("ms",)),
        ("m", 1.0, ("m",)), ("m", 1e-3, ("mm",)), ("m", 1e-2, ("cm",)),
        ("m/s", 1.0, ("m/s",)), ("m/s", 1 / 3.6, ("km/h",)),
        ("m/s^2", 1.0, ("m/(s*s)", "m/s^2", "m/s**2", "m/s2", "m/s²", "m/(s^2)")),
        ("m/s^2", _G0, ("g", "G", "g0", "g_n")),
        ("rad", 1.0, ("rad",)), ("rad", math.pi / 180, ("deg", "°", "degree", "degrees")),
        ("rad/s", 1.0, ("rad/s",)), ("rad/s", math.pi / 180, ("deg/s", "°/s")),
        ("rad/s^2", 1.0, ("rad/(s*s)", "rad/s^2", "rad/s**2", "rad/s2", "rad/s²")),
        ("rad/s^2", math.pi / 180, ("deg/(s*s)", "deg/s^2", "deg/s**2", "deg/s2", "°/(s*s)", "°/s^2", "deg/s²")),
        ("N", 1.0, ("N",)), ("N", 1e3, ("kN",)), ("N", 10.0, ("daN",)),
        ("N.m", 1.0, ("Nm", "N*m", "N.m", "N·m", "N m")), ("N.m", 1e3, ("kNm", "kN*m", "kN.m")),
        ("J", 1.0, ("J",)), ("J", 1e3, ("kJ",)),
        ("1", 1.0, ("1", "-", "")),
):
    for _n in _names:
        TO_SI[_n.replace(" ", "")] = (_si, _factor)
del _si, _factor, _names, _n

#: Filter-class character (16th of the code) -> channel frequency class (Hz), ISO/TS 13499 RED B.
FILTER_CFC = {"0": None, "A": 1000, "B": 600, "C": 180, "D": 60, "E": 1000, "F": 600, "G": 180, "H": 60,
              "L": 20}
#: The code's fine location 3 (characters 11-12) as hn-pin uses it -> the header's "Reference system".
REFERENCE_SYSTEM = {"GR": "global", "T1": "local", "LC": "local"}

_HEADER = re.compile(r"^([^:]*[^:\s])\s*:(.*)$")
_TEST = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_CODE = re.compile(r"^[0-9A-Z?]{16}$")


class IsoMmeError(DataError):
    """An ISO-MME data set that cannot give the channels asked for; the message names file and field."""


class IsoChannel(NamedTuple):
    """One channel read from an ISO-MME data set, in SI: unpacks as ``t_s, values, unit``."""

    t: np.ndarray       #: time of each sample, s, strictly increasing
    values: np.ndarray  #: the samples in SI (hn-pin's unit below)
    unit: str           #: hn-pin's SI spelling of the unit ("m/s^2", "rad", "N.m", ...)


# ------------------------------------------------------------------------------------------------ writing

def sha256_of(path) -> str:
    """Hex sha256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _line(label: str, value) -> str:
    text = NOVALUE if value is None or value == "" else str(value)
    if "\n" in text or "\r" in text:
        raise ValueError(f"ISO-MME header {label!r}: a value may not span lines, got {text!r}")
    return f"{label:<{LABEL_WIDTH}}:{text}\n"


def _num(x: float) -> str:
    return repr(float(x))


def write_dataset(folder, t, channels: Mapping[str, object], units: Mapping[str, str], metadata: Mapping,
                  *, test: str = "HNPIN", texts=None) -> Path:
    """Write channels as an ISO-MME data set into `folder` (created; must not hold a data set already).

    t: (n,) sample times, s, uniformly spaced (the interval is written, not the times). channels: 16-character
    ISO-MME code -> (n,) values in hn-pin's SI units. units: code -> hn-pin's unit ("m/s^2", ...), converted
    to the ISO spelling by :data:`ISO_UNIT`. metadata: "title" (required); optional "case" (case id),
    "pipeline" (the type of the test), "params" (the parameter-set file: its path and sha256 are written),
    "names" (code -> channel name; default the code), "comments" (list of extra comment lines),
    "timestamp" (datetime; default now, UTC). test: the test number, the files' stem. texts: code ->
    hn_pin.io.float_texts of that channel's values, where the caller has them already (the same text).
    Returns the path of the .mme file.
    """
    folder = Path(folder)
    if not _TEST.match(test):
        raise ValueError(f"ISO-MME test number {test!r}: expected letters, digits, '_', '-', '.'")
    if "title" not in metadata:
        raise ValueError("write_dataset: metadata needs a 'title'")
    t = np.asarray(t, dtype=float)
    n = t.size
    if t.ndim != 1 or n < 2 or not np.all(np.isfinite(t)):
        raise ValueError(f"write_dataset: t must be a finite 1-D array of >= 2 samples, got shape {t.shape}")
    dt = (t[-1] - t[0]) / (n - 1)
    if not dt > 0 or np.max(np.abs(t - (t[0] + dt * np.arange(n)))) > 1e-6 * dt:
        raise ValueError("write_dataset: ISO-MME implicit time needs uniformly increasing samples "
                         f"(t[0] = {t[0]!r} s, mean interval {dt!r} s)")
    names = dict(metadata.get("names", {}))
    rows = []
    for code, values in channels.items():
        if not _CODE.match(code) or "?" in code:
            raise ValueError(f"write_dataset: channel code {code!r} is not 16 characters [0-9A-Z]")
        if code not in units or units[code] not in ISO_UNIT:
            raise ValueError(f"write_dataset: channel {code}: unit {units.get(code)!r} has no ISO-MME spelling "
                             f"here; known: {sorted(ISO_UNIT)}")
        v = np.asarray(values, dtype=float)
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise ValueError(f"write_dataset: channel {code}: expected {n} finite values, got shape {v.shape}")
        rows.append((code, v, ISO_UNIT[units[code]], names.get(code, code)))
    stamp = metadata.get("timestamp") or datetime.now(timezone.utc).replace(microsecond=0)
    params = metadata.get("params")
    from . import __version__

    mme = [("Data format edition number", EDITION), ("Laboratory name", LABORATORY),
           ("Laboratory test ref. number", test), ("Customer name", None),
           ("Customer test ref. number", metadata.get("case")), ("Title", metadata["title"]),
           ("Medium No./number of media", "1/1"), ("Timestamp", stamp.isoformat(sep=" ")),
           ("Type of the test", "simulation"), ("Subtype of the test", metadata.get("pipeline")),
           ("Regulation", None), ("Reference temperature", None), ("Relative air humidity", None),
           ("Date of the test", stamp.date().isoformat()), ("Number of test objects", 1),
           ("Name of test object 1", "hn-pin head-neck model (hn50m)"), ("Type of test object 1", "human model"),
           ("Comments", f"hn-pin version {__version__}")]
    if params:
        p = Path(params)
        digest = sha256_of(p) if p.is_file() else None
        mme.append(("Comments", f"parameter set {p}" + (f" sha256 {digest}" if digest else
                                                          " (not a file: no sha256)")))
    if metadata.get("case"):
        mme.append(("Comments", f"case {metadata['case']}"))
    mme += [("Comments", c) for c in metadata.get("comments", ())]

    chn = [("Instrumentation standard", None), ("Number of channels", len(rows))]
    chn += [(f"Name of channel {k:03d}", f"{code} / {name}") for k, (code, _, _, name) in enumerate(rows, 1)]

    folder.mkdir(parents=True, exist_ok=True)
    channel_dir = folder / "Channel"
    channel_dir.mkdir(exist_ok=True)
    if any(folder.glob("*.mme")) or any(channel_dir.iterdir()):
        raise FileExistsError(f"{folder}: already holds an ISO-MME data set; write into a fresh folder")
    (folder / f"{test}.mme").write_text("".join(_line(*kv) for kv in mme), encoding="utf-8")
    (channel_dir / f"{test}.chn").write_text("".join(_line(*kv) for kv in chn), encoding="utf-8")
    for k, (code, v, unit, name) in enumerate(rows, 1):
        cfc = FILTER_CFC.get(code[15])
        head = [("Channel code", code), ("Laboratory channel code", code), ("Customer channel code", None),
                ("Reference channel", "implicit"), ("Reference channel name", None), ("Data source", "calculation"),
                ("Test object number", code[0]), ("Name of the channel", name), ("Location", code[2:12]),
                ("Direction", code[14]), ("Channel frequency class", cfc), ("Cut off frequency", None),
                ("Reference system", REFERENCE_SYSTEM.get(code[10:12])), ("Sampling interval", _num(dt)),
                ("Bit resolution", None), ("Unit", unit), ("Time of first sample", _num(t[0])),
                ("Number of samples", n), ("Dimension", code[12:14]),
                ("First global maximum value", _num(v.max())), ("Time of maximum value", _num(t[np.argmax(v)])),
                ("First global minimum value", _num(v.min())), ("Time of minimum value", _num(t[np.argmin(v)])),
                ("Data status", "ok")]
        values = (texts or {}).get(code)
        if values is None:
            values = float_texts(v)
        elif len(values) != n:
            raise ValueError(f"write_dataset: channel {code}: {len(values)} texts for {n} values")
        text = "".join(_line(*kv) for kv in head) + "\n".join(values) + "\n"
        (channel_dir / f"{test}.{k:03d}").write_text(text, encoding="utf-8")
    return folder / f"{test}.mme"


def write_run_dataset(folder, run, meta: Mapping, texts=None) -> Path:
    """A run's channels (hn_pin.simulation.Run) as an ISO-MME data set in `folder` (see write_dataset): the
    test number is the pipeline's name, the title names pipeline and case, the parameter set is the run's."""
    from .channels import describe
    pipeline = str(meta.get("pipeline") or "run")
    case = meta.get("case")
    title = f"hn-pin {pipeline} simulation" + (f", case {case}" if case else "")
    units = {code: describe(code)[1] for code in run.channels}
    names = {code: describe(code)[0] for code in run.channels}
    return write_dataset(folder, run.t, run.channels, units,
                         {"title": title, "case": case, "pipeline": pipeline, "names": names,
                          "params": run.settings.get("passive") or None,
                          "comments": [f"step {run.settings.get('dt_s')} s, muscle tone "
                                       f"{run.settings.get('muscle_tone')}, base motion "
                                       f"{run.settings.get('base_motion')}"]},
                         test=re.sub(r"[^A-Za-z0-9_.-]", "_", pipeline), texts=texts)


# ------------------------------------------------------------------------------------------------ reading

def _find(folder: Path, name: str) -> Path | None:
    """The entry of `folder` called `name`, compared without regard to case (labs write .MME, .CHN)."""
    if not folder.is_dir():
        return None
    hits = [p for p in folder.iterdir() if p.name.lower() == name.lower()]
    return hits[0] if len(hits) == 1 else None


def _header(path: Path) -> tuple[dict[str, str], list[str], int]:
    """(header label -> raw value text, data lines, line number of the first data line) of a header file."""
    note_input(path)
    try:
        lines = path.read_text(encoding="utf-8", errors="strict").splitlines()
    except UnicodeDecodeError:
        lines = path.read_text(encoding="latin-1").splitlines()
    head: dict[str, str] = {}
    for k, line in enumerate(lines):
        if not line.strip():
            continue
        m = _HEADER.match(line.strip())
        if m is None:
            return head, lines[k:], k + 1
        label, value = m.group(1).strip(), m.group(2).strip()
        if label in head and label != "Comments":
            raise IsoMmeError(f"header '{label}' given twice", path=path, line=k + 1)
        head[label] = value
    return head, [], len(lines) + 1


def mme_file(dataset) -> Path:
    """The .mme file of a data set (the folder holding exactly one, or the file itself); its stem is the test
    number the channel files are named after. Raises IsoMmeError if there is none."""
    p = Path(dataset)
    if p.is_file():
        if p.suffix.lower() != ".mme":
            raise IsoMmeError("expected an ISO-MME .mme file or the folder holding one", path=p)
        note_input(p)
        return p
    if not p.is_dir():
        raise IsoMmeError("no such ISO-MME data set (expected a folder holding one .mme file)", path=p)
    found = sorted(q for q in p.iterdir() if q.suffix.lower() == ".mme" and q.is_file())
    if len(found) != 1:
        raise IsoMmeError(f"expected exactly one .mme file in the data set folder, found {len(found)}"
                          + (f" ({', '.join(q.name for q in found)})" if found else ""), path=p)
    note_input(p)   # the data set's folder: an output must never replace it
    return found[0]


def read_test_info(dataset) -> dict[str, str]:
    """The .mme file's header (label -> value text; repeated "Comments" lines joined by newlines)."""
    path = mme_file(dataset)
    info: dict[str, str] = {}
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        m = _HEADER.match(line.strip())
        if m:
            label, value = m.group(1).strip(), m.group(2).strip()
            info[label] = info[label] + "\n" + value if label in info and label == "Comments" else value
    return info


def _float(head: dict, label: str, path: Path, *, required: bool = True) -> float | None:
    text = head.get(label)
    if text is None or text.upper() == NOVALUE or text == "":
        if required:
            raise IsoMmeError(f"header '{label}' missing: expected a number", path=path)
        return None
    try:
        x = float(text)
    except ValueError:
        raise IsoMmeError(f"header '{label}' = {text!r}: expected a number", path=path) from None
    if not math.isfinite(x):
        raise IsoMmeError(f"header '{label}' = {text!r}: expected a finite number", path=path)
    return x


def _to_si(unit_text: str, path: Path, code: str) -> tuple[str, float]:
    key = (unit_text or "").replace(" ", "")
    if key.upper() == NOVALUE or key not in TO_SI:
        raise IsoMmeError(f"channel {code}: unknown unit {unit_text!r}; expected one of "
                          f"{', '.join(sorted(k for k in TO_SI if k))}", path=path, column="Unit")
    return TO_SI[key]


class _Chn:
    """The channel list of a data set: code -> channel file."""

    def __init__(self, mme: Path):
        self.test = mme.stem
        channel_dir = _find(mme.parent, "Channel")
        self.chn = _find(channel_dir, f"{self.test}.chn") if channel_dir else None
        if self.chn is None:
            raise IsoMmeError(f"missing channel list Channel/{self.test}.chn beside the .mme file", path=mme.parent)
        self.dir = channel_dir
        head, rest, line = _header(self.chn)
        if rest and any(r.strip() for r in rest):
            raise IsoMmeError(f"line {line!r} is not 'label :value'", path=self.chn, line=line)
        self.files: dict[str, str] = {}
        for label, value in head.items():
            m = re.fullmatch(r"Name of channel (\d+)", label)
            if not m:
                continue
            code = value.split("/")[0].strip().split()[0].upper() if value.strip() else ""
            if not _CODE.match(code):
                raise IsoMmeError(f"'{label}' = {value!r}: expected a 16-character channel code", path=self.chn)
            if code in self.files:
                raise IsoMmeError(f"channel code {code} listed twice", path=self.chn)
            self.files[code] = f"{self.test}.{int(m.group(1)):03d}"
        declared = _float(head, "Number of channels", self.chn, required=False)
        if declared is not None and int(declared) != len(self.files):
            raise IsoMmeError(f"'Number of channels' = {int(declared)} but {len(self.files)} channels are listed",
                              path=self.chn)

    def read(self, code: str, cache: dict) -> tuple[np.ndarray, np.ndarray, str]:
        if code in cache:
            return cache[code]
        if code not in self.files:
            raise IsoMmeError(f"channel code {code} not in the data set (it lists {len(self.files)} channels"
                              + (f": {', '.join(sorted(self.files)[:8])}{', ...' if len(self.files) > 8 else ''})"
                                 if self.files else ")"), path=self.chn)
        path = _find(self.dir, self.files[code])
        if path is None:
            raise IsoMmeError(f"channel {code}: its data file {self.files[code]} is missing", path=self.dir)
        head, lines, first = _header(path)
        file_code = head.get("Channel code", "").upper()
        if file_code != code:
            raise IsoMmeError(f"'Channel code' = {file_code!r}, but the channel list names this file for {code}",
                              path=path, column="Channel code")
        try:
            values = np.array([np.nan if s.strip().upper() == NOVALUE else float(s) for s in lines if s.strip()])
        except ValueError as exc:
            raise IsoMmeError(f"channel {code}: non-numeric sample ({exc})", path=path) from None
        n = _float(head, "Number of samples", path)
        if int(n) != values.size:
            raise IsoMmeError(f"channel {code}: 'Number of samples' = {int(n)} but the file holds {values.size} "
                              "samples", path=path, column="Number of samples")
        if values.size < 2:
            raise IsoMmeError(f"channel {code}: {values.size} samples, expected at least 2", path=path)
        bad = ~np.isfinite(values)
        if bad.any():
            k = int(np.argmax(bad))
            raise IsoMmeError(f"channel {code}: sample {k + 1} is NaN/NOVALUE: expected finite values", path=path,
                              line=first + k)
        unit, factor = _to_si(head.get("Unit", ""), path, code)
        reference = head.get("Reference channel", "implicit").strip().lower() or "implicit"
        if reference == "implicit":
            t0 = _float(head, "Time of first sample", path)
            dt = _float(head, "Sampling interval", path)
            if not dt > 0:
                raise IsoMmeError(f"channel {code}: 'Sampling interval' = {dt!r}: expected > 0 s (time must "
                                  "increase)", path=path, column="Sampling interval")
            t = t0 + dt * np.arange(values.size)
        elif reference == "explicit":
            ref = head.get("Reference channel name", "").strip().upper()
            if not _CODE.match(ref):
                raise IsoMmeError(f"channel {code}: 'Reference channel name' = {ref!r}: expected the code of its "
                                  "time channel", path=path)
            if ref == code:
                raise IsoMmeError(f"channel {code} names itself as its time channel", path=path)
            _, t, t_unit = self.read(ref, cache)  # the time channel's values are this channel's times
            if t_unit != "s":
                raise IsoMmeError(f"channel {code}: time channel {ref} has unit {t_unit!r}, expected a time "
                                  "(s, ms)", path=path)
            if t.size != values.size:
                raise IsoMmeError(f"channel {code}: {values.size} samples but its time channel {ref} has {t.size}",
                                  path=path)
        else:
            raise IsoMmeError(f"channel {code}: 'Reference channel' = {reference!r}: expected implicit or explicit",
                              path=path)
        steps = np.diff(t)
        if not np.all(steps > 0):
            k = int(np.argmax(~(steps > 0)))
            raise IsoMmeError(f"channel {code}: time not strictly increasing at sample {k + 2} "
                              f"({t[k]!r} s then {t[k + 1]!r} s)", path=path)
        cache[code] = (t, values * factor, unit)
        return cache[code]


def read_channels(dataset, codes=None) -> dict[str, IsoChannel]:
    """Channels of an ISO-MME data set, in SI.

    dataset: the folder holding one .mme file (with its Channel/ folder), or the .mme file. codes: the
    16-character channel codes wanted (case-insensitive), or None for every channel listed in the .chn file.
    Returns {code: IsoChannel(t_s, values_SI, unit)} in the order asked: t in s (strictly increasing, from
    the implicit time axis or the explicit time channel), values converted to SI by :data:`TO_SI`, unit in
    hn-pin's SI spelling. Raises IsoMmeError for a missing .mme/.chn/data file, an unlisted code, a sample
    count that disagrees with "Number of samples", an unknown unit, NaN/NOVALUE samples or time that does
    not increase.
    """
    chn = _Chn(mme_file(dataset))
    wanted = list(chn.files) if codes is None else [str(c).strip().upper() for c in codes]
    if len(set(wanted)) != len(wanted):
        raise IsoMmeError(f"channel codes asked twice: {sorted(c for c in set(wanted) if wanted.count(c) > 1)}",
                          path=chn.chn)
    cache: dict = {}
    return {code: IsoChannel(*chn.read(code, cache)) for code in wanted}
