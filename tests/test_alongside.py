"""pipelines.common.alongside: the plots drawn in a forked child while the parent writes the rest."""
import os
import time

import pytest

from hn_pin.io import DataError
from pipelines.common import alongside

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork (POSIX)")


@pytest.fixture
def forking():
    """These tests see a real child: skipped when this process has other threads (pipelines.common.fork_safe)."""
    from pipelines.common import fork_safe
    if not fork_safe():
        pytest.skip("other threads run in this test process: the helpers do not fork here")


def _forked(h) -> None:
    """Skip, as the fixture does, if the Helper did not fork after all: fork_safe() is read again when it starts,
    and a thread that some earlier test left ending can turn it false in between (a fresh clone's make test
    saw that once)."""
    if h.pid is None:
        pytest.skip("another thread ran when the helper started: it did not fork here")


def test_child_work_is_done_when_the_block_ends(forking, tmp_path):
    def draw():
        time.sleep(0.2)
        (tmp_path / "child.txt").write_text(str(os.getpid()))
    with alongside(draw):
        (tmp_path / "parent.txt").write_text(str(os.getpid()))
    child, parent = (tmp_path / "child.txt").read_text(), (tmp_path / "parent.txt").read_text()
    assert parent == str(os.getpid()) and child != parent  # really another process, and waited for


def test_child_error_is_raised_in_the_parent_after_the_block(forking, tmp_path):
    def draw():
        raise DataError("bad plot input", path=tmp_path / "x.csv")
    with pytest.raises(DataError, match="bad plot input") as exc:
        with alongside(draw):
            (tmp_path / "parent.txt").write_text("done")
    assert (tmp_path / "parent.txt").read_text() == "done"
    assert "x.csv" in str(exc.value)


def test_failing_block_ends_the_child_before_going_on(forking, tmp_path):
    pids = []

    def draw():
        time.sleep(5)
        (tmp_path / "late.txt").write_text("written after the parent gave up")
    with pytest.raises(KeyError):
        with alongside(draw):
            pids.extend(int(p) for p in os.listdir("/proc") if p.isdigit() and _parent(p) == os.getpid())
            raise KeyError("parent failed")
    assert pids
    time.sleep(0.3)
    assert not (tmp_path / "late.txt").exists()
    for pid in pids:  # the children seen during the block are gone (terminated and reaped, no zombie)
        assert not os.path.exists(f"/proc/{pid}") or _parent(str(pid)) != os.getpid()


def _parent(pid: str) -> int:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return int(f.read().rsplit(")", 1)[1].split()[1])
    except OSError:
        return -1


def test_helper_gets_ready_at_once_and_works_on_what_is_submitted(forking, tmp_path):
    from pipelines.common import Helper

    def ready():
        (tmp_path / "ready.txt").write_text(str(os.getpid()))

    def work(a, b):
        (tmp_path / "work.txt").write_text(f"{a}+{b}")
    with Helper(ready, work) as h:
        _forked(h)
        # ready() runs before anything is submitted. The deadline only bounds a hang: a loaded machine may
        # take seconds to schedule the child, and the test is about order, not speed.
        f, deadline = tmp_path / "ready.txt", time.monotonic() + 120
        while time.monotonic() < deadline and not (f.is_file() and f.read_text()):
            time.sleep(0.01)
        assert (tmp_path / "ready.txt").read_text() not in ("", str(os.getpid()))
        assert not (tmp_path / "work.txt").exists()
        h.submit(2, "x" * 200_000)  # larger than a pipe's buffer: never blocks on a child still getting ready
        with h.done():
            pass
    assert (tmp_path / "work.txt").read_text() == "2+" + "x" * 200_000


@pytest.mark.parametrize("where", ["ready", "work"])
def test_helper_error_is_raised_by_done(forking, tmp_path, where):
    from pipelines.common import Helper

    def fail(*_):
        raise DataError(f"failed in {where}", path=tmp_path / "f.csv")
    ok = lambda *_: None  # noqa: E731
    with Helper(fail if where == "ready" else ok, fail if where == "work" else ok) as h:
        _forked(h)
        h.submit(1)
        with pytest.raises(DataError, match=f"failed in {where}"):
            with h.done():
                (tmp_path / "parent.txt").write_text("done")
    assert (tmp_path / "parent.txt").read_text() == "done"


def test_helper_left_early_is_terminated(forking, tmp_path):
    from pipelines.common import Helper

    def ready():
        time.sleep(5)
        (tmp_path / "late.txt").write_text("x")
    with pytest.raises(KeyError):
        with Helper(ready, lambda: None) as h:
            pid = h.pid
            raise KeyError("the parent failed before submitting")
    assert h.pid is None and _parent(str(pid)) != os.getpid()  # reaped: no zombie child of ours
    time.sleep(0.3)
    assert not (tmp_path / "late.txt").exists()


def test_no_fork_beside_another_thread(tmp_path):
    """With another thread running, the helper's work runs in this process (a fork could copy a lock that
    thread holds and hang the child): same results, no child."""
    import threading

    from pipelines.common import Helper, fork_safe
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    try:
        assert not fork_safe()
        seen = []
        with Helper(lambda: seen.append(("ready", os.getpid())), lambda a: seen.append((a, os.getpid()))) as h:
            assert h.pid is None
            h.submit("work")
            with h.done():
                pass
        assert seen == [("ready", os.getpid()), ("work", os.getpid())]
        with alongside(lambda: seen.append(("alongside", os.getpid()))):
            assert seen[-1] == ("alongside", os.getpid())  # done before the block, here
    finally:
        stop.set()
        other.join()


STOPPED_AT_ONCE = """
import os, sys, time
from hn_pin.io import signals_guarded
from pipelines.common import Helper, alongside, fork_safe
assert fork_safe()
me = os.getpid()
with signals_guarded():                      # the pipelines' handlers: a SIGTERM raises Terminated
    for i in range(150):
        h = Helper(lambda: time.sleep(5), lambda: None)
        h.stop()                             # the pipeline failed at once: SIGTERM the child just forked
        try:
            with alongside(lambda: time.sleep(5)):
                raise ValueError("the block fails at once")
        except ValueError:
            pass
        print(os.getpid(), flush=True)
"""


def test_a_child_signalled_as_it_starts_never_runs_the_parents_code(tmp_path):
    """A SIGTERM sent just after the fork once raised the parent's Python exception in the child, which then
    ran the parent's code (a forked copy of the test suite, waited for for ever). 300 children stopped at
    once: every line comes from the parent, and nothing is left running."""
    import subprocess
    import sys
    from pathlib import Path
    repo = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-c", STOPPED_AT_ONCE], capture_output=True, text=True, timeout=300,
                       env={**os.environ, "PYTHONPATH": str(repo)}, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    pids = r.stdout.split()
    assert len(pids) == 150 and len(set(pids)) == 1, (len(pids), set(pids))
