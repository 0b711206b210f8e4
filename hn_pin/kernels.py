"""Compiled (numba) kernels of the integrators: the joint laws and the ROS2 step's small linear algebra.

The spring laws of `hn_pin.passive` are defined HERE, once, as scalar functions (`branch`, `branch_e`):
`passive.branch_moment` / `passive.branch_energy`, `SpringLaws`, `TorqueTable`, the single-run integrator
(`hn_pin.integrate`) and the batch engine (`hn_pin.batch`) all evaluate these. Units: rotation magnitude
u >= 0 (rad), a (N.m), b (1/rad), u_max (rad), beta (1/N.m); moment (N.m), stiffness (N.m/rad), energy (J).

The step kernels do everything of a ROS2 step but the Pinocchio calls (RNEA, CRBA, RNEA derivatives), which
the Python loop makes between them: with y = (q_n, v_n), M_nn a_n = tau_n - RNEA(q, v, [a_b, 0])_n solved by
Cholesky (upper triangle of CRBA's M, as Pinocchio fills it), the joint torques, and W^-1 = (I - gamma h J)^-1
applied through the 8 x 8 Schur complement S = I - gh A_v - gh^2 A_q (see `hn_pin.integrate`):
k_v = S^-1 (f_v + gh A_q f_q), k_q = f_q + gh k_v.

Compiled with ``cache=True``: the machine code is cached beside this file (``__pycache__``) or, where the
package folder is not writable, in numba's user-wide cache (``$NUMBA_CACHE_DIR`` if set, else the user's
cache folder), so a new process loads it instead of compiling.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["STIFFENING_GUARD", "NCOEF", "OK", "DIVERGED", "TOO_LARGE", "NOT_PD", "SINGULAR", "branch", "branch_e",
           "branch_arrays", "energy_arrays", "joint_torque", "joint_torque_w", "joint_torque_stack", "cholesky_upper",
           "cholesky_solve", "invert", "accel", "jacobian_blocks", "schur_inverse", "apply_w", "set_state",
           "stage1", "stage1_jacobian", "stage2", "batch_stage1", "batch_stage1_jacobian", "batch_stage2",
           "chain_frames", "point_jacobian", "contact_state", "add_forces", "contact_history", "forces_history",
           "hermite", "hermite_integral", "hermite_many", "hermite_integral_many", "muscles_at", "muscle_control",
           "muscle_advance", "muscle_history", "muscle_statics", "muscle_energy", "muscle_points", "point_position"]

#: Numerical guard of the "exp2" law's second stage (see hn_pin.passive): once its stiffness has grown this
#: many times over k(u_max) it continues linearly.
STIFFENING_GUARD = 1.0e4
_XG = math.log(STIFFENING_GUARD)
_MG1 = math.expm1(_XG)  # beta * (moment increment at the guard)

#: Coefficients of one branch in the tables the kernels read: a, b, u_max, beta, ur (the end-of-range stage's
#: start, inf for none), br (its stiffening rate).
NCOEF = 6

#: Status codes of a step kernel.
OK, DIVERGED, TOO_LARGE, NOT_PD, SINGULAR = 0, 1, 2, 3, 4

_jit = njit(cache=True, nogil=True)


# ---------------------------------------------------------------- the spring law, one branch
@_jit
def _tail(w, k0, beta):
    """One stiffening stage beyond its start, w >= 0 (rad) past it: (moment increment (N.m), stiffness
    (N.m/rad), energy increment beyond m_start w (J)) of a stage that starts with stiffness k0 and stiffens
    at the relative rate beta (1/N.m): beta <= 0 linear, k0 w; else expm1(beta k0 w) / beta, its stiffness
    k0 exp(beta k0 w), linear again once that has grown STIFFENING_GUARD times."""
    if beta <= 0.0:
        return k0 * w, k0, 0.5 * k0 * w * w
    b2 = beta * k0
    wg = _XG / b2
    x = b2 * min(w, wg)
    over = max(w - wg, 0.0)
    kg = k0 * STIFFENING_GUARD
    dm = math.expm1(x) / beta + kg * over
    de = (math.expm1(x) / b2 - min(w, wg)) / beta + _MG1 / beta * over + 0.5 * kg * over * over
    return dm, k0 * math.exp(x), de


@_jit
def branch(u, a, b, um, beta, ur=math.inf, br=0.0):
    """(moment m(u), stiffness dm/du) of one branch at rotation magnitude u >= 0:
    a (exp(b u) - 1) up to u_max; beyond it the second stage (`_tail` from k_end = a b exp(b u_max) at the
    rate beta: beta <= 0 linear); beyond ur (> u_max; inf: none) the end-of-range stage (`_tail` from the
    second stage's stiffness at ur, at the rate max(br, beta): it never stiffens more slowly than the
    second stage)."""
    if not u > um:  # first stage (also NaN u: the result is NaN)
        return a * math.expm1(b * u), a * b * math.exp(b * u)
    k_end = a * b * math.exp(b * um)
    m_end = a * math.expm1(b * um)
    if u > ur:
        dm2, k2, _ = _tail(ur - um, k_end, beta)
        dm3, k3, _ = _tail(u - ur, k2, max(br, beta))
        return m_end + dm2 + dm3, k3
    dm, k, _ = _tail(u - um, k_end, beta)
    return m_end + dm, k


@_jit
def branch_e(u, a, b, um, beta, ur=math.inf, br=0.0):
    """Elastic energy int_0^u m(s) ds (J) of one branch, the closed form of `branch`'s moment."""
    v = min(u, um)
    e = a * (math.expm1(b * v) / b - v)
    if not u > um:
        return e
    m_end = a * math.expm1(b * um)
    k_end = a * b * math.exp(b * um)
    w2 = min(u, ur) - um
    dm2, k2, de2 = _tail(w2, k_end, beta)
    e = e + m_end * w2 + de2
    if u > ur:
        w3 = u - ur
        _, _, de3 = _tail(w3, k2, max(br, beta))
        e = e + (m_end + dm2) * w3 + de3
    return e


@_jit
def branch_arrays(u, a, b, um, beta, ur, br, m, k):
    """`branch` elementwise on flat float64 arrays of one length; fills m and k."""
    for j in range(u.size):
        m[j], k[j] = branch(u[j], a[j], b[j], um[j], beta[j], ur[j], br[j])


@_jit
def energy_arrays(u, a, b, um, beta, ur, br, e):
    """`branch_e` elementwise on flat float64 arrays of one length; fills e."""
    for j in range(u.size):
        e[j] = branch_e(u[j], a[j], b[j], um[j], beta[j], ur[j], br[j])


@_jit
def joint_torque_stack(theta, omega, coef, c, km, ref, tone, w, ct, tau, dtau):
    """`joint_torque` for a stack of runs: theta, omega, tau, dtau (N, nn); coef (N, 2, NCOEF, nn); c, km (N,);
    ref, tone, w, ct (N, nn)."""
    for r in range(theta.shape[0]):
        joint_torque_w(theta[r], omega[r], coef[r], c[r], km[r], ref[r], tone[r], w[r], ct[r], tau[r], dtau[r])


@_jit
def joint_torque(theta, omega, coef, c, km, ref, tone, tau, dtau):
    """One run's joint torques on the upper bodies plus the tone (N.m) into tau, dtau/dtheta (N.m/rad)
    into dtau: tau = -sign(theta) m(|theta|) - c omega - km (theta - ref) + tone. coef (2, NCOEF, nn): the
    branch coefficients (a, b, u_max, beta, ur, br) of extension [0] and flexion [1]; c (N.m.s/rad) and km (N.m/rad)
    this instant's damping and muscle stiffness. dtau/domega is -c. (`joint_torque_w` with every
    coordinate a rotation: w = 1, ct = 0.)"""
    joint_torque_w(theta, omega, coef, c, km, ref, tone, np.ones(theta.size), np.zeros(theta.size), tau, dtau)


@_jit
def joint_torque_w(theta, omega, coef, c, km, ref, tone, w, ct, tau, dtau):
    """`joint_torque` for coordinates of two kinds: the generalised forces on the upper bodies plus the tone
    (N.m or N) into tau, their derivative by the coordinate into dtau: tau = -sign(theta) m(|theta|)
    - (w c + ct) omega - w km (theta - ref) + tone, with w (nn,) each coordinate's share in the damping c
    and the muscle stiffness km (1 for the rotations, 0 for the translational coordinates of
    hn_pin.translation) and ct (nn,) its own constant damping (0 for the rotations, N.s/m for a
    translation). dtau/domega is -(w c + ct)."""
    for j in range(theta.size):
        th = theta[j]
        s = 1 if th >= 0.0 else 0
        m, k = branch(abs(th), coef[s, 0, j], coef[s, 1, j], coef[s, 2, j], coef[s, 3, j], coef[s, 4, j],
                      coef[s, 5, j])
        tau[j] = (-m if s == 1 else m) - (c * w[j] + ct[j]) * omega[j] - km * w[j] * (th - ref[j]) + tone[j]
        dtau[j] = -(k + km * w[j])


# ---------------------------------------------------------------- small dense linear algebra
@_jit
def cholesky_upper(M, off, L):
    """Cholesky factor L (lower, L L^T = A) of the symmetric positive definite block A = M[off:, off:],
    reading only its upper triangle (as Pinocchio's CRBA fills it). False if A is not positive definite."""
    n = L.shape[0]
    for j in range(n):
        s = M[off + j, off + j]
        for p in range(j):
            s -= L[j, p] * L[j, p]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            s = M[off + j, off + i]
            for p in range(j):
                s -= L[i, p] * L[j, p]
            L[i, j] = s / d
    return True


@_jit
def cholesky_solve(L, x):
    """Solve L L^T z = x in place (x of length n)."""
    n = L.shape[0]
    for i in range(n):
        s = x[i]
        for p in range(i):
            s -= L[i, p] * x[p]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for p in range(i + 1, n):
            s -= L[p, i] * x[p]
        x[i] = s / L[i, i]


@_jit
def invert(A, out, work):
    """out = A^-1 by Gauss-Jordan elimination with partial pivoting (A, out, work: n x n; A untouched).
    False if A is singular to working precision."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            work[i, j] = A[i, j]
            out[i, j] = 1.0 if i == j else 0.0
    for c in range(n):
        p = c
        big = abs(work[c, c])
        for r in range(c + 1, n):
            if abs(work[r, c]) > big:
                big, p = abs(work[r, c]), r
        if not big > 0.0:
            return False
        if p != c:
            for j in range(n):
                work[c, j], work[p, j] = work[p, j], work[c, j]
                out[c, j], out[p, j] = out[p, j], out[c, j]
        d = 1.0 / work[c, c]
        for j in range(n):
            work[c, j] *= d
            out[c, j] *= d
        for r in range(n):
            if r != c:
                f = work[r, c]
                if f != 0.0:
                    for j in range(n):
                        work[r, j] -= f * work[c, j]
                        out[r, j] -= f * out[c, j]
    return True


# ---------------------------------------------------------------- tabulated curves (hn_pin.millard's tables)
@_jit
def _hermite_cell(table, x, x0, h, n):
    """The interval i of a table (hn_pin.millard.make_table) that holds x (between its first and last node),
    x's fraction t across it, and the interval's end values y0, y1 and slopes d0, d1."""
    s = (x - x0) / h
    i = int(s)
    if i > n - 2:
        i = n - 2
    return i, s - i, table[3 + i], table[4 + i], table[3 + n + i], table[4 + n + i]


@_jit
def hermite(table, x):
    """(y, dy/dx) of a table from hn_pin.millard.make_table at x: cubic Hermite between nodes, linear continuation
    with the end value and slope outside."""
    x0 = table[0]
    h = table[1]
    n = int(table[2])
    if x <= x0:
        d = table[3 + n]
        return table[3] + d * (x - x0), d
    xe = x0 + h * (n - 1)
    if x >= xe:
        d = table[3 + 2 * n - 1]
        return table[3 + n - 1] + d * (x - xe), d
    i, t, y0, y1, d0, d1 = _hermite_cell(table, x, x0, h, n)
    t2 = t * t
    t3 = t2 * t
    y = (2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + t) * h * d0 + (3 * t2 - 2 * t3) * y1 + (t3 - t2) * h * d1
    dy = ((6 * t2 - 6 * t) * y0 + (6 * t - 6 * t2) * y1) / h + (3 * t2 - 4 * t + 1) * d0 + (3 * t2 - 2 * t) * d1
    return y, dy


@_jit
def hermite_integral(table, x):
    """The exact integral from the table's first node to x of the interpolant `hermite` evaluates
    (including its linear continuations; negative for x below the first node)."""
    x0 = table[0]
    h = table[1]
    n = int(table[2])
    if x <= x0:
        w = x - x0
        return table[3] * w + 0.5 * table[3 + n] * w * w
    xe = x0 + h * (n - 1)
    if x >= xe:
        w = x - xe
        return table[3 + 3 * n - 1] + table[3 + n - 1] * w + 0.5 * table[3 + 2 * n - 1] * w * w
    i, t, y0, y1, d0, d1 = _hermite_cell(table, x, x0, h, n)
    t2 = t * t
    t3 = t2 * t
    t4 = t3 * t
    part = h * (y0 * (t - t3 + 0.5 * t4) + y1 * (t3 - 0.5 * t4)) \
        + h * h * (d0 * (0.5 * t2 - 2.0 * t3 / 3.0 + 0.25 * t4) + d1 * (0.25 * t4 - t3 / 3.0))
    return table[3 + 2 * n + i] + part


@_jit
def hermite_many(table, xs):
    """`hermite` at every element of the 1-D array xs: (ys, dys)."""
    ys = np.empty(xs.size)
    ds = np.empty(xs.size)
    for k in range(xs.size):
        ys[k], ds[k] = hermite(table, xs[k])
    return ys, ds


@_jit
def hermite_integral_many(table, xs):
    """`hermite_integral` at every element of the 1-D array xs."""
    out = np.empty(xs.size)
    for k in range(xs.size):
        out[k] = hermite_integral(table, xs[k])
    return out


# ---------------------------------------------------------------- force elements beyond the joint laws
# (hn_pin.forces): the head-chest contact and the muscles act on points of the bodies, so they need the
# chain's kinematics. Their data are two flat arrays per run, built by hn_pin.forces.Forces.kernel_data:
# xi (int64) a header of counts and offsets (the XI_* indices below) then integer tables; xf (float64) the
# parameters at the offsets the header gives, then the run's state (the muscles' activations and feedback
# history). Everything is in the T1 frame: the forces depend on the neck's coordinates only.
XI_NN, XI_HEAD, XI_CONTACT, XI_NM, XI_OKIN, XI_OCON = range(6)
# The muscles (hn_pin.muscles): their count is xi[XI_NM]; xi offsets of the points' frames (XI_OPF, one int per
# point: the coordinate whose frame carries the point's body, -1 for T1) and of the muscles' first points
# (XI_OMST, nm + 1 ints); xf offsets of the muscles' parameters (XI_OMUS, MP floats each), the points (XI_OPTS,
# x, y, z each), the three Hermite tables (XI_OFL active force-length, XI_OFV force-velocity, XI_OFP passive
# force-length), the activations (XI_OACT: nm now, then nm next), the feedback signals of the state last
# evaluated (XI_OSIG), their history (XI_OHIST, XI_NHIST entries), the control (XI_OCTL, CTL floats), the
# signals at rest (XI_OINIT) and the muscles' outputs (XI_OMOUT: per muscle force, fibre length and velocity);
# the activation mode (XI_MODE: 0 none, 1 passive (activation 0), 2 active), the delays in steps (XI_DV
# vestibular, XI_DL stretch).
(XI_NP, XI_OPF, XI_OMST, XI_OMUS, XI_OPTS, XI_OFL, XI_OFV, XI_OFP, XI_MODE, XI_OACT, XI_OSIG, XI_OHIST, XI_NHIST,
 XI_DV, XI_DL, XI_OCTL, XI_OINIT, XI_OMOUT) = range(6, 24)
#: Length of xi's header.
XI_HEADER = 32
#: Floats per muscle (xi[XI_OMUS]): its force scale F (N: max isometric force times the number of muscles it
#: stands for, 2 for a left-right pair), optimal fibre length, tendon slack length, the fibre's width
#: l_opt sin(pennation at l_opt) (m), its maximum velocity v_max l_opt (m/s), fibre damping (1), its role in the
#: vestibular reflex (+1 flexor, -1 extensor, 0 neither), its activation at rest, its fibre length at rest (m)
#: and the number of muscles it stands for.
MP = 10
(M_F, M_LOPT, M_LTS, M_H, M_VMAX, M_BETA, M_ROLE, M_A0, M_LREF, M_COUNT) = range(MP)
#: Floats of the control block (xi[XI_OCTL]): vestibular gains on the head's pitch error (1/rad) and rate
#: (s/rad), stretch gains on the fibre strain (1) and its rate (s), activation and deactivation time
#: constants (s), the step (s), the minimum activation (1), the head's pitch in space at rest (rad), the
#: reflex's ceiling (1; the most excitation the reflex adds above rest, for the run's stimulus: hn_pin.muscles).
CTL = 10
(C_KANG, C_KRATE, C_KLEN, C_KVEL, C_TACT, C_TDEACT, C_DT, C_AMIN, C_HREF, C_AMP) = range(CTL)
#: Floats per neck coordinate in the kinematics block (xi[XI_OKIN]): the joint's kind (0 revolute about y,
#: 1 prismatic along the parent frame's x, 2 along its z), its placement in the parent's frame (x, z, pitch).
KIN = 4
#: Floats of the contact block (xi[XI_OCON]): the chin's centre (x, z) in the head's frame, its radius, the
#: surface's three points (x, z) in T1's (sternum_bottom, sternum_top, neck_front: the chest segment from the
#: first to the second, the neck-front segment from the second to the third), the law's stiffness, exponent
#: and damping, the tissue thickness and the bone stiffness (0: no bone stage).
CON = 14
#: The contact's segments (hn_pin.contact): 0 the chest (sternum), 1 the front of the neck's root.
NSEG = 2
#: contact_state's summary of a state (for hn_pin.channels), floats: the magnitude of the total force on the
#: chin (N), each segment's penetration (m), the total force's direction (x, z; 0 apart), each segment's force
#: (N), 0, the chin centre (x, z) in the T1 frame (m).
CONTACT_OUT = 10
#: Columns of chain_frames' frames: x, z, pitch and the pitch's cosine and sine.
FR = 5


@_jit
def chain_frames(q, xf, xi, frames, axes):
    """The neck's frames in the T1 frame: frames[k] = (x, z, pitch, cos pitch, sin pitch) of coordinate k's
    frame after its own motion (m, rad; FR columns: the points on a frame share its turn), axes[k] = (kind,
    a, b): for a revolute joint (0, x, z) its centre, for a prismatic one (1, x, z) its unit direction. Each
    coordinate's frame is its parent's (k - 1; T1 for k = 0) moved by the joint's placement, then by the
    joint."""
    nn = xi[XI_NN]
    o = xi[XI_OKIN]
    x, z, phi = 0.0, 0.0, 0.0
    for k in range(nn):
        kind, tx, tz, th0 = xf[o + KIN * k], xf[o + KIN * k + 1], xf[o + KIN * k + 2], xf[o + KIN * k + 3]
        c, s = math.cos(phi), math.sin(phi)
        x += c * tx + s * tz
        z += -s * tx + c * tz
        phi += th0
        if kind == 0.0:
            axes[k, 0], axes[k, 1], axes[k, 2] = 0.0, x, z
            phi += q[k]
        else:
            c, s = math.cos(phi), math.sin(phi)
            dx, dz = (c, -s) if kind == 1.0 else (s, c)
            axes[k, 0], axes[k, 1], axes[k, 2] = 1.0, dx, dz
            x += dx * q[k]
            z += dz * q[k]
        frames[k, 0], frames[k, 1], frames[k, 2] = x, z, phi
        frames[k, 3], frames[k, 4] = math.cos(phi), math.sin(phi)


@_jit
def point_jacobian(f, px, pz, frames, axes, p, J):
    """A point at (px, pz) in frame f's body (f = -1: T1): its position p (x, z) in the T1 frame and the
    columns J (2, nn) of dp/dq (zero for the coordinates above f)."""
    point_position(f, px, pz, frames, p)
    for k in range(J.shape[1]):
        if k > f:  # also every coordinate for f = -1 (T1)
            J[0, k] = J[1, k] = 0.0
        elif axes[k, 0] == 0.0:  # e_y x (p - centre)
            J[0, k] = p[1] - axes[k, 2]
            J[1, k] = -(p[0] - axes[k, 1])
        else:
            J[0, k], J[1, k] = axes[k, 1], axes[k, 2]


@_jit
def contact_state(q, v, xf, xi, frames, axes, out, seg, nJ):
    """The head-chest contact at (q, v) (hn_pin.contact): the chin's sphere against each segment of the
    surface (the chest, then the front of the neck's root), each its own Hunt-Crossley element, their forces
    added. seg (NSEG, 7): per segment (force F (N), penetration delta (m), its rate (m/s), normal (x, z) from
    the segment to the chin centre, dF/ddelta (N/m), dF/ddelta_dot (N.s/m)), zeros apart; nJ (NSEG, nn) = n .
    dC/dq (m/rad or 1), the normal component of the chin centre's Jacobian; out (CONTACT_OUT,) the summary.
    Needs chain_frames at q."""
    nn = xi[XI_NN]
    o = xi[XI_OCON]
    p = np.empty(2)
    J = np.empty((2, nn))
    point_jacobian(xi[XI_HEAD], xf[o], xf[o + 1], frames, axes, p, J)
    r = xf[o + 2]
    k, ex, dmp, th, kb = xf[o + 9], xf[o + 10], xf[o + 11], xf[o + 12], xf[o + 13]
    for i in range(out.size):
        out[i] = 0.0
    out[8], out[9] = p[0], p[1]
    fx = fz = 0.0
    for e in range(NSEG):
        for i in range(7):
            seg[e, i] = 0.0
        for j in range(nn):
            nJ[e, j] = 0.0
        ax, az, bx, bz = xf[o + 3 + 2 * e], xf[o + 4 + 2 * e], xf[o + 5 + 2 * e], xf[o + 6 + 2 * e]
        dx, dz = bx - ax, bz - az
        s = ((p[0] - ax) * dx + (p[1] - az) * dz) / (dx * dx + dz * dz)
        s = min(1.0, max(0.0, s))
        ex_, ez_ = p[0] - (ax + s * dx), p[1] - (az + s * dz)
        dist = math.sqrt(ex_ * ex_ + ez_ * ez_)
        if not dist < r or dist <= 0.0:
            continue
        nx, nz = ex_ / dist, ez_ / dist
        for j in range(nn):
            nJ[e, j] = nx * J[0, j] + nz * J[1, j]
        delta = r - dist
        rate = 0.0
        for j in range(nn):
            rate -= nJ[e, j] * v[j]
        spring = k * delta ** ex
        stiff = ex * k * delta ** (ex - 1.0)  # d spring / d delta
        if kb > 0.0 and delta > th:           # the bone stage: the soft tissue between them compressed
            spring += kb * (delta - th) ** ex
            stiff += ex * kb * (delta - th) ** (ex - 1.0)
        f = spring * (1.0 + dmp * rate)
        seg[e, 1], seg[e, 2], seg[e, 3], seg[e, 4] = delta, rate, nx, nz
        out[1 + e] = delta
        if f > 0.0:
            seg[e, 0] = f
            seg[e, 5] = stiff * (1.0 + dmp * rate)
            seg[e, 6] = spring * dmp
            out[5 + e] = f
            fx += f * nx
            fz += f * nz
    mag = math.sqrt(fx * fx + fz * fz)
    if mag > 0.0:
        out[0], out[3], out[4] = mag, fx / mag, fz / mag


@_jit
def point_position(f, px, pz, frames, p):
    """A point at (px, pz) in frame f's body (f = -1: T1): its position p (x, z) in the T1 frame."""
    if f < 0:
        p[0], p[1] = px, pz
        return
    c, s = frames[f, 3], frames[f, 4]
    p[0] = frames[f, 0] + c * px + s * pz
    p[1] = frames[f, 1] - s * px + c * pz


@_jit
def muscle_path(m, xf, xi, frames, axes, g, pa, pb):
    """Muscle m's path length (m) through its points and its derivative g = dl/dq (nn,) (m/rad, 1), its
    points on the frames of chain_frames (pa, pb (2,): work arrays). The lateral offsets (y) of a segment's
    ends count in its length; the sagittal motion moves x and z only. A segment's length changes only with
    the coordinates between its two ends' frames (a joint below both moves it rigidly): for those, with u the
    segment's direction and p the end beyond the joint, d|segment|/dq_j = u . (e_y x (p - centre_j)) for a
    revolute joint, u . direction_j for a prismatic one."""
    nn = g.size
    opf, omst, opt = xi[XI_OPF], xi[XI_OMST], xi[XI_OPTS]
    k0, k1 = xi[omst + m], xi[omst + m + 1]
    for j in range(nn):
        g[j] = 0.0
    length = 0.0
    fa = xi[opf + k0]
    point_position(fa, xf[opt + 3 * k0], xf[opt + 3 * k0 + 2], frames, pa)
    ya = xf[opt + 3 * k0 + 1]
    for k in range(k0 + 1, k1):
        fb = xi[opf + k]
        point_position(fb, xf[opt + 3 * k], xf[opt + 3 * k + 2], frames, pb)
        yb = xf[opt + 3 * k + 1]
        dx, dy, dz = pb[0] - pa[0], yb - ya, pb[1] - pa[1]
        seg = math.sqrt(dx * dx + dy * dy + dz * dz)
        length += seg
        if seg > 0.0 and fa != fb:
            ux, uz = dx / seg, dz / seg
            if fb > fa:
                lo, hi, px, pz, sgn = fa, fb, pb[0], pb[1], 1.0
            else:
                lo, hi, px, pz, sgn = fb, fa, pa[0], pa[1], -1.0
            for j in range(lo + 1, hi + 1):
                if axes[j, 0] == 0.0:
                    g[j] += sgn * (ux * (pz - axes[j, 2]) - uz * (px - axes[j, 1]))
                else:
                    g[j] += sgn * (ux * axes[j, 1] + uz * axes[j, 2])
        pa[0], pa[1], ya, fa = pb[0], pb[1], yb, fb
    return length


@_jit
def _fibre(length, lts, h):
    """(fibre length (m), cos of the pennation) of a rigid-tendon muscle of path length `length`, tendon
    slack length lts and fibre width h (the fibre's projection on the path never below 1e-9 m)."""
    w = max(length - lts, 1e-9)
    lf = math.sqrt(w * w + h * h)
    return lf, w / lf


@_jit
def muscles_at(q, v, act, xf, xi, frames, axes, tau, Dq, Dv, jac, out):
    """The muscles (hn_pin.muscles) at neck state (q, v) with activations act (nm,): each a rigid-tendon Hill
    muscle (Millard et al. 2013's curves, tabulated) along its path of points, F_t = F (a f_L f_V + f_PE +
    beta v~) cos(pennation), 0 if that is negative; their generalised forces -F_t dl/dq into tau and, with
    jac, -dF_t/dl g g^T and -dF_t/dl_dot g g^T into Dq, Dv (g = dl/dq; the turning of the path and of the
    pennation left out: a W-method needs no exact Jacobian). out (nm, 3): per muscle the tendon force of one
    muscle (N), the fibre length (m) and velocity (m/s). Needs chain_frames at q."""
    nn, nm, om = xi[XI_NN], xi[XI_NM], xi[XI_OMUS]
    tfl, tfv, tfp = xf[xi[XI_OFL]:], xf[xi[XI_OFV]:], xf[xi[XI_OFP]:]
    g = np.empty(nn)
    pa, pb = np.empty(2), np.empty(2)
    for m in range(nm):
        b = om + MP * m
        F, lopt, lts, h, vml, beta = xf[b + M_F], xf[b + M_LOPT], xf[b + M_LTS], xf[b + M_H], xf[b + M_VMAX], xf[b + M_BETA]
        length = muscle_path(m, xf, xi, frames, axes, g, pa, pb)
        ldot = 0.0
        for j in range(nn):
            ldot += g[j] * v[j]
        lf, cosa = _fibre(length, lts, h)
        vf = cosa * ldot
        lt, vt = lf / lopt, vf / vml
        fl, dfl = hermite(tfl, lt)
        fv, dfv = hermite(tfv, vt)
        fp, dfp = hermite(tfp, lt)
        a = act[m]
        ff = a * fl * fv + fp + beta * vt
        ft = F * ff * cosa if ff > 0.0 else 0.0
        for j in range(nn):
            tau[j] -= ft * g[j]
        if jac and ff > 0.0:
            kl = F * (a * dfl * fv + dfp) * cosa * cosa / lopt
            kv = F * (a * fl * dfv + beta) * cosa * cosa / vml
            for i in range(nn):
                for j in range(nn):
                    Dq[i, j] -= kl * g[i] * g[j]
                    Dv[i, j] -= kv * g[i] * g[j]
        out[m, 0], out[m, 1], out[m, 2] = ft / xf[b + M_COUNT], lf, vf


@_jit
def muscle_control(i, pitch_t1, rate_t1, xf, xi):
    """The muscles' activations at the step's end (xf's next activations) from those at its start, their
    excitations held over the step (first-order activation dynamics, OpenSim's Millard2012 model: time
    constant t_act (0.5 + 1.5 a) while rising, t_deact / (0.5 + 1.5 a) while falling, solved exactly over the
    step at the start's value), after recording the signals of the state at step i (xf's last signals, the
    head's pitch and rate relative to T1 turned into space with T1's pitch_t1, rate_t1) in the history. The
    excitation: the rest activation, plus the vestibular reflex (the head's pitch error and rate in space a
    delay ago, times the gains, on the extensors for a flexing head and the flexors for an extending one),
    plus the stretch reflex (the muscle's own fibre strain beyond its rest length and its lengthening rate a
    delay ago, times the gains), within [a_min, 1]; with a reflex ceiling A < 1 (C_AMP, a weaker stimulus:
    hn_pin.muscles) the reflex's part above rest at most A. Passive or no muscles: nothing to do."""
    nm = xi[XI_NM]
    if nm == 0 or xi[XI_MODE] != 2:
        return
    ns = 2 + 2 * nm
    H = xi[XI_NHIST]
    sig, hist = xf[xi[XI_OSIG]:xi[XI_OSIG] + ns], xi[XI_OHIST]
    row = hist + (i % H) * ns
    xf[row] = sig[0] + pitch_t1
    xf[row + 1] = sig[1] + rate_t1
    for k in range(2, ns):
        xf[row + k] = sig[k]
    iv, il = i - xi[XI_DV], i - xi[XI_DL]
    rv = hist + (iv % H) * ns if iv >= 0 else xi[XI_OINIT]
    rl = hist + (il % H) * ns if il >= 0 else xi[XI_OINIT]
    ctl, om, oa = xi[XI_OCTL], xi[XI_OMUS], xi[XI_OACT]
    cmd = xf[ctl + C_KANG] * (xf[rv] - xf[ctl + C_HREF]) + xf[ctl + C_KRATE] * xf[rv + 1]
    amin, dt, amp = xf[ctl + C_AMIN], xf[ctl + C_DT], xf[ctl + C_AMP]
    for m in range(nm):
        b = om + MP * m
        role = xf[b + M_ROLE]
        u = xf[b + M_A0]
        if role < 0.0 and cmd > 0.0:
            u += cmd
        elif role > 0.0 and cmd < 0.0:
            u -= cmd
        strain = (xf[rl + 2 + m] - xf[b + M_LREF]) / xf[b + M_LOPT]
        if strain > 0.0:
            u += xf[ctl + C_KLEN] * strain
        rate = xf[rl + 2 + nm + m] / xf[b + M_LOPT]
        if rate > 0.0:
            u += xf[ctl + C_KVEL] * rate
        if u - xf[b + M_A0] > amp:   # a weaker stimulus's reflex: its excitation above rest at most its ceiling
            u = xf[b + M_A0] + amp
        u = min(1.0, max(amin, u))
        a = xf[oa + m]
        tc = xf[ctl + C_TACT] * (0.5 + 1.5 * a) if u > a else xf[ctl + C_TDEACT] / (0.5 + 1.5 * a)
        xf[oa + nm + m] = u + (a - u) * math.exp(-dt / tc)


@_jit
def muscle_advance(xf, xi):
    """The step is taken: the next activations become the current ones."""
    nm = xi[XI_NM]
    if nm == 0 or xi[XI_MODE] != 2:
        return
    oa = xi[XI_OACT]
    for m in range(nm):
        xf[oa + m] = xf[oa + nm + m]


@_jit
def add_forces(q, v, xf, xi, tau, Dq, Dv, jac, slot=0):
    """Add the force elements of (xf, xi) (hn_pin.forces: the muscles, at their current (slot 0) or next
    (slot 1) activations, and the head-chest contact; none for the joint laws alone) at the neck state (q, v)
    (rad, rad/s; m, m/s for translations): their generalised forces into tau (nn,) and, with jac, their
    derivatives into Dq, Dv (nn, nn) (the contact's, each segment's: -dF/ddelta nJ nJ^T and -dF/ddelta_dot nJ nJ^T, the
    normal's turning left out: a W-method needs no exact Jacobian). At slot 0 the muscles' feedback signals
    of the state are left in xf (muscle_control records them)."""
    nn = xi[XI_NN]
    if xi[XI_CONTACT] == 0 and xi[XI_NM] == 0:
        return
    frames, axes = np.empty((nn, FR)), np.empty((nn, 3))
    chain_frames(q, xf, xi, frames, axes)
    nm = xi[XI_NM]
    if nm > 0:
        oa, om = xi[XI_OACT] + slot * nm, xi[XI_OMOUT]
        out = xf[om:om + 3 * nm].reshape((nm, 3))
        muscles_at(q, v, xf[oa:oa + nm], xf, xi, frames, axes, tau, Dq, Dv, jac, out)
        if slot == 0:  # the feedback signals of this state: the head's pitch and rate relative to T1, the fibres
            os_ = xi[XI_OSIG]
            xf[os_] = frames[xi[XI_HEAD], 2]
            rate = 0.0
            for k in range(nn):
                if xf[xi[XI_OKIN] + KIN * k] == 0.0:
                    rate += v[k]
            xf[os_ + 1] = rate
            for m in range(nm):
                xf[os_ + 2 + m] = out[m, 1]
                xf[os_ + 2 + nm + m] = out[m, 2]
    if xi[XI_CONTACT] != 0:
        out, seg, nJ = np.empty(CONTACT_OUT), np.empty((NSEG, 7)), np.empty((NSEG, nn))
        contact_state(q, v, xf, xi, frames, axes, out, seg, nJ)
        for e in range(NSEG):
            f = seg[e, 0]
            if f > 0.0:
                for j in range(nn):
                    tau[j] += f * nJ[e, j]
                if jac:
                    for i in range(nn):
                        for j in range(nn):
                            Dq[i, j] -= seg[e, 5] * nJ[e, i] * nJ[e, j]
                            Dv[i, j] -= seg[e, 6] * nJ[e, i] * nJ[e, j]


@_jit
def contact_history(Q, V, xf, xi, out, seg):
    """contact_state at every row of Q, V (n, nn): its summary out (n, CONTACT_OUT) (for hn_pin.channels) and
    each segment's element seg (n, NSEG, 7)."""
    nn = xi[XI_NN]
    frames, axes, nJ = np.empty((nn, FR)), np.empty((nn, 3)), np.empty((NSEG, nn))
    for i in range(Q.shape[0]):
        chain_frames(Q[i], xf, xi, frames, axes)
        contact_state(Q[i], V[i], xf, xi, frames, axes, out[i], seg[i], nJ)


@_jit
def forces_history(Q, V, A, xf, xi, tau):
    """add_forces' generalised forces at every row of Q, V (n, nn), the muscles at activations A (n, nm),
    into tau (n, nn) (added). xf's current activations are overwritten."""
    nn, nm = xi[XI_NN], xi[XI_NM]
    d = np.empty((nn, nn))
    oa = xi[XI_OACT]
    for i in range(Q.shape[0]):
        for m in range(nm):
            xf[oa + m] = A[i, m]
        add_forces(Q[i], V[i], xf, xi, tau[i], d, d, False, 0)


@_jit
def muscle_history(Q, V, A, xf, xi, out):
    """muscles_at at every row of Q, V (n, nn) with activations A (n, nm): out (n, nm, 3) (for
    hn_pin.channels)."""
    nn = xi[XI_NN]
    frames, axes = np.empty((nn, FR)), np.empty((nn, 3))
    tau, d = np.empty(nn), np.empty((nn, nn))
    for i in range(Q.shape[0]):
        chain_frames(Q[i], xf, xi, frames, axes)
        muscles_at(Q[i], V[i], A[i], xf, xi, frames, axes, tau, d, d, False, out[i])


@_jit
def muscle_points(Q, xf, xi, out):
    """The muscles' path points in the T1 frame at every row of Q (n, nn): out (n, n_points, 3) (x, y, z; m)
    (for the playback)."""
    nn, npts, opf, opt = xi[XI_NN], xi[XI_NP], xi[XI_OPF], xi[XI_OPTS]
    frames, axes = np.empty((nn, FR)), np.empty((nn, 3))
    p = np.empty(2)
    for i in range(Q.shape[0]):
        chain_frames(Q[i], xf, xi, frames, axes)
        for k in range(npts):
            point_position(xi[opf + k], xf[opt + 3 * k], xf[opt + 3 * k + 2], frames, p)
            out[i, k, 0], out[i, k, 1], out[i, k, 2] = p[0], xf[opt + 3 * k + 1], p[1]


@_jit
def muscle_energy(q, xf, xi):
    """The muscles' passive elastic energy (J) at q: per muscle F l_opt times the integral of the tabulated
    passive force-length curve up to its normalised fibre length (the potential of its passive tendon force
    F f_PE cos(pennation), since dl_f/dl = cos(pennation) for a fibre of constant width; the fibre damping
    and the active force are not conservative)."""
    nn, nm, om = xi[XI_NN], xi[XI_NM], xi[XI_OMUS]
    tfp = xf[xi[XI_OFP]:]
    frames, axes = np.empty((nn, FR)), np.empty((nn, 3))
    chain_frames(q, xf, xi, frames, axes)
    g, pa, pb = np.empty(nn), np.empty(2), np.empty(2)
    e = 0.0
    for m in range(nm):
        b = om + MP * m
        length = muscle_path(m, xf, xi, frames, axes, g, pa, pb)
        lf, _ = _fibre(length, xf[b + M_LTS], xf[b + M_H])
        e += xf[b + M_F] * xf[b + M_LOPT] * hermite_integral(tfp, lf / xf[b + M_LOPT])
    return e


@_jit
def muscle_statics(q, xf, xi, G, Fa, Fp, L):
    """At rest in posture q: each muscle's dl/dq into G (nm, nn), its tendon force per unit activation Fa
    (nm,) and passive force Fp (nm,) (N, for all the muscles it stands for), its fibre length L (nm,) (m)
    (for the muscle tone's static optimisation and the reflexes' rest lengths, hn_pin.muscles)."""
    nn, nm, om = xi[XI_NN], xi[XI_NM], xi[XI_OMUS]
    tfl, tfp = xf[xi[XI_OFL]:], xf[xi[XI_OFP]:]
    frames, axes = np.empty((nn, FR)), np.empty((nn, 3))
    chain_frames(q, xf, xi, frames, axes)
    pa, pb = np.empty(2), np.empty(2)
    fv0, _ = hermite(xf[xi[XI_OFV]:], 0.0)
    for m in range(nm):
        b = om + MP * m
        length = muscle_path(m, xf, xi, frames, axes, G[m], pa, pb)
        lf, cosa = _fibre(length, xf[b + M_LTS], xf[b + M_H])
        lt = lf / xf[b + M_LOPT]
        Fa[m] = xf[b + M_F] * hermite(tfl, lt)[0] * fv0 * cosa
        Fp[m] = xf[b + M_F] * max(hermite(tfp, lt)[0], 0.0) * cosa
        L[m] = lf


# ---------------------------------------------------------------- one run's ROS2 pieces
# Workspace of one run: vec (NVEC, 2 nn) rows, mat (NMAT, nn, nn) matrices.
Y, Y2, F, K1, K2, TAU, DQ, AN, DV = range(9)
NVEC = 9
CHOL, AQ, S, SINV, WORK, DQM, DVM = range(7)
NMAT = 7


@_jit
def accel(h, M, nb, y, coef, c, km, rt, xf, xi, jac, vec, mat, slot=0):
    """Neck accelerations a_n = M_nn^-1 (tau_n - h_n) into vec[AN, :nn] at state y = (q_n, v_n) (rad,
    rad/s), h the RNEA with the base acceleration and zero neck acceleration, M CRBA's matrix (upper
    triangle); rt (4, nn) the rows ref, tone, w, ct of `joint_torque`; (xf, xi) the force elements beyond
    the joint laws (`add_forces`, the muscles at activation slot 0 current or 1 next). The Cholesky factor
    into mat[CHOL], tau into vec[TAU] and, with jac, the
    derivatives dtau/dq_n, dtau/dv_n into mat[DQM], mat[DVM] (the joint laws' diagonal plus the elements').
    False if M_nn is not positive definite."""
    nn = mat.shape[1]
    tau, dq, an, dv = vec[TAU], vec[DQ], vec[AN], vec[DV]
    w, ct = rt[2], rt[3]
    joint_torque_w(y[:nn], y[nn:], coef, c, km, rt[0], rt[1], w, ct, tau, dq)
    for j in range(nn):
        dv[j] = -(c * w[j] + ct[j])
    Dq, Dv = mat[DQM], mat[DVM]
    if jac:
        for i in range(nn):
            for j in range(nn):
                Dq[i, j] = dq[j] if i == j else 0.0
                Dv[i, j] = dv[j] if i == j else 0.0
    add_forces(y[:nn], y[nn:], xf, xi, tau, Dq, Dv, jac, slot)
    if not cholesky_upper(M, nb, mat[CHOL]):
        return False
    for j in range(nn):
        an[j] = tau[j] - h[nb + j]
    cholesky_solve(mat[CHOL], an[:nn])
    return True


@_jit
def jacobian_blocks(dtau_dq, dtau_dv, nb, vec, mat):
    """After `accel(jac=True)` at the same state: A_q = da_n/dq_n into mat[AQ] and A_v = da_n/dv_n into
    mat[S], from Pinocchio's RNEA derivatives at (q, v, [a_b, a_n]) and the forces' derivatives (mat[DQM],
    mat[DVM]): A = M_nn^-1 (dtau/d(q_n, v_n) - dRNEA_n/d(q_n, v_n))."""
    nn = mat.shape[1]
    L, Aq, Av = mat[CHOL], mat[AQ], mat[S]
    Dq, Dv = mat[DQM], mat[DVM]
    col = np.empty(nn)
    for j in range(nn):
        for i in range(nn):
            col[i] = Dq[i, j] - dtau_dq[nb + i, nb + j]
        cholesky_solve(L, col)
        Aq[:, j] = col
        for i in range(nn):
            col[i] = Dv[i, j] - dtau_dv[nb + i, nb + j]
        cholesky_solve(L, col)
        Av[:, j] = col


@_jit
def schur_inverse(gh, mat):
    """mat[S] (holding A_v) becomes S = I - gh A_v - gh^2 A_q, mat[SINV] its inverse. False if singular."""
    nn = mat.shape[1]
    Aq, Sm = mat[AQ], mat[S]
    g2 = gh * gh
    for i in range(nn):
        for j in range(nn):
            Sm[i, j] = (1.0 if i == j else 0.0) - gh * Sm[i, j] - g2 * Aq[i, j]
    return invert(Sm, mat[SINV], mat[WORK])


@_jit
def apply_w(f, gh, mat, k):
    """k = W^-1 f for J = [[0, I], [A_q, A_v]]: k_v = S^-1 (f_v + gh A_q f_q), k_q = f_q + gh k_v
    (f, k of length 2 nn, distinct arrays)."""
    nn = mat.shape[1]
    Aq, Sinv = mat[AQ], mat[SINV]
    for i in range(nn):
        s = f[nn + i]
        for j in range(nn):
            s += gh * Aq[i, j] * f[j]
        k[i] = s  # r, for now
    for i in range(nn):
        s = 0.0
        for j in range(nn):
            s += Sinv[i, j] * k[j]
        k[nn + i] = s
    for i in range(nn):
        k[i] = f[i] + gh * k[nn + i]


@_jit
def set_state(base, i, y, nb, q, v, a):
    """The full model's (q, v, a) at grid time i and neck state y: base (3, n_t, nb) its prescribed q, v, a;
    the neck acceleration 0 (RNEA then gives h_n plus the base coupling)."""
    nn = y.size // 2
    for j in range(nb):
        q[j], v[j], a[j] = base[0, i, j], base[1, i, j], base[2, i, j]
    for j in range(nn):
        q[nb + j], v[nb + j], a[nb + j] = y[j], y[nn + j], 0.0


@_jit
def stage1(h, M, i, nb, base, coef, prof, rt, xf, xi, vec, mat, q, v, a, jac, dt, gh):
    """First ROS2 stage at grid time i, state vec[Y] (the full (q, v, a) already set to it, h = RNEA,
    M = CRBA there): f1 = (v_n, a_n) into vec[F] (a_n also stays in vec[AN]). With jac, a's neck part is
    set to a_n for the RNEA derivatives and the stage stops there (call `stage1_jacobian` next); else
    k1 = W^-1 f1, y2 = y + h k1 and the full state set to (i + 1, y2) for the second stage's Pinocchio
    calls. Returns a status code."""
    nn = mat.shape[1]
    y, f = vec[Y], vec[F]
    if not accel(h, M, nb, y, coef, prof[i, 0], prof[i, 1], rt, xf, xi, jac, vec, mat, 0):
        return NOT_PD
    muscle_control(i, q[nb - 1], v[nb - 1], xf, xi)  # the activations at t + h, from this state's signals
    an = vec[AN]
    for j in range(nn):
        f[j], f[nn + j] = y[nn + j], an[j]
    if jac:
        for j in range(nn):
            a[nb + j] = an[j]
        return OK
    _second_state(i, nb, base, vec, mat, q, v, a, dt, gh)
    return OK


@_jit
def _second_state(i, nb, base, vec, mat, q, v, a, dt, gh):
    y, y2, k1 = vec[Y], vec[Y2], vec[K1]
    apply_w(vec[F], gh, mat, k1)
    for j in range(y.size):
        y2[j] = y[j] + dt * k1[j]
    set_state(base, i + 1, y2, nb, q, v, a)


@_jit
def stage1_jacobian(dtau_dq, dtau_dv, i, nb, base, prof, vec, mat, q, v, a, dt, gh):
    """A Jacobian step's rest of the first stage, after `stage1(jac=True)` and the RNEA derivatives there:
    the Jacobian and S^-1 (`jacobian_blocks`, `schur_inverse`), then k1, y2 and the second stage's state as `stage1`."""
    jacobian_blocks(dtau_dq, dtau_dv, nb, vec, mat)
    if not schur_inverse(gh, mat):
        return SINGULAR
    _second_state(i, nb, base, vec, mat, q, v, a, dt, gh)
    return OK


@_jit
def stage2(h, M, i, nb, base, coef, prof, rt, xf, xi, vec, mat, q, v, a, dt, gh, max_state, max_angle, max_error, err):
    """Second ROS2 stage (h, M at (i + 1, y2)): k2 = W^-1 (f(t + h, y2) - 2 k1), y <- y + h/2 (3 k1 + k2),
    the local error estimate h/2 |k1_q + k2_q|_max into err[0] (the largest so far in err[1]), and the full
    state set to (i + 1, y) for the next step. Returns DIVERGED (a state component not finite or beyond
    max_state, a joint angle beyond max_angle), TOO_LARGE (err > max_error), NOT_PD or OK."""
    nn = mat.shape[1]
    y, y2, f, k1, k2 = vec[Y], vec[Y2], vec[F], vec[K1], vec[K2]
    if not accel(h, M, nb, y2, coef, prof[i + 1, 0], prof[i + 1, 1], rt, xf, xi, False, vec, mat, 1):
        return NOT_PD
    an = vec[AN]
    for j in range(nn):
        f[j] = y2[nn + j] - 2.0 * k1[j]
        f[nn + j] = an[j] - 2.0 * k1[nn + j]
    apply_w(f, gh, mat, k2)
    hh = 0.5 * dt
    e = 0.0
    for j in range(2 * nn):
        y[j] = y[j] + hh * (3.0 * k1[j] + k2[j])
    for j in range(nn):
        d = abs(k1[j] + k2[j])
        if d > e or d != d:
            e = d
    e = hh * e
    err[0] = e
    if e > err[1]:
        err[1] = e
    set_state(base, i + 1, y, nb, q, v, a)
    muscle_advance(xf, xi)
    for j in range(2 * nn):
        if not abs(y[j]) < max_state:
            return DIVERGED
    for j in range(nn):
        if not abs(y[j]) < max_angle:
            return DIVERGED
    if not e <= max_error:
        return TOO_LARGE
    return OK


# ---------------------------------------------------------------- a stack of runs (hn_pin.batch)
# Per run r of N: coef[r], prof[r] (N, n_t, 2), rt[r], XF[r], XI[r], vec[r], mat[r], err[r] as for one run, base[bidx[r]]
# its T1 motion (base (n_bases, 3, n_t, nb)): each a contiguous block. The runs still integrating are act
# (indices into N); their full model states are the rows k of Q, V, A (len(act), nv), H[k] their RNEA
# (H (len(act), nv)), Ms[k] their CRBA; status[k] each one's status code.
@_jit
def batch_stage1(H, Ms, i, nb, base, bidx, coef, prof, rt, XF, XI, vec, mat, act, Q, V, A, jac, dt, gh, status):
    """`stage1` for every run of act."""
    for k in range(act.size):
        r = act[k]
        status[k] = stage1(H[k], Ms[k], i, nb, base[bidx[r]], coef[r], prof[r], rt[r], XF[r], XI[r], vec[r], mat[r],
                           Q[k], V[k], A[k], jac, dt, gh)


@_jit
def batch_stage1_jacobian(DQ, DV, i, nb, base, bidx, prof, vec, mat, act, Q, V, A, dt, gh, status):
    """`stage1_jacobian` for every run of act; DQ[k], DV[k] the RNEA derivatives of run act[k]."""
    for k in range(act.size):
        r = act[k]
        status[k] = stage1_jacobian(DQ[k], DV[k], i, nb, base[bidx[r]], prof[r], vec[r], mat[r], Q[k], V[k], A[k],
                                    dt, gh)


@_jit
def batch_stage2(H, Ms, i, nb, base, bidx, coef, prof, rt, XF, XI, vec, mat, act, Q, V, A, dt, gh, max_state,
                 max_angle, max_error, err, status):
    """`stage2` for every run of act."""
    for k in range(act.size):
        r = act[k]
        status[k] = stage2(H[k], Ms[k], i, nb, base[bidx[r]], coef[r], prof[r], rt[r], XF[r], XI[r], vec[r], mat[r],
                           Q[k], V[k], A[k], dt, gh, max_state, max_angle, max_error, err[r])
