"""Cadaver rear impacts: Stemper et al. 2004 PMHS head-neck complexes at 2.6 m/s, scored against the
published corridors; and the seed's own whole-cadaver cases, listed with why they cannot be scored.

    python -m pipelines.cadaver [--data DIR | --case DIR] [--params FILE] [--out out/cadaver] [--t1-angle 0]

Input: the T1 (potting) anterior acceleration, SAE J211 CFC 60 filtered, no T1 rotation; after the
recorded pulse ends (0.11 s) T1 keeps its velocity, so the run covers the corridors (to ~0.135 s).
Cadaver settings: no muscle tone, constant damping (4 N m s/rad, the seed's), gravity on. The chain
starts at rest in the positioned test posture (--initial neutral, the default); gravity acts from t = 0.
--initial passive starts instead from the posture the ligamentous springs alone would hold against
gravity, which for these segment-test springs is a head sagged some 70 deg forward: a sensitivity check,
not the test posture. Angles and retraction are changes from the initial posture, as the corridors are.

T1 inclination: the specimens' T1 anterior body was inclined 25 deg with the Frankfort plane horizontal.
The seed's neutral posture (Table 1) already has the head level with the lower neck leaning 20.8 deg
forward of T1's frame, so hn-pin takes the test posture as that neutral posture with the T1 frame upright
(--t1-angle 0, the default); --t1-angle tilts the whole chain instead.

These are the defaults of the "cadaver" kind (hn_pin.cases.KIND_DEFAULTS): any case folder of direction
"rear" runs here, its case.toml overriding them (docs/cases.md); hn_pin.runner does the work.
"""
from __future__ import annotations

import sys

from .common import find_case, main_guard, parser, run_case, t1_angle

KIND = "cadaver"


def torso_check(args) -> dict:
    """The seed's equation (1) verified on the NBDL runs, if that case is in the data folder."""
    from hn_pin.cases import DEFAULT_CASE_ID, load_case
    from hn_pin.io import data_root
    from hn_pin.torso import verify_nbdl
    root = data_root(getattr(args, "data", None))
    folder = root / DEFAULT_CASE_ID["frontal"] if root else None
    if folder is None or not folder.is_dir():
        return {"status": "not run: the NBDL case (head and T1 both measured) is not in the data folder"}
    return verify_nbdl(load_case(folder))


def main(argv=None) -> int:
    ap = parser(__doc__.splitlines()[0], "out/cadaver")
    ap.add_argument("--t1-angle", type=t1_angle, default=None,
                    help="T1 frame inclination, deg (default: the case's t1_inclination_deg, 0; see --help text)")
    ap.add_argument("--initial", choices=("neutral", "passive"), default=None,
                    help="initial posture: the positioned neutral posture (default) or the passive sag")
    args = ap.parse_args(argv)

    def go():
        from hn_pin.cases import DEFAULT_CASE_ID, seed_case_status  # not the runner: run_case forks first
        case = find_case(args, DEFAULT_CASE_ID[KIND])
        seed = seed_case_status("cadaver")

        def extra(scores):
            scores["seed_cases"] = seed
            scores["torso_kinematics_check"] = torso_check(args)
        code = run_case(args, KIND, "cadaver", case, {"t1_angle_deg": args.t1_angle, "initial": args.initial}, extra)
        for k, v in seed.items():
            print(f"  seed case {k}: cannot be scored: {v['why']}")
        return code
    return main_guard(go)


if __name__ == "__main__":
    sys.exit(main())
