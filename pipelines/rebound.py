"""The scenario that motivates the seed: an emergency brake (about 1 g for 0.6 s, the occupant flexing
forward) followed by the rear impact of pipelines.rear, in one run; compared with each phase alone.

    python -m pipelines.rebound [--params FILE] [--out out/rebound] [--dt 1e-4]

A car, not the inclined lab sled: T1 upright and moving along the ground x axis. The brake pulse is a
trapezoid: -9.81 m/s^2 reached in 0.1 s, held 0.4 s, released over 0.1 s (0-0.6 s); the rear pulse (the
seed's sled figures, hn_pin.pulses.rear_pulse, as in pipelines.rear) starts at 0.6 s. Muscle tone on;
volunteer damping whose reflex is triggered by each pulse (the damping is the larger of the two reflex
profiles), each scaled by its own pulse's stimulus for a set with reflex_full_at
(hn_pin.passive.Damping.for_pulse; run.json's reflex_pulses). A Hill-muscle set's reflex, which acts
throughout a run, is scaled by the run's strongest pulse (run.json's muscle_reflex). The three runs (both
phases, brake only, rear only) share the time axis, so their curves overlay directly.
"""
from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np

from hn_pin import channels as chn
from hn_pin import pulses
from hn_pin.pulses import rear_pulse
from hn_pin.criteria import summary as criteria
from hn_pin.model import load_model
from hn_pin.names import GRAVITY
from hn_pin.motion import BaseMotion
from hn_pin.passive import DEFAULT_VOLUNTEER, ReflexEnvelope, load_passive, reflex_stimulus
from hn_pin.plots import time_plot
from hn_pin.simulation import simulate_run

from .common import check_output, check_steps, finish, main_guard, output, parser, report_warnings, view

BRAKE = {"level_m_s2": -GRAVITY, "rise_s": 0.1, "hold_s": 0.4, "fall_s": 0.1}
REAR_START = 0.6  # s
DURATION = 1.1  # s
COMPARE = [("head_t1_angle", "head rotation relative to T1", "deg", np.degrees(1.0)),
           ("head_t1_x", "head CG x displacement relative to T1", "mm", 1e3),
           ("upper_my", "upper neck (OC) moment, flexion +", "N·m", 1.0),
           ("upper_fx", "upper neck (OC) shear (hn-pin sign)", "N", 1.0),
           ("upper_fz", "upper neck (OC) axial force, tension +", "N", 1.0),
           ("lower_my", "lower neck (C7-T1) moment, flexion +", "N·m", 1.0)]


def brake_pulse(t):
    b = BRAKE
    return pulses.trapezoid(t, 0.0, b["rise_s"], b["hold_s"], b["fall_s"], b["level_m_s2"])


def run_phases(params=None, dt=1e-4):
    hn = load_model()
    passive = load_passive(params or DEFAULT_VOLUNTEER)
    t = pulses.grid(DURATION)
    pulse = {"brake": (0.0, brake_pulse(t)), "rear": (REAR_START, rear_pulse(t, REAR_START))}
    stimulus = {p: reflex_stimulus(a) for p, (_, a) in pulse.items()}
    # each pulse clocks its own reflex, scaled by its own stimulus (passive.Damping.for_pulse)
    reflex = {p: passive.damping_law.for_pulse(start, stimulus[p]) for p, (start, _) in pulse.items()}
    runs = {}
    for name, on in (("both", ("brake", "rear")), ("brake_only", ("brake",)), ("rear_only", ("rear",))):
        a = sum(pulse[p][1] for p in on)
        base = BaseMotion.along_line(t, a, source=f"rebound scenario, {name.replace('_', ' ')}")
        damping = reflex[on[0]] if len(on) == 1 else ReflexEnvelope(*(reflex[p] for p in on))
        # a muscle set's reflex has one amplitude per run (its feedback runs throughout): the strongest pulse's
        strongest = max(stimulus[p] for p in on)
        run_set = replace(passive, damping_law=damping).for_stimulus(strongest)
        run = simulate_run(base, run_set, dt=dt, tone=True, hn=hn)
        run.settings["reflex_pulses"] = {p: {"reflex_clock_start_s": pulse[p][0],
                                             "reflex_stimulus_m_s2": stimulus[p],
                                             "reflex_amplitude": reflex[p].amplitude} for p in on}
        if run_set.muscles is not None:
            run.settings["muscle_reflex"] = {"reflex_stimulus_m_s2": strongest,
                                             "reflex_amplitude": run_set.muscles.amplitude}
        runs[name] = run
    return hn, runs


def peaks(run) -> dict:
    out = {}
    for key, *_ in COMPARE:
        y = run.channels[chn.C[key]]
        out[key] = {"max": float(np.max(y)), "min": float(np.min(y)),
                    "t_max_s": float(run.t[np.argmax(y)]), "t_min_s": float(run.t[np.argmin(y)])}
    return out


def main(argv=None) -> int:
    ap = parser(__doc__.splitlines()[0], "out/rebound", case=False)
    args = ap.parse_args(argv)

    def go():
        check_steps(args.dt, 0.0, DURATION, what=f"the scenario's runs (0 to {DURATION:g} s)")
        check_output(args)
        hn, runs = run_phases(args.params, args.dt)
        both = runs["both"]
        summary = {"case": "rebound", "title": "emergency brake, then rear impact", "brake": BRAKE, "rear_start_s": REAR_START,
                   "phases": {k: {"peaks": peaks(r), "criteria": criteria(r.channels, r.t)} for k, r in runs.items()},
                   "unscored": {"all": "a scenario, not a test: there are no test data to score against"}}
        title = "emergency brake, then rear impact"
        with output(args) as d:
            vehicle = np.zeros((len(both.t), 2))  # T1 rides with the seat: show the run from the vehicle
            finish(d, both, hn, {"pipeline": "rebound"}, summary, title, n_posture=8, sled=vehicle)
            for key, title_k, unit, scale in COMPARE:
                extra = [(label, r.t, scale * r.channels[chn.C[key]]) for label, r in
                         (("brake only", runs["brake_only"]), ("rear only", runs["rear_only"]))]
                time_plot(d / "plots" / f"{key}.png", f"{title_k}: brake then rear impact", unit,
                          model=(both.t, scale * both.channels[chn.C[key]]), extra=extra)
        print(f"rebound -> {args.out}")
        for k, v in summary["phases"].items():
            p = v["peaks"]
            print(f"  {k:10s} head rel. T1 {np.degrees(p['head_t1_angle']['min']):+6.1f} .. "
                  f"{np.degrees(p['head_t1_angle']['max']):+6.1f} deg, OC moment {p['upper_my']['min']:+6.1f} .. "
                  f"{p['upper_my']['max']:+6.1f} N m, NIC {v['criteria']['NIC_m2_s2']:.2f} m^2/s^2")
        report_warnings(both)
        view(args, both, hn, title, sled=np.zeros((len(both.t), 2)))
        return 0
    return main_guard(go)


if __name__ == "__main__":
    sys.exit(main())
