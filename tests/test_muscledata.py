"""hn_pin.muscledata: the shipped muscle file loads into its documented arrays, and each class of bad input is
one ParamError naming the file, the section and the key."""
import math
import re
import tomllib

import numpy as np
import pytest

from hn_pin import muscledata, resources
from hn_pin.muscledata import MuscleData, load_muscles, loads_muscles
from hn_pin.names import BODIES
from hn_pin.params import ParamError

from conftest import REPO

TEXT = (REPO / "urdf" / "hn50m_muscles.toml").read_text()


def test_the_shipped_file_is_a_resource_and_loads():
    assert resources.path("hn50m_muscles.toml") == REPO / "urdf" / "hn50m_muscles.toml"
    assert "urdf/hn50m_muscles.toml" in (REPO / "MANIFEST.in").read_text()
    md = load_muscles()
    assert isinstance(md, MuscleData) and md.n == 72
    assert md.f_max.shape == md.l_opt.shape == md.l_ts.shape == md.alpha_opt.shape == (72,)
    assert md.point_start.shape == (73,) and md.point_start[0] == 0 and md.point_start[-1] == len(md.point_xyz)
    assert md.point_xyz.shape == (len(md.point_body), 3) and md.point_body.dtype.kind == "i"
    assert set(md.point_body.tolist()) <= set(range(len(BODIES)))
    assert np.all(np.diff(md.point_start) >= 2)
    assert sorted(set(md.side)) == ["left", "right"] and md.side.count("right") == 36
    assert np.all(md.mirror[md.mirror] == np.arange(72))
    i = md.index("stern_mast")
    b, x = md.points(i)
    assert [BODIES[k] for k in b] == ["t1", "c0"] and x.shape == (2, 3)
    assert md.f_max[i] == pytest.approx(186.165)               # the .osim's value, N
    assert 0.05 < md.l_opt[i] < 0.15 and 0.0 < md.alpha_opt[i] < 0.5
    assert md.defaults.minimum_activation == 0.01 and md.defaults.ignore_tendon_compliance is True
    assert md.landmarks["SJN"].body == BODIES.index("t1") and md.landmarks["GLA"].body == BODIES.index("c0")
    with pytest.raises(ValueError):
        md.f_max[0] = 1.0                                      # read-only arrays
    with pytest.raises(KeyError, match="no muscle 'nope'"):
        md.index("nope")


def load_bad(tmp_path, text, name="bad.toml"):
    p = tmp_path / name
    p.write_text(text)
    return lambda: load_muscles(p)


def sub(pattern, repl, count=1):
    new, n = re.subn(pattern, repl, TEXT, count=count, flags=re.M)
    assert n == count, pattern
    return new


CASES = [
    # (what, new text, regex the one message must match)
    ("unknown section", lambda: TEXT + "\n[musles]\nx = 1\n", r"bad\.toml: top level: unknown section 'musles'"),
    ("unknown key in a muscle",
     lambda: sub(r'^(name = "stern_mast"\n)', r'\1max_isometic_force = 1\n'),
     r"bad\.toml: \[muscles\.stern_mast\]: unknown key 'max_isometic_force'"),
    ("unknown field in a quantity",
     lambda: sub(r'^(max_isometric_force = \{ value = 109\.62, unit = "N")', r'\1, uncertainty = 1'),
     r"bad\.toml: \[muscles\.digastric_post\] max_isometric_force: unknown field 'uncertainty'"),
    ("wrong unit",
     lambda: sub(r'^(optimal_fiber_length = \{ value = [0-9.e-]+, unit = )"m"', r'\1"mm"'),
     r"\[muscles\.digastric_post\] optimal_fiber_length: unit 'mm' but expected 'm'"),
    ("non-finite value",
     lambda: sub(r'^max_isometric_force = \{ value = 109\.62', 'max_isometric_force = { value = nan'),
     r"\[muscles\.digastric_post\] max_isometric_force: value nan is not a finite number"),
    ("non-physical value",
     lambda: sub(r'^max_isometric_force = \{ value = 109\.62', 'max_isometric_force = { value = -109.62'),
     r"\[muscles\.digastric_post\] max_isometric_force: value -109\.62 N is not physical"),
    ("non-physical curve",
     lambda: sub(r'^isometric_slope = \{ value = 5\.0', 'isometric_slope = { value = 0.5'),
     r"\[curves\.force_velocity\]: not a curve OpenSim can build: .*isometric_slope"),
    ("wrong unit of a default",
     lambda: sub(r'^(activation_time_constant = \{ value = 0\.01, unit = )"s"', r'\1"ms"'),
     r"\[defaults\] activation_time_constant: unit 'ms' but expected 's'"),
    ("a point on an unknown body",
     lambda: sub(r'^body = "c3"', 'body = "c8"'),
     r"\[muscles\.digastric_post\.points\[1\]\] body: 'c8' is not a body of the chain"),
    ("positions in millimetres",
     lambda: sub(r'^position = \{ value = \[-0\.0057752, -0\.0451599, 0\.0032189\]',
                 'position = { value = [-5.7752, -45.1599, 3.2189]'),
     r"\[muscles\.digastric_post\.points\[0\]\] position: .* m from the origin of body c0; positions are in m"),
    ("a path of one point",
     lambda: re.sub(r'(name = "digastric_ant"\n(?:.*\n)*?)\[\[muscles\.points\]\]\n.*\n.*\n.*\n', r'\1', TEXT, count=1),
     r"\[muscles\.digastric_ant\] points: a path of 1 point\(s\); a muscle needs at least 2"),
    ("a mirror that is not mutual",
     lambda: sub(r'^mirror = "digastric_post_L"', 'mirror = "digastric_ant_L"'),
     r"\[muscles\.digastric_post\] mirror: 'digastric_ant_L' must name 'digastric_post'"),
    ("a missing mirror",
     lambda: sub(r'^mirror = "digastric_post_L"', 'mirror = "digastric_psot_L"'),
     r"\[muscles\.digastric_post\] mirror: no muscle 'digastric_psot_L'"),
    ("a missing quantity",
     lambda: sub(r'^tendon_slack_length = .*\n', ''),
     r"\[muscles\.digastric_post\] tendon_slack_length: missing quantity"),
    ("a duplicate muscle",
     lambda: sub(r'^name = "digastric_ant"$', 'name = "digastric_post"'),
     r"\[muscles\.digastric_post\] name: 'digastric_post' appears twice"),
    ("a vector that is not three numbers",
     lambda: sub(r'^(position = \{ value = )\[-0\.0057752, -0\.0451599, 0\.0032189\]', r'\1[1.0, 2.0]'),
     r"\[muscles\.digastric_post\.points\[0\]\] position: value \[1\.0, 2\.0\] is not 3 finite numbers"),
    ("a missing section", lambda: TEXT.replace("[defaults]", "[defaultz]"),
     r"top level: unknown section 'defaultz'"),
    ("a compliant tendon",
     lambda: sub(r'^ignore_tendon_compliance = true', 'ignore_tendon_compliance = false'),
     r"\[defaults\] ignore_tendon_compliance: false"),
    ("malformed TOML", lambda: TEXT + "\n[[muscles]\n", r"bad\.toml: malformed TOML"),
]


@pytest.mark.parametrize("what,make,message", CASES, ids=[c[0] for c in CASES])
def test_each_bad_input_is_one_clear_error(tmp_path, what, make, message):
    with pytest.raises(ParamError) as exc:
        load_bad(tmp_path, make())()
    msg = str(exc.value)
    assert "\n" not in msg and str(tmp_path / "bad.toml") in msg, msg
    assert re.search(message, msg), msg


def test_loads_from_text_names_the_given_name():
    with pytest.raises(ParamError, match=r"^here\.toml: \[muscles\.digastric_post\] side: 'centre'"):
        loads_muscles(sub(r'^side = "right"', 'side = "centre"'), "here.toml")
    md = loads_muscles(TEXT, "copy.toml")
    assert md.n == 72 and str(md.path) == "copy.toml"
    # as the file reader does (hn_pin.params.loads_toml): nesting too deep for tomllib is one ParamError,
    # not a RecursionError
    with pytest.raises(ParamError, match=r"^deep\.toml: malformed TOML: arrays or tables nested too deeply"):
        loads_muscles("a = " + "[" * 100_000, "deep.toml")


def test_every_quantity_carries_a_source_naming_where_it_comes_from():
    raw = tomllib.loads(TEXT)

    def quantities(t):
        if isinstance(t, dict):
            if set(t) == {"value", "unit", "source"}:
                yield t
            else:
                for v in t.values():
                    yield from quantities(v)
        elif isinstance(t, list):
            for v in t:
                yield from quantities(v)

    n = 0
    for sec in ("curves", "defaults", "muscles", "landmarks"):
        for q in quantities(raw[sec]):
            n += 1
            assert "neck.osim" in q["source"] or "opensim-core" in q["source"] or "hn-pin" in q["source"], q
    assert n > 72 * 8
    assert all(q["source"].strip() for q in quantities(raw["registration"]))
    for key in ("max_contraction_velocity", "fiber_damping", "activation_time_constant", "deactivation_time_constant",
                "maximum_pennation_angle"):
        assert re.search(r"opensim-core .*OpenSim/\S+\.cpp", raw["defaults"][key]["source"]), key
    for key in ("stiffness_at_low_force", "stiffness_at_one_norm_force", "curviness"):
        assert "FiberForceLengthCurve.cpp" in raw["curves"]["fiber_force_length"][key]["source"], key
    assert muscledata.__all__ and all(hasattr(muscledata, n) for n in muscledata.__all__)


def test_defaults_are_opensims():
    d = load_muscles().defaults
    assert (d.max_contraction_velocity, d.fiber_damping, d.activation_time_constant,
            d.deactivation_time_constant) == (10.0, 0.1, 0.01, 0.04)
    assert d.maximum_pennation_angle == pytest.approx(math.acos(0.1), abs=1e-14)
    f = load_muscles().fiber_force_length
    assert (f.strain_at_zero_force, f.strain_at_one_norm_force, f.stiffness_at_low_force, f.curviness) == \
        (0.0, 0.7, 0.2, 0.75)
    assert f.stiffness_at_one_norm_force == pytest.approx(2 / 0.7, rel=1e-15)
