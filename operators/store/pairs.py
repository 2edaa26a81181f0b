# SPDX-License-Identifier: GPL-3.0-or-later
"""Pairing bookkeeping of stored patches: a paired patch's partner item on
the other object, linking and unlinking both sides, the pair indices left
after erasing points, and the solver's ContactPairs of a hand.  Every write
here keeps both sides consistent (each paired point points back at its
partner).  Re-exported by ``operators.store.patches``."""
import numpy as np

from ...contact_edit.errors import ContactEditError
from .lookup import find
from .reading import pair_indices, read


def _partner(item):
    other = item.paired_object
    if other is None or getattr(other, "contact_edit", None) is None:
        return None
    return find(other, item.paired_uid)[1]


def unpair(obj, item):
    it = _partner(item)
    if it is not None:
        it.paired_object = None
        it.paired_uid = -1
        it.points.foreach_set("pair_index", np.full(len(it.points), -1, np.int32))
    item.paired_object = None
    item.paired_uid = -1
    item.points.foreach_set("pair_index", np.full(len(item.points), -1, np.int32))


def _link(a_obj, a_item, a_pairs, b_obj, b_item, b_pairs):
    a_item.points.foreach_set("pair_index", np.asarray(a_pairs, np.int32))
    b_item.points.foreach_set("pair_index", np.asarray(b_pairs, np.int32))
    a_item.paired_object, a_item.paired_uid = b_obj, b_item.uid
    b_item.paired_object, b_item.paired_uid = a_obj, a_item.uid
    b_item.color = a_item.color


def erased_pairs(pairs, keep, theirs):
    """Pair indices of both sides after erasing the points of one side where
    ``keep`` is False: ``pairs`` (n,) this side's stored pair indices (-1
    none), ``theirs`` the partner's.  Returns (mine (keep.sum(),), theirs
    (len(theirs),)) int64: pairs to erased points are dropped, the others
    renumbered, and a pair holds only when both sides point at each other."""
    keep = np.asarray(keep, bool)
    renumber = np.full(len(keep), -1, np.int64)
    renumber[keep] = np.arange(int(keep.sum()))
    mine = np.asarray(pairs, np.int64)[keep]
    theirs = np.asarray(theirs, np.int64)
    ok = (theirs >= 0) & (theirs < len(keep))
    theirs = np.where(ok, renumber[np.where(ok, theirs, 0)], -1)
    mine = np.where((mine >= 0) & (mine < len(theirs)), mine, -1)
    # a pair holds only when both sides point at each other
    back = np.full(len(mine), -1, np.int64)
    sel = np.flatnonzero(mine >= 0)
    back[sel] = theirs[mine[sel]]
    mine = np.where(back == np.arange(len(mine)), mine, -1)
    theirs_ok = np.full(len(theirs), -1, np.int64)
    theirs_ok[mine[mine >= 0]] = np.flatnonzero(mine >= 0)
    return mine, theirs_ok


def paired_objects(hand_obj):
    """The objects ``hand_obj``'s patches are paired with, by name."""
    return sorted({it.paired_object.name for it in hand_obj.contact_edit.patches
                   if it.paired_object is not None})


def contact_pairs(hand_obj, target=None):
    """ContactPairs of every paired patch on ``hand_obj`` (for the solver):
    (object, [ContactPair]).  ``target``: only the pairs with that object
    (needed when the hand is paired with several objects: one is solved at
    a time)."""
    from ...contact_edit.pairing import ContactPair
    pairs = []
    objects = paired_objects(hand_obj)
    if target is None and len(objects) > 1:
        raise ContactEditError(f"{hand_obj.name}'s patches are paired with {len(objects)} objects "
                               f"({', '.join(objects)}): choose the one to solve (the Object field of the "
                               "Grasp panel, or the operator's object)")
    if target is not None and target.name not in objects:
        raise ContactEditError(f"{hand_obj.name} has no patches paired with {target.name}"
                               + (f" (it is paired with {', '.join(objects)})" if objects else ""))
    for item in hand_obj.contact_edit.patches:
        other = item.paired_object
        if other is None or (target is not None and other != target):
            continue
        target = other
        _, oit = find(other, item.paired_uid)
        if oit is None:
            continue
        hp, op = read(hand_obj, item), read(other, oit)
        pi = pair_indices(item)
        ok = np.flatnonzero(pi >= 0)
        pairs.append(ContactPair(item.name, hp, op, (ok, pi[ok])))
    if not pairs:
        raise ContactEditError(f"{hand_obj.name} has no paired patches: transfer some onto the object")
    return target, pairs
