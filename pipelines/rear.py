"""The seed's volunteer rear impact (section 5.3, Figs 41-57): rigid seat, 20 deg seatback, 10 deg inclined
sled, no head restraint. Its corridors are not public: the responses are reported, unscored.

    python -m pipelines.rear [--params FILE] [--out out/rear] [--dt 1e-4]

T1 input, built from the seed's sled figures (the volunteers' T1 accelerations, its Figs 43-45, are not
public): the sled reaches the damper at 1.722 m/s rearward and leaves at 0.527 m/s forward with a peak of
27 m/s^2, so the pulse is a half-sine of 27 m/s^2 whose area is the velocity change 2.249 m/s (0.131 s),
along the rails (10 deg to the horizontal, rising to the front), with no T1 rotation relative to the sled:
T1 is taken to move with the rigid seat. The chain starts in the neutral posture pitched with the sled
(T1 at -10 deg, the seatback's 20 deg recline taken up below T1), held by muscle tone; volunteer damping,
its reflex clocked from the pulse's start and, for a set with reflex_full_at, scaled by the pulse's stimulus
(T1's peak x acceleration) as hn_pin.runner scales a case's.
"""
from __future__ import annotations

import sys

import numpy as np

from hn_pin import channels as chn
from hn_pin import pulses
from hn_pin.cases import seed_case_status
from hn_pin.pulses import SEED_REAR_SLED, rear_pulse
from hn_pin.scores import Response, print_scores, score_responses
from hn_pin.criteria import summary as criteria
from hn_pin.model import load_model
from hn_pin.motion import BaseMotion
from hn_pin.passive import DEFAULT_VOLUNTEER, load_passive, reflex_stimulus
from hn_pin.runner import case_reflex, reflex_amplitudes
from hn_pin.simulation import simulate_run

from .common import check_output, check_steps, finish, main_guard, output, parser, report_warnings, view

SLED = SEED_REAR_SLED  # the seed's sled figures (section 5.3), hn_pin.pulses
DURATION = 0.4  # s: the pulse (0.131 s) and the head's rebound


def run_rear(params=None, dt=1e-4):
    hn = load_model()
    t = pulses.grid(DURATION)
    source = ("seed 5.3 sled figures: half-sine 27 m/s^2, delta-v 2.249 m/s along 10 deg rails, "
              "T1 moving with the seat")
    incline = np.radians(SLED["incline_deg"])
    a = rear_pulse(t)
    base = BaseMotion.along_line(t, a, incline, -incline, source)
    # the reflex clocked from the pulse's start, its stimulus T1's x acceleration: as hn_pin.runner.build does
    reflex = {"reflex_clock_start_s": 0.0, "reflex_stimulus_m_s2": reflex_stimulus(np.cos(incline) * a)}
    passive = case_reflex(load_passive(params or DEFAULT_VOLUNTEER), reflex)
    run = simulate_run(base, passive, dt=dt, tone=True, hn=hn)
    run.settings.update(reflex, **reflex_amplitudes(passive))
    return hn, run


def responses(run):
    c = run.channels
    why = "corridors not public (seed Figs 49-57)"
    deg, mm = np.degrees(1.0), 1e3
    return [Response(name, title, unit, scale, c[chn.C[key]], None, why) for name, key, title, unit, scale in (
        ("head_t1_x", "head_t1_x", "head CG x displacement relative to T1 (= sled), T1 frame", "mm", mm),
        ("head_t1_z", "head_t1_z", "head CG z displacement relative to T1 (= sled), T1 frame", "mm", mm),
        ("head_ax_local", "head_ax_local", "head CG x acceleration, head frame", "m/s²", 1.0),
        ("head_az_local", "head_az_local", "head CG z acceleration, head frame", "m/s²", 1.0),
        ("head_t1_angle", "head_t1_angle", "head rotation relative to T1 (= sled)", "deg", deg),
        ("upper_my", "upper_my", "upper neck (OC) moment, flexion +", "N·m", 1.0),
        ("upper_fx", "upper_fx", "upper neck (OC) shear force (hn-pin sign)", "N", 1.0),
    )]


def main(argv=None) -> int:
    ap = parser(__doc__.splitlines()[0], "out/rear", case=False)
    args = ap.parse_args(argv)

    def go():
        check_steps(args.dt, 0.0, DURATION, what=f"the rear-impact run (0 to {DURATION:g} s)")
        check_output(args)
        hn, run = run_rear(args.params, args.dt)
        title = "volunteer rear impact (seed 5.3)"
        with output(args) as d:
            (d / "plots").mkdir()
            scores = score_responses(run, responses(run), d / "plots", "seed-volunteer-rear", title)
            scores["criteria"] = criteria(run.channels, run.t)
            scores["seed_cases"] = seed_case_status("rear")
            finish(d, run, hn, {"pipeline": "rear", "case": "seed-volunteer-rear", "title": title, "sled": SLED}, scores, title)
        print(f"rear ({run.settings['base_motion']}) -> {args.out}")
        print_scores(scores)
        report_warnings(run)
        view(args, run, hn, title)
        return 0
    return main_guard(go)


if __name__ == "__main__":
    sys.exit(main())
