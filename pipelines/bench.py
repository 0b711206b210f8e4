"""Speed benchmark, side by side in one process: hn-pin's integrator, its Pinocchio floor, SciPy's stiff
solvers, the batch engine, the ISO/TS 18571 rating and the frontal pipeline.

    python -m pipelines.bench [--out out/bench.json] [--repeat 3] [--batch-runs 512] [--sweep-runs 512]
        [--sweep-workers 2] [--data DIR]

The run: the embedded 15 g NBDL-like frontal pulse (a half-sine of -286 m/s^2 and -17 m/s from 0.0535 s,
hn_pin.pulses), 0.3 s, the volunteer parameter set, muscle tone on, the default step 0.1 ms. Keys:
- floor_s: the Pinocchio calls alone that the integrator makes for the same number of steps (RNEA + CRBA
  twice a step, the RNEA derivatives every JACOBIAN_EVERY steps), called from Python on fixed arrays;
- single_run_s: one simulate_run with all channels; integration_s and channels_s its two parts;
- no_end_of_range_run_s, contact_run_s, muscle_run_s (and each *_over_single): the same run on the joint laws
  without their end-of-range stage, with the head-chest contact, and with the Hill muscles
  (volunteer_muscles.toml, active) instead of the lumped active neck (element_costs);
- scipy: every method and tolerance with its time and head-pitch error against Radau rtol 1e-9;
  scipy_best_s: the faster of Radau and BDF (analytic Jacobian) at the loosest tolerance whose head-pitch
  error is at most ours;
- batch: runs (N variants of the volunteer set, springs and damping scaled at random; step 0.1 ms, output
  every BATCH_OUTPUT_DT), runs_per_min of the
  whole (simulation + head channels + ISO rating of the head channels against the nominal run), and each
  part's time: the rating is timed on its own so the figure is honest whichever ISO implementation runs;
- iso18571: ms per channel of hn_pin.scoring.iso18571 and of the objective-rating-metrics package on the
  same curves, and the largest difference of their overall ratings;
- sweep: the README's demo sweep of N runs (`python -m pipelines.sweep --demo --runs N --workers W`, a local
  Dask cluster of W single-thread workers, in a subprocess; N = 512 as the batch's) and the same runs in this
  process one task after the other (hn_pin.sweep.run_task, as a worker runs them, its nominal run
  included), in turn --repeat times: runs, workers, runs_per_min (the sweep's own, over its wall_s from the
  cluster's start to its stop), process_s (the subprocess's wall time, imports included),
  one_process_runs_per_min, speedup (the median of the pairs' ratios), each pair, and max_abs_diff (the
  largest difference of a rating or criterion between the two: the same numbers);
- startup_s: a pipeline's fixed cost, the wall time of a new process that imports the frontal pipeline and
  makes one run of 20 steps with every channel (imports, model, the embedded case, loading the compiled
  kernels, the interpreter's exit; startup_probe): what every pipeline pays besides its real work;
- frontal_pipeline_s: wall time of `python -m pipelines.frontal --data DIR`, each run a new process into a
  new folder (null, with the reason, without data).
Times are medians of --repeat (wall clock, this machine, whatever else runs on it); the targets are ratios
(issue 8): single_run_s <= 3 floor_s, scipy_best_s / single_run_s >= 5, batch >= 2000 runs/min on 2 cores;
(issue 16): the sweep on 2 workers >= 1.7 x one process and >= 1000 runs/min, batch rating <= 3 ms per
channel, the frontal pipeline <= 3 s. They are reported, never asserted by the tests.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import hn_pin  # noqa: F401  before Pinocchio: its OpenMP threads then wait passively (see hn_pin/__init__.py)
import numpy as np
import pinocchio as pin

from hn_pin.batch import simulate_batch
from hn_pin.channels import C, compute
from hn_pin.dynamics import Chain
from hn_pin.integrate import JACOBIAN_EVERY, reference_solution, simulate
from hn_pin.io import check_output_file, write_errors, write_text_atomic
from hn_pin.model import load_model
from hn_pin.motion import BaseMotion
from hn_pin.passive import DEFAULT_VOLUNTEER, load_passive
from hn_pin.simulation import simulate_run
from hn_pin.runner import embedded_base
from hn_pin.statics import muscle_tone

from .common import Parser, main_guard, positive_int, user_path

T_END = 0.3
DT = 1e-4
HEAD_CODES = [C["head_t1_angle"], C["head_t1_x"], C["head_t1_z"]]
#: s: output spacing of the batch figure (a study's setting: the ISO rating resamples to 10 kHz anyway).
BATCH_OUTPUT_DT = 1e-3
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)


def element_costs(base, passive, hn, repeat, single_s) -> dict:
    """What the force elements cost, on the same pulse and step as single_run_s (the lumped volunteer set,
    all channels): the run without the joint laws' end-of-range stage, with the head-chest contact, and the
    Hill muscle neck (volunteer_muscles.toml, active) in place of the lumped one; each a median time (s) and
    its ratio to single_run_s."""
    from hn_pin.passive import PARAMS_DIR
    inf = np.full(len(passive.joint_names), np.inf)
    plain = replace(passive, springs=replace(passive.springs, rom_f=inf, rom_e=inf))
    muscles = load_passive(PARAMS_DIR / "volunteer_muscles.toml")
    out = {}
    for key, fn in (("no_end_of_range_run_s", lambda: simulate_run(base, plain, dt=DT, hn=hn)),
                    ("contact_run_s", lambda: simulate_run(base, passive, dt=DT, hn=hn, contact=True)),
                    ("muscle_run_s", lambda: simulate_run(base, muscles, dt=DT, hn=hn, muscles="active"))):
        fn()  # the first call of a new element loads its compiled kernels
        out[key] = median_time(fn, repeat)[0]
        out[key.replace("_s", "_over_single")] = out[key] / single_s
    return out


def frontal_base() -> BaseMotion:
    """The frontal pipeline's embedded 15 g pulse (hn_pin.runner.embedded_base): the run the figures time."""
    return embedded_base("frontal")[0]


def median_time(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def floor_time(hn, n_steps, repeat):
    """The integrator's Pinocchio calls alone: per step RNEA + CRBA at both stages, the RNEA derivatives
    every JACOBIAN_EVERY steps, on fixed arrays."""
    model, data = hn.model, hn.data()
    q = hn.reference_posture(0.0)
    q[3:] = 0.05
    v, a = np.full(model.nv, 0.3), np.full(model.nv, 1.0)

    def loop():
        for i in range(n_steps):
            pin.rnea(model, data, q, v, a)
            pin.crba(model, data, q)
            if i % JACOBIAN_EVERY == 0:
                pin.computeRNEADerivatives(model, data, q, v, a)
            pin.rnea(model, data, q, v, a)
            pin.crba(model, data, q)
    return median_time(loop, repeat)[0]


def head_pitch_error(q, q_ref) -> float:
    return float(np.degrees(np.max(np.abs(q.sum(1) - q_ref.sum(1)))))


def scipy_table(chain, t_out, q_ref, ours_err, repeat):
    rows, best = [], {}
    for method in ("Radau", "BDF"):
        for rtol in RTOLS:
            try:
                sec, (q, _) = median_time(lambda: reference_solution(chain, T_END, t_out, method=method, rtol=rtol), 1)
            except Exception as exc:  # a failed tolerance is reported, not hidden
                rows.append({"method": method, "rtol": rtol, "error": str(exc)})
                continue
            err = head_pitch_error(q, q_ref)
            rows.append({"method": method, "rtol": rtol, "seconds": sec, "head_pitch_error_deg": err})
            if err <= ours_err and method not in best:
                best[method] = rows[-1]
    for row in best.values():  # the chosen tolerances timed as often as ours
        row["seconds"] = median_time(lambda: reference_solution(chain, T_END, t_out, method=row["method"],
                                                                rtol=row["rtol"]), repeat)[0]
    return rows, best


def variants(passive, n, rng):
    out = []
    for _ in range(n):
        s = passive.springs
        springs = replace(s, af=s.af * rng.uniform(0.7, 1.3, 8), ae=s.ae * rng.uniform(0.7, 1.3, 8))
        d = passive.damping_law
        damping = replace(d, c_passive=d.c_passive * rng.uniform(0.7, 1.3), c_active=d.c_active * rng.uniform(0.7, 1.3))
        out.append(replace(passive, springs=springs, damping_law=damping))
    return out


def iso_compare(t, curves, ref):
    """hn_pin.scoring.iso18571 and the reference package on the same curves, both on the 10 kHz grid the
    standard requires (ours resamples itself; the package gets the same resampled arrays)."""
    from objective_rating_metrics.rating import ISO18571

    from hn_pin.scoring import ISO_DT, iso18571

    t10 = t[0] + ISO_DT * np.arange(int(np.floor((t[-1] - t[0]) / ISO_DT + 1e-9)) + 1)
    ours, theirs = [], []
    t0 = time.perf_counter()
    for y, r in zip(curves, ref):
        ours.append(iso18571(t, r, t, y)["R"])
    ms_ours = (time.perf_counter() - t0) / len(curves) * 1e3
    t0 = time.perf_counter()
    for y, r in zip(curves, ref):
        with np.errstate(invalid="ignore", divide="ignore"):
            iso = ISO18571(np.column_stack([t10, np.interp(t10, t, r)]), np.column_stack([t10, np.interp(t10, t, y)]))
            theirs.append(float(iso.overall_rating(ndigits=-1)))
    ms_ref = (time.perf_counter() - t0) / len(curves) * 1e3
    return {"ms_per_channel": ms_ours, "reference_ms_per_channel": ms_ref, "channels": len(curves),
            "samples_per_channel": int(t10.size),
            "max_abs_diff": float(np.max(np.abs(np.array(ours) - np.array(theirs))))}


def startup_probe() -> None:
    """A pipeline's fixed cost (startup_s): the frontal pipeline's imports, then the embedded case built and
    run for 20 steps with every channel, so that every compiled kernel a run uses is loaded; as
    ``python -m pipelines.bench --startup-probe``, a pipeline's program from start to exit."""
    import dataclasses

    import pipelines.frontal  # noqa: F401 - the pipeline's imports
    from hn_pin import runner
    s = runner.build(None, "frontal")
    runner.simulate(dataclasses.replace(s, t_end=s.base.t0 + 20 * s.dt))


def startup_time(repeat):
    def probe():
        subprocess.run([sys.executable, "-m", "pipelines.bench", "--startup-probe"], check=True, capture_output=True)
    return median_time(probe, repeat)[0]


def sweep_figures(runs, workers, repeat=1):
    """The demo sweep on a local cluster of `workers` processes (a subprocess, as a user runs it) and the
    same tasks in this process one after the other (its nominal run made anew each time), `repeat` times
    in turn; their rows compared. Rates are medians, the speedup the median of the pairs' ratios (the two
    runs of a pair are as close in time as they can be: the machine is shared)."""
    import csv

    from hn_pin import sweep as sw
    from pipelines.sweep import tasks_for, with_runs
    spec = with_runs(sw.spec_from_doc(sw.demo_spec(), Path("<demo>")), runs)
    pairs, diff = [], 0.0
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "sweep"
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "pipelines.sweep", "--demo", "--runs", str(runs), "--workers",
                            str(workers), "--out", str(out)], check=True, capture_output=True)
            process_s = time.perf_counter() - t0
            summary = json.loads((out / "summary.json").read_text())
            with open(out / "results.csv") as f:
                cluster_rows = {int(r["run"]): r for r in csv.DictReader(f)}
        sw.NOMINAL_RUNS.clear()
        t0 = time.perf_counter()
        rows = [r for task in tasks_for(spec, None, threads=1, workers=summary["workers"]) for r in sw.run_task(task)]
        one_s = time.perf_counter() - t0
        diff = max([diff] + [abs(float(cluster_rows[r["run"]][k]) - r[k]) for r in rows for k in r
                             if k.startswith("iso_") or k in sw.CRITERIA])
        pairs.append({"runs_per_min": summary["runs_per_min"], "wall_s": summary["wall_s"],
                      "tasks_s": summary["tasks_s"], "process_s": process_s,
                      "one_process_runs_per_min": len(rows) / one_s * 60, "one_process_s": one_s})

    def med(k):
        return float(np.median([p[k] for p in pairs]))
    return {"runs": summary["runs"], "failed": summary["failed"], "workers": summary["workers"],
            "runs_per_min": med("runs_per_min"), "one_process_runs_per_min": med("one_process_runs_per_min"),
            "speedup": float(np.median([p["runs_per_min"] / p["one_process_runs_per_min"] for p in pairs])),
            "wall_s": med("wall_s"), "tasks_s": med("tasks_s"), "process_s": med("process_s"),
            "one_process_s": med("one_process_s"), "max_abs_diff": diff, "pairs": pairs}


def frontal_pipeline(data, repeat=1):
    """The median wall time of `repeat` runs of the frontal pipeline with every output, each a new process
    into a new folder; (None, why) without the data or if a run fails."""
    if data is None or not Path(data).is_dir():
        return None, f"no validation data folder (--data or HN_PIN_DATA): {data}"
    times = []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "frontal"
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, "-m", "pipelines.frontal", "--data", str(data), "--out",
                                   str(out)], capture_output=True, text=True)
            times.append(time.perf_counter() - t0)
        if proc.returncode != 0:
            return None, f"pipelines.frontal exited {proc.returncode}: {proc.stderr.strip().splitlines()[-1:]}"
    return float(np.median(times)), None


def is_bench(path) -> bool:
    """Whether ``path`` is a previous bench's JSON (what --out may replace without --force)."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return False
    return isinstance(doc, dict) and "floor_s" in doc and "single_run_s" in doc


def main(argv=None) -> int:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=user_path, default=Path("out/bench.json"),
                    help="the JSON file to write; it may replace only a previous bench's (see --force)")
    ap.add_argument("--force", action="store_true", help="let --out replace a file that is not a previous bench's")
    ap.add_argument("--repeat", type=positive_int, default=3, help="timed repetitions (median)")
    ap.add_argument("--batch-runs", type=positive_int, default=512, help="variants in the batch figure (>= 512 for issue 8)")
    ap.add_argument("--threads", type=positive_int, default=2, help="threads of the batch's parallel RNEA")
    ap.add_argument("--sweep-runs", type=positive_int, default=512, help="runs of the demo sweep figure (as many as the batch's)")
    ap.add_argument("--sweep-workers", type=positive_int, default=2, help="worker processes of the sweep figure's cluster")
    ap.add_argument("--data", type=user_path, default=os.environ.get("HN_PIN_DATA") or None,
                    help="validation data folder, for the frontal pipeline's time")
    ap.add_argument("--startup-probe", action="store_true", help=argparse.SUPPRESS)  # startup_time's process
    args = ap.parse_args(argv)
    if args.startup_probe:
        startup_probe()
        return 0
    return main_guard(lambda: bench(args))


def bench(args) -> int:
    check_output_file(args.out, replaceable=is_bench, what="a previous bench's JSON", force=args.force)
    hn = load_model()
    base = frontal_base()
    passive = load_passive(DEFAULT_VOLUNTEER)
    n_steps = int(round(T_END / DT))
    res = {"run": "15 g half-sine frontal pulse, 0.3 s, volunteer set, muscle tone, dt 0.1 ms",
           "repeat": args.repeat, "cpus": os.cpu_count(), "load_average_start": os.getloadavg()[0]}

    # -- the Pinocchio floor and one run with every channel
    res["floor_s"] = floor_time(hn, n_steps, args.repeat)
    single_s, run = median_time(lambda: simulate_run(base, passive, dt=DT, hn=hn), args.repeat)
    chain = Chain(hn, passive.with_reference(run.q0[hn.nb:]), base, run.tone)
    integ_s, _ = median_time(lambda: simulate(chain, run.q0[hn.nb:], np.zeros(hn.nn), T_END, DT), args.repeat)
    ch_s, _ = median_time(lambda: compute(chain, run.traj), args.repeat)
    res.update(single_run_s=single_s, integration_s=integ_s, channels_s=ch_s,
               single_over_floor=single_s / res["floor_s"], integration_over_floor=integ_s / res["floor_s"])
    res.update(element_costs(base, passive, hn, args.repeat, single_s))

    # -- SciPy's stiff solvers at the tolerance that matches our head-pitch error
    t_out = run.t[::10]
    q_ref, _ = reference_solution(chain, T_END, t_out, method="Radau", rtol=1e-9)
    ours_err = head_pitch_error(run.traj.q[::10], q_ref)
    rows, best = scipy_table(chain, t_out, q_ref, ours_err, args.repeat)
    res["head_pitch_error_deg"] = ours_err
    res["scipy"] = rows
    if best:
        pick = min(best.values(), key=lambda r: r["seconds"])
        res["scipy_best_s"] = pick["seconds"]
        res["scipy_best"] = f"{pick['method']} rtol {pick['rtol']:g}"
        res["scipy_best_over_single"] = pick["seconds"] / single_s
        res["scipy_best_over_integration"] = pick["seconds"] / integ_s
    else:
        res["scipy_best_s"] = None
        res["scipy_best"] = f"no tolerance in {RTOLS} reached our error {ours_err:.2e} deg"

    # -- the batch: simulation, head channels, ISO rating against the nominal run, each timed
    rng = np.random.default_rng(8)
    ps = variants(passive, args.batch_runs, rng)
    t0 = time.perf_counter()
    b = simulate_batch(base, ps, codes=HEAD_CODES, dt=DT, output_dt=BATCH_OUTPUT_DT, threads=args.threads, hn=hn)
    batch_s = time.perf_counter() - t0
    from hn_pin.scoring import iso18571_batch
    ok = [r for r in range(args.batch_runs) if b.errors[r] is None]
    ref = {c: run.channels[c] for c in HEAD_CODES}
    t0 = time.perf_counter()   # a two-row call first: the compiled DTW's load (once per process), timed apart
    iso18571_batch(run.t, ref[HEAD_CODES[0]], b.t, b.channels[HEAD_CODES[0]][ok[:2]])
    first_s = time.perf_counter() - t0
    t0 = time.perf_counter()   # as a sweep rates them: each head channel of all runs in one batch call
    rated = 0
    for c in HEAD_CODES:
        iso18571_batch(run.t, ref[c], b.t, b.channels[c][ok])
        rated += len(ok)
    per_channel = (time.perf_counter() - t0) / rated
    score_s = per_channel * len(ok) * len(HEAD_CODES)
    total = batch_s + score_s
    res["batch"] = {"runs": args.batch_runs, "runs_per_min": args.batch_runs / total * 60,
                    "output_dt_s": BATCH_OUTPUT_DT, "failed": len(b.errors) - len(ok), "threads": args.threads, "wall_s": total,
                    "setup_s": b.seconds["setup"], "integrate_s": b.seconds["integrate"],
                    "channels_s": b.seconds["channels"], "score_s": score_s,
                    "score_ms_per_channel": per_channel * 1e3, "score_first_call_s": first_s,
                    "channels_rated": rated, "score_batched": True,
                    "simulation_runs_per_min": args.batch_runs / batch_s * 60,
                    "integration_runs_per_min": args.batch_runs / b.seconds["integrate"] * 60}

    # -- ISO/TS 18571: ours and the reference package side by side, on head channels of the batch
    pick = ok[:4]
    curves = [b.channels[c][r] for r in pick for c in HEAD_CODES]
    refs = [np.interp(b.t, run.t, ref[c]) for r in pick for c in HEAD_CODES]
    res["iso18571"] = iso_compare(b.t, curves, refs)

    # -- the sweep: the demo on a local cluster and the same runs in this process; a pipeline's fixed cost
    res["sweep"] = sweep_figures(args.sweep_runs, args.sweep_workers, args.repeat)
    res["startup_s"] = startup_time(args.repeat)

    # -- the frontal pipeline, wall time in a subprocess
    sec, why = frontal_pipeline(args.data, args.repeat)
    res["frontal_pipeline_s"] = sec
    if why:
        res["frontal_pipeline_note"] = why
    res["targets"] = {
        "single_run_s <= 3 floor_s": res["single_over_floor"] <= 3,
        "scipy_best_s / single_run_s >= 5": bool(res.get("scipy_best_over_single", 0) >= 5),
        "batch >= 2000 runs/min": res["batch"]["runs_per_min"] >= 2000,
        "iso18571 <= 30 ms per channel": res["iso18571"]["ms_per_channel"] <= 30,
        "batch rating <= 3 ms per channel": res["batch"]["score_ms_per_channel"] <= 3,
        "sweep >= 1.7 x one process": res["sweep"]["speedup"] >= 1.7,
        "sweep >= 1000 runs/min": res["sweep"]["runs_per_min"] >= 1000,
        "frontal pipeline <= 3 s": bool(sec is not None and sec <= 3),
        "muscle_run_s <= 2 single_run_s": res["muscle_run_over_single"] <= 2}
    res["load_average_end"] = os.getloadavg()[0]
    with write_errors(args.out):
        args.out.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(args.out, json.dumps(res, indent=2) + "\n")
    for k in ("floor_s", "single_run_s", "no_end_of_range_run_s", "contact_run_s", "muscle_run_s", "integration_s",
              "channels_s", "scipy_best_s", "startup_s", "frontal_pipeline_s"):
        print(f"{k:22s} {res[k] if res[k] is None else f'{res[k]:.3f}'}")
    print(f"{'batch':22s} {res['batch']['runs']} runs, {res['batch']['runs_per_min']:.0f} runs/min "
          f"(simulation alone {res['batch']['simulation_runs_per_min']:.0f})")
    sweep = res["sweep"]
    print(f"{'sweep':22s} {sweep['runs']} runs on {sweep['workers']} workers, {sweep['runs_per_min']:.0f} runs/min; "
          f"one process {sweep['one_process_runs_per_min']:.0f} ({sweep['speedup']:.2f} x)")
    print(f"{'iso18571':22s} {res['iso18571']['ms_per_channel']:.1f} ms/channel, package "
          f"{res['iso18571']['reference_ms_per_channel']:.1f}, max diff {res['iso18571']['max_abs_diff']:.1e}")
    for name, ok in res["targets"].items():
        print(f"  {'met    ' if ok else 'NOT met'} {name}")
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
