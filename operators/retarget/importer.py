# SPDX-License-Identifier: GPL-3.0-or-later
"""Import a GRAB-derived hand-object sequence into the scene (thesis 6.2.1).

``contact_edit.retarget_import_grab`` reads the ``.npz`` (``solvers.retarget.grab``)
with the object mesh and the hand's faces from OBJ/PLY files (read with
trimesh, vertex order kept: the contacts index it) and builds, through
:func:`build_source_motion` (shared with the generated test scene):

* the **source hand**: one mesh whose vertices move per frame through
  *absolute* shape keys (``Key.use_relative = False``), one key block per
  frame (block i = sequence frame i, the Basis = frame 0), and one F-curve
  on ``Key.eval_time`` keyed at every frame with the block's position
  (linear), so the motion is self-contained in the .blend, scrubbable, and
  each frame's vertices are the evaluated mesh (no skeleton);
* the **object**: a mesh (its file's vertices, its own frame) with a keyed
  location + XYZ Euler per frame (Euler angles kept continuous);
* the **table** (when the file has one): a box mesh of the table's
  dimensions (vertices at +-half extents, so its object scale stays 1)
  with its transform, keyed per frame if it moves;
* the scene's fps (120 for GRAB) and frame range: sequence frame i is
  scene frame ``frame_start + i``.

Stored data (custom properties):

* ``object["contact_edit_contacts"]`` (``sequence.GIVEN_CONTACTS``) =
  ``{"frames": [scene frames with contacts], "counts": [contacts per such
  frame], "vertices": [object vertex indices, flattened], "values": [...]}``
  (``values`` only when the file has them) — read by
  ``sequence.given_contacts``;
* ``hand["contact_edit_contacts"]``: the same layout with hand vertex
  indices, when the file has hand contacts;
* ``hand["contact_edit_source"]`` = ``{"fps", "frame_start", "frames",
  "object", "table", "sign", "file", "dropped"}``: what was imported.

World space, metres.  The operator is not registered here: ``classes``.
"""
import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatVectorProperty, IntProperty, StringProperty

from ...contact_edit.errors import ContactEditError
from ..grasp.ops import REPORT_PATH
from ..grasp.solve import write_report
from ..reporting import reports_errors

CONTACTS = "contact_edit_contacts"
SOURCE = "contact_edit_source"


# ------------------------------------------------------------------ files
def read_mesh_file(path, what):
    """(V (n,3) float64, F (t,3) int64) of an OBJ/PLY file, vertex order kept."""
    import os
    import trimesh
    if not path:
        raise ContactEditError(f"Give the {what} file (OBJ or PLY)")
    full = os.path.abspath(path)
    if not os.path.isfile(full):
        raise ContactEditError(f"The {what} file does not exist: {path}")
    if os.path.splitext(full)[1].lower() not in (".obj", ".ply"):
        raise ContactEditError(f"The {what} file must be an OBJ or PLY file: {path}")
    try:
        m = trimesh.load(full, process=False, force="mesh")
    except Exception as e:              # trimesh raises many types on bad files
        raise ContactEditError(f"Could not read the {what} file {path}: {e}") from None
    V, F = np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)
    if len(V) == 0 or len(F) == 0:
        raise ContactEditError(f"The {what} file {path} has no triangles")
    return V, F


# ------------------------------------------------------------------ stored contacts
def write_contacts(obj, per_frame, frame_start, values=None):
    """Store F per-frame vertex index arrays on ``obj`` (module doc layout)."""
    frames = [i for i, c in enumerate(per_frame) if len(c)]
    d = {"frames": [int(frame_start + i) for i in frames],
         "counts": [int(len(per_frame[i])) for i in frames],
         "vertices": np.concatenate([np.asarray(per_frame[i], np.int64) for i in frames]).tolist() if frames else []}
    if values is not None:
        d["values"] = np.concatenate([np.asarray(values[i], float) for i in frames]).tolist() if frames else []
    obj[CONTACTS] = d


def read_contacts(obj, n_frames, frame_start):
    """The per-frame vertex indices stored by :func:`write_contacts` (F int64
    arrays, sequence frames 0..n_frames-1), or None."""
    d = obj.get(CONTACTS)
    if d is None:
        return None
    fr = np.asarray(d["frames"], np.int64) - frame_start
    counts = np.asarray(d["counts"], np.int64)
    verts = np.asarray(d["vertices"], np.int64)
    parts = np.split(verts, np.cumsum(counts)[:-1]) if len(counts) else []
    out = [np.zeros(0, np.int64) for _ in range(n_frames)]
    for f, p in zip(fr, parts):
        if 0 <= f < n_frames:
            out[f] = p
    return out


# ------------------------------------------------------------------ building
class _LinearKeys:
    """New keyframes are linear while inside (the user preference restored)."""

    def __init__(self, context):
        self.edit = context.preferences.edit

    def __enter__(self):
        self.old = self.edit.keyframe_new_interpolation_type
        self.edit.keyframe_new_interpolation_type = "LINEAR"

    def __exit__(self, *exc):
        self.edit.keyframe_new_interpolation_type = self.old


def _new_object(context, name, V, F, collection=None, smooth=True):
    from ..bridge.mesh import mesh_from_arrays
    me = mesh_from_arrays(bpy, name, V, F, smooth=smooth)
    if len(me.vertices) != len(V) or len(me.polygons) != len(F):
        raise ContactEditError(f"{name}: the mesh has invalid (degenerate or repeated) faces that Blender removed "
                               f"({len(F)} -> {len(me.polygons)} faces); repair it first, keeping the vertex order")
    ob = bpy.data.objects.new(name, me)
    (collection or context.scene.collection).objects.link(ob)
    return ob


def animate_vertices(context, obj, vertices, frame_start):
    """Absolute shape keys on ``obj`` (a mesh with V vertices): block i holds
    ``vertices[i]`` (object space) and ``Key.eval_time`` is keyed to block i
    at scene frame ``frame_start + i``."""
    Vs = np.asarray(vertices, np.float32)
    if obj.data.shape_keys is not None:
        obj.shape_key_clear()
    obj.data.vertices.foreach_set("co", Vs[0].ravel())
    basis = obj.shape_key_add(name="frame 0", from_mix=False)
    basis.interpolation = "KEY_LINEAR"
    key = obj.data.shape_keys
    key.use_relative = False
    for i in range(1, len(Vs)):
        kb = obj.shape_key_add(name=f"frame {i}", from_mix=False)
        kb.data.foreach_set("co", Vs[i].ravel())
        kb.interpolation = "KEY_LINEAR"
    with _LinearKeys(context):
        for i, kb in enumerate(key.key_blocks):
            key.eval_time = kb.frame
            key.keyframe_insert("eval_time", frame=frame_start + i)
    key.eval_time = key.key_blocks[0].frame
    return key


def animate_transform(context, obj, matrices, frame_start):
    """Key ``obj``'s location and XYZ Euler rotation to the rigid (F, 4, 4)
    world matrices at scene frames ``frame_start + i`` (no parent); a
    constant transform is set without keys."""
    import mathutils
    M = np.asarray(matrices, float)
    obj.rotation_mode = "XYZ"
    obj.scale = (1.0, 1.0, 1.0)
    still = np.abs(M - M[0]).max() < 1e-12
    prev = None
    with _LinearKeys(context):
        for i, m in enumerate(M if not still else M[:1]):
            mm = mathutils.Matrix(m.tolist())
            e = mm.to_euler("XYZ") if prev is None else mm.to_euler("XYZ", prev)
            obj.location = mm.to_translation()
            obj.rotation_euler = e
            prev = e
            if not still:
                obj.keyframe_insert("location", frame=frame_start + i)
                obj.keyframe_insert("rotation_euler", frame=frame_start + i)


def build_animation(context, hand_vertices, hand_faces, object_obj, object_matrices, fps, table_matrices=None,
                    table_half_extents=None, object_contacts=None, hand_contacts=None, object_values=None,
                    frame_start=1, names=("CE_SourceHand", "CE_Table"), info=None):
    """Build the animated source scene (module doc): returns
    ``{"hand", "object", "table"}`` objects (table None without one).
    ``object_obj`` an existing mesh object (its mesh in its own frame;
    its vertex order is what contacts index)."""
    Vh = np.asarray(hand_vertices, float)
    F = len(Vh)
    if Vh.ndim != 3 or F == 0 or Vh.shape[2] != 3:
        raise ContactEditError(f"The hand vertices must be (frames, vertices, 3), got shape {Vh.shape}")
    Mo = np.asarray(object_matrices, float)
    if Mo.shape != (F, 4, 4):
        raise ContactEditError(f"The object needs one matrix per frame ({F}), got shape {Mo.shape}")
    if object_obj is None or object_obj.type != "MESH":
        raise ContactEditError("Choose the object (a mesh) the hand manipulates")
    sc = context.scene
    fps = float(fps)
    if not fps > 0:
        raise ContactEditError(f"The frame rate must be positive, got {fps}")
    sc.render.fps = max(1, int(round(fps)))
    sc.render.fps_base = sc.render.fps / fps
    sc.frame_start, sc.frame_end = int(frame_start), int(frame_start) + F - 1
    hand = _new_object(context, names[0], Vh[0], hand_faces)
    animate_vertices(context, hand, Vh, frame_start)
    object_obj.parent = None
    animate_transform(context, object_obj, Mo, frame_start)
    table = None
    if table_matrices is not None:
        h = np.asarray(table_half_extents if table_half_extents is not None else (0.5, 0.4, 0.02), float)
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * h
        quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
        tris = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], np.int64)
        table = _new_object(context, names[1], corners, tris, smooth=False)
        animate_transform(context, table, table_matrices, frame_start)
    if object_contacts is not None:
        write_contacts(object_obj, object_contacts, frame_start, object_values)
    if hand_contacts is not None:
        write_contacts(hand, hand_contacts, frame_start)
    hand[SOURCE] = dict({"fps": fps, "frame_start": int(frame_start), "frames": F, "object": object_obj.name,
                         "table": table.name if table is not None else ""}, **(info or {}))
    sc.frame_set(int(frame_start))
    context.view_layer.objects.active = hand
    return {"hand": hand, "object": object_obj, "table": table}


def build_source_motion(context, motion, hand_faces, object_obj, object_contacts=None, hand_contacts=None,
                        frame_start=1, names=("CE_SourceHand", "CE_Table")):
    """:func:`build_animation` of an ``assets.motion.SourceMotion`` (its
    vertices, object matrices, table box and fps)."""
    table = getattr(motion, "table", None)
    return build_animation(context, motion.vertices, hand_faces, object_obj, motion.object_matrices, motion.fps,
                           table_matrices=None if table is None else motion.table_matrices,
                           table_half_extents=None if table is None else table.half_extents,
                           object_contacts=object_contacts, hand_contacts=hand_contacts,
                           frame_start=frame_start, names=names, info={"generated": True})


def evaluated_vertices(context, obj, frames):
    """(len(frames), V, 3) world vertices of ``obj``'s evaluated mesh at
    scene ``frames`` (the scene's frame is put back)."""
    sc = context.scene
    now = sc.frame_current
    out = []
    try:
        for f in frames:
            sc.frame_set(int(f))
            ev = obj.evaluated_get(context.evaluated_depsgraph_get())
            me = ev.to_mesh()
            try:
                V = np.empty(3 * len(me.vertices), np.float32)
                me.vertices.foreach_get("co", V)
            finally:
                ev.to_mesh_clear()
            M = np.array(ev.matrix_world)
            out.append(V.reshape(-1, 3).astype(float) @ M[:3, :3].T + M[:3, 3])
    finally:
        sc.frame_set(now)
    return np.array(out)


SIGN = {"AUTO": "auto", "PLUS": "+", "MINUS": "-"}


def import_grab(context, filepath, object_mesh_path, hand_faces_path, sign="AUTO", drop_rest_frame=False,
                table_size=None, frame_start=1, object_name=None):
    """Read the sequence and build it in the scene: (objects dict, report dict).
    ``table_size`` (3,) full dimensions in metres (None: the file's, or a
    1 x 0.8 x 0.04 m box); ``object_name`` (default the OBJ/PLY file name)."""
    import os
    from ...solvers.retarget import grab
    if sign not in SIGN:
        raise ContactEditError(f"sign must be one of {tuple(SIGN)}, got {sign!r}")
    Vo, Fo = read_mesh_file(object_mesh_path, "object mesh")
    _, Fh = read_mesh_file(hand_faces_path, "hand topology")
    half = None if table_size is None or not np.any(table_size) else 0.5 * np.asarray(table_size, float)
    seq = grab.read_grab(bpy.path.abspath(filepath), Vo, hand_faces=Fh, sign=SIGN[sign],
                         drop_rest_frame=drop_rest_frame, table_half_extents=half)
    name = object_name or os.path.splitext(os.path.basename(object_mesh_path))[0]
    obj = _new_object(context, name, Vo, Fo)
    objs = build_animation(context, seq.hand_vertices, Fh, obj, seq.object_matrices, seq.fps,
                           table_matrices=seq.table_matrices, table_half_extents=seq.table_half_extents,
                           object_contacts=seq.object_contacts, hand_contacts=seq.hand_contacts,
                           object_values=seq.object_contact_values, frame_start=frame_start,
                           info={"sign": seq.sign, "file": str(filepath), "dropped": list(seq.dropped)})
    rep = dict(seq.report(), hand=objs["hand"].name, object=obj.name,
               table_object=objs["table"].name if objs["table"] is not None else None,
               frame_range=[context.scene.frame_start, context.scene.frame_end])
    return objs, rep


class CONTACTEDIT_OT_retarget_import_grab(bpy.types.Operator):
    """Import a GRAB-derived hand-object sequence (.npz) as an animated source hand, object and table"""
    bl_idname = "contact_edit.retarget_import_grab"
    bl_label = "Import GRAB Sequence"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(name="Sequence", subtype="FILE_PATH", description="The .npz sequence file")
    filter_glob: StringProperty(default="*.npz", options={"HIDDEN"})
    object_mesh_path: StringProperty(name="Object Mesh", subtype="FILE_PATH",
                                     description="OBJ/PLY of the object (the vertex order the contacts use)")
    hand_faces_path: StringProperty(name="Hand Topology", subtype="FILE_PATH",
                                    description="OBJ/PLY with the hand's faces (e.g. MANO's 778 vertices)")
    sign: EnumProperty(name="Rotation Sign", default="AUTO", items=(
        ("AUTO", "Auto", "The sign that brings the contacts onto the hand (smaller contact gap)"),
        ("PLUS", "As Stored", "Apply the stored axis-angle as is (column vectors)"),
        ("MINUS", "Negated", "Apply the stored axis-angle negated (GRAB's row vectors)")))
    drop_rest_frame: BoolProperty(name="Drop Rest Frame", default=False,
                                  description="Leave out frame 0 if it is a rest frame (no contacts, hand away)")
    table_size: FloatVectorProperty(name="Table Size", size=3, default=(0.0, 0.0, 0.0), min=0.0, max=100.0,
                                    subtype="XYZ_LENGTH", description="Table box dimensions (0 = from the file)")
    frame_start: IntProperty(name="Start Frame", default=1, min=-1048574, max=1048574,
                             description="Scene frame of the sequence's first frame")
    report_path: REPORT_PATH

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    @reports_errors
    def execute(self, context):
        rp = bpy.path.abspath
        objs, rep = import_grab(context, rp(self.filepath), rp(self.object_mesh_path), rp(self.hand_faces_path),
                                self.sign, self.drop_rest_frame, tuple(self.table_size), self.frame_start)
        rep = dict(rep, operator=self.bl_idname)
        write_report(self.report_path, rep)
        self.report({"INFO"}, f"Imported {rep['frames']} frames at {rep['fps']:g} fps "
                              f"(rotation sign '{rep['sign']}'); " + "; ".join(rep["notes"]))
        return {"FINISHED"}


classes = (CONTACTEDIT_OT_retarget_import_grab,)

