"""The anatomically bounded neck (issue 18): the joint laws' end-of-range stage, the whole chain under large
moments, and the head-chest contact."""
from dataclasses import replace

import numpy as np
import pytest

from hn_pin import kernels as K
from hn_pin import pulses
from hn_pin.contact import Contact
from hn_pin.dynamics import Chain
from hn_pin.fit_springs import DELTA_LIMIT, M_LIMIT
from hn_pin.forces import Forces, default_contact
from hn_pin.integrate import simulate
from hn_pin.motion import BaseMotion
from hn_pin.passive import PARAMS_DIR, load_springs
from hn_pin.simulation import ANATOMICAL_LIMITS_DEG, HEAD_T1_LIMIT_DEG
from hn_pin.statics import chain_moment_response, muscle_tone

SPRINGS = ["springs_fitted.toml", "springs_identified.toml"]


@pytest.mark.parametrize("name", SPRINGS)
def test_every_law_is_continuous_monotone_and_c1_through_its_end_of_range(name):
    s = load_springs(PARAMS_DIR / name)
    n = len(s.joint_names)
    for sign, rom in ((1.0, s.rom_f), (-1.0, s.rom_e)):
        assert np.all(np.isfinite(rom)) and np.all(rom > 0)  # every level has one
        for j in range(n):
            u = np.linspace(0.0, rom[j] + 3 * DELTA_LIMIT, 3001)  # through the stage, to beyond 20 N.m
            th = np.zeros((u.size, n))
            th[:, j] = sign * u
            m, k = sign * s.moment(th)[:, j], s.stiffness(th)[:, j]
            assert np.all(np.diff(m) > 0) and np.all(k > 0)  # monotone
            for eps in (1e-6, 1e-8):  # no jump in moment or stiffness at the stage's start
                a, b = np.zeros((2, n)), np.zeros((2, n))
                a[:, j], b[:, j] = sign * (rom[j] - eps), sign * (rom[j] + eps)
                assert abs(s.moment(b)[0, j] - s.moment(a)[0, j]) <= 2 * eps * s.stiffness(b)[0, j] * (1 + 1e-3)
                kb = s.stiffness(b)[0, j]  # the stiffness's own slope, dk/du = rate k^2, bounds its change
                rate = max(*(getattr(s, k)[j] for k in (("beta_rom_f", "beta_f") if sign > 0 else ("beta_rom_e", "beta_e"))))
                assert abs(kb - s.stiffness(a)[0, j]) <= 2 * eps * rate * kb * kb * 1.01 + 1e-9
            assert np.all(np.isfinite(s.energy(th)[:, j]))  # finite, and its derivative the moment
            h = 1e-7
            for x in u[1:-1:97]:
                up, dn = np.zeros((1, n)), np.zeros((1, n))
                up[0, j], dn[0, j] = sign * x + h, sign * x - h
                fd = (s.energy(up)[0, j] - s.energy(dn)[0, j]) / (2 * h)  # dE/dtheta = M(theta)
                mid = np.zeros((1, n))
                mid[0, j] = sign * x
                assert fd == pytest.approx(s.moment(mid)[0, j], rel=1e-5, abs=1e-7)


@pytest.mark.parametrize("name", SPRINGS)
def test_the_chain_loaded_to_20_Nm_at_the_oc_stays_within_its_ends_of_range(hn, cadaver, name):
    """Pure moments of +-20 N m on the head, gravity off, quasi-static (statics.equilibrium): each joint ends
    within DELTA_LIMIT of its end of range, so the head relative to T1 within the sum of the levels' ends of
    range plus 8 DELTA_LIMIT, and short of the anatomical bound."""
    s = load_springs(PARAMS_DIR / name)
    laws = replace(cadaver, springs=s)
    flex, ext = chain_moment_response(hn, laws, [M_LIMIT, -M_LIMIT])
    assert 0 < flex <= np.sum(s.rom_f) + 8 * DELTA_LIMIT + 1e-9
    assert 0 < -ext <= np.sum(s.rom_e) + 8 * DELTA_LIMIT + 1e-9
    assert np.degrees(max(flex, -ext)) < HEAD_T1_LIMIT_DEG
    per = s.rotation(np.full((1, 8), M_LIMIT))[0]
    assert np.all(per <= s.rom_f + DELTA_LIMIT + 1e-9)
    assert flex == pytest.approx(per.sum(), abs=1e-5)  # the statics agree with each law's inverse


def test_the_fitted_ends_of_range_sum_to_the_published_whole_neck_range():
    """The per-level ranges of the sourced laws (flexion + extension, summed over the chain) lie within 20 %
    of the published whole-neck ranges: Vasavada et al. 1998's skull-T1 flexion + extension (122 deg) below,
    White and Panjabi's representative per-level ranges summed (136 deg, simulation.SEGMENT_ROM_DEG) above;
    20 % is the order of the inter-subject spread of both."""
    from validation.neck import VASAVADA_FLEX_EXT_DEG
    s = load_springs(PARAMS_DIR / "springs_fitted.toml")
    total = np.degrees(np.sum(s.rom_f) + np.sum(s.rom_e))
    assert 0.8 * VASAVADA_FLEX_EXT_DEG <= total <= 1.2 * HEAD_T1_LIMIT_DEG


def test_the_identified_ends_of_range_stay_within_the_space_bounds_of_the_fitted_ones():
    """The default identification moves the extension ends of range only within its space's bounds (White and
    Panjabi's largest per-level ranges, 1.7 times the representative ones) and leaves flexion's as fitted."""
    from hn_pin import identify as idf
    fit, ident = (load_springs(PARAMS_DIR / n) for n in SPRINGS)
    p = next(p for p in idf.load_space(idf.DEFAULT_SPACES["cadaver"]).parameters if p.key == "joints.*.rom_e")
    lo, hi = p.lo, p.hi
    assert np.array_equal(ident.rom_f, fit.rom_f)
    ratio = ident.rom_e / fit.rom_e
    assert np.all(ratio >= lo * (1 - 1e-12)) and np.all(ratio <= hi * (1 + 1e-12))


def _contact_kernel(hn, law):
    f = Forces.of(replace(_plain(hn), contact=law), hn, contact=True)
    return f, *f.kernel_data


def _plain(hn):
    from hn_pin.passive import load_passive
    return load_passive(PARAMS_DIR / "cadaver_segment.toml")


def test_the_contact_force_is_zero_apart_and_acts_along_its_normal(hn):
    """At the neutral posture the chin is 6 cm clear of the chest: no force. Flexed into the chest, the force is
    the Hunt-Crossley law of the penetration and its rate, along the normal from the chest segment to the chin
    centre, and its generalised forces are J_C^T F n (against finite differences of the contact energy)."""
    law = default_contact()
    f, xf, xi = _contact_kernel(hn, law)
    zero = np.zeros((1, 8))
    assert not f.contact_states(zero, zero)[0, :8].any() and not f.contact_segments(zero, zero).any()
    q = np.radians([14, 13, 11, 12, 9, 7, 8, 6.0])  # the head 80 deg forward: the chin on the manubrium
    v = np.radians([50, 40, 30, 30, 20, 20, 20, 10.0])
    seg = f.contact_segments(q[None], v[None])[0]
    F, delta, rate, nx, nz = seg[0, :5]  # the chest's element
    assert delta > 0 and F > 0
    assert F == pytest.approx(float(law.force(delta, rate)), rel=1e-12)
    assert F == pytest.approx(law.stiffness * delta ** law.exponent * (1 + law.damping * rate), rel=1e-12) \
        if delta <= law.tissue_thickness else F > law.stiffness * delta ** law.exponent * (1 + law.damping * rate)
    _check_generalised_forces(f, q)
    assert abs(np.hypot(nx, nz) - 1.0) < 1e-12
    # each element's force is along its own normal, no tangential part: the chin's force is the sum of F n
    C, _ = f.contact_wrench(q[None], np.zeros((1, 8)))
    still = f.contact_segments(q[None], np.zeros((1, 8)))[0]
    np.testing.assert_allclose(C[0], still[0, 0] * still[0, 3:5] + still[1, 0] * still[1, 3:5], rtol=1e-12)


def _check_generalised_forces(f, q):
    """The generalised forces of the contact alone at q, at rest (no damping): minus the gradient of its energy
    (central differences)."""
    tau = f.torques(np.zeros(1), q[None], np.zeros((1, 8)))[0] - np.asarray(f.joints.torque(0.0, q, np.zeros(8))[0])
    h = 1e-7
    grad = np.array([(f.contact_energy((q + h * e)[None])[0] - f.contact_energy((q - h * e)[None])[0]) / (2 * h)
                     for e in np.eye(8)])
    assert np.max(np.abs(tau)) > 1.0  # the contact really pushes
    np.testing.assert_allclose(tau, -grad, rtol=1e-5, atol=1e-9)


def test_a_chin_above_the_jugular_notch_meets_the_front_of_the_neck(hn):
    """The chest line alone ends at the jugular notch (sternum_top): a chin above the notch, the lower neck
    flexed, met nothing there and could slip over that end into the neck (the cadaver set with firmer lower
    levels did so on the NBDL pulse, to 101 deg head-T1). The front of the neck's root (sternum_top up to
    neck_front) meets it and pushes it forward; where the chin sits in the notch both elements push, their
    forces add, and the generalised forces are still minus the gradient of the contact's energy."""
    law = default_contact()
    f, _, _ = _contact_kernel(hn, law)
    above = np.radians([6, 6, 6, 6, 6, 6, 0, 10.0])  # the lower neck flexed: the chin just above the notch
    seg = f.contact_segments(above[None], np.zeros((1, 8)))[0]
    st = f.contact_states(above[None], np.zeros((1, 8)))[0]
    top = hn.model.frames[hn.frames["sternum_top"]].placement.translation
    assert st[9] > top[2]  # the chin's centre is above the notch
    assert seg[0, 0] == 0.0 and seg[1, 0] > 0  # the neck front's element: the chest line alone gives nothing
    assert seg[1, 3] > 0.9  # forward, away from the neck
    assert st[0] == pytest.approx(seg[1, 0], rel=1e-12) and st[6] == seg[1, 0] and st[2] == seg[1, 1]
    _check_generalised_forces(f, above)
    notch = np.radians([16, 15, 12, 14, 10, 5, 14, 1.0])  # the chin pressed into the notch: both elements
    seg = f.contact_segments(notch[None], np.zeros((1, 8)))[0]
    assert seg[0, 0] > 0 and seg[1, 0] > 0
    st = f.contact_states(notch[None], np.zeros((1, 8)))[0]
    total = seg[0, 0] * seg[0, 3:5] + seg[1, 0] * seg[1, 3:5]
    np.testing.assert_allclose(st[0] * st[3:5], total, rtol=1e-12)
    _check_generalised_forces(f, notch)


def test_energy_is_conserved_with_the_contact_on_and_damping_off(hn):
    """T1 still, no damping (joints and contact), gravity and tone on, the head thrown forward onto the chest:
    kinetic + gravitational + springs' + contact's + tone potential stays constant while the contact stores
    and returns energy, to the integrator's error, which falls at its order as the step halves (the joints'
    stiff ends of range, where the chin meets the chest, set its size)."""
    law = replace(default_contact(), damping=0.0)
    laws = replace(_plain(hn), contact=law).without_damping()
    f = Forces.of(laws, hn, contact=True)
    q0 = hn.reference_posture(0.0)
    chain = Chain(hn, f, BaseMotion.still(0.0, 0.25), muscle_tone(hn, f, q0))
    drift = []
    for dt in (1e-5, 5e-6):
        traj = simulate(chain, np.zeros(8), np.full(8, 1.2), 0.25, dt=dt, output_dt=5e-4)
        parts = [chain.energy(t, q, v) for t, q, v in zip(traj.t, traj.q, traj.v)]
        E = np.array([sum(p.values()) for p in parts])
        assert max(p["contact"] for p in parts) > 0.02 * parts[0]["kinetic"]  # the chin really hit the chest
        drift.append(np.max(np.abs(E - E[0])) / parts[0]["kinetic"])
    assert drift[0] / drift[1] > 5  # third order in the step: 8 at the limit
    assert drift[1] < 5e-3, drift


def test_the_bone_stage_is_c1_and_its_energy_the_force_integral():
    """The body's law (contact.toml) has a bone stage: beyond tissue_thickness its force rises by
    k_b <delta - s>^p. The force is continuous with a continuous slope through s (p > 1), the elastic energy's
    derivative is the force (no damping), and the kernel's dF/ddelta is the force's slope."""
    law = replace(default_contact(), damping=0.0)
    s, kb, p = law.tissue_thickness, law.bone_stiffness, law.exponent
    assert kb > 0 and 0 < s < law.chin_radius and p > 1
    for eps in (1e-6, 1e-8):
        lo, hi = law.force(s - eps, 0.0), law.force(s + eps, 0.0)
        slope = p * law.stiffness * s ** (p - 1)
        assert abs(hi - lo) <= 2 * eps * slope * (1 + 1e-3) + kb * eps ** p * 1.01  # no jump
    d = np.linspace(1e-4, law.chin_radius, 401)
    h = 1e-8
    np.testing.assert_allclose((law.energy(d + h) - law.energy(d - h)) / (2 * h), law.force(d, 0.0), rtol=1e-5)
    beyond = d[d > s + 1e-4]
    assert np.all(law.force(beyond, 0.0) > law.stiffness * beyond ** p)  # the stage adds force
    # where the chin's centre would reach the chest line the force exceeds any the head brings in the shipped
    # cases' pulses (some kN): the centre stays short of the line
    assert law.force(law.chin_radius, 0.0) > 5e3


def test_a_table_without_the_bone_stage_keeps_the_plain_law_and_half_of_it_is_refused(tmp_path):
    from hn_pin.contact import load_contact
    from hn_pin.params import ParamError
    q = {k: {"value": v, "unit": u, "source": "test"} for k, v, u in
         (("chin_radius", 0.022, "m"), ("stiffness", 2e5, "N/m^1.5"), ("exponent", 1.5, "1"), ("damping", 0.5, "s/m"))}
    plain = load_contact({"model": "hunt_crossley", **q}, tmp_path / "c.toml")
    assert plain.bone_stiffness == 0.0
    assert plain.force(0.02, 0.0) == pytest.approx(2e5 * 0.02 ** 1.5, rel=1e-12)
    with pytest.raises(ParamError, match="both tissue_thickness"):
        load_contact({"model": "hunt_crossley", **q, "tissue_thickness": {"value": 0.01, "unit": "m", "source": "t"}},
                     tmp_path / "c.toml")
    bad = {"tissue_thickness": {"value": 0.0, "unit": "m", "source": "t"},
           "bone_stiffness": {"value": 1e7, "unit": "N/m^1.5", "source": "t"}}
    with pytest.raises(ParamError, match="tissue_thickness"):
        load_contact({"model": "hunt_crossley", **q, **bad}, tmp_path / "c.toml")
    with pytest.raises(Exception, match="bone_stiffness"):
        Contact(0.02, 1e5, bone_stiffness=-1.0)


def test_the_contact_default_follows_the_case_subjects(tmp_path, data_dir):
    """[case] chin_chest_contact's default: off for the isolated head-neck complexes of Stemper's case, on for
    whole-body subjects (a PMHS case whose subjects say so, the NBDL volunteers), by subject without a
    subjects text; an explicit key wins."""
    import shutil

    from hn_pin import runner
    from hn_pin.cases import contact_by_default, load_case

    def contact(folder, kind="cadaver"):
        return runner.build(load_case(folder), kind, any_direction=True).contact
    assert contact(data_dir / "stemper-2004-rear-2.6") is False
    assert contact(data_dir / "nbdl-15g-frontal", "frontal") is True
    assert contact_by_default("pmhs", "8 whole-body PMHS, seated and belted on a sled") is True
    assert contact_by_default("pmhs", "isolated head\u2013neck complexes") is False
    assert contact_by_default("pmhs", None) is False and contact_by_default("volunteer", "") is True
    assert contact_by_default("pmhs", ["5 PMHS", "isolated head-neck complexes"]) is False
    assert contact_by_default("pmhs", ["5 whole-body PMHS"]) is True
    folder = tmp_path / "pmhs"
    shutil.copytree(data_dir / "stemper-2004-rear-2.6", folder)
    toml = (folder / "case.toml").read_text()
    whole = toml.replace('subjects = "10 post-mortem human subjects (5 M, 5 F), isolated head-neck complexes potted at '
                         'T1 on a mini-sled"', 'subjects = "10 whole-body post-mortem human subjects"')
    assert whole != toml
    (folder / "case.toml").write_text(whole)
    assert contact(folder) is True
    (folder / "case.toml").write_text(whole.replace("[case]\n", "[case]\nchin_chest_contact = false\n", 1))
    assert contact(folder) is False


@pytest.mark.usefixtures("hn")
def test_a_contact_law_refuses_non_physical_values():
    with pytest.raises(Exception, match="stiffness"):
        Contact(0.02, -1.0)
    with pytest.raises(Exception, match="exponent"):
        Contact(0.02, 1e5, exponent=0.5)


@pytest.mark.parametrize("contact", [False, True])
def test_the_nbdl_pulse_without_muscles_stays_within_the_anatomical_range(hn, data_dir, contact):
    """Issue 18: the NBDL 15 g pulse through the cadaver (PMHS, passive) defaults took the head 165 deg
    relative to T1; with the ends of range it stays within the anatomical bounds, every joint and the head,
    and no run warning says anatomically impossible: an isolated neck (contact off) and a whole body, whose
    chin meets the chest (the NBDL sled's subjects are whole bodies, so the contact is on by default)."""
    from hn_pin import runner
    from hn_pin.cases import load_case
    from hn_pin.channels import C
    setup = runner.build(load_case(data_dir / "nbdl-15g-frontal"), "cadaver", any_direction=True)
    assert setup.contact is True
    setup = replace(setup, contact=contact)
    run = runner.simulate(setup, hn)
    peak = np.degrees(np.max(run.channels[C["head_t1_angle"]]))
    assert peak < HEAD_T1_LIMIT_DEG
    assert not [w for w in run.warnings if "anatomically impossible" in w], run.warnings
    from hn_pin.names import JOINT_LEVEL
    for j, name in enumerate(run.channels and setup.passive.springs.joint_names):
        assert np.degrees(np.max(np.abs(run.traj.q[:, j]))) < ANATOMICAL_LIMITS_DEG[JOINT_LEVEL[name]]
    if contact:  # the bone stage holds the chin short of the chest line, the head well within its range
        law = default_contact()
        f = np.max(run.channels[C["contact_force"]])
        assert f > law.force(law.tissue_thickness, 0.0)   # the soft tissue bottomed out
        assert f < law.force(law.chin_radius, 0.0)        # the chin's centre never reached the chest line
        assert peak < 100.0


@pytest.mark.parametrize("case, kind", [("nbdl-15g-frontal", "frontal"), ("stemper-2004-rear-2.6", "cadaver")])
def test_no_shipped_case_ends_with_an_anatomical_bound_warning(hn, data_dir, case, kind):
    from hn_pin import runner
    from hn_pin.cases import load_case
    setup = runner.build(load_case(data_dir / case), kind)
    run = runner.simulate(setup, hn)
    assert not [w for w in run.warnings if "anatomically impossible" in w], run.warnings


def test_the_embedded_frontal_pulse_lets_the_chin_touch_the_chest(hn):
    """The volunteer kind's default (whole body): the contact is on, and the embedded 15 g pulse brings the
    chin onto the chest; its force is a channel."""
    from hn_pin import runner
    from hn_pin.channels import C
    setup = runner.build(None, "frontal")
    assert setup.contact
    run = runner.simulate(setup, hn)
    assert np.max(run.channels[C["contact_force"]]) > 10.0
    t = pulses.grid(0.05)
    assert t[0] == 0.0


def test_a_model_without_the_neck_front_landmark_cannot_have_the_contact(tmp_path):
    """The contact's surface is all four landmarks: a model whose table lacks one (a user's older
    urdf/hn50m.toml) gets one error naming the file and the missing frame, not a contact with half a surface."""
    from hn_pin import urdfgen
    from hn_pin.forces import ForceError
    from hn_pin.model import load_model
    table = urdfgen.read_table()
    del table["landmarks"]["neck_front"]
    urdf = tmp_path / "old.urdf"
    urdf.write_text(urdfgen.build(table))
    old = load_model(urdf)
    with pytest.raises(ForceError, match=r"old\.urdf: the head-chest contact needs the frames .*missing: neck_front"):
        Forces.of(_plain(old), old, contact=True)
    Forces.of(_plain(old), old, contact=False)  # the rest of the model works
