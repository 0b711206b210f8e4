"""The fixed-step integrator: order, agreement with SciPy's stiff solver, energy, stability, errors."""
import numpy as np
import pytest

from hn_pin.dynamics import Chain
from hn_pin.integrate import MAX_LOCAL_ERROR, IntegrationError, reference_solution, simulate
from hn_pin.motion import BaseMotion, MotionError
from hn_pin.passive import Damping
from hn_pin.statics import muscle_tone

from conftest import frontal_pulse

T = np.linspace(0.0, 0.3, 601)


def frontal_chain(hn, passive, tone=True):
    base = BaseMotion.from_accelerations(T, frontal_pulse(T), 0 * T, 0 * T)
    q0 = hn.reference_posture(0.0)
    return Chain(hn, passive, base, muscle_tone(hn, passive, q0) if tone else None)


def radau(chain, t_end, t_eval, rtol=1e-9):
    return reference_solution(chain, t_end, t_eval, rtol=rtol)


def head_acc(chain, t, q, v):
    from hn_pin.channels import C, compute
    from hn_pin.integrate import Trajectory
    return compute(chain, Trajectory(t, q, v))[C["head_ar"]]


@pytest.mark.parametrize("damping", [4.0, 10.0])
def test_agrees_with_radau_on_a_15g_frontal_pulse(hn, cadaver, damping):
    """At 0.1 ms: head pitch within 0.05 deg and head CG acceleration within 1 % of its peak."""
    chain = frontal_chain(hn, cadaver.with_damping(damping))
    traj = simulate(chain, np.zeros(8), np.zeros(8), 0.3, dt=1e-4)
    q_ref, v_ref = radau(chain, 0.3, traj.t)
    pitch_err = np.degrees(np.max(np.abs(traj.q.sum(1) - q_ref.sum(1))))
    assert pitch_err < 0.05, pitch_err
    assert np.degrees(np.ptp(traj.q.sum(1))) > 20  # the pulse really throws the head
    a_model, a_ref = head_acc(chain, traj.t, traj.q, traj.v), head_acc(chain, traj.t, q_ref, v_ref)
    assert np.max(np.abs(a_model - a_ref)) < 0.01 * np.max(np.abs(a_ref))


def test_agrees_with_radau_with_the_calibrated_volunteer_set(hn):
    """The volunteer set (damping up to 64 N m s/rad, reflex muscle stiffness) at 0.1 ms against Radau."""
    from hn_pin.passive import DEFAULT_VOLUNTEER, load_passive
    chain = frontal_chain(hn, load_passive(DEFAULT_VOLUNTEER))
    traj = simulate(chain, np.zeros(8), np.zeros(8), 0.3, dt=1e-4, output_dt=1e-3)
    q_ref, _ = radau(chain, 0.3, traj.t)
    assert np.degrees(np.max(np.abs(traj.q.sum(1) - q_ref.sum(1)))) < 0.05


@pytest.fixture(scope="module")
def order_reference(hn, cadaver):
    """The convergence test's chain and its Radau answer (0-0.2 s, every 2 ms): the costly part, the same for
    every Jacobian refresh, so made once. rtol 1e-10: against a reference at 1e-11 the three step sizes'
    errors (1.1e-4, 3.0e-5, 8.2e-6 rad) and their orders agree to 2e-6 (at 1e-9: 3e-5), while the
    reference takes two thirds of the time."""
    chain = frontal_chain(hn, cadaver)
    return chain, radau(chain, 0.2, np.linspace(0, 0.2, 101), rtol=1e-10)[0]


@pytest.mark.parametrize("jacobian_every", [1, 4])
def test_error_falls_at_second_order_as_the_step_halves(order_reference, jacobian_every):
    """ROS2 is second order, also with a Jacobian refreshed only every few steps (a W-method). The pulse
    takes the joints into their end-of-range stage (stiffer, its stiffness only C0 in the angle), where the
    error reaches its asymptotic order at steps of 0.2 ms and below."""
    chain, q_ref = order_reference
    steps = [2e-4, 1e-4, 5e-5]
    errors = []
    for dt in steps:
        traj = simulate(chain, np.zeros(8), np.zeros(8), 0.2, dt=dt, output_dt=2e-3, jacobian_every=jacobian_every)
        errors.append(np.max(np.abs(traj.q - q_ref)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 1.7) & (orders < 2.4)), (errors, orders)


def test_stable_with_the_stiffest_joint_and_high_damping(hn, cadaver):
    """Damping 10 N m s/rad and every joint given the stiffest fitted law: 0.1 ms still stable, and
    within Radau's answer; explicit RK4 at the same step diverges on the seed's own damping."""
    springs = cadaver.springs
    k0 = springs.stiffness(np.full(8, 0.2))
    stiff = int(np.argmax(k0))
    from dataclasses import replace
    pick = [stiff] * 8
    one_law = replace(springs, laws=(springs.laws[stiff],) * 8, **{
        k: getattr(springs, k)[pick] for k in ("af", "bf", "theta_f", "ae", "be", "theta_e", "rms_error")})
    stiffest = replace(cadaver, springs=one_law).with_damping(10.0)
    chain = frontal_chain(hn, stiffest)
    traj = simulate(chain, np.zeros(8), np.zeros(8), 0.3, dt=1e-4, output_dt=1e-3)
    q_ref, _ = radau(chain, 0.3, traj.t)
    assert np.degrees(np.max(np.abs(traj.q.sum(1) - q_ref.sum(1)))) < 0.05

    seed = frontal_chain(hn, cadaver.with_damping(4.0))
    y, h = np.zeros(16), 1e-4

    def f(t, y):
        return np.concatenate([y[8:], seed.accel(t, y[:8], y[8:])])

    with np.errstate(all="ignore"):
        for i in range(300):
            t = i * h
            k1 = f(t, y); k2 = f(t + h / 2, y + h / 2 * k1); k3 = f(t + h / 2, y + h / 2 * k2); k4 = f(t + h, y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if not np.all(np.isfinite(y)) or np.max(np.abs(y[:8])) > np.pi:
                break
    assert not (np.all(np.isfinite(y)) and np.max(np.abs(y[:8])) < np.pi), "RK4 was expected to diverge"


def test_energy_is_conserved_without_damping(hn, cadaver):
    """T1 still, damping off, springs, gravity and muscle tone on: kinetic + gravitational + elastic +
    tone potential stays constant over 0.3 s while energy of order 0.1 J sloshes between its forms. The
    start throws the joints into their end-of-range stages, whose stiff modes ROS2 damps at the rate of its
    local error (the drift falls as dt^3: 4.3e-3 J at 20 us, 5.5e-4 J at 10 us, 7e-5 J at 5 us)."""
    passive = cadaver.without_damping()
    base = BaseMotion.still(0.3, 0.3)
    q0 = hn.reference_posture(0.3)
    chain = Chain(hn, passive, base, muscle_tone(hn, passive, q0))
    v0 = np.array([2.0, -1.0, 1.5, 0.5, -2.0, 1.0, 3.0, -3.0])
    traj = simulate(chain, np.zeros(8), v0, 0.3, dt=1e-5, output_dt=1e-3)
    E = np.array([sum(chain.energy(t, q, v).values()) for t, q, v in zip(traj.t, traj.q, traj.v)])
    kin = np.array([chain.energy(t, q, v)["kinetic"] for t, q, v in zip(traj.t, traj.q, traj.v)])
    assert np.ptp(kin) > 0.5 * kin[0]  # energy really moves between kinetic and potential
    assert np.max(np.abs(E - E[0])) < 2e-3 * kin[0], (np.max(np.abs(E - E[0])), kin[0])


def test_damping_dissipates_energy(hn, cadaver):
    base = BaseMotion.still(0.0, 0.2)
    chain = Chain(hn, cadaver, base, muscle_tone(hn, cadaver, hn.reference_posture(0.0)))
    traj = simulate(chain, np.zeros(8), np.full(8, 2.0), 0.2, dt=1e-4, output_dt=1e-2)
    E = np.array([sum(chain.energy(t, q, v).values()) for t, q, v in zip(traj.t, traj.q, traj.v)])
    assert np.all(np.diff(E) < 1e-9)


def test_muscle_tone_holds_the_posture_without_tone_it_sinks(hn, cadaver):
    for deg in (0, 20, 35, 50):
        base = BaseMotion.still(np.radians(deg), 1.0)
        q0 = hn.reference_posture(np.radians(deg))
        chain = Chain(hn, cadaver, base, muscle_tone(hn, cadaver, q0))
        traj = simulate(chain, np.zeros(8), np.zeros(8), 1.0, dt=1e-4, output_dt=1e-2)
        assert np.degrees(np.max(np.abs(traj.q))) < 1e-4
    chain = Chain(hn, cadaver, BaseMotion.still(np.radians(35), 1.0))
    traj = simulate(chain, np.zeros(8), np.zeros(8), 1.0, dt=1e-4, output_dt=1e-2)
    assert np.degrees(traj.q[-1].sum()) > 5  # head sinks forward (flexion) by degrees


def test_bad_steps_and_divergence_are_reported(hn, cadaver):
    chain = frontal_chain(hn, cadaver)
    with pytest.raises(IntegrationError, match="expected 0 < dt <= 0.001 s"):
        simulate(chain, np.zeros(8), np.zeros(8), 0.3, dt=5e-3)
    with pytest.raises(IntegrationError, match="outside the T1 motion's span"):
        simulate(chain, np.zeros(8), np.zeros(8), 0.5, dt=1e-4)
    # A pulse in mm/s^2 read as m/s^2 (15 000 g): the step's error estimate exposes it.
    wild = BaseMotion.from_accelerations(T, 1e3 * frontal_pulse(T), 0 * T, 0 * T, source="wild.csv")
    with pytest.raises(IntegrationError, match=r"step too large at t = .* dt = 0.0001 s .* local error estimate"):
        simulate(Chain(hn, cadaver, wild), np.zeros(8), np.zeros(8), 0.3, dt=1e-4)
    fine = simulate(chain, np.zeros(8), np.zeros(8), 0.3, dt=1e-4, output_dt=1e-2)
    assert 0 < fine.max_local_error < 0.1 * MAX_LOCAL_ERROR  # a well-resolved run stays well inside the bound


@pytest.mark.parametrize("t, ax, message", [
    ([0.0, 0.1, 0.1, 0.2], [0, 1, 2, 3], "duplicate time 0.1 s at row 2"),
    ([0.0, 0.2, 0.1, 0.3], [0, 1, 2, 3], "decreasing time 0.1 s at row 2"),
    ([0.0, 0.1, 0.2, 0.3], [0, np.nan, 2, 3], "ax is NaN or inf at row 1"),
])
def test_bad_t1_histories_name_source_and_field(t, ax, message):
    with pytest.raises(MotionError) as err:
        BaseMotion.from_accelerations(t, ax, np.zeros(4), np.zeros(4), source="pulse.csv")
    assert "pulse.csv" in str(err.value) and message in str(err.value)


def test_a_scaled_motion_is_the_same_pulse_at_another_severity():
    """BaseMotion.scaled(s): every axis' excursion from its initial value, and its velocity and acceleration,
    times s, from the same initial state (a still T1 at its initial pitch); a scale that is not a finite
    number > 0 is one MotionError naming the motion."""
    t = np.linspace(0, 0.2, 201)
    m = BaseMotion.from_accelerations(t, 50 * np.sin(30 * t), 10 * t, 80 * np.cos(20 * t), frame="t1",
                                      x0=0.3, z0=-0.1, pitch0=0.4, vx0=1.0, omega0=-0.3, source="sled.csv")
    tt = np.linspace(0.0, 0.2, 77)
    q, v, a = m.sample(tt)
    for s in (8.0 / 15.0, 1.0, 1.5):
        qs, vs, as_ = m.scaled(s).sample(tt)
        np.testing.assert_allclose(qs - q[0], s * (q - q[0]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(vs, s * v, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(as_, s * a, rtol=1e-12, atol=1e-9)
    assert "sled.csv" in m.scaled(0.5).source and "scaled by 0.5" in m.scaled(0.5).source
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(MotionError, match="sled.csv: a motion's scale must be a finite number > 0"):
            m.scaled(bad)


def test_motion_from_accelerations_is_consistent():
    """Position, velocity and acceleration of the prescribed motion are each other's derivatives, and
    T1-frame accelerations are turned to the ground frame with the pitch."""
    t = np.linspace(0, 0.2, 201)
    m = BaseMotion.from_accelerations(t, 50 * np.sin(30 * t), 10 * t, 80 * np.cos(20 * t), frame="t1",
                                      pitch0=0.4, vx0=1.0, omega0=-0.3)
    tt = np.linspace(0.01, 0.19, 50)
    q, v, a = m.sample(tt)
    eps = 1e-6
    qp, qm = m.sample(tt + eps)[0], m.sample(tt - eps)[0]
    assert np.allclose((qp - qm) / (2 * eps), v, atol=1e-6)
    vp, vm = m.sample(tt + eps)[1], m.sample(tt - eps)[1]
    assert np.allclose((vp - vm) / (2 * eps), a, atol=1e-3)
    p = q[:, 2]
    ax_t1 = np.interp(tt, t, 50 * np.sin(30 * t))
    az_t1 = np.interp(tt, t, 10 * t)
    assert np.allclose(a[:, 0], np.cos(p) * ax_t1 + np.sin(p) * az_t1, atol=0.05)
    q0, v0, _ = m(0.0)
    assert np.allclose(q0, [0, 0, 0.4]) and np.allclose(v0, [1.0, 0, -0.3])


def test_motion_along_an_inclined_line():
    """BaseMotion.along_line: the acceleration splits along the incline, pitch stays constant."""
    t = np.linspace(0, 0.2, 201)
    a = 20 * np.sin(15 * t)
    m = BaseMotion.along_line(t, a, incline=np.radians(10), pitch=-0.2)
    q, v, acc = m.sample(t[5:-5])
    assert np.allclose(acc[:, 0], np.cos(np.radians(10)) * a[5:-5]) and np.allclose(acc[:, 1], np.sin(np.radians(10)) * a[5:-5])
    assert np.allclose(q[:, 2], -0.2) and np.allclose(v[:, 2], 0) and np.allclose(m(0.0)[0][:2], 0)
