"""Passive joint laws of the neck: one nonlinear rotational spring and one damper per joint.

Units: rotation theta in rad (positive = flexion), angular velocity omega in rad/s, moment in N.m,
stiffness in N.m/rad, damping in N.m.s/rad, time in s (t = 0 at the start of the T1 pulse).

Spring law "exp" (branch by the sign of theta; u = |theta|, (a, b, u_max) = (af, bf, theta_f) in flexion,
(ae, be, theta_e) in extension):

    m(u) = a (exp(b u) - 1)                        for 0 <= u <= u_max
    m(u) = m(u_max) + k_end (u - u_max),  k_end = a b exp(b u_max)   beyond (C1 linear continuation)
    M(theta) = sign(theta) m(|theta|)

Spring law "exp2": the same first stage up to u_max, then a second stage that keeps stiffening (C1 at u_max,
monotone), its stiffness growing linearly with the moment at the relative rate beta (1/N.m; (beta_f, beta_e)):

    k(u) = k_end (1 + beta (m(u) - m(u_max))),  i.e.  m(u) = m(u_max) + expm1(beta k_end (u - u_max)) / beta

(beta -> 0 is the linear continuation of "exp"; for a single exponential a (exp(b u) - 1), beta = 1 / (m + a)
at u_max.) Once k has grown STIFFENING_GUARD (1e4) times, at thousands of N.m, it continues linearly (a
numerical guard, far beyond tissue failure). The laws' moment, stiffness and energy are written once, as the
compiled scalar kernels `hn_pin.kernels.branch` / `branch_e`; `branch_moment` and `branch_energy` evaluate
them on arrays, `branch_rotation` is their inverse.

M is the moment that holds the joint at theta (the quasi-static test curve); the joint applies -M to the
upper body. Law "linear" M = k theta is the same formula with a = k, b = 1/rad, u_max = 0, so one code
path serves both.

Damping "constant": c. Damping "emg" (the seed's EMG-inspired Fig. 11, as a trapezoid in time):
c_passive until t_onset, linear rise to c_active over t_rise, held for t_hold, linear return to c_passive
over t_decay. The same damping acts at every joint.

Damping "activation" (the reflex as neck-muscle physiology: a latency, then first-order activation
dynamics): the excitation u(t) is 1 from t_onset (the reflex delay after the reflex clock's start, s) for
t_hold (the excitation's duration, s), 0 otherwise; the activation a(t) follows da/dt = (u - a) / tau with
tau = tau_rise while u > a and tau_decay while u < a (the activation and deactivation time constants, s,
as in Winters and Stark's and Zajac's first-order muscle activation). For this rectangular excitation from
rest the solution is closed form, a function of time only (s = t - t_onset, T = t_hold):

    a = 0                                             s < 0
    a = 1 - exp(-s / tau_rise)                        0 <= s <= T
    a = (1 - exp(-T / tau_rise)) exp(-(s - T) / tau_decay)   s > T

and c(t) = c_passive + (c_active - c_passive) a(t): no new state, it plugs into the time-law machinery
(`level`, `TorqueTable`) like the trapezoid.

Reflex severity (optional ``reflex_full_at`` of "emg" and "activation", m/s^2): the reflex's amplitude scales
with the run's stimulus, the peak T1 acceleration of its pulse (the acceleration that clocks the reflex),
up to a full reflex at ``reflex_full_at``:

    level(t) = A profile(t),   A = min(1, peak / reflex_full_at)

(`Damping.for_stimulus`, applied by hn_pin.runner with the reflex clock), so c(t) and the muscle stiffness
k(t) rise above their passive values in proportion to the stimulus. It is a phenomenological severity law,
not a measured one: it gives the lumped neck the signature the NBDL volunteers show (peak head flexion
relative to T1 nearly the same at 8 and 15 g, issue 17), which a reflex of one amplitude at every severity
cannot give (its response grows almost linearly with the pulse; validation/NECK.md shows both). Neck-muscle
EMG does grow with the acceleration of graded impacts (Kumar S., Ferrari R., Narayan Y., Vieira E.R. 2004,
Int J Crashworthiness 9:599: 4.5 to 13.9 m/s^2; Kumar, Ferrari, Narayan 2005, J NeuroEng Rehabil 2:11: 4.0
to 13.0 m/s^2), but already to 30-60 % of the maximal voluntary EMG at about 13 m/s^2, so a real reflex
likely saturates far below NBDL's 285 m/s^2: the proportional law up to the identification case's stimulus
is hn-pin's assumption, for lower-severity runs to test. It acts in every run of a set that has the key:
those hn_pin.runner builds (the frontal and cadaver pipelines, pipelines.run, sweeps, identification) and the
seed's scenarios pipelines.rear and pipelines.rebound, which build their pulses themselves and scale each
pulse's reflex by that pulse's stimulus (`Damping.for_pulse`; the rebound's brake and rear impact each
clock their own reflex). So a rear volunteer run of a few m/s^2 keeps little reflex: A = 0.093 at the seed's
27 m/s^2 sled (26.6 m/s^2 along T1's x), where the head-T1 extension peaks at 25.3 deg, against 13.2 deg
with the full reflex; an extrapolation as uncertain as the full frontal reflex it replaces. Without the key
the reflex is full at every severity, the seed's law. A is fixed per pulse from its whole record: for crash
pulses, whose peak comes before or about the reflex's onset (NBDL: the peak at 0.087 s, the excitation from
0.098 s), a simplification of a running stimulus.

Active-muscle stiffness (optional [muscle] section; volunteer sets only): a linear rotational spring about
the initial posture theta_ref, the same at every joint, whose stiffness follows the damping's reflex
trapezoid,

    k(t) = k_tone + (k_reflex - k_tone) level(t),    tau_muscle = -k(t) (theta - theta_ref),

level(t) in [0, 1] being the damping's reflex level (`Damping.level`: for "emg" the trapezoid, 0 before
t_onset, rising over t_rise, 1 for t_hold, back to 0 over t_decay; for "activation" the activation a(t);
so c(t) = c_passive + (c_active - c_passive) level(t): stiffness and damping both scale with it).

level(t) is taken from the damping law at call time (`reflex_level`), so `Damping.delayed` moves both, and
a constant damping (e.g. `without_damping()`) leaves k = k_tone. theta_ref is the posture at t = 0: by
default the model's neutral posture (every joint angle 0: the seed's Table 1 posture, where
simulation.simulate_run's "neutral" start begins); a run that starts elsewhere sets it with
`with_reference(theta0)`. At theta = theta_ref the muscle spring gives no torque, so the muscle tone
(statics.muscle_tone) and the equilibrium are unchanged. Cadaver sets have no muscle (k = 0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field as dc_field, replace
from pathlib import Path

import numpy as np

from . import kernels as _k
from .kernels import STIFFENING_GUARD
from .names import JOINT_LEVEL, NECK_JOINTS
from .contact import load_contact, load_contact_file
from .muscles import load_control
from .params import ParamError, check_keys, field, load_toml, quantity
from .translation import load_translation

PARAMS_DIR = Path(__file__).resolve().parent / "params"
#: Cadaver (PMHS) set: fitted springs, constant damping 4 N.m.s/rad.
DEFAULT_CADAVER = PARAMS_DIR / "cadaver.toml"
#: Volunteer set: fitted springs, EMG-inspired time-varying damping.
DEFAULT_VOLUNTEER = PARAMS_DIR / "volunteer.toml"

LAWS = ("exp", "exp2", "linear")
DAMPING_MODELS = ("constant", "emg", "activation")
#: Damping models whose c(t) follows a reflex level (and so can drive a muscle stiffness k_reflex != k_tone).
REFLEX_MODELS = ("emg", "activation")


# ---------------------------------------------------------------- one branch, u = |theta| >= 0 (vectorized)
# The law itself is hn_pin.kernels.branch / branch_e (compiled, scalar): the one source of the formula.
_XG = float(np.log(STIFFENING_GUARD))


def _flat_args(*xs):
    """Broadcast float arguments to one shape; return the shape and each as a flat contiguous array."""
    arrs = np.broadcast_arrays(*(np.asarray(x, float) for x in xs))
    return arrs[0].shape, [np.ascontiguousarray(x).ravel() for x in arrs]


def branch_moment(u, a, b, u_max, beta=0.0, rom=np.inf, beta_rom=0.0):
    """Moment m(u) (N.m) and stiffness dm/du (N.m/rad) of one branch at rotation magnitude u >= 0 (rad):
    a (exp(b u) - 1) up to u_max, then the second stage (beta = 0: linear), beyond rom (rad, > u_max; inf:
    none) the end-of-range stage at the rate beta_rom (see the module docstring). Arguments broadcast;
    evaluated by `hn_pin.kernels.branch`."""
    shape, flat = _flat_args(u, a, b, u_max, beta, rom, beta_rom)
    m, k = np.empty(flat[0].size), np.empty(flat[0].size)
    _k.branch_arrays(*flat, m, k)
    return m.reshape(shape)[()], k.reshape(shape)[()]


def branch_energy(u, a, b, u_max, beta=0.0, rom=np.inf, beta_rom=0.0):
    """Elastic energy int_0^u m(s) ds (J) of one branch, closed form (`hn_pin.kernels.branch_e`)."""
    shape, flat = _flat_args(u, a, b, u_max, beta, rom, beta_rom)
    e = np.empty(flat[0].size)
    _k.energy_arrays(*flat, e)
    return e.reshape(shape)[()]


def _tail_rotation(dm, k0, beta):
    """Inverse of kernels._tail's moment: the rotation (rad) past a stage's start at which it carries the
    moment increment dm >= 0 (N.m), from stiffness k0 (N.m/rad) at the rate beta (1/N.m; <= 0 linear)."""
    dm, k0, beta = np.broadcast_arrays(*(np.asarray(x, float) for x in (dm, k0, beta)))
    lin = beta <= 0
    bs = np.where(lin, 1.0, beta)
    b2 = bs * k0
    mg = np.expm1(_XG) / bs
    return np.where(lin, dm / k0, np.where(dm <= mg, np.log1p(bs * np.minimum(dm, mg)) / b2,
                                           _XG / b2 + (dm - mg) / (k0 * STIFFENING_GUARD)))


def branch_rotation(m, a, b, u_max, beta=0.0, rom=np.inf, beta_rom=0.0):
    """Inverse of branch_moment: rotation magnitude u (rad) at which the branch carries moment m >= 0 (N.m)."""
    m = np.asarray(m, float)
    m_end = a * np.expm1(b * u_max)
    k_end = a * b * np.exp(b * u_max)
    inside = np.log1p(np.minimum(m, m_end) / a) / b
    rom = np.asarray(rom, float)
    finite = np.isfinite(rom)
    m_r, k_r = branch_moment(np.where(finite, rom, u_max), a, b, u_max, beta)  # the end-of-range stage's start
    m_r = np.where(finite, m_r, np.inf)
    second = u_max + _tail_rotation(np.clip(m - m_end, 0.0, None), k_end, beta)
    third = np.where(finite, rom, 0.0) + _tail_rotation(np.maximum(m - np.where(finite, m_r, 0.0), 0.0), k_r,
                                                          np.maximum(beta_rom, beta))
    return np.where(m <= m_end, inside, np.where(m <= m_r, second, third))


# ---------------------------------------------------------------- the 8 springs
@dataclass(frozen=True, eq=False)
class SpringLaws:
    """Spring laws of all joints; every array has one entry per joint (order `joint_names`).

    af, ae: N.m; bf, be: 1/rad; theta_f, theta_e: rad (end of the first stage, >= 0);
    rms_error: rad, the fit's RMS rotation error (nan when not fitted);
    beta_f, beta_e: 1/N.m, the second stage's relative stiffening (0: linear beyond theta_f / theta_e, the
    "exp" and "linear" laws; > 0 for "exp2"); default 0;
    tested_f, tested_e: rad, the largest rotation at which the law rests on its own level's data (default
    theta_f, theta_e);
    rom_f, rom_e: rad, the end of range, where the end-of-range stage starts (inf: none, the default);
    beta_rom_f, beta_rom_e: 1/N.m, that stage's relative stiffening (default 0).
    Methods accept theta of shape (..., n_joints).
    """
    joint_names: tuple
    laws: tuple
    af: np.ndarray
    bf: np.ndarray
    theta_f: np.ndarray
    ae: np.ndarray
    be: np.ndarray
    theta_e: np.ndarray
    rms_error: np.ndarray = None
    beta_f: np.ndarray = None
    beta_e: np.ndarray = None
    tested_f: np.ndarray = None
    tested_e: np.ndarray = None
    rom_f: np.ndarray = None
    rom_e: np.ndarray = None
    beta_rom_f: np.ndarray = None
    beta_rom_e: np.ndarray = None

    def __post_init__(self):
        n = len(self.joint_names)
        for name, default in (("beta_f", np.zeros(n)), ("beta_e", np.zeros(n)),
                              ("tested_f", self.theta_f), ("tested_e", self.theta_e),
                              ("rom_f", np.full(n, np.inf)), ("rom_e", np.full(n, np.inf)),
                              ("beta_rom_f", np.zeros(n)), ("beta_rom_e", np.zeros(n))):
            v = getattr(self, name)
            object.__setattr__(self, name, np.array(default if v is None else v, float))

    @classmethod
    def linear(cls, k, joint_names=NECK_JOINTS) -> "SpringLaws":
        """M = k theta at every joint; k (N.m/rad) scalar or one per joint."""
        n = len(joint_names)
        k = np.broadcast_to(np.asarray(k, float), (n,)).copy()
        one, zero = np.ones(n), np.zeros(n)
        return cls(tuple(joint_names), ("linear",) * n, k, one, zero, k.copy(), one.copy(), zero.copy(),
                   np.full(n, np.nan))

    #: The coefficients of one branch, in the order of hn_pin.kernels' tables (NCOEF), flexion and extension.
    FLEXION = ("af", "bf", "theta_f", "beta_f", "rom_f", "beta_rom_f")
    EXTENSION = ("ae", "be", "theta_e", "beta_e", "rom_e", "beta_rom_e")

    def _branches(self, sign_source):
        """(sign, then the branch coefficients a, b, u_max, beta, rom, beta_rom) picked by the sign of
        sign_source (flexion for >= 0)."""
        flex = np.asarray(sign_source) >= 0
        return (np.where(flex, 1.0, -1.0),) + tuple(np.where(flex, getattr(self, f), getattr(self, e))
                                                     for f, e in zip(self.FLEXION, self.EXTENSION))

    def moment(self, theta) -> np.ndarray:
        """M(theta) (N.m): the moment holding each joint at rotation theta (rad)."""
        s, *c = self._branches(theta)
        return s * branch_moment(np.abs(theta), *c)[0]

    def stiffness(self, theta) -> np.ndarray:
        """dM/dtheta (N.m/rad) at theta (rad)."""
        _, *c = self._branches(theta)
        return branch_moment(np.abs(theta), *c)[1]

    def energy(self, theta) -> np.ndarray:
        """Elastic energy int_0^theta M dtheta (J) of each joint."""
        _, *c = self._branches(theta)
        return branch_energy(np.abs(theta), *c)

    def rotation(self, moment) -> np.ndarray:
        """Inverse law: quasi-static rotation (rad) of each joint under `moment` (N.m)."""
        moment = np.asarray(moment, float)
        s, *c = self._branches(moment)
        return s * branch_rotation(np.abs(moment), *c)


# ---------------------------------------------------------------- damping
@dataclass(frozen=True)
class Damping:
    """Joint damping c(t) (N.m.s/rad), the same at every joint. Times in s from the start of the pulse.

    model "constant": c_passive. "emg": the trapezoid (t_onset, t_rise, t_hold, t_decay). "activation":
    reflex delay t_onset, excitation duration t_hold, activation time constants tau_rise, tau_decay (s;
    t_rise, t_decay unused, 0). full_at, amplitude: the reflex's severity scaling (module docstring)."""
    model: str = "constant"
    c_passive: float = 0.0
    c_active: float = 0.0
    t_onset: float = 0.0
    t_rise: float = 0.0
    t_hold: float = 0.0
    t_decay: float = 0.0
    tau_rise: float = 0.0
    tau_decay: float = 0.0
    #: the stimulus (m/s^2: the peak T1 acceleration of the run's pulse) at which the reflex is full
    #: (level 1 at the profile's peak); inf: the reflex is full at any severity (the seed's law)
    full_at: float = math.inf
    #: the reflex's amplitude for the run's stimulus (`for_stimulus`): level(t) = amplitude x the profile
    amplitude: float = 1.0

    @classmethod
    def activation(cls, c_passive: float, c_active: float, t_delay: float, t_excitation: float,
                   tau_rise: float, tau_decay: float, full_at: float = math.inf) -> "Damping":
        """The "activation" model: reflex delay t_delay (s, from the reflex clock's start), excitation held
        for t_excitation (s), first-order activation with time constants tau_rise, tau_decay (s, > 0);
        c_passive, c_active in N.m.s/rad; full_at (m/s^2) the reflex's severity scaling (`for_stimulus`)."""
        if not (tau_rise > 0 and tau_decay > 0):
            raise ParamError(f"activation time constants must be > 0 s, got tau_rise={tau_rise!r}, "
                             f"tau_decay={tau_decay!r}")
        return cls("activation", float(c_passive), float(c_active), t_onset=float(t_delay),
                   t_hold=float(t_excitation), tau_rise=float(tau_rise), tau_decay=float(tau_decay),
                   full_at=float(full_at))

    @classmethod
    def constant(cls, c: float) -> "Damping":
        return cls("constant", float(c), float(c))

    def delayed(self, dt: float) -> "Damping":
        """The same profile shifted dt (s) later, for cases whose time zero precedes the pulse onset."""
        return replace(self, t_onset=self.t_onset + dt)

    def for_stimulus(self, peak: float | None) -> "Damping":
        """The law for a run whose stimulus (the peak T1 acceleration of its pulse, m/s^2) is `peak`: with a
        finite `full_at`, the reflex's amplitude min(1, peak / full_at) (`reflex_amplitude`: the excitation,
        hence the reflex damping and stiffness above their passive values, in proportion to the stimulus, up
        to the full reflex); else the law itself. `peak` None (no T1 acceleration in the run) with a finite
        `full_at` is a ParamError."""
        if not math.isfinite(self.full_at) or self.model == "constant":
            return self
        return replace(self, amplitude=reflex_amplitude(self.full_at, peak, "damping"))

    def for_pulse(self, start: float, stimulus: float | None) -> "Damping":
        """The law for one pulse of a run: its profile clocked from `start` (s, `delayed`) and its reflex
        scaled by the pulse's stimulus (m/s^2, `reflex_stimulus` of its T1 acceleration; `for_stimulus`).
        hn_pin.runner.case_reflex applies it to a case's one pulse; a run of several pulses takes one such law
        per pulse (pipelines.rebound: the envelope of the brake's and the rear impact's)."""
        return self.delayed(start).for_stimulus(stimulus)

    def level(self, t):
        """Reflex activation level in [0, 1]: the trapezoid's shape (0 before t_onset, 1 while held), or
        for "activation" the closed-form first-order activation a(t) (module docstring); always 0 for a
        constant damping. Float for scalar t, array for array t."""
        if self.model == "constant":
            return 0.0 if np.ndim(t) == 0 else np.zeros(np.shape(t))
        t = np.asarray(t, float)
        if self.model == "activation":
            level = activation_level(t - self.t_onset, self.t_hold, self.tau_rise, self.tau_decay)
        else:
            ramp = lambda x, T: np.clip(x / T, 0.0, 1.0) if T > 0 else (x >= 0).astype(float)  # noqa: E731
            t_down = self.t_onset + self.t_rise + self.t_hold
            level = ramp(t - self.t_onset, self.t_rise) - ramp(t - t_down, self.t_decay)
        level = self.amplitude * level  # exact for the full reflex (x 1.0)
        return float(level) if level.ndim == 0 else level

    def __call__(self, t):
        """c(t) (N.m.s/rad); float for scalar t, array for array t."""
        if self.model == "constant":
            return self.c_passive if np.ndim(t) == 0 else np.full(np.shape(t), self.c_passive)
        c = self.c_passive + (self.c_active - self.c_passive) * np.asarray(self.level(t))
        return float(c) if c.ndim == 0 else c


def reflex_stimulus(a) -> float:
    """A pulse's reflex stimulus (m/s^2): the peak magnitude of its T1 acceleration samples `a` on the axis
    that clocks the reflex (`Damping.for_stimulus`)."""
    return float(np.max(np.abs(np.asarray(a, float))))


def reflex_amplitude(full_at: float, peak: float | None, section: str, low_stimulus: float = 0.0,
                     low_level: float = 0.0) -> float:
    """The reflex severity law (module docstring), the lumped reflex's ([damping]) and the Hill muscles'
    ([muscles]) alike, at the stimulus `peak` (m/s^2, `reflex_stimulus`): the proportional law up to the full
    reflex at `full_at`, never below the low anchor's floor, which grows in proportion up to `low_level` at
    `low_stimulus` and holds it there:

        A = min(1, max(peak / full_at, low_level min(1, peak / low_stimulus)))

    which is min(1, peak / full_at) for the default anchor (0, 0), exactly (the floor is 0), and `low_level`
    at any stimulus for an anchor at 0 m/s^2; 1 for an infinite `full_at` (a set without reflex_full_at: the
    reflex full at any severity). A finite `full_at` with no stimulus (None: the run has no T1 acceleration)
    or a negative or non-finite one is a ParamError naming [section] reflex_full_at."""
    if not math.isfinite(full_at):
        return 1.0
    if peak is None or not (math.isfinite(peak) and peak >= 0.0):
        raise ParamError(f"[{section}] reflex_full_at = {full_at:g} m/s^2 scales the reflex by the peak T1 "
                         f"acceleration of the run's pulse, but the run has {'none' if peak is None else peak}; "
                         "expected a run driven by a T1 acceleration (or a set without reflex_full_at)")
    peak = float(peak)
    floor = low_level * (min(1.0, peak / low_stimulus) if low_stimulus > 0.0 else 1.0)
    return min(1.0, max(peak / full_at, floor))


def activation_level(s, duration, tau_rise, tau_decay):
    """First-order activation a(s) (0..1) of a unit excitation held from s = 0 for `duration` (s), from
    rest: the exact solution of da/ds = (u - a) / tau, tau = tau_rise while the excitation is on (u = 1 > a)
    and tau_decay after it (u = 0 < a). s: time since the excitation's onset (s, array or scalar)."""
    s = np.asarray(s, float)
    on = np.clip(s, 0.0, duration)
    a_on = -np.expm1(-on / tau_rise)
    return np.where(s <= duration, a_on, a_on * np.exp(-np.maximum(s - duration, 0.0) / tau_decay))


def reflex_level(law, t):
    """The reflex level (0..1) of a damping law at t: its `level(t)` (a Damping, or a composite such as
    :class:`ReflexEnvelope`)."""
    if hasattr(law, "level"):
        return law.level(t)
    raise TypeError(f"damping law {law!r} has no reflex level (expected a Damping or an object with a "
                    "level(t) method), so the muscle stiffness has no time profile")


class ReflexEnvelope:
    """Damping (N m s/rad) and reflex level that follow the larger of several reflex profiles."""

    def __init__(self, *profiles):
        self.profiles = profiles

    def __call__(self, t):  # elementwise, so that scalar and array times both work (hn_pin.channels)
        return np.maximum.reduce([p(t) for p in self.profiles])

    def level(self, t):
        """Reflex activation 0..1 (drives the muscle stiffness too): the larger of the profiles'."""
        return np.maximum.reduce([p.level(t) for p in self.profiles])


# ---------------------------------------------------------------- active-muscle stiffness
@dataclass(frozen=True)
class MuscleStiffness:
    """Linear active-muscle stiffness k (N.m/rad) about the initial posture, the same at every joint:
    k = k_tone before and after the reflex, k_reflex while it is held (level 1), linear in between."""
    k_tone: float = 0.0
    k_reflex: float = 0.0

    def __call__(self, level):
        """k (N.m/rad) at reflex level `level` (0..1); float for scalar level."""
        k = self.k_tone + (self.k_reflex - self.k_tone) * np.asarray(level, float)
        return float(k) if k.ndim == 0 else k


# ---------------------------------------------------------------- the joint model used by the dynamics
@dataclass(frozen=True, eq=False)
class PassiveJoints:
    """Springs and dampers of the 8 neck joints (order `joint_names`, torso to head), plus, for volunteer
    sets, the active-muscle stiffness about the reference posture theta_ref (rad; None = the neutral
    posture, all joint angles 0; another one is set by `with_reference`)."""
    springs: SpringLaws
    damping_law: Damping
    source: str = dc_field(default="")
    muscle: MuscleStiffness | None = None
    theta_ref: np.ndarray | None = None
    #: hn_pin.translation.Translation: the set's translational laws between the vertebrae (a
    #: [translation] section), None for the rigid rotational chain (the default).
    translation: object | None = None
    #: hn_pin.contact.Contact: the set's head-chest contact law (a [contact] section; it acts where the case
    #: says so, hn_pin.forces), None for the body's default.
    contact: object | None = None
    #: hn_pin.muscles.Control: the set's Hill muscles and their reflex control (a [muscles] section; how
    #: they act is the case's choice, hn_pin.forces), None for none.
    muscles: object | None = None

    @property
    def joint_names(self) -> tuple:
        return self.springs.joint_names

    def muscle_stiffness(self, t):
        """Active-muscle stiffness k(t) (N.m/rad), the same at every joint; 0 without muscle."""
        if self.muscle is None:
            return 0.0 if np.ndim(t) == 0 else np.zeros(np.shape(t))
        return self.muscle(reflex_level(self.damping_law, t))

    def reference(self) -> np.ndarray:
        """The posture (rad, shape (8,)) the muscle stiffness acts about: theta_ref, or 0 (neutral) if unset."""
        return np.zeros(len(self.joint_names)) if self.theta_ref is None else self.theta_ref

    def torque(self, t: float, theta, omega):
        """Generalised joint torques on the upper body (N.m), tau = -M(theta) - k(t) (theta - theta_ref)
        - c(t) omega (the muscle term only with a [muscle] section), and the diagonal derivatives
        dtau/dtheta (N.m/rad) and dtau/domega (N.m.s/rad); all of shape (8,)."""
        theta = np.asarray(theta, float)
        s, *c = self.springs._branches(theta)
        m, k = branch_moment(np.abs(theta), *c)
        c = self.damping_law(t)
        tau = -s * m - c * np.asarray(omega, float)
        if self.muscle is not None:
            km = self.muscle_stiffness(t)
            tau = tau - km * (theta - self.reference())
            k = k + km
        return tau, -k, np.full(theta.shape, -c)

    def elastic_energy(self, theta, t: float = 0.0) -> float:
        """Total elastic energy (J) at rotations theta (rad): the springs' plus the muscle spring's
        1/2 k(t) |theta - theta_ref|^2 at the stiffness of time t (default 0, the resting k_tone). Conserved
        in a free motion only while k is constant (a changing k does work)."""
        e = float(np.sum(self.springs.energy(theta)))
        if self.muscle is not None:
            d = np.asarray(theta, float) - self.reference()
            e += 0.5 * float(self.muscle_stiffness(t)) * float(np.sum(d * d))
        return e

    def rate_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """(w, ct) of hn_pin.kernels.joint_torque_w per coordinate: here every coordinate is a rotation
        (w = 1: the damping c(t) and muscle stiffness act on it; ct = 0: no damping of its own).
        hn_pin.translation's extended set has translational coordinates too."""
        n = len(self.joint_names)
        return np.ones(n), np.zeros(n)

    def damping(self, t):
        """Damping coefficient c(t) (N.m.s/rad), the same at every joint."""
        return self.damping_law(t)

    def for_pulse(self, start: float, stimulus: float | None) -> "PassiveJoints":
        """The set for one pulse of a run: its damping law's reflex clocked from `start` (s) and scaled by the
        pulse's stimulus (m/s^2; `Damping.for_pulse`), and its Hill muscles' reflex scaled by the same stimulus
        (`for_stimulus`). hn_pin.runner.case_reflex applies it to a case's pulse."""
        return replace(self, damping_law=self.damping_law.for_pulse(start, stimulus)).for_stimulus(stimulus)

    def for_stimulus(self, stimulus: float | None) -> "PassiveJoints":
        """The set with its Hill muscles' reflex scaled by a run's stimulus (m/s^2): [muscles] reflex_full_at's
        amplitude (`reflex_amplitude`; hn_pin.muscles.Control.amplitude); the set itself without muscles or
        without reflex_full_at. The lumped reflex's own scaling is clocked with its pulse (`for_pulse`)."""
        m = self.muscles
        if m is None or not math.isfinite(m.full_at):
            return self
        return replace(self, muscles=replace(m, amplitude=reflex_amplitude(m.full_at, stimulus, "muscles",
                                                                           m.low_stimulus, m.low_ceiling)))

    def with_damping(self, damping) -> "PassiveJoints":
        """A copy with damping replaced: a Damping, or a number (constant, N.m.s/rad). The muscle stiffness
        follows the new law's reflex level (a constant damping: k = k_tone)."""
        d = damping if isinstance(damping, Damping) else Damping.constant(damping)
        return replace(self, damping_law=d)

    def without_damping(self) -> "PassiveJoints":
        return self.with_damping(0.0)

    def with_reference(self, theta0) -> "PassiveJoints":
        """A copy whose muscle stiffness acts about the neck joint angles theta0 (rad, shape (8,)), the
        posture at t = 0."""
        ref = np.array(theta0, dtype=float)
        if ref.shape != (len(self.joint_names),) or not np.all(np.isfinite(ref)):
            raise ParamError(f"reference posture must be {len(self.joint_names)} finite joint angles (rad), "
                             f"got {theta0!r}")
        ref.setflags(write=False)
        return replace(self, theta_ref=ref)

    def with_muscle(self, muscle) -> "PassiveJoints":
        """A copy with the muscle stiffness replaced: a MuscleStiffness, a number (constant k, N.m/rad), or
        None (no muscle)."""
        m = muscle if muscle is None or isinstance(muscle, MuscleStiffness) else MuscleStiffness(float(muscle), float(muscle))
        return replace(self, muscle=m)


# ---------------------------------------------------------------- the same laws on a run's time grid
class TorqueTable:
    """`PassiveJoints.torque` (plus constant muscle-tone torques) for one run or a stack of N runs on a
    fixed time grid: the tables the compiled integrator kernels read (`hn_pin.kernels.joint_torque`, the
    one source of the law).

    coef: the springs' branch coefficients (a, b, u_max, beta, rom, beta_rom: SpringLaws.EXTENSION /
    FLEXION) of extension [0] and flexion [1], (2, NCOEF, nn) for one run, (N, 2, NCOEF, nn) for a stack; prof: the damping c(t) (N.m.s/rad) and muscle stiffness k(t)
    (N.m/rad) at every grid time, (n_t, 2) or (n_t, N, 2) (views c, k); rt: the muscles' reference posture
    (rad), the tone (N.m), and each coordinate's share w in c and k and own damping ct
    (`PassiveJoints.rate_weights`, hn_pin.kernels.joint_torque_w), (4, nn) or (N, 4, nn). nn = 8 (the
    rotations) or, for hn_pin.translation's extended sets, 24. Call with the grid index i and theta, omega
    (rad, rad/s) of shape (nn,) for one run or (N, nn) for a stack.
    """

    def __init__(self, passives, times, tones=None):
        single = isinstance(passives, PassiveJoints)
        ps = [passives] if single else list(passives)
        times = np.asarray(times, float)
        rows = lambda f: np.array([f(p) for p in ps], float)  # noqa: E731  (N, 8)
        coef = []
        for keys in (SpringLaws.EXTENSION, SpringLaws.FLEXION):  # 0 extension, 1 flexion
            coef.append(np.stack([rows(lambda p, k=k: getattr(p.springs, k)) for k in keys], axis=1))
        coef = np.stack(coef, axis=1)  # (N, 2, NCOEF, 8)
        c = np.stack([_on_grid(p.damping, p.damping_law, times) for p in ps], axis=-1)  # (n_t, N)
        k = np.stack([_on_grid(p.muscle_stiffness, p.damping_law, times) if p.muscle is not None
                      else np.zeros(times.shape) for p in ps], axis=-1)
        ref = rows(lambda p: p.reference())
        tone = np.zeros_like(ref) if tones is None else np.broadcast_to(np.asarray(tones, float), ref.shape)
        w = rows(lambda p: p.rate_weights()[0])
        ct = rows(lambda p: p.rate_weights()[1])
        rt = np.stack([ref, tone, w, ct], axis=1)  # (N, 4, nn)
        prof = np.stack([c, k], axis=-1)  # (n_t, N, 2)
        self.single = single
        if single:
            coef, rt, prof = coef[0], rt[0], prof[:, 0]
        self.set(coef, prof, rt)

    def set(self, coef, prof, rt) -> None:
        """Replace the tables (e.g. keep a subset of a stack's runs)."""
        self.coef, self.prof, self.rt = (np.ascontiguousarray(x, dtype=float) for x in (coef, prof, rt))
        self.c, self.k = self.prof[..., 0], self.prof[..., 1]

    def subset(self, keep) -> None:
        """Keep only the runs `keep` (indices) of a stack."""
        self.set(self.coef[keep], self.prof[:, keep], self.rt[keep])

    def __call__(self, i: int, theta, omega):
        """(tau, dtau/dtheta, dtau/domega) at grid time i: the joint torque on the upper body plus the tone
        (N.m, theta's shape) and its diagonal derivatives (N.m/rad of theta's shape, N.m.s/rad of a shape
        that broadcasts to it: one per run)."""
        theta, omega = np.asarray(theta, float), np.asarray(omega, float)
        tau, dq = np.empty(theta.shape), np.empty(theta.shape)
        c, km = self.prof[i, ..., 0], self.prof[i, ..., 1]
        rt = self.rt
        if self.single:
            _k.joint_torque_w(theta, omega, self.coef, float(c), float(km), rt[0], rt[1], rt[2], rt[3], tau, dq)
        else:
            _k.joint_torque_stack(theta, omega, self.coef, c, km, rt[:, 0], rt[:, 1], rt[:, 2], rt[:, 3], tau, dq)
        return tau, dq, -(self.prof[i, ..., 0:1] * rt[..., 2, :] + rt[..., 3, :])


def _on_grid(f, law, times) -> np.ndarray:
    """f(t) (a damping or muscle-stiffness profile) at every time of a grid: vectorised for a `Damping`,
    time by time for a composite law (one that takes only a scalar time)."""
    if isinstance(law, Damping):
        return np.broadcast_to(np.asarray(f(times), float), times.shape).copy()
    return np.array([float(f(float(t))) for t in times])


# ---------------------------------------------------------------- files
_EXP_FIELDS = (("af", "N.m"), ("bf", "1/rad"), ("theta_f", "rad"), ("ae", "N.m"), ("be", "1/rad"), ("theta_e", "rad"))
_EXP2_FIELDS = (("beta_f", "1/N.m"), ("beta_e", "1/N.m"), ("tested_f", "rad"), ("tested_e", "rad"))
#: The "exp2" law's optional end-of-range stage, per branch: (start, rate, the first stage's end it must pass).
_ROM_FIELDS = ((("rom_f", "rad"), ("beta_rom_f", "1/N.m"), "theta_f"), (("rom_e", "rad"), ("beta_rom_e", "1/N.m"), "theta_e"))
#: Keys of a [joints.<name>] section besides its law's quantities: identification, and the fit's provenance.
_JOINT_INFO = ("level", "law", "data_level", "fit_data", "shape_data", "n_points")
#: Quantities of each law (rms_error: the fit's RMS rotation error, optional for "linear").
_LAW_KEYS = {"exp": tuple(k for k, _ in _EXP_FIELDS) + ("rms_error",),
             "exp2": tuple(k for k, _ in _EXP_FIELDS + _EXP2_FIELDS) + ("rms_error",)
             + tuple(k for (r, b, _) in _ROM_FIELDS for k in (r[0], b[0])), "linear": ("k", "rms_error")}
#: Keys of a parameter-set file, of each damping model's section and of the [muscle] section.
PARAM_FILE_KEYS = ("springs", "damping", "muscle", "translation", "contact", "muscles")
#: Keys of a parameter-set file that extends another one: ``base = "<set file>"`` plus a [translation].
BASE_FILE_KEYS = ("base", "translation")
DAMPING_KEYS = {"constant": ("model", "c"),
                "emg": ("model", "c_passive", "c_active", "t_onset", "t_rise", "t_hold", "t_decay", "reflex_full_at"),
                "activation": ("model", "c_passive", "c_active", "t_delay", "t_excitation", "tau_rise",
                               "tau_decay", "reflex_full_at")}
MUSCLE_KEYS = ("k_tone", "k_reflex")


def _positive(v, strict, file, section, key):
    if v < 0 or (strict and v == 0):
        raise ParamError(f"{file}: [{section}] {key}: value {v} must be {'> 0' if strict else '>= 0'}")
    return v


def load_springs(path) -> SpringLaws:
    """Read a spring file: one [joints.<name>] section per name of NECK_JOINTS (see params/README.md)."""
    path = Path(path)
    return springs_from_doc(load_toml(path), path)


def springs_from_doc(doc: dict, path) -> SpringLaws:
    """Spring laws from a spring file's parsed TOML document (possibly edited in memory, e.g. by a sweep);
    `path` names it in messages."""
    path = Path(path)
    check_keys(doc, ("joints",), path, "top level", "section")
    joints = doc.get("joints")
    if not isinstance(joints, dict):
        raise ParamError(f"{path}: [joints]: missing section (one [joints.<name>] per joint of NECK_JOINTS)")
    unknown = sorted(set(joints) - set(NECK_JOINTS))
    if unknown:
        raise ParamError(f"{path}: [joints.{unknown[0]}]: unknown joint; expected one of {', '.join(NECK_JOINTS)}")
    rows, laws, rms, extra, rom = [], [], [], [], []
    for name in NECK_JOINTS:
        sec_name = f"joints.{name}"
        if name not in joints:
            raise ParamError(f"{path}: [{sec_name}]: missing joint section (every joint of NECK_JOINTS needs one)")
        sec = joints[name]
        if not isinstance(sec, dict):
            raise ParamError(f"{path}: [{sec_name}]: expected a table")
        level = field(sec, "level", path, sec_name)
        if level != JOINT_LEVEL[name]:
            raise ParamError(f"{path}: [{sec_name}] level: '{level}' but joint {name} is level '{JOINT_LEVEL[name]}'")
        law = field(sec, "law", path, sec_name)
        if law in _LAW_KEYS:
            check_keys(sec, _JOINT_INFO + _LAW_KEYS[law], path, sec_name)
        if law in ("exp", "exp2"):
            v = [_positive(quantity(sec, k, u, path, sec_name), not k.startswith("theta"), path, sec_name, k)
                 for k, u in _EXP_FIELDS]
            err = quantity(sec, "rms_error", "rad", path, sec_name)
            if law == "exp2":
                x = [_positive(quantity(sec, k, u, path, sec_name), True, path, sec_name, k) for k, u in _EXP2_FIELDS]
                for key, th in (("theta_f", v[2]), ("theta_e", v[5])):
                    if th <= 0:
                        raise ParamError(f"{path}: [{sec_name}] {key}: value {th} must be > 0 for law \"exp2\" "
                                         "(the end of its first stage)")
                rom.append(_rom_stage(sec, dict(zip(("theta_f", "theta_e"), (v[2], v[5]))), path, sec_name))
            else:
                x = [0.0, 0.0, v[2], v[5]]
        elif law == "linear":
            k = _positive(quantity(sec, "k", "N.m/rad", path, sec_name), True, path, sec_name, "k")
            v = [k, 1.0, 0.0, k, 1.0, 0.0]
            err = quantity(sec, "rms_error", "rad", path, sec_name) if "rms_error" in sec else np.nan
            x = [0.0, 0.0, 0.0, 0.0]
        else:
            raise ParamError(f"{path}: [{sec_name}] law: unknown law {law!r}; expected one of {', '.join(LAWS)}")
        if law != "exp2":
            rom.append([np.inf, 0.0, np.inf, 0.0])
        rows.append(v), laws.append(law), rms.append(err), extra.append(x)
    cols, ex, r = np.array(rows, float).T, np.array(extra, float).T, np.array(rom, float).T
    return SpringLaws(NECK_JOINTS, tuple(laws), *cols, rms_error=np.array(rms, float), beta_f=ex[0], beta_e=ex[1],
                      tested_f=ex[2], tested_e=ex[3], rom_f=r[0], beta_rom_f=r[1], rom_e=r[2], beta_rom_e=r[3])


def _rom_stage(sec, theta, path, sec_name) -> list[float]:
    """The "exp2" law's end-of-range stage per branch, [rom_f, beta_rom_f, rom_e, beta_rom_e]: the start
    (rad, beyond the first stage's end) and the rate (1/N.m, > 0; the law stiffens at the larger of it and
    the second stage's beta) given together, or neither (inf, 0)."""
    out = []
    for (rk, ru), (bk, bu), end in _ROM_FIELDS:
        if (rk in sec) != (bk in sec):
            have, miss = (rk, bk) if rk in sec else (bk, rk)
            raise ParamError(f"{path}: [{sec_name}] {miss}: missing; the end-of-range stage needs {rk} (rad) and "
                             f"{bk} (1/N.m) together ({have} is given)")
        if rk not in sec:
            out += [np.inf, 0.0]
            continue
        start = quantity(sec, rk, ru, path, sec_name)
        if not start > theta[end]:
            raise ParamError(f"{path}: [{sec_name}] {rk}: value {start} must be > {end} = {theta[end]:.6g} rad (the "
                             "end-of-range stage starts beyond the first stage)")
        out += [start, _positive(quantity(sec, bk, bu, path, sec_name), True, path, sec_name, bk)]
    return out


def load_damping(table, file, section: str = "damping") -> Damping:
    """Read a [damping] section: model "constant" (c), "emg" (c_passive, c_active, t_onset, t_rise,
    t_hold, t_decay) or "activation" (c_passive, c_active N.m.s/rad; t_delay, t_excitation s, >= 0;
    tau_rise, tau_decay s, > 0); "emg" and "activation" take an optional reflex_full_at (m/s^2, > 0:
    the reflex scales with the run's stimulus below it, `Damping.for_stimulus`)."""
    if not isinstance(table, dict):
        raise ParamError(f"{file}: [{section}]: missing section")
    model = field(table, "model", file, section)
    if model in DAMPING_KEYS:
        check_keys(table, DAMPING_KEYS[model], file, section)
    q = lambda key, unit: _positive(quantity(table, key, unit, file, section), False, file, section, key)
    if model == "constant":
        return Damping.constant(q("c", "N.m.s/rad"))
    full_at = (_positive(quantity(table, "reflex_full_at", "m/s^2", file, section), True, file, section,
                         "reflex_full_at") if "reflex_full_at" in table else math.inf)
    if model == "emg":
        return Damping("emg", q("c_passive", "N.m.s/rad"), q("c_active", "N.m.s/rad"),
                       *(q(k, "s") for k in ("t_onset", "t_rise", "t_hold", "t_decay")), full_at=full_at)
    if model == "activation":
        tau = lambda key: _positive(quantity(table, key, "s", file, section), True, file, section, key)  # noqa: E731
        return Damping.activation(q("c_passive", "N.m.s/rad"), q("c_active", "N.m.s/rad"), q("t_delay", "s"),
                                  q("t_excitation", "s"), tau("tau_rise"), tau("tau_decay"), full_at)
    raise ParamError(f"{file}: [{section}] model: unknown model {model!r}; expected one of {', '.join(DAMPING_MODELS)}")


def load_muscle(table, file, damping: Damping, section: str = "muscle") -> MuscleStiffness:
    """Read a [muscle] section: k_tone, k_reflex (N.m/rad, >= 0). Its time profile is the damping's reflex
    level, so k_reflex != k_tone needs a damping model with one ("emg" or "activation")."""
    if not isinstance(table, dict):
        raise ParamError(f"{file}: [{section}]: expected a table")
    check_keys(table, MUSCLE_KEYS, file, section)
    q = lambda key: _positive(quantity(table, key, "N.m/rad", file, section), False, file, section, key)
    m = MuscleStiffness(q("k_tone"), q("k_reflex"))
    if m.k_reflex != m.k_tone and damping.model not in REFLEX_MODELS:
        raise ParamError(f"{file}: [{section}] k_reflex: differs from k_tone, but its time profile is the "
                         f"damping's reflex level and [damping] model is {damping.model!r} (expected one of "
                         f"{', '.join(map(repr, REFLEX_MODELS))})")
    return m


def load_passive(path=DEFAULT_CADAVER) -> PassiveJoints:
    """Read a parameter-set file: ``springs = "<spring file, relative to this file>"``, a [damping] section
    and, optionally, a [muscle] section (active-muscle stiffness; call `with_reference` before use)."""
    path = Path(path)
    return passive_from_doc(load_toml(path), path)


def passive_from_doc(doc: dict, path, springs_doc: dict | None = None) -> PassiveJoints:
    """A parameter set from its parsed TOML document `doc` (as load_toml returns it, possibly edited in
    memory, e.g. by a sweep); `path` names it in messages and anchors its relative ``springs`` file.
    `springs_doc`: that spring file's parsed document, if given (e.g. edited by a sweep), instead of
    reading the file. A [translation] section adds translational compliance between the vertebrae
    (hn_pin.translation); a file ``base = "<set file>"`` with a [translation] section is that set (relative
    to this file) plus the section."""
    path = Path(path)
    if "base" in doc:
        check_keys(doc, BASE_FILE_KEYS, path, "top level", "section or key")
        name = field(doc, "base", path, "top level")
        base_file = path.parent / name
        if not base_file.is_file():
            raise ParamError(f"{path}: base: the parameter set {name!r} it names does not exist (looked for "
                             f"{base_file}; a relative name is relative to this parameter file)")
        base_doc = load_toml(base_file)
        if "base" in base_doc:
            raise ParamError(f"{path}: base: {name!r} has a base itself; expected a complete parameter set "
                             "(springs, [damping], ...)")
        passive = replace(passive_from_doc(base_doc, base_file, springs_doc), source=str(path))
    else:
        check_keys(doc, PARAM_FILE_KEYS, path, "top level", "section or key")
        springs = field(doc, "springs", path, "top level")
        damping = load_damping(doc.get("damping"), path)
        muscle = load_muscle(doc["muscle"], path, damping) if "muscle" in doc else None
        spring_file = path.parent / springs
        if springs_doc is not None:
            passive = PassiveJoints(springs_from_doc(springs_doc, spring_file), damping, str(path), muscle)
        elif not spring_file.is_file():
            raise ParamError(f"{path}: springs: the spring file {springs!r} it names does not exist (looked for "
                             f"{spring_file}; a relative name is relative to this parameter file)")
        else:
            passive = PassiveJoints(load_springs(spring_file), damping, str(path), muscle)
    if "translation" in doc:
        passive = replace(passive, translation=load_translation(doc["translation"], path))
    if "contact" in doc:
        passive = replace(passive, contact=_contact(doc["contact"], path))
    if "muscles" in doc:
        if passive.muscle is not None or passive.damping_law.model != "constant":
            raise ParamError(f"{path}: [muscles]: the Hill muscles are the active neck; expected no lumped [muscle] "
                             f"section and a constant [damping] (the passive joint damping) beside them (found "
                             f"{'[muscle]' if passive.muscle is not None else 'damping model ' + repr(passive.damping_law.model)})")
        passive = replace(passive, muscles=load_control(doc["muscles"], path))
    return passive


def _contact(value, path):
    """A set file's ``contact``: the name of a contact file (relative to the set file) holding a [contact]
    section, or an inline [contact] table (hn_pin.contact.load_contact)."""
    if isinstance(value, dict):
        return load_contact(value, path)
    if not isinstance(value, str):
        raise ParamError(f"{path}: contact: expected a contact file's name (e.g. \"contact.toml\") or a "
                         f"[contact] table, got {value!r}")
    file = path.parent / value
    if not file.is_file():
        raise ParamError(f"{path}: contact: the contact file {value!r} it names does not exist (looked for {file}; "
                         "a relative name is relative to this parameter file)")
    return load_contact_file(file, named_by=path)
