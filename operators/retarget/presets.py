# SPDX-License-Identifier: GPL-3.0-or-later
"""Annotation presets per hand pair (thesis 6.2.3: the annotation is done
once per source and target hand): the charts, the markers, their scales and
weights, and the patches and vertex groups they name on both hands, in one
JSON file of the preset library (``store.presets.preset_dir``).  Applying
needs the same two meshes (topology fingerprints); it rebuilds everything
before storing anything, and replaces same-named patches and groups.

Schema (``kind`` 'contact_edit.retarget_annotations', ``schema`` 1)::

    {"kind", "schema", "name",
     "source": {"object", "fingerprint", "patches": [AEPatch.to_dict + "name"],
                "groups": {name: [vertex indices]}},
     "target": {... the same ...},
     "charts": [{"source_patch", "target_patch", "radial_scale", "axis_scale",
                 "anchor": "BASE" | "TIP", "radius": metres, 0 = the Chart Radius (missing: BASE, 0)}],
     "markers": [{"source_patch", "target_patch", "mode", "weight"}],
     "chart_radius": metres, "chart_scales": "EXPLICIT" | "AUTO" (missing: EXPLICIT)}
"""
from ...contact_edit.errors import ContactEditError
from ..bridge.surfaces import surface
from ..store import patches as store
from ..store import presets as library
from ..store.reading import read

KIND = "contact_edit.retarget_annotations"
SCHEMA = 1


def _named(s):
    """Names the charts and markers use (patches or vertex groups)."""
    src = {c.source_patch for c in s.charts} | {m.source_patch for m in s.markers}
    tgt = {c.target_patch for c in s.charts if c.target_patch} | {m.target_patch for m in s.markers}
    return src - {""}, tgt - {""}


def _side(obj, names):
    pats, groups = [], {}
    for it in obj.contact_edit.patches:
        if it.name in names:
            pats.append(dict(read(obj, it).to_dict(), name=it.name))
    for g in obj.vertex_groups:
        if g.name in names:
            groups[g.name] = [v.index for v in obj.data.vertices if any(x.group == g.index for x in v.groups)]
    missing = names - {p["name"] for p in pats} - set(groups)
    if missing:
        raise ContactEditError(f"{obj.name} has no patch or vertex group named {sorted(missing)[0]!r}")
    return {"object": obj.name, "fingerprint": surface(obj).fingerprint, "patches": pats, "groups": groups}


def save(s, name):
    """Write the panel's annotations as preset ``name``; the file path."""
    if s.source is None or s.target_hand is None:
        raise ContactEditError("Choose the source hand and the target skin first")
    if not len(s.charts) and not len(s.markers):
        raise ContactEditError("No charts or markers to save")
    src, tgt = _named(s)
    data = {"kind": KIND, "schema": SCHEMA, "name": name,
            "source": _side(s.source, src), "target": _side(s.target_hand, tgt),
            "charts": [{"source_patch": c.source_patch, "target_patch": c.target_patch,
                        "radial_scale": c.radial_scale, "axis_scale": c.axis_scale, "anchor": c.anchor,
                        "radius": c.radius} for c in s.charts],
            "markers": [{"source_patch": m.source_patch, "target_patch": m.target_patch, "mode": m.mode,
                         "weight": m.weight} for m in s.markers],
            "chart_radius": s.chart_radius, "chart_scales": s.chart_scales}
    return library.write(name, data)


def _load(name):
    data = library.read(name, "retargeting preset")
    if not isinstance(data, dict) or data.get("kind") != KIND:
        raise ContactEditError(f"Preset {name!r} is not a retargeting annotation preset")
    if data.get("schema") != SCHEMA:
        raise ContactEditError(f"Preset {name!r} has schema {data.get('schema')}, this version reads {SCHEMA}")
    return data


def _build(obj, side, role):
    from ...contact_edit.ae import AEPatch
    mesh = surface(obj)
    if side["fingerprint"] != mesh.fingerprint:
        raise ContactEditError(f"The preset's {role} hand was {side['object']!r}, another mesh than {obj.name}: "
                               "apply it to the same hands (same topology)")
    built = []
    for d in side["patches"]:
        try:
            built.append((d["name"], AEPatch.from_dict(d, mesh)))
        except (KeyError, TypeError, ValueError, IndexError) as e:
            raise ContactEditError(f"The preset's patch {d.get('name')!r} is damaged ({e})") from None
    n = mesh.n_vertices
    for g, idx in side["groups"].items():
        if not all(isinstance(i, int) and 0 <= i < n for i in idx):
            raise ContactEditError(f"The preset's vertex group {g!r} does not fit {obj.name}")
    return built


def _store(obj, built, groups):
    from .annotations import _vertex_group
    for name, patch in built:
        for i, it in enumerate(obj.contact_edit.patches):
            if it.name == name:
                store.remove(obj, i)
                break
        store.add_patch(obj, patch, name)
    for g, idx in groups.items():
        _vertex_group(obj, g, idx)


def apply(s, name):
    """Apply preset ``name`` to the panel's source and target hands."""
    if s.source is None or s.target_hand is None:
        raise ContactEditError("Choose the source hand and the target skin first")
    data = _load(name)
    if data.get("chart_scales", "EXPLICIT") not in ("EXPLICIT", "AUTO"):
        raise ContactEditError(f"Preset {name!r}: chart_scales must be EXPLICIT or AUTO, "
                               f"got {data['chart_scales']!r}")
    from ...solvers.retarget.atlas import ANCHORS
    for c in data.get("charts", ()):
        if c.get("anchor", "BASE") not in {a.upper() for a in ANCHORS}:
            raise ContactEditError(f"Preset {name!r}: a chart's anchor must be BASE or TIP, got {c['anchor']!r}")
        r = c.get("radius", 0.0)
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not 0.0 <= r <= 10.0:
            raise ContactEditError(f"Preset {name!r}: a chart's radius must be a distance from 0 to 10, got {r!r}")
    src = _build(s.source, data["source"], "source")            # everything built first
    tgt = _build(s.target_hand, data["target"], "target")
    _store(s.source, src, data["source"]["groups"])
    _store(s.target_hand, tgt, data["target"]["groups"])
    s.charts.clear()
    s.markers.clear()
    for c in data["charts"]:
        it = s.charts.add()
        it.source_patch, it.target_patch = c["source_patch"], c["target_patch"]
        it.radial_scale, it.axis_scale = c["radial_scale"], c["axis_scale"]
        it.anchor, it.radius = c.get("anchor", "BASE"), c.get("radius", 0.0)
    for m in data["markers"]:
        it = s.markers.add()
        it.source_patch, it.target_patch, it.mode, it.weight = (m["source_patch"], m["target_patch"], m["mode"],
                                                                 m["weight"])
    s.chart_radius = data.get("chart_radius", s.chart_radius)
    s.chart_scales = data.get("chart_scales", "EXPLICIT")
    return len(src) + len(tgt)
