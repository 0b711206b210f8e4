"""What acts on the neck: the one seam between a parameter set and everything that evaluates forces.

The integrator (hn_pin.integrate), the batch engine (hn_pin.batch), the channels (hn_pin.channels), the
statics (hn_pin.statics) and, through them, the identification and the sweeps see one object per run,
:class:`Forces`: the generalised forces on the neck's coordinates of the model the run integrates, the sum
of its force elements, each chosen by the parameter file (and, for the contact, switched by the case):

- the joint laws (always): per coordinate a nonlinear spring, the damping c(t) and the lumped active neck's
  muscle stiffness k(t) (hn_pin.passive), on the rotations and, for a set with a ``[translation]`` section,
  on the two translational coordinates per level of hn_pin.translation's model (:class:`TranslationalJoints`);
- the head-chest contact (hn_pin.contact), when the case says ``chin_chest_contact``: the set's own
  ``contact`` law, or the body's default (hn_pin/params/contact.toml).

The compiled kernels read the joint laws from hn_pin.passive.TorqueTable (one table per run on its time
grid) and the other elements from two flat arrays, :meth:`Forces.kernel_data` (their layout is
hn_pin.kernels' XI_* header: the chain's kinematics relative to T1, then each element's parameters). Units:
SI; the coordinates' generalised forces are N.m for rotations, N for translations.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from . import kernels as K
from .errors import UserError
from .model import LANDMARKS as CONTACT_FRAMES, HeadNeck
from .contact import load_contact_file
from .passive import PARAMS_DIR, PassiveJoints, SpringLaws, branch_energy, branch_moment
from .translation import model_for

__all__ = ["ForceError", "Forces", "TranslationalJoints", "extended", "stack_kernel_data"]


class ForceError(UserError):
    """A force element asked of a run that cannot have it (a contact law or landmark missing)."""


# ---------------------------------------------------------------- the laws of all 24 coordinates
@dataclass(frozen=True, eq=False)
class TranslationalJoints(PassiveJoints):
    """A parameter set's laws on every coordinate of the translational model's neck (the 24 coordinates
    of hn_pin.translation.translational_model, per level x, z, rotation): the rotations' laws, damping c(t)
    and muscle stiffness as in the set; the translations' linear springs and dampers of its
    hn_pin.translation.Translation. `rot` (8,): the rotations' coordinate indices, `trans` (8, 2) the
    translations'."""

    rot: np.ndarray = None
    trans: np.ndarray = None

    def rate_weights(self):
        n = len(self.joint_names)
        w, ct = np.zeros(n), np.zeros(n)
        w[self.rot] = 1.0
        ct[self.trans[:, 0]], ct[self.trans[:, 1]] = self.translation.c_shear, self.translation.c_axial
        return w, ct

    def torque(self, t, theta, omega):
        """Generalised forces on the upper bodies (N.m for the rotations, N for the translations) and their
        diagonal derivatives, the formula of hn_pin.kernels.joint_torque_w."""
        theta, omega = np.asarray(theta, float), np.asarray(omega, float)
        s, *c = self.springs._branches(theta)
        m, k = branch_moment(np.abs(theta), *c)
        w, ct = self.rate_weights()
        cw = np.asarray(self.damping_law(t), float) * w + ct  # t a scalar or (n, 1): the shapes broadcast
        tau = -s * m - cw * omega
        if self.muscle is not None:
            kw = np.asarray(self.muscle_stiffness(t), float) * w
            tau = tau - kw * (theta - self.reference())
            k = k + kw
        return tau, -k, np.broadcast_to(-cw, theta.shape).copy()

    def elastic_energy(self, theta, t: float = 0.0) -> float:
        """The springs' energy (J, rotations and translations) plus the muscle spring's on the rotations."""
        theta = np.asarray(theta, float)
        _, *c = self.springs._branches(theta)
        e = float(np.sum(branch_energy(np.abs(theta), *c)))
        if self.muscle is not None:
            d = (theta - self.reference())[self.rot]
            e += 0.5 * float(self.muscle_stiffness(t)) * float(np.sum(d * d))
        return e


def extended(passive: PassiveJoints, hn_t: HeadNeck) -> TranslationalJoints:
    """The 24-coordinate laws (:class:`TranslationalJoints`) of a set with a [translation] section on the
    translational model hn_t (its muscles' reference posture carried over to the rotations)."""
    tr = passive.translation
    levels = np.asarray(hn_t.levels, dtype=np.int64)
    n = 3 * len(levels)
    rot, trans = levels[:, 2], levels[:, :2]
    sp = passive.springs
    cols = {k: np.zeros(n) for k in ("af", "bf", "theta_f", "ae", "be", "theta_e", "beta_f", "beta_e",
                                     "tested_f", "tested_e", "beta_rom_f", "beta_rom_e")}
    cols["rom_f"], cols["rom_e"] = np.full(n, np.inf), np.full(n, np.inf)
    for k in cols:
        cols[k][rot] = getattr(sp, k)
    for (ix, iz) in trans:  # linear: a = k, b = 1, u_max = 0 (the branch is then k u)
        cols["af"][ix], cols["ae"][ix] = tr.anterior, tr.posterior
        cols["af"][iz], cols["ae"][iz] = tr.tension, tr.compression
        cols["bf"][[ix, iz]] = cols["be"][[ix, iz]] = 1.0
    names, laws, rms = [""] * n, ["linear"] * n, np.full(n, np.nan)
    for j, name in enumerate(sp.joint_names):
        names[rot[j]], names[trans[j, 0]], names[trans[j, 1]] = name, name + "_x", name + "_z"
        laws[rot[j]] = sp.laws[j]
        rms[rot[j]] = sp.rms_error[j]
    springs = SpringLaws(tuple(names), tuple(laws), cols["af"], cols["bf"], cols["theta_f"], cols["ae"], cols["be"],
                         cols["theta_e"], rms_error=rms, beta_f=cols["beta_f"], beta_e=cols["beta_e"],
                         tested_f=cols["tested_f"], tested_e=cols["tested_e"], rom_f=cols["rom_f"], rom_e=cols["rom_e"],
                         beta_rom_f=cols["beta_rom_f"], beta_rom_e=cols["beta_rom_e"])
    ref = None
    if passive.theta_ref is not None:
        ref = np.zeros(n)
        ref[rot] = passive.theta_ref
    return TranslationalJoints(springs, passive.damping_law, passive.source, passive.muscle, ref,
                               translation=tr, rot=rot, trans=trans, contact=passive.contact)


# ---------------------------------------------------------------- the seam
#: N.m: the muscle tone's static optimisation weighs a joint torque of this size (left to the seed's
#: constant joint torques) as much as one muscle at full activation: min sum(a^2) + sum((tau_joint / it)^2).
#: At 0.1 N.m the muscles take all but a few hundredths of a N.m, where they can without co-contracting hard.
TONE_TORQUE = 0.1
#: The head-chest contact law of a run whose parameter set names none: the human body's, not the neck's
#: (hn_pin/params/contact.toml; a set's own `contact` replaces it).
DEFAULT_CONTACT = PARAMS_DIR / "contact.toml"


def default_contact():
    """The contact law of DEFAULT_CONTACT (read once per process)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load_contact_file(DEFAULT_CONTACT)
    return _DEFAULT


_DEFAULT = None
_KIND = {"JointModelRY": 0.0, "JointModelPX": 1.0, "JointModelPZ": 2.0}


def _planar(M, what) -> tuple[float, float, float]:
    """(x, z, pitch) of a placement that is a rotation about y; ForceError otherwise."""
    R = M.rotation
    th = float(np.arctan2(R[0, 2], R[0, 0]))
    c, s = np.cos(th), np.sin(th)
    if not np.allclose(R, [[c, 0, s], [0, 1, 0], [-s, 0, c]], rtol=0, atol=1e-12) or abs(M.translation[1]) > 1e-12:
        raise ForceError(f"{what} is not in the sagittal plane (a rotation about y and an x-z offset); the force "
                         "elements' planar kinematics do not apply")
    return float(M.translation[0]), float(M.translation[2]), th


@dataclass(frozen=True, eq=False)
class Forces:
    """The generalised forces on the neck coordinates of one run (see the module docstring): the model it
    integrates (`hn`), the joint laws on every one of its coordinates (`joints`: a PassiveJoints, or
    TranslationalJoints on hn_pin.translation's model; None only to probe the muscles' geometry, which
    reads no joint law) and the optional force elements (`contact`: a hn_pin.contact.Contact, or None)."""

    hn: HeadNeck
    joints: PassiveJoints
    contact: object | None = None
    muscles: object | None = None

    @classmethod
    def of(cls, passive: PassiveJoints, hn: HeadNeck, contact: bool = False, muscles: str = "active") -> "Forces":
        """The forces of the parameter set `passive` on the model it runs on (hn, or its translational
        variant for a set with a [translation] section), with the head-chest contact if `contact` (the
        set's contact law, or DEFAULT_CONTACT's; ForceError if the model lacks the landmarks)."""
        if isinstance(passive, Forces):
            return passive
        hn_run = model_for(passive, hn)
        joints = passive if hn_run is hn or isinstance(passive, TranslationalJoints) else extended(passive, hn_run)
        law = None
        if contact:
            law = getattr(passive, "contact", None) or default_contact()
            missing = [f for f in CONTACT_FRAMES if f not in hn.frames]
            if missing:
                raise ForceError(f"{hn.urdf}: the head-chest contact needs the frames {', '.join(CONTACT_FRAMES)} "
                                 f"(urdf/hn50m.toml [landmarks]); missing: {', '.join(missing)}")
        mus = None
        control = getattr(passive, "muscles", None)
        if control is not None and muscles != "none":
            from .muscles import Muscles
            mus = Muscles(control, muscles)
        return cls(hn_run, joints, law, mus)

    @property
    def source(self) -> str:
        return getattr(self.joints, "source", "")

    @property
    def nn(self) -> int:
        return self.hn.nn

    def with_reference(self, theta0) -> "Forces":
        """A copy whose joint laws' muscle stiffness acts about theta0 (PassiveJoints.with_reference)."""
        return replace(self, joints=self.joints.with_reference(theta0))

    def at_rest(self, q0, tone: bool = True) -> "Forces":
        """A copy set up for a run starting at rest in the full configuration q0: the lumped muscle
        stiffness about q0's neck angles (with_reference) and the muscles' rest fibre lengths, the head's
        rest pitch in space and their rest activations (hn_pin.muscles: with `tone`, active muscles and
        [muscles] tone = "muscles", the static optimisation; else a_min + cocontraction; 0 when passive)."""
        nb = self.hn.nb
        q0 = np.asarray(q0, float)
        out = self.with_reference(q0[nb:])
        mus = out.muscles
        if mus is None:
            return out
        from scipy.optimize import lsq_linear
        import pinocchio as pin

        probe = replace(out, muscles=replace(mus, rest_activation=None, rest_length=None))
        G, Fa, Fp, L = probe.muscle_statics(q0[nb:])
        lb = mus.data.defaults.minimum_activation + mus.control.cocontraction
        a = np.zeros(len(L)) if mus.mode == "passive" else np.full(len(L), lb)
        if mus.mode == "active" and tone and mus.control.tone == "muscles":
            g = pin.computeGeneralizedGravity(self.hn.model, self.hn.data(), q0)[nb:]
            tau_j = np.asarray(out.joints.torque(0.0, q0[nb:], np.zeros(self.hn.nn))[0], float)
            B = -(G * Fa[:, None]).T  # joint torque per unit activation of each muscle (nn, nm)
            c = g - tau_j + G.T @ Fp   # what the activations must carry beyond the passive fibres
            # least sum of squared activations plus squared joint-torque tone in units of TONE_TORQUE: the
            # muscles carry the posture where they can at low activations, the seed's joint torques the rest
            w = 1.0 / TONE_TORQUE
            sol = lsq_linear(np.vstack([w * B, np.eye(len(L))]), np.concatenate([w * c, np.zeros(len(L))]),
                             bounds=(np.full(len(L), lb), np.ones(len(L))), method="bvls", tol=1e-12)
            a = sol.x
        head = q0[2] + self._pitch_rel_t1(q0[nb:])
        return replace(out, muscles=replace(mus, rest_activation=a, rest_length=L, head_rest=float(head)))

    def _pitch_rel_t1(self, qn) -> float:
        """The head's pitch relative to T1 (rad) at neck angles qn: every rotation's placement and angle."""
        model, nb = self.hn.model, self.hn.nb
        th = 0.0
        for k, j in enumerate(range(nb + 1, model.njoints)):
            th += _planar(model.jointPlacements[j], "a placement")[2]
            if model.joints[j].shortname() == "JointModelRY":
                th += qn[k]
        return th

    # -- the compiled kernels' data ---------------------------------------------------------------------
    @property
    def kernel_data(self) -> tuple[np.ndarray, np.ndarray]:
        """(xf, xi) at the default step (1e-4 s; :meth:`kernel_arrays`)."""
        return self.kernel_arrays(1e-4)

    def kernel_arrays(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(xf, xi): the force elements beyond the joint laws as hn_pin.kernels.add_forces reads them, for a
        run of step dt (s: the muscles' delays and activation step), a fresh copy (xf holds the run's state:
        the muscles' activations and feedback history)."""
        key = round(float(dt), 15)
        hit = self._kernel_cache.get(key)
        if hit is None:
            hit = self._kernel_cache[key] = self._build_kernel_arrays(dt)
        return hit[0].copy(), hit[1]

    @cached_property
    def _kernel_cache(self) -> dict:
        return {}

    def _build_kernel_arrays(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        model, nb, nn = self.hn.model, self.hn.nb, self.hn.nn
        xi = np.zeros(K.XI_HEADER, dtype=np.int64)
        xf = []
        xi[K.XI_NN] = nn
        if self.contact is None and self.muscles is None:  # the joint laws alone: nothing for add_forces
            return np.zeros(0), xi
        xi[K.XI_OKIN] = 0
        for j in range(nb + 1, model.njoints):
            kind = _KIND.get(model.joints[j].shortname())
            if kind is None:
                raise ForceError(f"joint {model.names[j]} is a {model.joints[j].shortname()}; the force elements' "
                                 "kinematics take revolute joints about y and prismatic joints along x or z")
            xf += [kind, *_planar(model.jointPlacements[j], f"joint {model.names[j]}'s placement")]
        head = model.joints[model.njoints - 1].idx_v - nb  # the chain's top body, the head
        xi[K.XI_HEAD] = head
        if self.contact is not None:
            xi[K.XI_CONTACT] = 1
            xi[K.XI_OCON] = len(xf)
            fr = {n: model.frames[self.hn.frames[n]] for n in CONTACT_FRAMES}
            if fr["chin"].parentJoint != model.njoints - 1:
                raise ForceError("frame chin is not on the head; the contact's chin must be")
            for n in CONTACT_FRAMES[1:]:
                if fr[n].parentJoint != nb:
                    raise ForceError(f"frame {n} is not on T1; the contact's chest and neck front must be")
            pts = {n: _planar(f.placement, f"frame {n}'s placement")[:2] for n, f in fr.items()}
            c = self.contact
            xf += [*pts["chin"], c.chin_radius, *pts["sternum_bottom"], *pts["sternum_top"], *pts["neck_front"],
                   c.stiffness, c.exponent, c.damping, c.tissue_thickness, c.bone_stiffness]
        tail = []
        if self.muscles is not None:
            from .muscles import body_frames
            frames, starts = self.muscles.append_kernel_data(self.hn, xf, xi, body_frames(self.hn), dt)
            xi[K.XI_OPF] = K.XI_HEADER
            xi[K.XI_OMST] = K.XI_HEADER + len(frames)
            tail = frames + starts
        return np.ascontiguousarray(xf, dtype=float), np.concatenate([xi, np.asarray(tail, dtype=np.int64)])

    def muscle_statics(self, qn):
        """(G (nm, nn) dl/dq, Fa (nm,) force per unit activation, Fp (nm,) passive force, L (nm,) fibre
        length) of the kernels' muscles at rest in neck posture qn (hn_pin.kernels.muscle_statics)."""
        xf, xi = self.kernel_data
        nm = int(xi[K.XI_NM])
        G, Fa, Fp, L = np.zeros((nm, self.hn.nn)), np.zeros(nm), np.zeros(nm), np.zeros(nm)
        K.muscle_statics(np.ascontiguousarray(qn, float), xf, xi, G, Fa, Fp, L)
        return G, Fa, Fp, L

    def muscle_states(self, Q, V, A) -> np.ndarray:
        """(n, nm, 3): per sample (rows of Q, V (n, nn), activations A (n, nm)) and muscle, one muscle's tendon
        force (N), fibre length (m) and fibre velocity (m/s) (hn_pin.kernels.muscle_history)."""
        xf, xi = self.kernel_data
        nm = int(xi[K.XI_NM])
        out = np.zeros((len(Q), nm, 3))
        K.muscle_history(np.ascontiguousarray(Q, float), np.ascontiguousarray(V, float),
                         np.ascontiguousarray(A, float), xf, xi, out)
        return out

    # -- evaluations --------------------------------------------------------------------------------------
    def torque(self, t: float, qn, vn):
        """(tau (nn,), dtau/dq (nn, nn), dtau/dv (nn, nn)) at time t (s) and neck state (qn, vn): the joint
        laws' (with their diagonal derivatives) plus the other elements' (hn_pin.kernels.add_forces)."""
        tau, dq, dv = self.joints.torque(t, qn, vn)
        Dq, Dv = np.diag(np.asarray(dq, float)), np.diag(np.broadcast_to(np.asarray(dv, float), np.shape(tau)))
        tau = np.array(tau, float)
        xf, xi = self.kernel_data
        K.add_forces(np.ascontiguousarray(qn, float), np.ascontiguousarray(vn, float), xf, xi, tau, Dq, Dv, True)
        return tau, Dq, Dv

    def torques(self, t, Q, V, A=None) -> np.ndarray:
        """The generalised forces (n, nn) at times t (n,) and states Q, V (n, nn), in one call of each law;
        A (n, nm): the muscles' activations at those samples (default: their rest activations)."""
        t = np.asarray(t, float)
        Q, V = np.ascontiguousarray(Q, float), np.ascontiguousarray(V, float)
        try:
            tau = np.array(self.joints.torque(t[:, None], Q, V)[0], float)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"the joint laws {self.source or self.joints!r} do not take an array of times (as "
                            f"hn_pin.passive.Damping does): {exc}") from None
        xf, xi = self.kernel_data
        nm = int(xi[K.XI_NM])
        if nm and A is None:
            A = np.broadcast_to(xf[xi[K.XI_OACT]:xi[K.XI_OACT] + nm], (len(Q), nm))
        K.forces_history(Q, V, np.ascontiguousarray(np.zeros((len(Q), 0)) if A is None else A, float), xf, xi, tau)
        return tau

    def contact_states(self, Q, V) -> np.ndarray:
        """(n, K.CONTACT_OUT) hn_pin.kernels.contact_state's summary at each row of Q, V (zeros without a
        contact): 0 the total force's magnitude (N), 1 and 2 the chest's and the neck front's penetration (m),
        3 and 4 the total force's direction (x, z), 5 and 6 the two segments' forces (N), 8 and 9 the chin
        centre (x, z) (m), in the T1 frame."""
        return self._contact_history(Q, V)[0]

    def contact_segments(self, Q, V) -> np.ndarray:
        """(n, K.NSEG, 7) each segment's element (hn_pin.kernels.contact_state's seg: force (N), penetration
        (m), its rate (m/s), normal (x, z) in the T1 frame, dF/ddelta, dF/ddelta_dot) at each row of Q, V;
        segment 0 the chest, 1 the neck front."""
        return self._contact_history(Q, V)[1]

    def _contact_history(self, Q, V):
        Q, V = np.ascontiguousarray(Q, float), np.ascontiguousarray(V, float)
        out, seg = np.zeros((len(Q), K.CONTACT_OUT)), np.zeros((len(Q), K.NSEG, 7))
        if self.contact is not None:
            xf, xi = self.kernel_data
            K.contact_history(Q, V, xf, xi, out, seg)
        return out, seg

    def contact_energy(self, Q, states=None) -> np.ndarray:
        """(n,) the contact's elastic energy (J) at each row of Q: each segment's element's, added (states:
        contact_states of Q, if the caller has them)."""
        if self.contact is None:
            return np.zeros(len(Q))
        st = self.contact_states(Q, np.zeros_like(np.asarray(Q, float))) if states is None else states
        return self.contact.energy(st[:, 1]) + self.contact.energy(st[:, 2])

    def potential(self, qn, t: float = 0.0) -> float:
        """The elastic energy (J) at qn: the joint laws' (PassiveJoints.elastic_energy at time t) plus the
        contact's and the muscles' passive fibres'."""
        e = float(self.joints.elastic_energy(qn, t))
        if self.contact is not None:
            e += float(self.contact_energy(np.asarray(qn, float)[None])[0])
        return e + self.muscle_energy(qn)

    def muscle_energy(self, qn) -> float:
        """The muscles' passive elastic energy (J) at qn (hn_pin.kernels.muscle_energy); 0 without."""
        if self.muscles is None:
            return 0.0
        xf, xi = self.kernel_data
        return float(K.muscle_energy(np.ascontiguousarray(qn, float), xf, xi))

    def overlay(self, q_full, act=None) -> dict:
        """What the playback draws beside the bodies, at configurations q_full (n, nq; base and neck): for
        muscles, "muscles" = (segments (n, n_seg, 2, 3) ground positions (m), activations (n, n_seg)) with
        act (n, nm) the run's (0 without); for a contact, "contact" = (chin centre (n, 3), force on the head
        (n, 3) N), both in the ground frame, at zero velocity (the damping's part left out)."""
        q_full = np.asarray(q_full, float)
        nb = self.hn.nb
        Q = np.ascontiguousarray(q_full[:, nb:])
        pitch, ox, oz = q_full[:, 2], q_full[:, 0], q_full[:, 1]
        c, s = np.cos(pitch)[:, None], np.sin(pitch)[:, None]
        to_ground = lambda x, z: (ox[:, None] + c * x + s * z, oz[:, None] - s * x + c * z)  # noqa: E731
        out = {}
        xf, xi = self.kernel_data
        if self.muscles is not None:
            npts, nm = int(xi[K.XI_NP]), int(xi[K.XI_NM])
            P = np.zeros((len(Q), npts, 3))
            K.muscle_points(Q, xf, xi, P)
            gx, gz = to_ground(P[..., 0], P[..., 2])
            P = np.stack([gx, P[..., 1], gz], axis=-1)
            starts = xi[int(xi[K.XI_OMST]):int(xi[K.XI_OMST]) + nm + 1]
            seg = [(k, m) for m in range(nm) for k in range(int(starts[m]), int(starts[m + 1]) - 1)]
            ends = np.array([[k, k + 1] for k, _ in seg])
            a = np.zeros((len(Q), nm)) if act is None else np.asarray(act, float)
            out["muscles"] = (P[:, ends], a[:, [m for _, m in seg]])
        if self.contact is not None:
            st = self.contact_states(Q, np.zeros_like(Q))
            cx, cz = to_ground(st[:, 8:9], st[:, 9:10])
            fx, fz = (c * (st[:, 0:1] * st[:, 3:4]) + s * (st[:, 0:1] * st[:, 4:5]),
                      -s * (st[:, 0:1] * st[:, 3:4]) + c * (st[:, 0:1] * st[:, 4:5]))
            z = np.zeros((len(Q), 1))
            out["contact"] = (np.hstack([cx, z, cz]), np.hstack([fx, z, fz]))
        return out

    def contact_wrench(self, Q, V):
        """The contact's force on the head in the T1 frame, (n, 2) (x, z) (N), and the chin centre it acts
        through (n, 2) (m, T1 frame)."""
        s = self.contact_states(Q, V)
        return s[:, 0:1] * s[:, 3:5], s[:, 8:10]


def stack_kernel_data(forces, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(XF (N, Lf), XI (N, Li)): the kernel data (Forces.kernel_arrays at step dt) of a sequence of Forces,
    one row per run, padded to the longest (hn_pin.batch's lockstep: hn_pin.kernels' batch stages read row r
    for run r)."""
    data = [f.kernel_arrays(dt) for f in forces]
    XF = np.zeros((len(data), max(len(d[0]) for d in data)))
    XI = np.zeros((len(data), max(len(d[1]) for d in data)), dtype=np.int64)
    for r, (xf, xi) in enumerate(data):
        XF[r, :len(xf)], XI[r, :len(xi)] = xf, xi
    return XF, XI
