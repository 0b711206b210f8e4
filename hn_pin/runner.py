"""One runner for every case: case folder (or a kind's embedded default) + options -> setup -> run -> scores.

    case = load_case(folder)                       # hn_pin.cases: the files, checked
    setup = build(case, "frontal", dt=1e-4)        # pure: base motion, parameter set, tone, t_end, responses
    run = simulate(setup)                          # hn_pin.simulation.simulate_run with the setup's settings
    scores = score(setup, run, plots=None)         # the scores.json content (hn_pin.scores)

A *kind* ("frontal", "cadaver") is the set of defaults a case.toml that says nothing more means
(:data:`hn_pin.cases.KIND_DEFAULTS`) plus the embedded T1 pulse used when no case is given. The case's own
id and title go into the setup and from there into every output. For parameter studies,
:func:`prepare` gives the three pieces a sweep varies around: the base motion, the parameter-set
adjustment (the case's reflex clock) and the scoring function.

Model responses come from the run's channels (:mod:`hn_pin.channels`), addressed by a response's
point / frame / quantity / direction (turned into the ISO-MME code, see :func:`channel_code`) or by its
channel code; a vertebra's angle and a head-fixed point's displacement are computed from the channels.
A response the model cannot produce is listed unscored with the reason.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from . import pulses
from .names import MUSCLE_MODE_BY_SUBJECT
from .cases import (CONTACT_BY_SUBJECT, DEFAULT_CASE_ID, KIND_DEFAULTS, KIND_DIRECTION, RELATIVE_TO_T1, Case, Corridor,
                    Runs, Spec, _default_response, check_impact_velocity, resolve)
from .channels import CHANNELS, T1_LOAD, C, transfer_t1_load
from .checks import time_in_run
from .io import DataError
from .j211 import cfc_filter
from .model import HeadNeck, load_model
from .motion import BaseMotion, from_acceleration, from_position
from .names import BODIES, LEVELS, level
from .params import ParamError
from .passive import DEFAULT_CADAVER, DEFAULT_VOLUNTEER, load_passive, reflex_stimulus
from .planar import rotate_y
from .scores import Band, Curve, Polygon, Response, score_responses, score_runs
from .simulation import simulate_run
from .torso import head_relative_to_torso

__all__ = ["KINDS", "Kind", "Setup", "build", "case_reflex", "channel_code", "check_direction", "display",
           "embedded_base", "head_point_acceleration", "kind_of", "needed_codes", "prepare", "pulse_start",
           "reflex_amplitudes", "responses", "score", "score_many", "simulate"]

NO_DATA = "no test data given (--data/--case)"
DEG, MM = float(np.degrees(1.0)), 1e3
#: Plot unit and scale (SI -> plot unit) per quantity.
PLOT_UNIT = {"displacement": ("mm", MM), "angle": ("deg", DEG), "velocity": ("m/s", 1.0),
             "angular_velocity": ("deg/s", DEG), "acceleration": ("m/s²", 1.0),
             "angular_acceleration": ("rad/s²", 1.0), "force": ("N", 1.0), "moment": ("N·m", 1.0)}
LOC = {"head": "HEAD0000", "head_cg": "HEADCG00", "oc": "HEADOC00", "t1": "THSP0000", "upper_neck": "NECKUP00",
       "lower_neck": "NECKLO00"}
FRAME = {"ground": "GR", "t1": "T1", "local": "LC", "none": "00"}
DIM = {"displacement": "DS", "angle": "AN", "velocity": "VE", "angular_velocity": "AV", "acceleration": "AC",
       "angular_acceleration": "AA", "force": "FO", "moment": "MO"}


@dataclass(frozen=True)
class Kind:
    """A kind of case: its direction, default case id and title (without data), default response names
    (listed unscored without data), extra responses always listed unscored (name -> (spec, why)), and
    its embedded T1 pulse (figures derived from the public data, cited in :mod:`hn_pin.pulses`)."""

    name: str
    direction: str
    case_id: str
    title: str
    default_responses: tuple
    embedded: dict
    extra_unscored: dict = field(default_factory=dict)


KINDS = {
    "frontal": Kind("frontal", KIND_DIRECTION["frontal"], DEFAULT_CASE_ID["frontal"], "NBDL 15 g frontal",
                    ("head_t1_angle", "head_t1_x", "head_t1_z", "head_pitch", "head_ax", "head_az", "head_alpha"),
                    pulses.NBDL_DEFAULT,
                    {"oc_t1_x": ({"point": "oc", "frame": "t1", "quantity": "displacement", "direction": "x"},
                                 "the runs carry one head point only; OC was not measured"),
                     "oc_t1_z": ({"point": "oc", "frame": "t1", "quantity": "displacement", "direction": "z"},
                                 "the runs carry one head point only; OC was not measured")}),
    "cadaver": Kind("cadaver", KIND_DIRECTION["cadaver"], DEFAULT_CASE_ID["cadaver"],
                    "cadaver rear impact, Stemper 2004, 2.6 m/s",
                    ("c2_c3_angle", "c3_c4_angle", "c4_c5_angle", "c5_c6_angle", "c6_c7_angle", "head_t1_angle",
                     "head_t1_retraction"), pulses.STEMPER_DEFAULT),
}
TITLES = {"head_t1_angle": "head rotation relative to T1 (flexion +)",
          "head_t1_x": "head CG x displacement relative to T1, T1 frame",
          "head_t1_z": "head CG z displacement relative to T1, T1 frame",
          "head_t1_retraction": "head CG retraction relative to T1",
          "head_pitch": "head pitch, ground (sled) frame", "head_ax": "head CG x acceleration, sled axes",
          "head_az": "head CG z acceleration, sled axes", "head_alpha": "head angular acceleration",
          "oc_t1_x": "OC x displacement relative to T1, T1 frame", "oc_t1_z": "OC z displacement relative to T1, T1 frame"}


@dataclass
class Setup:
    """Everything a run and its scoring need (SI). ``case``/``spec`` are None for a kind's embedded default."""

    kind: Kind
    case: Case | None
    spec: Spec | None
    case_id: str
    title: str
    base: BaseMotion
    passive: object
    tone: bool
    initial: str
    t_end: float | None
    dt: float
    gravity: bool
    response_specs: dict
    settings: dict = field(default_factory=dict)
    #: the head-chest contact acts (hn_pin.cases.Spec.contact; the kind's subject's default without a case)
    contact: bool = False
    #: how the parameter set's Hill muscles act (hn_pin.cases.Spec.muscles; the subject's default)
    muscles: str = "active"


def kind_of(case: Case) -> str:
    """The kind that runs a case of its [case] direction (cases.KIND_DIRECTION read backwards); a direction no
    kind runs is one clear error."""
    for kind, direction in KIND_DIRECTION.items():
        if direction == case.direction:
            return kind
    raise DataError(f"[case] direction is {case.direction!r}, expected one of {sorted(KIND_DIRECTION.values())}",
                    path=case.path)


def check_direction(case: Case, kind: str) -> None:
    """A case through a pipeline of another impact direction is one clear error."""
    k = KINDS[kind]
    if case.direction != k.direction:
        raise DataError(f"[case] direction is {case.direction!r}, but the {kind} pipeline runs {k.direction!r} "
                        "cases (expected a case of that direction, or the generic runner with a kind of choice)",
                        path=case.path)


def pulse_start(t, a, fraction=0.05) -> float:
    """First time |a| exceeds `fraction` of its peak (s): the start of the crash pulse."""
    a = np.abs(np.asarray(a, float))
    return float(t[np.argmax(a > fraction * np.max(a))])


def _embedded_pulse(kind: str) -> tuple[np.ndarray, np.ndarray]:
    """A kind's embedded T1 pulse (no data): its sample times (s) and x acceleration (m/s²)."""
    p = KINDS[kind].embedded
    t = pulses.grid(p["t_end_s"], p.get("dt_s", 5e-4))
    return t, pulses.half_sine(t, p.get("start_s", 0.0), p["peak_m_s2"], p["delta_v_m_s"])


def embedded_base(kind: str) -> tuple[BaseMotion, np.ndarray, np.ndarray]:
    """A kind's embedded T1 motion (no data): base, the pulse's sample times and x acceleration (m/s²)
    (another severity: ``base.scaled(s)``)."""
    t, ax = _embedded_pulse(kind)
    return _base(t, {"x": ("acceleration", ax)}, "ground", 0.0, KINDS[kind].embedded["source"]), t, ax


def _base(t, axes: dict, frame: str, pitch0: float, source: str) -> BaseMotion:
    """BaseMotion from sampled axes {"x"|"z"|"pitch": (quantity, values)}; a missing axis stays still."""
    zero = np.zeros_like(t)
    if frame == "t1":  # accelerometers on T1: to the ground axes with the pitch history
        q, p = axes.get("pitch", ("angle", zero))
        pitch = (from_acceleration(t, p, y0=pitch0, source=source, name="pitch") if q == "angular_acceleration"
                 else from_position(t, p + pitch0, source, "pitch"))(t)
        ax, az = rotate_y(pitch, axes.get("x", (0, zero))[1], axes.get("z", (0, zero))[1])
        axes = {**axes, "x": ("acceleration", ax), "z": ("acceleration", az)}
    pp = {}
    for a in ("x", "z", "pitch"):
        q, y = axes.get(a, ("acceleration", zero))
        y0 = pitch0 if a == "pitch" else 0.0
        name = f"t1_{a}"
        pp[a] = (from_acceleration(t, y, y0=y0, source=source, name=name) if q.endswith("acceleration")
                 else from_position(t, y + y0, source, name))
    return BaseMotion(pp["x"], pp["z"], pp["pitch"], source=source)


def _extend(t, arrays: dict, t_end: float, path=None):
    """The record continued to t_end at constant velocity: accelerations 0, displacements linear. A
    continuation that would take more memory than a run may (hn_pin.simulation.MAX_RUN_BYTES) is a DataError
    naming [case] t_end_s (in `path`), raised before anything is allocated."""
    from .simulation import MAX_RUN_BYTES
    dt = float(np.mean(np.diff(t)))
    n = (t_end - t[-1]) / dt
    need = 8.0 * 2 * (len(arrays) + 1) * n  # time and each axis, the tail and the joined copy
    if need > MAX_RUN_BYTES:
        raise DataError(f"[case] t_end_s = {t_end:g} s continues the input record (to {t[-1]:g} s, a sample every "
                        f"{dt:g} s) by {n:.3g} samples, about {need / 1024**3:.3g} GiB; the limit is "
                        f"{MAX_RUN_BYTES / 1024**3:g} GiB (expected a run near the test's duration)", path=path)
    tail = np.arange(t[-1] + dt, t_end + dt / 2, dt)
    if tail.size == 0:
        return t, arrays
    out = {}
    for a, (q, y) in arrays.items():
        ext = (np.zeros_like(tail) if q.endswith("acceleration")
               else y[-1] + (y[-1] - y[-2]) / (t[-1] - t[-2]) * (tail - t[-1]))
        out[a] = (q, np.concatenate([y, ext]))
    return np.concatenate([t, tail]), out


def build(case: Case | None, kind: str, *, params=None, dt: float = 1e-4, t1_angle_deg: float | None = None,
          initial: str | None = None, drop_inputs=(), any_direction: bool = False) -> Setup:
    """The setup of one run, pure (no simulation): the case's inputs as a base motion, the parameter set
    with the case's adjustments, muscle tone, initial posture, t_end, and the responses to score.

    case: a loaded case, or None for the kind's embedded default. params: a parameter-set file (default:
    the subject's, volunteer.toml or cadaver.toml). t1_angle_deg, initial: override [case]
    t1_inclination_deg and initial_posture. drop_inputs: T1 axes ("x", "z", "pitch") not to drive.
    any_direction: accept a case whose [case] direction is not the kind's (else a DataError).
    """
    k = KINDS[kind]
    settings = {"kind": kind}
    if case is None:
        d = KIND_DEFAULTS[kind]["case"]
        subject, posture, gravity = d["subject"], d["initial_posture"], d["gravity"]
        contact, muscles = CONTACT_BY_SUBJECT[subject], MUSCLE_MODE_BY_SUBJECT[subject]
        pitch0 = np.radians(t1_angle_deg or 0.0)
        t, ax = _embedded_pulse(kind)
        arrays = {"x": ("acceleration", ax)}
        source, after, t_end, reflex = k.embedded["source"], KIND_DEFAULTS[kind]["input"]["after_end"], None, "pulse"
        frame, specs, case_id, title = "ground", {n: _spec_for(n) for n in k.default_responses}, k.case_id, k.title
        spec = None
    else:
        if not any_direction:
            check_direction(case, kind)
        spec = resolve(case, kind)
        subject, posture, gravity, reflex = spec.subject, spec.initial_posture, spec.gravity, spec.reflex_start
        contact, muscles = spec.contact, spec.muscles
        pitch0 = spec.t1_inclination if t1_angle_deg is None else np.radians(t1_angle_deg)
        chans = {a: case.inputs[ax.channel] for a, ax in spec.axes.items()}
        first = next(iter(chans.values()))
        t = first.time
        for a, ch in chans.items():
            if len(ch.time) != len(t) or np.max(np.abs(ch.time - t)) > 1e-9:
                raise DataError(f"[input] {a}: channel {ch.name!r} is not on the time grid of {first.name!r} "
                                f"(expected one time vector for all T1 inputs)", path=ch.path)
        step = float(np.mean(np.diff(t)))
        arrays = {a: (spec.axes[a].quantity, _filter(ch.mean(), step, spec.cfc, ch.path)) for a, ch in chans.items()}
        if "x" in arrays and arrays["x"][0] == "acceleration":
            check_impact_velocity(case, t, arrays["x"][1], spec.axes["x"].channel)
        n_tests = len(case.tests) if case.tests else 1
        source = (f"{case.path}: " + ", ".join(f"{a} from {spec.axes[a].channel} ({spec.axes[a].quantity})"
                                               for a in arrays if a not in drop_inputs)
                  + "".join(f", {a} not driven (dropped)" for a in drop_inputs if a in arrays)
                  + (f", mean of {n_tests} runs" if n_tests > 1 else "")
                  + (f", CFC {spec.cfc}" if spec.cfc else "")
                  + (", constant velocity after the record" if spec.after_end == "constant_velocity" else ""))
        after, t_end, frame = spec.after_end, spec.t_end, spec.frame
        specs = dict(spec.responses)
        case_id, title = case.id, case.title
    if initial is not None:
        posture = initial
    for a in drop_inputs:
        arrays.pop(a, None)
    settings.update({f"t1_{a}_input": a in arrays for a in ("x", "z", "pitch")}, subject=subject)
    where = case.path if case is not None else None
    if t_end is not None and not t_end >= t[0] + dt:  # a run of no step: the key that sets it named
        raise DataError(f"[case] t_end_s = {t_end:g} s, expected a time after the input record's start "
                        f"{t[0]:g} s by at least one step ({dt:g} s)", path=where)
    if after == "constant_velocity":
        if t_end is not None and t_end > t[-1]:
            t, arrays = _extend(t, arrays, t_end, where)
        n = int(np.floor((t[-1] - t[0]) / dt + 1e-9))
        t_run = t[0] + n * dt if t_end is None or t_end >= t[-1] else t_end  # a t_end_s within the record: honoured
    else:
        if t_end is not None and t_end > t[-1] + 1e-9:
            raise DataError(f"[case] t_end_s = {t_end:g} s is past the input record's end {t[-1]:g} s, and "
                            "[input] after_end = 'stop' (set after_end = 'constant_velocity')",
                            path=where)
        t_run = t_end
    base = _base(t, arrays, frame, pitch0, source)
    volunteer = subject == "volunteer"
    params_file = params or (DEFAULT_VOLUNTEER if volunteer else DEFAULT_CADAVER)
    passive = load_passive(params_file)
    t_stop = base.t_end if t_run is None else t_run
    if volunteer and reflex is not None:
        if reflex == "pulse":
            a = _pulse_axis(t, arrays, base, where)
            reflex = pulse_start(t, a)
        else:   # a reflex clock outside the run would never start the reflex: refused, not ignored
            time_in_run(reflex, base.t0, t_stop, "[case] reflex_start", lambda m: DataError(m, path=case.path))
            try:
                a = _pulse_axis(t, arrays, base, where)
            except DataError:  # no T1 acceleration: a set that scales its reflex by one says so (for_stimulus)
                a = None
        settings["reflex_clock_start_s"] = float(reflex)
        settings["reflex_stimulus_m_s2"] = None if a is None else reflex_stimulus(a)
        try:
            passive = case_reflex(passive, settings)
        except ParamError as exc:  # the set asks for a stimulus the case's pulse does not have: both named
            raise ParamError(f"{params_file}: {exc} (the case: {where or 'the embedded pulse'})") from None
        settings.update(reflex_amplitudes(passive))
    if case is None:
        settings["note"] = "embedded default (no data given)"
    for name, (sp, why) in k.extra_unscored.items():
        specs.setdefault(name, {**sp, "unscored": why})
    settings["chin_chest_contact"] = contact
    if case is not None:
        check_windows(case, spec, specs, base.t0, t_stop)
    return Setup(k, case, spec, case_id, title, base, passive, volunteer, posture, t_run, dt, gravity, specs, settings,
                 contact, muscles)


def case_reflex(passive, settings: dict):
    """A parameter set with a volunteer case's reflex adjustments (`settings` of :func:`build`): its reflex
    clock (the profile delayed to ``reflex_clock_start_s``) and its stimulus (``reflex_stimulus_m_s2``, the
    pulse's peak T1 acceleration, for a set that scales its reflex with it, the lumped reflex's or the Hill
    muscles': passive.PassiveJoints.for_pulse); the set itself for a case without a reflex clock."""
    start = settings.get("reflex_clock_start_s")
    if start is None:
        return passive
    return passive.for_pulse(start, settings.get("reflex_stimulus_m_s2"))


def reflex_amplitudes(passive) -> dict:
    """run.json's record of a set's reflex for its pulse (`case_reflex`): ``reflex_amplitude``, the lumped
    reflex's (1: full, hn_pin.passive.Damping), and for a set with Hill muscles ``muscle_reflex_amplitude``,
    their reflex's ceiling (1: full, hn_pin.muscles)."""
    out = {"reflex_amplitude": passive.damping_law.amplitude}
    if passive.muscles is not None:
        out["muscle_reflex_amplitude"] = passive.muscles.amplitude
    return out


def check_windows(case: Case, spec: Spec, specs: dict, t0: float, t_end: float) -> None:
    """Each scored response's ``window_s`` lies where it will be rated, checked before any run: within the
    run (t0 to t_end, s) and the record of its test data, and at least scoring.MIN_WINDOW_S long. A
    DataError names case.toml, the response and the span it may take."""
    from .scoring import MIN_WINDOW_S
    for name, sp in specs.items():
        w = sp.get("window_s")
        if not w or "unscored" in sp:
            continue
        data = sp.get("data", name)
        try:
            m = spec.measured.get("t1", {}).get("x") if data == RELATIVE_TO_T1 else data
            tt = case.channel(m).time
            lo, hi = max(t0, float(np.min(tt))), min(t_end, float(np.max(tt)))
        except (KeyError, AttributeError, TypeError):
            lo, hi = t0, t_end        # no test data to read: what scoring says of it comes later
        eps = 1e-9 * max(1.0, abs(hi))
        if not (w[0] >= lo - eps and w[1] <= hi + eps and w[1] - w[0] >= MIN_WINDOW_S):
            raise DataError(f"[responses.{name}] window_s = [{w[0]:g}, {w[1]:g}] s: expected a window of at least "
                            f"{1e3 * MIN_WINDOW_S:g} ms within {lo:g} to {hi:g} s, where the run and the test data "
                            f"of '{data}' overlap", path=case.path)


def _filter(y, dt, cfc, path):
    """SAE J211 CFC ``cfc`` filtered y (0: unfiltered); a record sampled too slowly for it is a DataError."""
    if not cfc:
        return np.asarray(y, float)
    try:
        return cfc_filter(y, dt, cfc)
    except DataError:
        raise
    except ValueError as e:
        raise DataError(f"cannot filter at CFC {cfc}: {e}", path=path) from None


def _pulse_axis(t, arrays, base, path=None):
    """The T1 acceleration whose start clocks the reflex: x (or z if x carries none), as sampled."""
    for a, col in (("x", 0), ("z", 1)):
        if a in arrays:
            q, y = arrays[a]
            y = y if q == "acceleration" else base.sample(t)[2][:, col]
            if np.max(np.abs(y)) > 0:
                return y
    raise DataError("no T1 acceleration along x or z to clock the reflex (set [case] reflex_start to a time in s)",
                    path=path)


def _spec_for(name: str) -> dict:
    from .cases import DERIVED_RESPONSES
    return dict(DERIVED_RESPONSES.get(name) or _default_response(name) or {})


def simulate(setup: Setup, hn: HeadNeck | None = None, **kw):
    """Run the setup (``kw`` passes on to :func:`hn_pin.simulation.simulate_run`, e.g. output_dt). With
    [case] gravity = false the run uses its own model with gravity switched off."""
    hn = hn or load_model()
    if not setup.gravity:
        hn = load_model(hn.urdf)
        hn.model.gravity.linear = np.zeros(3)
    run = simulate_run(setup.base, setup.passive, t_end=setup.t_end, dt=setup.dt, tone=setup.tone,
                       initial=setup.initial, hn=hn, contact=setup.contact, muscles=setup.muscles, **kw)
    run.settings.update(setup.settings, case=setup.case_id, title=setup.title, gravity=setup.gravity)
    return run


# ---------------------------------------------------------------------------------------- responses
def channel_code(spec: dict) -> str | None:
    """The ISO-MME code of a response's point / frame / quantity / direction (None for a computed
    quantity: a vertebra's angle, a head-fixed point). A level (``c2_c3``) is its joint angle."""
    if "channel" in spec:
        return spec["channel"]
    point, q = spec["point"], spec["quantity"]
    d = spec.get("direction", "y").upper()
    if point in LOC:
        loc = "THSPT100" if point == "t1" and q in ("force", "moment") else LOC[point]
        return f"11{loc}{FRAME[spec.get('frame', 'ground')]}{DIM[q]}{d}0"
    if point in BODIES or point == "head_point":
        return None
    return f"11NECK{level(point).code}00{DIM[q]}{d}0"


def _model(run, hn, spec) -> tuple[np.ndarray | None, str]:
    c, point, q = run.channels, spec.get("point"), spec.get("quantity")
    code = channel_code(spec)
    if point == "t1" and q in ("force", "moment") and spec.get("at") is not None:
        key = ("FO" if q == "force" else "MO") + spec.get("direction", "y").upper()
        loads = transfer_t1_load(c, spec["at"])  # a load cell at (x, z) in the T1 frame
        if key not in loads:
            return None, f"hn-pin has no T1 load {key} at a load cell (expected FOX, FOZ or MOY)"
        y = loads[key]
    elif code is not None:
        if code not in c:
            return None, f"hn-pin has no model channel {code} (known: hn_pin.channels.CHANNELS)"
        y = c[code]
    elif point in BODIES and q == "angle" and spec.get("frame") in ("t1", "ground"):
        i = BODIES.index(point)
        y = sum(c[C[lv.joint]] for lv in LEVELS[:i])
        y = y + c[C["t1_pitch"]] if spec["frame"] == "ground" else y
    elif point == "head_point" and q == "displacement" and spec.get("frame") in ("t1", "ground"):
        rx, rz = spec["at"]
        th = c[C["head_t1_angle"]] if spec["frame"] == "t1" else c[C["head_pitch"]]
        x0, z0 = (c[C["head_t1_x"]], c[C["head_t1_z"]]) if spec["frame"] == "t1" else (c[C["head_x"]], c[C["head_z"]])
        px, pz = rotate_y(th, rx, rz)
        y = (x0 + px - px[0]) if spec["direction"] == "x" else (z0 + pz - pz[0])
    elif point == "head_point" and q == "acceleration" and spec.get("frame") == "ground" and spec["direction"] in "xz":
        y = head_point_acceleration(c, spec["at"])[0 if spec["direction"] == "x" else 1]
    else:
        return None, (f"hn-pin cannot compute the {q} of {point} in the {spec.get('frame')} frame "
                      "(a vertebra: its angle; a head point: its displacement, or its x/z acceleration in the "
                      "ground frame)")
    if spec.get("cfc"):
        y = cfc_filter(y, float(run.t[1] - run.t[0]), spec["cfc"])
    if spec.get("from_start"):
        y = y - y[0]
    return y, ""


#: The channels a head-fixed point's acceleration is computed from (:func:`head_point_acceleration`).
HEAD_POINT_ACC = ("head_ax", "head_az", "head_alpha", "head_omega", "head_pitch")


def head_point_acceleration(channels, at) -> tuple[np.ndarray, np.ndarray]:
    """Ground-frame x, z acceleration (m/s²) of the head-fixed point ``at`` = (x, z) m in the head frame from
    the head CG: a_P = a_CG + alpha R'(phi) r - omega² R(phi) r (planar rigid body; phi the head pitch, rad,
    omega, alpha its rate and acceleration; R'(phi) r = R(phi + pi/2) r)."""
    c = channels
    phi, om, al = c[C["head_pitch"]], c[C["head_omega"]], c[C["head_alpha"]]
    px, pz = rotate_y(phi, *at)
    qx, qz = rotate_y(phi + np.pi / 2, *at)
    return (c[C["head_ax"]] + al * qx - om**2 * px, c[C["head_az"]] + al * qz - om**2 * pz)


def needed_codes(setup: Setup) -> tuple[str, ...]:
    """The model channels the case's responses read (what a batch of its runs must compute), sorted."""
    codes = set()
    for sp in setup.response_specs.values():
        if not sp:
            continue
        point, q = sp.get("point"), sp.get("quantity")
        if point == "t1" and q in ("force", "moment") and sp.get("at") is not None:
            codes |= set(T1_LOAD.values())
        elif (code := channel_code(sp)) is not None:
            codes.add(code)
        elif point in BODIES and q == "angle":
            codes |= {C[lv.joint] for lv in LEVELS} | {C["t1_pitch"]}
        elif point == "head_point":
            codes |= {C[k] for k in ("head_t1_angle", "head_pitch", "head_t1_x", "head_t1_z", "head_x", "head_z")
                      + HEAD_POINT_ACC}
    return tuple(sorted(codes & set(CHANNELS)))


def _head_offset(hn, q0, point: str, at=None) -> np.ndarray:
    """The head point (head CG, OC, or "head_point": the head-fixed point ``at`` = (x, z) m in the head frame
    from the CG) relative to the T1 origin at q0, in the T1 frame (x, z), m."""
    data = hn.data()
    pin.framesForwardKinematics(hn.model, data, q0)
    T1, H = data.oMf[hn.frames["t1"]], data.oMf[hn.frames["head_cg" if point == "head_point" else point]]
    p = H.translation + (H.rotation @ np.array([at[0], 0.0, at[1]]) if point == "head_point" else 0.0)
    r = T1.rotation.T @ (p - T1.translation)
    return np.array([r[0], r[2]])


def relative_to_t1(case: Case, measured: dict, offset) -> tuple[np.ndarray, dict]:
    """Per-test head point relative to T1 from the sled-frame [measured] channels: time and
    {"x", "z" (m, T1 frame), "angle" (rad)} -> {test: values}; the head starts at ``offset`` (x, z) m."""
    h, t1 = measured["head"], measured["t1"]
    ch = lambda n: case.channel(n).array()  # noqa: E731  (n_time, n_tests)
    hx = case.channel(h["x"])
    rel = head_relative_to_torso(hx.time, ch(h["x"]) + offset[0], ch(h["z"]) + offset[1], ch(h["pitch"]),
                                 ch(t1["x"]), ch(t1["z"]), ch(t1["pitch"]), *offset)
    return hx.time, {key: dict(zip(hx.tests, rel[name].T))
                     for key, name in (("x", "rel_x"), ("z", "rel_z"), ("angle", "rel_pitch"))}


def _reference(setup, spec, rel, step_why):
    case = setup.case
    want = spec.get("reference")
    if spec["data"] == RELATIVE_TO_T1:
        tt, r = rel
        runs = r["angle" if spec["quantity"] == "angle" else spec["direction"]]
        if spec.get("cfc"):
            runs = {k: cfc_filter(v, float(np.mean(np.diff(tt))), spec["cfc"]) for k, v in runs.items()}
        return Band.of_runs(tt, runs) if len(runs) > 1 and want != "curve" else Curve(tt, np.mean(list(runs.values()), 0))
    ch = case.channel(spec["data"])
    where = f"[responses] {spec['data']}"
    if isinstance(ch, Runs):
        runs = ch.runs
        if spec.get("cfc"):
            runs = {k: _filter(v, float(np.mean(np.diff(ch.time))), spec["cfc"], ch.path) for k, v in runs.items()}
        if want == "polygon":
            raise DataError(f"{where}: reference = 'polygon' but the file holds runs (time_s, one column per test)",
                            path=case.path)
        multi = len(runs) > 1 and not ch.is_single
        if want == "band" and not multi:
            raise DataError(f"{where}: reference = 'band' needs several tests, the file holds one", path=case.path)
        return Band.of_runs(ch.time, runs) if (want or ("band" if multi else "curve")) == "band" else \
            Curve(ch.time, np.mean(list(runs.values()), axis=0))
    assert isinstance(ch, Corridor)
    if want in (None, "polygon") and ch.is_polygon:
        return Polygon(ch.time, ch.value)
    if want == "polygon" or want == "band":
        raise DataError(f"{where}: reference = {want!r} but the file is a single curve (time increasing)",
                        path=case.path)
    return Curve(ch.time, ch.value)


def responses(setup: Setup, run, hn: HeadNeck | None = None) -> list[Response]:
    """The run's responses with their references (unscored ones with why), in the case's order."""
    hn = hn or load_model()
    spec = setup.spec
    rel = None
    if spec is not None and spec.measured:
        off = _head_offset(hn, run.q0, spec.measured.get("head_point", "head_cg"), spec.measured.get("head_at"))
        rel = relative_to_t1(setup.case, spec.measured, off)
    out = []
    for name, sp in setup.response_specs.items():
        q = sp.get("quantity", "")
        unit, scale = PLOT_UNIT.get(q, ("", 1.0))
        title = sp.get("title") or _title(name, sp)
        title += f" (CFC {sp['cfc']})" if sp.get("cfc") else ""
        y, why = _model(run, hn, sp) if sp else (None, f"hn-pin has no default for '{name}'")
        model = y if y is not None else np.zeros_like(run.t)
        if "unscored" in sp:
            why = sp["unscored"]
        elif setup.case is None and not why:
            why = NO_DATA
        ref = None
        if not why:
            ref = _reference(setup, sp, rel, why)
        w = sp.get("window_s")
        out.append(Response(name, title, unit, scale, model, ref, why, tuple(w) if w else None, sp))
    if spec is not None:
        out += [Response(n, n, "", 1.0, np.zeros_like(run.t), None, why) for n, why in spec.unscored.items()]
    return out


def _title(name: str, sp: dict) -> str:
    """A plot title: the known name's, a level's "C2-C3 rotation", else the quantity; the test file named."""
    key = name.removesuffix("_average").removesuffix("_humm")
    point = sp.get("point", "")
    if key in TITLES:
        title = TITLES[key]
    elif point and point not in LOC and point not in BODIES and point != "head_point" and sp.get("quantity") == "angle":
        title = f"{level(point).anatomical} rotation"
    else:
        title = " ".join(str(sp.get(k, "")) for k in ("point", "quantity", "direction", "frame")).strip() or name
    data = sp.get("data", name)
    return title + (f" ({data})" if data not in (name, RELATIVE_TO_T1) else f" ({name})" if key != name or
                    key not in TITLES else "")


def score(setup: Setup, run, hn: HeadNeck | None = None, plots=None) -> dict:
    """scores.json content (:func:`hn_pin.scores.score_responses`) of a finished run; plots into `plots`."""
    return score_responses(run, responses(setup, run, hn), plots, setup.case_id, setup.title)


def score_many(setup: Setup, runs, hn: HeadNeck | None = None) -> list[dict]:
    """:func:`score` (no plots) of many finished runs of one setup, e.g. a batch of parameter variants: every
    scored channel of every run rated in one lockstep pass (:func:`hn_pin.scores.score_runs`), each result
    equal to score(setup, run). The references (test data filtered, relative to T1) depend on a run only
    through its initial configuration q0, so runs of one q0 share those of the first of them."""
    hn = hn or load_model()
    first, per_run = {}, []
    for run in runs:
        key = np.asarray(run.q0, dtype=float).tobytes()
        if key not in first:
            first[key] = responses(setup, run, hn)
            per_run.append(first[key])
            continue
        rs = []
        for r in first[key]:
            y = _model(run, hn, r.spec)[0] if r.spec else None
            rs.append(replace(r, model=y if y is not None else np.zeros_like(run.t)))
        per_run.append(rs)
    return score_runs(runs, per_run, setup.case_id, setup.title)


def prepare(case: Case | None, kind: str, **options):
    """The seam for parameter studies: ``(base, adjust, scoring)`` of a case.

    base: the :class:`~hn_pin.motion.BaseMotion` the case drives T1 with. adjust: a function
    PassiveJoints -> PassiveJoints that applies the case's adjustments (the reflex clock of a volunteer
    case) to any parameter set. scoring: a function ``(run, hn=None) -> dict`` giving the scores.json
    content of a run of that base (no plots). options as for :func:`build` (params is ignored: the sweep
    brings its own parameter sets). Runs must use the same tone and initial posture:
    ``setup.tone``, ``setup.initial`` and ``setup.t_end`` of ``build(case, kind, **options)``.
    """
    options.pop("params", None)
    setup = build(case, kind, **options)
    def adjust(passive):
        return case_reflex(passive, setup.settings)

    def scoring(run, hn=None):
        return score(setup, run, hn)
    return setup.base, adjust, scoring


def display(setup: Setup, run, hn: HeadNeck | None = None):
    """(trace, sled) for the playback: the measured head path drawn on the model's T1 (ground frame, m)
    and T1's x, z in the sled frame, where the case has [measured] sled-frame channels; else (None, None)
    (a frontal kind without data rides with the sled: zeros)."""
    spec = setup.spec
    if spec is None or not spec.measured:
        return None, (np.zeros((len(run.t), 2)) if setup.kind.name == "frontal" and setup.case is None else None)
    hn = hn or load_model()
    off = _head_offset(hn, run.q0, spec.measured.get("head_point", "head_cg"), spec.measured.get("head_at"))
    tt, rel = relative_to_t1(setup.case, spec.measured, off)
    rx = np.interp(run.t, tt, np.mean(list(rel["x"].values()), axis=0)) + off[0]
    rz = np.interp(run.t, tt, np.mean(list(rel["z"].values()), axis=0)) + off[1]
    c = run.channels
    g, x0, z0 = c[C["t1_pitch"]], c[C["t1_x"]] + run.q0[0], c[C["t1_z"]] + run.q0[1]
    px, pz = rotate_y(g, rx, rz)
    trace = np.column_stack([x0 + px, np.zeros_like(g), z0 + pz])
    m = spec.measured["t1"]
    sled = np.column_stack([np.interp(run.t, setup.case.channel(m[a]).time, setup.case.channel(m[a]).mean())
                            for a in ("x", "z")]) + run.q0[:2]
    return trace, sled

