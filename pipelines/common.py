"""What every pipeline shares: its command line, its output folder, and writing a run's files."""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import re
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np

from hn_pin import __version__
from hn_pin import channels as chn
from hn_pin.cases import load_case
from hn_pin.io import (DataError, Terminated, check_output_path, clear_signals, data_root, float_texts,
                       forget_inputs, output_dir, raise_if_signalled, signals_guarded, signals_quiet, write_csv)
from hn_pin.isomme import write_run_dataset


# -- the command line ------------------------------------------------------------------------------
class Parser(argparse.ArgumentParser):
    """argparse with two fixes for users: an option value may be a negative number in any float spelling
    (``--dt -1e-4`` reaches the option's check and gets its message, instead of "expected one argument"),
    and a command-line error is one line ``error: ...`` on stderr with exit status 2 (see --help)."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self._negative_number_matcher = re.compile(
            r"^-(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?$|^-(?:inf|infinity|nan)$", re.I)

    def error(self, message):
        self.exit(2, f"error: {message} (see --help)\n")


def finite_float(text: str) -> float:
    """argparse type: a finite number (NaN and inf refused)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def positive_int(text: str) -> int:
    """argparse type: a whole number >= 1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return v


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    v = finite_float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def user_path(text: str) -> Path:
    """argparse type of every path option: the path, with a leading ``~`` or ``~user`` expanded to that home
    folder, as a shell does before the command sees it (a shell leaves ``--out=~/x`` alone). Expanded here,
    once: the checks and the run then use the same path."""
    if not text:
        raise argparse.ArgumentTypeError("expected a path, got an empty string")
    p = Path(text)
    try:
        return p.expanduser()
    except RuntimeError:   # ~user of a user that does not exist
        raise argparse.ArgumentTypeError(f"{text!r}: no such user's home folder") from None


def t1_angle(text: str) -> float:
    """argparse type of --t1-angle: a finite number of degrees within hn_pin.checks.T1_ANGLE_LIMIT_DEG."""
    from hn_pin.checks import t1_angle_deg
    return t1_angle_deg(finite_float(text), "the value", argparse.ArgumentTypeError)


#: Dask's address schemes a running scheduler can be reached by (distributed.comm's registry, less
#: "inproc", which only reaches a scheduler inside this process).
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
#: s: how long connecting to a --scheduler may take, handshake and identity included, before it fails.
SCHEDULER_TIMEOUT_S = 10.0


def scheduler_address(text: str) -> str:
    """argparse type of --scheduler: a Dask scheduler's address ``[SCHEME://]HOST:PORT`` (checked for form
    only; whether it answers is tried by :func:`connect_scheduler`)."""
    m = re.fullmatch(r"(?:([A-Za-z][A-Za-z0-9+.-]*)://)?(\[[0-9A-Fa-f:.]+\]|[^\s/:\[\]@]+):(\d{1,5})/?", text)
    expected = (f"expected the address of a running Dask scheduler, [SCHEME://]HOST:PORT with SCHEME one of "
                f"{', '.join(SCHEDULER_SCHEMES)} (e.g. tcp://127.0.0.1:8786), got {text!r}")
    if m is None or (m.group(1) or "tcp").lower() not in SCHEDULER_SCHEMES or not 1 <= int(m.group(3)) <= 65535:
        raise argparse.ArgumentTypeError(expected)
    return text


def quiet_dask() -> None:
    """Keep Dask's own log lines (a worker's "Async instruction ... cancelled" when a sweep is stopped,
    a nanny's "still alive after 4 s, killing") off stderr: only its errors are shown, here and in the
    worker processes started after this (they read DASK_LOGGING__DISTRIBUTED from the environment), and
    none at all once a Ctrl-C or SIGTERM was received (hn_pin.io.signalled: the cluster's shutdown then
    logs cancelled tasks as errors), so that stopping a run prints its one line. What a sweep has to say,
    it says itself."""
    import logging
    import os
    os.environ["DASK_LOGGING__DISTRIBUTED"] = "error"
    log = logging.getLogger("distributed")
    log.setLevel(logging.ERROR)
    for h in log.handlers:       # distributed's own stderr handler, shared by its loggers
        if _no_dask_log_after_signal not in h.filters:
            h.addFilter(_no_dask_log_after_signal)


def _no_dask_log_after_signal(record) -> bool:
    from hn_pin.io import signalled
    return signalled() is None


#: Dask settings of the local cluster a sweep or an identification starts (hn_pin's runs are CPU-bound Python
#: and compiled code on a few cores, so Dask's periodic monitors compete with them): the workers' statistical
#: profiler off (it samples each worker thread's stack every 10 ms, for the dashboard's profile page), and the
#: event-loop health check (every 20 ms), the system monitor (500 ms) and the memory monitor (100 ms) of the
#: scheduler, the nannies and the workers at 1-5 s. Measured on 2 cores (256-run demo sweep, 3 runs each way):
#: the main process (scheduler, nannies, client) used 0.46-0.88 s of CPU during the tasks with Dask's defaults,
#: 0.15-0.18 s with these. A scheduler given by --scheduler keeps its own settings.
LOCAL_CLUSTER_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
                        "distributed.admin.system-monitor.interval": "5s",
                        "distributed.worker.memory.monitor-interval": "5s"}


def local_cluster_options() -> dict:
    """The keyword arguments of distributed.LocalCluster for the local cluster a sweep or an identification
    starts, after :func:`quiet_dask`: its dashboard on any free loopback port (never a warning that 8787 is
    already in use) and pipelines._dask_worker preloaded into each worker, which then leaves a Ctrl-C to
    this process (it stops the cluster and says `interrupted`)."""
    quiet_dask()
    return {"dashboard_address": "127.0.0.1:0", "preload": ["pipelines._dask_worker"]}


def connect_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT_S):
    """A distributed.Client on the Dask scheduler at ``address`` (already checked by
    :func:`scheduler_address`). The scheduler is first asked who it is over one connection that must
    answer within ``timeout`` s: a port that is closed, a server that is not Dask (which would leave
    Dask's own connect waiting for ever for its handshake) or a Dask worker instead of a scheduler is
    one DataError naming --scheduler."""
    import asyncio
    from distributed import Client
    from distributed.comm import connect
    quiet_dask()
    expected = "expected the address of a running Dask scheduler, e.g. tcp://HOST:8786"

    async def identity():
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    try:
        info = asyncio.run(asyncio.wait_for(identity(), timeout))
    except (asyncio.TimeoutError, TimeoutError):
        raise DataError(f"--scheduler {address}: no answer as a Dask scheduler within {timeout:g} s; "
                        f"{expected}") from None
    except Exception as exc:  # noqa: BLE001 - refused, reset, or bytes that are not Dask's protocol
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DataError(f"--scheduler {address}: cannot connect ({why}); {expected}") from None
    kind = info.get("type") if isinstance(info, dict) else None
    if kind != "Scheduler":
        raise DataError(f"--scheduler {address}: answers as {kind or 'something other than Dask'!s}, not as a "
                        f"Dask scheduler; {expected}")
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise DataError(f"--scheduler {address}: cannot connect ({exc}); {expected}") from None


def parser(description: str, out_default: str, case: bool = True) -> argparse.ArgumentParser:
    """The options every pipeline shares. The pipeline's name (written into its output folder's marker)
    is the last part of `out_default` ("out/static" -> "static")."""
    ap = Parser(description=description)
    ap.set_defaults(pipeline_name=Path(out_default).name)
    ap.add_argument("--out", type=user_path, default=Path(out_default), help=f"output folder (default {out_default}); "
                    "it may replace only an empty folder or a previous hn-pin run (see --force)")
    ap.add_argument("--force", action="store_true",
                    help="allow --out to replace an existing folder that is not a previous hn-pin run (never "
                         "one that is, holds or lies inside --case, --data or the working directory)")
    ap.add_argument("--dt", type=positive_float, default=1e-4, help="integration step, s (default 1e-4)")
    ap.add_argument("--params", type=user_path, default=None,
                    help="parameter-set file (default: the pipeline's own, under hn_pin/params/)")
    if case:
        ap.add_argument("--data", default=None,
                        help="folder holding the validation cases (default $HN_PIN_DATA); without it the "
                             "pipeline runs on embedded defaults and scores nothing")
        ap.add_argument("--case", type=user_path, default=None,
                        help="a case folder in the validation-data layout (overrides --data)")
    ap.add_argument("--view", action="store_true",
                    help="replay the run in a live meshcat server in the browser (prints its URL)")
    return ap


def check_output(args, **protected) -> Path:
    """Check --out before any simulation (hn_pin.io.check_output_path): refuse a file, a path below a file
    or an unwritable place, a non-empty folder that is not a previous hn-pin run (unless --force), and,
    always, a folder that is, holds or lies inside --case or --data (or the `protected` folders, label ->
    path), or that is or holds a file the run reads (--params and its spring file, loaded here to know
    them, the case's files, an ISO-MME data set, ...: hn_pin.io.note_input), the working directory, home.
    Raises DataError (one line, exit 2)."""
    protected = {"--case": getattr(args, "case", None), **protected}
    if hasattr(args, "data"):
        try:
            protected["--data"] = data_root(args.data)
        except DataError:     # a data folder that does not exist holds nothing to protect; where it is
            pass              # needed, find_case says so
    if getattr(args, "params", None) is not None:
        from hn_pin.passive import load_passive
        load_passive(args.params)     # its files (and a bad file's error) are known before anything runs
    return check_output_path(args.out, protected=protected, force=getattr(args, "force", False))


@contextlib.contextmanager
def output(args, **protected):
    """The temporary folder to write the run into (hn_pin.io.output_dir over --out, checked again with all
    that the run read by now): it becomes --out, with the run marker, only when the block ends without
    error or signal."""
    check_output(args, **protected)
    marker = {"hn_pin_run": getattr(args, "pipeline_name", "run"), "version": __version__}
    with output_dir(args.out, marker=marker) as d:
        yield d


def check_case_steps(dt: float, cases, data, option: str = "--dt") -> None:
    """:func:`check_steps` for the run of each case id (hn_pin.sweep.prepare: as sweeps and identification
    run them), before any run; `option` names where dt was given."""
    from hn_pin import sweep as sw
    for c in cases:
        prep = sw.prepare(c, None if data is None else str(data), dt)
        t_end = prep.settings["t_end"]
        check_steps(dt, prep.base.t0, prep.base.t_end if t_end is None else t_end, option, f"the run of {c}")


def check_steps(dt: float, t0: float, t_end: float, option: str = "--dt", what: str = "the run",
                output_dt: float | None = None) -> None:
    """The rules of a fixed step (hn_pin.integrate: MAX_STEP, step_counts): dt at most MAX_STEP, and the run
    from t0 to t_end (s), `what`, a whole number of steps dt, at least one (and one output step `output_dt`,
    if given). Checked before simulating; a DataError names `option` and what it must divide."""
    from hn_pin.integrate import MAX_STEP, step_counts
    if dt > MAX_STEP:
        raise DataError(f"{option} {dt:g}: expected a step of at most {MAX_STEP:g} s (the neck's fast modes need "
                        "at most 1 ms; 1e-4 s is the default)")
    span = t_end - t0
    shortest = max(dt, output_dt or dt)
    if span < shortest * (1 - 1e-9):
        raise DataError(f"{what} lasts {span:g} s, shorter than one {'output step' if shortest > dt else 'step'} of "
                        f"{shortest:g} s ({option} {dt:g}); expected a longer run or a smaller {option}")
    def divides(step):
        try:
            step_counts(step, t0, t_end, error=DataError)
            return True
        except DataError:
            return False
    if not divides(dt):
        nice = [k * 10.0 ** e for e in range(-3, -7, -1) for k in (5, 2.5, 2, 1)]
        fits = next((f"{x:g}" for x in nice if x <= dt and divides(x)), repr(span / math.ceil(span / dt)))
        raise DataError(f"{option} {dt:g} does not divide {what}: {span:g} s = {span / dt:.6g} steps; expected a "
                        f"step that divides it, e.g. {fits} s")


def report_warnings(run) -> None:
    """Print each of the run's warnings (Run.warnings) as one `warning: ...` line on stderr."""
    for w in getattr(run, "warnings", []):
        print(f"warning: {w}", file=sys.stderr)


def find_case(args, case_id: str | None):
    """The case to score against: --case, else DATA/case_id, else None (with the reason on stderr)."""
    if args.case is not None:
        return load_case(args.case)
    if case_id is None:
        raise DataError("no case given (expected --case DIR, a folder holding case.toml)")
    root = data_root(args.data)
    if root is None:
        print(f"note: no validation data (--data or HN_PIN_DATA): running on embedded defaults; "
              f"case '{case_id}' cannot be scored", file=sys.stderr)
        return None
    folder = root / case_id
    if not folder.is_dir():
        raise DataError(f"no case folder '{case_id}' in the validation-data folder", path=root)
    return load_case(folder)


def write_run(folder: Path, run, hn, meta: dict) -> None:
    """timeseries.csv (every model channel) and run.json (settings, tone, channel dictionary) into folder."""
    texts = {code: float_texts(v) for code, v in run.channels.items()}  # one formatting for both files
    write_csv(folder / "timeseries.csv", run.t, run.channels, texts=texts)
    info = {**meta, "settings": run.settings, "muscle_tone_Nm": dict(zip(hn.joint_ids, run.tone.tolist())),
            "q0": run.q0.tolist(), "warnings": list(getattr(run, "warnings", [])),
            "channels": {code: dict(zip(("description", "unit"), chn.describe(code))) for code in run.channels}}
    write_json(folder / "run.json", info)
    write_run_dataset(folder / "iso-mme", run, meta, texts=texts)  # the same channels, an ISO/TS 13499 data set


def display(run, trace=None, sled=None):
    """Configurations (and measured head path) for the playback. With `sled` ((N, 2) T1 x, z in a sled or
    vehicle frame, m) the run is shown in that frame, else in the ground frame: the neck's dynamics are the
    same, but a 15 g sled travels metres while the head moves centimetres."""
    q = full_configurations(run)
    if sled is None:
        return q, trace, ""
    shift = q[:, :2] - np.asarray(sled, float)
    q = q.copy()
    q[:, :2] = sled
    if trace is not None:
        trace = np.asarray(trace, float) - np.column_stack([shift[:, 0], np.zeros(len(q)), shift[:, 1]])
    return q, trace, " (sled frame)"


def finish(d: Path, run, hn, meta: dict, scores: dict, title: str, scores_name: str = "scores.json",
           trace=None, n_posture: int = 6, sled=None, plots=None, helper=None) -> None:
    """The files every pipeline writes besides its plots: timeseries.csv, run.json, scores, the posture
    strip and playback.html (with the measured head path, where there is one; in the `sled` frame if
    given, see display). ``plots`` (a function of no argument, or None) draws the pipeline's other plots:
    it, the posture strip and the playback page are made in a child process (:func:`alongside`) while this
    one writes the rest. With ``helper`` (a :class:`Helper` started by the pipeline, whose work is
    :func:`draw_outputs`) they are its job instead, and ``plots`` is the list of responses to plot."""
    q_full = full_configurations(run)
    q, trace, frame = display(run, trace, sled)
    page = (q, trace, f"hn-pin: {title}{frame}", overlays(run, q))
    (d / "plots").mkdir(exist_ok=True)
    if helper is not None:
        helper.submit(d, Traces(run.t, run.channels), plots, title, n_posture, page, q_full)
        block = helper.done()
    else:
        def draw():
            draw_outputs(d, run, None, title, n_posture, page, hn=hn, q_full=q_full)
            if plots is not None:
                plots()
        block = alongside(draw)
    with block:
        write_run(d, run, hn, meta)
        write_json(d / scores_name, {**scores, "warnings": list(getattr(run, "warnings", []))})


def fork_safe() -> bool:
    """Whether this process may fork a helper: os.fork exists and no other thread runs but the BLAS
    libraries' unnamed worker pools (fork-safe by their pthread_atfork handlers). A child forked while some
    other thread holds a lock can block forever on it (seen with the ZMQ threads a meshcat server leaves in
    the process: the child hung on a futex right after the fork), so with any other Python thread, or an
    OS thread named otherwise than the main one (ZMQ's "ZMQbg/..."), the pipelines do that work in this
    process instead, one part after the other."""
    import os
    import threading
    if not hasattr(os, "fork") or threading.active_count() > 1:
        return False
    tasks = Path("/proc/self/task")
    if not tasks.is_dir():
        return True
    try:
        main = (tasks / str(os.getpid()) / "comm").read_text()
        return all((t / "comm").read_text() == main for t in tasks.iterdir())
    except OSError:  # a thread that ended while listed: look again next time, do not fork now
        return False


def _fork() -> int:
    """os.fork with SIGINT and SIGTERM held back across it. The child sets both to their default action
    (and unblocks them) before it can take one; otherwise a signal arriving just as the child starts (a
    Ctrl-C, or the SIGTERM of :meth:`Helper.stop` when the pipeline fails at once) would raise this
    process's Python exception in the child, which would then go on running this process's code (seen:
    a forked copy of the test suite, waited for for ever)."""
    import os
    import signal
    both = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, both)
    try:
        pid = os.fork()
    except BaseException:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
        raise
    if pid == 0:
        for sig in both:
            signal.signal(sig, signal.SIG_DFL)
        _die_with_parent()
        signal.pthread_sigmask(signal.SIG_UNBLOCK, both)
        return 0
    signal.pthread_sigmask(signal.SIG_SETMASK, old)
    return pid


def _die_with_parent() -> None:
    """A forked child asks for SIGTERM when its parent ends (Linux's PR_SET_PDEATHSIG), so that no child
    outlives a parent that was killed (e.g. a helper's own plotting child when the pipeline stops the
    helper) and writes into an output folder being removed; a parent already gone ends it at once."""
    import os
    import signal
    if not sys.platform.startswith("linux"):
        return
    parent = os.getppid()
    try:
        import ctypes
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)  # 1: PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent ended before the request took effect
        os._exit(1)


def _child(result_fd: int, body) -> None:
    """A forked child's whole life: body(), any exception sent back through result_fd (raised in the
    parent), and os._exit (status 0 or 1) without ever returning into the parent's code."""
    import os
    code = 1
    try:
        body()
        code = 0
    except BaseException as exc:  # noqa: BLE001 - everything goes back to the parent
        _send_exception(result_fd, exc)
    finally:
        os._exit(code)


def _end_child(pid: int, grace: float = 5.0) -> None:
    """Terminate a forked child and reap it: SIGTERM, then SIGKILL if it is still there after ``grace`` s."""
    import os
    import signal
    import time
    with contextlib.suppress(OSError):
        os.kill(pid, signal.SIGTERM)
    end = time.monotonic() + grace
    try:
        while time.monotonic() < end:
            if os.waitpid(pid, os.WNOHANG)[0] == pid:
                return
            time.sleep(0.01)
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    except ChildProcessError:
        return


@contextlib.contextmanager
def alongside(fn):
    """Run ``fn()`` in a forked child process while the block runs in this one, and wait for it at the end
    of the block: on 2 cores the plots (matplotlib's import and drawing, ~1 s) then cost no wall time
    beyond the rest of the output. An exception of fn is raised here, after the block (the same exception,
    pickled across; if it cannot be pickled, a RuntimeError with its text). If the block fails or is
    interrupted, the child is terminated and reaped before the exception goes on, so nothing writes into
    an output folder being removed. The child takes SIGINT and SIGTERM with their default action (a
    Ctrl-C ends both processes; this one reports it). Where forking is not safe (:func:`fork_safe`) fn
    runs before the block, in this process."""
    import os
    if not fork_safe():
        fn()
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    r, w = os.pipe()
    pid = _fork()
    if pid == 0:  # the child: fn, its outcome through the pipe, and out without running the parent's code
        _child(w, lambda: (os.close(r), fn()))
    os.close(w)
    done = False
    try:
        yield
        with os.fdopen(r, "rb") as f:
            r = None
            blob = f.read()
        _, status = os.waitpid(pid, 0)
        done = True
    finally:
        if r is not None:
            os.close(r)
        if not done:
            _end_child(pid)
    if status != 0:
        _raise_child(blob, status, fn)


class Helper:
    """A forked child process that gets ready at once and works later: it runs ``ready()`` (e.g. the import
    of matplotlib, ~0.4 s) while this process simulates, then waits for :meth:`submit`'s arguments and runs
    ``work(*args)`` on them while this process writes its own files. :meth:`done` (a context manager around
    that writing) waits for the child at its end and raises the child's exception, as :func:`alongside`
    does; :meth:`stop` (also on leaving the ``with Helper(...)`` block) terminates and reaps a child still
    running, so an error or signal anywhere leaves no process behind and nothing writing into an output
    folder being removed. The arguments go through an unlinked temporary file made before the fork (a
    pipe would block this process until the child has finished getting ready). Where forking is not safe
    (:func:`fork_safe`), ready and work run here, at submit."""

    def __init__(self, ready, work):
        import os
        import tempfile
        self._ready, self._work, self.pid = ready, work, None
        if not fork_safe():
            return
        self._file = tempfile.TemporaryFile()
        sys.stdout.flush()
        sys.stderr.flush()
        go_r, self._go = os.pipe()
        self._result, res_w = os.pipe()
        pid = _fork()
        if pid == 0:
            def body():
                os.close(self._go)
                os.close(self._result)
                ready()
                if os.read(go_r, 1) == b"1":  # b"": this process gave up, nothing to do
                    import pickle
                    self._file.seek(0)
                    work(*pickle.load(self._file))
            _child(res_w, body)
        os.close(go_r)
        os.close(res_w)
        self.pid = pid

    def submit(self, *args) -> None:
        import os
        import pickle
        if self.pid is None:
            self._ready()
            self._work(*args)
            return
        pickle.dump(args, self._file, protocol=pickle.HIGHEST_PROTOCOL)
        self._file.flush()
        with contextlib.suppress(BrokenPipeError):  # a child that failed getting ready: done() raises why
            os.write(self._go, b"1")
        os.close(self._go)
        self._go = None

    @contextlib.contextmanager
    def done(self):
        yield
        if self.pid is not None:
            import os
            with os.fdopen(self._result, "rb") as f:
                self._result = None
                blob = f.read()
            _, status = os.waitpid(self.pid, 0)
            self.pid = None
            if status != 0:
                _raise_child(blob, status, self._work)

    def stop(self) -> None:
        import os
        for fd in ("_go", "_result"):
            if getattr(self, fd, None) is not None:
                with contextlib.suppress(OSError):
                    os.close(getattr(self, fd))
                setattr(self, fd, None)
        if self.pid is not None:
            _end_child(self.pid)
            self.pid = None
        if getattr(self, "_file", None) is not None:
            self._file.close()
            self._file = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def _send_exception(fd, exc) -> None:
    import os
    import pickle
    text = f"{type(exc).__name__}: {exc}"
    try:
        blob = pickle.dumps((text, exc))
    except Exception:  # noqa: BLE001
        blob = pickle.dumps((text, None))
    with contextlib.suppress(OSError):
        with os.fdopen(fd, "wb") as f:
            f.write(blob)


def _raise_child(blob: bytes, status: int, fn) -> None:
    import pickle
    name = getattr(fn, "__name__", fn)
    if not blob:
        raise RuntimeError(f"the child process of {name} ended with wait status {status}")
    try:
        text, exc = pickle.loads(blob)
    except Exception:  # noqa: BLE001 - an exception class that does not unpickle
        text, exc = "(its exception could not be read back)", None
    if not isinstance(exc, BaseException):
        exc = RuntimeError(f"in the child process of {name}: {text}")
    raise exc


def import_outputs() -> None:
    """An output helper's ready(): matplotlib's Agg canvas (hn_pin.plots), meshcat and Pinocchio's
    MeshcatVisualizer (hn_pin.playback's), imported - ~0.6 s, spent while the parent simulates."""
    from hn_pin.playback import meshcat_visualizer
    meshcat_visualizer()
    import meshcat.animation  # noqa: F401

    import hn_pin.plots  # noqa: F401
    import hn_pin.scores  # noqa: F401


_CHILD: dict = {}


class Traces(NamedTuple):
    """What the output helper draws of a run: its times (s) and channels. Only these go to it: the run
    itself also holds its force elements and model, whose unpickling would import the compiled kernels
    (~0.4 s) into a helper that draws."""

    t: np.ndarray
    channels: dict


def _prepare_outputs() -> None:
    """run_case's helper ready(): the imports of import_outputs and the model, kept for _draw_prepared."""
    from hn_pin.model import load_model
    import_outputs()
    _CHILD["hn"] = load_model()


def _draw_prepared(d, traces, responses, title, n_posture, page, q_full) -> None:
    draw_outputs(d, traces, responses, title, n_posture, page, hn=_CHILD["hn"], q_full=q_full)


def draw_outputs(d: Path, run, responses, title: str, n_posture: int, page, hn=None, q_full=None) -> None:
    """An output helper's work, for a run (or its :class:`Traces`, with q_full, the full model's q at each
    sample, given): one plot per response (hn_pin.scores.plot_responses; none if responses is None), the
    posture strip of model hn (default: hn_pin.model.load_model()) and the playback page, page =
    (configurations, measured head path or None, title, overlays or None) as from display(); the muscle
    activations' plot of a run with muscles. Most response plots are drawn
    by a child forked from this process (:func:`alongside`: its imports are this one's) while this one
    draws the posture strip, the page and the rest: on 2 cores the drawing then takes half the time once
    the parent pipeline has written its own files."""
    from hn_pin.model import load_model
    from hn_pin.playback import export_html
    from hn_pin.plots import posture_strip
    from hn_pin.scores import plot_responses
    hn = hn or load_model()
    responses = list(responses or [])
    # here the posture strip, the page and as many plots as leaves the child a like share (the strip and
    # the page take about three plots' time); the child, forked from this prepared process, the rest
    k = max(0, (len(responses) - 3) // 2)
    with alongside(lambda: plot_responses(run, responses[k:], d / "plots", title)) if responses[k:] else \
            contextlib.nullcontext():
        plot_responses(run, responses[:k], d / "plots", title)
        posture_strip(d / "plots" / "posture.png", hn, run.t,
                      full_configurations(run) if q_full is None else q_full, n=n_posture, title=title)
        act = muscle_activations(run)
        if act:
            from hn_pin.plots import activation_plot
            activation_plot(d / "plots" / "activations.png", run.t, act, f"{title}: muscle activations")
        q, trace, page_title, extra = page
        export_html(d / "playback.html", hn, run.t, q, title=page_title, trace=trace, overlays=extra)


def muscle_activations(run) -> dict:
    """{muscle name: activation (len(run.t),)} of a run with muscles, from its activation channels; {} for
    a run without."""
    from hn_pin.channels import MUSCLE_CODE, MUSCLE_QUANTITIES, muscle_code
    dim = next(q[0] for q in MUSCLE_QUANTITIES if q[1] == "activation")
    codes = {name: muscle_code(name, dim) for name in MUSCLE_CODE}
    return {name: run.channels[c] for name, c in codes.items() if c in run.channels}


def overlays(run, q) -> dict | None:
    """What the playback draws beside the bodies of a run with muscles or a contact (hn_pin.forces.Forces.
    overlay), at the displayed configurations q (base as displayed, neck as run); None for neither."""
    f = getattr(run, "forces", None)
    if f is None or (f.muscles is None and f.contact is None):
        return None
    qn = run.full.q if getattr(run, "full", None) is not None else run.traj.q
    return f.overlay(np.hstack([np.asarray(q, float)[:, :3], qn]), act=run.traj.act)


def view(args, run, hn, title: str, trace=None, sled=None) -> None:
    """--view: replay the run in a live meshcat server (loopback) until Ctrl-C, then stop the server."""
    if getattr(args, "view", False):
        from hn_pin.playback import serve
        q, trace, frame = display(run, trace, sled)
        serve(hn, run.t, q, trace=trace, title=f"hn-pin: {title}{frame}", overlays=overlays(run, q))
        clear_signals()   # Ctrl-C is how the live viewer is stopped: not an interruption of the run


def write_json(path: Path, obj) -> None:
    def default(o):
        if isinstance(o, (np.floating, np.integer)):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, Path):
            return str(o)
        raise TypeError(f"cannot write {type(o).__name__} to JSON")
    path.write_text(json.dumps(obj, indent=2, default=default, allow_nan=False) + "\n")


def full_configurations(run) -> np.ndarray:
    """The full model's q (base + neck) at every output sample."""
    c = run.channels
    base = np.column_stack([c[chn.C["t1_x"]] + run.q0[0], c[chn.C["t1_z"]] + run.q0[1], c[chn.C["t1_pitch"]]])
    return np.hstack([base, run.traj.q])


def main_guard(fn):
    """Run a pipeline's main: an error the user caused (hn_pin.errors.UserError) prints one clear line and
    exits 2, not a traceback; a file of hn-pin's own missing (hn_pin.resources.ResourceError: a broken
    installation, not the user's input) one line too, exit 1; Ctrl-C prints `interrupted` (exit 130),
    SIGTERM `terminated` (exit 143), an output folder being written is then removed (hn_pin.io.output_dir)
    and a previous one kept. Anything else is a bug and keeps its traceback."""
    from hn_pin.errors import UserError
    from hn_pin.resources import ResourceError
    forget_inputs()               # what this run reads, it records anew (hn_pin.io.note_input)
    with signals_guarded():
        try:
            code = fn()
            raise_if_signalled()      # a Ctrl-C that some C callback swallowed still ends the run
            return code
        except (UserError, ResourceError) as exc:
            with signals_quiet():
                print(f"error: {exc}", file=sys.stderr)
                return 2 if isinstance(exc, UserError) else 1
        except KeyboardInterrupt:
            with signals_quiet():
                print("interrupted", file=sys.stderr)
                return 130
        except Terminated:
            with signals_quiet():
                print("terminated", file=sys.stderr)
                return 143


# -- one case through the runner ---------------------------------------------------------------------
def run_case(args, kind: str, pipeline: str, case=None, options=None, extra=None, n_posture: int = 6) -> int:
    """The body of a case pipeline's main: build the setup (hn_pin.runner), simulate, score, write every
    output (titled with the case's own id and title), print the scores. `case` the loaded case or None
    (embedded default); `extra(scores)` adds pipeline-specific entries to scores.json. The plots and the
    playback page are made by a :class:`Helper` child forked first: its imports and model (~0.7 s) are
    ready while this process imports the runner and simulates, its drawing runs while this one writes."""
    with Helper(_prepare_outputs, _draw_prepared) as helper:
        from hn_pin import runner
        from hn_pin.criteria import summary as criteria
        from hn_pin.model import load_model
        from hn_pin.scores import print_scores, score_responses
        check_output(args)
        hn = load_model()
        setup = runner.build(case, kind, params=args.params, dt=args.dt, **(options or {}))
        if setup.tone and setup.initial == "passive":
            raise DataError("--initial passive: the sagged posture without muscle tone is for a PMHS; expected "
                            f"--initial neutral for this volunteer case ([case] subject 'volunteer')",
                            path=setup.case.path if setup.case is not None else None)
        check_steps(args.dt, setup.base.t0, setup.base.t_end if setup.t_end is None else setup.t_end,
                    what=f"the run of {setup.case_id}")
        run = runner.simulate(setup, hn)
        trace, sled = runner.display(setup, run, hn)
        with output(args) as d:
            rs = runner.responses(setup, run, hn)
            scores = score_responses(run, rs, None, setup.case_id, setup.title)
            scores["criteria"] = criteria(run.channels, run.t)
            if extra is not None:
                extra(scores)
            finish(d, run, hn, {"pipeline": pipeline, "case": setup.case_id, "title": setup.title}, scores,
                   setup.title, trace=trace, n_posture=n_posture, sled=sled, plots=rs, helper=helper)
    print(f"{pipeline}: {setup.case_id} ({setup.title}) -> {args.out}")
    print(f"  T1 input: {run.settings['base_motion']}")
    print_scores(scores)
    report_warnings(run)
    view(args, run, hn, setup.title, trace, sled)
    return 0
