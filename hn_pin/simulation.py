"""One simulation run, from settings to channels: the piece every pipeline calls.

    run = simulate_run(base, passive, t_end=0.3)                  # muscle tone on, neutral start
    run.channels["11HEAD0000T1ANY0"]                              # head pitch relative to T1 (rad)

Initial posture: "neutral" starts in the seed's Table 1 posture; "passive" starts where the springs alone
hold the chain against gravity (a cadaver's sagged rest; muscle tone must be off). Muscle tone (seed 5.2)
is computed at the initial posture and T1 inclination and held constant through the run.

A run is checked, not failed, for non-physical results (`Run.warnings`, one line each; see `run_warnings`):
a joint beyond the range where its spring law rests on data (theta_f / theta_e of the fitted laws), and
rotations beyond the anatomical bounds of `ANATOMICAL_LIMITS_DEG`. Before integrating, the run's size is
checked against `MAX_RUN_BYTES`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import channels as chn
from .dynamics import Chain
from .errors import UserError
from .integrate import IntegrationError, Trajectory, simulate
from .model import HeadNeck, load_model
from .motion import BaseMotion
from .names import JOINT_LEVEL
from .statics import equilibrium, muscle_tone
from .forces import Forces
from .translation import model_for


__all__ = ["ANATOMICAL_LIMITS_DEG", "HEAD_T1_LIMIT_DEG", "MAX_RUN_BYTES", "REST_HOLD", "Run", "RunError", "SEGMENT_ROM_DEG",
           "initial_posture", "reflex_warnings", "rest_deviation_deg", "run_bytes", "run_warnings", "simulate_run"]


class RunError(UserError):
    """Run settings a user gave that cannot be run (too large for memory, an unknown initial posture)."""


#: Memory bound of one run (bytes): every integration step's base state and solution, and every output
#: sample's channels in memory and as CSV text, must fit (see `run_bytes`).
MAX_RUN_BYTES = 2 * 1024**3

#: Representative whole flexion + extension range of motion of each healthy adult cervical segment (deg):
#: White A.A., Panjabi M.M., Clinical Biomechanics of the Spine, 2nd ed., Lippincott 1990, ch. 2 (table of
#: representative ranges of motion of the cervical spine).
SEGMENT_ROM_DEG = {"C0-C1": 25.0, "C1-C2": 20.0, "C2-C3": 10.0, "C3-C4": 15.0, "C4-C5": 20.0,
                   "C5-C6": 20.0, "C6-C7": 17.0, "C7-T1": 9.0}
#: Anatomical bound of each joint's rotation from the neutral posture, in flexion and in extension alike
#: (deg): twice the segment's whole representative range of motion in one direction. The factor 2 covers
#: the spread between individuals (White and Panjabi's limits of ranges reach about 1.7 times the
#: representative values, e.g. C3-C4 up to 26 deg for 15) and the volunteers' dynamic motion (the NBDL 15 g
#: runs flex C7-T1 about 13 deg in this model); beyond it a segment has failed or dislocated.
ANATOMICAL_LIMITS_DEG = {lv: 2.0 * rom for lv, rom in SEGMENT_ROM_DEG.items()}
#: Bound of the head's rotation relative to T1 (deg, either direction): the sum of the segments' whole
#: representative ranges (136 deg), of the order of the whole active flexion + extension range of healthy
#: adults' necks (Youdas J.W. et al. 1992, Phys Ther 72:770-780), reached in one direction alone.
HEAD_T1_LIMIT_DEG = float(sum(SEGMENT_ROM_DEG.values()))


@dataclass
class Run:
    """A finished run: its trajectory, channels (code -> array), the settings that made it and its
    warnings (one line each: joints beyond their laws' data range or beyond anatomical bounds)."""

    traj: Trajectory
    channels: dict
    tone: np.ndarray
    q0: np.ndarray
    settings: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    #: hn_pin.translation's runs: the whole trajectory (per level x, z, rotation) and the tone of every
    #: neck coordinate (N.m, N); None for the rigid chain (traj and tone are then the whole).
    full: Trajectory | None = None
    full_tone: np.ndarray | None = None
    #: the run's hn_pin.forces.Forces (its force elements, at rest as the run started), for what is drawn
    #: or evaluated after it (the playback's muscles and contact); not written to disk
    forces: object | None = field(default=None, repr=False)

    @property
    def t(self) -> np.ndarray:
        return self.traj.t


def initial_posture(hn: HeadNeck, passive, t1_pitch: float, initial: str = "neutral") -> np.ndarray:
    q0 = hn.reference_posture(t1_pitch)
    if initial == "neutral":
        return q0
    if initial == "passive":
        return equilibrium(hn, passive, q0)
    raise RunError(f"initial posture {initial!r}; expected 'neutral' or 'passive'")


def run_bytes(n_steps: int, n_out: int, nq: int) -> int:
    """Estimated peak memory (bytes) of a run of n_steps integration steps and n_out output samples with
    nq coordinates: per step the cached base state and the solution (8 B x 3 nq), per output sample the
    channels in float64 (8 B each) and as CSV text (at most 25 characters a value)."""
    n_ch = len(chn.CHANNELS) + 1
    return int(8 * 3 * nq * (n_steps + 1) + (8 + 25) * n_ch * (n_out + 1))


def _check_size(t0: float, t_end: float, dt: float, output_dt, nq: int) -> None:
    if not (np.isfinite(t_end) and np.isfinite(dt) and dt > 0):
        return  # the integrator's own checks name these
    n_steps = max(0.0, (t_end - t0) / dt)
    n_out = n_steps / max(1.0, (output_dt or dt) / dt)
    need = run_bytes(int(min(n_steps, 1e15)), int(min(n_out, 1e15)), nq)
    if need > MAX_RUN_BYTES:
        raise RunError(f"run of {t_end - t0:g} s at dt = {dt:g} s is {n_steps:.3g} steps and {n_out:.3g} output "
                       f"samples, about {need / 1024**3:.3g} GiB; the limit is {MAX_RUN_BYTES / 1024**3:g} GiB "
                       f"(shorten the run or enlarge the step or the output interval)")


def _spans(mask):
    """(start, end) index pairs of the runs of True in a 1-D boolean array."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1))


#: Spring laws with a tested range (passive.SpringLaws.tested_f / tested_e) -> what the law is beyond it.
_BEYOND_TESTED = {"exp": "linear", "exp2": "its stiffening second stage extrapolated"}


def reflex_warnings(forces, duration: float) -> list[str]:
    """A warning for each reflex of active Hill muscles whose neural delay (hn_pin.muscles.Control) is not
    shorter than the run (s): that reflex never acts in it (a parameter set may hold such a delay, a run
    that short may be meant; it is said, not refused)."""
    mus = forces.muscles
    if mus is None or mus.mode != "active":
        return []
    c = mus.control
    return [f"{forces.source or 'the parameter set'}: [muscles] delay_{n} = {d:g} s is not shorter than the run "
            f"({duration:g} s): the {n} reflex never acts in it"
            for n, d in (("vestibular", c.delay_vestibular), ("stretch", c.delay_stretch)) if d >= duration]


def run_warnings(t, q, springs, head_t1=None) -> list[str]:
    """Warnings for the joint rotations q (rad, shape (n, 8), from the neutral posture, flexion +) at
    times t (s), with their spring laws (passive.SpringLaws):

    - a joint whose rotation passed its law's tested range (springs.tested_f in flexion, tested_e in
      extension: the largest rotation at which the law rests on its own level's data; for "exp" these are
      theta_f / theta_e, for "exp2" they lie in its second stage) - beyond it the law is an extrapolation,
      not data: by how much, when, for how long. A "linear" law has no tested range and is never warned
      about here;
    - a joint beyond its anatomical bound (ANATOMICAL_LIMITS_DEG), and the head relative to T1 (head_t1,
      rad, shape (n,); default the sum of the joint rotations) beyond HEAD_T1_LIMIT_DEG.
    """
    t, q = np.asarray(t, float), np.asarray(q, float)
    out = []
    deg = np.degrees

    def describe(x, bound, mask, sign):
        spans = _spans(mask)
        k = int(np.argmax(sign * x))
        return (f"{deg(sign * x[k]):.1f} deg at t = {t[k]:.4g} s, {deg(sign * x[k] - bound):.1f} deg beyond "
                f"{deg(bound):.1f} deg; beyond from t = {t[spans[0][0]]:.4g} s"
                + (f" to {t[spans[-1][1]]:.4g} s" if spans[-1][1] < len(t) - 1 else " to the end")
                + (f" ({len(spans)} times)" if len(spans) > 1 else ""))

    for j, name in enumerate(springs.joint_names):
        law = springs.laws[j]
        if law not in _BEYOND_TESTED:
            continue  # "linear": no tested range
        for sign, word, bound in ((1, "flexion", springs.tested_f[j]), (-1, "extension", springs.tested_e[j])):
            mask = sign * q[:, j] > bound
            if mask.any():
                out.append(f"joint {name} {word} left the range its spring law rests on (tested to "
                           f"{deg(bound):.1f} deg, {_BEYOND_TESTED[law]} beyond): "
                           + describe(q[:, j], bound, mask, sign))
    for j, name in enumerate(springs.joint_names):
        lv = JOINT_LEVEL[name]
        bound = np.radians(ANATOMICAL_LIMITS_DEG[lv])
        for sign, word in ((1, "flexion"), (-1, "extension")):
            mask = sign * q[:, j] > bound
            if mask.any():
                out.append(f"joint {name} ({lv}) {word} is anatomically impossible (bound {deg(bound):.0f} deg, "
                           f"twice the segment's range of motion): " + describe(q[:, j], bound, mask, sign))
    h = q.sum(axis=1) if head_t1 is None else np.asarray(head_t1, float)
    bound = np.radians(HEAD_T1_LIMIT_DEG)
    for sign, word in ((1, "flexion"), (-1, "extension")):
        mask = sign * h > bound
        if mask.any():
            out.append(f"head rotation relative to T1 in {word} is anatomically impossible (bound "
                       f"{HEAD_T1_LIMIT_DEG:.0f} deg): " + describe(h, bound, mask, sign))
    return out


def simulate_run(base: BaseMotion, passive, t_end: float | None = None, dt: float = 1e-4,
                 output_dt: float | None = None, tone: bool = True, initial: str = "neutral",
                 hn: HeadNeck | None = None, with_channels: bool = True, contact: bool = False,
                 muscles: str = "active", v0=None) -> Run:
    """Simulate the chain driven by `base` from its start to t_end (default: its end), step dt (s).

    contact: with the head-chest contact (the parameter set's [contact] law, hn_pin.contact). muscles: how a
    set's Hill muscles act (hn_pin.muscles.MODES: "active", "passive", "none"). A parameter
    set with a [translation] section runs on hn's translational variant (hn_pin.translation):
    the Run's traj, tone and q0 are then the rotations' (as for the rigid chain), `full` the whole
    trajectory, `full_tone` the tone of every neck coordinate (N.m and N). v0: the neck coordinates' initial
    velocities (rad/s and m/s, one per coordinate of that model; default at rest), a kick from the posture."""
    hn = hn or load_model()
    if tone and initial == "passive":
        raise RunError("initial='passive' is the sagged posture without muscle tone; use tone=False")
    forces = Forces.of(passive, hn, contact, muscles)  # the parameter set's force elements on its model
    hn_run = forces.hn
    q_b, v_b, _ = base(base.t0)
    q0 = initial_posture(hn_run, forces, q_b[2], initial)
    q0[:2] = q_b[:2]
    forces = forces.at_rest(q0, tone)  # the muscles' rest posture (lengths, activations) is the initial one
    tau_tone = muscle_tone(hn_run, forces, q0) if tone else np.zeros(hn_run.nn)
    chain = Chain(hn_run, forces, base, tau_tone)
    t_end = base.t_end if t_end is None else t_end
    _check_size(base.t0, t_end, dt, output_dt, hn_run.model.nq)
    if v0 is None:
        v0 = np.zeros(hn_run.nn)
    elif np.shape(v0) != (hn_run.nn,) or not np.all(np.isfinite(v0)):
        raise RunError(f"v0: expected {hn_run.nn} finite initial velocities of the neck coordinates, got {v0!r}")
    traj = simulate(chain, q0[hn.nb:], np.asarray(v0, float), t_end, dt, output_dt=output_dt)
    ch = chn.compute(chain, traj) if with_channels else {}
    settings = {"dt_s": dt, "output_dt_s": output_dt or dt, "t_end_s": t_end, "muscle_tone": bool(tone),
                "initial_posture": initial, "t1_pitch0_rad": float(q_b[2]), "base_motion": base.source,
                "urdf": str(hn.urdf.name), "passive": getattr(passive, "source", ""),
                "chin_chest_contact": forces.contact.source if forces.contact is not None else False,
                "muscles": forces.muscles.mode if forces.muscles is not None else "none"}
    late = reflex_warnings(forces, t_end - base.t0)
    if hn_run is hn:
        return Run(traj, ch, tau_tone, q0, settings, run_warnings(traj.t, traj.q, passive.springs) + late,
                   forces=forces)
    rot = np.asarray(hn_run.levels)[:, 2]
    rtraj = Trajectory(traj.t, traj.q[:, rot], traj.v[:, rot], traj.max_local_error,
                       None if traj.a is None else traj.a[:, rot], traj.act, traj.muscle_state)
    tr = passive.translation
    settings["translation"] = {"shear_anterior_N_m": tr.anterior, "shear_posterior_N_m": tr.posterior,
                               "tension_N_m": tr.tension, "compression_N_m": tr.compression,
                               "damping_shear_N_s_m": tr.c_shear, "damping_axial_N_s_m": tr.c_axial}
    return Run(rtraj, ch, tau_tone[rot], np.concatenate([q0[:hn.nb], q0[hn.nb:][rot]]), settings,
               run_warnings(rtraj.t, rtraj.q, passive.springs) + late, full=traj, full_tone=tau_tone, forces=forces)


#: The rest-hold test of an active neck (`rest_deviation_deg`): a kick of the head joint (C0-C1, rad/s) from
#: the resting posture, held for a time (s) at a step (s), at each T1 inclination (deg; those of the seed's
#: muscle-tone criterion in tests/test_muscles.py), and the largest deviation of the head's rotation relative
#: to T1 a neck that holds its posture may show (deg). The kick is a head rate of 3 deg/s, far below a crash's
#: (NBDL: 20-30 rad/s); a neck that holds its rest settles within a degree (volunteer_muscles.toml's
#: 0.8 deg, near the tolerance: its identification pressed against it; with its vestibular rate gain at 0.29
#: s/rad, 0.2-0.4 deg), one whose reflex loop is unstable at rest grows to its end of range (hn-pin's
#: criterion, issue 17: the identification refuses such a controller, hn_pin.identify).
REST_HOLD = {"kick_rad_s": 0.05, "t_end_s": 1.0, "dt_s": 1e-3, "inclines_deg": (0.0, 35.0), "tolerance_deg": 1.0}


def rest_deviation_deg(passive, hn: HeadNeck | None = None, incline_deg: float = 0.0) -> float:
    """The largest deviation (deg) of the head's rotation relative to T1 from its resting posture over
    REST_HOLD's time after REST_HOLD's kick of the head joint, T1 still at `incline_deg` (deg), muscle tone
    and reflexes on: the rest-hold test (REST_HOLD). A NaN or an integration failure is infinite."""
    hn = hn or load_model()
    hn_run = model_for(passive, hn)  # the model the run is on (hn_pin.forces.Forces.of's)
    v0 = np.zeros(hn_run.nn)  # the head joint is the chain's last coordinate (a translational chain's: its rotation)
    v0[-1 if hn_run.levels is None else hn_run.levels[-1][2]] = REST_HOLD["kick_rad_s"]
    try:
        run = simulate_run(BaseMotion.still(np.radians(incline_deg), REST_HOLD["t_end_s"]), passive,
                           dt=REST_HOLD["dt_s"], tone=True, hn=hn, with_channels=False, muscles="active", v0=v0)
    except IntegrationError:
        return math.inf
    dev = np.abs((run.traj.q - run.traj.q[0]).sum(axis=1))
    return float(np.degrees(dev.max())) if np.all(np.isfinite(dev)) else math.inf
