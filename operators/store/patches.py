# SPDX-License-Identifier: GPL-3.0-or-later
"""The only writer of stored patches and pairs (operators/store/props.py).

Reading gives core objects: ``read(obj, item)`` rebuilds the AEPatch on the
object's rest SurfaceMesh (object space; a patch whose fingerprint no longer
matches raises a ContactEditError that says Re-project).  Every change —
new patches, edits, erasing points, transfers, pairing, groups, deletion,
re-projection — goes through a function here, which keeps both sides of a
pairing consistent.  Functions compute everything that can fail before they
write anything, so a ContactEditError leaves the stored data as it was.
"""
import json

import numpy as np

from ...contact_edit.errors import ContactEditError
from ..bridge.surfaces import surface


# ---------------------------------------------------------------- lookup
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


# ---------------------------------------------------------------- reading
def _get(item, name, dtype, width=1):
    out = np.empty(len(item.points) * width, dtype)
    item.points.foreach_get(name, out)
    return out if width == 1 else out.reshape(-1, width)


def is_stale(item, mesh):
    """True when ``item`` was stored on another topology of the mesh (or its
    stored triangles do not exist on it)."""
    if item.fingerprint != mesh.fingerprint:
        return True
    faces = _get(item, "face", np.int32)
    return bool(len(faces) and (faces.min() < 0 or faces.max() >= mesh.n_faces))


def check_current(obj, item, mesh=None):
    """Refuse a patch made on an older topology of the object's mesh (the
    operators re-project such patches first, see :func:`refresh`); returns
    the (current) rest mesh."""
    mesh = mesh or surface(obj)
    if item.fingerprint != mesh.fingerprint:
        raise ContactEditError(f"The mesh of {obj.name} changed since patch '{item.name}' was made: "
                               "use Re-project")
    return mesh


def _damaged(obj, item, what):
    return ContactEditError(f"Patch '{item.name}' on {obj.name} has damaged stored data ({what}): "
                            "delete it and paint it again, or undo to before the damage")


def read(obj, item, mesh=None):
    """The stored AEPatch of ``item`` on ``obj`` (fingerprint checked), with
    its stored per-point flags (``missed``, ``pack_error``).  Damaged stored
    data (bad JSON, missing keys, indices out of range) is a ContactEditError
    naming the patch."""
    from ...contact_edit.ae import AEPatch
    from ...contact_edit.axis import Axis
    mesh = check_current(obj, item, mesh)
    try:
        d = json.loads(item.axis_json)
    except ValueError as e:
        raise _damaged(obj, item, f"the axis is not valid JSON: {e}") from None
    if not isinstance(d, dict):
        raise _damaged(obj, item, f"the axis is a {type(d).__name__}, not a dict")
    try:
        axis = Axis.from_dict(d, mesh)
        patch = AEPatch(mesh, axis, _get(item, "axis_index", np.int32).astype(np.int64),
                        _get(item, "r", np.float32).astype(float),
                        _get(item, "theta", np.float32).astype(float), item.name)
    except ContactEditError as e:
        raise _damaged(obj, item, str(e)) from None
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise _damaged(obj, item, f"{type(e).__name__}: {e}") from None
    _set_flags(patch, _get(item, "missed", bool), _get(item, "pack_error", np.float32).astype(float))
    return patch


def _set_flags(patch, missed, pack_error):
    """Give a core patch its stored per-point flags (only where the core has
    them: ``missed``/``pack_error`` attributes)."""
    if hasattr(patch, "missed") and len(missed) == patch.count:
        patch.missed = np.asarray(missed, bool).copy()
    if hasattr(patch, "pack_error") and len(pack_error) == patch.count:
        patch.pack_error = np.asarray(pack_error, float).copy()


def missed(item):
    """Bool (n,): the stored points the pack could not embed."""
    return _get(item, "missed", bool)


def read_group(obj, item, mesh=None):
    """(member items, editable core object): the AEPatch of a lone patch or
    a PatchGroup of its whole group (lead first)."""
    from ...contact_edit.group import PatchGroup
    mesh = mesh or surface(obj)
    members = group_of(obj, item)
    core = [read(obj, it, mesh) for it in members]
    return members, (core[0] if len(core) == 1 else PatchGroup(core))


def positions(item):
    """Object-space rest positions at the last write."""
    return _get(item, "co", np.float32, 3).astype(float)


def pair_indices(item):
    return _get(item, "pair_index", np.int32).astype(np.int64)


def surface_points(obj, item):
    """SurfacePoints (faces, bary) of the stored points on the rest mesh;
    patches written before these were stored, or on an older topology of the
    mesh (until Re-project), are located from their stored rest positions."""
    from ...contact_edit.points import SurfacePoints
    mesh = surface(obj)
    faces = _get(item, "face", np.int32).astype(np.int64)
    if item.fingerprint != mesh.fingerprint or (len(faces) and (faces.min() < 0 or faces.max() >= mesh.n_faces)):
        return SurfacePoints(*mesh.closest_points(positions(item)))
    bary = _get(item, "bary", np.float32, 3).astype(float)
    return SurfacePoints(faces, bary / bary.sum(axis=1, keepdims=True))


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


def write(obj, item, patch, pairs=None, points=None):
    """Store ``patch`` (an AEPatch on ``obj``'s rest mesh) into ``item`` with
    its reconstructed surface ``points`` (computed here unless given: callers
    writing several patches reconstruct them all first, so a failure writes
    nothing); ``pairs``: paired point index per point (-1 none; default none).
    The patch's per-point flags (``missed``, ``pack_error``) are stored too."""
    f, b = patch.reconstruct() if points is None else points
    P = patch.mesh.positions(f, b)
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


def add_patch(obj, patch, name=None, color=None, pairs=None, points=None):
    """A new stored patch holding ``patch``; returns the item."""
    item = new_item(obj, name or patch.name)
    write(obj, item, patch, pairs, points)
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
    renumber = np.full(len(keep), -1, np.int64)
    renumber[keep] = np.arange(int(keep.sum()))
    partner = _partner(item)
    mine = pairs[keep]
    if partner is None:
        write(obj, item, patch, pairs=np.full(len(mine), -1))
        return
    theirs = pair_indices(partner)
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
    write(obj, item, patch, pairs=mine)
    partner.points.foreach_set("pair_index", theirs_ok.astype(np.int32))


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


def remove(obj, index):
    """Delete a patch; its partner loses the pairing."""
    data = obj.contact_edit
    item = data.patches[index]
    unpair(obj, item)
    uid = item.uid
    data.patches.remove(index)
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
    new = []
    points = [m.reconstruct() for m in moved]
    for it, m, pts in zip(items, moved, points):
        if it.paired_object is not None:
            unpair(src, it)
        ok = np.asarray(m.pairing[0], np.int64)
        mine = np.full(m.count, -1, np.int64)
        mine[ok] = ok
        theirs = np.full(len(it.points), -1, np.int64)
        theirs[ok] = ok
        t = add_patch(tgt, m, it.name, pairs=mine, points=pts)
        _link(src, it, theirs, tgt, t, mine)
        new.append(t)
    if len(new) > 1:
        add_group(tgt, [t.uid for t in new])
    return new


def contact_pairs(hand_obj):
    """ContactPairs of every paired patch on ``hand_obj`` (for the solver):
    (object, [ContactPair])."""
    from ...contact_edit.pairing import ContactPair
    pairs, target = [], None
    for item in hand_obj.contact_edit.patches:
        other = item.paired_object
        if other is None:
            continue
        if target is None:
            target = other
        elif other is not target:
            raise ContactEditError("The hand's patches are paired with more than one object; "
                                   "solve one object at a time")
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
