# SPDX-License-Identifier: GPL-3.0-or-later
"""Reading stored patches back as core objects: the AEPatch of an item on
the object's rest SurfaceMesh (object space; fingerprint checked, damaged
stored data a ContactEditError naming the patch), its per-point flags, its
stored rest positions, pair indices and surface points.  Read-only;
re-exported by ``operators.store.patches``."""
import json

import numpy as np

from ...contact_edit.errors import ContactEditError
from ..bridge.surfaces import surface
from .lookup import group_of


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
