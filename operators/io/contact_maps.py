# SPDX-License-Identifier: GPL-3.0-or-later
"""Import Contact Map: a captured or dataset contact map on an object (or
the hand) as contact patches, one per connected region above a threshold
(thesis §8.2, §9.1; the core is ``contact_edit.contact_maps``).

Sources: a colour attribute (the mean of R, G, B, or one ``channel``; byte
colours as Blender's linear ``color``), a float attribute (point or face
corner domain: corners are averaged per vertex), an image texture over a UV
map (an image datablock or an image file, sampled bilinearly at every face
corner and averaged per vertex), or a per-vertex property file
(.npy / .npz / .ply).  ``min_area`` is in world units² (the object's
scale applied).  Patches are written by ``operators/store/patches.py``;
a failure leaves the scene as it was (``reports_errors``), and an image
loaded from a file for sampling is removed again."""
import bpy
import numpy as np
from bpy.props import EnumProperty, FloatProperty, IntProperty, StringProperty

from ...contact_edit.errors import ContactEditError
from ..bridge.mesh import mean_scale, polygon_corners
from ..grasp.solve import write_report
from ..patches.common import get_object
from ..reporting import reports_errors
from ..store import patches

SOURCES = [("COLOR_ATTRIBUTE", "Color Attribute", "A colour attribute (vertex or face corner)"),
           ("FLOAT_ATTRIBUTE", "Float Attribute", "A float attribute (vertex or face corner)"),
           ("IMAGE", "Image Texture", "An image (datablock name or file) over a UV map"),
           ("FILE", "Property File", "Per-vertex values in a .npy, .npz or .ply file")]
MODELS = [("AE", "AE", "One AE patch per region with its default axis, stored on the object"),
          ("BOUNDARY", "Boundary (report only)",
           "The Boundary patch of each region (its loops) in the JSON report; nothing is stored "
           "(the object's patch list holds AE patches)")]


def _attribute(me, name, kinds, what):
    if name:
        att = me.attributes.get(name)
    elif "FLOAT_COLOR" in kinds:
        ac = me.color_attributes.active_color
        att = me.attributes.get(ac.name) if ac is not None else None
    else:
        att = next((a for a in me.attributes if a.data_type == "FLOAT" and a.domain in {"POINT", "CORNER"}
                    and not a.name.startswith(".")), None)
    if att is None or att.data_type not in kinds or att.domain not in {"POINT", "CORNER"}:
        have = ", ".join(a.name for a in me.attributes if a.data_type in kinds and not a.name.startswith("."))
        raise ContactEditError(f"{me.name} has no {what} {repr(name) if name else '(active)'} on its vertices "
                               f"or face corners"
                               f" (it has: {have or 'none'})")
    return att


def _per_vertex(me, att, values):
    """Values of a POINT or CORNER attribute (n,) -> per vertex (mean over corners)."""
    if att.domain == "POINT":
        return values
    vi = np.empty(len(me.loops), np.int32)
    me.loops.foreach_get("vertex_index", vi)
    n = len(me.vertices)
    cnt = np.bincount(vi, minlength=n)
    tot = np.bincount(vi, weights=values, minlength=n)
    return np.divide(tot, cnt, out=np.zeros(n), where=cnt > 0)


def attribute_values(obj, source, name="", channel=-1):
    """Per-vertex (V,) float64 of a colour or float attribute of ``obj``."""
    me = obj.data
    if source == "COLOR_ATTRIBUTE":
        att = _attribute(me, name, {"FLOAT_COLOR", "BYTE_COLOR"}, "colour attribute")
        col = np.empty(4 * len(att.data), np.float32)
        att.data.foreach_get("color", col)
        col = col.reshape(-1, 4).astype(float)
        if channel > 3:
            raise ContactEditError(f"channel must be -1 (the mean of R, G, B) or 0-3, got {channel}")
        vals = col[:, :3].mean(axis=1) if channel < 0 else col[:, channel]
    else:
        att = _attribute(me, name, {"FLOAT"}, "float attribute")
        vals = np.empty(len(att.data), np.float32)
        att.data.foreach_get("value", vals)
        vals = vals.astype(float)
    return _per_vertex(me, att, vals)


def corner_loops(me, F, tri_poly):
    """Loop (face corner) index of every corner of the triangles ``F`` (m, 3)
    of :func:`bridge.mesh.mesh_triangles` (polygon ``tri_poly``)."""
    corners, sizes = polygon_corners(me)
    start = np.empty(len(me.polygons), np.int32)
    me.polygons.foreach_get("loop_start", start)
    offs = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    loop = np.repeat(start.astype(np.int64) - offs, sizes) + np.arange(int(sizes.sum()))
    poly = np.repeat(np.arange(len(sizes), dtype=np.int64), sizes)
    key = poly * (len(me.vertices) + 1) + corners
    order = np.argsort(key, kind="stable")
    want = np.repeat(tri_poly, 3) * (len(me.vertices) + 1) + F.reshape(-1)
    pos = np.searchsorted(key[order], want)
    return loop[order[np.clip(pos, 0, len(order) - 1)]].reshape(-1, 3)


def image_pixels(image_ref):
    """(H, W, C) float32 pixels of an image datablock (by name) or an image
    file (loaded, read, removed again), row 0 at the bottom (v = 0)."""
    img = bpy.data.images.get(image_ref) if image_ref else None
    loaded = None
    if img is None:
        if not image_ref:
            raise ContactEditError("image: give an image datablock name or an image file")
        path = bpy.path.abspath(image_ref)
        try:
            img = loaded = bpy.data.images.load(path, check_existing=False)
        except RuntimeError:
            raise ContactEditError(f"No image called {image_ref!r} and no image file at {path}") from None
    try:
        W, H = img.size
        C = img.channels
        if W * H == 0 or C == 0:
            raise ContactEditError(f"Image {img.name!r} has no pixels (is the file missing?)")
        px = np.empty(W * H * C, np.float32)
        img.pixels.foreach_get(px)
        return px.reshape(H, W, C)
    finally:
        if loaded is not None:
            bpy.data.images.remove(loaded)


def texture_values(obj, mesh, image_ref, uv_map="", channel=-1):
    from ...contact_edit import contact_maps as cm
    from ..bridge.mesh import mesh_triangles
    me = obj.data
    uvl = me.uv_layers.get(uv_map) if uv_map else me.uv_layers.active
    if uvl is None:
        have = ", ".join(u.name for u in me.uv_layers)
        raise ContactEditError(f"{obj.name} has no UV map {uv_map or '(active)'} (it has: {have or 'none'}): "
                               f"unwrap it first")
    uv = np.empty(2 * len(me.loops), np.float32)
    uvl.data.foreach_get("uv", uv)
    _, F, tri_poly = mesh_triangles(me)
    corner_uv = uv.reshape(-1, 2).astype(float)[corner_loops(me, F, tri_poly)]
    return cm.sample_texture(mesh, corner_uv, image_pixels(image_ref), None if channel < 0 else channel)


def map_values(op, obj, mesh):
    from ...contact_edit import contact_maps as cm
    if op.source in {"COLOR_ATTRIBUTE", "FLOAT_ATTRIBUTE"}:
        vals = attribute_values(obj, op.source, op.attribute, op.channel)
    elif op.source == "IMAGE":
        vals = texture_values(obj, mesh, op.image, op.uv_map, op.channel)
    else:
        if not op.filepath:
            raise ContactEditError("filepath: give the .npy, .npz or .ply file of the contact map")
        vals = cm.read_property_file(bpy.path.abspath(op.filepath), op.key or None)
    return cm.check_values(mesh, vals, f"contact map of {obj.name}")


def import_contact_map(op, obj):
    """Everything the operator does; returns its JSON report."""
    from ...contact_edit import contact_maps as cm
    if not op.name.strip():
        raise ContactEditError("name: give the patches a name")
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    mesh = patches.surface(obj)
    vals = map_values(op, obj, mesh)
    s2 = mean_scale(obj.matrix_world) ** 2
    res = cm.import_map(mesh, vals, op.threshold, op.min_area / s2,
                        "AE" if op.model == "AE" else "Boundary", op.name.strip())
    regions = []
    for r, b, p in zip(res.regions, res.boundaries, res.patches):
        regions.append({"area": r.area * s2, "area_local": r.area, "faces": int(r.faces.sum()),
                        "vertices": int(len(r.vertices)), "peak": r.peak, "loops": b.n_loops,
                        "loop_kinds": list(b.loop_kinds)})
    names = []
    if op.model == "AE":
        points = [p.reconstruct() for p in res.patches]          # everything that can fail, first
        for reg, p, pts in zip(regions, res.patches, points):
            item = patches.add_patch(obj, p, p.name, points=pts)
            names.append(item.name)
            reg.update(name=item.name, points=int(p.count), axis_points=int(p.axis.count),
                       missed=int(p.missed.sum()))
    else:
        for reg, b in zip(regions, res.boundaries):
            reg.update(name=b.name, points=int(b.count), boundary=b.to_dict())
    return {"object": obj.name, "source": op.source, "model": op.model, "threshold": op.threshold,
            "min_area": op.min_area, "values": {"min": float(vals.min()), "max": float(vals.max()),
                                                "mean": float(vals.mean())},
            "regions": regions, "dropped": res.dropped, "patches": names,
            "area_units": "world units squared (area_local: object units squared)"}


class CONTACTEDIT_OT_import_contact_map(bpy.types.Operator):
    """Make contact patches from a contact map (colours, a float attribute, an image over the UVs, or a file): one per region above the threshold"""
    bl_idname = "contact_edit.import_contact_map"
    bl_label = "Import Contact Map"
    bl_options = {"REGISTER", "UNDO"}

    object: StringProperty(name="Object", description="Mesh object (empty: active)")
    source: EnumProperty(name="Source", items=SOURCES, default="COLOR_ATTRIBUTE")
    attribute: StringProperty(name="Attribute", description="Attribute name (empty: the active colour "
                                                            "attribute, or the first float attribute)")
    channel: IntProperty(name="Channel", default=-1, min=-1, max=3,
                         description="Colour channel 0-3 (-1: the mean of R, G, B)")
    image: StringProperty(name="Image", description="Image datablock name, or an image file to sample")
    uv_map: StringProperty(name="UV Map", description="Empty: the active UV map")
    filepath: StringProperty(name="File", subtype="FILE_PATH", description=".npy, .npz or .ply per-vertex values")
    key: StringProperty(name="Key", description="Array (.npz) or vertex property (.ply); empty: 'contact' "
                                                "or the only one")
    threshold: FloatProperty(name="Threshold", default=0.5, soft_min=0.0, soft_max=1.0,
                             description="A face is in contact when its three vertices reach this value")
    min_area: FloatProperty(name="Min Area", default=0.0, min=0.0, unit="AREA", precision=6,
                            description="Drop regions smaller than this (world units²)")
    model: EnumProperty(name="Model", items=MODELS, default="AE")
    name: StringProperty(name="Name", default="Contact")
    report_path: StringProperty(name="Report Path", subtype="FILE_PATH", default="",
                                description="Write the JSON report here ('//' = next to the .blend file)")

    @reports_errors
    def execute(self, context):
        obj = get_object(context, self.object)
        rep = import_contact_map(self, obj)
        write_report(self.report_path, rep)
        n = len(rep["regions"])
        self.report({"INFO"}, f"{obj.name}: {n} contact region{'s' if n != 1 else ''}"
                              f"{' stored as ' + ', '.join(rep['patches']) if rep['patches'] else ''}")
        return {"FINISHED"}


_classes = (CONTACTEDIT_OT_import_contact_map,)
register, unregister = bpy.utils.register_classes_factory(_classes)
