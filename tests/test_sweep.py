"""Sweeps: the spec and its errors, the designs, parameter variants, and a sweep on a Dask cluster started
outside hn-pin (a LocalCluster of 2 worker processes on loopback), checked against single runs."""
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hn_pin import channels as chn
from hn_pin import sweep as sw
from hn_pin.passive import DEFAULT_CADAVER, DEFAULT_VOLUNTEER, load_passive
from pipelines import sweep as cli
from pipelines.common import LOCAL_CLUSTER_CONFIG
from pipelines.sweep import client_for

REPO = Path(__file__).resolve().parents[1]


def write_spec(folder, text):
    p = folder / "spec.toml"
    p.write_text(text)
    return p


BASIC = """
[sweep]
params = "volunteer.toml"
cases = ["frontal-default"]
design = "grid"
batch = 2
[parameters."damping.c_active"]
values = [32.0, 64.0]
[parameters."joints.C3-C4.af"]
values = [{af}]
"""


@pytest.mark.parametrize("text,message", [
    (BASIC.format(af=0.2).replace("damping.c_active", "damping.c_activ"), "'damping.c_activ'"),
    (BASIC.format(af=0.2).replace("joints.C3-C4.af", "joints.c9_c8.af"), "no table 'joints.c9_c8'"),
    (BASIC.format(af=0.2).replace('design = "grid"', 'design = "sobol"'), "design: 'sobol'"),
    (BASIC.format(af=0.2).replace('design = "grid"', 'design = "lhs"\nruns = 4\nseed = 1'),
     "only a grid takes values"),
    (BASIC.format(af=0.2).replace('cases = ["frontal-default"]', 'cases = ["nope"]'), "unknown case 'nope'"),
])
def test_bad_spec_is_one_line_naming_file_and_key(tmp_path, capsys, text, message):
    spec = write_spec(tmp_path, text)
    out = tmp_path / "out"
    assert cli.main([str(spec), "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and str(spec) in err and message in err and "\n" not in err
    assert not out.exists()


def test_designs(tmp_path):
    text = """
[sweep]
params = "volunteer.toml"
design = "lhs"
runs = 20
seed = 5
[parameters."damping.c_active"]
range = [10.0, 1000.0]
scale = "log"
[parameters."muscle.k_tone"]
range = [0.0, 400.0]
"""
    spec = sw.load_spec(write_spec(tmp_path, text))
    pts = sw.design(spec)
    assert len(pts) == 20 and pts == sw.design(spec)  # seeded: reproducible
    c = np.log10([p["damping.c_active"] for p in pts])
    k = np.array([p["muscle.k_tone"] for p in pts])
    # Latin hypercube: exactly one point in each of the 20 equal strata of each (log-)range
    assert sorted(np.floor((c - 1.0) / 2.0 * 20).astype(int)) == list(range(20))
    assert sorted(np.floor(k / 400.0 * 20).astype(int)) == list(range(20))
    grid = sw.load_spec(write_spec(tmp_path, BASIC.format(af="0.1, 0.2, 0.3")))
    assert [(p["damping.c_active"], p["joints.C3-C4.af"]) for p in sw.design(grid)] == \
        [(a, b) for a in (32.0, 64.0) for b in (0.1, 0.2, 0.3)]
    assert grid.parameters["damping.c_active"]["unit"] == "N.m.s/rad"
    ranged = sw.load_spec(write_spec(tmp_path, BASIC.format(af=0.2).replace(
        "values = [32.0, 64.0]", "range = [10.0, 1000.0]\nscale = \"log\"\npoints = 3")))
    assert [p["damping.c_active"] for p in sw.design(ranged)] == pytest.approx([10.0, 100.0, 1000.0], rel=1e-12)
    assert all(type(p["damping.c_active"]) is float for p in sw.design(ranged))


def test_variant_changes_exactly_its_parameters(tmp_path):
    spec = sw.load_spec(write_spec(tmp_path, BASIC.format(af=0.2)))
    base = load_passive(DEFAULT_VOLUNTEER)
    v = sw.variant_passive(spec.path, spec.params, spec.doc, spec.springs_doc,
                           {"damping.c_active": 40.0, "joints.C3-C4.af": 0.25})
    assert v.damping_law.c_active == 40.0 and base.damping_law.c_active != 40.0
    j = list(v.springs.joint_names).index("c4_c3")
    assert v.springs.af[j] == 0.25
    others = [i for i in range(len(v.springs.af)) if i != j]
    assert np.array_equal(v.springs.af[others], base.springs.af[others])
    assert np.array_equal(v.springs.bf, base.springs.bf)
    assert spec.doc["damping"]["c_active"]["value"] == base.damping_law.c_active  # the base is not edited


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as c:
        yield c


def test_sweep_on_a_dask_cluster_equals_single_runs(tmp_path, cluster, hn):
    from hn_pin.criteria import summary
    from hn_pin.scoring import iso18571
    from hn_pin.simulation import simulate_run
    nominal_c = float(load_passive(DEFAULT_VOLUNTEER).damping_law.c_active)
    af = float(load_passive(DEFAULT_VOLUNTEER).springs.af[4])  # c4_c3
    text = BASIC.format(af=f"{af!r}, -1.0").replace("values = [32.0, 64.0]", f"values = [32.0, {nominal_c!r}]")
    spec = write_spec(tmp_path, text)
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "pipelines.sweep", str(spec), "--out", str(out),
                        "--scheduler", cluster.scheduler_address], cwd=REPO, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    summary_json = json.loads((out / "summary.json").read_text())
    assert summary_json["runs"] == 4 and summary_json["failed"] == 2
    assert summary_json["scheduler"] == cluster.scheduler_address and summary_json["runs_per_min"] > 0
    assert summary_json["workers"] == 2
    assert [int(r["run"]) for r in rows] == [0, 1, 2, 3]
    bad = [r for r in rows if float(r["joints.C3-C4.af"]) < 0]
    assert len(bad) == 2 and all("af" in r["error"] and "> 0" in r["error"] and r["HIC15"] == "" for r in bad)
    good = {float(r["damping.c_active"]): r for r in rows if not r["error"]}
    # the nominal point rated against the nominal run: 1
    assert float(good[nominal_c]["iso_vs_nominal_mean"]) == pytest.approx(1.0, abs=1e-12)
    # the other point equals a single run with the same parameters
    prep = sw.prepare(sw.FRONTAL_DEFAULT, None, 1e-4)
    s = sw.load_spec(spec)
    run_nom = simulate_run(prep.base, prep.passive_adjust(load_passive(DEFAULT_VOLUNTEER)), hn=hn, **prep.settings)
    v = prep.passive_adjust(sw.variant_passive(s.path, s.params, s.doc, s.springs_doc,
                                               {"damping.c_active": 32.0, "joints.C3-C4.af": af}))
    run = simulate_run(prep.base, v, hn=hn, **prep.settings)
    r = good[32.0]
    crit = summary(run.channels, run.t)
    for k in sw.CRITERIA:
        assert float(r[k]) == pytest.approx(crit[k], rel=1e-9, abs=1e-12), k
    y = run.channels[chn.C["head_t1_angle"]]
    assert float(r["peak_head_t1_angle_rad"]) == pytest.approx(y[np.argmax(np.abs(y))], rel=1e-9)
    for k in sw.NOMINAL_CODES:
        c = chn.C[k]
        want = iso18571(run_nom.t, run_nom.channels[c], run.t, run.channels[c])["R"]
        assert float(r[f"iso_vs_nominal_{k}"]) == pytest.approx(want, abs=1e-9), k
    assert float(r["iso_vs_nominal_mean"]) < 0.99  # a real difference was rated


def test_cadaver_case_rated_as_the_pipeline_rates_it(data_dir):
    """A sweep row of the Stemper case carries the ratings the cadaver pipeline's own runner gives."""
    from hn_pin import runner
    from hn_pin.cases import load_case
    case = load_case(data_dir / "stemper-2004-rear-2.6")
    setup = runner.build(case, "cadaver")
    want = runner.score(setup, runner.simulate(setup))
    c = load_passive(DEFAULT_CADAVER).damping(0.0)  # the default set's own value: the row is that set's run
    spec = sw.spec_from_doc({"sweep": {"params": "cadaver.toml", "cases": ["stemper-2004-rear-2.6"]},
                             "parameters": {"damping.c": {"values": [c]}}}, Path("<test>"))
    task = {"case": "stemper-2004-rear-2.6", "data": str(data_dir), "dt": 1e-4, "spec_path": "<test>",
            "params": str(spec.params), "doc": spec.doc, "springs_doc": spec.springs_doc,
            "points": [(0, {"damping.c": c})], "peaks": ["head_t1_angle"]}
    row, = sw.run_task(task)
    assert row["error"] == ""
    for name, c in want["channels"].items():
        assert row[f"iso_{name}"] == pytest.approx(c["iso18571"], abs=1e-12), name
    assert row["iso_mean"] == pytest.approx(want["iso18571_mean"], abs=1e-12)


def test_the_readme_spec_example_is_a_valid_spec(tmp_path):
    import re
    block = re.search(r"```toml\n(.*?)```", (REPO / "README.md").read_text(), re.S).group(1)
    spec = sw.load_spec(write_spec(tmp_path, block))
    assert list(spec.parameters) == ["damping.c_active", "muscle.k_reflex", "joints.c4_c3.af"]
    assert spec.parameters["joints.c4_c3.af"]["unit"] == "N.m" and spec.design == "lhs"
    pts = sw.design(spec)
    assert len(pts) == spec.runs == 64
    assert all(0.1 <= p["joints.c4_c3.af"] <= 0.4 for p in pts)


def test_the_readme_demo_runs_on_the_default_set_small(tmp_path):
    """`python -m pipelines.sweep --demo --out DIR` (the README's no-data demo), with --runs 4: its
    parameters exist in the default volunteer set and range around their values there, every run is
    rated against the nominal run, and --runs sizes it."""
    out = tmp_path / "demo"
    p = subprocess.run([sys.executable, "-m", "pipelines.sweep", "--demo", "--out", str(out), "--runs", "4",
                        "--workers", "1"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4 and not any(r["error"] for r in rows)
    base = load_passive(DEFAULT_VOLUNTEER)
    assert list(sw.DEMO["factors"]) == [k for k in rows[0] if "." in k]
    lo, hi = sw.DEMO["factors"]["damping.c_active"][0]
    assert all(lo * base.damping_law.c_active <= float(r["damping.c_active"]) <= hi * base.damping_law.c_active
               for r in rows)
    assert all(0 < float(r["iso_vs_nominal_mean"]) <= 1 for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 4 and summary["workers"] == 1 and summary["spec"] == "<demo>"


def test_runs_option_sizes_a_design_not_a_grid(tmp_path, capsys):
    spec = write_spec(tmp_path, BASIC.format(af=0.2))
    out = tmp_path / "out"
    assert cli.main([str(spec), "--out", str(out), "--workers", "1", "--runs", "3"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --runs 3: ") and "grid" in err and "\n" not in err and not out.exists()
    lhs = sw.load_spec(write_spec(tmp_path, BASIC.format(af=0.2).replace('design = "grid"', 'design = "lhs"\nruns = 4\nseed = 1')
                                  .replace("values = [32.0, 64.0]", "range = [32.0, 64.0]").replace("values = [0.2]", "range = [0.1, 0.3]")))
    assert len(sw.design(cli.with_runs(lhs, 7))) == 7 and len(sw.design(lhs)) == 4


@pytest.mark.parametrize("n,d,seed", [(1, 1, 0), (7, 3, 1), (256, 2, 2026)])
def test_latin_hypercube_has_one_point_per_stratum_in_every_column(n, d, seed):
    x = sw.latin_hypercube(n, d, seed)
    assert x.shape == (n, d) and np.all((x >= 0.0) & (x < 1.0))
    for j in range(d):  # the strata [i/n, (i+1)/n) of column j each hold exactly one point
        assert sorted(np.floor(x[:, j] * n).astype(int)) == list(range(n))
    assert np.array_equal(x, sw.latin_hypercube(n, d, seed))  # seeded: the same points again
    if n > 1:
        assert not np.array_equal(x, sw.latin_hypercube(n, d, seed + 1))


def test_latin_hypercube_is_not_a_fixed_pattern():
    """Strata in a random order, points at a random place in theirs: over many seeds the columns are
    uncorrelated (|r| ~ 1/sqrt(n) per design) and a point's place in its stratum is uniform."""
    n, d = 64, 2
    xs = [sw.latin_hypercube(n, d, s) for s in range(200)]
    r = np.array([np.corrcoef(x[:, 0], x[:, 1])[0, 1] for x in xs])
    assert abs(r.mean()) < 4 * r.std() / np.sqrt(len(r)) and r.std() < 3 / np.sqrt(n)
    frac = np.concatenate([(x * n) % 1.0 for x in xs]).ravel()  # 25 600 places inside the strata
    counts = np.histogram(frac, bins=10, range=(0, 1))[0]
    expected = frac.size / 10
    assert np.sum((counts - expected) ** 2 / expected) < 27.9  # chi-square, 9 degrees of freedom, p = 0.001


def test_an_lhs_design_does_not_import_scipy_stats():
    """A sweep's Latin hypercube is drawn without importing scipy.stats, whose import cost the sweep's start
    0.7-1 s (issue 16)."""
    code = ("import sys\nfrom pathlib import Path\nfrom hn_pin import sweep as sw\n"
            "pts = sw.design(sw.spec_from_doc(sw.demo_spec(), Path('<demo>')))\n"
            "assert len(pts) == sw.DEMO['runs'], len(pts)\nprint('scipy.stats' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


WARM_THEN_SWEEP = """
import sys
from pathlib import Path
from numba.core.dispatcher import Dispatcher
from hn_pin import sweep as sw
from hn_pin.warm import warm_up
from pipelines.sweep import tasks_for, with_runs

def loaded():
    return {(m, n, str(s)) for m, mod in list(sys.modules.items()) if m.startswith("hn_pin")
            for n, d in vars(mod).items() if isinstance(d, Dispatcher) for s in d.signatures}

warm_up()
before = loaded()
spec = with_runs(sw.spec_from_doc(sw.demo_spec(), Path("<demo>")), 3)
rows = [r for t in tasks_for(spec, None, threads=1) for r in sw.run_task(t)]
assert len(rows) == 3 and not any(r["error"] for r in rows), rows
new = loaded() - before
print("new kernels:", sorted(new))
sys.exit(1 if new else 0)
"""


def test_a_worker_forked_after_the_warm_up_loads_or_compiles_no_kernel():
    """What a sweep's task runs (the batch engine on one thread, every channel it needs, the nominal run,
    the ratings with the compiled DTW, the criteria) uses no compiled kernel or signature that
    hn_pin.warm.warm_up did not load: a worker forked after it never loads or compiles one."""
    p = subprocess.run([sys.executable, "-c", WARM_THEN_SWEEP], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr


def test_the_readme_warm_up_command_runs():
    p = subprocess.run([sys.executable, "-m", "hn_pin.warm"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("hn-pin kernels ready in ") and "cache: " in p.stdout


def _cluster_settings():
    import dask
    return {k: dask.config.get(k) for k in LOCAL_CLUSTER_CONFIG}


def test_the_local_cluster_runs_without_dasks_periodic_monitors():
    """The local cluster a sweep starts (client_for) has LOCAL_CLUSTER_CONFIG in its workers and its
    scheduler: the workers' 10 ms stack profiler off and the 20-500 ms monitors slowed, which competed with the
    runs for the 2 cores (docs/performance.md). Under pytest the workers are spawned, so the settings must
    reach a new interpreter too, not only a forked one."""
    import argparse
    client, cluster, _ = client_for(argparse.Namespace(scheduler=None, workers=1))
    try:
        assert list(client.run(_cluster_settings).values()) == [LOCAL_CLUSTER_CONFIG]
        # the scheduler and the nannies live in this process and read the settings when they were made
        for server in (cluster.scheduler, *cluster.workers.values()):
            calls = server.periodic_callbacks
            assert (calls["tick"].callback_time, calls["monitor"].callback_time) == (1000, 5000), server
    finally:
        client.close()
        cluster.close()
