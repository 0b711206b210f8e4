"""Parameter sweep on a Dask cluster: many variants of a parameter set over one or more cases, rated.

    python -m pipelines.sweep SPEC.toml --out DIR [--scheduler tcp://HOST:PORT | --workers N] [--data DIR] [--runs N]
    python -m pipelines.sweep --demo --out DIR [--scheduler ... | --workers N] [--runs N]

SPEC.toml names the base parameter set, the parameters to vary by dotted path (damping.c_active,
muscle.k_reflex, joints.c4_c3.af in its spring file, ...), their ranges, the design (grid, random, Latin
hypercube with a seed), the cases and the peaks to list; the README has a complete example and
hn_pin/sweep.py the reference. Each Dask task is a batch of runs of one case (hn_pin.batch.simulate_batch).
--scheduler uses a running cluster (the workers need hn-pin installed, and the data folder at the same
path when a case needs data); otherwise a local cluster of --workers processes (default: the CPU count)
is started for the call and stopped after it, its workers forked from this process once the compiled
kernels are loaded here (hn_pin.warm). Each worker runs one task at a time on one thread and makes the
nominal run of a case without data itself, once. --demo: a built-in sweep of 256 Latin-hypercube points
on the frontal default pulse, of four parameters of the default volunteer set around their values
(hn_pin.sweep.demo_spec), needing no data; without test data each run is rated against the run of the
unmodified parameter set (columns iso_vs_nominal_*), with its peaks and injury criteria. --runs N: N
points of a random or lhs design (N trajectories of a morris one) instead of the spec's, e.g. a quick
trial of a spec.

Writes DIR/results.csv (one row per run: run, case, each parameter, each rated channel's ISO/TS 18571
R and their mean, peaks in SI units, HIC15, Nij, Nkm, NIC, and the error of a run that failed; a failed
run keeps its row) and DIR/summary.json (runs, failed, runs_per_min over wall_s, scheduler, workers,
wall_s: the whole call from the cluster's start (the kernels loaded first) to its stop, tasks_s: the
tasks alone, the spec and each parameter's unit). A progress bar on stderr when it is a terminal.
"""
from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from pathlib import Path

from hn_pin import sweep as sw
from hn_pin.cases import parse_reference
from hn_pin.io import data_root

from .common import (LOCAL_CLUSTER_CONFIG, Parser, check_case_steps, check_output, connect_scheduler,
                     local_cluster_options, main_guard, output, positive_int, scheduler_address, user_path,
                     write_json)


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.set_defaults(pipeline_name="sweep")
    ap.add_argument("spec", nargs="?", type=user_path, help="the sweep spec (TOML); or --demo")
    ap.add_argument("--demo", action="store_true", help=f"the built-in {sw.DEMO['runs']}-run sweep on the frontal "
                    "default pulse")
    ap.add_argument("--runs", type=positive_int, default=None, help="points of a random or lhs design "
                    "(trajectories of a morris one) instead of the spec's")
    ap.add_argument("--out", type=user_path, default=Path("out/sweep"), help="output folder (default out/sweep); it may "
                    "replace only an empty folder or a previous hn-pin run (see --force)")
    ap.add_argument("--force", action="store_true", help="let --out replace an existing folder that is not a "
                    "previous hn-pin run (never one that is, holds or lies inside --data)")
    add_cluster_options(ap, "worker processes of the local cluster started for the call (default: CPU count)")
    ap.add_argument("--data", default=None, help="validation-data folder (default: the spec's data, else $HN_PIN_DATA)")
    return ap


def add_cluster_options(ap, workers_help: str) -> None:
    """--scheduler ADDR | --workers N (what client_for reads), for every command that farms runs to Dask."""
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--scheduler", type=scheduler_address, default=None,
                       help="address of a running Dask scheduler, e.g. tcp://HOST:8786")
    where.add_argument("--workers", type=positive_int, default=None, help=workers_help)


def tasks_for(spec: sw.Spec, data, threads: int | None = None, workers: int = 1) -> list[dict]:
    """The Dask tasks of a sweep (hn_pin.sweep.run_task's argument), each some points of one case: as many as
    `spec.batch`, but no more than a share 1 / (2 workers) of the case's points still left and no fewer
    than a quarter of the batch (guided scheduling): the last tasks are smaller, so no worker waits long
    for the others at the end, while each task keeps the batch engine's per-step cost (~0.4 s a task,
    whatever its size) shared by many runs. threads: the batch engine's threads in each task (1 on a
    Dask worker)."""
    points = sw.design(spec)
    smallest = max(1, min(spec.batch // 4, -(-len(points) // max(workers, 1))))  # and every worker gets a task
    out, run = [], 0
    for case in spec.cases:
        i0 = 0
        while i0 < len(points):
            share = -(-(len(points) - i0) // (2 * max(workers, 1)))
            size = min(spec.batch, max(share, smallest))
            chunk = points[i0:i0 + size]
            out.append({"case": case, "data": data, "dt": spec.dt, "spec_path": str(spec.path),
                        "params": str(spec.params), "doc": spec.doc, "springs_doc": spec.springs_doc,
                        "points": [(run + k, p) for k, p in enumerate(chunk)], "peaks": list(spec.peaks),
                        "threads": threads})
            run += len(chunk)
            i0 += size
    return out


def with_runs(spec: sw.Spec, runs: int | None) -> sw.Spec:
    """The spec with --runs N points (trajectories of a morris design) instead of its own."""
    if runs is None:
        return spec
    if spec.design == "grid":
        raise sw.SpecError(f"--runs {runs}: {spec.path} is a grid, whose runs are the product of its values; "
                           "--runs sizes a random, lhs or morris design")
    return spec._replace(runs=runs)


def write_results(path: Path, rows: list[dict], spec: sw.Spec) -> None:
    """results.csv: fixed leading columns, then every other column in first-seen order (every row has
    every column; an empty cell where a run has no value, e.g. a failed run)."""
    lead = ["run", "case", *spec.parameters]
    rest = []
    for r in rows:
        for k in r:
            if k not in lead and k != "error" and k not in rest:
                rest.append(k)
    cols = lead + rest + ["error"]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, restval="", lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(float(v)) if isinstance(v, float) else v) for k, v in r.items()})


def client_for(args):
    """(client, cluster or None, description): the given scheduler, or a local cluster for this call. In a
    pipeline's own program on Linux (pipelines.PROGRAM: nothing else ran in this process) the local
    cluster's workers are forked from it after hn_pin.warm has loaded the compiled kernels here, compiling
    them once should the cache be stale: each worker starts in a fraction of a second with them loaded,
    where a spawned worker starts a new interpreter, imports distributed and hn-pin again and loads numba
    (some 2 s of a 2-core machine each, and as long again to stop). Called from another program (a
    notebook, whose threads fork would not carry), the workers are spawned."""
    from distributed import Client, LocalCluster
    if args.scheduler:
        return connect_scheduler(args.scheduler), None, args.scheduler
    import dask

    from hn_pin.warm import warm_up
    n = args.workers or os.cpu_count() or 1
    import pipelines
    method = "fork" if sys.platform.startswith("linux") and pipelines.PROGRAM else "spawn"
    if method == "fork":
        warm_up()
        _worker_signals_after_fork()
    with dask.config.set({"distributed.worker.multiprocessing-method": method, **LOCAL_CLUSTER_CONFIG}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               **local_cluster_options())
    return Client(cluster), cluster, f"local ({n} worker processes, {cluster.scheduler_address})"


_FORK_HOOK = []


def _worker_signals_after_fork() -> None:
    """A forked worker takes SIGINT and SIGTERM as a spawned one does (KeyboardInterrupt, and the default
    action), not with this process's handlers (main_guard's, which end a pipeline's run)."""
    if not _FORK_HOOK:
        import signal

        def child():
            signal.signal(signal.SIGINT, signal.default_int_handler)
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
        os.register_at_fork(after_in_child=child)
        _FORK_HOOK.append(child)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)

    def go():
        if args.demo == (args.spec is not None):
            raise sw.SpecError("give either a spec file or --demo (see --help)")
        spec = sw.spec_from_doc(sw.demo_spec(), Path("<demo>")) if args.demo else sw.load_spec(args.spec)
        spec = with_runs(spec, args.runs)
        data = data_root(args.data) if args.data is not None else (spec.data or data_root(None))
        data = str(data) if data is not None else None
        check_output(args, **{"[sweep] data": data})
        with output(args, **{"[sweep] data": data}) as d:
            for c in spec.cases:  # fail early, here, on a case the workers could not load
                if c != sw.FRONTAL_DEFAULT:
                    if data is None or not (Path(data) / parse_reference(c)[0] / "case.toml").is_file():
                        raise sw.SpecError(f"{spec.path}: [sweep] cases: unknown case '{c}': no folder '{c}' with a "
                                           f"case.toml in the validation-data folder ({data or 'none given'}); "
                                           f"expected '{sw.FRONTAL_DEFAULT}' or a case folder's name")
                    sw.prepare(c, data, spec.dt)
            check_case_steps(spec.dt, spec.cases, data, f"{spec.path}: [sweep] dt")
            t0 = time.perf_counter()
            client, cluster, where = client_for(args)
            try:
                workers = len(client.scheduler_info().get("workers", {}))
                tasks = tasks_for(spec, data, threads=1, workers=workers)
                n_runs = sum(len(t["points"]) for t in tasks)
                t_tasks = time.perf_counter()
                rows = run_all(client, tasks, n_runs)
                t_tasks = time.perf_counter() - t_tasks
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()
            wall = time.perf_counter() - t0
            rows.sort(key=lambda r: r["run"])
            write_results(d / "results.csv", rows, spec)
            failed = sum(1 for r in rows if r["error"])
            summary = {"runs": len(rows), "failed": failed, "runs_per_min": 60.0 * len(rows) / wall,
                       "scheduler": where, "workers": workers, "wall_s": wall, "tasks_s": t_tasks,
                       "spec": str(spec.path), "params": str(spec.params),
                       "design": spec.design, "seed": spec.seed, "cases": list(spec.cases), "data": data,
                       "parameters": {k: {kk: v for kk, v in p.items()} for k, p in spec.parameters.items()},
                       "rated_against": {c: ("the nominal run (unmodified parameter set): no test data"
                                             if c == sw.FRONTAL_DEFAULT else "the test data") for c in spec.cases}}
            if spec.design == "morris":
                summary["sensitivity"] = write_sensitivity(d, spec, rows)
            write_json(d / "summary.json", summary)
        print(f"sweep: {len(rows)} runs ({failed} failed) in {wall:.1f} s = {summary['runs_per_min']:.0f} runs/min "
              f"on {where} -> {args.out}")
        return 0
    return main_guard(go)


def write_sensitivity(d: Path, spec: sw.Spec, rows: list[dict]) -> dict:
    """A morris sweep's indices (hn_pin.sensitivity) into sensitivity.json and plots/morris.png; returns
    {case: the parameters by mu_star of its mean rating, largest first} for summary.json."""
    from hn_pin.sensitivity import mean_output, morris_indices, plot_morris
    indices = morris_indices(spec, rows)
    write_json(d / "sensitivity.json", {"method": "Morris elementary effects (SALib); mu_star and sigma in rating "
                                        "units per whole parameter range", "levels": sw.MORRIS_LEVELS,
                                        "seed": spec.seed, "cases": indices})
    ranked = {}
    for case, e in indices.items():
        res = e["outputs"].get(mean_output(e)) or {}
        ranked[case] = sorted(res, key=lambda p: -res[p]["mu_star"])
    if any(ranked.values()):
        (d / "plots").mkdir(exist_ok=True)
        plot_morris(indices, d / "plots" / "morris.png", title=f"Morris sensitivity: {spec.path.name}")
    return ranked


def run_all(client, tasks, n_runs) -> list[dict]:
    from distributed import as_completed
    futures = {client.submit(sw.run_task, t, pure=False): t for t in tasks}
    bar = None
    if sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=n_runs, unit="run", file=sys.stderr)
    rows = []
    try:
        for fut in as_completed(list(futures)):
            try:
                part = fut.result()
            except sw.SpecError:  # the nominal run of a case failed: no run of it can be rated
                raise
            except Exception as exc:  # a task that died (worker lost, bug): its runs keep their rows
                msg = f"task failed: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
                t = futures[fut]
                part = [{"run": run, "case": t["case"], **point, "error": msg} for run, point in t["points"]]
            rows += part
            if bar is not None:
                bar.update(len(part))
    finally:
        if bar is not None:
            bar.close()
    return rows


if __name__ == "__main__":
    sys.exit(main())
