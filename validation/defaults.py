"""The default parameter sets, identified: hn_pin/params/cadaver.toml, volunteer.toml, volunteer_muscles.toml
and springs_identified.toml.

    python -m validation.defaults --data DIR [--write] [--seed S] [--budget-cadaver N] [--budget-volunteer N]
                                  [--budget-muscles N]

One passive neck for frontal and rear impacts, and two active necks on it, in three identifications
(hn_pin.identify, differential evolution, seeded):

1. The passive (cadaver) neck on the PMHS rear-impact case (Stemper 2004, 2.6 m/s) together with the segment
   tests (the objective's penalty): of the cadaver space (hn_pin/params/spaces/cadaver.toml), only the
   parameters this case identifies (:data:`CADAVER_KEYS`; the Morris screening of validation/SENSITIVITY.md:
   damping, the extension moment scale and the extension stiffening) and the extension end of range, within
   the per-level ranges White and Panjabi report (the space's bounds). The flexion laws and the upper-cervical
   extension levels, which the case does not identify, stay at the segment-test fit (springs_fitted.toml):
   fitting them here would fit noise, and they are what a frontal or another rear case loads. The
   identified spring laws are written once, as springs_identified.toml, which both default sets name.
2. The active (volunteer) neck on the NBDL 15 g frontal runs, on those same springs and with the cadaver
   set's damping as its passive (pre-reflex) damping c_passive: every parameter of the
   volunteer space :data:`VOLUNTEER_SPACE`, the activation model: it predicts a left-out volunteer as
   the trapezoid does (validation/CROSSVAL.md), and its parameters are physiological quantities with
   literature ranges.
3. The Hill-muscle neck (hn_pin.muscles) on the NBDL 15 g frontal runs, on the same springs and damping:
   its reflex controller's few parameters (:data:`MUSCLE_SPACE`: delays, vestibular and stretch gains,
   co-contraction), from volunteer_hill.toml's starting values; the muscles' geometry and Hill parameters
   are the Mortensen 2018 model's and are not identified.

Without --write everything goes to --out (default out/defaults); with --write the three parameter files go
into hn_pin/params/ (the sets they replace are kept there: cadaver_segment.toml, volunteer_grid.toml, and the
seed's one-curve cadaver_uniform.toml), and a summary with the plots into validation/DEFAULTS.md and
validation/plots/identify_*.png. Each identified value's source in the files gives the case, objective,
optimiser, budget, seed and date.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from hn_pin import identify as idf
from hn_pin.io import data_root
from hn_pin.params import absolute_files, load_toml
from hn_pin.passive import DEFAULT_CADAVER, PARAMS_DIR

ROOT = Path(__file__).resolve().parent.parent
STEMPER, NBDL = "stemper-2004-rear-2.6", "nbdl-15g-frontal"
#: The cadaver-space parameters the PMHS case identifies (validation/SENSITIVITY.md, Morris mu*).
CADAVER_KEYS = ("damping.c", "joints.*.ae", "joints.*.beta_e", "joints.*.rom_e")
#: The volunteer space the default set is identified in (validation/CROSSVAL.md compares it with the trapezoid's).
VOLUNTEER_SPACE = idf.SPACES_DIR / "volunteer_active.toml"
#: The Hill-muscle neck's controller space (its base: volunteer_hill.toml's starting values).
MUSCLE_SPACE = idf.SPACES_DIR / "volunteer_muscles.toml"
SPRINGS = "springs_identified.toml"


def identify_cadaver(data, budget: int, seed: int, dt: float):
    space = idf.load_space(idf.DEFAULT_SPACES["cadaver"]).only(CADAVER_KEYS)
    return idf.identify(space, [STEMPER], data, budget=budget, seed=seed, dt=dt)


def rebased(params: Path, folder: Path, name: str, springs=None, c_passive: float | None = None,
            why: str = "", translation: dict | None = None, damping_key: str = "c_passive") -> Path:
    """A copy of parameter file `params` in `folder`, named `name`, whose ``springs`` is `springs` (a path,
    written as given: relative to `folder`, or absolute) and, if given, whose passive damping c_passive
    (N.m.s/rad; [damping] `damping_key`: a lumped active neck's c_passive, or a muscle neck's constant c) is
    `c_passive` with `why` as its source, and which carries the [translation] section
    `translation` (hn_pin.translation). Everything else as in `params`, sources included."""
    doc = load_toml(params)
    if translation is not None:
        doc["translation"] = translation
    if springs is not None:
        doc["springs"] = str(springs)
    absolute_files(doc, Path(params).parent, ("contact",))  # the contact file, named from wherever the copy lies
    if c_passive is not None:
        d = doc.get("damping", {})
        if damping_key not in d:
            raise idf.IdentifyError(f"{params}: [damping] has no {damping_key} to set")
        d[damping_key] = {"value": float(c_passive), "unit": "N.m.s/rad", "source": why}
    path = folder / name
    path.write_text(idf.dump_toml(doc, f"{idf.shown_path(params)}, rebased by validation.defaults"))
    return path


def shared_passive_damping(cadaver_params: Path = None) -> tuple[float, str]:
    """(c, source) of the one passive neck's damping: the cadaver set's constant c, which the volunteer's
    pre-reflex damping c_passive takes."""
    cadaver_params = Path(cadaver_params or DEFAULT_CADAVER)
    c = load_toml(cadaver_params)["damping"]["c"]
    return float(c["value"]), (f"the one passive neck: {cadaver_params.name}'s damping c (the passive, pre-reflex "
                               f"damping of the neck; its source: {c['source'][:200]}...)")


def identify_volunteer(data, folder: Path, budget: int, seed: int, dt: float, cadaver_params: Path):
    """The volunteer space on the cadaver set's springs and passive damping, identified on NBDL."""
    space = idf.load_space(VOLUNTEER_SPACE)
    c, why = shared_passive_damping(cadaver_params)
    base = rebased(space.params, folder, "volunteer_base.toml", springs=SPRINGS, c_passive=c, why=why)
    return idf.identify(space.with_params(base), [NBDL], data, budget=budget, seed=seed, dt=dt)


def identify_muscles(data, folder: Path, budget: int, seed: int, dt: float, cadaver_params: Path):
    """The muscle controller's space on the cadaver set's springs and damping, identified on NBDL."""
    space = idf.load_space(MUSCLE_SPACE)
    c, why = shared_passive_damping(cadaver_params)
    base = rebased(space.params, folder, "muscles_base.toml", springs=SPRINGS, c_passive=c, why=why, damping_key="c")
    return idf.identify(space.with_params(base), [NBDL], data, budget=budget, seed=seed, dt=dt)


def brake_flexion_deg(params) -> float:
    """Peak head flexion relative to T1 (deg) of `params` in pipelines.rebound's brake phase alone."""
    import math

    from pipelines.rebound import peaks, run_phases
    _, runs = run_phases(params)
    return math.degrees(peaks(runs["brake_only"])["head_t1_angle"]["max"])


def write_set(folder: Path, name: str, res, date: str, data, header: str, springs: bool) -> tuple[Path, dict]:
    """The identified set `name` (and, with `springs`, its spring file) in `folder`; a volunteer set's reflex
    (lumped or muscles') full at its case's stimulus (hn_pin.identify.with_reflex_full_at; a cadaver set has
    none)."""
    doc, sdoc = idf.parameter_doc(res, res.best.u, date, SPRINGS, data=data)
    doc = idf.with_reflex_full_at(doc, data, res.cases)[0]
    path = folder / name
    path.write_text(idf.dump_toml(doc, header))
    if springs:
        (folder / SPRINGS).write_text(idf.dump_toml(sdoc, header + "\nSpring laws: springs_fitted.toml's, with the "
                                                    "identified quantities replaced; both default sets name this file."))
    return path, doc


def summary(sets, scores: dict, date: str, seed: int) -> list[str]:
    """DEFAULTS.md: per identified set (name, title, result, case, budget, base shown), its space, bounds,
    values and scores."""
    L = ["# The default parameter sets, identified", "",
         f"Generated by `python -m validation.defaults --write` ({date}); do not edit by hand. Scores: ISO/TS 18571, "
         "mean over the case's scored channels, re-scored through the pipelines (`--params`).", ""]
    for name, title, res, case, budget, base in sets:
        before, after = scores[name]
        L += [f"## {title}", "",
              f"Case `{case}`; space `{idf.shown_path(res.space.path)}`, parameters "
              + ", ".join(f"`{p.key}`" for p in res.space.parameters)
              + f"; base set `{base}`; differential evolution, population {res.population}, {res.generations} "
              f"generations, budget {budget} runs, seed {seed}.", "",
              "| parameter | bounds | unit | base | identified |", "|---|---|---|---|---|"]
        for p in res.space.parameters:
            L.append(f"| `{p.key}` ({p.mode}) | {p.lo:g} – {p.hi:g} | {p.unit} | {p.initial:.4g} | "
                     f"{res.best.values[p.key]:.4g} |")
        L += ["", f"Score on `{case}` (a fit): base {before:.3f} → identified {after:.3f}.", ""]
        if f"brake_{name}" in scores:
            b0, b1 = scores[f"brake_{name}"]
            L += [f"Under a sustained load the data above do not contain (`pipelines.rebound`'s 1 g, 0.6 s emergency "
                  f"brake, brake phase alone): head flexion relative to T1 peaks at {b1:.1f}° (base set {b0:.1f}°)."
                  + (" `muscle.k_tone` is held at the base set's value for this reason (the space file's header says "
                     "why)." if name == "volunteer" else ""), ""]
        L += [f"![convergence](plots/identify_{name}.png)", ""]
    return L


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None)
    ap.add_argument("--write", action="store_true", help="write into hn_pin/params/ and validation/")
    ap.add_argument("--out", type=Path, default=Path("out/defaults"), help="folder without --write")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--budget-cadaver", type=int, default=600)
    ap.add_argument("--budget-volunteer", type=int, default=1400)
    ap.add_argument("--budget-muscles", type=int, default=700)
    ap.add_argument("--dt", type=float, default=1e-4)
    args = ap.parse_args(argv)
    data = data_root(args.data)
    if data is None:
        print("error: identifying the defaults needs the validation data (--data or HN_PIN_DATA)", file=sys.stderr)
        return 2
    from pipelines.identify import plot_convergence
    date = idf.today()
    with tempfile.TemporaryDirectory() as tmp:
        stage = Path(tmp)
        print(f"defaults: identifying the cadaver set on {STEMPER} ({args.budget_cadaver} runs)", file=sys.stderr)
        cad = identify_cadaver(data, args.budget_cadaver, args.seed, args.dt)
        head = ("Parameter set GENERATED by python -m validation.defaults ({date}): {what}.\nEach identified value's "
                "source says how it was found; the set it replaces is {old}. Format: hn_pin/params/README.md.")
        cpath, _ = write_set(stage, "cadaver.toml", cad, date, data,
                             head.format(date=date, what=f"the passive neck identified on {STEMPER} with the segment "
                                         "tests", old="cadaver_segment.toml"), springs=True)
        print(f"defaults: identifying the volunteer set on {NBDL} ({args.budget_volunteer} runs)", file=sys.stderr)
        vol = identify_volunteer(data, stage, args.budget_volunteer, args.seed, args.dt, cpath)
        vpath, _ = write_set(stage, "volunteer.toml", vol, date, data,
                             head.format(date=date, what=f"the active neck identified on {NBDL}, on the springs of "
                                         f"{SPRINGS} (identified on {STEMPER})", old="volunteer_grid.toml"),
                             springs=False)
        print(f"defaults: identifying the muscle neck's controller on {NBDL} ({args.budget_muscles} runs)",
              file=sys.stderr)
        mus = identify_muscles(data, stage, args.budget_muscles, args.seed, args.dt, cpath)
        mpath, _ = write_set(stage, "volunteer_muscles.toml", mus, date, data,
                             head.format(date=date, what=f"the Hill-muscle neck's reflex control identified on {NBDL}, "
                                         f"on the springs of {SPRINGS} (identified on {STEMPER})",
                                         old="volunteer_hill.toml (its starting values)"), springs=False)
        for f in ("volunteer_base.toml", "muscles_base.toml"):
            (stage / f).unlink()
        rate = lambda p, case: idf.rescore(p, [case], data, args.dt)[case]["iso18571_mean"]  # noqa: E731
        vbase, mbase = idf.load_space(VOLUNTEER_SPACE).params, idf.load_space(MUSCLE_SPACE).params
        scores = {"cadaver": (rate(cad.space.params, STEMPER), rate(cpath, STEMPER)),
                  "volunteer": (rate(vbase, NBDL), rate(vpath, NBDL)),
                  "muscles": (rate(mbase, NBDL), rate(mpath, NBDL)),
                  "brake_volunteer": (brake_flexion_deg(vbase), brake_flexion_deg(vpath)),
                  "brake_muscles": (brake_flexion_deg(mbase), brake_flexion_deg(mpath))}
        dest = PARAMS_DIR if args.write else args.out
        vdir = ROOT / "validation" if args.write else args.out
        (vdir / "plots").mkdir(parents=True, exist_ok=True)
        dest.mkdir(parents=True, exist_ok=True)
        for name, res in (("cadaver", cad), ("volunteer", vol), ("muscles", mus)):
            plot_convergence(vdir / "plots" / f"identify_{name}.png", res)
        for name in ("cadaver.toml", "volunteer.toml", "volunteer_muscles.toml", SPRINGS):  # each file whole or not at all
            part = dest / f".{name}.part"
            part.write_text((stage / name).read_text())
            part.replace(dest / name)
    sets = (("cadaver", "cadaver.toml: the passive neck, on the PMHS rear impact", cad, STEMPER, args.budget_cadaver,
             idf.shown_path(cad.space.params)),
            ("volunteer", "volunteer.toml: the active neck on the identified springs, on the NBDL frontal runs", vol,
             NBDL, args.budget_volunteer, f"volunteer_active.toml on {SPRINGS}"),
            ("muscles", "volunteer_muscles.toml: the Hill-muscle neck's reflex control on the identified springs, on "
             "the NBDL frontal runs", mus, NBDL, args.budget_muscles, f"volunteer_hill.toml on {SPRINGS}"))
    text = "\n".join(summary(sets, scores, date, args.seed))
    (vdir / "DEFAULTS.md").write_text(text + "\n")
    for k, (a, b) in scores.items():
        print(f"defaults: {k}: {a:.4f} -> {b:.4f}")
    print(f"defaults: wrote cadaver.toml, volunteer.toml, volunteer_muscles.toml, {SPRINGS} into {dest} and DEFAULTS.md into {vdir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
