# SPDX-License-Identifier: GPL-3.0-or-later
"""Finding stored patches (operators/store/props.py) on an object: by uid, by
index or an index list typed by the artist, and the groups they belong to.
Read-only; re-exported by ``operators.store.patches``."""
from ...contact_edit.errors import ContactEditError


def find(obj, uid):
    for i, it in enumerate(obj.contact_edit.patches):
        if it.uid == uid:
            return i, it
    return -1, None


def item_at(obj, index):
    patches = obj.contact_edit.patches
    if not len(patches):
        raise ContactEditError(f"{obj.name} has no contact patches: paint or make one first")
    if index < 0:
        index = obj.contact_edit.active_index
    if not 0 <= index < len(patches):
        raise ContactEditError(f"{obj.name} has no patch {index} (it has {len(patches)})")
    return patches[index]


def indices(obj, spec):
    """Patch indices from '' (active), 'all', or '0,2,3'."""
    n = len(obj.contact_edit.patches)
    if not n:
        raise ContactEditError(f"{obj.name} has no contact patches")
    if spec.strip() == "":
        return [obj.contact_edit.active_index]
    if spec.strip().lower() == "all":
        return list(range(n))
    try:
        out = [int(x) for x in spec.split(",") if x.strip()]
    except ValueError:
        raise ContactEditError(f"Patch indices must be numbers separated by commas, got {spec!r}") from None
    bad = [i for i in out if not 0 <= i < n]
    if bad:
        raise ContactEditError(f"{obj.name} has no patch {bad[0]} (it has {n})")
    return out


def group_members(g):
    return [int(x) for x in g.members.split(",") if x.strip()]


def group_of(obj, item):
    """Members (items, lead first) of the group holding ``item``, or [item]."""
    for g in obj.contact_edit.groups:
        ids = group_members(g)
        if item.uid in ids:
            found = [find(obj, u)[1] for u in ids]
            return [it for it in found if it is not None]
    return [item]


def has_pairs(obj):
    return obj is not None and obj.type == "MESH" and any(
        it.paired_object is not None for it in obj.contact_edit.patches)
