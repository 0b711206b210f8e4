"""Parameter identification: the parameters of a space that best rate a set of cases, within the segment tests.

    python -m pipelines.identify --set {cadaver,volunteer} --cases ID[,ID...] --out DIR [--data DIR]
        [--space FILE] [--only KEY,...] [--budget N] [--seed S] [--dt S] [--method {de,lhs}] [--scheduler ADDR | --workers N]

Varies the parameters of a space file (default hn_pin/params/spaces/SET.toml: dotted parameter names,
bounds with their sources, lin/log scale, unit) to minimise the mean over the cases of 1 - the mean ISO/TS
18571 rating of the case's scored channels (as its pipeline scores them), plus penalties for joint laws
outside the Panjabi 2001 / Nightingale 2007 segment tests and for laws that soften toward the end of
range; damping must stay positive. Optimiser: scipy's differential evolution, one whole population per
batch (hn_pin.batch.simulate_batch), seeded; --method lhs spends the same budget on one Latin hypercube
(the baseline it is measured against). --budget counts model runs (parameter sets x cases). --scheduler
or --workers farm each population's batches to Dask, as pipelines.sweep does; default: in this process.
hn_pin/identify.py and docs/identify.md have the details.

Writes DIR/params.toml and DIR/springs.toml (a complete parameter set: `--params DIR/params.toml` in any
pipeline; each identified value's source gives the cases, objective, optimiser, budget, seed and date),
DIR/identify.json (initial_score, best_score: each set re-scored through the pipelines' own path; the
history of every evaluation, per-case and per-channel scores, the segment-test table of both sets),
DIR/plots/convergence.png and DIR/plots/spread.png (the best parameter sets within the bounds). A
progress bar on stderr when it is a terminal.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from hn_pin import identify as idf
from hn_pin.io import data_root

from .common import (Parser, check_case_steps, check_output, main_guard, output, positive_float, positive_int,
                     user_path, write_json)
from .sweep import add_cluster_options


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.set_defaults(pipeline_name="identify")
    ap.add_argument("--set", required=True, choices=tuple(idf.SETS), help="the parameter set to identify")
    ap.add_argument("--cases", required=True, help="comma-separated case ids (folders of the validation data)")
    ap.add_argument("--data", default=None, help="validation-data folder (default $HN_PIN_DATA)")
    ap.add_argument("--space", type=user_path, default=None, help="parameter-space file (default "
                    "hn_pin/params/spaces/SET.toml)")
    ap.add_argument("--only", default=None, help="comma-separated parameter keys of the space to identify (as "
                    "written in it, e.g. damping.c,joints.*.ae); the others stay at the base set's values")
    ap.add_argument("--budget", type=positive_int, default=600, help="model runs to spend (default 600)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the optimiser (default 1)")
    ap.add_argument("--dt", type=positive_float, default=1e-4, help="integration step, s (default 1e-4)")
    ap.add_argument("--method", choices=("de", "lhs"), default="de",
                    help="de: differential evolution (default); lhs: one Latin hypercube of the same budget")
    ap.add_argument("--out", type=user_path, required=True, help="output folder; it may replace only an empty folder "
                    "or a previous hn-pin run (see --force)")
    ap.add_argument("--force", action="store_true", help="let --out replace an existing folder that is not a "
                    "previous hn-pin run (never one that is, holds or lies inside --data)")
    add_cluster_options(ap, "worker processes of a local Dask cluster started for the call")
    return ap


def dask_executor(client):
    """executor(tasks) -> rows per task on a Dask client; a task that dies keeps its runs, with the error."""
    from hn_pin import sweep as sw

    def run(tasks):
        futures = [client.submit(sw.run_task, {**t, "threads": 1}, pure=False) for t in tasks]  # a worker: 1 core
        out = []
        for t, f in zip(tasks, futures):
            try:
                out.append(f.result())
            except Exception as exc:  # a task that died (worker lost, bug): its runs keep rows, with the error
                msg = f"task failed: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
                out.append([{"run": run, "case": t["case"], **point, "error": msg} for run, point in t["points"]])
        return out
    return run


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)

    def go():
        if args.seed < 0:
            raise idf.IdentifyError(f"--seed {args.seed}: expected a whole number >= 0")
        space = idf.load_space(args.space or idf.DEFAULT_SPACES[args.set])
        if space.set != args.set:
            raise idf.IdentifyError(f"{space.path}: [space] set is {space.set!r}, but --set {args.set} was given")
        if args.only:
            space = space.only(k.strip() for k in args.only.split(",") if k.strip())
        cases = tuple(c.strip() for c in args.cases.split(",") if c.strip())
        data = data_root(args.data)
        idf.check_cases(cases, data)  # bad cases and a bad budget fail here, before any output or run
        check_case_steps(args.dt, cases, data)
        idf.population_plan(args.budget, space.dim, len(cases))
        check_output(args)
        client = cluster = None
        executor, chunks, where = None, 1, "in-process"
        if args.scheduler or args.workers:
            from .sweep import client_for
            client, cluster, where = client_for(args)
            executor = dask_executor(client)
            chunks = max(1, len(client.scheduler_info().get("workers", {})))
        bar = None
        if sys.stderr.isatty():
            from tqdm import tqdm
            bar = tqdm(total=args.budget, unit="run", file=sys.stderr, desc=f"identify {args.set}")
        try:
            with output(args) as d:
                res = idf.identify(space, cases, data, budget=args.budget, seed=args.seed, dt=args.dt,
                                   method=args.method, executor=executor, chunks=chunks, progress=bar)
                if bar is not None:
                    bar.close()
                    bar = None
                summary = write_outputs(d, res, data, args.dt, where)
        finally:
            if bar is not None:
                bar.close()
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
        print(f"identify: {args.set} on {', '.join(cases)}: {res.runs} model runs ({res.method}, population "
              f"{res.population}, {res.generations} generations, {where}) -> {args.out}")
        print(f"  initial score {summary['initial_score']:.4f} -> best score {summary['best_score']:.4f} "
              f"(objective {summary['initial_objective']:.4f} -> {summary['best_objective']:.4f})")
        for k, v in summary["best_values"].items():
            print(f"  {k} = {v:.6g}")
        print(f"  reflex severity: {summary['reflex_severity']}")
        if summary["failed"]:
            print(f"  {summary['failed']} of {len(res.history)} parameter sets failed or were refused (rated 0), "
                  f"{summary['refused_rest_hold']} of them because they could not hold the resting posture "
                  "(hn_pin.identify.holds_rest); identify.json's history has each reason")
        return 0
    return main_guard(go)


def write_outputs(d: Path, res: idf.Result, data, dt: float, where: str) -> dict:
    """params.toml, springs.toml, the base set's copy, identify.json and the plots into folder d."""
    from hn_pin.passive import load_passive
    date = idf.today()
    segments = idf.SegmentTests.from_data(data)
    best = res.best
    doc, sdoc = idf.parameter_doc(res, best.u, date, "springs.toml", data=data)
    doc, reflex = idf.with_reflex_full_at(doc, data, res.cases)
    header = (f"Parameter set GENERATED by python -m pipelines.identify ({date}): {res.space.set} set identified on "
              f"{', '.join(res.cases)}.\nBase set: {idf.shown_path(res.space.params)}; space: {idf.shown_path(res.space.path)}; each identified "
              "value's source says how it was found.\nFormat: hn_pin/params/README.md.")
    (d / "params.toml").write_text(idf.dump_toml(doc, header))
    (d / "springs.toml").write_text(idf.dump_toml(sdoc, header + "\nSpring laws: the base set's, with the identified "
                                                  "quantities replaced."))
    best_passive = load_passive(d / "params.toml")  # it loads as every pipeline loads it
    base_passive = load_passive(res.space.params)
    initial = idf.rescore(res.space.params, res.cases, data, dt)
    final = idf.rescore(d / "params.toml", res.cases, data, dt)

    def summary_of(scores):
        per = {c: s["iso18571_mean"] for c, s in scores.items()}
        return (float(np.mean(list(per.values()))), per,
                {c: {k: v["iso18571"] for k, v in s["channels"].items()} for c, s in scores.items()})

    i_score, i_case, i_chan = summary_of(initial)
    b_score, b_case, b_chan = summary_of(final)
    ob = res.space.objective

    def objective(score, passive):
        ps = segments.penalty(passive.springs) if ob["segment_tests"] else 0.0
        st = idf.stiffening_penalty(passive.springs)
        return (1.0 - score) + ob["segment_weight"] * ps + ob["stiffening_weight"] * st, ps, st

    i_obj, i_ps, i_st = objective(i_score, base_passive)
    b_obj, b_ps, b_st = objective(b_score, best_passive)
    summary = {
        "set": res.space.set, "cases": list(res.cases), "space": str(res.space.path), "base_params": str(res.space.params),
        "date": date, "method": res.method, "seed": res.seed, "budget": res.budget, "runs": res.runs,
        "population": res.population, "generations": res.generations, "dt": dt, "where": where,
        "objective": {"formula": "mean over cases of (1 - R_case) + segment_weight * P_seg + stiffening_weight * "
                                 "P_stiff; a failed run or refused variant rates 0 on its case",
                      **ob, "worst_rating": idf.WORST_RATING, "panjabi_relative_sd": segments.panjabi_rel_sd},
        "score_definition": "mean over the cases of each case's iso18571_mean, re-scored through the pipelines' own "
                            "path (hn_pin.runner.build(params=...) -> simulate -> score), as pipelines.<kind> --params "
                            "computes it",
        "reflex_severity": reflex,
        "initial_score": i_score, "best_score": b_score,
        "initial_objective": i_obj, "best_objective": b_obj,
        "best_batch_objective": best.objective, "best_batch_score": best.score,
        "initial_penalties": {"segment_tests": i_ps, "stiffening": i_st},
        "best_penalties": {"segment_tests": b_ps, "stiffening": b_st},
        "initial_per_case": i_case, "best_per_case": b_case,
        "initial_per_channel": i_chan, "best_per_channel": b_chan,
        "parameters": {p.key: {"bounds": [p.lo, p.hi], "scale": p.scale, "unit": p.unit, "mode": p.mode,
                               "initial": p.initial, "source": p.source} for p in res.space.parameters},
        "best_values": best.values,
        "initial_in_space": res.base is not None,
        "segment_tests": {"initial": segments.table(base_passive.springs), "best": segments.table(best_passive.springs)},
        "history": [{"index": e.index, "generation": e.generation, "objective": e.objective, "score": e.score,
                     "per_case": e.cases, "per_channel": e.channels, "penalties": e.penalties, "values": e.values,
                     "errors": e.errors} for e in res.history],
        "failed": sum(1 for e in res.history if e.errors),
        "refused_rest_hold": sum(1 for e in res.history if any(idf.REST_REFUSAL in m for m in e.errors.values())),
    }
    write_json(d / "identify.json", summary)
    (d / "plots").mkdir(exist_ok=True)
    plot_convergence(d / "plots" / "convergence.png", res)
    plot_spread(d / "plots" / "spread.png", res)
    return summary


def plot_convergence(path: Path, res: idf.Result) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hn_pin.plots import fit_title
    n_c = len(res.cases)
    runs = np.array([(e.index + 1) * n_c for e in res.history])
    f = np.array([e.objective for e in res.history])
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(runs, f, ".", color="0.6", ms=3, label="each parameter set")
    ax.plot(runs, np.minimum.accumulate(f), "-", color="C0", label="best so far")
    ax.set_xlabel("model runs")
    ax.set_ylabel("objective (1 - rating + penalties)")
    fit_title(ax, f"identify {res.space.set} on {', '.join(res.cases)} ({res.method}, seed {res.seed})", fontsize=9)
    ax.set_ylim(min(f) - 0.02, min(float(np.percentile(f, 95)), 1.2) + 0.02)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_spread(path: Path, res: idf.Result, share: float = 0.1) -> None:
    """The best sets (the best `share` of the evaluations, at least 5) in unit-box coordinates per parameter:
    how tightly the data pin each one down."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    hist = sorted(res.history, key=lambda e: e.objective)
    top = hist[:max(5, int(share * len(hist)))]
    U = np.array([e.u for e in top])
    ps = res.space.parameters
    fig, ax = plt.subplots(figsize=(7, 0.5 * len(ps) + 1.5))
    for j in range(len(ps)):
        ax.plot(U[:, j], np.full(len(U), j), "o", color="C1", alpha=0.5, ms=5)
        ax.plot(U[0, j], j, "k*", ms=10)
    ax.set_yticks(range(len(ps)))
    ax.set_yticklabels([f"{p.key} [{p.lo:g}, {p.hi:g}] {p.unit} ({p.scale})" for p in ps], fontsize=7)
    ax.set_xlim(-0.05, 1.05)
    ax.set_xlabel("position within the bounds (0 lower, 1 upper; log where marked)")
    ax.set_title(f"the {len(top)} best parameter sets (objective {top[0].objective:.4f} to {top[-1].objective:.4f}); "
                 "* best", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
