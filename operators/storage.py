# SPDX-License-Identifier: GPL-3.0-or-later
"""Contact pairs stored in the .blend (until the artist-tools storage lands).

The pairs of a hand live on the hand mesh object as one JSON ID property,
``obj["contact_edit_pairs"]`` = {"object": <object name>, "pairs": [...]}
(see ``contact_edit.pairing.ContactPair.to_dict``).  ID properties survive
save/reload, undo and append; nothing here keeps references to Blender data.
"""
import json

from ..contact_edit.errors import ContactEditError

KEY = "contact_edit_pairs"


def write_pairs(hand_obj, object_obj, pairs):
    hand_obj[KEY] = json.dumps({"object": object_obj.name, "pairs": [p.to_dict() for p in pairs]})


def has_pairs(hand_obj):
    return hand_obj is not None and KEY in hand_obj


def read_pairs(hand_obj, hand_mesh=None, object_mesh=None):
    """(object name, [ContactPair]) from a hand object; meshes default to the
    objects' current (world-space) data."""
    import bpy
    from ..contact_edit.pairing import ContactPair
    from .bridge import surface_mesh
    if not has_pairs(hand_obj):
        raise ContactEditError(f"{hand_obj.name} has no contact pairs: transfer patches or use "
                               "Contacts from Pose first")
    try:
        d = json.loads(hand_obj[KEY])
    except (TypeError, ValueError):
        raise ContactEditError(f"The contact pairs stored on {hand_obj.name} are damaged") from None
    obj = bpy.data.objects.get(d.get("object", ""))
    if obj is None:
        raise ContactEditError(f"The object {d.get('object')!r} the contacts were paired with is gone")
    hand_mesh = hand_mesh or surface_mesh(hand_obj, rest=True)
    object_mesh = object_mesh or surface_mesh(obj)
    return obj, [ContactPair.from_dict(p, hand_mesh, object_mesh) for p in d["pairs"]]
