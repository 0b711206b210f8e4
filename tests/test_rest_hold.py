"""The rest-hold test of an active neck (hn_pin.simulation.REST_HOLD, rest_deviation_deg; the identification's
hard constraint hn_pin.identify.holds_rest): a small kick of the head joint from the resting posture must
die out. Checked: the shipped muscle set and the lumped set hold; a Hill-muscle controller whose delayed
vestibular rate loop is unstable at rest does not, and the identification refuses it without running it;
the kick itself is what the run starts with (its initial head rate), and a wrong kick is refused."""
import math
from dataclasses import replace

import numpy as np
import pytest

from hn_pin import identify as idf
from hn_pin.motion import BaseMotion
from hn_pin.passive import DEFAULT_VOLUNTEER, PARAMS_DIR, load_passive
from hn_pin.simulation import REST_HOLD, RunError, rest_deviation_deg, simulate_run

MUSCLE_SET = PARAMS_DIR / "volunteer_muscles.toml"


def _with_rate_gain(passive, k_rate):
    return replace(passive, muscles=replace(passive.muscles, k_rate=k_rate))


def test_the_shipped_necks_hold_their_rest_and_a_fast_rate_loop_does_not(hn):
    muscles = load_passive(MUSCLE_SET)
    assert idf.holds_rest(muscles, hn) is True and idf.holds_rest(load_passive(DEFAULT_VOLUNTEER), hn) is True
    for incline in REST_HOLD["inclines_deg"]:   # the kick moves the head, and the head stays near its rest
        assert 0.0 < rest_deviation_deg(muscles, hn, incline) <= REST_HOLD["tolerance_deg"]
        assert rest_deviation_deg(load_passive(DEFAULT_VOLUNTEER), hn, incline) < 0.2 * REST_HOLD["tolerance_deg"]
    unstable = _with_rate_gain(muscles, 2.0)   # full excitation at 0.5 rad/s through the 10 ms delay
    dev = rest_deviation_deg(unstable, hn, 0.0)
    assert dev > 5.0 * REST_HOLD["tolerance_deg"]
    why = idf.holds_rest(unstable, hn)
    assert why is not True and "does not hold its resting posture" in why and "REST_HOLD" in why
    # the instability is the loop's, not the step's: the same at a tenth of the step
    kick = np.zeros(hn.nn)
    kick[-1] = REST_HOLD["kick_rad_s"]
    fine = simulate_run(BaseMotion.still(0.0, REST_HOLD["t_end_s"]), unstable, dt=1e-4, hn=hn,
                        with_channels=False, v0=kick)
    assert np.degrees(np.max(np.abs((fine.traj.q - fine.traj.q[0]).sum(1)))) > 5.0 * REST_HOLD["tolerance_deg"]


def test_the_kick_is_the_runs_initial_head_rate_and_a_wrong_kick_is_refused(hn):
    cadaver = load_passive(PARAMS_DIR / "cadaver.toml")
    kick = np.zeros(hn.nn)
    kick[-1] = 0.05
    run = simulate_run(BaseMotion.still(0.0, 0.01), cadaver, dt=1e-4, hn=hn, with_channels=False, v0=kick)
    np.testing.assert_array_equal(run.traj.v[0], kick)
    # the first step turns the head joint at a mean rate between its rates at the step's two ends (the
    # chain's coupling brakes a joint kicked alone)
    v0, v1 = run.traj.v[0, -1], run.traj.v[1, -1]
    assert 0.0 < v1 < v0 and v1 < (run.traj.q[1, -1] - run.traj.q[0, -1]) / 1e-4 < v0
    for bad in (np.zeros(hn.nn - 1), np.full(hn.nn, math.nan)):
        with pytest.raises(RunError, match="v0: expected 8 finite initial velocities"):
            simulate_run(BaseMotion.still(0.0, 0.01), cadaver, dt=1e-4, hn=hn, v0=bad)


def test_the_identification_refuses_a_controller_that_cannot_hold_its_rest(data_dir):
    """evaluate_points on the muscle space: the base point runs and rates; the point with the rate gain at the
    top of its bound is refused before it runs, rated as a failed run, with the reason."""
    space = idf.load_space(idf.SPACES_DIR / "volunteer_muscles.toml")
    keys = list(space.values(space.initial_unit()))
    top = space.initial_unit().copy()
    top[keys.index("muscles.k_rate")] = 1.0
    ok, refused = idf.evaluate_points(space, ["nbdl-15g-frontal"], data_dir, np.array([space.initial_unit(), top]))
    assert not ok.errors and ok.score > 0.3
    assert refused.score == idf.WORST_RATING
    assert "does not hold its resting posture" in refused.errors["nbdl-15g-frontal"]


def test_the_identify_pipeline_counts_and_names_the_refused_controllers(data_dir, tmp_path, capsys):
    """python -m pipelines.identify on the muscle space, built small: identify.json's refused_rest_hold is the
    number of parameter sets whose reason is the rest hold, and the run says how many there were."""
    import json

    from pipelines import identify as pipe
    out = tmp_path / "id"
    assert pipe.main(["--set", "volunteer", "--cases", "nbdl-15g-frontal", "--budget", "12", "--space",
                      str(idf.SPACES_DIR / "volunteer_muscles.toml"), "--out", str(out)]) == 0
    rep = json.loads((out / "identify.json").read_text())
    refused = [h for h in rep["history"] if any(idf.REST_REFUSAL in m for m in h["errors"].values())]
    assert rep["refused_rest_hold"] == len(refused) >= 1 and rep["failed"] >= len(refused)
    assert all(h["score"] == idf.WORST_RATING for h in refused)
    assert f"{rep['refused_rest_hold']} of them because they could not hold the resting posture" in capsys.readouterr().out


def test_a_translational_muscle_neck_is_kicked_on_its_head_rotation(hn):
    """With a [translation] section the chain has 24 coordinates (per level x, z, rotation): the kick goes on
    the head joint's rotation, and v0 must have the translational model's length."""
    from hn_pin.forces import Forces
    muscles = load_passive(MUSCLE_SET)
    moving = replace(muscles, translation=load_passive(PARAMS_DIR / "volunteer_translational.toml").translation)
    hn_t = Forces.of(moving, hn, False, "active").hn
    assert hn_t.nn == 24
    assert 0.0 < rest_deviation_deg(moving, hn, 0.0) < math.inf
    kick = np.zeros(hn_t.nn)
    kick[hn_t.levels[-1][2]] = REST_HOLD["kick_rad_s"]
    run = simulate_run(BaseMotion.still(0.0, 0.01), moving, dt=1e-4, hn=hn, with_channels=False, v0=kick)
    np.testing.assert_array_equal(run.full.v[0], kick)
    assert run.traj.v[0, -1] == REST_HOLD["kick_rad_s"]   # the rotations' view: the head joint's rate
    with pytest.raises(RunError, match="v0: expected 24 finite initial velocities"):
        simulate_run(BaseMotion.still(0.0, 0.01), moving, dt=1e-4, hn=hn, v0=np.zeros(hn.nn))
