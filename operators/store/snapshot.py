# SPDX-License-Identifier: GPL-3.0-or-later
"""All-or-nothing operators: a snapshot of every object's stored patch data
(operators/store/props.py) taken before an operator runs, and restored if
it fails, so a failing operator leaves the scene exactly as it was.

The snapshot is generic over the PropertyGroups' RNA (new properties are
included without changes here); per-point data goes through
``foreach_get``/``foreach_set`` in the properties' own storage types, so a
restore is bit-exact.  Cheap: one bulk read per point property and patch.
"""
import numpy as np

_DTYPES = {"INT": np.int32, "FLOAT": np.float32, "BOOLEAN": bool}


def _props(rna):
    return [p for p in rna.properties if p.identifier != "rna_type"]


def _bulk(coll):
    """{property: flat array} of a collection of simple items (the points)."""
    n = len(coll)
    item_rna = coll[0].bl_rna if n else None
    out = {"__len__": n}
    if not n:
        return out
    for p in _props(item_rna):
        dt = _DTYPES.get(p.type)
        if dt is None:                       # strings etc. (none today): one by one
            out[p.identifier] = [getattr(it, p.identifier) for it in coll]
            continue
        a = np.empty(n * max(1, p.array_length), dt)
        coll.foreach_get(p.identifier, a)
        out[p.identifier] = a
    return out


def _set_bulk(coll, data):
    coll.clear()
    n = data["__len__"]
    for _ in range(n):
        coll.add()
    for name, a in data.items():
        if name == "__len__":
            continue
        if isinstance(a, np.ndarray):
            coll.foreach_set(name, a)
        else:
            for it, v in zip(coll, a):
                setattr(it, name, v)


def _record(pg):
    """A PropertyGroup as a dict: values, pointers (the ID itself),
    collections (lists of records; the per-point collection in bulk)."""
    out = {}
    for p in _props(pg.bl_rna):
        name = p.identifier
        if p.type == "COLLECTION":
            coll = getattr(pg, name)
            if name == "points":
                out[name] = ("bulk", _bulk(coll))
            else:
                out[name] = ("items", [_record(it) for it in coll])
        elif p.type == "POINTER":
            v = getattr(pg, name)
            out[name] = ("ptr", v)
        else:
            v = getattr(pg, name)
            out[name] = ("val", tuple(v) if getattr(p, "array_length", 0) else v)
    return out


def _apply(pg, rec):
    for name, (kind, v) in rec.items():
        if kind == "bulk":
            _set_bulk(getattr(pg, name), v)
        elif kind == "items":
            coll = getattr(pg, name)
            coll.clear()
            for r in v:
                _apply(coll.add(), r)
    for name, (kind, v) in rec.items():      # plain values after the collections (active_index)
        if kind == "val":
            setattr(pg, name, v)
        elif kind == "ptr":
            try:
                setattr(pg, name, v)
            except (ReferenceError, TypeError, AttributeError):
                setattr(pg, name, None)      # the object was deleted meanwhile


def _same(a, b):
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.shape == b.shape and a.tobytes() == b.tobytes()
    try:
        return a == b
    except ReferenceError:
        return False


def take():
    """{object name: (object, record)} of every object's ContactEdit data."""
    import bpy
    out = {}
    for ob in bpy.data.objects:
        data = getattr(ob, "contact_edit", None)
        if data is not None:
            out[ob.name] = (ob, _record(data))
    return out


def restore(snap):
    """Put back every object whose ContactEdit data differs from ``snap``;
    returns the names of the objects restored."""
    import bpy
    done = []
    for name, (ob, rec) in snap.items():
        try:
            data = ob.contact_edit
        except ReferenceError:               # removed by the failed operator: nothing to restore into
            ob = bpy.data.objects.get(name)
            if ob is None:
                continue
            data = ob.contact_edit
        if not _same(_record(data), rec):
            _apply(data, rec)
            done.append(name)
    return done


def state():
    """Comparable snapshot (for tests): {object name: record}."""
    return {k: v[1] for k, v in take().items()}


def same(a, b):
    return _same(a, b)
