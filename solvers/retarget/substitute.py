# SPDX-License-Identifier: GPL-3.0-or-later
"""Object substitution (thesis 6.3.1): the same motion with another object.

The source contacts' object points move onto the new object; the rest of
the pipeline is unchanged (the new object follows the original object's
motion: its mesh is given in the original object's frame).

* ``mode='trace'``: each object point is traced outward along the original
  object's normal until it meets the new surface (inward when it lies
  inside the new object), the way the thesis moves an apple's contacts onto
  a potato; points that meet nothing within ``cutoff`` are dropped.
* ``mode='atlas'``: an :class:`atlas.Atlas` between the two objects
  (corresponding axial curves drawn on each) carries every object point
  across, so the grip can be placed anywhere on a very different shape
  (the thesis' apple -> gargoyle).

Object frame, metres.  Returns new ``contacts.SourceContacts`` (the hand
side unchanged) and counts.
"""
import numpy as np

from ...contact_edit import args
from ...contact_edit.errors import ContactEditError
from ...contact_edit.pairing import inside, ray_hits
from .contacts import SourceContacts

MODES = ("trace", "atlas")


def substitute(source_contacts, new_mesh, mode="trace", cutoff=0.03, old_mesh=None, atlas=None):
    """``source_contacts`` with their object points on ``new_mesh`` (a
    SurfaceMesh in the original object's frame).  'trace' needs nothing
    else; 'atlas' needs ``old_mesh`` (the original object, SurfaceMesh) and
    ``atlas`` (an Atlas from it to ``new_mesh``).  Returns (SourceContacts,
    counts dict: source, kept, dropped)."""
    mode = args.choice("mode", mode, MODES)
    cutoff = args.positive("cutoff", cutoff)
    if not all(hasattr(new_mesh, a) for a in ("V", "F", "aabb", "normals")):
        raise ContactEditError("The new object must be a SurfaceMesh")
    counts = np.array([len(f) for f in source_contacts.hand_faces])
    if counts.sum() == 0:
        return source_contacts, {"source": 0, "kept": 0, "dropped": 0}
    P = np.concatenate(source_contacts.object_local)
    N = np.concatenate(source_contacts.object_normals_local)
    if mode == "trace":
        # inside the new object: outward along the old normal; outside: inward
        d = np.where(inside(new_mesh, P)[:, None], N, -N)
        faces, bary, t = ray_hits(new_mesh, P, d)
        keep = (faces >= 0) & (t <= cutoff)
    else:
        if atlas is None or old_mesh is None:
            raise ContactEditError("Atlas substitution needs the original object's mesh and an atlas to the "
                                   "new one (axial curves drawn on both objects)")
        of, ob = old_mesh.closest_points(P)
        tr = atlas.transfer(of, ob)
        faces, bary, keep = np.asarray(tr.faces), np.asarray(tr.bary), np.asarray(tr.kept, bool)
        faces = np.where(keep, faces, 0)
        bary = np.where(keep[:, None], bary, 1.0 / 3.0)
    faces = np.where(keep, faces, 0)
    newP = new_mesh.positions(faces, bary)
    newN = new_mesh.normals(faces, bary)
    out = SourceContacts([], [], [], [], [], mode=source_contacts.mode, stats=dict(source_contacts.stats))
    start = np.concatenate([[0], np.cumsum(counts)])
    for f in range(len(counts)):
        sl = slice(start[f], start[f + 1])
        k = keep[sl]
        out.hand_faces.append(source_contacts.hand_faces[f][k])
        out.hand_bary.append(source_contacts.hand_bary[f][k])
        out.object_local.append(newP[sl][k])
        out.object_normals_local.append(newN[sl][k])
        out.distance.append(source_contacts.distance[f][k])
    rep = {"mode": mode, "source": int(counts.sum()), "kept": int(keep.sum()), "dropped": int((~keep).sum())}
    out.stats["substitution"] = rep
    return out, rep
