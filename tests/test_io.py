"""hn_pin.io: checked CSV reading, atomic CSV writing, atomic output folders, the data-root lookup."""

import os
from pathlib import Path

import numpy as np
import pytest

from hn_pin.io import DataError, data_root, float_texts, output_dir, read_csv, write_csv

GOOD = "time_s,a,b\n0,1,2\n0.001,1.5,-2e-3\n0.002,2,3\n"


def put(tmp_path, text, name="x.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_read_good(tmp_path):
    t = read_csv(put(tmp_path, GOOD))
    assert list(t.columns) == ["a", "b"]
    np.testing.assert_array_equal(t.time, [0, 0.001, 0.002])
    np.testing.assert_array_equal(t["b"], [2, -0.002, 3])
    assert t.path == tmp_path / "x.csv"


def test_read_subset_in_file_order_and_trailing_blank_line(tmp_path):
    t = read_csv(put(tmp_path, "time_s,a,b,c\n0,1,2,3\n1,4,5,6\n\n"), columns=["c", "a"])
    assert list(t.columns) == ["a", "c"]
    np.testing.assert_array_equal(t["c"], [3, 6])


# (file text, column the message must name, line it must name or None, words it must contain)
BAD = {
    "empty file": ("", None, None, "empty"),
    "time not first": ("a,time_s\n0,1\n1,2\n", "a", 1, "expected 'time_s'"),
    "duplicate column": ("time_s,a,a\n0,1,2\n1,2,3\n", "a", 1, "duplicate column"),
    "one row": ("time_s,a\n0,1\n", "time_s", None, "at least 2"),
    "ragged short": ("time_s,a,b\n0,1,2\n1,2\n", "b", 3, "2 cells, expected 3"),
    "ragged long": ("time_s,a,b\n0,1,2\n1,2,3,4\n", "b", 3, "4 cells, expected 3"),
    "non-numeric": ("time_s,a,b\n0,1,2\n1,abc,3\n", "a", 3, "'abc' is not a number"),
    "empty cell": ("time_s,a,b\n0,1,2\n1,,3\n", "a", 3, "not a number"),
    "nan": ("time_s,a,b\n0,1,2\n1,2,nan\n", "b", 3, "finite"),
    "inf": ("time_s,a,b\n0,1,2\n1,-inf,3\n", "a", 3, "finite"),
    "unsorted time": ("time_s,a\n0,1\n0.002,2\n0.001,3\n", "time_s", 4, "unsorted"),
    "duplicate time": ("time_s,a\n0,1\n0.001,2\n0.001,3\n", "time_s", 4, "duplicate time"),
    "blank line inside": ("time_s,a\n0,1\n\n1,2\n", "time_s", 3, "blank line"),
}


@pytest.mark.parametrize("case", BAD)
def test_read_rejects(tmp_path, case):
    text, column, line, words = BAD[case]
    p = put(tmp_path, text)
    with pytest.raises(DataError) as e:
        read_csv(p)
    msg = str(e.value)
    assert str(p) in msg and words in msg, msg
    if column is not None:
        assert f"column {column!r}" in msg, msg
    if line is not None:
        assert f"line {line}" in msg, msg


def test_read_missing_file_and_missing_column(tmp_path):
    with pytest.raises(DataError, match="no such file") as e:
        read_csv(tmp_path / "nope.csv")
    assert "nope.csv" in str(e.value)
    with pytest.raises(DataError, match=r"column 'zz'.*not in the file"):
        read_csv(put(tmp_path, GOOD), columns=["zz"])


def test_read_any_time_order_still_checks_values(tmp_path):
    t = read_csv(put(tmp_path, "time_s,value\n0,0\n1,1\n0.5,2\n0,0\n"), increasing=False, min_rows=3)
    np.testing.assert_array_equal(t.time, [0, 1, 0.5, 0])
    with pytest.raises(DataError, match="finite"):
        read_csv(put(tmp_path, "time_s,value\n0,0\n1,nan\n0.5,2\n"), increasing=False)
    with pytest.raises(DataError, match="at least 3"):
        read_csv(put(tmp_path, "time_s,value\n0,0\n1,1\n"), increasing=False, min_rows=3)


def test_write_round_trips_exactly(tmp_path):
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(1e-4, 1e-3, 50))
    cols = {"a": rng.normal(size=50) * 1e-7, "b": rng.normal(size=50) * 1e5, "c": np.full(50, 0.1)}
    p = write_csv(tmp_path / "out.csv", t, cols)
    r = read_csv(p)
    np.testing.assert_array_equal(r.time, t)
    assert list(r.columns) == list(cols)
    for k in cols:
        np.testing.assert_array_equal(r[k], cols[k])
    assert p.read_text().splitlines()[1].split(",")[3] == "0.1"  # shortest repr, not 0.10000000000000001
    assert sorted(os.listdir(tmp_path)) == ["out.csv"]  # no temp file left behind


@pytest.mark.parametrize("cols, words", [
    ({"a": [1.0, 2.0]}, "2 values, expected 3"),
    ({"a": [1.0, np.nan, 3.0]}, "finite"),
    ({"a": [[1.0, 2.0, 3.0]]}, "1-D"),
    ({"a,b": [1.0, 2.0, 3.0]}, "bad column name"),
])
def test_write_checks_before_writing(tmp_path, cols, words):
    p = tmp_path / "out.csv"
    p.write_text("previous")
    with pytest.raises(DataError, match=words) as e:
        write_csv(p, [0.0, 1.0, 2.0], cols)
    assert str(p) in str(e.value) and repr(next(iter(cols))) in str(e.value)
    assert p.read_text() == "previous" and sorted(os.listdir(tmp_path)) == ["out.csv"]


def test_output_dir_success_replaces_previous(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "stale.txt").write_text("old")
    with output_dir(out) as d:
        assert d != out and d.parent == out.parent
        (d / "result.csv").write_text("new")
        assert (out / "stale.txt").exists()  # the previous run stays until success
    assert sorted(os.listdir(out)) == ["result.csv"]
    assert sorted(os.listdir(tmp_path)) == ["run"]


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_output_dir_failure_leaves_previous(tmp_path, exc):
    out = tmp_path / "run"
    out.mkdir()
    (out / "good.txt").write_text("old")
    with pytest.raises(exc):
        with output_dir(out) as d:
            (d / "half.csv").write_text("partial")
            raise exc()
    assert sorted(os.listdir(tmp_path)) == ["run"]
    assert sorted(os.listdir(out)) == ["good.txt"] and (out / "good.txt").read_text() == "old"


def test_output_dir_failure_without_previous_leaves_nothing(tmp_path):
    """Not even the parent folders it created (issue 15: a failing run left them behind, empty); a parent
    that existed before, or that something else wrote into meanwhile, stays."""
    (tmp_path / "kept").mkdir()
    with pytest.raises(ValueError):
        with output_dir(tmp_path / "kept" / "sub" / "deeper" / "run") as d:
            (d / "x").write_text("x")
            raise ValueError
    assert os.listdir(tmp_path / "kept") == []
    with pytest.raises(ValueError):
        with output_dir(tmp_path / "kept" / "sub" / "run") as d:
            (tmp_path / "kept" / "sub" / "theirs.txt").write_text("written meanwhile")
            raise ValueError
    assert os.listdir(tmp_path / "kept" / "sub") == ["theirs.txt"]


def test_data_root(tmp_path, monkeypatch):
    monkeypatch.delenv("HN_PIN_DATA", raising=False)
    assert data_root() is None
    monkeypatch.setenv("HN_PIN_DATA", "")
    assert data_root() is None
    monkeypatch.setenv("HN_PIN_DATA", str(tmp_path))
    assert data_root() == tmp_path.resolve()
    other = tmp_path / "other"
    other.mkdir()
    assert data_root(other) == other.resolve()  # the option wins over the variable
    with pytest.raises(DataError, match="command-line option") as e:
        data_root(tmp_path / "missing")
    assert "missing" in str(e.value)
    monkeypatch.setenv("HN_PIN_DATA", str(tmp_path / "gone"))
    with pytest.raises(DataError, match="HN_PIN_DATA"):
        data_root()


def _real_data():
    env = os.environ.get("HN_PIN_DATA")
    root = Path(env) if env else Path(__file__).resolve().parents[1] / ".." / "shared" / "validation-data"
    return root if root.is_dir() else None


@pytest.mark.skipif(_real_data() is None,
                    reason="validation data not found ($HN_PIN_DATA or ../shared/validation-data)")
def test_read_real_nbdl_file():
    t = read_csv(_real_data() / "nbdl-15g-frontal" / "channels" / "head_x.csv")
    assert len(t.columns) == 7 and len(t.time) == 599
    np.testing.assert_allclose(np.diff(t.time), 5e-4, atol=1e-9)


def test_csv_and_iso_mme_written_from_shared_texts_equal_their_own(tmp_path):
    """write_run formats each channel once (float_texts) for timeseries.csv and the ISO-MME set: the files are
    byte for byte those each writer makes alone, and every number reads back identical."""
    from hn_pin.isomme import write_dataset
    rng = np.random.default_rng(7)
    t = np.arange(50) * 1e-4
    ch = {"11HEAD0000GRANY0": rng.standard_normal(50) * 1e-9, "11NECKUP00LCFOZ0": rng.standard_normal(50) * 1e3}
    units = {"11HEAD0000GRANY0": "rad", "11NECKUP00LCFOZ0": "N"}
    texts = {c: float_texts(v) for c, v in ch.items()}
    a, b = write_csv(tmp_path / "a.csv", t, ch), write_csv(tmp_path / "b.csv", t, ch, texts=texts)
    assert a.read_bytes() == b.read_bytes()
    back = np.loadtxt(a, delimiter=",", skiprows=1)
    assert np.array_equal(back[:, 1], ch["11HEAD0000GRANY0"]) and np.array_equal(back[:, 2], ch["11NECKUP00LCFOZ0"])
    from datetime import datetime, timezone
    meta = {"title": "x", "timestamp": datetime(2026, 1, 1, tzinfo=timezone.utc)}
    write_dataset(tmp_path / "ia", t, ch, units, meta)
    write_dataset(tmp_path / "ib", t, ch, units, meta, texts=texts)
    for f in sorted((tmp_path / "ia" / "Channel").iterdir()):
        assert f.read_bytes() == (tmp_path / "ib" / "Channel" / f.name).read_bytes()
