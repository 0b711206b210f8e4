"""The seed's muscle-tone check (section 5.2, Figs 38-40): the chain at rest on an inclined T1.

    python -m pipelines.static [--t1-angle 35] [--duration 1.0] [--no-muscle-tone] [--out out/static]

With muscle tone the chain must hold its posture (every relative angle within 1e-4 degrees); without it
the head sinks under gravity. A parameter set with Hill muscles (`--params`, e.g. volunteer_muscles.toml)
also gets the rest-hold test of its reflex control at that T1 inclination (hn_pin.simulation.REST_HOLD: the
head kicked at 0.05 rad/s must stay within 1 deg for 1 s; the identification's constraint): summary.json's
``rest_hold_deg`` and ``rest_hold``. Writes summary.json, timeseries.csv, run.json and plots/.
"""
from __future__ import annotations

import sys

import numpy as np

from hn_pin.model import load_model
from hn_pin.motion import BaseMotion
from hn_pin.names import NECK_JOINTS
from hn_pin.passive import DEFAULT_VOLUNTEER, load_passive
from hn_pin.plots import time_plot
from hn_pin.simulation import REST_HOLD, rest_deviation_deg, simulate_run

from .common import (check_output, check_steps, finish, main_guard, output, parser, positive_float, report_warnings,
                     t1_angle, view)


#: s: the spacing of the static run's output samples (a whole number of steps near it, at least one).
OUTPUT_DT = 5e-4


def output_step(dt: float) -> float:
    """The output spacing for step dt: the multiple of dt nearest OUTPUT_DT (at least dt)."""
    return dt * max(1, round(OUTPUT_DT / dt))


def run_static(t1_angle_deg: float, duration: float, tone: bool, params=None, dt: float = 1e-4,
               output_dt: float | None = None):
    output_dt = output_step(dt) if output_dt is None else output_dt
    hn = load_model()
    passive = load_passive(params or DEFAULT_VOLUNTEER)
    base = BaseMotion.still(np.radians(t1_angle_deg), duration)
    run = simulate_run(base, passive, dt=dt, output_dt=output_dt, tone=tone, hn=hn)
    drift = np.degrees(np.max(np.abs(run.traj.q - run.traj.q[0])))
    summary = {"t1_angle_deg": t1_angle_deg, "muscle_tone": tone, "duration_s": duration,
               "max_relative_angle_drift_deg": float(drift),
               "max_drift_by_joint_deg": dict(zip(NECK_JOINTS, np.degrees(
                   np.max(np.abs(run.traj.q - run.traj.q[0]), axis=0)).tolist())),
               "head_pitch_change_deg": float(np.degrees(run.traj.q[-1].sum() - run.traj.q[0].sum()))}
    if passive.muscles is not None and tone:   # the reflex loop's own stability at rest
        dev = rest_deviation_deg(passive, hn, t1_angle_deg)
        summary.update(rest_hold_deg=dev, rest_hold=bool(dev <= REST_HOLD["tolerance_deg"]))
    return hn, run, summary


def main(argv=None) -> int:
    ap = parser(__doc__.splitlines()[0], "out/static", case=False)
    ap.add_argument("--t1-angle", type=t1_angle, default=35.0,
                    help="T1 inclination, degrees, flexion + (default 35; within +/-90)")
    ap.add_argument("--duration", type=positive_float, default=1.0, help="seconds at rest (default 1.0)")
    ap.add_argument("--no-muscle-tone", action="store_true", help="switch the muscle-tone torques off")
    args = ap.parse_args(argv)

    def go():
        check_steps(args.dt, 0.0, args.duration, what=f"the run (--duration {args.duration:g})",
                    output_dt=output_step(args.dt))
        check_output(args)
        hn, run, summary = run_static(args.t1_angle, args.duration, not args.no_muscle_tone, args.params, args.dt)
        title = f"static check, T1 inclined {args.t1_angle:g}°"
        with output(args) as d:
            finish(d, run, hn, {"pipeline": "static"}, summary, title, scores_name="summary.json")
            series = [(j, run.t, np.degrees(run.traj.q[:, k] - run.traj.q[0, k])) for k, j in enumerate(NECK_JOINTS)]
            time_plot(d / "plots" / "relative_angles.png",
                      f"relative angles from the initial posture, T1 at {args.t1_angle:g}°, "
                      f"muscle tone {'on' if summary['muscle_tone'] else 'off'}", "angle change (deg)", extra=series)
        print(f"T1 {args.t1_angle:g} deg, muscle tone {'on' if summary['muscle_tone'] else 'off'}: "
              f"max relative-angle drift {summary['max_relative_angle_drift_deg']:.3g} deg over {args.duration:g} s "
              f"-> {args.out}")
        if "rest_hold" in summary:
            print(f"rest hold (Hill muscles): a {REST_HOLD['kick_rad_s']:g} rad/s kick at the head moves it "
                  f"{summary['rest_hold_deg']:.3g} deg within {REST_HOLD['t_end_s']:g} s: "
                  f"{'holds' if summary['rest_hold'] else 'does not hold'} (tolerance {REST_HOLD['tolerance_deg']:g} deg)")
        report_warnings(run)
        view(args, run, hn, title)
        return 0
    return main_guard(go)


if __name__ == "__main__":
    sys.exit(main())
