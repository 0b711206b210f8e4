"""The reflex's severity scaling (reflex_full_at of [damping] or [muscles], hn_pin.passive.reflex_amplitude):
the lumped reflex's amplitude is min(1, stimulus / reflex_full_at), the Hill muscles' ceiling the same never
below an EMG anchor's floor, the stimulus being the peak T1 acceleration of the run's pulse
(hn_pin.runner.build). Checked: the law against its formula, every way a run is built (the pipeline's setup,
the study seam, the sweep's) applying it alike, the shipped sets' values against the case they name, the
identification case's run unchanged by it, a milder pulse meeting a weaker reflex, and the muscles' 1 g
brake meeting the full one."""
import math

import numpy as np
import pytest

from hn_pin import runner
from hn_pin import sweep as sw
from hn_pin.cases import load_case
from hn_pin.channels import C
from hn_pin.params import ParamError, load_toml
from hn_pin.passive import DEFAULT_VOLUNTEER, PARAMS_DIR, Damping, load_passive
from validation import neck

ACTIVE = PARAMS_DIR / "volunteer_active.toml"
T = np.linspace(0.0, 0.4, 801)


def test_the_amplitude_is_the_stimulus_over_the_full_reflex_capped_at_one():
    law = Damping.activation(1.0, 41.0, 0.05, 0.2, 0.03, 0.06)
    scaled = Damping(**{**law.__dict__, "full_at": 200.0})
    assert scaled.for_stimulus(300.0).amplitude == 1.0
    half = scaled.for_stimulus(100.0)
    assert half.amplitude == pytest.approx(0.5, rel=1e-15)
    np.testing.assert_allclose(half.level(T), 0.5 * law.level(T), rtol=0, atol=1e-15)
    # the damping rises above its passive value by half as much; c_passive itself is kept
    np.testing.assert_allclose(half(T) - 1.0, 0.5 * (law(T) - 1.0), rtol=1e-12, atol=1e-12)
    assert half(0.0) == law(0.0) == 1.0
    # without reflex_full_at (the seed's law) and for a constant damping the stimulus changes nothing
    assert law.for_stimulus(1.0) is law
    const = Damping("constant", 4.0, 4.0, full_at=200.0)
    assert const.for_stimulus(1.0) is const
    with pytest.raises(ParamError, match="reflex_full_at = 200 m/s\\^2.*none"):
        scaled.for_stimulus(None)


def test_the_trapezoid_scales_the_same_way():
    law = Damping("emg", 4.0, 24.0, 0.05, 0.02, 0.1, 0.05, full_at=100.0)
    quarter = law.for_stimulus(25.0)
    base = Damping("emg", 4.0, 24.0, 0.05, 0.02, 0.1, 0.05)
    np.testing.assert_allclose(quarter(T) - 4.0, 0.25 * (base(T) - 4.0), rtol=1e-12, atol=1e-12)


def _with_key(tmp_path, line):
    import shutil
    shutil.copy(PARAMS_DIR / "springs_fitted.toml", tmp_path / "springs_fitted.toml")
    p = tmp_path / "active.toml"
    text = ACTIVE.read_text()
    assert "\n[muscle]" in text
    p.write_text(text.replace("\n[muscle]", f"{line}\n\n[muscle]", 1))
    return p


def test_the_key_loads_with_its_unit_and_refuses_a_non_physical_value(tmp_path):
    ok = _with_key(tmp_path, 'reflex_full_at = { value = 150.0, unit = "m/s^2", source = "t" }')
    assert load_passive(ok).damping_law.full_at == 150.0
    assert math.isinf(load_passive(ACTIVE).damping_law.full_at)
    for line, words in (('reflex_full_at = { value = 0.0, unit = "m/s^2", source = "t" }', "must be > 0"),
                        ('reflex_full_at = { value = 15.0, unit = "g", source = "t" }', "unit 'g'")):
        with pytest.raises(ParamError) as e:
            load_passive(_with_key(tmp_path, line))
        assert "[damping] reflex_full_at" in str(e.value) and words in str(e.value) and "active.toml" in str(e.value)


@pytest.mark.parametrize("params, section", [(DEFAULT_VOLUNTEER, "damping"), (neck.MUSCLE_SET, "muscles")])
def test_the_shipped_value_is_the_stimulus_of_the_case_it_names(data_dir, params, section):
    doc = load_toml(params)[section]["reflex_full_at"]
    assert neck.NBDL in doc["source"] and doc["unit"] == "m/s^2"
    setup = runner.build(load_case(data_dir / neck.NBDL), "frontal", params=params)
    assert doc["value"] == setup.settings["reflex_stimulus_m_s2"]
    # ... the filtered mean T1 x acceleration's peak magnitude, as the pipeline drives the case
    t = np.linspace(setup.base.t0, setup.base.t_end, 20001)
    assert float(np.max(np.abs(setup.base.sample(t)[2][:, 0]))) == pytest.approx(doc["value"], rel=2e-3)
    assert setup.passive.damping_law.amplitude == 1.0   # so the identification case runs as identified
    assert setup.settings["reflex_amplitude"] == 1.0      # and run.json says so
    if section == "muscles":   # the ceiling's low anchor is the EMG one, with its source
        from hn_pin.muscles import EMG_ANCHOR
        m = load_toml(params)["muscles"]
        assert (m["reflex_low_stimulus"]["value"], m["reflex_low_ceiling"]["value"]) == EMG_ANCHOR[:2]
        assert "Kumar" in m["reflex_low_ceiling"]["source"]
        assert setup.passive.muscles.amplitude == setup.settings["muscle_reflex_amplitude"] == 1.0


@pytest.mark.parametrize("params", [DEFAULT_VOLUNTEER, neck.MUSCLE_SET])
def test_the_identification_case_runs_as_without_the_key(data_dir, hn, tmp_path, params):
    case = load_case(data_dir / neck.NBDL)
    scaled, full = params, neck.without_reflex_scaling(params, tmp_path)
    a = runner.simulate(runner.build(case, "frontal", params=scaled), hn).channels[C["head_t1_angle"]]
    b = runner.simulate(runner.build(case, "frontal", params=full), hn).channels[C["head_t1_angle"]]
    np.testing.assert_array_equal(a, b)


def test_every_way_of_building_a_run_applies_the_same_reflex(data_dir):
    case = load_case(data_dir / neck.NBDL)
    setup = runner.build(case, "frontal")
    raw = load_passive(DEFAULT_VOLUNTEER)
    _, adjust, _ = runner.prepare(case, "frontal")
    prep = sw.prepare(neck.NBDL, data_dir)
    for law in (setup.passive.damping_law, adjust(raw).damping_law, prep.passive_adjust(raw).damping_law):
        assert law == setup.passive.damping_law
    assert setup.passive.damping_law.t_onset == pytest.approx(raw.damping_law.t_onset
                                                              + setup.settings["reflex_clock_start_s"], abs=1e-15)


def test_a_milder_pulse_meets_a_proportionally_weaker_reflex_and_flexes_further(hn, tmp_path):
    runs = dict((g, y) for g, _, y in neck.severity(hn, DEFAULT_VOLUNTEER))
    full = dict((g, y) for g, _, y in neck.severity(hn, neck.without_reflex_scaling(DEFAULT_VOLUNTEER, tmp_path)))
    assert np.max(runs[8.0]) > np.max(full[8.0]) + math.radians(2.0)   # the weaker reflex yields more
    np.testing.assert_array_equal(runs[15.0], full[15.0])             # the embedded 15 g pulse: the full reflex
    # the 8 g run is the set run by hand with the amplitude 8/15 of the embedded pulse's stimulus over the full one
    setup = runner.build(None, "frontal")
    law = setup.passive.damping_law
    a = min(1.0, setup.settings["reflex_stimulus_m_s2"] * 8.0 / neck.NBDL_G / law.full_at)
    setup.base = setup.base.scaled(8.0 / neck.NBDL_G)
    setup.passive = setup.passive.with_damping(Damping(**{**law.__dict__, "amplitude": a}))
    np.testing.assert_array_equal(runner.simulate(setup, hn).channels[C["head_t1_angle"]], runs[8.0])


def test_the_muscle_neck_meets_a_lower_ceiling_at_a_milder_pulse_and_holds_the_brake_as_the_full_reflex(hn, tmp_path):
    """The shipped muscle set's ceiling: at 15 g (the embedded pulse, NBDL's stimulus) the run is the full
    reflex's; at 8 g the head flexes further than with the full reflex, and the run is the set run by hand with
    the ceiling of the law at 8/15 of the embedded pulse's stimulus, which is above the EMG floor there, so the
    run is the proportional law's (validation.neck's study without the floor); in pipelines.rebound's 1 g brake
    the floor's ceiling is never reached: the brake runs exactly as with the full reflex, where without the
    floor the head falls forward."""
    from dataclasses import replace

    from hn_pin.passive import reflex_amplitude
    from pipelines.rebound import run_phases
    full_set = neck.without_reflex_scaling(neck.MUSCLE_SET, tmp_path)
    prop_set = neck.with_lumped_severity_law(neck.MUSCLE_SET, tmp_path)
    runs, full, prop = ({g: y for g, _, y in neck.severity(hn, p)} for p in (neck.MUSCLE_SET, full_set, prop_set))
    np.testing.assert_array_equal(runs[15.0], full[15.0])
    assert np.max(runs[8.0]) > np.max(full[8.0]) + math.radians(5.0)
    np.testing.assert_array_equal(runs[8.0], prop[8.0])
    assert np.max(runs[8.0]) >= 0.9 * np.max(runs[15.0])      # the volunteers' signature (issue 17)
    setup = runner.build(None, "frontal", params=neck.MUSCLE_SET)
    m = setup.passive.muscles
    stimulus = setup.settings["reflex_stimulus_m_s2"] * 8.0 / neck.NBDL_G
    a = reflex_amplitude(m.full_at, stimulus, "muscles", m.low_stimulus, m.low_ceiling)
    assert a == stimulus / m.full_at and m.low_ceiling < a < 1.0
    setup.base = setup.base.scaled(8.0 / neck.NBDL_G)
    setup.passive = replace(setup.passive, muscles=replace(m, amplitude=a))
    np.testing.assert_array_equal(runner.simulate(setup, hn).channels[C["head_t1_angle"]], runs[8.0])
    brake = {k: run_phases(p)[1]["brake_only"].channels[C["head_t1_angle"]]
             for k, p in (("shipped", neck.MUSCLE_SET), ("full", full_set), ("prop", prop_set))}
    np.testing.assert_array_equal(brake["shipped"], brake["full"])
    assert np.max(brake["prop"]) > np.max(brake["shipped"]) + math.radians(20.0)


def test_a_set_identified_on_some_tests_is_full_at_their_stimulus_and_a_cadaver_set_has_none(data_dir):
    from hn_pin.cases import load_case_reference
    from hn_pin.identify import with_reflex_full_at
    test = load_case(data_dir / neck.NBDL).tests[0]
    train = f"{neck.NBDL}[-{test}]"
    doc, what = with_reflex_full_at(load_toml(ACTIVE), data_dir, [train])
    want = runner.build(load_case_reference(data_dir, train), "frontal").settings["reflex_stimulus_m_s2"]
    assert doc["damping"]["reflex_full_at"]["value"] == want and train in doc["damping"]["reflex_full_at"]["source"]
    assert train in what and "reflex_full_at" not in load_toml(ACTIVE)["damping"]  # the given document is kept
    # the Hill muscles' reflex: the key and the EMG anchor go to [muscles]; a cadaver set (constant damping, no
    # muscles) has none
    from hn_pin.muscles import EMG_ANCHOR
    hill = load_toml(PARAMS_DIR / "volunteer_hill.toml")
    doc, what = with_reflex_full_at(hill, data_dir, [train])
    m = doc["muscles"]
    assert m["reflex_full_at"]["value"] == want and "[muscles]" in what and "reflex_full_at" not in doc["damping"]
    assert (m["reflex_low_stimulus"]["value"], m["reflex_low_ceiling"]["value"]) == EMG_ANCHOR[:2]
    assert "reflex_full_at" not in hill["muscles"]   # the given document is kept
    cadaver = load_toml(PARAMS_DIR / "cadaver.toml")
    assert with_reflex_full_at(cadaver, data_dir, [neck.NBDL]) == (cadaver, "no reflex to scale (constant damping, "
                                                                              "no muscles)")
    # a set that names it already (the identification ran with it) keeps its own; several cases have no one
    # severity: both left as they are, and said so
    shipped = load_toml(DEFAULT_VOLUNTEER)
    kept, what = with_reflex_full_at(shipped, data_dir, [train])
    assert kept is shipped and "kept" in what
    two, what = with_reflex_full_at(load_toml(ACTIVE), data_dir, [neck.NBDL, train])
    assert "reflex_full_at" not in two["damping"] and "2 cases" in what


def test_pipelines_identify_writes_the_stimulus_of_its_case_and_its_set_rates_as_identified(data_dir, tmp_path):
    import json
    from pipelines import frontal
    from pipelines import identify as pipe
    space = tmp_path / "space.toml"
    space.write_text('[space]\nset = "volunteer"\nparams = "volunteer_active.toml"\n[parameters."damping.c_active"]\n'
                     'bounds = [20.0, 80.0]\nunit = "N.m.s/rad"\nsource = "test"\n')
    out = tmp_path / "out"
    assert pipe.main(["--set", "volunteer", "--cases", neck.NBDL, "--data", str(data_dir), "--space", str(space),
                      "--budget", "6", "--seed", "1", "--out", str(out)]) == 0
    rep = json.loads((out / "identify.json").read_text())
    full = load_toml(out / "params.toml")["damping"]["reflex_full_at"]
    assert full["value"] == load_toml(DEFAULT_VOLUNTEER)["damping"]["reflex_full_at"]["value"]
    assert neck.NBDL in rep["reflex_severity"]
    # its case runs at the full reflex, so the file rates as the identification rated it
    assert frontal.main(["--params", str(out / "params.toml"), "--data", str(data_dir), "--out", str(tmp_path / "r")]) == 0
    assert json.loads((tmp_path / "r" / "scores.json").read_text())["iso18571_mean"] == rep["best_score"]


def test_the_seeds_rear_scenario_scales_its_reflex_by_its_own_pulse(tmp_path):
    """pipelines.rear builds its pulse itself and scales the reflex as hn_pin.runner does: its stimulus is the
    peak of T1's x acceleration, the seed's 27 m/s^2 half-sine along rails inclined 10 deg; the weaker reflex
    lets the head extend further than the full reflex (the set without reflex_full_at)."""
    from pipelines import rear
    full_at = load_toml(DEFAULT_VOLUNTEER)["damping"]["reflex_full_at"]["value"]
    _, run = rear.run_rear(dt=1e-4)
    peak = 27.0 * math.cos(math.radians(10.0))
    assert run.settings["reflex_stimulus_m_s2"] == pytest.approx(peak, rel=1e-3)  # the grid samples the crest
    assert run.settings["reflex_amplitude"] == pytest.approx(peak / full_at, rel=1e-3)
    _, full = rear.run_rear(neck.without_reflex_scaling(DEFAULT_VOLUNTEER, tmp_path), dt=1e-4)
    assert full.settings["reflex_amplitude"] == 1.0
    assert np.min(run.channels[C["head_t1_angle"]]) < np.min(full.channels[C["head_t1_angle"]]) - math.radians(5.0)


def test_the_seeds_rear_scenario_records_the_muscles_ceiling_for_its_pulse():
    """pipelines.rear with the muscle set: run.json's muscle_reflex_amplitude is the set's ceiling at the
    pulse's stimulus (the EMG floor's: the seed's 27 m/s^2 sled lies above the EMG anchor's 13 m/s^2 and far
    below where the proportional law passes the floor), as runner-built runs record it."""
    from hn_pin.passive import reflex_amplitude
    from pipelines import rear
    m = load_passive(neck.MUSCLE_SET).muscles
    _, run = rear.run_rear(neck.MUSCLE_SET, dt=1e-4)
    want = reflex_amplitude(m.full_at, run.settings["reflex_stimulus_m_s2"], "muscles", m.low_stimulus, m.low_ceiling)
    assert run.settings["muscle_reflex_amplitude"] == want == m.low_ceiling
    assert run.settings["reflex_amplitude"] == 1.0   # its joint damping is constant: no lumped reflex


def test_the_rebound_scales_each_pulses_reflex_by_that_pulse_alone():
    """pipelines.rebound: the brake and the rear impact each clock their own reflex, scaled by their own peak
    (1 g and 27 m/s^2). So the combined run is the brake-only run until the rear pulse starts (nothing of the
    later, stronger pulse acts earlier), and differs after it."""
    from pipelines import rebound
    full_at = load_toml(DEFAULT_VOLUNTEER)["damping"]["reflex_full_at"]["value"]
    _, runs = rebound.run_phases(dt=1e-4)
    both = runs["both"].settings["reflex_pulses"]
    assert both["brake"]["reflex_amplitude"] == pytest.approx(9.80665 / full_at, rel=1e-9)
    assert both["rear"]["reflex_amplitude"] == pytest.approx(27.0 / full_at, rel=1e-3)
    assert both["rear"]["reflex_clock_start_s"] == rebound.REAR_START
    assert runs["brake_only"].settings["reflex_pulses"] == {"brake": both["brake"]}
    t = runs["both"].t
    before = t < rebound.REAR_START
    y_both, y_brake = (runs[k].channels[C["head_t1_angle"]] for k in ("both", "brake_only"))
    np.testing.assert_array_equal(y_both[before], y_brake[before])
    assert np.max(np.abs(y_both[~before] - y_brake[~before])) > math.radians(10.0)


def test_the_rebounds_muscle_reflex_takes_its_strongest_pulses_stimulus(tmp_path):
    """pipelines.rebound with a muscle set that scales its reflex: the muscles' feedback acts throughout a run,
    so each run's muscles take the amplitude of its strongest pulse, and run.json says which."""
    from pipelines.rebound import run_phases
    scaled = neck.with_lumped_severity_law(neck.MUSCLE_SET, tmp_path)
    full_at = load_passive(scaled).muscles.full_at
    _, runs = run_phases(scaled)
    for run in runs.values():
        strongest = max(p["reflex_stimulus_m_s2"] for p in run.settings["reflex_pulses"].values())
        assert run.settings["muscle_reflex"] == {"reflex_stimulus_m_s2": strongest,
                                                 "reflex_amplitude": min(1.0, strongest / full_at)}
    assert (runs["both"].settings["muscle_reflex"] == runs["rear_only"].settings["muscle_reflex"]
            != runs["brake_only"].settings["muscle_reflex"])
    from hn_pin.passive import reflex_amplitude
    m = load_passive(neck.MUSCLE_SET).muscles   # the shipped set: its ceiling with the EMG floor
    _, shipped = run_phases(neck.MUSCLE_SET)
    for run in shipped.values():
        got = run.settings["muscle_reflex"]
        assert got["reflex_amplitude"] == reflex_amplitude(m.full_at, got["reflex_stimulus_m_s2"], "muscles",
                                                           m.low_stimulus, m.low_ceiling) < 1.0
