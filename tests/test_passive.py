"""Joint laws (hn_pin.passive) and the spring fit (hn_pin.fit_springs)."""
import tomllib

import numpy as np
import pytest
from scipy.integrate import quad

from hn_pin import fit_springs as fs
from hn_pin.names import JOINT_LEVEL, NECK_JOINTS
from hn_pin.passive import (DEFAULT_CADAVER, DEFAULT_VOLUNTEER, PARAMS_DIR, Damping, PassiveJoints, SpringLaws,
                            load_passive, load_springs)

from conftest import DATA  # the one data-root resolver (hn_pin.io.data_root)
needs_data = pytest.mark.skipif(not (DATA / "cervical-flexibility").is_dir(),
                                reason=f"validation data not found: {DATA}/cervical-flexibility (set HN_PIN_DATA)")
FITTED, UNIFORM = PARAMS_DIR / "springs_fitted.toml", PARAMS_DIR / "springs_uniform.toml"
N = len(NECK_JOINTS)


def synthetic() -> SpringLaws:
    """Exp laws with varied, well-conditioned parameters (one joint linear)."""
    r = np.linspace(0, 1, N)
    s = SpringLaws(NECK_JOINTS, ("exp",) * N, 0.05 + 0.3 * r, 10 + 20 * r, 0.08 + 0.12 * r,
                   0.3 - 0.2 * r, 12 + 18 * r[::-1], 0.2 - 0.1 * r)
    lin = SpringLaws.linear(15.0)
    pick = lambda a, b: np.where(np.arange(N) == 2, b, a)
    return SpringLaws(NECK_JOINTS, s.laws[:2] + ("linear",) + s.laws[3:],
                      *(pick(getattr(s, f), getattr(lin, f)) for f in ("af", "bf", "theta_f", "ae", "be", "theta_e")))


LAWS = {"synthetic": synthetic, "fitted": lambda: load_springs(FITTED), "uniform": lambda: load_springs(UNIFORM)}
THETAS = np.linspace(-0.5, 0.4, 37)  # both branches, inside and beyond the tested range


@pytest.fixture(params=list(LAWS))
def springs(request):
    return LAWS[request.param]()


def at(theta):
    return np.full(N, theta)


# ---------------------------------------------------------------- the law
def test_torque_derivatives_match_finite_differences(springs):
    pj = PassiveJoints(springs, Damping("emg", 4.0, 8.0, 0.075, 0.05, 0.1, 0.1))
    h = 1e-7
    omega = np.linspace(-3, 3, N)
    for th in THETAS:
        theta = at(th) + np.linspace(-0.01, 0.01, N)
        tau, dth, dom = pj.torque(0.11, theta, omega)
        assert tau.shape == dth.shape == dom.shape == (N,)
        fd_th = (pj.torque(0.11, theta + h, omega)[0] - pj.torque(0.11, theta - h, omega)[0]) / (2 * h)
        fd_om = (pj.torque(0.11, theta, omega + h)[0] - pj.torque(0.11, theta, omega - h)[0]) / (2 * h)
        np.testing.assert_allclose(dth, fd_th, rtol=1e-5, atol=1e-6)
        roundoff = 1e-15 * np.abs(tau) / h  # far beyond the tested range the exp2 laws carry huge moments
        np.testing.assert_allclose(dom, fd_om, rtol=1e-6, atol=float(np.max(roundoff)))
        np.testing.assert_allclose(tau, -springs.moment(theta) - pj.damping(0.11) * omega)


def test_energy_derivative_is_moment_and_matches_quadrature(springs):
    h = 1e-7
    for th in THETAS:
        dE = (springs.energy(at(th + h)) - springs.energy(at(th - h))) / (2 * h)
        np.testing.assert_allclose(dE, springs.moment(at(th)), rtol=1e-5, atol=1e-6)
    for j in range(N):
        for th in (-0.45, -0.05, 0.03, 0.35):
            kinks = [x for x in (-springs.rom_e[j], -springs.theta_e[j], springs.theta_f[j], springs.rom_f[j])
                     if np.isfinite(x) and min(0.0, th) < x < max(0.0, th)]  # where the law changes stage
            ref = quad(lambda x: springs.moment(at(x))[j], 0.0, th, points=kinks or None, epsabs=1e-13, limit=200)[0]
            assert springs.energy(at(th))[j] == pytest.approx(ref, rel=1e-7, abs=1e-12)
    assert np.all(springs.energy(np.array([THETAS] * N).T) >= 0)


def test_inverse_recovers_rotation(springs):
    for th in THETAS:
        theta = at(th)
        m = springs.moment(theta)
        ok = np.abs(m) > 1e-9  # the fitted upper-cervical laws carry ~0 moment over their lax region
        np.testing.assert_allclose(springs.rotation(m)[ok], theta[ok], rtol=1e-9, atol=1e-12)
    assert np.all(springs.rotation(np.zeros(N)) == 0)


def test_c1_at_range_ends_and_linear_beyond(springs):
    """C1 at the end of the (first) stage; beyond it linear for "exp" / "linear" laws (beta 0), stiffening
    for "exp2" (tests/test_spring_range.py checks exp2's second stage in detail)."""
    eps = 1e-9
    for end, sign, beta in ((springs.theta_f, 1.0, springs.beta_f), (-springs.theta_e, -1.0, springs.beta_e)):
        np.testing.assert_allclose(springs.moment(end + eps), springs.moment(end - eps), rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(springs.stiffness(end + eps), springs.stiffness(end - eps), rtol=1e-6)
        d = sign * 0.1
        m0, m1, m2 = (springs.moment(end + k * d) for k in (0, 1, 2))
        lin = beta == 0
        np.testing.assert_allclose((m2 - 2 * m1 + m0)[lin], 0, atol=1e-9 * np.max(np.abs(m2)))  # straight line
        np.testing.assert_allclose(((m1 - m0) / d)[lin], springs.stiffness(end)[lin], rtol=1e-9)
        np.testing.assert_allclose(springs.stiffness(end + 3 * d)[lin], springs.stiffness(end)[lin], rtol=1e-12)
        assert np.all(sign * (m2 - 2 * m1 + m0)[~lin] > 0)  # exp2: stiffening
        assert np.all(springs.stiffness(end + 3 * d)[~lin] > springs.stiffness(end)[~lin])
    big = springs.moment(at(10.0))  # far beyond the range: finite, no overflow
    assert np.all(np.isfinite(big)) and np.all(big > 0)


def test_exp_law_formula_and_linear_law():
    s = synthetic()
    j, th = 0, 0.5 * s.theta_f[0]
    assert s.moment(at(th))[j] == pytest.approx(s.af[j] * (np.exp(s.bf[j] * th) - 1), rel=1e-12)
    th = -0.5 * s.theta_e[0]
    assert s.moment(at(th))[j] == pytest.approx(-s.ae[j] * (np.exp(-s.be[j] * th) - 1), rel=1e-12)
    lin = SpringLaws.linear(np.arange(1.0, N + 1))
    theta = np.linspace(-0.3, 0.3, N)
    np.testing.assert_allclose(lin.moment(theta), np.arange(1.0, N + 1) * theta, rtol=1e-14)
    np.testing.assert_allclose(lin.energy(theta), 0.5 * np.arange(1.0, N + 1) * theta**2, rtol=1e-14)
    np.testing.assert_allclose(lin.rotation(lin.moment(theta)), theta, rtol=1e-12)
    np.testing.assert_allclose(lin.stiffness(theta), np.arange(1.0, N + 1))


def test_vectorized_over_leading_axes(springs):
    theta = np.linspace(-0.4, 0.3, 5 * N).reshape(5, N)
    M = springs.moment(theta)
    assert M.shape == (5, N)
    np.testing.assert_allclose(M[3], springs.moment(theta[3]))


# ---------------------------------------------------------------- damping
def test_emg_damping_profile_values():
    d = Damping("emg", c_passive=4.0, c_active=8.0, t_onset=0.075, t_rise=0.05, t_hold=0.1, t_decay=0.1)
    expect = {-0.01: 4.0, 0.0: 4.0, 0.075: 4.0, 0.1: 6.0, 0.125: 8.0, 0.2: 8.0, 0.225: 8.0, 0.275: 6.0,
              0.325: 4.0, 1.0: 4.0}
    for t, c in expect.items():
        assert d(t) == pytest.approx(c, abs=1e-12), t
        assert isinstance(d(t), float)
    np.testing.assert_allclose(d(np.array(list(expect))), list(expect.values()), atol=1e-12)
    assert d.delayed(0.055)(0.155) == pytest.approx(6.0)
    step = Damping("emg", 4.0, 8.0, 0.1, 0.0, 0.1, 0.0)  # zero rise/decay: steps
    assert [step(t) for t in (0.099, 0.1, 0.199, 0.2)] == [4.0, 8.0, 8.0, 4.0]
    assert Damping.constant(4.0)(0.3) == 4.0


def test_the_default_sets_share_one_passive_neck():
    """cadaver.toml and volunteer.toml name one spring file (the passive neck identified on the PMHS case):
    their laws are the same, value for value."""
    cad, vol = load_passive(DEFAULT_CADAVER), load_passive(DEFAULT_VOLUNTEER)
    assert cad.joint_names == vol.joint_names == NECK_JOINTS
    for k in ("af", "bf", "ae", "be", "theta_f", "theta_e", "beta_f", "beta_e"):
        np.testing.assert_array_equal(getattr(cad.springs, k), getattr(vol.springs, k), err_msg=k)
    assert cad.muscle is None and vol.muscle is not None


def test_segment_sets_load_and_damping_copies():
    """The sets before identification (cadaver_segment.toml: the seed's 4 N.m.s/rad; volunteer_grid.toml: the
    trapezoid) and the copies with_damping / without_damping / with_reference make of them."""
    cad, vol = load_passive(PARAMS_DIR / "cadaver_segment.toml"), load_passive(PARAMS_DIR / "volunteer_grid.toml")
    assert cad.joint_names == vol.joint_names == NECK_JOINTS
    assert cad.damping(0.0) == cad.damping(0.2) == 4.0
    d = vol.damping_law  # the volunteer reflex (calibrated values: tests/test_muscle.py checks their sources)
    t_held = d.t_onset + d.t_rise + 0.5 * d.t_hold
    assert d.model == "emg" and d.c_active > d.c_passive == 4.0
    assert vol.damping(0.0 if d.t_onset > 0 else -0.01) == 4.0 and vol.damping(t_held) == pytest.approx(d.c_active)
    assert 4.0 < max(vol.damping(np.linspace(0, 0.5, 501))) <= d.c_active
    theta, omega = np.full(N, 0.05), np.full(N, 2.0)
    vol = vol.with_reference(theta)  # the muscle spring (if any) acts about theta: no muscle torque here
    assert np.all(vol.torque(t_held, theta, omega)[2] == -d.c_active)
    off = vol.without_damping()
    tau, _, dom = off.torque(t_held, theta, omega)
    np.testing.assert_allclose(tau, -vol.springs.moment(theta)) and np.testing.assert_array_equal(dom, 0.0)
    assert vol.damping(t_held) == pytest.approx(d.c_active)  # the original is untouched
    assert cad.with_damping(2.5).damping(0.1) == 2.5
    np.testing.assert_allclose(cad.springs.af, vol.springs.af)
    assert cad.elastic_energy(theta) == pytest.approx(float(np.sum(cad.springs.energy(theta))))


# ---------------------------------------------------------------- the fit against the data
@pytest.fixture(scope="module")
def rows():
    return fs.read_data(DATA)


def _fitted_points(doc_joint, rows):
    """The (moment, rotation) points a joint section says it was fitted to (its fit_data tags)."""
    pts = [r for r in rows if f"{r['set']}:{r['level']}" in doc_joint["fit_data"] and r["curve"] == "average"
           and abs(r["moment"]) >= fs.M_MIN]
    return np.array([p["moment"] for p in pts]), np.array([p["rotation"] for p in pts])


@needs_data
@pytest.mark.parametrize("path", [FITTED, UNIFORM], ids=["fitted", "uniform"])
def test_laws_reproduce_their_points_within_recorded_rms(path, rows):
    springs, doc = load_springs(path), tomllib.loads(path.read_text())["joints"]
    for j, name in enumerate(NECK_JOINTS):
        m, th = _fitted_points(doc[name], rows)
        assert m.size == doc[name]["n_points"] >= 6
        err = springs.rotation(np.repeat(m[:, None], N, axis=1))[:, j] - th
        rms = np.sqrt(np.mean(err**2))
        assert rms == pytest.approx(springs.rms_error[j], rel=1e-9)  # recorded RMS = recomputation
        assert rms <= springs.rms_error[j] * (1 + 1e-9)
        assert np.max(np.abs(err)) <= 3 * springs.rms_error[j] + 1e-12  # no single point far off
        assert springs.rms_error[j] < (0.02 if path == UNIFORM else 0.008)  # < 0.5 deg per level, 1.1 deg pooled
        # the largest tested rotations: theta_f / theta_e of an "exp" law, tested_f / tested_e of "exp2"
        # (whose theta_f / theta_e end its first stage, at 1 N.m)
        ends = (springs.theta_f, springs.theta_e) if springs.laws[j] == "exp" else (springs.tested_f, springs.tested_e)
        assert ends[0][j] == pytest.approx(np.max(th[m > 0]))
        assert ends[1][j] == pytest.approx(-np.min(th[m < 0]))


@needs_data
def test_fitted_data_choice(rows):
    doc = tomllib.loads(FITTED.read_text())["joints"]
    assert doc["c5_c4"]["fit_data"] == ["panjabi_2001:C4-C5", "nightingale_2007:C45"]
    assert doc["c7_c6"]["fit_data"] == ["panjabi_2001:C6-C7", "nightingale_2007:C67"]
    assert doc["c1_c0"]["fit_data"] == ["panjabi_2001:C0-C1"]  # OC2 (C0-C2) is never fitted to a joint
    assert doc["t1_c7"]["data_level"] == "C6-C7" and "no C7-T1 data" in doc["t1_c7"]["af"]["source"]
    s = load_springs(FITTED)
    for f in ("af", "bf", "ae", "be", "theta_f", "theta_e"):
        assert getattr(s, f)[0] == getattr(s, f)[1]


#: The least-squares ftol of every fit in fit_springs (fit_branch for "exp", fit_branch2 and fit_series for
#: "exp2": scipy.optimize.least_squares stops when the cost's relative change falls below it).
FIT_FTOL = 1e-15
#: Safety factor on the optimiser's tolerance: other BLAS/LAPACK builds, numpy and scipy versions stop at
#: other points of the cost's flat valley (issue 7: c4_c3 ae differed by 1e-6 relative); the series fits
#: (fit_series) minimise one cost over two joints' points and a curve's increments, and the levels without
#: large-moment data take their beta from a donor's fit. 1e4 still keeps the tolerance at about 1e-3 of each
#: fit's own RMS error, so a law refitted to other data or by another method fails.
FIT_SAFETY = 1e4


def _law(p) -> SpringLaws:
    """One-joint SpringLaws of a law dict (fit_springs.fit_all's, or a committed section's values): its law,
    first stages and, for "exp2", second stages (beta), tested range and end-of-range stage."""
    one = lambda k, default=None: np.array([p.get(k, default)], float)
    return SpringLaws(("j",), (p["law"],), *(one(k) for k in ("af", "bf", "theta_f", "ae", "be", "theta_e")),
                      beta_f=one("beta_f", 0.0), beta_e=one("beta_e", 0.0),
                      tested_f=one("tested_f", p["theta_f"]), tested_e=one("tested_e", p["theta_e"]),
                      rom_f=one("rom_f", np.inf), rom_e=one("rom_e", np.inf), beta_rom_f=one("beta_rom_f", 0.0),
                      beta_rom_e=one("beta_rom_e", 0.0))


def _committed(doc_joint) -> dict:
    return {k: (v["value"] if isinstance(v, dict) else v) for k, v in doc_joint.items()}


@needs_data
def test_committed_springs_fit_their_data_and_a_fresh_fit_within_the_optimisers_tolerance(rows):
    """What matters of the committed spring files, on any machine (the file's last digits are not it):

    - the same data are fitted: the choice of data (fit_data, data_level, shape_data), the counts, and the
      tested ranges tested_f / tested_e (the largest tested rotations of the level's own points; for "exp"
      they are theta_f / theta_e, for "exp2" they lie in its second stage);
    - each committed law fits its data within its stated rms_error, as the fitter defines it
      (fit_springs._rms_of: rotation at the tested moments minus the tested rotation);
    - a fresh fit gives the same rotations at the tested moments within the optimiser's tolerance: two
      minimisers of one least-squares cost within relative ftol (FIT_FTOL) differ on the residuals by at
      most about sqrt(2 ftol cost) = sqrt(ftol n) rms (the cost is quadratic in the residuals near its
      minimum), times FIT_SAFETY.
    """
    fitted, uniform = fs.fit_all(rows)
    for fname, fresh in (("springs_fitted.toml", fitted), ("springs_uniform.toml", {n: uniform for n in NECK_JOINTS})):
        doc = tomllib.loads((PARAMS_DIR / fname).read_text())["joints"]
        springs = load_springs(PARAMS_DIR / fname)
        for j, name in enumerate(NECK_JOINTS):
            c, f = _committed(doc[name]), fresh[name]
            where = f"{fname} {name}"
            assert c["law"] == f["law"] == springs.laws[j] == ("exp2" if fname == "springs_fitted.toml" else "exp"), where
            choice = ("fit_data", "data_level", "n_points", "shape_data")
            assert [c.get(k) for k in choice] == [f.get(k) for k in choice], where
            levels = fs.POOLED if fname == "springs_uniform.toml" else [c["data_level"]]
            m, th, tags = fs.fit_points(rows, levels)
            assert m.size == c["n_points"] and tags == c["fit_data"], where
            for k, sign in (("f", 1), ("e", -1)):  # data, not arithmetic
                tested = float(np.max(sign * th[sign * m > 0]))
                assert getattr(springs, f"tested_{k}")[j] == pytest.approx(tested, abs=1e-12), where
                assert f.get(f"tested_{k}", f[f"theta_{k}"]) == pytest.approx(tested, abs=1e-12), where
            np.testing.assert_array_equal(_law(c).rotation(m[:, None])[:, 0],
                                          springs.rotation(np.repeat(m[:, None], N, axis=1))[:, j])  # same law read
            rms = fs._rms_of(c, m, th)
            assert rms <= c["rms_error"] * (1 + 1e-9), (where, rms, c["rms_error"])
            tol = FIT_SAFETY * np.sqrt(FIT_FTOL * m.size) * c["rms_error"]
            rot, rot_fresh = _law(c).rotation(m[:, None])[:, 0], _law(f).rotation(m[:, None])[:, 0]
            assert np.max(np.abs(rot_fresh - rot)) <= tol, (where, np.max(np.abs(rot_fresh - rot)), tol)
            assert abs(f["rms_error"] - rms) <= tol, where
            assert f["rms_error"] == fs._rms_of(f, m, th), where  # the fit states its rms by the same residual


@needs_data
def test_readme_tables_state_the_committed_laws(rows):
    """params/README.md's tables are those of the committed files (no refit, so no optimiser's digits)."""
    readme = (PARAMS_DIR / "README.md").read_text()
    fitted = {n: _committed(v) for n, v in tomllib.loads(FITTED.read_text())["joints"].items()}
    uni = _committed(tomllib.loads(UNIFORM.read_text())["joints"]["t1_c7"])
    assert fs.fit_table(fitted | {"uniform (all)": uni}) in readme
    oc2 = {f: fs.oc2_comparison(load_springs(PARAMS_DIR / f), rows) for f in ("springs_fitted.toml", "springs_uniform.toml")}
    assert fs.oc2_table(oc2) in readme


@needs_data
def test_write_all_writes_loadable_files_and_refreshes_the_readme(tmp_path):
    """The refit command itself: both files load, and the README's tables are refreshed from the fit."""
    (tmp_path / "README.md").write_text((PARAMS_DIR / "README.md").read_text())
    res = fs.write_all(DATA, tmp_path)
    for name in ("springs_fitted.toml", "springs_uniform.toml"):
        assert load_springs(tmp_path / name).joint_names == NECK_JOINTS
    assert fs.fit_table(res["fitted"] | {"uniform (all)": res["uniform"]}) in (tmp_path / "README.md").read_text()


# Bounds on the C0-C1 + C1-C2 series against Nightingale's OC2 (C0-C2) average curve, rad. Present values
# (README): flexion RMS 0.044, extension RMS 0.240 (each joint keeps its Panjabi level at 1 N.m; the series
# follows Nightingale's increments beyond). The bounds sit just above them, so a worse fit fails; the
# extension bound records a known disagreement (Panjabi's upper cervical spine is ~0.24 rad laxer in
# extension than Nightingale's OC2 specimens), not agreement.
OC2_RMS_BOUND = {"flex": 0.05, "ext": 0.25}


@needs_data
def test_upper_cervical_series_against_nightingale_oc2(rows):
    s = load_springs(FITTED)
    i0, i1 = NECK_JOINTS.index("c1_c0"), NECK_JOINTS.index("c2_c1")
    oc2 = lambda mode, curve: sorted((r["moment"], r["rotation"]) for r in rows if r["level"] == "OC2"
                                     and r["set"] == "nightingale_2007" and r["curve"] == curve
                                     and (1 if mode == "flex" else -1) * r["moment"] >= fs.M_MIN)
    for mode in ("flex", "ext"):
        m, th = np.array(oc2(mode, "average")).T
        rot = s.rotation(np.repeat(m[:, None], N, axis=1))
        series = rot[:, i0] + rot[:, i1]
        rms = np.sqrt(np.mean((series - th) ** 2))
        assert rms < OC2_RMS_BOUND[mode], (mode, rms)
        assert rms == pytest.approx(fs.oc2_comparison(s, rows)[mode]["rms"], rel=1e-12)
        band = [np.interp(m, *np.array(oc2(mode, c)).T) for c in ("upper", "lower")]
        inside = (series >= np.minimum(*band)) & (series <= np.maximum(*band))
        if mode == "flex":
            assert inside.all(), series  # flexion lies within Nightingale's corridor at every moment


@needs_data
def test_the_refit_command_runs_and_a_missing_out_folder_is_one_line(tmp_path):
    """`python -m hn_pin.fit_springs --out DIR` (README) writes both files into DIR; a DIR that does not
    exist is one line naming it, exit 2, not a traceback after the fit."""
    import os
    import subprocess
    import sys
    env = {**os.environ, "HN_PIN_DATA": str(DATA)}
    ok = subprocess.run([sys.executable, "-m", "hn_pin.fit_springs", "--out", str(tmp_path)], cwd=tmp_path,
                        env=env, capture_output=True, text=True, timeout=600)
    assert ok.returncode == 0, ok.stderr
    assert load_springs(tmp_path / "springs_fitted.toml").joint_names == NECK_JOINTS
    bad = subprocess.run([sys.executable, "-m", "hn_pin.fit_springs", "--out", str(tmp_path / "nowhere")],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert bad.returncode == 2 and "--out" in bad.stderr and "nowhere" in bad.stderr
    last = bad.stderr.strip().splitlines()[-1]
    assert "Traceback" not in bad.stderr and last.startswith("python -m hn_pin.fit_springs: error: --out ")
