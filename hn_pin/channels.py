"""The model's output channels: names in the style of ISO/TS 13499 (ISO-MME) channel codes, units, frames.

A code has 16 characters: test object and position `11`, main location (4: HEAD, NECK, THSP for T1, MODL
for whole-model quantities), fine locations 1-2 (4: CG00 centre of gravity, OC00 occipital condyles, UP00 /
LO00 upper (OC) / lower (C7-T1) neck, T100 T1's origin, a level like C7T1 from hn_pin.names), fine location 3
(2: the reference frame, GR ground, T1 the T1 frame, LC the body's own local frame, 00 none), physical
dimension (2: DS displacement, AN angle, AV angular velocity, AC acceleration, AA angular acceleration, FO
force, MO moment, EN energy), direction (X, Y, Z, R resultant, or a letter for energies) and filter class
(0: unfiltered model output).

Signs: x anterior, z up, rotations about +y flexion-positive. Displacements (DS) are from the position at
t = 0. Neck loads are the force and moment the upper body exerts on the lower one at the joint centre,
in the upper body's frame: Fz > 0 tension, Fx > 0 the upper body drives the lower one anteriorly, My > 0
flexion. Fz and My read as an SAE J211 neck load cell does; Fx is the opposite of J211's (J211 reports the
lower part's load on the upper one in x forward, z down axes), so in a rear impact's retraction, where the
neck pushes the head forward, hn-pin's Fx < 0.

T1 reaction loads (THSP T100 T1 FO/MO): the force and moment the neck (C7, and through it everything above)
exerts on T1, about T1's origin, in the T1 frame: the lower neck load moved to T1's origin and turned into
T1's axes, with the same signs. Fz > 0 tension (the neck pulls T1 up along T1's z), Fx > 0 the neck drives
T1 anteriorly (along T1's x), My > 0 flexion (the moment about +y the neck puts on T1: at rest, the weight of
a head and neck whose centre of gravity lies anterior of T1's origin gives My > 0, Fz < 0).
:func:`transfer_t1_load` moves them to a load cell at a point given in the T1 frame.

One registry, :data:`REGISTRY`: every channel's code, description, unit, short name and computation
together. :data:`CHANNELS` (code -> (description, unit), the CSV's column order) and :data:`C` (short name
-> code) derive from it. :func:`compute` evaluates the channels asked for on a whole trajectory at once,
as whole-array numpy: the kinematics and energies from the chain's geometry and inertias as Pinocchio's
model holds them (the chain is planar), the joint wrenches by Newton-Euler on the same kinematics (equal to
Pinocchio's RNEA at every joint, tested; with hn_pin.translation's compliance, one call of its parallel RNEA on
all samples), the neck accelerations from the integrator (Trajectory.a) or else one Pinocchio RNEA and CRBA per
sample.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Callable

import numpy as np
import pinocchio as pin

from .errors import UserError
from .names import LEVELS
from .planar import rotate_y

__all__ = ["C", "CHANNELS", "MUSCLE_CODE", "MUSCLE_LOCATION", "MUSCLE_QUANTITIES", "REGISTRY", "T1_LOAD", "Channel",
           "ChannelError", "compute", "describe", "is_muscle_code", "missing_muscle_code", "muscle_code",
           "muscle_codes", "transfer_t1_load"]


class ChannelError(UserError):
    """A channel code or a load-cell position that hn-pin cannot produce."""


@dataclass(frozen=True)
class Channel:
    """One output channel: its ISO-MME style `code`, `description`, SI `unit`, the function that computes it
    from the shared evaluation of a trajectory (`fn(ev) -> (n,) array`), the stages of that evaluation it
    needs (`needs`: "acc" neck accelerations, "pos" frame placements, "head_acc" the head CG's acceleration,
    "loads" joint wrenches, "energy" kinetic and gravitational energy), and an optional `short` name."""

    code: str
    description: str
    unit: str
    fn: Callable
    needs: frozenset = frozenset()
    short: str | None = None

    def __post_init__(self):
        c = self.code
        if len(c) != 16 or not c.startswith("11") or not c.endswith("0") or not c.isalnum() or c != c.upper():
            raise ValueError(f"channel code {c!r}: expected 16 upper-case characters, '11' ... '0' (ISO/TS 13499)")
        unknown = set(self.needs) - _STAGES
        if unknown:
            raise ValueError(f"channel {c}: unknown evaluation stages {sorted(unknown)}; expected {sorted(_STAGES)}")


_STAGES = {"acc", "pos", "head_acc", "loads", "energy", "contact"}
#: Stages that imply others: the head's acceleration and the joint wrenches need the neck accelerations.
_IMPLIES = {"head_acc": {"acc", "pos"}, "loads": {"acc"}, "energy": set(), "pos": set(), "acc": set(),
            "contact": set()}


def _code(location: str, frame: str, dimension: str, direction: str) -> str:
    """`11` + main and fine locations (8 characters) + frame (2) + dimension (2) + direction (1) + `0`."""
    return f"11{location}{frame}{dimension}{direction}0"


def _rel_t1(ev, p):
    """Points p (n, 3) in the ground frame -> relative to T1's origin, in the T1 frame (n, 3)."""
    return np.einsum("nji,nj->ni", ev.rot["t1"], p - ev.pos["t1"])


def _entries():
    P, A, H, L, E, Co = (frozenset(s) for s in ({"pos"}, {"acc"}, {"head_acc"}, {"loads"}, {"energy"}, {"contact"}))
    ch = Channel
    return (
        ch(_code("THSP0000", "GR", "DS", "X"), "T1 origin x displacement, ground frame", "m",
           lambda ev: ev.qb[:, 0], short="t1_x"),
        ch(_code("THSP0000", "GR", "DS", "Z"), "T1 origin z displacement, ground frame", "m",
           lambda ev: ev.qb[:, 1], short="t1_z"),
        ch(_code("THSP0000", "GR", "AN", "Y"), "T1 pitch (inclination), ground frame, flexion +", "rad",
           lambda ev: ev.qb[:, 2], short="t1_pitch"),
        ch(_code("THSP0000", "GR", "AC", "X"), "T1 origin x acceleration, ground frame", "m/s^2",
           lambda ev: ev.ab[:, 0]),
        ch(_code("THSP0000", "GR", "AC", "Z"), "T1 origin z acceleration, ground frame", "m/s^2",
           lambda ev: ev.ab[:, 1]),
        ch(_code("THSP0000", "GR", "AA", "Y"), "T1 angular acceleration about y", "rad/s^2",
           lambda ev: ev.ab[:, 2]),
        *(ch(_code(f"NECK{lv.code}", "00", "AN", "Y"),
             f"joint {lv.joint} rotation from the neutral posture, flexion +", "rad",
             (lambda k: lambda ev: ev.qn[:, k])(k), short=lv.joint) for k, lv in enumerate(LEVELS)),
        ch(_code("HEAD0000", "GR", "AN", "Y"), "head pitch, ground frame, flexion +", "rad",
           lambda ev: ev.head_pitch, short="head_pitch"),
        ch(_code("HEAD0000", "T1", "AN", "Y"), "head pitch relative to T1, flexion +", "rad",
           lambda ev: ev.head_pitch - ev.qb[:, 2], short="head_t1_angle"),
        ch(_code("HEAD0000", "GR", "AV", "Y"), "head angular velocity about y", "rad/s",
           lambda ev: ev.vb[:, 2] + ev.vn.sum(1), short="head_omega"),
        ch(_code("HEAD0000", "GR", "AA", "Y"), "head angular acceleration about y", "rad/s^2",
           lambda ev: ev.ab[:, 2] + ev.an.sum(1), A, short="head_alpha"),
        ch(_code("HEADCG00", "GR", "DS", "X"), "head CG x displacement, ground frame", "m",
           lambda ev: ev.pos["head_cg"][:, 0], P, short="head_x"),
        ch(_code("HEADCG00", "GR", "DS", "Z"), "head CG z displacement, ground frame", "m",
           lambda ev: ev.pos["head_cg"][:, 2], P, short="head_z"),
        ch(_code("HEADCG00", "T1", "DS", "X"), "head CG x displacement relative to T1, T1 frame", "m",
           lambda ev: _rel_t1(ev, ev.pos["head_cg"])[:, 0], P, short="head_t1_x"),
        ch(_code("HEADCG00", "T1", "DS", "Z"), "head CG z displacement relative to T1, T1 frame", "m",
           lambda ev: _rel_t1(ev, ev.pos["head_cg"])[:, 2], P, short="head_t1_z"),
        ch(_code("HEADOC00", "GR", "DS", "X"), "OC x displacement, ground frame", "m",
           lambda ev: ev.pos["oc"][:, 0], P, short="oc_x"),
        ch(_code("HEADOC00", "GR", "DS", "Z"), "OC z displacement, ground frame", "m",
           lambda ev: ev.pos["oc"][:, 2], P, short="oc_z"),
        ch(_code("HEADOC00", "T1", "DS", "X"), "OC x displacement relative to T1, T1 frame", "m",
           lambda ev: _rel_t1(ev, ev.pos["oc"])[:, 0], P, short="oc_t1_x"),
        ch(_code("HEADOC00", "T1", "DS", "Z"), "OC z displacement relative to T1, T1 frame", "m",
           lambda ev: _rel_t1(ev, ev.pos["oc"])[:, 2], P, short="oc_t1_z"),
        ch(_code("HEADCG00", "GR", "AC", "X"), "head CG x acceleration, ground frame", "m/s^2",
           lambda ev: ev.head_acc[:, 0], H, short="head_ax"),
        ch(_code("HEADCG00", "GR", "AC", "Z"), "head CG z acceleration, ground frame", "m/s^2",
           lambda ev: ev.head_acc[:, 2], H, short="head_az"),
        ch(_code("HEADCG00", "LC", "AC", "X"), "head CG x acceleration, head frame", "m/s^2",
           lambda ev: ev.head_acc_local[:, 0], H, short="head_ax_local"),
        ch(_code("HEADCG00", "LC", "AC", "Z"), "head CG z acceleration, head frame", "m/s^2",
           lambda ev: ev.head_acc_local[:, 2], H, short="head_az_local"),
        ch(_code("HEADCG00", "GR", "AC", "R"), "head CG resultant acceleration", "m/s^2",
           lambda ev: np.hypot(ev.head_acc[:, 0], ev.head_acc[:, 2]), H, short="head_ar"),
        ch(_code("NECKUP00", "LC", "FO", "X"), "upper neck (OC) shear force, head frame", "N",
           lambda ev: ev.wrench["upper"][:, 0], L, short="upper_fx"),
        ch(_code("NECKUP00", "LC", "FO", "Z"), "upper neck (OC) axial force, head frame, tension +", "N",
           lambda ev: ev.wrench["upper"][:, 1], L, short="upper_fz"),
        ch(_code("NECKUP00", "LC", "MO", "Y"), "upper neck (OC) moment, flexion +", "N.m",
           lambda ev: ev.wrench["upper"][:, 2], L, short="upper_my"),
        ch(_code("NECKLO00", "LC", "FO", "X"), "lower neck (C7-T1) shear force, C7 frame", "N",
           lambda ev: ev.wrench["lower"][:, 0], L, short="lower_fx"),
        ch(_code("NECKLO00", "LC", "FO", "Z"), "lower neck (C7-T1) axial force, C7 frame, tension +", "N",
           lambda ev: ev.wrench["lower"][:, 1], L, short="lower_fz"),
        ch(_code("NECKLO00", "LC", "MO", "Y"), "lower neck (C7-T1) moment, flexion +", "N.m",
           lambda ev: ev.wrench["lower"][:, 2], L, short="lower_my"),
        ch(_code("THSPT100", "T1", "FO", "X"), "neck force on T1 at T1's origin, T1 frame, x (+ anterior)", "N",
           lambda ev: ev.wrench["t1"][:, 0], L, short="t1_fx"),
        ch(_code("THSPT100", "T1", "FO", "Z"), "neck force on T1 at T1's origin, T1 frame, z (tension +)", "N",
           lambda ev: ev.wrench["t1"][:, 1], L, short="t1_fz"),
        ch(_code("THSPT100", "T1", "MO", "Y"), "neck moment on T1 about T1's origin, flexion +", "N.m",
           lambda ev: ev.wrench["t1"][:, 2], L, short="t1_my"),
        ch(_code("MODL0000", "00", "EN", "K"), "kinetic energy of C7..head", "J",
           lambda ev: ev.energy["kinetic"], E, short="kinetic_energy"),
        ch(_code("MODL0000", "00", "EN", "G"), "gravitational potential energy of C7..head", "J",
           lambda ev: ev.energy["gravity"], E, short="gravity_energy"),
        ch(_code("MODL0000", "00", "EN", "E"), "elastic energy of the joint springs", "J",
           lambda ev: ev.elastic_energy, short="elastic_energy"),
        ch(_code("HEADCHIN", "T1", "FO", "X"), "chin-chest contact force on the head, T1 frame, x (+ anterior)", "N",
           lambda ev: ev.contact[:, 0] * ev.contact[:, 3], Co, short="contact_fx"),
        ch(_code("HEADCHIN", "T1", "FO", "Z"), "chin-chest contact force on the head, T1 frame, z (+ up)", "N",
           lambda ev: ev.contact[:, 0] * ev.contact[:, 4], Co, short="contact_fz"),
        ch(_code("HEADCHIN", "00", "FO", "R"), "chin-chest contact normal force (0 apart)", "N",
           lambda ev: ev.contact[:, 0], Co, short="contact_force"),
        ch(_code("MODL0000", "00", "EN", "C"), "elastic energy of the chin-chest contact", "J",
           lambda ev: ev.contact_energy, Co, short="contact_energy"),
    )


#: Every channel, in the CSV's column order.
REGISTRY: tuple[Channel, ...] = _entries()
_BY_CODE = {c.code: c for c in REGISTRY}
if len(_BY_CODE) != len(REGISTRY):
    raise RuntimeError("hn_pin.channels: two channels share a code")

#: code -> (description, unit). The order is the CSV's column order.
CHANNELS: dict[str, tuple[str, str]] = {c.code: (c.description, c.unit) for c in REGISTRY}

#: Short names for the channels other modules use by meaning (neck joint angles by joint name, c3_c2).
C: dict[str, str] = {c.short: c.code for c in REGISTRY if c.short}

#: The T1 reaction-load channels by direction: {"FOX": code, "FOZ": code, "MOY": code}.
T1_LOAD = {"FOX": C["t1_fx"], "FOZ": C["t1_fz"], "MOY": C["t1_my"]}


def _rot_y(phi) -> np.ndarray:
    """(n, 3, 3) rotations R_y(phi) (frame to ground; phi rad, flexion +)."""
    c, s = np.cos(phi), np.sin(phi)
    R = np.zeros(np.shape(phi) + (3, 3))
    R[..., 0, 0], R[..., 0, 2], R[..., 1, 1], R[..., 2, 0], R[..., 2, 2] = c, s, 1.0, -s, c
    return R


def _turn(cs, x, z, back: bool = False):
    """rotate_y by the angle whose (cos, sin) is cs (back: by minus it), from the cosine and sine that
    _Planar.kinematics computed once per body: the same products and sums as hn_pin.planar.rotate_y."""
    c, s = cs
    if back:
        return c * x - s * z, s * x + c * z
    return c * x + s * z, -s * x + c * z


def _xz3(p) -> np.ndarray:
    """(n, 2) x-z vectors -> (n, 3) with y = 0 (the sagittal plane)."""
    out = np.zeros(p.shape[:-1] + (3,))
    out[..., 0], out[..., 2] = p[..., 0], p[..., 1]
    return out


class _Planar:
    """The chain's constant geometry and inertias as Pinocchio's model holds them (joint placements, frame
    placements, bodies' mass, centre of mass and inertia about y), for whole-array planar kinematics: the
    model is planar (base x, z prismatic and pitch, neck joints revolute about +y; placements rotated about
    y only: hn_pin.model checks the joints, this class the placements). Bodies: index -1 T1, 0..7 the neck
    joints' child bodies (C7 .. head). x-z vectors in the ground frame; angles about +y, flexion +."""

    def __init__(self, hn):
        model, nb = hn.model, hn.nb
        ids = [nb + 1 + k for k in range(hn.nn)] if hn.levels is None else list(hn.joint_ids.values())
        # the joint carrying each level's placement: the rotation, or the first prismatic joint before it
        # (hn_pin.translation's model: x, z along the lower body's joint frame, then the rotation)
        first = ids if hn.levels is None else [j - 2 for j in ids]

        def planar(M, what):
            R = M.rotation
            th = float(np.arctan2(R[0, 2], R[0, 0]))
            if not np.allclose(R, _rot_y(th), rtol=0, atol=1e-12):
                raise RuntimeError(f"hn_pin.channels: {what} is not a rotation about y; the planar kinematics "
                                   "do not apply")
            return np.array([M.translation[0], M.translation[2]]), th

        for j in range(1, nb + 1):
            t, th = planar(model.jointPlacements[j], f"joint {model.names[j]}'s placement")
            if np.any(t) or th:
                raise RuntimeError(f"hn_pin.channels: base joint {model.names[j]} has a placement offset; "
                                   "the planar kinematics expect none")
        pl = [planar(model.jointPlacements[j], f"joint {model.names[j]}'s placement") for j in first]
        for j in sorted(set(range(first[0], ids[-1] + 1)) - set(first)):
            t, th = planar(model.jointPlacements[j], f"joint {model.names[j]}'s placement")
            if np.any(t) or th:
                raise RuntimeError(f"hn_pin.channels: joint {model.names[j]} has a placement offset; the planar "
                                   "kinematics expect one only on each level's first joint")
        self.t = np.array([p[0] for p in pl])  # (8, 2)
        self.th0 = np.array([p[1] for p in pl])  # (8,)
        body = {nb: -1, **{j: k for k, j in enumerate(ids)}}
        self.frames = {}
        for name in ("t1", "head_cg", "oc"):
            fr = model.frames[hn.frames[name]]
            t, th = planar(fr.placement, f"frame {name}'s placement")
            self.frames[name] = (body[fr.parentJoint], t, th)
        self.mass = np.array([model.inertias[j].mass for j in ids])
        self.lever = np.array([[model.inertias[j].lever[0], model.inertias[j].lever[2]] for j in ids])
        self.iyy = np.array([model.inertias[j].inertia[1, 1] for j in ids])  # about the centre of mass
        self.g = np.array([model.gravity.linear[0], model.gravity.linear[2]])

    def kinematics(self, qb, vb, ab, qn, vn, an=None, trans=None) -> dict:
        """Each body's angle phi, rate w, angular acceleration al (n,) and origin position o, velocity vo,
        acceleration ao (n, 2), as lists indexed by body (-1 T1, 0..7 neck); al and ao only with an; cs
        each body's (cos phi, sin phi), computed once for every use (:func:`_turn`).
        trans: for hn_pin.translation's model, (d, dv, da) (n, 8, 2) each level's translation (m) along its
        lower body's joint frame and its rates (da None without an)."""
        phi, w, o, vo = [qb[:, 2]], [vb[:, 2]], [qb[:, :2]], [vb[:, :2]]
        al, ao = ([ab[:, 2]], [ab[:, :2]]) if an is not None else (None, None)
        cs = []
        for k in range(len(self.th0)):
            cs.append((np.cos(phi[-1]), np.sin(phi[-1])))
            r = np.stack(_turn(cs[-1], *self.t[k]), axis=-1)
            if trans is not None:  # the translation, along the lower body's joint frame (pitch psi)
                psi = phi[-1] + self.th0[k]
                r = r + np.stack(rotate_y(psi, trans[0][:, k, 0], trans[0][:, k, 1]), axis=-1)
                rv = np.stack(rotate_y(psi, trans[1][:, k, 0], trans[1][:, k, 1]), axis=-1)
            wr = np.stack([r[:, 1], -r[:, 0]], axis=-1)  # (0, 1, 0) x r, per unit rate
            o.append(o[-1] + r)
            vo.append(vo[-1] + w[-1][:, None] * wr + (rv if trans is not None else 0.0))
            if an is not None:
                ao.append(ao[-1] + al[-1][:, None] * wr - (w[-1] ** 2)[:, None] * r)
                if trans is not None:  # Coriolis and relative acceleration of the translation
                    ra = np.stack(rotate_y(psi, trans[2][:, k, 0], trans[2][:, k, 1]), axis=-1)
                    ao[-1] = ao[-1] + 2.0 * w[-1][:, None] * np.stack([rv[:, 1], -rv[:, 0]], axis=-1) + ra
                al.append(al[-1] + an[:, k])
            phi.append(phi[-1] + self.th0[k] + qn[:, k])
            w.append(w[-1] + vn[:, k])
        cs.append((np.cos(phi[-1]), np.sin(phi[-1])))
        # index -1 is T1: rotate the lists so that body k sits at k (0..7) and T1 at -1
        rot = lambda x: None if x is None else x[1:] + x[:1]  # noqa: E731
        return {"phi": rot(phi), "w": rot(w), "al": rot(al), "o": rot(o), "vo": rot(vo), "ao": rot(ao),
                "cs": rot(cs)}

    def point(self, kin, j, t, with_acc: bool):
        """Position, velocity and (with_acc) acceleration (n, 2) of the point at offset t (x, z) of body j."""
        r, v, a = self._point_parts(kin, j, t, with_acc)
        p = kin["o"][j] + np.stack(r, axis=-1)
        return p, np.stack(v, axis=-1), (np.stack(a, axis=-1) if with_acc else None)

    def _point_parts(self, kin, j, t, with_acc: bool):
        """:meth:`point` as x and z component arrays (n,), and the point's offset from the body's origin
        (ground axes) in place of its position: (rx, rz), (vx, vz), (ax, az) (None without with_acc)."""
        rx, rz = _turn(kin["cs"][j], *t)
        w, vo = kin["w"][j], kin["vo"][j]
        v = (vo[:, 0] + w * rz, vo[:, 1] - w * rx)  # v_o + w (y x r), y x r = (r_z, -r_x)
        if not with_acc:
            return (rx, rz), v, None
        al, ao, w2 = kin["al"][j], kin["ao"][j], w ** 2
        return (rx, rz), v, (ao[:, 0] + al * rz - w2 * rx, ao[:, 1] - al * rx - w2 * rz)

    def section_wrenches(self, kin, split) -> np.ndarray:
        """(len(split), n, 3): at each neck joint k of `split` (0 C7-T1 ... 7 OC), the wrench (Fx, Fz, My) the
        lower body transmits to the upper one, at the joint centre in the upper body's frame, from the
        kinematics with accelerations (:meth:`kinematics` with an): Newton-Euler of the bodies above the
        joint, F = sum m (a_G - g) and My = sum (I_yy alpha + (r_G - o_k) x m (a_G - g)) - the wrench that
        Pinocchio's RNEA gives that joint (tested equal at every joint, to rounding). Planar: the y part of
        omega x I omega is 0. Moments are summed about T1's origin (the ground positions are metres off on a
        sled) and moved to each joint's centre."""
        o_t1 = kin["o"][-1]
        n = len(o_t1)
        Fx, Fz, M, above = 0.0, 0.0, 0.0, {}
        for j in range(len(self.mass) - 1, -1, -1):  # head down to C7: each joint's bodies above it
            (rx, rz), _, (ax, az) = self._point_parts(kin, j, self.lever[j], with_acc=True)  # the centre of mass
            m, o = self.mass[j], kin["o"][j]
            fx, fz = m * (ax - self.g[0]), m * (az - self.g[1])  # m (a_G - g)
            cx, cz = o[:, 0] - o_t1[:, 0] + rx, o[:, 1] - o_t1[:, 1] + rz  # the centre from T1's origin
            Fx, Fz = Fx + fx, Fz + fz
            M = M + self.iyy[j] * kin["al"][j] + cz * fx - cx * fz
            above[j] = (Fx, Fz, M)
        out = np.empty((len(split), n, 3))
        for i, k in enumerate(split):
            Fx, Fz, M = above[k]
            dx, dz = kin["o"][k][:, 0] - o_t1[:, 0], kin["o"][k][:, 1] - o_t1[:, 1]
            out[i, :, 0], out[i, :, 1] = _turn(kin["cs"][k], Fx, Fz, back=True)
            out[i, :, 2] = M - (dz * Fx - dx * Fz)
        return out

    def energy(self, kin) -> dict:
        """Kinetic and gravitational potential energy (J) of the neck bodies C7..head."""
        kin_e = grav = 0.0
        for k in range(len(self.mass)):
            c, vc, _ = self.point(kin, k, self.lever[k], with_acc=False)
            kin_e = kin_e + 0.5 * self.mass[k] * np.sum(vc * vc, axis=1) + 0.5 * self.iyy[k] * kin["w"][k] ** 2
            grav = grav - self.mass[k] * (c @ self.g)
        return {"kinetic": kin_e, "gravity": grav}


#: The neck joints whose wrenches the load channels give (indices among the neck joints, torso to head): C7-T1
#: and OC, the rows of :func:`_section_wrenches` for the channels.
_LOAD_JOINTS = (0, -1)


def _load_joints(nn: int) -> list[int]:
    """_LOAD_JOINTS among nn neck joints, lowest first."""
    return sorted({k % nn for k in _LOAD_JOINTS})


def _section_wrenches(hn, qb, vb, ab, qn, vn, an, split=None) -> np.ndarray:
    """(len(split), n, 3) the wrenches (Fx, Fz, My) the lower body transmits to the upper one at the neck
    joints `split` (None: all eight), in the upper body's frame, at the states given (base qb, vb, ab (n, 3);
    neck qn, vn, an (n, 8)): `_Planar.section_wrenches` on the planar kinematics (validation.translation's
    loads at every level)."""
    pl = _planar(hn)
    kin = pl.kinematics(qb, vb, ab, qn, vn, an)
    return pl.section_wrenches(kin, range(len(pl.th0)) if split is None else split)


class _FullLoads:
    """The joint wrenches of hn_pin.translation's model (its own prismatic joints carry the forces): one
    call of Pinocchio's `rneaInParallel` on all samples gives each level's generalised forces (x, z along
    the lower body's joint frame, the moment about y), the lower body's load on the upper one."""

    def __init__(self, hn):
        self.model, self.nb = hn.model, hn.nb
        self.levels = np.asarray(hn.levels, dtype=np.int64)
        self.pool = pin.ModelPool(hn.model, 1)
        M0 = hn.model.jointPlacements[hn.joint_ids[next(iter(hn.joint_ids))] - 2]
        self.t_lower = (float(M0.translation[0]), float(M0.translation[2]))
        self.th0_lower = float(np.arctan2(M0.rotation[0, 2], M0.rotation[0, 0]))

    def forces(self, q, v, a) -> np.ndarray:
        """(n, nv) generalised forces of the full states q, v, a (n, nv)."""
        Q, V, A = (np.asfortranarray(x.T) for x in (q, v, a))
        return pin.rneaInParallel(1, self.pool, Q, V, A).reshape(self.model.nv, -1).T


_PER_MODEL: dict = {}


def _per_model(cls, hn):
    """cls(hn), built once per HeadNeck model (the _Planar and _FullLoads of the vectorised channels)."""
    key = (cls, id(hn.model))
    hit = _PER_MODEL.get(key)
    if hit is None or hit[0] is not hn.model:
        hit = _PER_MODEL[key] = (hn.model, cls(hn))
    return hit[1]


def _planar(hn) -> _Planar:
    return _per_model(_Planar, hn)


def _full_loads(hn) -> _FullLoads:
    return _per_model(_FullLoads, hn)


class _Evaluation:
    """What the channels of one trajectory share, each piece computed once and only when a channel asks.

    Arrays have one row per sample: qb, vb, ab (n, 3) the T1 motion (m, rad and derivatives), qn, vn (n, 8)
    the neck state, an (n, 8) the neck accelerations; pos / rot: frame name -> (n, 3) ground positions /
    (n, 3, 3) rotations; wrench: "upper", "lower", "t1" -> (n, 3) [Fx, Fz, My] (see the module docstring).
    """

    def __init__(self, chain, traj, needs: set):
        self.chain, self.needs = chain, needs
        self.t = np.asarray(traj.t, float)
        qf, vf = np.asarray(traj.q, float), np.asarray(traj.v, float)
        a = getattr(traj, "a", None)
        self.af_given = None if a is None or np.shape(a) != qf.shape else np.asarray(a, float)
        base = chain.base
        self.qb, self.vb, self.ab = base.sample(np.clip(self.t, base.t0, base.t_end))
        self.q = np.hstack([self.qb, qf])
        self.v = np.hstack([self.vb, vf])
        levels = getattr(chain.hn, "levels", None)
        # the rotations; for hn_pin.translation's model also the translations (n, 8, 2) along the lower
        # bodies' joint frames
        self.irot = None if levels is None else np.asarray(levels, dtype=np.int64)[:, 2]
        self.itr = None if levels is None else np.asarray(levels, dtype=np.int64)[:, :2]
        if self.irot is None:
            self.qn, self.vn, self.an_given = qf, vf, self.af_given
        else:
            self.qn, self.vn = qf[:, self.irot], vf[:, self.irot]
            self.an_given = None if self.af_given is None else self.af_given[:, self.irot]
            self.dq, self.dv = qf[:, self.itr], vf[:, self.itr]

    @cached_property
    def head_pitch(self) -> np.ndarray:
        # The chain is planar: the head's pitch is T1's plus every joint's, plus the neutral posture's (~0);
        # summing keeps it continuous past +-180 degrees, where a matrix-to-angle conversion would wrap.
        model, data = self.chain.model, self.chain.data
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        R = data.oMf[self.chain.hn.frames["head_cg"]].rotation
        return self.qb[:, 2] + self.qn.sum(1) + float(np.arctan2(R[0, 2], R[2, 2]))

    @cached_property
    def joint_torque(self) -> np.ndarray:
        """The forces' (hn_pin.forces.Forces) plus the muscle tone's torque on each neck coordinate (N.m; N
        for hn_pin.translation's translations), (n, nn), each law evaluated once on all samples."""
        chain = self.chain
        return chain.forces.torques(self.t, self.q[:, chain.nb:], self.v[:, chain.nb:]) + chain.tone

    @cached_property
    def contact(self) -> np.ndarray:
        """(n, 10) the head-chest contact at every sample (hn_pin.forces.Forces.contact_states: the total force's
        magnitude and direction (x, z), each segment's penetration and force, the chin centre (x, z), in the T1
        frame); zeros without one."""
        chain = self.chain
        return chain.forces.contact_states(self.q[:, chain.nb:], self.v[:, chain.nb:])

    @property
    def contact_energy(self) -> np.ndarray:
        return self.chain.forces.contact_energy(self.q[:, self.chain.nb:], self.contact)

    @cached_property
    def an(self) -> np.ndarray:
        """Neck joint rotations' accelerations (rad/s^2)."""
        if self.an_given is not None:
            return self.an_given
        return self.af if self.irot is None else self.af[:, self.irot]

    @cached_property
    def da(self) -> np.ndarray:
        """hn_pin.translation's model: the translations' accelerations (m/s^2), (n, 8, 2)."""
        return self.af[:, self.itr]

    @cached_property
    def af(self) -> np.ndarray:
        """Neck accelerations, every neck coordinate (rad/s^2, m/s^2): M_nn a_n = tau_n - RNEA(q, v,
        [a_b, 0])_n (hn_pin.dynamics); the integrator's own (Trajectory.a, the same equation at the same
        states) where it gave them."""
        if self.af_given is not None:
            return self.af_given
        chain = self.chain
        model, data, nb, nn = chain.model, chain.data, chain.nb, chain.nn
        n = len(self.t)
        M, h = np.empty((n, nn, nn)), np.empty((n, nn))
        a0 = np.zeros(nb + nn)
        for i in range(n):
            a0[:nb] = self.ab[i]
            h[i] = pin.rnea(model, data, self.q[i], self.v[i], a0)[nb:]
            M[i] = pin.crba(model, data, self.q[i])[nb:, nb:]
        M = np.triu(M) + np.swapaxes(np.triu(M, 1), 1, 2)  # Pinocchio fills the upper triangle
        return np.linalg.solve(M, (self.joint_torque - h)[..., None])[..., 0]

    @cached_property
    def _samples(self) -> dict:
        """Every stage asked for: kinematics, energies and (rigid chain) joint wrenches as whole-array planar
        kinematics and Newton-Euler (`_Planar`, the chain's geometry and inertias as Pinocchio's model holds
        them); hn_pin.translation's joint wrenches from one Pinocchio RNEA call on all samples."""
        chain, needs = self.chain, self.needs
        loads, head_acc, energy = "loads" in needs, "head_acc" in needs, "energy" in needs
        pos = "pos" in needs or head_acc
        acc = head_acc or (loads and self.irot is None)  # the rigid chain's wrenches take the accelerations
        out, kin = {}, None
        if pos or energy or acc:
            pl = _planar(chain.hn)
            trans = None if self.irot is None else (self.dq, self.dv, self.da if head_acc else None)
            kin = pl.kinematics(self.qb, self.vb, self.ab, self.qn, self.vn, self.an if acc else None, trans)
        if pos:
            out["pos"], out["rot"] = {}, {}
            for f in ("t1", "head_cg", "oc"):
                j, t, th0 = pl.frames[f]
                p, _, _ = pl.point(kin, j, t, with_acc=False)
                out["pos"][f] = _xz3(p)
                out["rot"][f] = _rot_y(kin["phi"][j] + th0)
        if head_acc:
            j, t, _ = pl.frames["head_cg"]
            out["head_acc"] = _xz3(pl.point(kin, j, t, with_acc=True)[2])
        if energy:
            out["energy"] = pl.energy(kin)
        if loads:
            out["wrench"] = self._wrenches(kin)
        return out

    def _wrenches(self, kin) -> dict:
        """upper, lower, t1 -> (n, 3) sagittal wrench (Fx, Fz, My) at _LOAD_JOINTS: Newton-Euler on the planar
        kinematics (`_Planar.section_wrenches`; hn_pin.translation's model: Pinocchio's RNEA on all samples
        at once, `_FullLoads`); the lower one moved to T1's origin and turned into T1's axes for t1. kin: the
        samples' planar kinematics as `_samples` made them (with accelerations for the rigid chain; None for
        hn_pin.translation's model when no other stage needed them)."""
        if self.irot is None:
            pl = _planar(self.chain.hn)
            f = pl.section_wrenches(kin, _load_joints(len(pl.th0)))
            (tx, tz), th0 = pl.t[0], pl.th0[0]
        else:  # hn_pin.translation's model: its prismatic joints' forces, turned into the upper bodies' axes
            lm = _full_loads(self.chain.hn)
            g = lm.forces(self.q, self.v, np.hstack([self.ab, self.af]))[:, lm.nb:]
            L = lm.levels
            fx, fz = rotate_y(-self.qn, g[:, L[:, 0]], g[:, L[:, 1]])
            f = np.stack([fx, fz, g[:, L[:, 2]]], axis=-1).transpose(1, 0, 2)  # (8, n, 3)
            f = f[_load_joints(len(f))]  # the rows of the rigid chain's wrenches
            th0 = lm.th0_lower
            dx, dz = rotate_y(th0, self.dq[:, 0, 0], self.dq[:, 0, 1])  # the C7-T1 centre moved, T1 axes
            tx, tz = lm.t_lower[0] + dx, lm.t_lower[1] + dz
        if self.chain.forces.contact is not None:  # the chest's push on the chin is no load of the neck's
            f = f - self._contact_wrenches(kin)
        upper, lower = -f[-1], -f[0]  # the upper body's load on the lower one, in the upper body's frame
        fx, fz = rotate_y(th0 + self.qn[:, 0], lower[:, 0], lower[:, 1])  # into T1's axes
        t1 = np.stack([fx, fz, lower[:, 2] + tz * fx - tx * fz], axis=1)  # moment about T1's origin
        return {"upper": upper, "lower": lower, "t1": t1}

    def _contact_wrenches(self, kin=None) -> np.ndarray:
        """(2, n, 3): the head-chest contact's force on the head as the sections of _LOAD_JOINTS (C7-T1, OC)
        see it, (Fx, Fz) in the body above the joint's frame and My about the joint's
        centre: the part of the RNEA's wrench of the motion that the chest, not the neck, supplies."""
        c = self.contact
        pl = _planar(self.chain.hn)
        if kin is None:  # the bodies' angles and origins: the same with or without accelerations
            trans = None if self.irot is None else (self.dq, self.dv, None)
            kin = pl.kinematics(self.qb, self.vb, self.ab, self.qn, self.vn, None, trans)
        fx, fz = _turn(kin["cs"][-1], c[:, 0] * c[:, 3], c[:, 0] * c[:, 4])  # the force, ground axes (T1's pitch)
        cx, cz = _turn(kin["cs"][-1], c[:, 8], c[:, 9])
        cx, cz = cx + self.qb[:, 0], cz + self.qb[:, 1]  # the chin centre it acts through, ground frame
        split = _load_joints(len(pl.th0))
        out = np.empty((len(split), len(self.t), 3))
        for i, k in enumerate(split):  # body k, above split joint k: its origin is the joint's centre
            ox, oz = kin["o"][k][:, 0], kin["o"][k][:, 1]
            ux, uz = _turn(kin["cs"][k], fx, fz, back=True)
            out[i] = np.stack([ux, uz, (cz - oz) * fx - (cx - ox) * fz], axis=-1)
        return out

    def _stage(self, name):
        try:
            return self._samples[name]
        except KeyError:
            raise RuntimeError(f"hn_pin.channels: {name!r} was not evaluated: a channel using it does not "
                               "declare the stage it needs") from None

    pos = property(lambda self: self._stage("pos"), doc="frame -> (n, 3) ground positions (m)")
    rot = property(lambda self: self._stage("rot"), doc="frame -> (n, 3, 3) rotations, frame to ground")
    head_acc = property(lambda self: self._stage("head_acc"), doc="(n, 3) head CG acceleration, ground (m/s^2)")
    wrench = property(lambda self: self._stage("wrench"), doc="upper, lower, t1 -> (n, 3) Fx, Fz (N), My (N.m)")
    energy = property(lambda self: self._stage("energy"), doc="kinetic, gravity -> (n,) energy of C7..head (J)")

    @property
    def head_acc_local(self) -> np.ndarray:
        return np.einsum("nji,nj->ni", self.rot["head_cg"], self.head_acc)

    @cached_property
    def elastic_energy(self) -> np.ndarray:
        """The springs' energy plus the muscle spring's (hn_pin.passive.PassiveJoints.elastic_energy) (J)."""
        p = self.chain.passive
        if self.irot is None:
            e = p.springs.energy(self.qn).sum(1)
            ref = p.reference()
        else:  # every coordinate's spring (rotations and translations); the muscles act on the rotations
            e = p.springs.energy(self.q[:, self.chain.nb:]).sum(1)
            ref = p.reference()[self.irot]
        if p.muscle is not None:
            d = self.qn - ref
            e = e + 0.5 * np.asarray(p.muscle_stiffness(self.t), float) * np.sum(d * d, axis=1)
        return e


# ---------------------------------------------------------------- the muscles' channels (hn_pin.muscles)
#: The 4-character fine location of each muscle's channels (one per left-right pair: each channel is one
#: muscle's, the sagittal model's two sides being alike), after the muscle's name in urdf/hn50m_muscles.toml.
MUSCLE_CODE = {
    "digastric_post": "DGPO", "digastric_ant": "DGAN", "Geniohyoid": "GNHY", "Mylohyoid_Post": "MYPO",
    "Mylohyoid_Ant": "MYAN", "Stylohyoid_Lat": "STYL", "Stylohyoid_Med": "STYM", "Sterno_hyoid": "STHY",
    "SternoThyroid": "STTH", "Omo_hyoid": "OMHY", "stern_mast": "SCMS", "cleid_mast": "SCMC", "cleid_occ": "CLOC",
    "scalenus_ant": "SCAA", "scalenus_med": "SCAM", "scalenus_post": "SCAP", "long_cap_sklc4": "LCAP",
    "long_col_c1thx": "LCO1", "long_col_c1c5": "LCO2", "long_col_c5thx": "LCO3", "trap_cl": "TRCL",
    "trap_acr": "TRAC", "splen_cap_sklc6": "SPC1", "splen_cap_sklthx": "SPC2", "splen_cerv_c3thx": "SPCV",
    "semi_cap_sklc5": "SMC1", "semi_cap_sklthx": "SMC2", "semi_cerv_c3thx": "SMCV", "levator_scap": "LVSC",
    "longissi_cap_sklc6": "LGCA", "longissi_cerv_c4thx": "LGCV", "iliocost_cerv_c5rib": "ILCV",
    "rectcap_post_maj": "RCPJ", "rectcap_post_min": "RCPN", "obl_cap_sup": "OBCS", "obl_cap_inf": "OBCI"}
#: Per muscle: (dimension, what, unit, column of the evaluation's muscle array): the tendon force, the
#: fibre strain from its rest length (l_f / l_f,rest - 1) and the activation.
MUSCLE_QUANTITIES = (("FO", "tendon force", "N", 0), ("ST", "fibre strain from its rest length", "1", 1),
                     ("00", "activation", "1", 2))


#: The main location of every muscle channel's code (its characters 3-6; MUSCLE_CODE's fine location follows).
MUSCLE_LOCATION = "MUSC"


def is_muscle_code(code: str) -> bool:
    """Whether `code` is shaped as a muscle's channel code (whether the muscle exists is muscle_codes')."""
    return code[2:6] == MUSCLE_LOCATION


def muscle_code(name: str, dimension: str) -> str:
    """The channel code of muscle `name`'s quantity `dimension` (MUSCLE_QUANTITIES: "FO", "ST", "00")."""
    if name not in MUSCLE_CODE:
        raise ChannelError(f"muscle {name!r} has no channel code (hn_pin.channels.MUSCLE_CODE)")
    return _code(MUSCLE_LOCATION + MUSCLE_CODE[name], "00", dimension, "0")


def muscle_codes(names) -> dict:
    """{code: (description, unit)} of the channels of the muscles `names` (hn_pin.muscles.Muscles.names),
    in the order of MUSCLE_QUANTITIES then the muscles; ChannelError for a muscle without a code."""
    out = {}
    for dim, what, unit, _ in MUSCLE_QUANTITIES:
        for n in names:
            out[muscle_code(n, dim)] = (f"muscle {n}, {what}", unit)
    return out


def missing_muscle_code(codes, names) -> str | None:
    """The first muscle channel code of `codes` that the muscles `names` (hn_pin.muscles.Muscles.names; empty:
    no muscles) have no channel for, or None: the one check both a run's channels (:func:`compute`) and the
    batch engine (before it integrates) make."""
    asked = [c for c in codes if is_muscle_code(c)]
    if not asked:
        return None
    have = muscle_codes(names)
    return next((c for c in asked if c not in have), None)


def describe(code: str) -> tuple[str, str]:
    """(description, unit) of any channel code hn-pin writes: CHANNELS' or a muscle's."""
    if code in CHANNELS:
        return CHANNELS[code]
    hit = muscle_codes([n for n, c in MUSCLE_CODE.items() if c == code[6:10]]).get(code) if is_muscle_code(code) else None
    if hit is None:
        raise ChannelError(f"unknown channel code {code!r}")
    return hit


def _muscle_channels(chain, traj) -> dict:
    """The muscles' channels of a run with muscles (muscle_codes): from the trajectory's activations."""
    mus = chain.forces.muscles
    act = getattr(traj, "act", None)
    if act is None:
        raise ChannelError("the run has muscles but its trajectory carries no activations (Trajectory.act)")
    st = getattr(traj, "muscle_state", None)
    if st is None:
        st = chain.forces.muscle_states(traj.q, traj.v, act)
    rest = np.asarray(mus.rest_length, float)
    cols = {0: st[:, :, 0], 1: st[:, :, 1] / rest - 1.0, 2: np.asarray(act, float)}
    codes = list(muscle_codes(mus.names()))
    out, k = {}, 0
    for _, _, _, col in MUSCLE_QUANTITIES:
        for m in range(len(mus.names())):
            out[codes[k]] = np.array(cols[col][:, m])
            k += 1
    return out


def _stages(channels) -> set:
    needs = set()
    for c in channels:
        for s in c.needs:
            needs |= {s} | _IMPLIES[s]
    return needs


def compute(chain, traj, codes=None) -> dict[str, np.ndarray]:
    """Channels at the trajectory's samples (SI): all of :data:`CHANNELS` in CSV order, or only `codes` (in
    the order given), doing only the work those need (no loads or energies unless asked).

    chain: a hn_pin.dynamics.Chain; traj: its Trajectory (t, q, v). Displacements (DS) are from t = 0.
    An unknown code raises ChannelError naming it.
    """
    if codes is None:
        chosen = REGISTRY
    else:
        codes = [codes] if isinstance(codes, str) else list(dict.fromkeys(codes))
        unknown = [c for c in codes if c not in _BY_CODE and not is_muscle_code(c)]
        if unknown:
            raise ChannelError(f"unknown channel code(s) {', '.join(map(repr, unknown))}; expected codes of "
                               f"hn_pin.channels.CHANNELS, e.g. {REGISTRY[0].code!r}")
        chosen = [_BY_CODE[c] for c in codes if c in _BY_CODE]
    mus = getattr(getattr(chain, "forces", None), "muscles", None)
    names = mus.names() if mus is not None else ()
    missing = missing_muscle_code(codes, names) if codes is not None else None
    if missing is not None:  # refused before any channel is computed
        raise ChannelError(f"channel {missing!r}: the run has no such muscle (its muscles' channels: "
                           f"{', '.join(list(muscle_codes(names))[:3]) or 'none, it has no muscles'} ...)")
    extra = {}
    if mus is not None and (codes is None or any(is_muscle_code(c) for c in codes)):
        extra = _muscle_channels(chain, traj)
    ev = _Evaluation(chain, traj, _stages(chosen))
    out = {}
    for c in chosen:
        y = np.array(c.fn(ev), dtype=float)
        if c.code[12:14] == "DS":  # displacements are from the initial position
            y = y - y[0]
        out[c.code] = y
    if codes is None:
        out.update(extra)
    else:
        out = {c: (extra[c] if c in extra else out[c]) for c in codes}
    return out


def transfer_t1_load(channels: dict, point_xz) -> dict[str, np.ndarray]:
    """The T1 reaction loads moved from T1's origin to a load cell at `point_xz` = (x, z) (m, in the T1
    frame, relative to T1's origin): {"FOX": N, "FOZ": N, "MOY": N.m}, same frame and signs as the
    THSPT100 channels (the neck's load on T1). The force is unchanged; the moment about the point P is
    M_P = M_O + (O - P) x F, i.e. My_P = My_O - z F_x + x F_z.

    channels: a dict holding the three codes of :data:`T1_LOAD` (as :func:`compute` returns; arrays of any
    one shape, e.g. (n_t,) for a run or (N, n_t) for a batch). Bad input raises ChannelError.
    """
    try:
        x, z = (float(u) for u in point_xz)
    except (TypeError, ValueError):
        raise ChannelError(f"load-cell position {point_xz!r}: expected two numbers (x, z) in m, T1 frame") from None
    if not (np.isfinite(x) and np.isfinite(z)):
        raise ChannelError(f"load-cell position {point_xz!r}: expected finite (x, z) in m, T1 frame")
    missing = [code for code in T1_LOAD.values() if code not in channels]
    if missing:
        raise ChannelError(f"T1 load transfer needs the channels {', '.join(missing)} (hn_pin.channels.T1_LOAD)")
    fx, fz, my = (np.asarray(channels[T1_LOAD[k]], float) for k in ("FOX", "FOZ", "MOY"))
    return {"FOX": fx.copy(), "FOZ": fz.copy(), "MOY": my - z * fx + x * fz}
