"""Names shared by the model file, the parameter files, the cases and the outputs (one source of truth).

Joints are listed from the torso up. Each joint rotates the upper body relative to the lower one about +y
(y to the subject's left); positive = flexion (the upper body's top moves anteriorly, nose down).

One spinal level has four spellings, all derived from :data:`LEVELS`: the joint (``c3_c2``, upper body
first, as the URDF names it), the anatomical level (``C2-C3``, as the segment tests name it), the
ISO-MME fine-location code (``C3C2``) and the case-file spelling (``c2_c3``, as validation cases name a
segmental angle, e.g. ``c2_c3_angle``).
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["BASE_JOINTS", "BODIES", "GRAVITY", "JOINT_LEVEL", "LEVELS", "LEVEL_CODE", "MUSCLE_MODES", "MUSCLE_MODE_BY_SUBJECT",
           "NECK_JOINTS", "Level", "level"]


@dataclass(frozen=True)
class Level:
    """One intervertebral joint: `upper` and `lower` are the body names (``c2``, ``c3``; ``c0`` the head,
    ``t1`` the torso)."""

    upper: str
    lower: str

    @property
    def joint(self) -> str:
        """The URDF joint name, lower body first: ``c3_c2``."""
        return f"{self.lower}_{self.upper}"

    @property
    def anatomical(self) -> str:
        """The level as segment tests name it, cranial body first: ``C2-C3``."""
        return f"{self.upper.upper()}-{self.lower.upper()}"

    @property
    def code(self) -> str:
        """The 4-character ISO-MME fine location: ``C3C2``."""
        return f"{self.lower.upper()}{self.upper.upper()}"

    @property
    def case(self) -> str:
        """The case-file spelling, cranial body first: ``c2_c3``."""
        return f"{self.upper}_{self.lower}"


#: m/s^2, standard gravity (ISO 80000-3): the model's gravity (-z) and the g of every criterion.
GRAVITY = 9.80665

#: The bodies of the chain, torso to head (T1, C7 ... C1, C0 = the head).
BODIES = ("t1", "c7", "c6", "c5", "c4", "c3", "c2", "c1", "c0")

#: The eight intervertebral levels, torso to head: C7-T1 ... C0-C1 (C0-C1 is the occipital condyles, OC).
LEVELS = tuple(Level(upper, lower) for lower, upper in zip(BODIES[:-1], BODIES[1:]))

#: The eight intervertebral joints, torso to head: t1_c7 ... c1_c0.
NECK_JOINTS = tuple(lv.joint for lv in LEVELS)

#: The planar joints that carry the prescribed T1 motion: x anterior, z up, pitch about +y.
BASE_JOINTS = ("t1_x", "t1_z", "t1_pitch")

#: joint name -> anatomical level (``"c3_c2": "C2-C3"``).
JOINT_LEVEL = {lv.joint: lv.anatomical for lv in LEVELS}

#: joint name -> ISO-MME fine-location code (``"c3_c2": "C3C2"``).
LEVEL_CODE = {lv.joint: lv.code for lv in LEVELS}


def level(name: str) -> Level:
    """The level spelled `name` in any of its four spellings (``c3_c2``, ``C2-C3``, ``C3C2``, ``c2_c3``)."""
    for lv in LEVELS:
        if name in (lv.joint, lv.anatomical, lv.code, lv.case):
            return lv
    raise KeyError(f"no spinal level {name!r}; expected e.g. "
                   f"{LEVELS[5].joint!r}, {LEVELS[5].anatomical!r}, {LEVELS[5].code!r} or {LEVELS[5].case!r}")


#: How a parameter set's Hill muscles act in a run (a case's ``[case] muscles``; hn_pin.muscles): "active"
#: (tone and reflexes), "passive" (activation 0: retained muscles of a PMHS, their passive fibre force only),
#: "none" (ligamentous: no muscles).
MUSCLE_MODES = ("active", "passive", "none")
#: [case] muscles' default by subject.
MUSCLE_MODE_BY_SUBJECT = {"volunteer": "active", "pmhs": "passive"}
