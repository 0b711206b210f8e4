"""NBDL 15 g frontal sled, human volunteers (seed 5.4, Figs 63-79), scored against the seven runs.

    python -m pipelines.frontal [--data DIR | --case DIR] [--params FILE] [--out out/frontal] [--no-t1-z]

Input: the mean of the runs' T1 motion, SAE J211 CFC 60 filtered: x from the inertial acceleration t1_ax
integrated twice (in a frame moving at the sled's initial speed; t1_x is relative to the sled and would
miss the sled's own deceleration), z and pitch from the measured displacements t1_z, t1_pitch (the sled
does not move vertically or rotate, so these are ground-frame values). The seed drops z (its Fig. 70
deviation is what it blames on that); hn-pin keeps it, because t1_z is smooth and consistent with t1_az,
and --no-t1-z reproduces the seed's choice. Volunteer settings: muscle tone on, EMG damping whose reflex
clock starts with the pulse (first |t1_ax| above 5 % of its peak).

Responses (the seed's set): head rotation relative to T1; head CG displacement relative to T1 (x, z, T1
frame); head CG acceleration (x, z, sled = ground axes); head angular acceleration; also head pitch in the
ground. The test channels refer to one head point that the distributor does not name; hn-pin compares it
with the model's head CG (assumption). Relative displacements need the initial head-to-T1 offset, which
the data (every channel starts at 0) do not give: the model's own neutral offset is used for both.
Accelerations of test and model are CFC 60 filtered (the runs are sampled at 2 kHz, too slow for CFC 180).

These are the defaults of the "frontal" kind (hn_pin.cases.KIND_DEFAULTS): any case folder of direction
"frontal" runs here, its case.toml overriding them (docs/cases.md); hn_pin.runner does the work.
"""
from __future__ import annotations

import sys

from .common import find_case, main_guard, parser, run_case

KIND = "frontal"


def main(argv=None) -> int:
    ap = parser(__doc__.splitlines()[0], "out/frontal")
    ap.add_argument("--no-t1-z", action="store_true", help="drop the T1 z input, as the seed does")
    args = ap.parse_args(argv)

    def go():
        from hn_pin.cases import DEFAULT_CASE_ID   # not the runner: run_case forks its helper first
        case = find_case(args, DEFAULT_CASE_ID[KIND])
        return run_case(args, KIND, "frontal", case, {"drop_inputs": ("z",) if args.no_t1_z else ()}, n_posture=7)
    return main_guard(go)


if __name__ == "__main__":
    sys.exit(main())
