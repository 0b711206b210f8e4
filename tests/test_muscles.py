"""The Hill muscles (hn_pin.muscles, their kernels in hn_pin.kernels): geometry against Pinocchio's frame
Jacobians and finite differences, the left-right pairs, energy with the activations held at zero, the chain
with muscles against SciPy's stiff solver, the tone holding a posture, the reflexes' delay and activation
dynamics, batch against single runs, and the parameter files' checks."""
from dataclasses import replace

import numpy as np
import pytest

from hn_pin import kernels as K
from hn_pin import musclegen as mg
from hn_pin import pulses
from hn_pin.dynamics import Chain
from hn_pin.forces import Forces
from hn_pin.integrate import reference_solution, simulate
from hn_pin.motion import BaseMotion
from hn_pin.muscledata import load_muscles
from hn_pin.params import ParamError
from hn_pin.passive import PARAMS_DIR, load_passive
from hn_pin.simulation import simulate_run
from hn_pin.statics import muscle_tone

MUSCLE_SET = PARAMS_DIR / "volunteer_muscles.toml"


@pytest.fixture(scope="module")
def muscle_set():
    return load_passive(MUSCLE_SET)


def _forces(hn, passive, mode="passive", **kw):
    f = Forces.of(passive, hn, False, mode)
    return replace(f, muscles=replace(f.muscles, **kw)) if kw else f


def test_path_lengths_and_moment_arms_are_pinocchios(hn, muscle_set):
    """dl/dq of every muscle from the kernels' planar point Jacobians equals Pinocchio's (frames added at the
    path points, computeFrameJacobian), at the neutral posture and at random ones, T1 pitched."""
    md = load_muscles()
    f = _forces(hn, muscle_set, paired=False)
    model, ids = mg.point_frames(hn, md.point_body, md.point_xyz)
    data = model.createData()
    rng = np.random.default_rng(3)
    for qn in (np.zeros(8), *rng.uniform(-0.3, 0.3, (3, 8))):
        G, _, _, _ = f.muscle_statics(qn)
        q = hn.reference_posture(0.4)
        q[hn.nb:] = qn
        length, r = mg.moment_arms(model, data, q, ids, md.point_start)
        np.testing.assert_allclose(G, -r[:, hn.nb:], rtol=0, atol=1e-12)


def test_moment_arm_is_minus_the_path_lengths_derivative(hn, muscle_set):
    """r = -dl/dq against central differences of the path length (its own evaluation: the fibre length at
    zero pennation width and tendon slack is the path length)."""
    f = _forces(hn, muscle_set)
    flat = replace(f.muscles.data, l_ts=np.zeros(f.muscles.data.n), alpha_opt=np.zeros(f.muscles.data.n))
    g = replace(f, muscles=replace(f.muscles, data=flat))
    qn = np.array([0.1, -0.05, 0.2, 0.0, -0.1, 0.15, 0.05, -0.2])
    G, _, _, L = g.muscle_statics(qn)
    h = 1e-6
    for j in range(8):
        e = np.zeros(8)
        e[j] = h
        fd = (g.muscle_statics(qn + e)[3] - g.muscle_statics(qn - e)[3]) / (2 * h)
        np.testing.assert_allclose(G[:, j], fd, rtol=1e-6, atol=1e-9)


def test_a_left_right_pair_is_one_muscle_with_twice_the_force(hn, muscle_set):
    """The sagittal model: every mirror pair of the file is kept once with count 2, and the generalised forces
    (active and passive, moving) equal those of all 72 muscles evaluated alone."""
    paired, alone = _forces(hn, muscle_set, "active"), _forces(hn, muscle_set, "active", paired=False)
    keep, count = paired.muscles.kept()
    assert len(keep) == 36 and np.all(count == 2.0)
    md = paired.muscles.data
    assert all(md.side[i] == "right" and md.side[md.mirror[i]] == "left" for i in keep)
    rng = np.random.default_rng(5)
    for _ in range(3):
        qn, vn = rng.uniform(-0.3, 0.3, 8), rng.uniform(-5, 5, 8)
        a = rng.uniform(0.01, 1, 36)
        t1 = paired.torques(np.zeros(1), qn[None], vn[None], a[None])[0]
        full = np.empty(72)
        full[keep], full[md.mirror[keep]] = a, a
        t2 = alone.torques(np.zeros(1), qn[None], vn[None], full[None])[0]
        np.testing.assert_allclose(t1, t2, rtol=1e-12, atol=1e-12)


def test_each_muscle_acts_as_its_role_says(hn, muscle_set):
    """A flexor (role +1) alone, at rest in the neutral posture, pulls the head into flexion: its
    generalised forces summed over the joints > 0; an extensor's < 0."""
    f = _forces(hn, muscle_set, "active")
    G, Fa, _, _ = f.muscle_statics(np.zeros(8))
    roles = f.muscles.roles(hn, f.muscles.kept()[0])
    moment = -(G * Fa[:, None]).sum(axis=1)  # per unit activation
    assert np.sum(roles > 0) >= 8 and np.sum(roles < 0) >= 12
    assert np.all(np.sign(moment[roles != 0]) == roles[roles != 0])


def test_energy_is_conserved_with_the_activations_held_at_zero(hn, muscle_set):
    """Passive muscles (activation 0, no fibre damping), springs, gravity, tone; joint damping off, T1 still:
    kinetic + gravitational + elastic (springs, muscles' passive fibres) + tone potential stays constant."""
    f = _forces(hn, muscle_set.without_damping(), "passive")
    nodamp = replace(f.muscles.data, defaults=replace(f.muscles.data.defaults, fiber_damping=0.0))
    f = replace(f, muscles=replace(f.muscles, data=nodamp))
    q0 = hn.reference_posture(0.3)
    f = f.at_rest(q0, tone=False)
    chain = Chain(hn, f, BaseMotion.still(0.3, 0.3), muscle_tone(hn, f, q0))
    v0 = np.array([1.5, -1.0, 1.0, 0.5, -1.5, 1.0, 2.0, -2.0])
    traj = simulate(chain, np.zeros(8), v0, 0.3, dt=1e-5, output_dt=1e-3)
    E = np.array([sum(chain.energy(t, q, v).values()) for t, q, v in zip(traj.t, traj.q, traj.v)])
    parts = [chain.energy(t, q, v) for t, q, v in zip(traj.t, traj.q, traj.v)]
    kin = np.array([p["kinetic"] for p in parts])
    assert np.ptp([p["muscle"] for p in parts]) > 1e-3 * kin[0]  # the muscles' fibres really store energy
    assert np.max(np.abs(E - E[0])) < 2e-3 * kin[0], (np.max(np.abs(E - E[0])), kin[0])


def test_the_chain_with_muscles_agrees_with_radau(hn, muscle_set):
    """Constant activations (the tone's, no reflex gains) on an 8 g frontal pulse: ROS2 at 0.1 ms against
    SciPy's Radau on the same equations (the reference evaluates the forces through Chain)."""
    quiet = replace(muscle_set, muscles=replace(muscle_set.muscles, k_angle=0.0, k_rate=0.0, k_length=0.0,
                                                k_velocity=0.0))
    t = pulses.grid(0.25)
    base = BaseMotion.along_line(t, pulses.half_sine(t, 0.02, -80.0, -5.0))
    q0 = hn.reference_posture(0.0)
    f = Forces.of(quiet, hn, False, "active").at_rest(q0)
    chain = Chain(hn, f, base, muscle_tone(hn, f, q0))
    traj = simulate(chain, np.zeros(8), np.zeros(8), 0.25, dt=1e-4, output_dt=1e-3)
    q_ref, _ = reference_solution(chain, 0.25, traj.t, rtol=1e-7)
    assert np.degrees(np.ptp(traj.q.sum(1))) > 20  # the head really moves
    assert np.degrees(np.max(np.abs(traj.q.sum(1) - q_ref.sum(1)))) < 0.05


def test_the_muscle_tone_holds_the_posture(hn, muscle_set):
    """The seed's criterion (5.2): at rest on an inclined T1 the chain, held by the muscles' rest
    activations (and the joint torque tone for what they leave), drifts less than 1e-4 deg in 1 s, with the
    reflexes on; most of the gravity moment is the muscles'."""
    for incline in (0.0, np.radians(35)):
        base = BaseMotion.still(incline, 1.0)
        run = simulate_run(base, muscle_set, dt=1e-3, tone=True, hn=hn, muscles="active")
        assert np.degrees(np.max(np.abs(run.traj.q - run.traj.q[0]))) < 1e-4
        f = Forces.of(muscle_set, hn, False, "active").at_rest(run.q0)
        g = muscle_tone(hn, Forces(hn, muscle_set), run.q0)  # the tone the joint torques alone would need
        assert np.linalg.norm(run.tone) < 0.3 * np.linalg.norm(g)
        assert np.all(f.muscles.rest_activation <= 1.0) and np.all(f.muscles.rest_activation >= 0.01 - 1e-12)


def test_the_reflex_acts_after_its_delay_with_first_order_activation(hn, muscle_set):
    """hn_pin.kernels.muscle_control on the kernels' data: a head-pitch step in space reaches the extensors'
    excitation exactly delay_vestibular later, and their activation then follows da/dt = (u - a) / tau(a, u)
    (OpenSim's first-order model) as SciPy integrates it."""
    from scipy.integrate import solve_ivp

    c = replace(muscle_set.muscles, delay_vestibular=0.02, delay_stretch=0.5, k_angle=1.0, k_rate=0.0,
                k_length=0.0, k_velocity=0.0, cocontraction=0.0)
    f = Forces.of(replace(muscle_set, muscles=c), hn, False, "active").at_rest(hn.reference_posture(0.0))
    dt = 1e-4
    xf, xi = f.kernel_arrays(dt)
    nm, oa, osig = int(xi[K.XI_NM]), int(xi[K.XI_OACT]), int(xi[K.XI_OSIG])
    ext = int(np.flatnonzero(f.muscles.roles(hn, f.muscles.kept()[0]) < 0)[0])
    b = int(xi[K.XI_OMUS]) + K.MP * ext
    a0 = xf[b + K.M_A0]
    xf[osig:osig + 2 + 2 * nm] = xf[int(xi[K.XI_OINIT]):int(xi[K.XI_OINIT]) + 2 + 2 * nm]
    step, n = 0.3, 800  # the head pitched 0.3 rad forward from t = 0 on
    a = []
    for i in range(n):
        xf[osig] = xf[int(xi[K.XI_OINIT])] + step
        K.muscle_control(i, 0.0, 0.0, xf, xi)
        K.muscle_advance(xf, xi)
        a.append(xf[oa + ext])
    a = np.array(a)
    d = int(round(0.02 / dt))
    assert np.all(a[:d] == a0) and a[d] > a0  # nothing before the delay, then the rise
    u = min(1.0, a0 + step)
    tau = lambda a: 0.010 * (0.5 + 1.5 * a) if u > a else 0.040 / (0.5 + 1.5 * a)  # noqa: E731
    sol = solve_ivp(lambda t, y: [(u - y[0]) / tau(y[0])], (0, (n - d) * dt), [a0], rtol=1e-10, atol=1e-12,
                    t_eval=dt * np.arange(1, n - d + 1))
    assert np.max(np.abs(a[d:] - sol.y[0])) < 2e-3  # the exponential step's error at the start's tau


@pytest.mark.parametrize("step, ceiling", [(3.0, 0.4), (0.3, 0.4), (3.0, 1.0)])
def test_the_reflex_ceiling_bounds_the_excitation_above_rest(hn, muscle_set, step, ceiling):
    """A weaker stimulus's reflex (the [muscles] severity law's ceiling A, Control.amplitude): the extensors'
    excitation is a0 + min(A, k_angle x the pitch error), so their activation settles there: at the ceiling
    for a large error, at the full reflex's excitation for one below it; A = 1 is min(1, a0 + k_angle x
    error)."""
    c = replace(muscle_set.muscles, delay_vestibular=0.0, delay_stretch=0.5, k_angle=1.0, k_rate=0.0,
                k_length=0.0, k_velocity=0.0, cocontraction=0.0, amplitude=ceiling)
    f = Forces.of(replace(muscle_set, muscles=c), hn, False, "active").at_rest(hn.reference_posture(0.0))
    xf, xi = f.kernel_arrays(1e-4)
    nm, oa, osig, oinit = int(xi[K.XI_NM]), int(xi[K.XI_OACT]), int(xi[K.XI_OSIG]), int(xi[K.XI_OINIT])
    ext = np.flatnonzero(f.muscles.roles(hn, f.muscles.kept()[0]) < 0)
    a0 = np.array([xf[int(xi[K.XI_OMUS]) + K.MP * m + K.M_A0] for m in ext])
    xf[osig:osig + 2 + 2 * nm] = xf[oinit:oinit + 2 + 2 * nm]
    for i in range(4000):   # 0.4 s: some 20 rise time constants
        xf[osig] = xf[oinit] + step
        K.muscle_control(i, 0.0, 0.0, xf, xi)
        K.muscle_advance(xf, xi)
    want = np.minimum(1.0, a0 + min(ceiling, step))
    np.testing.assert_allclose(xf[oa + ext], want, rtol=0, atol=1e-6)


def test_a_muscle_sets_severity_law_loads_with_its_units_and_gives_the_ceiling_of_its_law(tmp_path, muscle_set):
    """[muscles] reflex_full_at (m/s^2, > 0) and its optional low anchor reflex_low_stimulus (m/s^2) and
    reflex_low_ceiling (1), both or neither: PassiveJoints.for_stimulus gives the muscles the ceiling
    stimulus / reflex_full_at, within [0, 1], never below the anchor's floor (none without it), which grows in
    proportion to the anchor's ceiling at its stimulus and holds it above; no stimulus, a wrong
    unit, a missing partner or a non-physical value is refused with the file and the key."""
    import math
    import shutil

    from hn_pin.muscles import SEVERITY_KEYS

    shutil.copy(PARAMS_DIR / "springs_identified.toml", tmp_path / "springs_identified.toml")
    text = "\n".join(line for line in MUSCLE_SET.read_text().splitlines() if not line.startswith(SEVERITY_KEYS))
    bare = tmp_path / "bare.toml"
    bare.write_text(text)
    assert math.isinf(load_passive(bare).muscles.full_at) and load_passive(bare).for_stimulus(None).muscles.amplitude == 1

    def with_keys(*lines):
        p = tmp_path / "m.toml"
        p.write_text(text.replace("\n[muscles]\n", "\n[muscles]\n" + "".join(f"{x}\n" for x in lines), 1))
        return p
    full = 'reflex_full_at = { value = 200.0, unit = "m/s^2", source = "t" }'
    low_s = 'reflex_low_stimulus = { value = 20.0, unit = "m/s^2", source = "t" }'
    low_c = 'reflex_low_ceiling = { value = 0.4, unit = "1", source = "t" }'
    prop = load_passive(with_keys(full))
    assert prop.muscles.full_at == 200.0
    assert prop.for_stimulus(50.0).muscles.amplitude == 0.25 and prop.for_stimulus(400.0).muscles.amplitude == 1.0
    assert prop.for_stimulus(50.0).damping_law == prop.damping_law   # the joint damping is not the reflex's
    floor = load_passive(with_keys(full, low_s, low_c))
    # the floor rises to 0.4 at 20 m/s^2 and holds it until the proportional law passes it at 80 m/s^2
    for stimulus, want in ((0.0, 0.0), (10.0, 0.2), (20.0, 0.4), (60.0, 0.4), (80.0, 0.4), (110.0, 0.55),
                           (200.0, 1.0), (300.0, 1.0)):
        assert floor.for_stimulus(stimulus).muscles.amplitude == pytest.approx(want, rel=1e-14, abs=1e-15)
    at_zero = load_passive(with_keys(full, low_s.replace("20.0", "0.0"), low_c))
    assert at_zero.for_stimulus(0.0).muscles.amplitude == 0.4 == at_zero.for_stimulus(50.0).muscles.amplitude
    with pytest.raises(ParamError, match=r"\[muscles\] reflex_full_at = 200 m/s\^2.*none"):
        floor.for_stimulus(None)
    bad = ((("reflex_full_at = { value = 0.0, unit = \"m/s^2\", source = \"t\" }",), "reflex_full_at", "must be > 0"),
           (("reflex_full_at = { value = 15.0, unit = \"g\", source = \"t\" }",), "reflex_full_at", "unit 'g'"),
           ((full, low_s), "reflex_low_stimulus", "reflex_low_ceiling"),
           ((low_s, low_c), "reflex_low_stimulus", "reflex_full_at"),
           ((full, low_s.replace("20.0", "250.0"), low_c), "reflex_low_stimulus", "below reflex_full_at"),
           ((full, low_s, low_c.replace("0.4", "1.5")), "reflex_low_ceiling", "within [0, 1]"))
    for lines, key, words in bad:
        with pytest.raises(ParamError) as e:
            load_passive(with_keys(*lines))
        assert f"[muscles] {key}" in str(e.value) and words in str(e.value) and "m.toml" in str(e.value), str(e.value)


def test_batch_equals_single_runs_with_muscles(hn, muscle_set):
    """The batch engine runs muscle variants (active, reflexes on) in lockstep, equal to single runs."""
    from hn_pin.batch import simulate_batch
    from hn_pin.channels import C

    t = pulses.grid(0.15)
    base = BaseMotion.along_line(t, pulses.half_sine(t, 0.02, -200.0, -12.0))
    sets = [muscle_set, replace(muscle_set, muscles=replace(muscle_set.muscles, k_angle=4.0, delay_vestibular=0.04)),
            replace(muscle_set, muscles=replace(muscle_set.muscles, amplitude=0.5))]   # a weaker stimulus's reflex
    codes = [C["head_t1_angle"], C["upper_my"]]
    res = simulate_batch(base, sets, codes=codes, dt=1e-4, muscles="active", hn=hn, threads=1)
    assert all(e is None for e in res.errors)
    for k, p in enumerate(sets):
        run = simulate_run(base, p, dt=1e-4, hn=hn, muscles="active")
        for c in codes:
            np.testing.assert_allclose(res.channels[c][k], run.channels[c], rtol=0,
                                       atol=1e-9 * max(1.0, np.max(np.abs(run.channels[c]))))


def test_the_integrators_muscle_states_are_the_muscles_at_its_samples(hn, muscle_set):
    """The muscle states the integrator records at its output samples (stage 1's own evaluation) are
    hn_pin.kernels.muscles_at recomputed at the samples' (q, v, activations), as the channels computed them
    before."""
    t = pulses.grid(0.12)
    base = BaseMotion.along_line(t, pulses.half_sine(t, 0.02, -200.0, -12.0))
    run = simulate_run(base, muscle_set, dt=1e-4, output_dt=5e-4, hn=hn, muscles="active")
    st = run.traj.muscle_state
    assert st is not None and st.shape == (len(run.traj.t), len(run.traj.act[0]), 3)
    again = run.forces.muscle_states(run.traj.q, run.traj.v, run.traj.act)
    for k in range(3):  # force (N), fibre length (m), fibre velocity (m/s): the same kernel on the same input
        np.testing.assert_allclose(st[:, :, k], again[:, :, k], rtol=0,
                                   atol=1e-12 * max(1.0, np.max(np.abs(again[:, :, k]))))
    assert np.ptp(st[:, :, 0]) > 1.0  # the forces do change over the run


def test_the_batch_gives_muscle_channels_as_single_runs_do(hn, muscle_set):
    """Muscle channels (force, strain, activation) from the batch engine equal a single run's; a muscle
    channel asked of a set without muscles is one BatchError naming the channel."""
    from hn_pin.batch import BatchError, simulate_batch
    from hn_pin.channels import muscle_codes
    from hn_pin.passive import DEFAULT_VOLUNTEER

    t = pulses.grid(0.1)
    base = BaseMotion.along_line(t, pulses.half_sine(t, 0.02, -200.0, -12.0))
    run = simulate_run(base, muscle_set, dt=1e-4, output_dt=5e-4, hn=hn, muscles="active")
    codes = list(muscle_codes(run.forces.muscles.names()))[::23]
    assert {c[12:14] for c in codes} == {"FO", "ST", "00"}  # force, strain and activation channels
    res = simulate_batch(base, [muscle_set], codes=codes, dt=1e-4, output_dt=5e-4, muscles="active", hn=hn,
                         threads=1)
    assert res.errors[0] is None
    for c in codes:
        np.testing.assert_allclose(res.channels[c][0], run.channels[c], rtol=0,
                                   atol=1e-9 * max(1.0, np.max(np.abs(run.channels[c]))))
    from hn_pin.channels import C, missing_muscle_code
    assert missing_muscle_code(codes, run.forces.muscles.names()) is None and missing_muscle_code(codes, ()) == codes[0]
    assert missing_muscle_code([C["head_t1_angle"]], ()) is None  # not a muscle's code: not its business
    with pytest.raises(BatchError, match=f"channel '{codes[0]}' .* is not one of run 0's muscles .*no muscles"):
        simulate_batch(base, [load_passive(DEFAULT_VOLUNTEER)], codes=codes[:1], dt=1e-4, hn=hn, threads=1)


@pytest.mark.parametrize("edit, message", [
    (("k_angle = { value = 2.0,", "k_angle = { value = -2.0,"), r"\[muscles\] k_angle: value -2.0 must be within"),
    (('unit = "1/rad"', 'unit = "1/deg"'), r"\[muscles\] k_angle: unit '1/deg' but expected '1/rad'"),
    (("tone = \"muscles\"", "tone = \"both\""), r"\[muscles\] tone: 'both'; expected one of"),
    (("model = \"hill\"", "model = \"lumped\""), r"\[muscles\] model: unknown model 'lumped'"),
    (("cocontraction = {", "cocontraktion = {"), r"\[muscles\]: unknown key 'cocontraktion'"),
    (("[muscles]", '[muscle]\nk_tone = { value = 0.0, unit = "N.m/rad", source = "x" }\n'
                   'k_reflex = { value = 0.0, unit = "N.m/rad", source = "x" }\n\n[muscles]'),
     r"the Hill muscles are the active neck; expected no lumped \[muscle\] section"),
])
def test_a_bad_muscles_section_names_the_file_and_key(tmp_path, edit, message):
    text = (PARAMS_DIR / "volunteer_hill.toml").read_text().replace('springs = "springs_identified.toml"',
                                          f'springs = "{PARAMS_DIR / "springs_identified.toml"}"')
    assert edit[0] in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(ParamError, match=message):
        load_passive(bad)


def test_a_muscle_channel_the_run_lacks_is_refused_before_any_channel_is_computed(hn, muscle_set, monkeypatch):
    """compute() on a run with muscles, asked for a code shaped as a muscle's but of no muscle of the run: one
    ChannelError naming the code and the run's muscle channels, before the muscles' channels (the costly
    part) are evaluated."""
    import hn_pin.channels as chn
    from hn_pin.dynamics import Chain
    t = pulses.grid(0.02)
    base = BaseMotion.along_line(t, pulses.half_sine(t, 0.0, -100.0, -5.0))
    run = simulate_run(base, muscle_set, dt=1e-4, output_dt=1e-3, hn=hn, muscles="active", with_channels=False)
    chain = Chain(hn, run.forces, base, run.tone)
    first = next(iter(chn.muscle_codes(run.forces.muscles.names())))
    bad = first[:6] + "ZZZZ" + first[10:]
    assert chn.is_muscle_code(bad)

    def not_now(*_):
        raise AssertionError("the muscle channels were computed before the code was refused")
    monkeypatch.setattr(chn, "_muscle_channels", not_now)
    with pytest.raises(chn.ChannelError, match=f"channel '{bad}': the run has no such muscle .*{first}"):
        chn.compute(chain, run.traj, [chn.C["head_x"], bad])
