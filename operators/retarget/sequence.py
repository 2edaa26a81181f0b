# SPDX-License-Identifier: GPL-3.0-or-later
"""The source motion read from Blender, frame by frame, as a
``solvers.retarget.contacts.SourceSequence``.

Per frame the scene is set to that frame and the source hand's *evaluated*
mesh is read (whatever moves its vertices: an armature, shape keys, a mesh
cache), with the object's and the table's evaluated world matrices.  No
source skeleton is read.  The scene's frame is put back afterwards.
World space, metres (scene units)."""
import numpy as np

from ...contact_edit.errors import ContactEditError
from ..bridge.mesh import evaluated_arrays, mesh_arrays
from ..bridge.surfaces import surface

GIVEN_CONTACTS = "contact_edit_contacts"      # object custom property: see given_contacts()


def frame_range(context, s):
    sc = context.scene
    start = sc.frame_start if s.frame_start < 0 else s.frame_start
    end = sc.frame_end if s.frame_end < 0 else s.frame_end
    if end < start:
        raise ContactEditError(f"The frame range is empty ({start}..{end})")
    return np.arange(start, end + 1)


def _rigid(M):
    """(world matrix without scale, per-axis scale (3,)) of an object matrix
    M = [R diag(s) | t] (no shear)."""
    M = np.asarray(M, float)
    S = np.linalg.norm(M[:3, :3], axis=0)
    if (S <= 0).any():
        raise ContactEditError("An object has zero scale")
    U, _, Vt = np.linalg.svd(M[:3, :3] / S)
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = U @ Vt, M[:3, 3]
    return out, S


def table_box(obj, depsgraph):
    """The table as an analytic ``problem.Box``: the object's local bounds,
    scaled, around their centre, in world space."""
    from ...solvers.retarget.problem import Box
    V, _, M = evaluated_arrays(obj, depsgraph)
    if not len(V):
        raise ContactEditError(f"The table {obj.name} has no vertices")
    lo, hi = V.min(axis=0), V.max(axis=0)
    centre = M @ np.append(0.5 * (lo + hi), 1.0)
    R, S = _rigid(M)
    R[:3, 3] = centre[:3]
    half = 0.5 * (hi - lo) * S
    if (half <= 0).any():
        raise ContactEditError(f"The table {obj.name} is flat: give it a thickness")
    return Box(R, half)


def given_contacts(obj, n_vertices, frames):
    """Per-frame object vertex indices stored on the object by the GRAB
    importer (``obj[GIVEN_CONTACTS]`` = {"frames": [...], "counts": [...],
    "vertices": [...]}: scene frames with contacts, contacts per such frame,
    the vertex indices flattened), or None."""
    d = obj.get(GIVEN_CONTACTS)
    if d is None:
        return None
    try:
        fr = np.asarray(d["frames"], np.int64)
        counts = np.asarray(d["counts"], np.int64)
        verts = np.asarray(d["vertices"], np.int64)
    except (KeyError, TypeError, ValueError) as e:
        raise ContactEditError(f"{obj.name}'s stored contacts are damaged ({e}): import them again") from None
    if len(fr) != len(counts) or counts.sum() != len(verts) or (len(verts) and (verts.min() < 0 or
                                                                               verts.max() >= n_vertices)):
        raise ContactEditError(f"{obj.name}'s stored contacts do not match its mesh: import them again")
    starts = np.concatenate([[0], np.cumsum(counts)])
    by_frame = {int(f): verts[starts[i]:starts[i + 1]] for i, f in enumerate(fr)}
    return [by_frame.get(int(f), np.zeros(0, np.int64)) for f in frames]


def read_sequence(context, source, obj, table=None, frames=None):
    """The ``SourceSequence`` of ``source`` (mesh) manipulating ``obj``
    (mesh) over ``frames`` (scene frames; default the scene range)."""
    gen = iter_sequence(context, source, obj, table, frames)
    while True:
        try:
            next(gen)
        except StopIteration as e:
            return e.value


def iter_sequence(context, source, obj, table=None, frames=None):
    """:func:`read_sequence` as a generator: yields (done, total) per frame,
    returns the ``SourceSequence``; closing it puts the frame back."""
    from ...solvers.retarget.contacts import SourceSequence
    if source is None or source.type != "MESH":
        raise ContactEditError("Choose the source hand (a mesh) in the Retarget panel")
    if obj is None or obj.type != "MESH":
        raise ContactEditError("Choose the object the source hand manipulates in the Retarget panel")
    if obj == source:
        raise ContactEditError("The object and the source hand must be different meshes")
    sc = context.scene
    frames = np.arange(sc.frame_start, sc.frame_end + 1) if frames is None else np.asarray(frames, np.int64)
    rest = surface(source)                        # the topology the patches use
    Fh = rest.F
    Vo, Fo = mesh_arrays(obj.data)
    now = sc.frame_current, sc.frame_subframe
    HV, OM = [], []
    box = None
    try:
        for i, f in enumerate(frames):
            sc.frame_set(int(f))
            dg = context.evaluated_depsgraph_get()
            V, F, M = evaluated_arrays(source, dg)
            if len(V) != rest.n_vertices or len(F) != len(Fh):
                raise ContactEditError(f"{source.name} changes its vertex count at frame {f}: the source "
                                       "hand must keep one topology over the motion")
            HV.append(V @ M[:3, :3].T + M[:3, 3])
            Mo, S = _rigid(obj.evaluated_get(dg).matrix_world)
            Vo_s = Vo * S               # the object's scale folded into its local mesh (its motion is rigid)
            OM.append(Mo)
            if table is not None and box is None:
                box = table_box(table, dg)
            yield i + 1, len(frames)
    finally:
        sc.frame_set(now[0], subframe=now[1])
    return SourceSequence(np.array(HV), Fh, Vo_s, Fo, np.array(OM), fps=sc.render.fps / sc.render.fps_base,
                          frames=frames, table=box, given_contacts=given_contacts(obj, len(Vo), frames),
                          object_name=obj.name)
