"""Fixed-step time integration of the neck, stable for its stiff light vertebrae.

The vertebrae are light (the neck mass matrix's smallest eigenvalue is ~1e-5 kg m^2) and the joints stiff
and damped, so the equations are stiff: explicit RK4 at 0.1 ms diverges with 1 N m s/rad of damping. hn-pin
uses the two-stage linearly implicit Rosenbrock method ROS2 (Verwer, Spee, Blom, Hundsdorfer 1999, SIAM J
Sci Comput 20:1456), gamma = 1 + 1/sqrt(2): L-stable, second order, and second order whatever Jacobian is
used (a W-method), so a time-dependent input needs no time derivative:

    W = I - gamma h J,  W k1 = f(t, y),  W k2 = f(t + h, y + h k1) - 2 k1,  y+ = y + h (3/2 k1 + 1/2 k2).

J is Pinocchio's analytic Jacobian; for y = (q, v), f = (v, a(q, v)), J = [[0, I], [A_q, A_v]], and the
16-dimensional solves reduce to 8-dimensional ones: with S = I - gh A_v - (gh)^2 A_q,
    k_v = S^-1 (f_v + gh A_q f_q),  k_q = f_q + gh k_v.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from . import kernels as K
from .dynamics import not_positive_definite
from .errors import UserError

GAMMA = 1.0 + 1.0 / np.sqrt(2.0)
MAX_STEP = 1e-3  # s: the largest step accepted (the neck's fastest modes are ~100 Hz and above)
MAX_ANGLE = np.pi  # rad: a joint rotated further than this means the run has diverged
#: Steps between Jacobian refreshes by default. ROS2 is a W-method (second order with any Jacobian); a
#: Jacobian 4 steps (0.4 ms) old moves the 15 g head pitch by < 3e-5 deg against Radau (tests/test_integrate)
#: and saves a third of the work per step.
JACOBIAN_EVERY = 4
#: rad: the largest local error estimate of one step (ROS2 minus its embedded Euler solution) accepted.
#: Well-resolved crash runs at 0.1 ms stay below 1e-4 rad (1e-5 while no joint reaches its end-of-range
#: stage); above this bound the step is too large for
#: the dynamics (the answer would be wrong even where it stays bounded).
MAX_LOCAL_ERROR = 1e-3


class IntegrationError(UserError, RuntimeError):
    """A run that diverged or was asked for with a step it cannot take."""


@dataclass
class Trajectory:
    """Sampled neck states: t (s), q and v (rad, rad/s), one row per output sample."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    max_local_error: float = 0.0  # rad, the largest per-step error estimate of the run
    #: rad/s^2, (n, 8): the neck accelerations at the samples, where the integrator computed them (None
    #: otherwise; hn_pin.channels then computes them)
    a: np.ndarray | None = None
    #: (n, nm): the muscles' activations at the samples (hn_pin.muscles; None without muscles)
    act: np.ndarray | None = None
    #: (n, nm, 3): per sample and muscle the integrator's own evaluation of one muscle's tendon force (N),
    #: fibre length (m) and velocity (m/s) (hn_pin.kernels.muscles_at at (q, v, act) of the sample; None where
    #: the integrator did not record them: hn_pin.channels then computes them)
    muscle_state: np.ndarray | None = None


def _check_step(dt, t0, t_end, base):
    if not (np.isfinite(dt) and 0 < dt <= MAX_STEP):
        raise IntegrationError(f"time step dt = {dt} s; expected 0 < dt <= {MAX_STEP} s "
                               "(the neck's fast modes need at most 1 ms, 0.1 ms is the default)")
    if not (t_end > t0):
        raise IntegrationError(f"end time {t_end} s must be after the start {t0} s")
    if t0 < base.t0 - 1e-12 or t_end > base.t_end + 1e-9:
        raise IntegrationError(f"run [{t0}, {t_end}] s goes outside the T1 motion's span "
                               f"[{base.t0}, {base.t_end}] s ({base.source})")


def _num(x) -> str:
    """A number as a user reads it: 0.0123, 1.23e+04, nan, inf."""
    return f"{float(x):.3g}"


def check_start(chain, q0, v0) -> None:
    """Before integrating: the initial state and the parameters are finite and within range, so that a
    later divergence is the step's or the input's doing. Raises IntegrationError naming the likely cause."""
    names = list(chain.hn.model.names)[chain.nb + 1:]
    for what, x, unit in (("initial joint angle", q0, "rad"), ("initial joint velocity", v0, "rad/s")):
        x = np.asarray(x, float)
        if x.shape != (chain.nn,):
            raise IntegrationError(f"{what}s: expected {chain.nn} values ({unit}), got shape {x.shape}")
        bad = ~np.isfinite(x) | ((np.abs(x) >= MAX_ANGLE) if unit == "rad" else False)
        if bad.any():
            j = int(np.argmax(bad))
            raise IntegrationError(f"{what} of joint {names[j]} is {_num(x[j])} {unit}; expected a finite value"
                                   + (f" within +-{_num(MAX_ANGLE)} rad" if unit == "rad" else ""))
    check_parameters(chain.passive)
    tone = np.asarray(chain.tone, float)
    if not np.all(np.isfinite(tone)):
        j = int(np.argmax(~np.isfinite(tone)))
        raise IntegrationError(f"muscle-tone torque of joint {names[j]} is {_num(tone[j])} N m; expected finite "
                               "(check the parameter set and the initial posture)")


def check_parameters(passive) -> None:
    """The spring laws give a finite moment and stiffness over a joint's whole range (|theta| <= pi):
    IntegrationError naming the parameter set, the joint and its coefficients otherwise, before any
    evaluation of the laws prints overflow warnings. Call it before using a parameter set you did not
    check (statics.muscle_tone evaluates the laws)."""
    nn = len(passive.joint_names)
    sp = passive.springs
    src = getattr(passive, "source", "") or "the parameter set"
    with np.errstate(all="ignore"):  # a law that overflows is reported below, not as a RuntimeWarning
        for side, u in (("flexion", MAX_ANGLE), ("extension", -MAX_ANGLE)):
            m, k = sp.moment(np.full(nn, u)), sp.stiffness(np.full(nn, u))
            bad = ~(np.isfinite(m) & np.isfinite(k))
            if bad.any():
                j = int(np.argmax(bad))
                a, b, um = ((sp.af, sp.bf, sp.theta_f) if u > 0 else (sp.ae, sp.be, sp.theta_e))
                key = "f" if u > 0 else "e"
                raise IntegrationError(
                    f"{src}: the spring law of joint {sp.joint_names[j]} ({'a' + key} = {_num(a[j])} N m, "
                    f"{'b' + key} = {_num(b[j])} 1/rad, theta_{key} = {_num(um[j])} rad) gives a moment of "
                    f"{_num(m[j])} N m within the joint's range ({side} to {_num(abs(u))} rad): not a "
                    "physical spring; check the parameter")


def _check_profiles(chain, table, times) -> None:
    """The damping c(t) and muscle stiffness k(t) of the run are finite and >= 0 at every step."""
    src = getattr(chain.passive, "source", "") or "the parameter set"
    for what, x, unit in (("damping", table.c, "N m s/rad"), ("muscle stiffness", table.k, "N m/rad")):
        bad = ~(np.isfinite(x) & (x >= 0)).reshape(len(times), -1).all(axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            raise IntegrationError(f"{src}: {what} at t = {times[i]:.6g} s is {_num(np.ravel(x[i])[0])} {unit}; "
                                   "expected a finite value >= 0 (check the parameter)")


def step_counts(dt, t0, t_end, output_dt=None, error: type[Exception] = IntegrationError) -> tuple[int, int]:
    """(n, stride): the number of steps dt from t0 to t_end and the steps between output samples; `error`
    (a UserError class) if t_end - t0 is not a whole number of steps or output_dt not a multiple of dt."""
    n = int(round((t_end - t0) / dt))
    if abs(n * dt - (t_end - t0)) > 1e-9 * max(1.0, t_end):
        raise error(f"(t_end - t0) = {t_end - t0} s is not a whole number of steps dt = {dt} s")
    stride = 1 if output_dt is None else int(round(output_dt / dt))
    if stride < 1 or abs(stride * dt - (output_dt or dt)) > 1e-12:
        raise error(f"output_dt = {output_dt} s must be a whole multiple of dt = {dt} s")
    return n, stride


def simulate(chain, q0, v0, t_end: float, dt: float = 1e-4, t0: float | None = None,
             output_dt: float | None = None, jacobian_every: int = JACOBIAN_EVERY) -> Trajectory:
    """Integrate from (q0, v0) at t0 (default: the T1 motion's start) to t_end with steps of dt (s).

    output_dt (s, a multiple of dt; default dt) sets the spacing of the returned samples. jacobian_every:
    refresh the Jacobian every that many steps (ROS2 stays second order with a stale one; 1 = every step).
    Raises IntegrationError, naming time, step and cause, for a bad start, a step too large for the
    dynamics (its local error estimate above MAX_LOCAL_ERROR) or a run that diverges.
    """
    t0 = chain.base.t0 if t0 is None else t0
    _check_step(dt, t0, t_end, chain.base)
    n, stride = step_counts(dt, t0, t_end, output_dt)
    if not (isinstance(jacobian_every, (int, np.integer)) and jacobian_every >= 1):
        raise IntegrationError(f"jacobian_every = {jacobian_every!r}; expected a whole number >= 1")
    check_start(chain, q0, v0)
    nb, nn = chain.nb, chain.nn
    times = t0 + dt * np.arange(n + 1)
    g = chain.on_grid(times)
    _check_profiles(chain, g.torque, times)
    out = np.empty((n // stride + 1, 2 * nn))
    acc = np.empty((n // stride + 1, nn))
    nm = int(g.xi[K.XI_NM])
    act, oa = np.empty((n // stride + 1, nm)), int(g.xi[K.XI_OACT])
    mst, om = np.empty((n // stride + 1, nm, 3)), int(g.xi[K.XI_OMOUT])  # stage 1 leaves them at om
    model, data, rnea, crba, derivatives = g.model, g.data, pin.rnea, pin.crba, pin.computeRNEADerivatives
    base, coef, prof, rt, vec, mat, q, v, a = (g.base, g.torque.coef, g.torque.prof, g.torque.rt, g.vec, g.mat,
                                               g.q, g.v, g.a)
    xf, xi = g.xf, g.xi
    y = vec[K.Y]
    y[:nn], y[nn:] = q0, v0
    out[0] = y
    K.set_state(base, 0, y, nb, q, v, a)
    gh = GAMMA * dt
    err = np.zeros(2)  # this step's local error estimate, the largest so far (rad)
    stage1, stage1_jacobian, stage2 = K.stage1, K.stage1_jacobian, K.stage2
    # ROS2, W = I - gamma h J: W k1 = f(t, y), W k2 = f(t + h, y + h k1) - 2 k1, y+ = y + h/2 (3 k1 + k2);
    # the kernels do all but the Pinocchio calls (see hn_pin.kernels).
    for i in range(n):
        jac = i % jacobian_every == 0
        s = stage1(rnea(model, data, q, v, a), crba(model, data, q), i, nb, base, coef, prof, rt, xf, xi, vec, mat, q, v,
                   a, jac, dt, gh)
        if s:
            raise _failure(s, chain, times[i], dt, y, err[0])
        if i % stride == 0:
            acc[i // stride] = vec[K.AN, :nn]
            act[i // stride] = xf[oa:oa + nm]
            mst[i // stride] = xf[om:om + 3 * nm].reshape(nm, 3)
        if jac:
            dq, dv, _ = derivatives(model, data, q, v, a)
            s = stage1_jacobian(dq, dv, i, nb, base, prof, vec, mat, q, v, a, dt, gh)
            if s:
                raise _failure(s, chain, times[i], dt, y, err[0])
        s = stage2(rnea(model, data, q, v, a), crba(model, data, q), i, nb, base, coef, prof, rt, xf, xi, vec, mat, q, v,
                   a, dt, gh, MAX_STATE, MAX_ANGLE, MAX_LOCAL_ERROR, err)
        if s:
            raise _failure(s, chain, times[i + 1], dt, y, err[0])
        if (i + 1) % stride == 0:
            out[(i + 1) // stride] = y
    if n % stride == 0:  # the last sample's accelerations
        acc[-1] = g.accel_at(n, y)
        act[-1] = xf[oa:oa + nm]
        mst[-1] = xf[om:om + 3 * nm].reshape(nm, 3)
    return Trajectory(times[::stride].copy(), out[:, :nn].copy(), out[:, nn:].copy(), float(err[1]), acc,
                      act if nm else None, mst if nm else None)


def _failure(status, chain, t, dt, y, err) -> Exception:
    """The exception for a kernel's failure status at time t (s)."""
    if status == K.DIVERGED:
        return IntegrationError(diverged_message(chain, t, dt, y, err))
    if status == K.TOO_LARGE:
        return IntegrationError(too_large_message(t, dt, err))
    if status == K.NOT_PD:
        return FloatingPointError(not_positive_definite(t))
    return FloatingPointError(f"the ROS2 matrix I - gamma h J is singular at t = {t:.6g} s (dt = {dt} s)")


#: rad, rad/s: any state component beyond this (or not finite) means the run has diverged.
MAX_STATE = 1e6


def too_large_message(t, dt, err) -> str:
    """A step whose local error estimate err (rad) exceeds MAX_LOCAL_ERROR at time t (s)."""
    return (f"step too large at t = {t:.6g} s: dt = {dt} s gives a local error estimate of {_num(err)} rad "
            f"(limit {MAX_LOCAL_ERROR} rad). Take a smaller dt, or check the inputs (units, T1 pulse).")


def diverged_message(chain, t, dt, y, err) -> str:
    """A state y = (q_n, v_n) beyond MAX_ANGLE / MAX_STATE or not finite at time t (s)."""
    nn = chain.nn
    q, v = y[:nn], y[nn:]
    names = list(chain.hn.model.names)[chain.nb + 1:]
    bad_q = ~np.isfinite(q) | (np.abs(q) >= MAX_ANGLE)
    j = int(np.argmax(bad_q)) if bad_q.any() else int(np.argmax(~np.isfinite(v) | (np.abs(v) >= MAX_STATE)))
    what = (f"joint {names[j]} reached {_num(q[j])} rad (limit +-{_num(MAX_ANGLE)} rad)" if bad_q.any()
            else f"joint {names[j]} reached {_num(v[j])} rad/s")
    return (
        f"run diverged at t = {t:.6g} s with dt = {dt} s: {what} (last local error estimate {_num(err)} rad). "
        "The start and the parameters were finite, so the likely cause is the input (units, T1 pulse) or a "
        "step too large for the dynamics: check the inputs or take a smaller dt.")


def reference_solution(chain, t_end: float, t_eval, q0=None, v0=None, method: str = "Radau",
                       rtol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """The same run by SciPy's adaptive stiff solvers (Radau or BDF, analytic Jacobian): (q, v) at t_eval.

    For checking and benchmarking the fixed-step integrator; atol is rtol * 1e-3 (rad, rad/s).
    """
    from scipy.integrate import solve_ivp

    nn = chain.nn
    y0 = np.concatenate([np.zeros(nn) if q0 is None else q0, np.zeros(nn) if v0 is None else v0])

    def f(t, y):
        return np.concatenate([y[nn:], chain.accel(t, y[:nn], y[nn:])])

    def jac(t, y):
        _, Aq, Av = chain.accel_and_jacobian(t, y[:nn], y[nn:])
        return np.block([[np.zeros((nn, nn)), np.eye(nn)], [Aq, Av]])

    sol = solve_ivp(f, (chain.base.t0, t_end), y0, method=method, rtol=rtol, atol=rtol * 1e-3, jac=jac,
                    t_eval=t_eval)
    if not sol.success:
        raise IntegrationError(f"SciPy {method} failed: {sol.message}")
    return sol.y[:nn].T, sol.y[nn:].T
