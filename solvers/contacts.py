# SPDX-License-Identifier: GPL-3.0-or-later
"""Contacts from a rough pose (thesis Fig. 5.1 (e), 6.2.2).

An artist poses the hand roughly; the hand regions near the object become
paired patches, one per dominant bone, each with a default axis, ready for
last-mile editing and a re-solve.
"""
import numpy as np

from ..contact_edit.ae import AEPatch
from ..contact_edit.errors import ContactEditError
from ..contact_edit.pairing import ContactPair, inside, pair_by_rays
from .defaults import CONTACTS


def contacts_from_pose(rig, theta, hand_mesh, object_mesh, distance=CONTACTS.distance,
                       cutoff=CONTACTS.cutoff, min_points=CONTACTS.min_points):
    """Paired patches where the posed hand is within ``distance`` of the object.

    ``hand_mesh``: the rig's rest skin as a SurfaceMesh (patches live there);
    ``object_mesh``: the object in world space.  Hand vertices closer than
    ``distance`` (or inside the object) are paired by normal rays (flipped
    inside), pairs longer than ``cutoff`` dropped (scene units); the rest
    is split by dominant bone; groups with fewer than ``min_points`` are
    dropped.  Returns a list of :class:`ContactPair` named after the bones.
    """
    if hand_mesh.n_vertices != len(rig.X):
        raise ContactEditError("The hand mesh does not match the rig's skin")
    V, N = rig.pose(theta)
    d2, _, _ = object_mesh.aabb.squared_distance(object_mesh.V, object_mesh.F, V)
    near = np.flatnonzero((np.sqrt(d2) <= distance) | inside(object_mesh, V))
    if len(near) == 0:
        raise ContactEditError(f"No part of the hand is within {distance:g} of the object: "
                               "pose it closer or raise the distance")
    keep, of, ob, _ = pair_by_rays(V[near], N[near], object_mesh, cutoff)
    verts = near[keep]
    bones = rig.dominant_bone()[verts]
    labels = getattr(rig, "deform_names", rig.names)    # a control rig names its deform bones
    pairs = []
    for b in np.unique(bones):
        sel = np.flatnonzero(bones == b)
        if len(sel) < min_points:
            continue
        hf, hb = hand_mesh.vertex_points(verts[sel])
        name = labels[b]
        try:
            hp = AEPatch.from_points(hand_mesh, hf, hb, name=name)
            op = AEPatch.from_points(object_mesh, of[sel], ob[sel], name=name)
        except ContactEditError:
            continue            # a group split over two components: skip it
        idx = np.arange(len(sel))
        op.pairing = (idx, idx.copy())
        pairs.append(ContactPair(name, hp, op, (idx, idx.copy())))
    if not pairs:
        raise ContactEditError("The near regions are too small to make patches; pose the hand closer")
    return pairs
