# SPDX-License-Identifier: GPL-3.0-or-later
"""Re-projection of stored patches onto a changed mesh (the artist edited
it, or its triangulation changed): each patch is re-packed from its stored
rest positions (closest points on the current rest mesh) through its stored
axis points, with a report of how far the points moved (in h).  Operators
call :func:`refresh` before they read an object's patches, so a stale patch
is re-projected (and reported) instead of refused."""
import json

import numpy as np

from ...contact_edit.errors import ContactEditError
from . import patches


def _stored_axis(item, mesh):
    """Surface points on ``mesh`` closest to the stored axis points' rest
    positions (None if not stored or damaged)."""
    try:
        A = np.asarray(json.loads(item.axis_co or "null"), float)
    except (ValueError, TypeError):
        return None
    if A.ndim != 2 or A.shape[1] != 3 or len(A) < 2 or not np.isfinite(A).all():
        return None
    f, b = mesh.closest_points(A)
    return [(int(fi), bi) for fi, bi in zip(f, b)]


def reproject(obj, items, report=None):
    """Re-pack stored patches on the object's current mesh from their stored
    rest positions (closest points), through their stored axis points (the
    default axis when those are missing or no longer trace); pairings kept.
    Everything is computed before the first write.  ``report`` (a dict)
    receives per patch name the largest displacement of a point from its
    stored rest position, in h of the current mesh.  Returns the count."""
    from ...contact_edit.ae import AEPatch
    mesh = patches.surface(obj)
    staged = []
    for item in items:
        P0 = patches.positions(item)
        if len(P0) < 2:
            raise ContactEditError(f"Patch '{item.name}' on {obj.name} has fewer than two stored points: "
                                   "delete it")
        if not np.isfinite(P0).all():
            raise patches._damaged(obj, item, "non-finite stored positions")
        f, b = mesh.closest_points(P0)
        axis = _stored_axis(item, mesh)
        try:
            p = AEPatch.from_points(mesh, f, b, axis=axis, name=item.name)
        except ContactEditError:
            if axis is None:
                raise
            p = AEPatch.from_points(mesh, f, b, name=item.name)
        pts = p.reconstruct()
        moved = np.linalg.norm(mesh.positions(*pts) - P0, axis=1)
        staged.append((item, p, pts, float(moved.max(initial=0.0)) / mesh.mean_edge_length))
    for item, p, pts, _ in staged:
        patches.write(obj, item, p, pairs=patches.pair_indices(item), points=pts)
    if report is not None:
        report.update({item.name: d for item, _, _, d in staged})
    return len(staged)


def refresh(obj):
    """Re-project every stored patch of ``obj`` whose mesh changed since it
    was stored (the mesh was edited, or its triangulation changed); returns
    a message for the operator's report ('' when nothing was stale)."""
    if obj is None or obj.type != "MESH" or not len(obj.contact_edit.patches):
        return ""
    mesh = patches.surface(obj)
    stale = [it for it in obj.contact_edit.patches if patches.is_stale(it, mesh)]
    if not stale:
        return ""
    moved = {}
    reproject(obj, stale, moved)
    names = ", ".join(f"'{n}'" for n in list(moved)[:4]) + (" ..." if len(moved) > 4 else "")
    return (f"The mesh of {obj.name} changed: re-projected {len(moved)} patch(es) ({names}) from their "
            f"stored positions, max displacement {max(moved.values()):.2g} h")
