# SPDX-License-Identifier: GPL-3.0-or-later
"""The only writer of stored patches and pairs (operators/store/props.py).

Reading gives core objects: ``read(obj, item)`` rebuilds the AEPatch on the
object's rest SurfaceMesh (object space; a patch whose fingerprint no longer
matches raises a ContactEditError that says Re-project).  Every change —
new patches, edits, erasing points, transfers, pairing, groups, deletion,
re-projection — goes through a function here, which keeps both sides of a
pairing consistent.  Functions compute everything that can fail before they
write anything, so a ContactEditError leaves the stored data as it was.

Lookup lives in ``lookup``, reading in ``reading``, the pairing bookkeeping
in ``pairs`` (all re-exported here, so ``patches.<name>`` keeps working);
this module holds the writers.
"""
import json

import numpy as np

from ...contact_edit.errors import ContactEditError
from ..bridge.surfaces import surface  # noqa: F401  (patches.surface: the rest mesh)
from .lookup import (find, group_members, group_of, has_pairs, indices,  # noqa: F401
                     item_at)
from .pairs import _link, _partner, contact_pairs, erased_pairs, paired_objects, unpair  # noqa: F401
from .reading import (_damaged, _get, _set_flags, check_current, is_stale,  # noqa: F401
                      missed, pair_indices, positions, read, read_group, surface_points)


# ---------------------------------------------------------------- writing
def _flags_of(patch, n, item):
    """(missed (n,) bool, pack_error (n,) float32) of a core patch; a core
    without per-point flags keeps the item's stored ones (same point count:
    an edit), else zeros."""
    m = getattr(patch, "missed", None)
    e = getattr(patch, "pack_error", None)
    if m is None and len(item.points) == n:
        m = _get(item, "missed", bool)
    if e is None and len(item.points) == n:
        e = _get(item, "pack_error", np.float32).astype(float)
    m = np.zeros(n, bool) if m is None or len(m) != n else np.asarray(m, bool)
    e = np.zeros(n) if e is None or len(e) != n else np.nan_to_num(np.asarray(e, float), nan=0.0,
                                                                    posinf=1e30)
    return m, e.astype(np.float32)


def write(obj, item, patch, pairs=None, points=None, positions=None):
    """Store ``patch`` (an AEPatch on ``obj``'s rest mesh) into ``item`` with
    its reconstructed surface ``points`` (computed here unless given: callers
    writing several patches reconstruct them all first, so a failure writes
    nothing); ``pairs``: paired point index per point (-1 none; default none).
    The patch's per-point flags (``missed``, ``pack_error``) are stored too.
    ``positions`` (n, 3): the rest positions to store as they are (a dataset
    import writes back exactly what was exported) instead of computing them."""
    f, b = patch.reconstruct() if points is None else points
    P = patch.mesh.positions(f, b) if positions is None else np.asarray(positions, float).reshape(-1, 3)
    n = patch.count
    pr = np.full(n, -1, np.int32) if pairs is None else np.asarray(pairs, np.int32)
    if len(pr) != n:
        raise ContactEditError(f"{item.name}: {len(pr)} pair indices for {n} points")
    flags, err = _flags_of(patch, n, item)
    axis_co = json.dumps(np.round(patch.mesh.positions(*patch.axis_points()), 9).tolist())
    pts = item.points
    if len(pts) != n:
        pts.clear()
        for _ in range(n):                 # CollectionProperty.add() adds one item
            pts.add()
    pts.foreach_set("axis_index", patch.point_axis.astype(np.int32))
    pts.foreach_set("r", patch.point_r.astype(np.float32))
    pts.foreach_set("theta", patch.point_theta.astype(np.float32))
    pts.foreach_set("co", P.astype(np.float32).ravel())
    pts.foreach_set("face", np.asarray(f, np.int32))
    pts.foreach_set("bary", np.asarray(b, np.float32).ravel())
    pts.foreach_set("pair_index", pr)
    pts.foreach_set("missed", flags)
    pts.foreach_set("pack_error", err)
    item.axis_json = json.dumps(patch.axis.to_dict())
    item.axis_co = axis_co
    item.fingerprint = patch.mesh.fingerprint
    item.model = "AE"
    return P


def new_item(obj, name):
    from .props import PALETTE
    data = obj.contact_edit
    item = data.patches.add()
    item.uid = data.next_uid
    data.next_uid += 1
    item.name = _unique(data, name)
    item.color = PALETTE[(item.uid - 1) % len(PALETTE)]
    data.active_index = len(data.patches) - 1
    return item


def add_patch(obj, patch, name=None, color=None, pairs=None, points=None, positions=None):
    """A new stored patch holding ``patch``; returns the item."""
    item = new_item(obj, name or patch.name)
    write(obj, item, patch, pairs, points, positions)
    if color is not None:
        item.color = tuple(color)
    return item


def _unique(data, name):
    names = {p.name for p in data.patches}
    if name not in names:
        return name
    i = 1
    while f"{name}.{i:03d}" in names:
        i += 1
    return f"{name}.{i:03d}"


def edit(obj, index, fn):
    """Apply ``fn(patch_or_group)`` to the patch at ``index`` (its whole group
    when grouped) and store the result; pairings survive (point order is
    kept)."""
    members, core = read_group(obj, item_at(obj, index))
    fn(core)
    store_edited(obj, members, core)
    return core


def store_edited(obj, members, core):
    """Write an edited AEPatch / PatchGroup back to its member items."""
    out = [core] if len(members) == 1 else core.ungroup()
    points = [p.reconstruct() for p in out]
    for it, p, pts in zip(members, out, points):
        write(obj, it, p, pairs=pair_indices(it), points=pts)


def replace_points(obj, item, patch, keep):
    """Store ``patch`` in ``item`` after erasing the points where ``keep``
    is False (``patch`` holds the kept points, in order): the partner's
    pairs to erased points are dropped and the others renumbered."""
    keep = np.asarray(keep, bool)
    pairs = pair_indices(item)
    if len(keep) != len(pairs) or patch.count != int(keep.sum()):
        raise ContactEditError(f"{item.name}: erasing needs one keep flag per stored point")
    partner = _partner(item)
    if partner is None:
        write(obj, item, patch, pairs=np.full(int(keep.sum()), -1))
        return
    mine, theirs = erased_pairs(pairs, keep, pair_indices(partner))
    write(obj, item, patch, pairs=mine)
    partner.points.foreach_set("pair_index", theirs.astype(np.int32))


def remove(obj, index):
    """Delete a patch; its partner loses the pairing."""
    from ..animation import remap as animation_remap
    data = obj.contact_edit
    item = data.patches[index]
    unpair(obj, item)
    uid = item.uid
    data.patches.remove(index)
    animation_remap.on_remove(obj, index, len(data.patches) + 1)   # its keys go, later ones shift down
    for g in list(data.groups):
        g.members = ",".join(str(u) for u in group_members(g) if u != uid)
    for gi in reversed(range(len(data.groups))):
        if len(group_members(data.groups[gi])) < 2:
            data.groups.remove(gi)
    data.active_index = min(data.active_index, len(data.patches) - 1)


def add_group(obj, uids, name=None):
    for g in obj.contact_edit.groups:
        if set(group_members(g)) & set(uids):
            raise ContactEditError("A patch is already in a group: ungroup it first")
    g = obj.contact_edit.groups.add()
    g.name = name or f"Group {len(obj.contact_edit.groups)}"
    g.members = ",".join(map(str, uids))
    return g


def remove_group_of(obj, item):
    for gi, g in enumerate(obj.contact_edit.groups):
        if item.uid in group_members(g):
            obj.contact_edit.groups.remove(gi)
            return
    raise ContactEditError(f"{item.name} is not in a group")


# ---------------------------------------------------------------- pairs
def store_transfer(src, items, tgt, moved):
    """Store transferred patches (``moved``, one per source item, each with
    its ``pairing``) on ``tgt``, paired with their source items; a group
    transfers as a group.  Returns the new items."""
    # Python references to collection items go stale when the collection
    # grows (Blender may move its items): keep uids and look items up again
    src_uids = [it.uid for it in items]
    new_uids = []
    points = [m.reconstruct() for m in moved]
    for su, m, pts in zip(src_uids, moved, points):
        it = find(src, su)[1]
        if it.paired_object is not None:
            unpair(src, it)
        ok = np.asarray(m.pairing[0], np.int64)
        mine = np.full(m.count, -1, np.int64)
        mine[ok] = ok
        theirs = np.full(len(it.points), -1, np.int64)
        theirs[ok] = ok
        name = it.name
        t_uid = add_patch(tgt, m, name, pairs=mine, points=pts).uid
        _link(src, find(src, su)[1], theirs, tgt, find(tgt, t_uid)[1], mine)
        new_uids.append(t_uid)
    if len(new_uids) > 1:
        add_group(tgt, new_uids)
    return [find(tgt, u)[1] for u in new_uids]


def store_pairs(hand_obj, obj, pairs, replace=False):
    """Store ContactPairs (from the core: contacts_from_pose, the main job)
    as paired patches on ``hand_obj`` and ``obj``; ``replace`` first removes
    the hand's existing patches paired with ``obj``."""
    from ...contact_edit.ae import AEPatch
    hm, om = surface(hand_obj), surface(obj)
    staged = []
    for p in pairs:                                   # everything that can fail, before any write
        hp = AEPatch.from_dict(p.hand.to_dict(), hm)      # intrinsic: rebased on object space
        op = AEPatch.from_dict(p.obj.to_dict(), om)
        h_idx, o_idx = (np.asarray(a, np.int64) for a in p.pairing)
        hpairs = np.full(hp.count, -1, np.int64)
        opairs = np.full(op.count, -1, np.int64)
        hpairs[h_idx], opairs[o_idx] = o_idx, h_idx
        staged.append((p.name, hp, op, hpairs, opairs, hp.reconstruct(), op.reconstruct()))
    if replace:
        for i in reversed(range(len(hand_obj.contact_edit.patches))):
            it = hand_obj.contact_edit.patches[i]
            if it.paired_object == obj:
                j, _ = find(obj, it.paired_uid)
                if j >= 0:
                    remove(obj, j)              # unpairs the hand's patch too
                remove(hand_obj, i)
    for name, hp, op, hpairs, opairs, hpts, opts in staged:
        hi, oi = add_patch(hand_obj, hp, name, points=hpts), add_patch(obj, op, name, points=opts)
        _link(hand_obj, hi, hpairs, obj, oi, opairs)


from .reproject import refresh, reproject  # noqa: E402,F401  (re-projection lives there)
