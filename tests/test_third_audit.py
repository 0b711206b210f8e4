"""The third input audit, one test (or table of cases) per defect: a huge [case] t_end_s that ran the machine
out of memory, a t_end_s inside the record that was ignored and one before its start that named no key, an
unsorted or duplicate time in a corridor curve taken for a polygon, a response's channel code that hn-pin
does not write, [case] tests as a string, the reflex severity's error that named no file, a mount point as
--out (a traceback after the whole run) and a missing packaged file (a traceback). Every bad input: one line
`error: ...`, exit 2, and no simulation."""
import shutil
from pathlib import Path

import numpy as np
import pytest

from hn_pin import resources, runner
from hn_pin.cases import load_case
from hn_pin.io import DataError, check_output_path
from pipelines import cadaver, run
from test_second_audit import no_simulation, one_error_line  # noqa: F401  (a fixture, used by name)

STEMPER, NBDL = "stemper-2004-rear-2.6", "nbdl-15g-frontal"


def _copy(data_dir, tmp_path, case, name="case") -> Path:
    dst = tmp_path / name
    shutil.copytree(data_dir / case, dst)
    return dst


def _set_case_key(folder: Path, line: str) -> None:
    """Add `line` under case.toml's [case] header."""
    p = folder / "case.toml"
    p.write_text(p.read_text().replace("[case]\n", f"[case]\n{line}\n", 1))


@pytest.mark.parametrize("case, value, words", [
    (STEMPER, "1e7", ["t_end_s = 1e+07 s continues the input record", "the limit is 2 GiB"]),
    (STEMPER, "0", ["t_end_s = 0 s, expected a time after the input record's start"]),
    (NBDL, "-1", ["t_end_s = -1 s, expected a time after the input record's start"]),
])
def test_a_bad_t_end_is_refused_naming_case_toml_before_any_run(capsys, data_dir, tmp_path, no_simulation, case,
                                                                value, words):
    c = _copy(data_dir, tmp_path, case)
    _set_case_key(c, f"t_end_s = {value}")
    one_error_line(capsys, run.main, ["--case", c, "--out", tmp_path / "o"], str(c / "case.toml"), "[case]", *words)
    assert not (tmp_path / "o").exists()


def test_a_t_end_inside_a_constant_velocity_record_ends_the_run_there(data_dir, tmp_path):
    """Stemper's input ends at 0.11 s and is continued at constant velocity: a t_end_s of 0.05 s was ignored
    (the run went to 0.11 s); it now ends the run, as in a case whose record stops."""
    c = _copy(data_dir, tmp_path, STEMPER)
    _set_case_key(c, "t_end_s = 0.05")
    setup = runner.build(load_case(c), "cadaver", dt=1e-4)
    assert setup.t_end == pytest.approx(0.05, abs=1e-12)
    full = runner.build(load_case(data_dir / STEMPER), "cadaver", dt=1e-4)
    assert full.t_end > 0.11  # the shipped case: its responses' end, past the record


def _corridor_case(data_dir, tmp_path, edit):
    c = _copy(data_dir, tmp_path, STEMPER)
    f = c / "corridors" / "c3_c4_angle_humm_average.csv"
    lines = f.read_text().splitlines()
    f.write_text("\n".join(edit(lines)) + "\n")
    return c, f


@pytest.mark.parametrize("edit, line, what", [
    (lambda ls: ls[:20] + [ls[21], ls[20]] + ls[22:], 22, "time goes backwards"),   # two rows swapped
    (lambda ls: ls[:10] + [ls[9]] + ls[10:], 11, "duplicate time"),                 # a row repeated
])
def test_a_corridor_curve_out_of_order_is_refused_not_taken_for_a_polygon(capsys, data_dir, tmp_path,
                                                                          no_simulation, edit, line, what):
    c, f = _corridor_case(data_dir, tmp_path, edit)
    with pytest.raises(DataError, match=what):
        load_case(c)
    one_error_line(capsys, cadaver.main, ["--case", c, "--out", tmp_path / "o"], str(f), "'time_s'",
                   f"line {line}", what, "expected a curve")


def test_the_shipped_corridor_polygons_and_curves_still_load(data_dir):
    case = load_case(data_dir / STEMPER)
    kinds = {n: r.is_polygon for n, r in case.responses.items()}
    assert kinds["head_t1_angle"] and kinds["c5_c6_angle"]       # polygons, c5_c6's with digitizing jitter
    assert not kinds["c3_c4_angle_humm_average"]                 # a curve


def test_a_response_channel_hn_pin_does_not_write_is_refused(capsys, data_dir, tmp_path, no_simulation):
    c = _copy(data_dir, tmp_path, NBDL)
    with open(c / "case.toml", "a") as f:
        f.write('\n[responses.head_pitch]\nchannel = "11HEAD0000GRANX0"\n')
    one_error_line(capsys, run.main, ["--case", c, "--out", tmp_path / "o"], str(c / "case.toml"),
                   "[responses.head_pitch] channel is '11HEAD0000GRANX0', not a channel hn-pin writes")


def test_a_response_channel_hn_pin_writes_is_scored(data_dir, tmp_path):
    c = _copy(data_dir, tmp_path, NBDL)
    with open(c / "case.toml", "a") as f:
        f.write('\n[responses.head_pitch]\nchannel = "11HEAD0000GRANY0"\n')
    setup = runner.build(load_case(c), "frontal", dt=1e-4)
    assert runner.channel_code(setup.response_specs["head_pitch"]) == "11HEAD0000GRANY0"


@pytest.mark.parametrize("value", ['"nhtsa_1635"', "[]", '["nhtsa_1635", "nhtsa_1635"]', "[1635]"])
def test_case_tests_must_be_a_list_of_distinct_names(capsys, data_dir, tmp_path, no_simulation, value):
    c = _copy(data_dir, tmp_path, NBDL)
    p = c / "case.toml"
    text = p.read_text()
    start = text.index("tests = [")
    p.write_text(text[:start] + f"tests = {value}" + text[text.index("]", start) + 1:])
    one_error_line(capsys, run.main, ["--case", c, "--out", tmp_path / "o"], str(p), "[case] tests is",
                   "expected a list of distinct test names")


def test_the_reflex_severity_error_names_the_parameter_file_and_the_case(capsys, data_dir, tmp_path,
                                                                         no_simulation):
    """A set that scales its reflex by the pulse's peak T1 acceleration, on a case driven by T1's pitch alone."""
    from hn_pin.passive import PARAMS_DIR
    c = _copy(data_dir, tmp_path, NBDL)
    p = c / "case.toml"
    text = p.read_text().replace("[case]\n", "[case]\nreflex_start = 0.05\n", 1)
    p.write_text(text + '\n[input]\npitch = { channel = "t1_pitch", quantity = "angle" }\n')
    for params in (PARAMS_DIR / "volunteer.toml", PARAMS_DIR / "volunteer_muscles.toml"):
        one_error_line(capsys, run.main, ["--case", c, "--out", tmp_path / "o", "--params", params], str(params),
                       "reflex_full_at", "but the run has none", f"(the case: {p})")


def test_a_mount_point_as_out_is_refused_before_the_run(tmp_path, monkeypatch):
    out = tmp_path / "mnt"
    out.mkdir()
    real = __import__("os").path.ismount
    monkeypatch.setattr("os.path.ismount", lambda p: Path(p) == out or real(p))
    with pytest.raises(DataError, match="is a mount point, which a finished run cannot replace"):
        check_output_path(out)
    check_output_path(out / "run")  # a folder inside it is fine


def test_a_missing_packaged_file_is_one_line_exit_1(capsys, monkeypatch):
    """A file of hn-pin's own missing (a broken installation, not the user's input): one line, exit 1, as
    the muscle file raised it (hn_pin.muscledata), not a traceback."""
    from hn_pin import muscledata
    from pipelines import common

    def missing(name):
        raise resources.ResourceError(f"hn-pin resource {name!r} not found; reinstall hn-pin (pip install .)")
    monkeypatch.setattr(muscledata, "_resource", missing)
    code = common.main_guard(lambda: muscledata._resource("hn50m_muscles.toml"))
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 1
    assert err == ["error: hn-pin resource 'hn50m_muscles.toml' not found; reinstall hn-pin (pip install .)"]


def test_the_corridor_time_rule_on_its_own():
    """The polygon rule on its own: a polygon's return, a jittered polygon, a curve, a swapped curve."""
    from hn_pin.cases import _check_corridor_time
    t = np.linspace(0.0, 0.1, 11)
    _check_corridor_time(t, Path("curve.csv"))
    _check_corridor_time(np.concatenate([t, t[::-1]]), Path("polygon.csv"))
    jitter = np.concatenate([t[:5], [t[4] - 0.001], t[5:], t[::-1]])
    _check_corridor_time(jitter, Path("jitter.csv"))
    with pytest.raises(DataError, match=r"line 8: time goes backwards: 0\.05 s after 0\.06 s"):
        _check_corridor_time(np.concatenate([t[:5], [t[6], t[5]], t[7:]]), Path("swapped.csv"))


def test_a_reflex_delay_not_shorter_than_the_run_is_warned(tmp_path):
    """[muscles] delay_vestibular = 0.4 s (within its bounds) in a 0.3 s run: the reflex can never act; said
    in the run's warnings, the stretch reflex's 'never acts' only when its own delay is as long."""
    from hn_pin.params import load_toml
    from hn_pin.passive import PARAMS_DIR, load_passive
    from hn_pin.identify import dump_toml
    from hn_pin.simulation import simulate_run
    doc = load_toml(PARAMS_DIR / "volunteer_muscles.toml")
    doc["springs"] = str((PARAMS_DIR / doc["springs"]).resolve())
    doc["muscles"]["delay_vestibular"]["value"] = 0.4
    p = tmp_path / "late.toml"
    p.write_text(dump_toml(doc))
    base = runner.embedded_base("frontal")[0]
    late = [w for w in simulate_run(base, load_passive(p), t_end=base.t0 + 0.3, dt=1e-4).warnings if "never acts" in w]
    assert late == [f"{p}: [muscles] delay_vestibular = 0.4 s is not shorter than the run (0.3 s): the vestibular "
                    "reflex never acts in it"]
    shipped = simulate_run(base, load_passive(PARAMS_DIR / "volunteer_muscles.toml"), t_end=base.t0 + 0.3, dt=1e-4)
    assert not [w for w in shipped.warnings if "never acts" in w]


def test_messages_say_what_is_missing_and_what_file_it_is(data_dir, tmp_path):
    """A missing [case] id said 'is None'; a sweep spec, a space, a muscle file or a model description that
    cannot be read were each 'parameter file'."""
    from hn_pin import identify, muscledata, sweep, urdfgen
    c = _copy(data_dir, tmp_path, NBDL)
    p = c / "case.toml"
    p.write_text(p.read_text().replace('id = "nbdl-15g-frontal"\n', "", 1))
    with pytest.raises(DataError, match=r"\[case\] id missing, expected a str"):
        load_case(c)
    gone = tmp_path / "gone.toml"
    for load, what in ((sweep.load_spec, "sweep spec"), (identify.load_space, "identification space"),
                       (muscledata.load_muscles, "muscle file"), (urdfgen.read_table, "model description")):
        with pytest.raises(Exception, match=f"{gone}: cannot read {what}: "):
            load(gone)


def test_a_folder_in_a_channel_files_place_is_named(data_dir, tmp_path):
    c = _copy(data_dir, tmp_path, NBDL)
    (c / "channels" / "head_x.csv").unlink()
    (c / "channels" / "head_x.csv").mkdir()
    with pytest.raises(DataError, match=r"channel 'head_x': .*head_x\.csv is a folder, expected a CSV file"):
        load_case(c)
