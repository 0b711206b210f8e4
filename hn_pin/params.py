"""Parameter files: TOML in which every physical number carries its unit and its source.

A quantity is written ``name = { value = 4.0, unit = "N.m.s/rad", source = "..." }``. Units are plain
strings compared exactly: "N.m", "rad", "1/rad", "N.m/rad", "N.m.s/rad", "s". No conversion is done:
a file in other units is an error, not a guess. Nothing is ignored: an unknown section, key or field
(also inside a quantity table) is an error naming the file, the key and the keys allowed there
(`check_keys`).
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

from .errors import UserError

__all__ = ["FILE_KEYS", "QUANTITY_FIELDS", "UNITS", "ParamError", "absolute_files", "check_keys",
           "check_lower_bounds", "field", "load_toml", "loads_toml", "quantity", "quantity_value"]

UNITS = ("N.m", "rad", "1/rad", "N.m/rad", "N.m.s/rad", "s")
#: The fields of a quantity table.
QUANTITY_FIELDS = ("value", "unit", "source")


class ParamError(UserError):
    """A parameter file is malformed, incomplete or in the wrong units. The message names the file and field."""


def _param_error(path, message) -> ParamError:
    """load_toml's and loads_toml's default error: ParamError "PATH: message"."""
    return ParamError(f"{path}: {message}")


def load_toml(path: str | Path, error=None, what: str = "parameter file") -> dict:
    """Read a TOML file (UTF-8) and record it as an input of the run (hn_pin.io.note_input). A missing or
    unreadable file, text that is not UTF-8, a syntax error (tomllib's message carries "(at line L, column
    C)") or nesting too deep to parse raises ``error(path, message)`` (default: ParamError "PATH: message")
    naming the file, and the line where it applies. The one TOML reader of hn-pin's inputs."""
    from .io import note_input
    path = Path(path)
    error = error or _param_error
    note_input(path)
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as e:
        raise error(path, f"cannot read {what}: {e.strerror or e}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw.count(b"\n", 0, e.start) + 1
        raise error(path, f"line {line}: byte 0x{raw[e.start]:02x} is not UTF-8 text (expected a TOML file in "
                          "UTF-8; re-save it as UTF-8)") from None
    return loads_toml(text, path, error, what)


def loads_toml(text: str, name, error=None, what: str = "parameter file") -> dict:
    """load_toml's parsing of a file's text (`name` names it in errors; `error` as load_toml's)."""
    error = error or _param_error
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(name, f"malformed TOML: {e}") from None
    except RecursionError:
        raise error(name, "malformed TOML: arrays or tables nested too deeply to read (expected a "
                          f"{what} of a few levels)") from None


def check_keys(table: dict, allowed, file, section: str, what: str = "key", key: str | None = None) -> None:
    """ParamError naming the first key of `table` not in `allowed`, and the keys allowed there (a
    misspelled `[musle]` or `c_pasive` must not be ignored silently). `section` is the TOML section
    ("top level" for the document itself); `key` the quantity whose table this is, if any."""
    allowed = tuple(allowed)
    unknown = [k for k in table if k not in allowed]
    if unknown:
        where = "top level" if section == "top level" else f"[{section}]"
        where += f" {key}" if key else ""
        raise ParamError(f"{file}: {where}: unknown {what} {unknown[0]!r} (allowed here: {', '.join(allowed)})")


def field(table: dict, key: str, file, section: str, kind: type | tuple = str):
    """A required non-quantity field (e.g. ``law = "exp"``) of type `kind`; ParamError if absent or mistyped."""
    if key not in table:
        raise ParamError(f"{file}: [{section}] {key}: missing field")
    v = table[key]
    if not isinstance(v, kind):
        raise ParamError(f"{file}: [{section}] {key}: expected {_kind_name(kind)}, got {v!r}")
    return v


def quantity_value(table: dict, key: str, unit: str, file, section: str, shape: str = "..."):
    """The raw value of quantity `key` of `table`, after checking that it has value, unit and source and
    that its unit is exactly `unit` (`shape`: how the expected value reads in messages, e.g. "[x, y, z]").
    Errors read ``file: [section] key: <what is wrong>``; the value's own type is the caller's to check."""
    where = f"{file}: [{section}] {key}"
    if key not in table:
        raise ParamError(f"{where}: missing quantity (expected {{ value = {shape}, unit = \"{unit}\", source = \"...\" }})")
    q = table[key]
    if not isinstance(q, dict):
        raise ParamError(f"{where}: expected {{ value = {shape}, unit = \"{unit}\", source = \"...\" }}, got {q!r}")
    check_keys(q, QUANTITY_FIELDS, file, section, "field", key)
    for sub in QUANTITY_FIELDS:
        if sub not in q:
            raise ParamError(f"{where}: missing '{sub}' (expected value, unit = \"{unit}\", source)")
    if q["unit"] != unit:
        raise ParamError(f"{where}: unit {q['unit']!r} but expected {unit!r}")
    if not isinstance(q["source"], str) or not q["source"].strip():
        raise ParamError(f"{where}: source must be a non-empty string (\"to be calibrated\" is allowed)")
    return q["value"]


def quantity(table: dict, key: str, unit: str, file, section: str) -> float:
    """The finite value of quantity `key` of `table` (checked as `quantity_value` checks it)."""
    v = quantity_value(table, key, unit, file, section)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParamError(f"{file}: [{section}] {key}: value {v!r} is not a finite number")
    return float(v)


def check_lower_bounds(obj, bounds, owner: str) -> None:
    """Each field `key` of the parameter object `obj` (a dataclass with a `source`) is a finite number above
    `lo` (strict) or at least `lo`, for every (key, lo, strict) of `bounds`; else one ParamError naming obj's
    source (or `owner`), the field and the bound."""
    for key, lo, strict in bounds:
        v = getattr(obj, key)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and (v > lo if strict else v >= lo)):
            raise ParamError(f"{obj.source or owner}: {key} = {v!r}; expected a finite value "
                             f"{'>' if strict else '>='} {lo:g}")


#: The keys of a parameter set that name other files, relative to the set's own folder.
FILE_KEYS = ("springs", "contact")


def absolute_files(doc: dict, folder, keys=FILE_KEYS) -> dict:
    """`doc` (a parameter set's parsed TOML, read from `folder`) with each of `keys` that names a file made an
    absolute path, so that a copy of the set written elsewhere names the same files; `doc` itself, changed."""
    for key in keys:
        if isinstance(doc.get(key), str):
            doc[key] = str((Path(folder) / doc[key]).resolve())
    return doc


def _kind_name(kind) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join({str: "a string", list: "a list", dict: "a table"}.get(k, k.__name__) for k in kinds)
