"""The cross-validation (validation.crossval): the inter-volunteer level against a closed case, and one
leave-one-out fold built small, whose fit is the identification's own best score re-scored."""
import numpy as np
import pytest

from hn_pin.cases import Case, Runs, load_case
from validation import crossval


def test_a_test_equal_to_the_mean_of_the_others_rates_one(tmp_path):
    t = np.linspace(0.0, 0.3, 301)
    a, b = np.sin(20 * t), np.cos(15 * t) * t
    runs = {"A": (a + b) / 2, "B": a, "C": b}               # A is the mean of B and C
    ch = Runs("head_t1_angle", tmp_path / "x.csv", t, runs)
    case = Case("c", "c", "frontal", tmp_path, {}, {"head_t1_angle": ch}, {})
    assert crossval.volunteer_against_the_others(case, "A") == pytest.approx(1.0, abs=1e-12)
    assert crossval.volunteer_against_the_others(case, "B") < 0.9


def test_one_fold_fits_on_the_others_and_predicts_the_one_left_out(data_dir):
    test = load_case(data_dir / crossval.NBDL).tests[0]
    f = crossval.fold(data_dir, test, budget=10, seed=3, dt=1e-4)
    assert f["test"] == test and f["runs"] == 10
    # the fit is the identified set re-scored through the pipelines' path: the batch's own best to 1e-6
    assert f["fit"] == pytest.approx(f["batch_fit"], abs=1e-6)
    assert 0.0 <= f["prediction"] <= 1.0 and 0.0 <= f["default_on_test"] <= 1.0
    # the like-for-like fit: the fold's set on each other test alone, as the left-out test is rated
    others = [u for u in load_case(data_dir / crossval.NBDL).tests if u != test]
    assert sorted(f["alone"]) == sorted(f"{crossval.NBDL}[{u}]" for u in others) and len(others) >= 2
    assert all(0.0 <= v <= 1.0 for v in f["alone"].values())
    assert f["fit_alone"] == pytest.approx(np.mean(list(f["alone"].values())), rel=1e-12)
    lines = crossval.table([f], {test: 0.8}, 10, 3)
    row = next(ln for ln in lines if ln.startswith(f"| {test} | {f['fit']:.3f}"))
    assert f"{f['fit'] - f['prediction']:+.3f}" in row and f"| {f['fit_alone'] - f['prediction']:+.3f} |" in row


def test_the_fit_on_scored_on_rows_built_small_are_labelled_and_rated_as_the_pipelines_rate(data_dir):
    from hn_pin import identify as idf
    from hn_pin.passive import DEFAULT_CADAVER
    rows = crossval.cross(data_dir, budget=10, seed=2, dt=1e-4)
    assert len(rows) == 10
    for r in rows:
        assert r["label"].split(" ")[0] in ("fit", "prediction") and 0.0 <= r["score"] <= 1.0, r
        assert r["scored_on"] in (crossval.NBDL, crossval.STEMPER)
    default = next(r for r in rows if r["what"].startswith("cadaver.toml (default)"))
    want = idf.rescore(DEFAULT_CADAVER, [crossval.STEMPER], data_dir)[crossval.STEMPER]["iso18571_mean"]
    assert default["score"] == want and default["label"] == "fit"
    lines = crossval.cross_table(rows, 10, 2)
    assert sum(ln.startswith("| ") for ln in lines) == len(rows) + 1  # the header and one line per row


def test_a_fold_with_translational_compliance_fits_and_predicts_as_the_pipelines_rate(data_dir, tmp_path):
    """The leave-one-out of the default model with the translational laws (issue 11 item 6): its base carries
    the [translation] section, and the fold's fit is the batch's own best re-scored through the pipelines."""
    test = load_case(data_dir / crossval.NBDL).tests[1]
    space = crossval.volunteer_space(crossval.VOLUNTEER_SPACES[1][1], tmp_path, translation=True)
    assert space.variant(space.initial_unit()).translation is not None
    f = crossval.fold(data_dir, test, budget=10, seed=3, dt=1e-4, space=space)
    assert f["fit"] == pytest.approx(f["batch_fit"], abs=1e-6)
    assert 0.0 <= f["prediction"] <= 1.0


def test_a_fold_of_the_muscle_neck_fits_and_predicts_as_the_pipelines_rate(data_dir, tmp_path):
    """The leave-one-out of the Hill-muscle neck (issue 17 item 5): its base is the muscle set on the default
    springs and damping; the fold's fit is the batch's own best re-scored, its in-sample set the muscle one."""
    from hn_pin.passive import load_passive
    test = load_case(data_dir / crossval.NBDL).tests[2]
    space = crossval.volunteer_space(crossval.MUSCLE_SPACE, tmp_path)
    base = space.variant(space.initial_unit())
    assert base.muscles is not None and base.damping(0.0) == load_passive(crossval.MUSCLE_SET).damping(0.0)
    f = crossval.fold(data_dir, test, budget=10, seed=3, dt=1e-4, space=space, in_sample=crossval.MUSCLE_SET)
    assert f["fit"] == pytest.approx(f["batch_fit"], abs=1e-6)
    assert 0.0 <= f["prediction"] <= 1.0 and 0.0 <= f["default_on_test"] <= 1.0
    lines = crossval.loo_table("muscles", crossval.MUSCLE_SPACE, [f], {test: 0.8}, 10, 3, crossval.MUSCLE_SET)
    assert any("volunteer_muscles.toml on the test" in ln for ln in lines)
