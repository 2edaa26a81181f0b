# SPDX-License-Identifier: GPL-3.0-or-later
"""The convex decomposition of a Blender object, cached on the object.

``solvers.sim.decompose.convex_parts`` (CoACD) takes ~30 s on the default
mug, so :func:`object_parts` stores its result as an ID property on the
object (``contact_edit_convex``: the key, the part sizes, the points in
the object's own frame) and reuses it while the mesh and the settings are
the same; moving, rotating or scaling the object keeps it valid (saved
with the .blend).  Before computing, it looks the key up in the library
the extension ships (``assets/convex/<key>.npz``, made by
``assets/convex_library.py`` for the default objects), so the default mug
and scissors cost nothing in any scene.
"""
import pathlib
import time

import numpy as np

from ...contact_edit.errors import ContactEditError
from ..bridge.mesh import evaluated_arrays, transform

PROP = "contact_edit_convex"
LIBRARY = pathlib.Path(__file__).resolve().parents[2] / "assets" / "convex"


def library_parts(key):
    """The shipped decomposition with this key (a list of (k, 3) arrays in
    the object's frame), or None."""
    from ...solvers.sim import decompose as dc
    path = LIBRARY / f"{key}.npz"
    if not path.is_file():
        return None
    with np.load(path) as z:
        if str(z["key"]) != key:
            return None
        return dc.unpack(z["counts"], z["points"])


def local_mesh(ob):
    """(V, F, M): the evaluated mesh in the object's frame and its world matrix."""
    import bpy
    V, F, M = evaluated_arrays(ob, bpy.context.evaluated_depsgraph_get())
    return np.asarray(V, float), np.asarray(F, np.int64), np.asarray(M, float)


def object_parts(ob, settings, local=None):
    """(parts or None, info): the convex parts of ``ob`` in world space for
    ``settings.decompose`` ('OFF': None; 'AUTO': None for a convex mesh),
    from the object's cache when it matches, else computed and cached;
    ``local`` its :func:`local_mesh` if already read.
    ``info`` {"parts": count, "convex": bool, "source": 'object' (its
    cache) | 'library' | 'computed' (None for a convex mesh found now),
    "time_s": s}."""
    from ...solvers.sim import decompose as dc
    mode = settings.decompose
    if mode == "OFF":
        return None, {"parts": 1, "convex": None, "source": None, "time_s": 0.0}
    V, F, M = local_mesh(ob) if local is None else local
    key = dc.fingerprint(V, F, settings.decompose_threshold, settings.decompose_parts)
    t0 = time.perf_counter()
    cache = ob.get(PROP)
    parts, cached = None, False
    if cache is not None and cache.get("key") == key:
        try:
            counts = list(cache["counts"])
            if counts:
                parts, cached = dc.unpack(counts, cache["points"]), True
            elif mode == "AUTO":                      # found convex before: one hull
                cached = True
        except (ContactEditError, KeyError, TypeError):
            parts, cached = None, False
    source = "object" if cached else None
    if not cached:
        if mode == "AUTO" and not dc.needs_decomposition(V, F):
            ob[PROP] = {"key": key, "counts": [], "points": []}
        else:
            parts, source = library_parts(key), "library"
            if parts is None:
                parts, source = dc.convex_parts(V, F, settings.decompose_threshold, settings.decompose_parts), \
                    "computed"
            counts, points = dc.pack(parts)
            ob[PROP] = {"key": key, "counts": counts, "points": points.tolist()}
    if parts is None:
        return None, {"parts": 1, "convex": True, "source": source, "time_s": time.perf_counter() - t0}
    world = [transform(M, p) for p in parts]
    return world, {"parts": len(world), "convex": False, "source": source, "time_s": time.perf_counter() - t0}
