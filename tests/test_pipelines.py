"""Every pipeline runs as a user would run it (like biorbd's examples, run by the tests), writes what the
README promises, and turns bad input into one clear error with no output folder left behind."""
import json
import shutil

import numpy as np
import pytest

from hn_pin.channels import CHANNELS, C
from hn_pin.io import read_csv
from pipelines import cadaver, frontal, rear, rebound, static

SCORE_KEYS = {"iso18571", "inside_corridor", "peak_model", "peak_test", "peak_time_error_s"}


def test_static_holds_posture_with_tone_and_sinks_without(tmp_path):
    assert static.main(["--t1-angle", "35", "--out", str(tmp_path / "on")]) == 0
    on = json.loads((tmp_path / "on" / "summary.json").read_text())
    assert on["t1_angle_deg"] == 35 and on["muscle_tone"] is True and on["duration_s"] == 1.0
    assert on["max_relative_angle_drift_deg"] < 1e-4
    assert static.main(["--t1-angle", "35", "--duration", "0.5", "--no-muscle-tone", "--out", str(tmp_path / "off")]) == 0
    off = json.loads((tmp_path / "off" / "summary.json").read_text())
    assert off["muscle_tone"] is False and off["max_relative_angle_drift_deg"] > 1.0
    for f in ("timeseries.csv", "run.json", "plots/relative_angles.png", "plots/posture.png", "playback.html"):
        assert (tmp_path / "on" / f).is_file(), f
    assert "rest_hold" not in on   # no Hill muscles: no reflex loop to test


def test_static_with_hill_muscles_reports_the_rest_hold_of_their_reflex_control(tmp_path, capsys):
    from hn_pin.passive import PARAMS_DIR, load_passive
    from hn_pin.simulation import rest_deviation_deg
    params = PARAMS_DIR / "volunteer_muscles.toml"
    assert static.main(["--t1-angle", "35", "--duration", "0.2", "--params", str(params), "--out", str(tmp_path / "m")]) == 0
    summary = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert summary["max_relative_angle_drift_deg"] < 1e-4 and summary["rest_hold"] is True
    assert summary["rest_hold_deg"] == rest_deviation_deg(load_passive(params), None, 35.0)
    assert "rest hold (Hill muscles): a 0.05 rad/s kick at the head moves it" in capsys.readouterr().out


@pytest.fixture(scope="module")
def frontal_out(tmp_path_factory, data_dir):
    out = tmp_path_factory.mktemp("frontal") / "run"
    assert frontal.main(["--data", str(data_dir), "--out", str(out), "--dt", "2e-4"]) == 0  # coarse: ranges only
    return out


def test_frontal_writes_scores_plots_csv_and_playback(frontal_out):
    scores = json.loads((frontal_out / "scores.json").read_text())
    assert (scores["case"], scores["title"]) == ("nbdl-15g-frontal", "NBDL 15 g frontal volunteer sled tests")
    assert {"head_t1_angle", "head_t1_x", "head_t1_z", "head_ax", "head_az", "head_alpha"} <= set(scores["channels"])
    for name, c in scores["channels"].items():
        assert SCORE_KEYS <= set(c), name
        assert 0.0 <= c["iso18571"] <= 1.0 and 0.0 <= c["inside_corridor"] <= 1.0
    assert scores["iso18571_mean"] == pytest.approx(np.mean([c["iso18571"] for c in scores["channels"].values()]))
    assert "oc_t1_x" in scores["unscored"]
    assert {"HIC15", "Nij", "NIC_m2_s2"} <= set(scores["criteria"])
    # 69 deg of head flexion over 8 joints passes the tested ranges of the lower joints' laws (6.8 deg at
    # C7-T1), not their anatomical bounds: run.json and scores.json say so, the same list
    warnings = json.loads((frontal_out / "run.json").read_text())["warnings"]
    assert warnings == scores["warnings"]
    assert any(w.startswith("joint t1_c7 flexion left the range its spring law rests on") for w in warnings)
    assert not any("anatomically impossible" in w for w in warnings)
    table = read_csv(frontal_out / "timeseries.csv")
    assert list(table.columns) == list(CHANNELS)
    for name in scores["channels"]:
        assert (frontal_out / "plots" / f"{name}.png").stat().st_size > 5000
    assert (frontal_out / "plots" / "posture.png").is_file()
    page = (frontal_out / "playback.html").read_text()
    assert "<html" in page.lower() and "https://" not in page


def test_frontal_score_is_reproducible_from_the_written_files(frontal_out, data_dir):
    """Recompute one rating from timeseries.csv and the raw test files, the way the README states it."""
    from hn_pin.cases import load_case
    from hn_pin.scoring import iso18571
    case = load_case(data_dir / "nbdl-15g-frontal")
    model = read_csv(frontal_out / "timeseries.csv")
    rel = np.column_stack([case.responses["head_pitch"].runs[k] - case.inputs["t1_pitch"].runs[k] for k in case.tests])
    r = iso18571(case.responses["head_pitch"].time, rel.mean(axis=1), model.time, model[C["head_t1_angle"]])["R"]
    scores = json.loads((frontal_out / "scores.json").read_text())
    assert scores["channels"]["head_t1_angle"]["iso18571"] == pytest.approx(r, abs=1e-12)


def test_frontal_without_data_runs_on_defaults_and_says_so(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("HN_PIN_DATA", raising=False)
    assert frontal.main(["--out", str(tmp_path / "f"), "--dt", "2e-4"]) == 0
    scores = json.loads((tmp_path / "f" / "scores.json").read_text())
    assert scores["channels"] == {} and scores["iso18571_mean"] is None
    assert all("no test data" in why for k, why in scores["unscored"].items() if not k.startswith("oc_"))
    assert "cannot be scored" in capsys.readouterr().err


def test_cadaver_scores_corridors_and_lists_the_seed_cases(tmp_path, data_dir):
    out = tmp_path / "c"
    assert cadaver.main(["--data", str(data_dir), "--out", str(out)]) == 0
    scores = json.loads((out / "scores.json").read_text())
    assert scores["case"] == "stemper-2004-rear-2.6"
    assert {"c2_c3_angle", "c6_c7_angle", "head_t1_angle", "head_t1_retraction"} <= set(scores["channels"])
    assert scores["channels"]["c2_c3_angle_humm_average"]["inside_corridor"] is None  # an average curve
    assert set(scores["seed_cases"]) == {"seed-cadaver-t1-6.6", "seed-cadaver-t6-4.4"}
    assert all(not v["scored"] for v in scores["seed_cases"].values())
    assert scores["torso_kinematics_check"]["mean"]["smoothed"]["x"]["rms"] < 1e-3  # m
    ts = read_csv(out / "timeseries.csv")
    assert ts.time[-1] >= 0.134  # runs past the recorded pulse to cover the corridors


def test_rear_and_rebound_run_and_report_unscored(tmp_path):
    assert rear.main(["--out", str(tmp_path / "r"), "--dt", "2e-4"]) == 0  # coarse: the assertions allow it
    s = json.loads((tmp_path / "r" / "scores.json").read_text())
    assert s["channels"] == {} and "head_t1_angle" in s["unscored"]
    assert rebound.main(["--out", str(tmp_path / "b"), "--dt", "2e-4"]) == 0
    b = json.loads((tmp_path / "b" / "scores.json").read_text())
    assert set(b["phases"]) == {"both", "brake_only", "rear_only"}
    both, brake = b["phases"]["both"]["peaks"], b["phases"]["brake_only"]["peaks"]
    # the brake flexes the head during the brake (the combined run's brake phase is the brake-only run:
    # test_reflex_severity), and the combined run flexes at least as far; the rear impact then loads the
    # upper neck in extension, which braking alone never does as much
    assert 0.0 < brake["head_t1_angle"]["t_max_s"] < rebound.REAR_START
    assert both["head_t1_angle"]["max"] >= brake["head_t1_angle"]["max"] * (1 - 0.05)
    assert both["upper_my"]["min"] < brake["upper_my"]["min"] - 1.0
    assert (tmp_path / "b" / "plots" / "upper_my.png").is_file()


def _broken_case(tmp_path, data_dir, edit):
    case = tmp_path / "case"
    shutil.copytree(data_dir / "nbdl-15g-frontal", case)
    edit(case)
    return case


@pytest.mark.parametrize("edit, message", [
    (lambda c: (c / "case.toml").unlink(), "case.toml"),
    (lambda c: (c / "channels" / "t1_ax.csv").write_text(
        (c / "channels" / "t1_ax.csv").read_text().replace("-0.00772764", "nan", 1)), "t1_ax.csv"),
    (lambda c: (c / "channels" / "head_x.csv").unlink(), "head_x"),
])
def test_bad_case_gives_one_clear_error_and_no_output(tmp_path, data_dir, capsys, edit, message):
    case = _broken_case(tmp_path, data_dir, edit)
    out = tmp_path / "out"
    assert frontal.main(["--case", str(case), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and "Traceback" not in err
    assert not out.exists() and not any(p.name.startswith(".out.") for p in tmp_path.iterdir())


def test_bad_parameter_file_is_named(tmp_path, capsys):
    from hn_pin.passive import PARAMS_DIR
    bad = tmp_path / "bad.toml"
    bad.write_text(f'springs = "{PARAMS_DIR / "springs_fitted.toml"}"\n[damping]\nmodel = "constant"\n'
                   'c = { value = 4.0, unit = "N.mm.s/rad", source = "x" }\n')
    assert static.main(["--params", str(bad), "--duration", "0.1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "unit" in err
    assert not (tmp_path / "o").exists()


def test_a_new_case_in_the_layout_runs_with_no_code_change(tmp_path, data_dir):
    """A case folder of one's own (here: the Stemper case renamed, with fewer responses) runs via --case."""
    import re
    case = tmp_path / "my-rear-test"
    shutil.copytree(data_dir / "stemper-2004-rear-2.6", case)
    toml = (case / "case.toml").read_text()
    toml = toml.replace('id = "stemper-2004-rear-2.6"', 'id = "my-rear-test"')
    toml = re.sub(r"responses = \[.*\]", 'responses = ["c4_c5_angle", "head_t1_angle"]', toml)
    (case / "case.toml").write_text(toml)
    out = tmp_path / "out"
    assert cadaver.main(["--case", str(case), "--out", str(out), "--dt", "2e-4"]) == 0
    scores = json.loads((out / "scores.json").read_text())
    assert scores["case"] == "my-rear-test" and set(scores["channels"]) == {"c4_c5_angle", "head_t1_angle"}
