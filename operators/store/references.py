# SPDX-License-Identifier: GPL-3.0-or-later
"""The regression references of ``contact_edit check`` stored in a .blend,
and their only writer.

One JSON string in an ID property of the scene, ``scene["contact_edit_references"]``::

    {"schema": 1,
     "tolerances": {"pose": 0.01, ...},          # per metric, set by ``check --update --tol-*``
     "sets": {"CE_Hand/CE_Mug": {...}, ...}}     # one :class:`Reference` per contact set

A contact set is the pairs between one hand (rig + skin) and one object as
stored on them, plus the solve settings; its reference is what solving it
from the rest pose gave when the reference was stored: the pose (per pose
bone: location channels in the bone's parent frame, armature units, and the
rotation as a unit quaternion w, x, y, z), the contact distance mean / max
and the penetration depth (scene units), the Ferrari-Canny quality, and the
solver settings used.  JSON (not an IDProperty tree) so a file written by a
newer schema is recognised and refused instead of half-read."""
import json
from dataclasses import asdict, dataclass, field

from ...contact_edit.errors import ContactEditError

KEY = "contact_edit_references"
SCHEMA = 1
METRICS = ("pose", "location", "distance_mean", "distance_max", "penetration", "quality")
TOLERANCES = ("pose", "location", "distance", "penetration", "quality")


@dataclass
class BonePose:
    """One pose bone as the solve left it: ``location`` (3,) in the bone's
    parent frame (armature units), ``rotation`` (4,) unit quaternion w, x, y, z
    (whatever the bone's rotation mode), ``mode`` its rotation mode."""
    location: list
    rotation: list
    mode: str = "XYZ"


@dataclass
class Reference:
    """The stored result of one contact set (see the module docstring).
    ``metrics``: name -> value for every name of :data:`METRICS` but the
    pose ones (metres / unitless); ``settings``: the Solve Grasp solver
    properties; ``pose``: bone name -> :class:`BonePose`; ``made``: who and
    when (ContactEdit and Blender versions, UTC time), for the report."""
    name: str
    skin: str
    armature: str
    object: str
    settings: dict
    metrics: dict
    pose: dict = field(default_factory=dict)
    made: dict = field(default_factory=dict)

    def to_json(self):
        d = asdict(self)
        d["pose"] = {b: asdict(p) for b, p in self.pose.items()}
        return d

    @classmethod
    def from_json(cls, d):
        try:
            pose = {b: BonePose(list(map(float, p["location"])), list(map(float, p["rotation"])),
                                str(p.get("mode", "XYZ"))) for b, p in d.get("pose", {}).items()}
            return cls(str(d["name"]), str(d["skin"]), str(d["armature"]), str(d["object"]),
                       dict(d["settings"]), {k: (None if v is None else float(v)) for k, v in d["metrics"].items()},
                       pose, dict(d.get("made", {})))
        except (KeyError, TypeError, ValueError) as e:
            raise ContactEditError(f"A stored check reference is damaged ({type(e).__name__}: {e}); "
                                   f"store it again with 'check --update --save'") from None


@dataclass
class References:
    """Everything ``check`` keeps in one scene: file tolerances (metric ->
    value, only the ones a user set) and the references by set name."""
    tolerances: dict = field(default_factory=dict)
    sets: dict = field(default_factory=dict)


def read(scene):
    """The :class:`References` stored on ``scene`` (empty when none)."""
    raw = scene.get(KEY)
    if raw is None:
        return References()
    try:
        d = json.loads(raw)
    except (TypeError, ValueError):
        raise ContactEditError(f"The check references stored in scene {scene.name!r} are not valid JSON; "
                               f"store them again with 'check --update --save'") from None
    schema = d.get("schema") if isinstance(d, dict) else None
    if not isinstance(schema, int) or schema > SCHEMA:
        raise ContactEditError(f"The check references in scene {scene.name!r} were stored by a newer "
                               f"ContactEdit (schema {schema}, this one reads {SCHEMA}): update ContactEdit")
    tol = {k: float(v) for k, v in d.get("tolerances", {}).items() if k in TOLERANCES}
    return References(tol, {n: Reference.from_json(r) for n, r in d.get("sets", {}).items()})


def write(scene, refs):
    """Store ``refs`` (:class:`References`) on ``scene``, replacing what was there."""
    bad = sorted(set(refs.tolerances) - set(TOLERANCES))
    if bad:
        raise ContactEditError(f"Unknown check tolerance {bad[0]!r}: use {', '.join(TOLERANCES)}")
    scene[KEY] = json.dumps({"schema": SCHEMA, "tolerances": dict(sorted(refs.tolerances.items())),
                             "sets": {n: r.to_json() for n, r in sorted(refs.sets.items())}}, indent=1)
