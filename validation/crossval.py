"""Cross-validation of the identified parameter sets: what a set fitted on some tests predicts on others.

    python -m validation.crossval --data DIR [--budget N] [--budget-cross N] [--seed S] [--out validation/CROSSVAL.md]

Two tables, every number labelled fit or prediction:

1. Fit on -> scored on (the one passive neck across impact directions): the passive springs identified on
   the PMHS rear impact (Stemper 2004, 2.6 m/s; the default cadaver.toml and springs_identified.toml), used
   in the volunteer set on the NBDL 15 g frontal runs; and the reverse: the passive moment scales
   (joints.*.af, joints.*.ae of the cadaver space) identified on NBDL together with the active neck, then
   used in the cadaver set on Stemper. Beside them the segment-test-only sets, for scale.
2. Leave one volunteer out on the NBDL 15 g frontal runs, for each volunteer model (the trapezoid,
   hn_pin/params/spaces/volunteer.toml, and the activation model, spaces/volunteer_active.toml), both on the
   default springs: for each test T the space is identified (hn_pin.identify, differential evolution, the
   same budget and seed for every fold) on the case of the other tests ``nbdl-15g-frontal[-T]`` (their mean
   pulse drives the model, their mean +- SD is the reference), then the identified set is scored on T alone
   (``nbdl-15g-frontal[T]``: T's own pulse, T's own response). Three losses: fit on the six (rated against
   their mean curve) minus the prediction on T (rated against T's one curve), which mixes the cost of fitting
   with the harder single-curve reference; the same set on each of the six alone (each test's own pulse and
   curve, as T is scored: ``nbdl-15g-frontal[U]``), their mean, minus the prediction on T, the like-for-like
   loss (a volunteer seen against one not seen, each on its own record); and the in-sample score on T of the
   set identified on all seven (the default volunteer.toml: the same reference as the prediction) minus the
   prediction, which isolates what leaving T out costs. Beside them: T against the mean of the other tests (the level a model should
   reach: volunteers differ). A set identified on the six (lumped or muscles) has its reflex full at the
   six's stimulus (their mean pulse's peak T1 acceleration: hn_pin.identify.with_reflex_full_at), as
   volunteer.toml and volunteer_muscles.toml at the seven's, so on T's own pulse the reflex scales with T's
   stimulus (hn_pin.passive.reflex_amplitude).

Each identification writes nothing in the repository; only the tables are written to --out.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from hn_pin import identify as idf
from hn_pin.cases import load_case
from hn_pin.io import data_root, write_text_atomic
from hn_pin.params import load_toml
from hn_pin.passive import DEFAULT_CADAVER, DEFAULT_VOLUNTEER, PARAMS_DIR
from hn_pin.scoring import iso18571
from validation.defaults import rebased, shared_passive_damping

NBDL, STEMPER = "nbdl-15g-frontal", "stemper-2004-rear-2.6"
#: The volunteer models compared by leaving one volunteer out: (name, space file).
VOLUNTEER_SPACES = (("trapezoid (damping model emg)", idf.SPACES_DIR / "volunteer.toml"),
                    ("activation (reflex delay, first-order activation)", idf.SPACES_DIR / "volunteer_active.toml"))
#: The translational laws the leave-one-out also runs the default model with (issue 11 item 6).
TRANSLATIONAL = PARAMS_DIR / "volunteer_translational.toml"
#: The Hill-muscle neck's controller space (issue 17) and its set identified on all seven tests.
MUSCLE_SPACE, MUSCLE_SET = idf.SPACES_DIR / "volunteer_muscles.toml", PARAMS_DIR / "volunteer_muscles.toml"
#: Leave-one-out models: (name, space file, with translational compliance, the set identified on all seven).
LOO_MODELS = tuple((n, p, False, DEFAULT_VOLUNTEER) for n, p in VOLUNTEER_SPACES) + (
    ("activation with translational compliance (volunteer_translational.toml's laws, held)",
     VOLUNTEER_SPACES[1][1], True, DEFAULT_VOLUNTEER),
    ("Hill muscles with reflex control (hn_pin.muscles)", MUSCLE_SPACE, False, MUSCLE_SET))
#: The passive parameters of the reverse identification (on NBDL), from the cadaver space.
REVERSE_KEYS = ("joints.*.af", "joints.*.ae")


def volunteer_against_the_others(case, test: str) -> float:
    """Mean ISO/TS 18571 rating of test's own responses against the mean of the other tests, over the
    responses recorded per test (the inter-volunteer level)."""
    rs = []
    for name, ch in case.responses.items():
        if getattr(ch, "is_single", True) or test not in ch.runs:
            continue
        others = np.mean([v for k, v in ch.runs.items() if k != test], axis=0)
        rs.append(iso18571(ch.time, others, ch.time, ch.runs[test])["R"])
    return float(np.mean(rs)) if rs else math.nan


def volunteer_space(path, folder: Path, translation: bool = False) -> idf.Space:
    """A volunteer space on the default springs and passive damping (the ones volunteer.toml has: a lumped
    neck's c_passive, a muscle neck's constant c), its base file written in `folder` (which must outlive the
    space's use); with `translation`, the base carries the translational laws of
    volunteer_translational.toml (hn_pin.translation), which are not identified."""
    space = idf.load_space(path)
    springs = (PARAMS_DIR / load_toml(DEFAULT_VOLUNTEER)["springs"]).resolve()
    c, why = shared_passive_damping()
    section = load_toml(TRANSLATIONAL)["translation"] if translation else None
    name = f"base_{Path(path).stem}{'_translational' if translation else ''}.toml"
    key = "c" if "muscles" in load_toml(space.params) else "c_passive"
    return space.with_params(rebased(space.params, folder, name, springs, c, why, translation=section,
                                     damping_key=key))


def fold(data, test: str, budget: int, seed: int, dt: float, space: idf.Space | None = None,
         in_sample=DEFAULT_VOLUNTEER) -> dict:
    """One leave-one-out fold: identify `space` (default: the trapezoid's on the default springs) on the
    other tests, score on `test` and on each of the others alone (``fit_alone``: their mean); `in_sample` is
    the same model identified on all tests (scored on `test`)."""
    train, held = f"{NBDL}[-{test}]", f"{NBDL}[{test}]"
    alone = [f"{NBDL}[{u}]" for u in load_case(Path(data) / NBDL).tests if u != test]
    with tempfile.TemporaryDirectory() as tmp:
        res = idf.identify(space or volunteer_space(VOLUNTEER_SPACES[0][1], Path(tmp)), [train], data,
                           budget=budget, seed=seed, dt=dt)
        doc, sdoc = idf.parameter_doc(res, res.best.u, idf.today(), "springs.toml")
        doc = idf.with_reflex_full_at(doc, data, [train])[0]  # as volunteer.toml: full at its case's stimulus
        (Path(tmp) / "params.toml").write_text(idf.dump_toml(doc))
        (Path(tmp) / "springs.toml").write_text(idf.dump_toml(sdoc))
        scores = idf.rescore(Path(tmp) / "params.toml", [train, held, *alone], data, dt)
    default = idf.rescore(in_sample, [held], data, dt)
    return {"test": test, "fit": scores[train]["iso18571_mean"], "prediction": scores[held]["iso18571_mean"],
            "alone": {u: scores[u]["iso18571_mean"] for u in alone},
            "fit_alone": float(np.mean([scores[u]["iso18571_mean"] for u in alone])),
            "default_on_test": default[held]["iso18571_mean"], "values": res.best.values, "runs": res.runs,
            "batch_fit": res.best.score}


def cross(data, budget: int, seed: int, dt: float) -> list[dict]:
    """The fit-on -> scored-on rows: {what, fitted_on, scored_on, score, label, note}."""
    rows = []
    one = lambda params, case: idf.rescore(params, [case], data, dt)[case]["iso18571_mean"]  # noqa: E731
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        seg = PARAMS_DIR / "springs_fitted.toml"
        rows.append(dict(what="cadaver_uniform.toml: the seed's one spring curve for every joint, seed damping",
                         fitted_on="pooled C2-C7 segment tests", scored_on=STEMPER,
                         score=one(PARAMS_DIR / "cadaver_uniform.toml", STEMPER), label="prediction"))
        rows.append(dict(what="cadaver_segment.toml: segment-test springs, seed damping", fitted_on="segment tests",
                         scored_on=STEMPER, score=one(PARAMS_DIR / "cadaver_segment.toml", STEMPER), label="prediction"))
        rows.append(dict(what="volunteer_grid.toml: segment-test springs, active neck gridded on NBDL",
                         fitted_on=f"segment tests; active: {NBDL}", scored_on=NBDL,
                         score=one(PARAMS_DIR / "volunteer_grid.toml", NBDL), label="fit"))
        rows.append(dict(what="volunteer_active.toml: segment-test springs, activation timing from the literature, "
                              "active damping and stiffness gridded on NBDL", fitted_on=f"segment tests; active: {NBDL}",
                         scored_on=NBDL, score=one(PARAMS_DIR / "volunteer_active.toml", NBDL), label="fit"))
        rows.append(dict(what="cadaver.toml (default): passive neck identified on Stemper", fitted_on=f"{STEMPER} + segment tests",
                         scored_on=STEMPER, score=one(DEFAULT_CADAVER, STEMPER), label="fit"))
        ident = (PARAMS_DIR / load_toml(DEFAULT_CADAVER)["springs"]).resolve()
        grid_on_stemper = rebased(PARAMS_DIR / "volunteer_grid.toml", tmp, "grid_on_stemper.toml", ident)
        rows.append(dict(what="Stemper's springs in volunteer_grid.toml (its active neck was gridded on the segment-test springs)",
                         fitted_on=f"passive: {STEMPER}; active: {NBDL}", scored_on=NBDL, score=one(grid_on_stemper, NBDL),
                         label="prediction (passive), fit (active)"))
        rows.append(dict(what="volunteer.toml (default): Stemper's springs, active neck identified on NBDL on them",
                         fitted_on=f"passive: {STEMPER}; active: {NBDL}", scored_on=NBDL, score=one(DEFAULT_VOLUNTEER, NBDL),
                         label="prediction (passive), fit (active)"))
        # the reverse: passive moment scales identified on NBDL together with the active neck
        vdoc = load_toml(VOLUNTEER_SPACES[1][1])
        cdoc = load_toml(idf.DEFAULT_SPACES["cadaver"])
        vdoc["parameters"] = {**{k: cdoc["parameters"][k] for k in REVERSE_KEYS}, **vdoc["parameters"]}
        vdoc["space"] = {**vdoc["space"], "params": str(rebased(
            idf.load_space(VOLUNTEER_SPACES[1][1]).params, tmp, "active_segment.toml", seg,
            *shared_passive_damping()))}
        space = idf.space_from_doc(vdoc, VOLUNTEER_SPACES[1][1])
        res = idf.identify(space, [NBDL], data, budget=budget, seed=seed, dt=dt)
        doc, sdoc = idf.parameter_doc(res, res.best.u, idf.today(), "springs_nbdl.toml")
        (tmp / "volunteer_nbdl.toml").write_text(idf.dump_toml(doc))
        (tmp / "springs_nbdl.toml").write_text(idf.dump_toml(sdoc))
        vals = ", ".join(f"{k} = {v:.3g}" for k, v in res.best.values.items() if k in REVERSE_KEYS)
        rows.append(dict(what=f"passive scales and active neck identified on NBDL ({vals})",
                         fitted_on=f"{NBDL} + segment tests", scored_on=NBDL, score=one(tmp / "volunteer_nbdl.toml", NBDL),
                         label="fit"))
        cad_nbdl = rebased(DEFAULT_CADAVER, tmp, "cadaver_nbdl.toml", "springs_nbdl.toml")
        rows.append(dict(what="NBDL's springs in the cadaver set (cadaver.toml's damping)",
                         fitted_on=f"passive: {NBDL}; damping: {STEMPER}", scored_on=STEMPER, score=one(cad_nbdl, STEMPER),
                         label="prediction (springs), fit (damping)"))
        cad_nbdl_seed = rebased(PARAMS_DIR / "cadaver_segment.toml", tmp, "cadaver_nbdl_seed.toml", "springs_nbdl.toml")
        rows.append(dict(what="NBDL's springs in the cadaver set with the seed's damping (cadaver_segment.toml's)",
                         fitted_on=f"passive: {NBDL}", scored_on=STEMPER, score=one(cad_nbdl_seed, STEMPER),
                         label="prediction"))
    return rows


def cross_table(rows: list[dict], budget: int, seed: int) -> list[str]:
    L = [f"## Fit on → scored on: one passive neck, rear and frontal (reverse identification: budget {budget} runs, "
         f"seed {seed})", "",
         "| parameter set | fitted on | scored on | ISO/TS 18571 | label |", "|---|---|---|---|---|"]
    for r in rows:
        L.append(f"| {r['what']} | {r['fitted_on']} | {r['scored_on']} | {r['score']:.3f} | {r['label']} |")
    return L + [""]


def loo_table(name: str, path, folds: list[dict], vs_others: dict, budget: int, seed: int,
              in_sample=DEFAULT_VOLUNTEER) -> list[str]:
    L = [f"## Leave one volunteer out, NBDL 15 g frontal: {name} (`{idf.shown_path(path)}` on the default springs, "
         f"differential evolution, budget {budget} runs per fold, seed {seed})", "",
         "| left-out test | fit: identified on the other 6 | prediction: the left-out test | loss vs the fit on 6 "
         "| fit: the 6 each alone (mean) | loss vs the 6 alone "
         f"| {Path(in_sample).name} on the test (fit: identified on all 7) | loss vs in-sample | test vs mean of the others (inter-volunteer) |",
         "|---|---|---|---|---|---|---|---|---|"]
    for f in folds:
        L.append(f"| {f['test']} | {f['fit']:.3f} | {f['prediction']:.3f} | {f['fit'] - f['prediction']:+.3f} | "
                 f"{f['fit_alone']:.3f} | {f['fit_alone'] - f['prediction']:+.3f} | "
                 f"{f['default_on_test']:.3f} | {f['default_on_test'] - f['prediction']:+.3f} | {vs_others[f['test']]:.3f} |")
    m = lambda k: float(np.mean([f[k] for f in folds]))  # noqa: E731
    L += [f"| **mean** | **{m('fit'):.3f}** | **{m('prediction'):.3f}** | **{m('fit') - m('prediction'):+.3f}** | "
          f"{m('fit_alone'):.3f} | **{m('fit_alone') - m('prediction'):+.3f}** | "
          f"{m('default_on_test'):.3f} | **{m('default_on_test') - m('prediction'):+.3f}** | "
          f"{np.mean(list(vs_others.values())):.3f} |", "",
          "Identified values per fold:", "",
          "| left-out test | " + " | ".join(folds[0]["values"]) + " |",
          "|---|" + "---|" * len(folds[0]["values"])]
    for f in folds:
        L.append(f"| {f['test']} | " + " | ".join(f"{v:.4g}" for v in f["values"].values()) + " |")
    return L + [""]


def loo_summary(rows, budget: int, seed: int) -> list[str]:
    """One line per leave-one-out model: mean fit, prediction and the three losses."""
    L = [f"## Leave one volunteer out: the models side by side (NBDL 15 g, budget {budget} runs per fold, seed {seed})", "",
         "| volunteer model | fit on 6 (mean) | prediction on the 7th (mean) | loss vs the fit on 6 | "
         "loss vs the 6 alone | loss vs in-sample |",
         "|---|---|---|---|---|---|"]
    for name, fit, pred, alone, ins in rows:
        L.append(f"| {name} | {fit:.3f} | {pred:.3f} | {fit - pred:+.3f} | {alone - pred:+.3f} | {ins - pred:+.3f} |")
    return L + ["", "Fit on 6: the fold's set rated against the six's mean curve, on their mean pulse (the case it "
                "was identified on). The 6 alone: the same set on each of the six, each on its own pulse against "
                "its own curve, as the seventh is rated (the like-for-like loss). In-sample: the model's set "
                "identified on all 7 (volunteer.toml, the default; volunteer_muscles.toml for the muscle neck) scored "
                "on the same left-out test, the same reference as the prediction. The tables per model follow.", ""]


def table(folds: list[dict], vs_others: dict, budget: int, seed: int, name: str = "trapezoid",
          path=None) -> list[str]:
    """The whole document with one leave-one-out table (kept for a single model)."""
    return HEAD + loo_table(name, path or VOLUNTEER_SPACES[0][1], folds, vs_others, budget, seed)


HEAD = ["# Cross-validation", "",
        "Generated by `python -m validation.crossval` (`make validate`); do not edit by hand. Scores: ISO/TS 18571, "
        "mean over the case's scored channels, as the pipelines score them. A fit is a score on the data the "
        "parameters were identified on; a prediction, on data they were not.", ""]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None)
    ap.add_argument("--budget", type=int, default=300, help="model runs per leave-one-out fold (default 300)")
    ap.add_argument("--budget-cross", type=int, default=900, help="model runs of the reverse identification (default 900)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--dt", type=float, default=1e-4)
    ap.add_argument("--tests", default=None, help="comma-separated tests to leave out (default: every test)")
    ap.add_argument("--out", type=Path, default=Path("validation/CROSSVAL.md"))
    args = ap.parse_args(argv)
    root = data_root(args.data)
    if root is None:
        print("error: the cross-validation needs the validation data (--data or HN_PIN_DATA)", file=sys.stderr)
        return 2
    case = load_case(root / NBDL)
    tests = args.tests.split(",") if args.tests else list(case.tests)
    print("crossval: fit on -> scored on", file=sys.stderr, flush=True)
    lines = HEAD + cross_table(cross(root, args.budget_cross, args.seed, args.dt), args.budget_cross, args.seed)
    vs = {t: volunteer_against_the_others(case, t) for t in tests}
    summary = []
    for name, path, translation, in_sample in LOO_MODELS:
        with tempfile.TemporaryDirectory() as tmp:
            space = volunteer_space(path, Path(tmp), translation)
            folds = []
            for i, t in enumerate(tests):
                print(f"crossval: {name}: fold {i + 1}/{len(tests)}: leaving out {t}", file=sys.stderr, flush=True)
                folds.append(fold(root, t, args.budget, args.seed, args.dt, space, in_sample))
        lines += loo_table(name, path, folds, vs, args.budget, args.seed, in_sample)
        m = lambda k: float(np.mean([f[k] for f in folds]))  # noqa: E731
        summary.append((name, m("fit"), m("prediction"), m("fit_alone"), m("default_on_test")))
    lines[len(HEAD):len(HEAD)] = loo_summary(summary, args.budget, args.seed)
    write_text_atomic(args.out, "\n".join(lines))
    print(f"crossval: -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
