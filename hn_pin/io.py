"""Checked reading and atomic writing of time-series CSV files and output folders.

Every CSV this project reads or writes has a header row whose first column is ``time_s`` (time in s);
the other columns are signals in SI units (m, rad, m/s², rad/s², N, N·m). Bad input never passes
silently: it raises :class:`DataError`, whose message names the file, the column, the line (1-based,
the header is line 1) where that applies, and what was expected.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import json
import os
import re
import secrets
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import UserError

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no lock, so no clean-up of a killed run's folder
    fcntl = None

TIME = "time_s"
ENV_DATA = "HN_PIN_DATA"


class DataError(UserError):
    """Bad input data. ``str(err)`` reads ``"<file>: column '<c>', line <n>: <what was expected>"``.

    The parts are also kept as attributes ``path``, ``column``, ``line`` (None where they do not apply).
    """

    def __init__(self, message: str, *, path=None, column: str | None = None, line: int | None = None):
        self.path, self.column, self.line, self.reason = path, column, line, message
        where = ", ".join(p for p in (f"column {column!r}" if column is not None else "",
                                      f"line {line}" if line is not None else "") if p)
        prefix = f"{path}: " if path is not None else ""
        super().__init__(f"{prefix}{where + ': ' if where else ''}{message}")


@dataclass(frozen=True)
class Table:
    """A CSV time series: ``time`` (s, the ``time_s`` column) and ``columns`` (name → 1-D float array,
    in file order, ``time_s`` excluded)."""

    path: Path
    time: np.ndarray
    columns: dict[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]


def read_csv(path, columns=None, *, increasing: bool = True, min_rows: int = 2) -> Table:
    """Read a CSV whose first column is ``time_s`` (s) and every cell is a finite number.

    ``columns``: names to return (default: all); each must exist. ``increasing``: require time to be
    strictly increasing (False for digitized polygons, whose time runs back and forth). ``min_rows``:
    the least number of data rows. Raises :class:`DataError` on any defect.
    """
    path = Path(path)
    note_input(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            rows, lines, blank = [], [], None
            for row in reader:
                if not any(c.strip() for c in row):
                    blank = blank or reader.line_num  # trailing blank lines are harmless
                    continue
                if blank:
                    raise DataError("blank line inside the data (expected one row per line)",
                                    path=path, column=TIME, line=blank)
                rows.append(row)
                lines.append(reader.line_num)
    except FileNotFoundError:
        raise DataError("no such file (expected a CSV file)", path=path) from None
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise DataError(f"cannot read as a UTF-8 CSV file: {e}", path=path) from None

    if not header:
        raise DataError(f"empty file or empty first line (expected a header row starting with {TIME!r})",
                        path=path)
    names = [c.strip() for c in header]
    if names[0] != TIME:
        raise DataError(f"the first header column is {names[0]!r}, expected {TIME!r}",
                        path=path, column=names[0], line=1)
    for i, n in enumerate(names):
        if not n:
            raise DataError(f"header cell {i + 1} is empty (expected a column name)", path=path, column="", line=1)
        if n in names[:i]:
            raise DataError("duplicate column name in the header (expected unique names)",
                            path=path, column=n, line=1)
    wanted = list(names[1:]) if columns is None else list(columns)
    for n in wanted:
        if n not in names[1:]:
            raise DataError(f"requested column not in the file (it has {names})", path=path, column=n)
    if len(rows) < min_rows:
        raise DataError(f"{len(rows)} data row(s), expected at least {min_rows}", path=path, column=TIME)

    data = np.empty((len(rows), len(names)))
    for k, (row, line) in enumerate(zip(rows, lines)):
        if len(row) != len(names):
            short = len(row) < len(names)
            raise DataError(f"{len(row)} cells, expected {len(names)} (one per header column): "
                            + ("this column's cell is missing" if short else "extra cell(s) after this last column"),
                            path=path, column=names[len(row)] if short else names[-1], line=line)
        try:
            data[k] = [float(c) for c in row]
        except ValueError:
            j = next(j for j, c in enumerate(row) if not _is_float(c))
            raise DataError(f"{row[j]!r} is not a number", path=path, column=names[j], line=line) from None
    bad = ~np.isfinite(data)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise DataError(f"{rows[k][j].strip()!r}: expected a finite number",
                        path=path, column=names[j], line=lines[k])

    time = data[:, 0]
    if increasing:
        step = np.diff(time)
        if (step <= 0).any():
            k = int(np.argmax(step <= 0)) + 1
            what = ("duplicate time" if step[k - 1] == 0 else "time goes backwards (unsorted)")
            raise DataError(f"{what}: {float(time[k])!r} s after {float(time[k - 1])!r} s on line "
                            f"{lines[k - 1]} (expected strictly increasing time)",
                            path=path, column=TIME, line=lines[k])
    keep = [n for n in names[1:] if n in wanted]  # file order
    return Table(path, time.copy(), {n: data[:, names.index(n)].copy() for n in keep})


def _is_float(cell: str) -> bool:
    try:
        float(cell)
        return True
    except ValueError:
        return False


def float_texts(values) -> list[str]:
    """Each value of a 1-D array as Python's ``repr`` of its float64 (the shortest text that reads back to the
    identical number): how hn-pin writes numbers into CSV and ISO-MME files."""
    return list(map(repr, np.asarray(values, dtype=float).tolist()))


def write_csv(path, time, columns: Mapping[str, object], header_time: str = TIME, texts=None) -> Path:
    """Write ``time`` (s) and ``columns`` (name → 1-D array, SI units) as a CSV file, atomically.

    Everything is checked (1-D, equal lengths, finite, usable names) before anything is written. Values
    are written with Python's ``repr`` (the shortest text that reads back to the identical float64), to
    a temporary file in the same folder that is then renamed over ``path``: readers never see a
    half-written file. ``texts`` (name -> :func:`float_texts` of that column, for some columns) spares a
    caller who writes the same columns elsewhere formatting them twice. Returns ``path``.
    """
    path = Path(path)
    arrays = {header_time: np.asarray(time, dtype=float)}
    for name, values in columns.items():
        if name in arrays:
            raise DataError("duplicate column name", path=path, column=name)
        arrays[name] = np.asarray(values, dtype=float)
    for name, a in arrays.items():
        if not name or any(c in name for c in ',"\r\n') or name != name.strip():
            raise DataError("bad column name (expected non-empty, no commas, quotes, newlines or edge spaces)",
                            path=path, column=name)
        if a.ndim != 1:
            raise DataError(f"shape {a.shape}, expected a 1-D array", path=path, column=name)
        if len(a) != len(arrays[header_time]):
            raise DataError(f"{len(a)} values, expected {len(arrays[header_time])} (the length of {header_time!r})",
                            path=path, column=name)
        if not np.isfinite(a).all():
            k = int(np.argmax(~np.isfinite(a)))
            raise DataError(f"value {float(a[k])!r} at index {k}: expected finite numbers", path=path, column=name)
    texts = dict(texts or {})
    for name, a in arrays.items():
        if name not in texts:
            texts[name] = float_texts(a)
        elif len(texts[name]) != a.size:
            raise ValueError(f"write_csv: {len(texts[name])} texts for column {name!r} of {a.size} values")
    text = ",".join(arrays) + "\n" + "".join(",".join(r) + "\n" for r in zip(*(texts[n] for n in arrays)))
    return write_text_atomic(path, text)


def write_text_atomic(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file in the same folder, synced and then
    renamed over ``path``: readers never see a half-written file, and a write that fails (a full disk)
    leaves ``path`` as it was and no temporary file. OSError goes on (see :func:`write_errors`)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "x", newline="", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


#: The errors of a write that the place written to causes (full disk or quota, file too large, a
#: read-only filesystem, a name too long, an I/O error).
WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.ENAMETOOLONG, errno.EIO})


@contextlib.contextmanager
def write_errors(path, option: str = "--out", folder=None) -> Iterator[None]:
    """Turn an OSError raised while writing output ``path`` (a full disk, a read-only filesystem, a name
    too long) into one :class:`DataError` naming ``option`` and ``path``. With ``folder`` (the temporary
    folder a block writes into, while it also does other work) only the errors of :data:`WRITE_ERRNOS`
    and those naming a file inside ``folder`` are turned; any other OSError goes on."""
    try:
        yield
    except OSError as e:
        inside = folder is not None and e.filename is not None and _holds(
            Path(os.path.abspath(folder)), Path(os.path.abspath(os.fsdecode(e.filename))))
        if folder is not None and e.errno not in WRITE_ERRNOS and not inside:
            raise
        raise DataError(f"cannot write {option}: {e.strerror or e} (nothing was written there; free some space "
                        f"or choose another {option})", path=path) from None


# -- the files a run reads -------------------------------------------------------------------------
#: Every file (or data-set folder) read since :func:`forget_inputs`: :func:`check_output_path` and
#: :func:`check_output_file` never let an output replace one of them, --force or not.
_inputs: set[Path] = set()


def note_input(path) -> None:
    """Record that the run reads ``path`` (its resolved form; the readers of this package call it)."""
    with contextlib.suppress(OSError, RuntimeError):
        _inputs.add(Path(path).resolve())


def forget_inputs() -> None:
    """Start a new run's record of inputs (pipelines.common.main_guard calls it)."""
    _inputs.clear()


# -- output folders ----------------------------------------------------------------------------------
#: The file every run writes into its output folder: a folder holding it is a previous hn-pin run, which
#: a new run may replace. JSON: {"hn_pin_run": pipeline name, "version": hn-pin version}.
RUN_MARKER = ".hn-pin-run"


def is_previous_run(folder) -> bool:
    """True if ``folder`` holds a readable :data:`RUN_MARKER` (it was written by an hn-pin run)."""
    try:
        doc = json.loads((Path(folder) / RUN_MARKER).read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return False
    return isinstance(doc, dict) and "hn_pin_run" in doc


def _holds(outer: Path, inner: Path) -> bool:
    return outer == inner or outer in inner.parents


@contextlib.contextmanager
def _unusable_as(option: str, path: Path):
    """An OSError (or a RuntimeError: Path.resolve on a symlink loop) while checking ``path`` for ``option``
    becomes a DataError naming both."""
    try:
        yield
    except OSError as e:
        raise DataError(f"cannot use {option}: {e.strerror or e}", path=path) from None
    except RuntimeError as e:
        raise DataError(f"cannot use {option}: {e}", path=path) from None


def check_output_path(path, *, protected: Mapping[str, object] | None = None, force: bool = False,
                      option: str = "--out") -> Path:
    """Check that ``path`` may become an output folder, before any work is done; returns it.

    ``path`` is checked as given, the same path the run then writes (a command line expands ``~`` once,
    in its option's type: pipelines.common.user_path). Refused (DataError naming the folder, exit 2 in a
    pipeline), whatever ``force`` says:
      - a path that is, holds or lies inside a ``protected`` folder (label -> path, e.g. {"--case": C}),
        the current working directory, the user's home or the filesystem root, or that is or holds a
        file the run reads (:func:`note_input`; paths resolved, symlinks followed);
      - an existing file, a mount point (a finished run renames its folder into place), or a path below a
        file (``a_file/sub``), one whose parent cannot be created or written (``/proc/x/y``), or a name too
        long for its filesystem (with the temporary sibling's ``.NAME.<hex>.tmp`` around it).
    Refused unless ``force``: an existing, non-empty folder that is not a previous run (no RUN_MARKER).
    Creates nothing (whether the parent folders can be made is tried with a probe folder, removed).
    """
    path = Path(path)
    if str(path) in ("", "."):
        raise DataError(f"{option} names the current folder (expected a folder of its own)", path=path)
    _check_names(path, option)
    with _unusable_as(option, path):
        real = path.resolve()
        _check_guarded(path, real, protected, option)
        if path.is_symlink() or path.exists():
            if not path.is_dir():
                raise DataError(f"exists and is not a folder (expected {option} to name an output folder)",
                                path=path)
            if os.path.ismount(path):  # the finished run replaces --out by renaming, which a mount point refuses
                raise DataError(f"is a mount point, which a finished run cannot replace (expected {option} to name "
                                f"a folder inside it, e.g. {path / 'run'})", path=path)
            empty = next(path.iterdir(), None) is None
            if not (empty or is_previous_run(path) or force):
                raise DataError(f"folder exists, is not empty and is not a previous hn-pin run (it has no "
                                f"{RUN_MARKER}): refusing to replace it; choose another {option} or pass --force",
                                path=path)
        _check_creatable(path, option)
    return path


def check_output_file(path, *, replaceable, what: str, force: bool = False, option: str = "--out") -> Path:
    """Check that the output file ``path`` may be written, before any work is done; returns it. Refused
    (DataError naming it): a folder, a name the filesystem cannot hold, a parent that cannot be created
    or written, a file the run reads (:func:`note_input`, --force or not) and, unless ``force``, an
    existing file for which ``replaceable(path)`` is false (``what`` says what it may replace)."""
    path = Path(path)
    _check_names(path, option)
    with _unusable_as(option, path):
        if path.is_dir():
            raise DataError(f"is a folder (expected {option} to name a file)", path=path)
        real = path.resolve()
        if real in _inputs:
            raise DataError(f"{option} is {real}, a file this run reads; refusing to replace it (choose another "
                            f"{option})", path=path)
        if (path.exists() or path.is_symlink()) and not force and not replaceable(path):
            raise DataError(f"exists and is not {what}: refusing to replace it (choose another {option} or pass "
                            "--force)", path=path)
        _check_creatable(path, option)
    return path


#: Characters a temporary sibling ``.NAME.<8 hex>.tmp`` adds to an output's name.
_TMP_EXTRA = len(".") + len(".12345678.tmp")


def _check_guarded(path: Path, real: Path, protected, option: str) -> None:
    guarded = {f"the {k} folder": v for k, v in (protected or {}).items() if v is not None}
    guarded.update({"the current working directory": Path.cwd(), "your home folder": Path.home(),
                    "the filesystem root": Path(real.anchor)})
    for label, p in guarded.items():
        rp = Path(p).resolve()
        if _holds(real, rp):
            what = "is" if real == rp else "holds"
            raise DataError(f"{option} {what} {label} {rp}; refusing to replace it (choose another {option})",
                            path=path)
        if label.startswith("the --") and _holds(rp, real):
            raise DataError(f"{option} lies inside {label} {rp}; refusing to write there (choose another {option})",
                            path=path)
    _refuse_inputs(path, real, option)


def _refuse_inputs(path: Path, real: Path, option: str) -> None:
    """DataError if the output ``path`` (resolved: ``real``) is or holds a file the run read (note_input)."""
    for f in sorted(_inputs):
        if _holds(real, f):
            what = "is" if real == f else "holds"
            raise DataError(f"{option} {what} {f}, which this run reads; refusing to replace it (choose another "
                            f"{option})", path=path)


def _nearest_existing(folder: Path) -> Path:
    """The innermost folder from ``folder`` up that exists (or the root): the one above its missing parents."""
    missing = [*_missing_parents(folder)]
    return missing[-1].parent if missing else folder


def _check_names(path: Path, option: str) -> None:
    """Every name in ``path`` fits the filesystem (NAME_MAX, usually 255 bytes), the last one with the
    temporary sibling's ``.NAME.<hex>.tmp`` around it: checked on the names alone, before the filesystem
    is asked about a path it would refuse."""
    try:
        name_max = os.pathconf(path.anchor or ".", "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        name_max = 255
    parts = [p for p in path.parts if p != path.anchor]
    for i, part in enumerate(parts):
        extra = _TMP_EXTRA if i == len(parts) - 1 else 0
        n = len(os.fsencode(part))
        if n + extra > name_max:
            raise DataError(f"{option}: the name {part[:24]!r}... is {n} bytes long; expected at most "
                            f"{name_max - extra} (the filesystem's {name_max}"
                            + (f", less {extra} for the temporary .NAME.<hex>.tmp the run writes first" if extra
                               else "") + ")", path=path)


def _check_creatable(path: Path, option: str) -> None:
    """``path``'s missing parent folders and ``path`` itself can be made: a probe folder can be created (and
    is removed) in the nearest existing parent."""
    anc = _nearest_existing(path.parent)
    if not anc.is_dir():
        raise DataError(f"{anc} is not a folder, so {option} {path} cannot be created in it", path=path)
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".hn-pin-probe.", dir=anc))
    except OSError as e:
        raise DataError(f"cannot create {option} in {anc}: {e.strerror or e}", path=path) from None


#: The lock file inside a run's temporary folder while it is written: held (flock) by the writing
#: process, so a later run can tell the folder of a run that was killed (SIGKILL, power loss) and remove it.
WRITING_LOCK = ".hn-pin-writing"


@contextlib.contextmanager
def output_dir(path, marker: Mapping | None = None, option: str = "--out") -> Iterator[Path]:
    """Context manager for a pipeline's output folder ``path``: yields a fresh temporary sibling folder.

    On success ``marker`` (if given) is written into it as :data:`RUN_MARKER` and the temporary folder
    replaces ``path``: a previous ``path`` is moved aside, the new folder renamed in (the one commit
    point), then the old one deleted. The commit runs with SIGINT and SIGTERM blocked in this thread and
    only recorded if another thread receives them; a signal that arrived before the final rename (or was
    recorded by :func:`signals_guarded` and swallowed somewhere) cancels it, so ``path`` is untouched. On any exception, KeyboardInterrupt and :class:`Terminated`
    included, the temporary folder and the parent folders this created are deleted and ``path`` is
    untouched; an OSError (a full disk, ...) becomes one DataError naming ``option``. The temporary
    folder holds :data:`WRITING_LOCK` while it is written: the temporary folders of killed runs into the
    same ``path`` (unlocked) are removed here. Callers check ``path`` first (:func:`check_output_path`);
    this only refuses a ``path`` that is a file.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise DataError("exists and is not a folder (expected an output folder)", path=path)
    created, lock = [], None
    try:
        for folder in reversed([*_missing_parents(path.parent)]):
            folder.mkdir()
            created.append(folder)
        tag = secrets.token_hex(4)
        tmp = path.with_name(f".{path.name}.{tag}.tmp")
        tmp.mkdir()
        lock = _hold_lock(tmp)
    except OSError as e:
        _unmake(created)
        raise DataError(f"cannot create the output folder: {e.strerror}", path=path) from None
    _remove_killed(path, tmp)
    old = path.with_name(f".{path.name}.{tag}.old")
    try:
        with write_errors(path, option, folder=tmp):
            yield tmp
            if marker is not None:
                (tmp / RUN_MARKER).write_text(json.dumps(dict(marker)) + "\n")
            _refuse_inputs(path, path.resolve(), option)   # also what the run read while it wrote
        # Signals are blocked in this thread and, if another thread receives one, only recorded by the
        # handler (signals_quiet): nothing can raise between the renames but the explicit checks.
        with _signals_blocked(), signals_quiet():
            raise_if_signalled()          # a signal some callback swallowed
            (tmp / WRITING_LOCK).unlink(missing_ok=True)
            had_old = path.exists() or path.is_symlink()
            if had_old:
                os.rename(path, old)
            try:
                raise_if_signalled(waiting=True)
                os.rename(tmp, path)      # the commit point
            except BaseException:
                if had_old:
                    os.rename(old, path)
                raise
            # A process-directed signal sent before the rename may have been taken by another thread
            # whose handler only now records it: still undone while the old folder is at hand.
            if signalled() is not None or signal.sigpending() & set(_SIGNALS):
                os.rename(path, tmp)
                if had_old:
                    os.rename(old, path)
                _raise_the_signal()
            if had_old:
                _remove(old)
    except BaseException:
        with signals_quiet():
            _remove(tmp)
            _unmake(created)
        raise
    finally:
        if lock is not None:
            os.close(lock)


def _missing_parents(folder: Path):
    """The folders from ``folder`` up that do not exist yet, innermost first."""
    while not (folder.exists() or folder.is_symlink()) and folder != folder.parent:
        yield folder
        folder = folder.parent


def _unmake(created: list) -> None:
    """Remove the parent folders an output created (outermost first in ``created``), if still empty."""
    for folder in reversed(created):
        with contextlib.suppress(OSError):
            folder.rmdir()


def _hold_lock(folder: Path) -> int | None:
    """Create and lock ``folder``/WRITING_LOCK (an exclusive flock, held until the fd is closed or the process
    ends, however it ends). Locked before it gets its name, so it is never seen unlocked while alive."""
    if fcntl is None:
        return None
    part = folder / f"{WRITING_LOCK}.part"
    fd = os.open(part, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.write(fd, f"{os.getpid()}\n".encode())
        os.rename(part, folder / WRITING_LOCK)
    except BaseException:
        os.close(fd)
        raise
    return fd


def _remove_killed(path: Path, mine: Path) -> None:
    """Remove the temporary folders ``.NAME.<hex>.tmp`` beside ``path`` left by runs that were killed: those
    holding a WRITING_LOCK that nobody holds any more. A live run's folder, and any folder without the lock
    file (not one this package writes), are left alone."""
    if fcntl is None:
        return
    pattern = re.compile(rf"\.{re.escape(path.name)}\.[0-9a-f]{{8}}\.tmp")
    with contextlib.suppress(OSError):
        for p in path.parent.iterdir():
            if p == mine or not pattern.fullmatch(p.name) or p.is_symlink() or not (p / WRITING_LOCK).is_file():
                continue
            try:
                fd = os.open(p / WRITING_LOCK, os.O_RDONLY)
            except OSError:
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue          # held: a run still writing
            try:
                shutil.rmtree(p, ignore_errors=True)
            finally:
                os.close(fd)


def _remove(folder: Path) -> None:
    if folder.is_symlink():
        folder.unlink()
    else:
        shutil.rmtree(folder, ignore_errors=True)


# -- interruption ----------------------------------------------------------------------------------
class Terminated(BaseException):
    """SIGTERM arrived (raised by the handler :func:`signals_guarded` installs; exit status 143)."""


_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_pending: list[int] = []
_quiet = [0]
_depth = [0]


def _on_signal(signum, frame):
    _pending.append(signum)
    if not _quiet[0]:
        raise KeyboardInterrupt if signum == signal.SIGINT else Terminated()


@contextlib.contextmanager
def signals_guarded() -> Iterator[None]:
    """Within the block, SIGINT raises KeyboardInterrupt and SIGTERM raises :class:`Terminated`, and both
    are recorded, so that a signal whose exception some C callback swallowed still cancels the output
    folder's commit (:func:`raise_if_signalled`). The previous handlers are restored on exit. Outside the
    main thread (where Python cannot set handlers) it does nothing."""
    if threading.current_thread() is not threading.main_thread() or _depth[0]:
        yield                     # elsewhere than the main thread, or inside an outer guard: nothing to do
        return
    _depth[0] += 1
    before = {s: signal.getsignal(s) for s in _SIGNALS}
    _pending.clear()
    for s in _SIGNALS:
        signal.signal(s, _on_signal)
    try:
        yield
    finally:
        for s, h in before.items():
            signal.signal(s, h)
        _pending.clear()
        _depth[0] -= 1


@contextlib.contextmanager
def signals_quiet() -> Iterator[None]:
    """Within the block a SIGINT/SIGTERM is only recorded, not raised (for clean-up and the final message)."""
    _quiet[0] += 1
    try:
        yield
    finally:
        _quiet[0] -= 1


def clear_signals() -> None:
    """Forget the signals recorded so far (for a Ctrl-C that served as a live viewer's stop key)."""
    _pending.clear()


def signalled() -> int | None:
    """The first SIGINT/SIGTERM recorded inside :func:`signals_guarded`, or None."""
    return _pending[0] if _pending else None


def raise_if_signalled(waiting: bool = False) -> None:
    """Raise KeyboardInterrupt / Terminated if a signal was recorded. With ``waiting`` (while the signals
    are blocked) a blocked, undelivered signal is taken (consumed and recorded) and raised too."""
    if waiting and threading.current_thread() is threading.main_thread():
        # Take what is pending without waiting: a process-directed signal seen pending here may be
        # delivered to another thread a moment later (its handler then records it), and a blocking
        # sigwait() would wait for it for ever (it hung CI at 28fca6c).
        while (info := signal.sigtimedwait(_SIGNALS, 0)) is not None:
            _pending.append(info.si_signo)
    sig = signalled()
    if sig is not None:
        raise KeyboardInterrupt if sig == signal.SIGINT else Terminated()


def _raise_the_signal(limit: float = 1.0) -> None:
    """Raise the signal recorded or seen pending (see :func:`output_dir`), giving one that another
    thread took up to ``limit`` s to reach its handler; if none ever does, Terminated all the same."""
    end = time.monotonic() + limit
    while time.monotonic() < end:
        raise_if_signalled(waiting=True)
        time.sleep(0.001)
    raise Terminated()


@contextlib.contextmanager
def _signals_blocked() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back (they are delivered when the block ends)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def data_root(cli_value=None) -> Path | None:
    """The validation-data folder: ``cli_value`` (a command-line option) if given, else $HN_PIN_DATA if
    set and non-empty, else None. A named folder that does not exist raises :class:`DataError` saying
    where the name came from."""
    if cli_value is not None and str(cli_value) != "":
        value, source = cli_value, "the command-line option"
    elif os.environ.get(ENV_DATA):
        value, source = os.environ[ENV_DATA], f"the environment variable {ENV_DATA}"
    else:
        return None
    root = Path(value).expanduser()
    if not root.is_dir():
        raise DataError(f"validation-data folder given by {source} does not exist or is not a folder", path=root)
    return root.resolve()
