# SPDX-License-Identifier: GPL-3.0-or-later
"""Between stored patches (operators/props.py) and core AEPatch objects.

``surface(obj)`` gives the object's SurfaceMesh in *object space* (patches
are intrinsic; drawing applies matrix_world), cached by name + topology and
dropped on undo/load.  ``read(obj, item)`` rebuilds the AEPatch, ``write``
stores one.  A patch whose fingerprint no longer matches the mesh raises a
ContactEditError that tells the artist to Re-project.
"""
import json

import numpy as np

from ..contact_edit.errors import ContactEditError

_SURFACES = {}


def clear_cache(*_args):
    _SURFACES.clear()


def surface(obj):
    """Object-space SurfaceMesh of a mesh object's data (cached; the cache
    entry is dropped when the depsgraph reports a geometry update of the
    mesh, and on undo/redo/load)."""
    from ..contact_edit.mesh import SurfaceMesh
    from .bridge import mesh_arrays
    if obj is None or obj.type != "MESH":
        raise ContactEditError(f"{getattr(obj, 'name', 'Nothing')} is not a mesh object")
    me = obj.data
    key = (me.name, len(me.vertices), len(me.polygons))
    hit = _SURFACES.get(key)
    if hit is not None:
        return hit
    V, F = mesh_arrays(me)
    try:
        mesh = SurfaceMesh(V, F)
    except ContactEditError as e:
        raise ContactEditError(f"{obj.name}: {e}") from None
    for k in [k for k in _SURFACES if k[0] == me.name]:
        del _SURFACES[k]
    _SURFACES[key] = mesh
    return mesh


def geometry_updated(depsgraph):
    """depsgraph_update_post: forget meshes whose geometry changed."""
    import bpy
    for u in depsgraph.updates:
        if not u.is_updated_geometry:
            continue
        idb = u.id.original
        if isinstance(idb, bpy.types.Object):
            idb = idb.data
        if isinstance(idb, bpy.types.Mesh):
            for k in [k for k in _SURFACES if k[0] == idb.name]:
                del _SURFACES[k]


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


def _arrays(item):
    n = len(item.points)
    k = np.empty(n, np.int32)
    r = np.empty(n, np.float32)
    th = np.empty(n, np.float32)
    item.points.foreach_get("axis_index", k)
    item.points.foreach_get("r", r)
    item.points.foreach_get("theta", th)
    return k.astype(np.int64), r.astype(float), th.astype(float)


def read(obj, item, mesh=None):
    """The stored AEPatch of ``item`` on ``obj`` (fingerprint checked)."""
    from ..contact_edit.ae import AEPatch
    from ..contact_edit.axis import Axis
    mesh = mesh or surface(obj)
    if item.fingerprint != mesh.fingerprint:
        raise ContactEditError(f"The mesh of {obj.name} changed since patch '{item.name}' was made: "
                               "use Re-project")
    k, r, th = _arrays(item)
    axis = Axis.from_dict(json.loads(item.axis_json), mesh)
    patch = AEPatch(mesh, axis, k, r, th, item.name)
    return patch


def positions(item):
    n = len(item.points)
    co = np.empty(3 * n, np.float32)
    item.points.foreach_get("co", co)
    return co.reshape(-1, 3).astype(float)


def pair_indices(item):
    n = len(item.points)
    p = np.empty(n, np.int32)
    item.points.foreach_get("pair_index", p)
    return p.astype(np.int64)


def write(obj, item, patch, pairs=None):
    """Store ``patch`` (an AEPatch on ``obj``'s mesh) into ``item``; the
    reconstructed object-space positions are stored too.  ``pairs``: paired
    point index per point (-1 none); default keeps none."""
    f, b = patch.reconstruct()
    P = patch.mesh.positions(f, b)
    n = patch.count
    pts = item.points
    if len(pts) != n:
        pts.clear()
        for _ in range(n):                 # CollectionProperty.add() adds one item
            pts.add()
    pts.foreach_set("axis_index", patch.point_axis.astype(np.int32))
    pts.foreach_set("r", patch.point_r.astype(np.float32))
    pts.foreach_set("theta", patch.point_theta.astype(np.float32))
    pts.foreach_set("co", P.astype(np.float32).ravel())
    pr = np.full(n, -1, np.int32) if pairs is None else np.asarray(pairs, np.int32)
    pts.foreach_set("pair_index", pr)
    item.axis_json = json.dumps(patch.axis.to_dict())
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


def _unique(data, name):
    names = {p.name for p in data.patches}
    if name not in names:
        return name
    i = 1
    while f"{name}.{i:03d}" in names:
        i += 1
    return f"{name}.{i:03d}"


def remove(obj, index):
    """Delete a patch; its partner loses the pairing."""
    data = obj.contact_edit
    item = data.patches[index]
    unpair(obj, item)
    uid = item.uid
    data.patches.remove(index)
    for g in list(data.groups):
        ids = [u for u in group_members(g) if u != uid]
        g.members = ",".join(map(str, ids))
    for gi in reversed(range(len(data.groups))):
        if len(group_members(data.groups[gi])) < 2:
            data.groups.remove(gi)
    data.active_index = min(data.active_index, len(data.patches) - 1)


def unpair(obj, item):
    other = item.paired_object
    if other is not None and getattr(other, "contact_edit", None) is not None:
        _, it = find(other, item.paired_uid)
        if it is not None:
            it.paired_object = None
            it.paired_uid = -1
            it.points.foreach_set("pair_index", np.full(len(it.points), -1, np.int32))
    item.paired_object = None
    item.paired_uid = -1
    item.points.foreach_set("pair_index", np.full(len(item.points), -1, np.int32))


def group_members(g):
    return [int(x) for x in g.members.split(",") if x.strip()]


def contact_pairs(hand_obj):
    """ContactPairs of every paired patch on ``hand_obj`` (for the solver):
    (object, [ContactPair])."""
    from ..contact_edit.pairing import ContactPair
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
    """Store ContactPairs (from the core: transfers, contacts_from_pose, the
    main job) as paired patches on ``hand_obj`` and ``obj``; ``replace``
    first removes the hand's existing patches paired with ``obj``."""
    from ..contact_edit.ae import AEPatch
    hm, om = surface(hand_obj), surface(obj)
    if replace:
        for i in reversed(range(len(hand_obj.contact_edit.patches))):
            it = hand_obj.contact_edit.patches[i]
            if it.paired_object == obj:
                j, _ = find(obj, it.paired_uid)
                if j >= 0:
                    remove(obj, j)              # unpairs the hand's patch too
                remove(hand_obj, i)
    for p in pairs:
        hp = AEPatch.from_dict(p.hand.to_dict(), hm)      # intrinsic: rebased on object space
        op = AEPatch.from_dict(p.obj.to_dict(), om)
        h_idx, o_idx = (np.asarray(a, np.int64) for a in p.pairing)
        hpairs = np.full(hp.count, -1, np.int64)
        opairs = np.full(op.count, -1, np.int64)
        hpairs[h_idx], opairs[o_idx] = o_idx, h_idx
        hi, oi = new_item(hand_obj, p.name), new_item(obj, p.name)
        write(hand_obj, hi, hp, hpairs)
        write(obj, oi, op, opairs)
        oi.color = hi.color
        hi.paired_object, hi.paired_uid = obj, oi.uid
        oi.paired_object, oi.paired_uid = hand_obj, hi.uid


def has_pairs(obj):
    return obj is not None and obj.type == "MESH" and any(
        it.paired_object is not None for it in obj.contact_edit.patches)
