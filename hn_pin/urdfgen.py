"""Write urdf/hn50m.urdf from the anthropometry table urdf/hn50m.toml.

    python -m hn_pin.urdfgen            # rewrites urdf/hn50m.urdf
    python -m hn_pin.urdfgen --check    # exit 1 if the committed URDF is out of date

The table keeps the seed's units (kg, kg.cm^2, mm, deg); the URDF is SI. Every number in the URDF comes from
the table; the geometry rules are stated in the table's header comment and in urdf/README.md.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from .model import LANDMARKS
from .names import BASE_JOINTS, BODIES, NECK_JOINTS
from .params import ParamError, check_keys, load_toml, quantity
from .resources import path as _resource

# Found by hn_pin.resources (urdf/ at the top of the repository, or hn_pin/_data/urdf/ in a wheel).
TABLE = _resource("hn50m.toml")
URDF = _resource("hn50m.urdf")
URDF_DIR = URDF.parent

# NECK_JOINTS[k] joins BODIES[k] (below) to BODIES[k + 1] (above).
MM, DEG, KGCM2 = 1e-3, math.pi / 180.0, 1e-4

COLOR = {"t1": "0.55 0.55 0.6 1", "c0": "0.93 0.80 0.68 1", "vertebra": "0.95 0.93 0.85 1"}




def read_table(path: Path = TABLE) -> dict:
    """The table in SI: {body: {mass, inertia(ixx, iyy, izz), b, e, p, r0, rest_angle}} (kg, kg m^2, m, rad),
    and under "landmarks" {name: (body, x, z)} (m) for those of LANDMARKS it defines."""
    raw = load_toml(path, what="model description")
    check_keys(raw, ("bodies", "landmarks"), path, "top level", "section")
    bodies = raw.get("bodies", {})
    if not isinstance(bodies, dict):
        raise ParamError(f"{path}: [bodies]: expected a table of one section per body {BODIES}")
    check_keys(bodies, BODIES, path, "bodies", "body")
    out = {}
    for key in BODIES:
        if key not in bodies:
            raise ParamError(f"{path}: [bodies.{key}] missing; expected one section per body {BODIES}")
        t, sec = bodies[key], f"bodies.{key}"
        if not isinstance(t, dict):
            raise ParamError(f"{path}: [{sec}]: expected a table")
        check_keys(t, body_keys(key), path, sec)
        q = lambda k, u: quantity(t, k, u, path, sec)  # noqa: E731
        b = {"name": t.get("name", key), "mass": q("mass", "kg"),
             "inertia": tuple(q(k, "kg.cm^2") * KGCM2 for k in ("ixx", "iyy", "izz"))}
        if key == "c0":
            b.update(r0=q("r0", "mm") * MM)
        else:
            b.update(b=q("b", "mm") * MM)
        if key not in ("c0", "t1"):
            b.update(e=q("e", "mm") * MM, p=q("p", "mm") * MM)
        if key != "t1":
            b.update(rest_angle=q("rest_angle", "deg") * DEG)
        out[key] = b
    out["landmarks"] = read_landmarks(raw.get("landmarks", {}), path)
    return out


def read_landmarks(table, path) -> dict:
    """{name: (body, x, z)} (m) of a [landmarks] table: each a body of BODIES and x, z in mm in its frame."""
    if not isinstance(table, dict):
        raise ParamError(f"{path}: [landmarks]: expected a table of one section per landmark {LANDMARKS}")
    check_keys(table, LANDMARKS, path, "landmarks", "landmark")
    out = {}
    for name, t in table.items():
        sec = f"landmarks.{name}"
        if not isinstance(t, dict):
            raise ParamError(f"{path}: [{sec}]: expected a table")
        check_keys(t, ("body", "x", "z"), path, sec)
        body = t.get("body")
        if body not in BODIES:
            raise ParamError(f"{path}: [{sec}] body: {body!r}; expected one of {', '.join(BODIES)}")
        out[name] = (body, quantity(t, "x", "mm", path, sec) * MM, quantity(t, "z", "mm", path, sec) * MM)
    return out


def body_keys(key: str) -> tuple:
    """The keys a [bodies.<key>] section of the table holds (the head has r0, T1 no e, p or rest angle)."""
    keys = ["name", "mass", "ixx", "iyy", "izz", "r0" if key == "c0" else "b"]
    if key not in ("c0", "t1"):
        keys += ["e", "p"]
    if key != "t1":
        keys.append("rest_angle")
    return tuple(keys)


#: x component of the seed's u2 axis in hn-pin's frame: -1, u2 points posterior (urdf/README.md, decision 2).
U2_X = -1.0


def upper_joint(key: str, body: dict, u2_x: float = U2_X) -> tuple[float, float]:
    """(x, z) of a body's upper joint centre in its own frame (m): r_i = (e_i - p_i) u2 + b_i u3."""
    if key == "t1":
        return 0.0, body["b"] / 2
    return u2_x * (body["e"] - body["p"]), body["b"]


def com(key: str, body: dict, u2_x: float = U2_X) -> tuple[float, float]:
    """(x, z) of a body's centre of mass in its own frame (m): d_i = -p_i u2 + b_i/2 u3; the head's is
    r0 above the OC, plus an optional anterior offset `cg_x` (m; sensitivity studies only)."""
    if key == "t1":
        return 0.0, body["b"] / 2
    if key == "c0":
        return body.get("cg_x", 0.0), body["r0"]
    return -u2_x * body["p"], body["b"] / 2


def _f(x: float) -> str:
    return f"{x:.12g}"


def _inertial(m: float, inertia, xz) -> str:
    ixx, iyy, izz = inertia
    return (f'    <inertial>\n      <origin xyz="{_f(xz[0])} 0 {_f(xz[1])}" rpy="0 0 0"/>\n'
            f'      <mass value="{_f(m)}"/>\n'
            f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>\n'
            f'    </inertial>\n')


def _visual(shape: str, xyz, color: str, rpy="0 0 0") -> str:
    return (f'    <visual>\n      <origin xyz="{xyz}" rpy="{rpy}"/>\n      <geometry>{shape}</geometry>\n'
            f'      <material name=""><color rgba="{color}"/></material>\n    </visual>\n')


def _link(name: str, body: str = "") -> str:
    return f'  <link name="{name}">\n{body}  </link>\n'


def _joint(name, jtype, parent, child, xyz="0 0 0", rpy="0 0 0", axis=None) -> str:
    s = (f'  <joint name="{name}" type="{jtype}">\n    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
         f'    <origin xyz="{xyz}" rpy="{rpy}"/>\n')
    if axis:
        s += f'    <axis xyz="{axis}"/>\n'
    if jtype == "revolute":
        s += '    <limit lower="-3.14159" upper="3.14159" effort="1e6" velocity="1e3"/>\n'
    elif jtype == "prismatic":
        s += '    <limit lower="-100" upper="100" effort="1e6" velocity="1e3"/>\n'
    return s + "  </joint>\n"


def build(table: dict, u2_x: float = U2_X) -> str:
    """The URDF text for the table (see the module docstring); u2_x = +1 reads the seed's u2 as anterior
    (the rejected reading, for sensitivity studies)."""
    out = ['<?xml version="1.0"?>\n',
           "<!-- GENERATED by `python -m hn_pin.urdfgen` from urdf/hn50m.toml: edit the table, not this file. -->\n",
           '<robot name="hn50m">\n',
           "  <!-- Planar base: T1 driven in x (anterior), z (up) and pitch about +y (flexion positive). -->\n",
           _link("world"), _link("t1_x_link"), _link("t1_z_link"),
           _joint(BASE_JOINTS[0], "prismatic", "world", "t1_x_link", axis="1 0 0"),
           _joint(BASE_JOINTS[1], "prismatic", "t1_x_link", "t1_z_link", axis="0 0 1"),
           _joint(BASE_JOINTS[2], "revolute", "t1_z_link", "t1", axis="0 1 0")]
    marks = table.get("landmarks", {})
    for k, key in enumerate(BODIES):
        b = table[key]
        cx, cz = com(key, b, u2_x)
        if key == "t1":
            vis = _visual('<box size="0.03 0.045 0.0166"/>', f"0 0 {_f(b['b'] / 2)}", COLOR["t1"])
        elif key == "c0":
            # Head: a sphere about the CG and a small box for the face, so its pitch can be seen.
            vis = (_visual('<sphere radius="0.075"/>', f"{_f(cx)} 0 {_f(cz)}", COLOR["c0"])
                   + _visual('<box size="0.03 0.05 0.04"/>', f"{_f(cx + 0.07)} 0 {_f(cz - 0.01)}", COLOR["c0"]))
        else:
            vis = _visual(f'<cylinder radius="0.009" length="{_f(0.8 * b["b"])}"/>',
                          f"{_f(cx)} 0 {_f(cz)}", COLOR["vertebra"])
        out.append(_link(key, _inertial(b["mass"], b["inertia"], (cx, cz)) + vis))
        # Frame at the body's centre of mass (a massless link on a fixed joint).
        out.append(_link(f"{key}_cg"))
        out.append(_joint(f"{key}_cg_fixed", "fixed", key, f"{key}_cg", xyz=f"{_f(cx)} 0 {_f(cz)}"))
        for name, (body, x, z) in marks.items():  # landmark frames of this body (hn_pin.contact's geometry)
            if body == key:
                out.append(_link(name))
                out.append(_joint(f"{name}_fixed", "fixed", key, name, xyz=f"{_f(x)} 0 {_f(z)}"))
        if k + 1 < len(BODIES):
            upper = BODIES[k + 1]
            ux, uz = upper_joint(key, b, u2_x)
            rest = table[upper]["rest_angle"]
            out.append(_joint(NECK_JOINTS[k], "revolute", key, upper, xyz=f"{_f(ux)} 0 {_f(uz)}",
                              rpy=f"0 {_f(rest)} 0", axis="0 1 0"))
    out.append("</robot>\n")
    return "".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="exit 1 if urdf/hn50m.urdf differs from the table")
    args = ap.parse_args(argv)
    text = build(read_table())
    if args.check:
        if URDF.read_text() != text:
            print(f"{URDF} is out of date with {TABLE}: run python -m hn_pin.urdfgen", file=sys.stderr)
            return 1
        print(f"{URDF} is up to date")
        return 0
    URDF.write_text(text)
    print(f"wrote {URDF}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
