"""Head-chest contact: the chin meets the chest in large flexion (a force element of hn_pin.forces).

Geometry (the model's landmarks, urdf/hn50m.toml [landmarks], frames of the URDF): a sphere of radius
``chin_radius`` centred at the head's frame ``chin`` (the bone of the chin; the radius adds the symphysis and
the soft tissue in front of it), and the surface it meets on T1, two segments in the sagittal plane: the
chest, from T1's frame ``sternum_top`` (the skin over the jugular notch) down to ``sternum_bottom`` (over the
upper sternum), and the front of the neck's root, from ``sternum_top`` up to ``neck_front`` (without it a chin
that comes down onto the notch from above slips over the chest's top end into the neck). With C the chin's
centre and P the point of a segment nearest to it, both in the T1 frame, that segment's penetration is
delta = chin_radius - |C - P| and its normal n = (C - P) / |C - P| points from the surface to the chin. Each
segment is its own element of the law below, and their forces add: where the chin sits in the notch between
them, both push (the notch is concave), and the force stays continuous wherever the chin moves.

Law (Hunt K.H., Crossley F.R.E. 1975, J Appl Mech 42:440: a Hertzian spring with a damping that vanishes
with the penetration, so the force is continuous at first contact and never pulls):

    F = max(0, (k delta^p + k_b <delta - s>^p) (1 + d delta_dot)),   delta > 0; 0 apart,

k the stiffness (N/m^p), p the exponent (1.5: Hertz's sphere on a flat), d the damping (s/m; 1.5 alpha in
Hunt and Crossley's notation, e ~ 1 - alpha v at an impact speed v). The second term is the bone stage:
once the penetration passes the soft tissue's thickness s (m), the chin's and the chest's soft tissue is
compressed flat and the mandible bears on the manubrium through what is left of it, a stiffness k_b
(N/m^p) more (<x> = max(x, 0); k_b = 0, the default of a [contact] table without it: no such stage). For
p > 1 the force is C1 through delta = s. The force acts on the head along n through C (so its moment about
any joint is that of the force at the contact point); its generalised forces are J_C^T F n, and the chest's
reaction goes to T1, whose motion is prescribed. The conservative part stores
(k delta^(p + 1) + k_b <delta - s>^(p + 1)) / (p + 1) (J) per segment. Units SI.

Whether the element acts is the case's choice (``[case] chin_chest_contact``: on for whole-body subjects, off
for isolated head-neck specimens, by default from the case's subjects: hn_pin.cases.contact_by_default,
docs/cases.md); its law is the parameter set's ``[contact]`` section.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import ParamError, check_keys, check_lower_bounds, field, load_toml, quantity

__all__ = ["CONTACT_KEYS", "Contact", "load_contact", "load_contact_file"]

#: Keys of a [contact] section: (key, unit) of its quantities, besides model = "hunt_crossley".
CONTACT_KEYS = (("chin_radius", "m"), ("stiffness", "N/m^1.5"), ("exponent", "1"), ("damping", "s/m"))
#: The bone stage's keys: optional, both or neither (without them, no bone stage).
BONE_KEYS = (("tissue_thickness", "m"), ("bone_stiffness", "N/m^1.5"))
MODELS = ("hunt_crossley",)
#: (key, lower bound, strict) of each quantity of a contact law.
BOUNDS = (("chin_radius", 0.0, True), ("stiffness", 0.0, True), ("exponent", 1.0, False), ("damping", 0.0, False),
          ("tissue_thickness", 0.0, True), ("bone_stiffness", 0.0, False))


@dataclass(frozen=True)
class Contact:
    """The head-chest contact law: chin_radius (m), stiffness k (N/m^exponent), exponent p (1), damping d
    (s/m), the bone stage's tissue_thickness s (m) and bone_stiffness k_b (N/m^exponent; 0: none); source
    names the file it came from."""

    chin_radius: float
    stiffness: float
    exponent: float = 1.5
    damping: float = 0.0
    source: str = ""
    tissue_thickness: float = 0.02
    bone_stiffness: float = 0.0

    def __post_init__(self):
        check_lower_bounds(self, BOUNDS, "Contact")

    def force(self, delta, delta_dot):
        """Normal force (N) at penetration delta (m) and its rate (m/s), arrays broadcast: 0 apart."""
        delta, delta_dot = np.asarray(delta, float), np.asarray(delta_dot, float)
        inside = delta > 0
        d = np.where(inside, delta, 0.0)
        spring = self.stiffness * d ** self.exponent + self.bone_stiffness * self._bone(d) ** self.exponent
        return np.where(inside, np.maximum(0.0, spring * (1.0 + self.damping * delta_dot)), 0.0)

    def energy(self, delta):
        """The elastic (conservative) part's energy (J) at penetration delta (m):
        (k delta^(p+1) + k_b <delta - s>^(p+1)) / (p+1)."""
        d = np.maximum(np.asarray(delta, float), 0.0)
        return (self.stiffness * d ** (self.exponent + 1.0)
                + self.bone_stiffness * self._bone(d) ** (self.exponent + 1.0)) / (self.exponent + 1.0)

    def _bone(self, d):
        """The penetration beyond the soft tissue, <d - s> (m)."""
        return np.maximum(d - self.tissue_thickness, 0.0)


def load_contact(table, file) -> Contact:
    """A [contact] section: model = "hunt_crossley" and every quantity of :data:`CONTACT_KEYS` as
    { value, unit, source }; an unknown key, a wrong unit or a non-physical value is a ParamError naming the
    file and the key."""
    if not isinstance(table, dict):
        raise ParamError(f"{file}: [contact]: expected a table")
    check_keys(table, ("model",) + tuple(k for k, _ in CONTACT_KEYS + BONE_KEYS), file, "contact")
    model = field(table, "model", file, "contact")
    if model not in MODELS:
        raise ParamError(f"{file}: [contact] model: unknown model {model!r}; expected one of {', '.join(MODELS)}")
    given = [k for k, _ in BONE_KEYS if k in table]
    if len(given) == 1:
        raise ParamError(f"{file}: [contact] {given[0]}: the bone stage needs both tissue_thickness (m) and "
                         "bone_stiffness (N/m^1.5), or neither")
    keys = CONTACT_KEYS + (BONE_KEYS if given else ())
    v = {k: quantity(table, k, u, file, "contact") for k, u in keys}
    for key, lo, strict in BOUNDS:
        if key in v and not (v[key] > lo if strict else v[key] >= lo):
            raise ParamError(f"{file}: [contact] {key}: value {v[key]} must be {'>' if strict else '>='} {lo:g} "
                             f"({dict(keys)[key]})")
    return Contact(v["chin_radius"], v["stiffness"], v["exponent"], v["damping"], str(file),
                   **{k: v[k] for k, _ in BONE_KEYS if k in v})


def load_contact_file(file, named_by=None) -> Contact:
    """The contact law of a file holding a [contact] section and nothing else (`named_by`: the parameter
    file that names it, for the message of a file without the section)."""
    doc = load_toml(file)
    check_keys(doc, ("contact",), file, "top level", "section")
    if "contact" not in doc:
        raise ParamError(f"{file}: [contact]: missing section" + (f" (the contact law named by {named_by})"
                                                                  if named_by is not None else ""))
    return load_contact(doc["contact"], file)
