# SPDX-License-Identifier: GPL-3.0-or-later
"""Hand-design candidates of the design study (thesis 8.1, Fig. 8.2).

Parametric variants of the default procedural hand (``assets/hand.py``),
each a :class:`~assets.hand.HandSpec`:

* ``default`` — the default hand (the *reference*: the study's hand-side
  contacts are painted on it);
* ``thumb_distal`` — the thumb's CMC joint moved 2.4 cm toward the
  knuckles and 1 cm out to the radial side, its rest direction turned
  further out of the palm (a thumb placed like a robot hand's, Fig. 8.2);
* ``four_finger`` — no little finger, the other three fingers as they are
  (finger count 4 vs 5);
* ``long_fingers`` — every phalanx (thumb included) 1.25 x as long.

Same frame and units as the default hand: metres, the wrist at the origin
(plus ``location``), fingers along +Y, the palm facing -Z, the thumb on -X.
Bone names follow the default hand (``thumb.01`` ... ``little.03`` under
``wrist``), so the atlas pairs fingers by name.
"""
from dataclasses import replace

import numpy as np

from .hand import HandSpec

CANDIDATES = ("default", "thumb_distal", "four_finger", "long_fingers")
COLORS = {"default": (0.80, 0.58, 0.47), "thumb_distal": (0.55, 0.70, 0.52),
          "four_finger": (0.55, 0.62, 0.80), "long_fingers": (0.78, 0.62, 0.82)}
THUMB_SHIFT = (-0.010, 0.024, 0.0)      # metres, thumb_distal's CMC offset
THUMB_DIRECTION = (-0.75, 0.62, -0.22)  # thumb_distal's rest direction of the first phalanx
LENGTH_SCALE = 1.25                      # long_fingers' phalanx length ratio


def candidate_spec(name):
    """The HandSpec of candidate ``name`` (one of :data:`CANDIDATES`)."""
    base = HandSpec()
    if name == "default":
        return base
    if name == "thumb_distal":
        t = base.thumb
        return replace(base, thumb=replace(t, base=tuple(np.add(t.base, THUMB_SHIFT)), direction=THUMB_DIRECTION))
    if name == "four_finger":
        return replace(base, fingers=[f for f in base.fingers if f.name != "little"])
    if name == "long_fingers":
        def longer(f):
            return replace(f, lengths=tuple(LENGTH_SCALE * np.asarray(f.lengths)))
        return replace(base, fingers=[longer(f) for f in base.fingers], thumb=longer(base.thumb))
    raise ValueError(f"unknown hand candidate {name!r}; known: {CANDIDATES}")


def object_names(name):
    """(armature, skin) object names of candidate ``name`` (the armature's
    name is the candidate's name in the study)."""
    return name, f"{name} skin"


def build_candidate(bpy, name, location=(0.0, 0.0, 0.0), collection=None):
    """Build candidate ``name`` in the current file: (armature, skinned
    mesh), both linked to ``collection`` (default the scene's)."""
    from contact_edit_ext import contact_edit as core
    from . import build
    arm_name, skin_name = object_names(name)
    arm, ob, _ = build.build_hand(bpy, core, candidate_spec(name), name=skin_name, arm_name=arm_name,
                                  color=COLORS[name])
    if collection is not None:
        for o in (arm, ob):
            for c in list(o.users_collection):
                c.objects.unlink(o)
            collection.objects.link(o)
    arm.location = location
    bpy.context.view_layer.update()
    return arm, ob
