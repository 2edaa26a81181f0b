# SPDX-License-Identifier: GPL-3.0-or-later
"""Keep patch F-curves on their patch when patches are deleted or reordered.

Blender addresses a patch channel by index
(``contact_edit.patches[3].anim_rotation``), so deleting patch 3 would hand
its keys to the patch that moves into slot 3.  :func:`on_remove` (called by
``operators.store.patches.remove``) deletes the removed patch's curves and
shifts the higher indices down; :func:`reorder` applies any permutation.
Works on the object's assigned action with both F-curve APIs (legacy
``action.fcurves``, Blender 4.2-4.3; layered actions, 4.4+: the channelbag
of the object's slot).  Drivers and NLA strips' actions are not remapped.
"""
from .channels import PREFIX, patch_index


def _bags(obj):
    """The F-curve collections of ``obj``'s assigned action (the object's
    slot's channelbags in layered actions, ``action.fcurves`` before)."""
    ad = obj.animation_data
    action = ad.action if ad is not None else None
    if action is None:
        return []
    if hasattr(action, "layers"):
        slot = getattr(ad, "action_slot", None)
        bags = [bag for layer in action.layers for strip in layer.strips for bag in strip.channelbags
                if slot is None or bag.slot == slot]
        if bags or not hasattr(action, "fcurves"):
            return [bag.fcurves for bag in bags]
    return [action.fcurves]


def object_fcurves(obj):
    """Every F-curve of ``obj``'s assigned action (both APIs)."""
    return [fc for curves in _bags(obj) for fc in curves]


def _path(index, tail):
    return f"{PREFIX}{index}].{tail}"


def remap(obj, mapping):
    """Move every patch-channel F-curve of ``obj`` from patch index ``i`` to
    ``mapping[i]`` (``None`` deletes the curve; indices missing from the
    mapping stay).  Returns (moved, deleted) counts."""
    moved = deleted = 0
    staged = []
    for curves in _bags(obj):
        for fc in list(curves):
            hit = patch_index(fc.data_path)
            if hit is None or hit[0] not in mapping:
                continue
            new = mapping[hit[0]]
            if new is None:
                curves.remove(fc)
                deleted += 1
            elif new != hit[0]:
                # through a temporary path: a permutation never collides with a curve not yet moved
                fc.data_path = _path(f"~{new}", hit[1])
                staged.append(fc)
    for fc in staged:
        fc.data_path = fc.data_path.replace(f"{PREFIX}~", PREFIX, 1)
        moved += 1
    return moved, deleted


def on_remove(obj, index, count):
    """Patch ``index`` was removed from ``count`` patches: drop its curves,
    shift those of the patches after it down by one."""
    mapping = {index: None}
    mapping.update({i: i - 1 for i in range(index + 1, count)})
    return remap(obj, mapping)


def reorder(obj, order):
    """The patches were reordered so new slot ``j`` holds old patch
    ``order[j]``: move the curves with them."""
    return remap(obj, {int(old): j for j, old in enumerate(order)})
