"""Load the head-neck chain from its URDF, check it is physical, and give its reference posture.

Conventions (every module): SI units; ground frame x anterior, y left, z up; rotations about +y, positive =
flexion (nose down). The configuration q = [x, z, pitch of T1, then the 8 neck joints from T1-C7 up to C1-C0];
a neck joint angle is the rotation from the seed's neutral (Table 1) posture, so q_neck = 0 is that posture.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import UserError
from .io import note_input
from .names import BASE_JOINTS, BODIES, GRAVITY, NECK_JOINTS

#: Optional frames of the model: hn_pin.contact's landmarks (urdf/hn50m.toml [landmarks]).
LANDMARKS = ("chin", "sternum_top", "sternum_bottom", "neck_front")
from .resources import path as _resource

#: The model file shipped with hn-pin (urdf/hn50m.urdf in the repository; found by hn_pin.resources).
DEFAULT_URDF = _resource("hn50m.urdf")


class ModelError(UserError):
    """A model file that cannot describe the head-neck chain; the message names the file and element."""


def _floats(text: str | None, n: int, where: str) -> np.ndarray:
    try:
        vals = np.array([float(s) for s in (text or "").split()])
    except ValueError:
        raise ModelError(f"{where}: expected {n} finite numbers, got {text!r}") from None
    if vals.size != n or not np.all(np.isfinite(vals)):
        raise ModelError(f"{where}: expected {n} finite numbers, got {text!r}")
    return vals


def check_urdf(path: Path) -> None:
    """Reject a URDF that parsers accept but physics does not: missing links, a non-positive mass, an inertia
    that is not positive definite or breaks the triangle inequality, neck joints not revolute about +y."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise ModelError(f"{path}: no such URDF file") from None
    except ET.ParseError as exc:
        raise ModelError(f"{path}: malformed XML ({exc})") from None
    links = {ln.get("name"): ln for ln in root.iter("link")}
    joints = {j.get("name"): j for j in root.iter("joint")}
    for j in joints.values():
        for end in ("parent", "child"):
            el = j.find(end)
            name = el.get("link") if el is not None else None
            if name not in links:
                raise ModelError(f"{path}: joint '{j.get('name')}' {end} link '{name}' is not defined")
    for name in BODIES:
        if name not in links:
            raise ModelError(f"{path}: link '{name}' missing; the chain needs links {BODIES}")
        inertial = links[name].find("inertial")
        if inertial is None:
            raise ModelError(f"{path}: link '{name}' has no <inertial>")
        m_el, i_el = inertial.find("mass"), inertial.find("inertia")
        if m_el is None or i_el is None:
            raise ModelError(f"{path}: link '{name}' <inertial> needs <mass> and <inertia>")
        mass = _floats(m_el.get("value"), 1, f"{path}: link '{name}' mass")[0]
        if mass <= 0:
            raise ModelError(f"{path}: link '{name}' mass = {mass} kg; expected > 0")
        keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        v = dict(zip(keys, (_floats(i_el.get(k), 1, f"{path}: link '{name}' inertia {k}")[0] for k in keys)))
        inertia = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                            [v["ixz"], v["iyz"], v["izz"]]])
        principal = np.linalg.eigvalsh(inertia)
        if principal[0] <= 0:
            raise ModelError(f"{path}: link '{name}' inertia is not positive definite "
                             f"(principal moments {principal} kg m^2)")
        a, b, c = principal
        if a + b < c * (1 - 1e-9):
            raise ModelError(f"{path}: link '{name}' inertia breaks the triangle inequality "
                             f"({a:.3g} + {b:.3g} < {c:.3g} kg m^2): no rigid body has it")
    expect = {BASE_JOINTS[0]: ("prismatic", (1, 0, 0)), BASE_JOINTS[1]: ("prismatic", (0, 0, 1)),
              BASE_JOINTS[2]: ("revolute", (0, 1, 0))}
    expect.update({n: ("revolute", (0, 1, 0)) for n in NECK_JOINTS})
    for name, (jtype, axis) in expect.items():
        j = joints.get(name)
        if j is None:
            raise ModelError(f"{path}: joint '{name}' missing; the chain needs joints {tuple(expect)}")
        if j.get("type") != jtype:
            raise ModelError(f"{path}: joint '{name}' is '{j.get('type')}'; expected '{jtype}'")
        ax_el = j.find("axis")
        ax = _floats(ax_el.get("xyz") if ax_el is not None else "1 0 0", 3, f"{path}: joint '{name}' axis")
        if not np.allclose(ax, axis):
            raise ModelError(f"{path}: joint '{name}' axis {tuple(ax.tolist())}; expected {axis} (sagittal model)")


@dataclass
class HeadNeck:
    """The Pinocchio model of the chain and the indices every other module needs."""

    model: pin.Model
    urdf: Path
    nb: int = 3                       # base (T1) coordinates: x, z, pitch
    frames: dict = field(default_factory=dict)  # name -> frame id
    joint_ids: dict = field(default_factory=dict)  # neck joint name -> Pinocchio joint id
    #: None for hn-pin's chain (one rotation per joint); for hn_pin.translation's variant, per level (torso
    #: to head) the neck-block coordinate indices (x, z, rotation) of its two prismatic joints and rotation.
    levels: tuple | None = None

    @property
    def nn(self) -> int:
        """Number of neck joints (8)."""
        return self.model.nv - self.nb

    def data(self) -> pin.Data:
        return self.model.createData()

    def reference_posture(self, t1_pitch: float = 0.0) -> np.ndarray:
        """q of the seed's neutral posture with T1 pitched by t1_pitch (rad, flexion positive), T1 at the origin."""
        q = pin.neutral(self.model)
        q[2] = t1_pitch
        return q


def load_model(urdf: Path | str = DEFAULT_URDF) -> HeadNeck:
    """Check and load the chain. Gravity is -z (9.80665 m/s^2)."""
    urdf = Path(urdf)
    check_urdf(urdf)
    note_input(urdf)          # an output must never replace the model it ran (hn_pin.io.check_output_path)
    try:
        model = pin.buildModelFromUrdf(str(urdf))
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f"{urdf}: Pinocchio could not build the model ({exc})") from None
    model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
    names = list(model.names)[1:]
    expected = list(BASE_JOINTS + NECK_JOINTS)
    if names != expected or model.nq != model.nv:
        raise ModelError(f"{urdf}: joints in tree order {names}; expected {expected}, one coordinate each")
    frames = {}
    for name in ("t1", "t1_cg", "c0", "c0_cg") + tuple(f"c{i}_cg" for i in range(1, 8)):
        if not model.existFrame(name):
            raise ModelError(f"{urdf}: frame '{name}' missing")
        frames[name] = model.getFrameId(name)
    frames["oc"] = model.getFrameId(NECK_JOINTS[-1])  # the joint frame at the occipital condyles
    for name in LANDMARKS:  # optional: the head-chest contact's geometry (hn_pin.contact)
        if model.existFrame(name):
            frames[name] = model.getFrameId(name)
    frames["head_cg"] = frames["c0_cg"]
    joint_ids = {n: model.getJointId(n) for n in NECK_JOINTS}
    return HeadNeck(model=model, urdf=urdf, frames=frames, joint_ids=joint_ids)
