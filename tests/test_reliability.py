"""Issue 7, end to end: --out never loses a file, every bad input gets one line and exit 2 (no traceback),
non-physical results are reported as warnings, Ctrl-C and SIGTERM end a run cleanly (exit 130 / 143, no
temporary folder, the previous output intact)."""
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from hn_pin import runner
from hn_pin.io import RUN_MARKER, DataError, Terminated, output_dir, signals_guarded
from pipelines import cadaver, play, static

REPO = Path(__file__).resolve().parent.parent


def run_main(main, argv):
    """(exit status, stderr lines) of a pipeline's main, argparse's own exits included."""
    try:
        return main(argv), None
    except SystemExit as e:
        return e.code, None


def one_error_line(capsys, main, argv, *words):
    code, _ = run_main(main, [str(a) for a in argv])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, (argv, code, err)
    assert len(lines) == 1 and lines[0].startswith("error: "), (argv, err)
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def no_simulation(monkeypatch):
    """Make any simulation fail the test: the checks must come first."""
    def boom(*a, **k):
        raise AssertionError("simulated before checking --out")
    monkeypatch.setattr(static, "run_static", boom)
    monkeypatch.setattr(runner, "simulate", boom)      # every case pipeline simulates through the runner


def leftovers(parent: Path):
    return sorted(p.name for p in parent.iterdir() if p.name.endswith((".tmp", ".old")))


# ------------------------------------------------------------------------------------------- 1. --out
def test_out_refuses_a_folder_that_is_not_a_previous_run(tmp_path, capsys, monkeypatch):
    """Issue 7: `--out mine` deleted mine/thesis.txt and mine/sub/."""
    mine = tmp_path / "mine"
    (mine / "sub").mkdir(parents=True)
    (mine / "thesis.txt").write_text("x")
    no_simulation(monkeypatch)
    one_error_line(capsys, static.main, ["--duration", "0.05", "--out", mine], "mine", "not a previous hn-pin run",
                   "--force")
    assert (mine / "thesis.txt").read_text() == "x" and (mine / "sub").is_dir()


def test_out_replaces_a_previous_run_and_force_replaces_any_folder(tmp_path):
    out = tmp_path / "run"
    assert static.main(["--duration", "0.05", "--out", str(out)]) == 0
    marker = json.loads((out / RUN_MARKER).read_text())
    assert marker["hn_pin_run"] == "static" and marker["version"]
    (out / "stale.txt").write_text("from the previous run")
    assert static.main(["--duration", "0.05", "--out", str(out)]) == 0      # a previous run: replaced
    assert not (out / "stale.txt").exists() and (out / "summary.json").is_file()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("x")
    assert static.main(["--duration", "0.05", "--out", str(mine), "--force"]) == 0
    assert not (mine / "notes.txt").exists() and (mine / RUN_MARKER).is_file()
    assert leftovers(tmp_path) == []


@pytest.fixture
def case(tmp_path, data_dir):
    c = tmp_path / "C"
    shutil.copytree(data_dir / "stemper-2004-rear-2.6", c)
    return c


@pytest.mark.parametrize("where", ["is", "is_force", "holds", "holds_force", "inside", "symlink"])
def test_out_never_touches_the_case_folder(tmp_path, case, capsys, monkeypatch, where):
    """Issue 7: `cadaver --case C --out C` deleted the case and exited 0; a folder holding it too."""
    no_simulation(monkeypatch)
    before = sorted(str(p.relative_to(case)) for p in case.rglob("*"))
    out = {"is": case, "is_force": case, "holds": tmp_path, "holds_force": tmp_path, "inside": case / "run",
           "symlink": tmp_path / "link"}[where]
    if where == "symlink":
        out.symlink_to(case, target_is_directory=True)
    words = {"inside": "lies inside the --case folder"}.get(where, "the --case folder")
    one_error_line(capsys, cadaver.main, ["--case", case, "--out", out] + (["--force"] * where.endswith("force")),
                   words)
    assert sorted(str(p.relative_to(case)) for p in case.rglob("*")) == before


def test_out_never_touches_the_data_folder(tmp_path, data_dir, capsys, monkeypatch):
    no_simulation(monkeypatch)
    data = tmp_path / "data"
    shutil.copytree(data_dir / "stemper-2004-rear-2.6", data / "stemper-2004-rear-2.6")
    for out in (data, data / "stemper-2004-rear-2.6", data / "new", tmp_path):
        one_error_line(capsys, cadaver.main, ["--data", data, "--out", out, "--force"], "--data folder")
    assert (data / "stemper-2004-rear-2.6" / "case.toml").is_file()


@pytest.mark.parametrize("kind", ["file", "below_a_file", "proc"])
def test_out_that_cannot_be_a_folder_is_refused_before_simulating(tmp_path, capsys, monkeypatch, kind):
    """Issue 7: an --out that is a file was rejected only after the whole run; a_file/sub, /proc/x/y
    gave tracebacks."""
    no_simulation(monkeypatch)
    f = tmp_path / "a_file"
    f.write_text("keep")
    out = {"file": f, "below_a_file": f / "sub", "proc": Path("/proc/x/y")}[kind]
    if kind == "proc" and not Path("/proc").is_dir():
        pytest.skip("no /proc on this system")
    one_error_line(capsys, static.main, ["--out", out], str(out))
    assert f.read_text() == "keep"


def test_report_refuses_to_replace_a_plots_folder_that_is_not_its_own(tmp_path, capsys, monkeypatch):
    """The report replaces plots/ beside --report: never a user's plots/ folder (checked before any run)."""
    from pipelines import report
    monkeypatch.setattr(report, "run_all", lambda *a: (_ for _ in ()).throw(AssertionError("ran")))
    mine = tmp_path / "mine"
    (mine / "plots").mkdir(parents=True)
    (mine / "plots" / "figure1.png").write_bytes(b"png")
    one_error_line(capsys, report.main, ["--out", tmp_path / "o", "--report", mine / "REPORT.md"], "plots",
                   "not beside a previous hn-pin report")
    assert (mine / "plots" / "figure1.png").read_bytes() == b"png"
    one_error_line(capsys, report.main, ["--out", mine], "not a previous hn-pin run")


# -------------------------------------------------------------------------------- 5. one line, exit 2
@pytest.mark.parametrize("argv, words", [
    (["--t1-angle", "nan"], ("--t1-angle", "finite")),
    (["--t1-angle", "inf"], ("--t1-angle", "finite")),
    (["--t1-angle=-inf"], ("--t1-angle", "finite")),
    (["--duration", "0"], ("--duration", "> 0")),
    (["--duration=-1"], ("--duration", "> 0")),
    (["--duration", "-1"], ("--duration", "> 0")),
    (["--dt", "-1e-4"], ("--dt", "> 0", "-1e-4")),          # was argparse's "expected one argument"
    (["--dt", "abc"], ("--dt", "expected a number")),
])
def test_static_bad_options_one_line(tmp_path, capsys, argv, words):
    one_error_line(capsys, static.main, argv + ["--out", tmp_path / "o"], *words)
    assert not (tmp_path / "o").exists()


def test_static_huge_duration_is_refused_up_front(tmp_path, capsys):
    """Issue 7: --duration 1e7 gave a MemoryError after 23 s; the run's size is checked first."""
    from hn_pin.simulation import MAX_RUN_BYTES, run_bytes
    line = one_error_line(capsys, static.main, ["--duration", "1e7", "--out", tmp_path / "o"], "GiB", "limit")
    assert "1e+11 steps" in line
    # the stated bound is what is checked: a 1 s static run is far below it, a 1e7 s one far above
    assert run_bytes(10**4, 2000, 11) < MAX_RUN_BYTES < run_bytes(10**11, 2 * 10**10, 11)


def test_input_sampled_below_its_cfc_filter_needs_one_line(tmp_path, case, capsys):
    """Issue 7: an input sampled below what CFC 60 needs gave cfc_filter's ValueError traceback."""
    f = case / "inputs" / "t1_ax.csv"
    lines = f.read_text().splitlines()
    f.write_text("\n".join(lines[:1] + lines[1::2]) + "\n")            # 1 kHz -> 500 Hz
    one_error_line(capsys, cadaver.main, ["--case", case, "--out", tmp_path / "o"], "t1_ax", "500 Hz", "CFC 60",
                   ">= 1000 Hz")


@pytest.fixture(scope="module")
def finished_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    assert static.main(["--duration", "0.05", "--out", str(d / "a")]) == 0
    assert static.main(["--duration", "0.1", "--out", str(d / "b")]) == 0
    return d


@pytest.mark.parametrize("argv, words", [
    (["--speed", "0"], ("--speed", "> 0")),
    (["--fps=-5"], ("--fps", "> 0")),
    (["--fps", "-5"], ("--fps", "> 0")),
    (["--speed", "nan"], ("--speed", "finite")),
])
def test_play_bad_rates_one_line(finished_runs, capsys, argv, words):
    one_error_line(capsys, play.main, [finished_runs / "a"] + argv, *words)


@pytest.mark.parametrize("damage, words", [
    ("truncate", ("timeseries.csv", "truncated or belongs to another run")),
    ("foreign", ("timeseries.csv", "truncated or belongs to another run")),
    ("no_settings", ("run.json", "settings")),
])
def test_play_checks_timeseries_against_run_json(finished_runs, tmp_path, capsys, damage, words):
    """Issue 7: play on a truncated timeseries.csv replayed the shortened run without comment."""
    run = tmp_path / "run"
    shutil.copytree(finished_runs / "a", run)
    ts = run / "timeseries.csv"
    if damage == "truncate":
        ts.write_text("\n".join(ts.read_text().splitlines()[:-7]) + "\n")
    elif damage == "foreign":
        shutil.copy(finished_runs / "b" / "timeseries.csv", ts)
    else:
        meta = json.loads((run / "run.json").read_text())
        del meta["settings"]
        (run / "run.json").write_text(json.dumps(meta))
    page = (run / "playback.html").read_bytes()
    one_error_line(capsys, play.main, [run], *words)
    assert (run / "playback.html").read_bytes() == page


def test_play_refuses_to_overwrite_a_file_that_is_not_a_playback_page(finished_runs, tmp_path, capsys):
    mine = tmp_path / "thesis.txt"
    mine.write_text("my thesis")
    one_error_line(capsys, play.main, [finished_runs / "a", "--out", mine], "not an hn-pin playback page")
    assert mine.read_text() == "my thesis"


# ----------------------------------------------------------------------------- 3. non-physical results
def test_warnings_name_joint_amount_and_time():
    """run_warnings on rotations built by hand: a joint beyond its law's tested range, one beyond its
    anatomical bound, the head beyond its bound; nothing for a run inside every range."""
    from hn_pin.names import NECK_JOINTS
    from hn_pin.passive import DEFAULT_CADAVER, load_passive
    from hn_pin.simulation import ANATOMICAL_LIMITS_DEG, HEAD_T1_LIMIT_DEG, run_warnings
    springs = load_passive(DEFAULT_CADAVER).springs
    assert set(springs.laws) == {"exp2"}  # the default set: its tested range lies in the second stage
    t = np.linspace(0.0, 1.0, 1001)
    assert run_warnings(t, np.zeros((len(t), 8)), springs) == []
    q = np.zeros((len(t), 8))
    j = NECK_JOINTS.index("c5_c4")
    assert springs.tested_f[j] > springs.theta_f[j]  # an exp2 law rests on data beyond its first stage
    bump = np.exp(-((t - 0.4) / 0.05) ** 2)
    q[:, j] = (springs.tested_f[j] - np.radians(0.5)) * bump           # inside the tested range: no word
    assert run_warnings(t, q, springs) == []
    q[:, j] = (springs.tested_f[j] + np.radians(2.0)) * bump           # 2 deg beyond it at t = 0.4 s
    w = run_warnings(t, q, springs)
    assert len(w) == 1
    assert "c5_c4 flexion" in w[0] and "2.0 deg beyond" in w[0] and "t = 0.4 s" in w[0]
    assert f"tested to {np.degrees(springs.tested_f[j]):.1f} deg" in w[0] and "second stage" in w[0]
    k = NECK_JOINTS.index("t1_c7")
    q[:, k] = -np.radians(ANATOMICAL_LIMITS_DEG["C7-T1"] + 5.0) * bump   # extension beyond the bound
    w = run_warnings(t, q, springs)
    assert any("t1_c7 extension left the range" in x for x in w)
    assert any("t1_c7 (C7-T1) extension is anatomically impossible" in x and "5.0 deg beyond" in x for x in w)
    h = np.radians(HEAD_T1_LIMIT_DEG + 10.0) * bump
    assert any("head rotation relative to T1 in flexion" in x and "10.0 deg beyond" in x
               for x in run_warnings(t, np.zeros((len(t), 8)), springs, head_t1=h))


@pytest.mark.parametrize("law", ["exp", "exp2", "linear"])
def test_tested_range_warning_for_every_law(law):
    """The tested-range bound is springs.tested_f / tested_e for every law that has one ("exp": theta_f /
    theta_e; "exp2": in its second stage); a "linear" law has no tested range and never warns. Every law of
    passive.LAWS is covered."""
    from hn_pin.names import NECK_JOINTS
    from hn_pin.passive import DEFAULT_CADAVER, LAWS, PARAMS_DIR, SpringLaws, load_passive, load_springs
    from hn_pin.simulation import ANATOMICAL_LIMITS_DEG, run_warnings
    assert set(LAWS) == {"exp", "exp2", "linear"}
    springs = {"exp": load_springs(PARAMS_DIR / "springs_uniform.toml"), "exp2": load_passive(DEFAULT_CADAVER).springs,
               "linear": SpringLaws.linear(2.0)}[law]
    assert set(springs.laws) == {law}
    t = np.linspace(0.0, 0.2, 201)
    bump = np.exp(-((t - 0.1) / 0.02) ** 2)
    j = NECK_JOINTS.index("c3_c2")
    if law == "exp":
        np.testing.assert_array_equal(springs.tested_e, springs.theta_e)
    for sign, word, tested in ((1, "flexion", springs.tested_f), (-1, "extension", springs.tested_e)):
        q = np.zeros((len(t), 8))
        if law == "linear":  # well inside the anatomical bound, far from zero
            q[:, j] = sign * np.radians(0.5 * ANATOMICAL_LIMITS_DEG["C2-C3"]) * bump
            assert run_warnings(t, q, springs) == []
            continue
        q[:, j] = sign * (tested[j] + np.radians(1.5)) * bump
        w = run_warnings(t, q, springs)
        assert len(w) == 1 and f"c3_c2 {word} left the range" in w[0] and "1.5 deg beyond" in w[0], w


def test_a_100g_pulse_warns_and_still_completes(hn, capsys):
    """Issue 7: a 100 g pulse put the head at -176 deg relative to T1 with no word; it now warns (not
    fails), and the warnings reach run.json and stderr. The joints' end-of-range stages are stiff enough that
    the default 0.1 ms step is refused, in one line naming the step, and 25 us resolves it."""
    from hn_pin.motion import BaseMotion
    from hn_pin.passive import DEFAULT_CADAVER, load_passive
    from hn_pin.simulation import simulate_run
    from pipelines.common import report_warnings, write_run
    from hn_pin.integrate import IntegrationError
    t = np.arange(0.0, 0.2001, 1e-3)
    base = BaseMotion.along_line(t, -100 * 9.80665 * np.exp(-((t - 0.05) / 0.015) ** 2))
    with pytest.raises(IntegrationError, match=r"step too large at t = .* dt = 0.0001 s"):
        simulate_run(base, load_passive(DEFAULT_CADAVER), tone=False, hn=hn)  # the end of range needs a finer step
    run = simulate_run(base, load_passive(DEFAULT_CADAVER), tone=False, hn=hn, dt=2.5e-5)
    assert any("anatomically impossible" in w for w in run.warnings)
    assert any("left the range its spring law rests on" in w for w in run.warnings)  # exp2: tested range
    assert any(w.startswith("head rotation relative to T1") for w in run.warnings)
    report_warnings(run)
    err = capsys.readouterr().err.splitlines()
    assert err == [f"warning: {w}" for w in run.warnings]


def test_a_quiet_run_has_no_warnings_and_writes_an_empty_list(tmp_path, capsys):
    out = tmp_path / "s"
    assert static.main(["--duration", "0.05", "--out", str(out)]) == 0
    assert json.loads((out / "run.json").read_text())["warnings"] == []
    assert "warning:" not in capsys.readouterr().err


# ---------------------------------------------------------------------------------- 4. interruption
def previous_run(folder: Path) -> Path:
    folder.mkdir()
    (folder / RUN_MARKER).write_text(json.dumps({"hn_pin_run": "static", "version": "0"}))
    (folder / "previous.txt").write_text("the previous run")
    return folder


def _arrived(hio, limit: float = 10.0) -> None:
    """Wait until a SIGTERM this process sent itself has arrived: pending (blocked in this thread) or recorded
    by the handler (taken by another thread, whose handler the main thread then runs). os.kill only sends it:
    delivery to another thread needs that thread scheduled, which on a busy machine can come after the
    commit's last check (a fresh clone's run failed once so)."""
    import time
    end = time.monotonic() + limit
    while time.monotonic() < end:
        if hio.signalled() is not None or signal.SIGTERM in signal.sigpending():
            return
        time.sleep(0.001)
    raise AssertionError(f"the SIGTERM sent to this process did not arrive within {limit} s")


@pytest.mark.parametrize("other_thread", [False, True])
def test_a_signal_during_the_commit_cancels_it(tmp_path, monkeypatch, other_thread):
    """A SIGTERM arriving between moving the old folder aside and renaming the new one in is held back
    (or, when another thread takes it, only recorded), seen before the final rename, and cancels it: the
    old folder is put back, nothing is left."""
    import threading
    stop = threading.Event()
    helper = threading.Thread(target=stop.wait, daemon=True)   # a thread that does not block signals
    if other_thread:
        helper.start()
    out = previous_run(tmp_path / "out")
    import hn_pin.io as hio
    real_rename = os.rename

    def rename(a, b):
        real_rename(a, b)
        if str(b).endswith(".old"):
            os.kill(os.getpid(), signal.SIGTERM)      # blocked: delivered only if the commit lets it through
            _arrived(hio)                             # it arrives within the window, as the test means

    monkeypatch.setattr(hio.os, "rename", rename)
    try:
        with signals_guarded(), pytest.raises(Terminated):
            with output_dir(out, marker={"hn_pin_run": "t"}) as d:
                (d / "new.txt").write_text("new")
    finally:
        stop.set()
    assert (out / "previous.txt").read_text() == "the previous run" and not (out / "new.txt").exists()
    assert leftovers(tmp_path) == []


def test_a_swallowed_ctrl_c_still_cancels_the_commit(tmp_path):
    """Issue 7: a Ctrl-C swallowed by a C callback ("Exception ignored ...") let the run replace the
    previous folder. The handler records the signal, and the commit checks the record."""
    out = previous_run(tmp_path / "out")
    with signals_guarded(), pytest.raises(KeyboardInterrupt):
        with output_dir(out, marker={"hn_pin_run": "t"}) as d:
            try:
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(1000):          # let the handler run
                    pass
            except KeyboardInterrupt:
                pass                           # what a ctypes callback does
            (d / "new.txt").write_text("new")
    assert (out / "previous.txt").is_file() and not (out / "new.txt").exists()
    assert leftovers(tmp_path) == []


# A pipeline run in a child process that says where it is, so a signal can be sent at a known point.
CHILD = textwrap.dedent("""
    import faulthandler, sys, time
    faulthandler.dump_traceback_later(240, exit=True)   # a stuck child says where it is, and ends
    import hn_pin.io as hio
    import pipelines.common as common
    import pipelines.static as static
    point = sys.argv[1]
    run_static = static.run_static
    def announced(*a, **k):
        if point == "simulating":
            print("at simulating", flush=True)
        return run_static(*a, **k)
    static.run_static = announced
    write_csv = common.write_csv
    def slow_write(path, *a, **k):
        out = write_csv(path, *a, **k)
        if point == "writing":
            print("at writing", flush=True)
            time.sleep(30)             # ended by the signal
        return out
    common.write_csv = slow_write
    sys.exit(static.main(sys.argv[2:]))
""")


def announced_line(proc, seconds: float) -> str:
    """The child's first stdout line, waiting at most `seconds` (a child that never gets there must fail the
    test, not hang the suite): '' if it ended or stayed silent."""
    import selectors
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        if not sel.select(timeout=seconds):
            return ""
    return proc.stdout.readline()


@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
@pytest.mark.parametrize("point", ["simulating", "writing"])
def test_signal_gives_one_line_exit_code_and_keeps_the_previous_run(tmp_path, sig, code, word, point):
    out = previous_run(tmp_path / "out")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    duration = {"simulating": "1.0", "writing": "0.05"}[point]   # the signal comes long before a 1 s run ends
    proc = subprocess.Popen([sys.executable, "-c", CHILD, point, "--duration", duration, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    try:
        line = announced_line(proc, 300)                # the child reaching the point, or why not
        if line.strip() != f"at {point}":
            proc.kill()
            _, err = proc.communicate()
            pytest.fail(f"the child never reached {point!r} (stdout {line!r}, exit {proc.returncode}); "
                        f"its stderr ends: {err[-4000:]}")
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    lines = [ln for ln in err.splitlines() if ln.strip() and "DeprecationWarning" not in ln
             and "import zmq.eventloop" not in ln]
    assert proc.returncode == code, err
    assert lines == [word], err
    assert (out / "previous.txt").read_text() == "the previous run"
    assert leftovers(tmp_path) == []


def _ctrl_c_as_at_a_terminal():
    """The child's SIGINT disposition as a terminal gives it (SIG_DFL, which Python turns into
    KeyboardInterrupt): a test run started in the background by a non-interactive shell inherits SIGINT
    ignored, which Python, and the pipelines, rightly keep."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_while_a_pipeline_is_still_importing_is_one_line_and_130():
    """Issue 7: a Ctrl-C during `python -m pipelines.X`'s imports printed a KeyboardInterrupt traceback.
    The package, imported first by runpy (argv[0] is "-m" then), ends such a start with `interrupted`, 130."""
    code = ("import sys; sys.argv = ['-m']; import pipelines, os, signal, time; "
            "os.kill(os.getpid(), signal.SIGINT); time.sleep(30); print('not interrupted')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": str(REPO)}, preexec_fn=_ctrl_c_as_at_a_terminal)
    assert r.returncode == 130 and r.stderr.strip() == "interrupted" and r.stdout == "", (r.returncode, r.stderr)


def test_importing_the_pipelines_leaves_a_program_its_own_ctrl_c():
    code = ("import signal, pipelines.static; "
            "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": str(REPO)}, preexec_fn=_ctrl_c_as_at_a_terminal)
    assert r.returncode == 0 and r.stdout.strip() == "True", r.stderr
