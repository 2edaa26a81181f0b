# SPDX-License-Identifier: GPL-3.0-or-later
"""The retargeting annotations (thesis 6.2.3) between Blender and the solvers.

Charts and markers are named patches, drawn with the artist tools: a chart
pairs the axis of a source patch with the axis of a target patch; a marker
pairs the points of a source patch with those of a target patch.  This
module reads them into ``solvers.retarget.atlas.Atlas`` and
``solvers.retarget.pipeline.Markers``, and draws a first set from an
armature's finger chains (``annotate_from_bones``) for the artist to edit.
"""
import numpy as np

from ...contact_edit.errors import ContactEditError
from ..bridge.surfaces import surface
from ..store import patches as store
from ..store.reading import read, surface_points


def _item(obj, name, role):
    for it in obj.contact_edit.patches:
        if it.name == name:
            return it
    raise ContactEditError(f"The {role} hand {obj.name} has no patch named {name!r}: paint it or fix the name")


def reference_mesh(context, source, frame):
    """The source's SurfaceMesh the atlas is built on: the mesh data
    (``frame`` < 0) or the evaluated shape at ``frame`` (world, metres);
    and a function mapping rest-mesh axes onto it."""
    from ...contact_edit.mesh import SurfaceMesh
    from ..bridge.mesh import world_arrays
    rest = surface(source)
    if frame < 0:
        return rest, lambda ax: ax
    sc = context.scene
    now = sc.frame_current
    try:
        sc.frame_set(int(frame))
        V, _ = world_arrays(source, evaluated=True)
    finally:
        sc.frame_set(now)
    mesh = SurfaceMesh(V, rest.F)

    def moved(ax):
        """The rest axis on the reference shape: the start direction carried
        by the start face's deformation; lengths and turning angles kept
        (intrinsic)."""
        f = int(ax.start_face)
        E0 = rest.V[rest.F[f, 1:]] - rest.V[rest.F[f, 0]]
        E1 = mesh.V[mesh.F[f, 1:]] - mesh.V[mesh.F[f, 0]]
        coef = np.linalg.lstsq(E0.T, np.asarray(ax.start_dir, float), rcond=None)[0]
        d = coef @ E1
        n = mesh.face_normals[f]
        d = d - n * (d @ n)
        return ax.copy(mesh=mesh, start_dir=d / np.linalg.norm(d))
    return mesh, moved


def atlas_from_settings(context, s, source_mesh=None, moved=None, radius=None, scales=None):
    """The :class:`Atlas` of the panel's charts; ``radius`` (scene units)
    and ``scales`` ('EXPLICIT' | 'AUTO') default to the panel's Chart Radius
    and Chart Scales."""
    from ...solvers.retarget.atlas import Atlas, Chart
    if not len(s.charts):
        raise ContactEditError("No charts: pair an axis on the source hand with one on the target hand")
    if s.target_hand is None:
        raise ContactEditError("Choose the target skin in the Retarget panel")
    if source_mesh is None:
        source_mesh, moved = reference_mesh(context, s.source, s.reference_frame)
    tgt = surface(s.target_hand)
    charts = []
    for c in s.charts:
        sp = read(s.source, _item(s.source, c.source_patch, "source"))
        tp = read(s.target_hand, _item(s.target_hand, c.target_patch, "target")) if c.target_patch else None
        charts.append(Chart(moved(sp.axis), None if tp is None else tp.axis, c.radial_scale, c.axis_scale,
                            name=c.source_patch, radius=c.radius or None, anchor=c.anchor.lower()))
    return Atlas(source_mesh, tgt, charts, radius=s.chart_radius if radius is None else radius,
                 scales=(s.chart_scales if scales is None else scales).lower())


def _has_patch(obj, name):
    return any(it.name == name for it in obj.contact_edit.patches)


def marker_points(obj, name, role):
    """(faces, bary) of a marker set: the points of the patch ``name``, or
    the vertices of the vertex group ``name`` (in vertex order)."""
    from ...solvers.retarget.contacts import vertex_points
    if _has_patch(obj, name):
        p = surface_points(obj, _item(obj, name, role))
        return p.faces, p.bary
    g = obj.vertex_groups.get(name)
    if g is None:
        raise ContactEditError(f"The {role} hand {obj.name} has no patch or vertex group named {name!r}")
    idx = np.array([v.index for v in obj.data.vertices if any(x.group == g.index for x in v.groups)], np.int64)
    if not len(idx):
        raise ContactEditError(f"The vertex group {name!r} of {obj.name} is empty")
    mesh = surface(obj)
    return vertex_points(mesh.F, mesh.n_vertices, idx)


def markers_from_settings(s):
    """The :class:`Markers` of the panel's marker pairs (each side a patch
    or a vertex group)."""
    from ...solvers.retarget.pipeline import Markers
    if not len(s.markers):
        raise ContactEditError("No markers: pair a few marker points (patches or vertex groups) on the source "
                               "and the target hand")
    parts = []
    for m in s.markers:
        sf, sb = marker_points(s.source, m.source_patch, "source")
        tf, tb = marker_points(s.target_hand, m.target_patch, "target")
        if m.mode == "AREA":
            if len(sf) != len(tf):
                raise ContactEditError(f"Marker {m.source_patch!r} -> {m.target_patch!r}: an area marker needs as "
                                       f"many target points as source points ({len(sf)} vs {len(tf)}): "
                                       "transfer the source patch, or use Many to One")
            parts.append(Markers(sf, sb, tf, tb, np.full(len(sf), m.weight), [m.source_patch] * len(sf)))
        elif m.mode == "POINT":
            parts.append(Markers(sf[:1], sb[:1], tf[:1], tb[:1], [m.weight], [m.source_patch]))
        else:
            mk = Markers.many_to_one(sf[0], sb[0], tf, tb, m.source_patch)
            mk.weights *= m.weight
            parts.append(mk)
    return Markers.joined(parts)


# ---------------------------------------------------------------- from bones
PALM_AXES = {"Z": (2, 1.0), "-Z": (2, -1.0), "X": (0, 1.0), "-X": (0, -1.0)}


def finger_chains(arm_obj, root=None):
    """Finger chains of an armature: from each child of the root bone (the
    first root bone by default) down its first children to a leaf; only
    chains of deform bones.  Returns [(name, [bones])]."""
    bones = arm_obj.data.bones
    roots = [b for b in bones if b.parent is None]
    if not roots:
        raise ContactEditError(f"{arm_obj.name} has no bones")
    r = bones.get(root) if root else roots[0]
    if r is None:
        raise ContactEditError(f"{arm_obj.name} has no bone {root!r}")
    chains = []
    for c in r.children:
        chain = [c]
        while chain[-1].children:
            kids = [k for k in chain[-1].children if k.use_deform] or list(chain[-1].children)
            chain.append(kids[0])
        chain = [b for b in chain if b.use_deform]
        if chain:
            chains.append((c.name.split(".")[0].split("_")[0] or c.name, chain))
    if not chains:
        raise ContactEditError(f"{arm_obj.name} has no finger chains under {r.name}")
    return r, chains


def _finger(arm_obj, name, chain, palm_axis, to_local):
    """FingerBones of a chain in the skin's object space (``to_local`` the
    4x4 skin <- world matrix)."""
    from ...solvers.retarget.annotate import FingerBones, consistent_palm
    M = to_local @ np.array(arm_obj.matrix_world)
    i, sign = PALM_AXES[palm_axis]
    H = np.array([M @ np.append(np.array(b.head_local), 1.0) for b in chain])[:, :3]
    T = np.array([M @ np.append(np.array(b.tail_local), 1.0) for b in chain])[:, :3]
    Z = np.array([sign * (M[:3, :3] @ np.array(b.matrix_local)[:3, i]) for b in chain])
    return FingerBones(name, H, T, consistent_palm(Z / np.linalg.norm(Z, axis=1, keepdims=True)))


def _vertex_group(obj, name, vertices):
    """(Re)make the vertex group ``name`` holding ``vertices`` (weight 1)."""
    g = obj.vertex_groups.get(name)
    if g is not None:
        obj.vertex_groups.remove(g)
    g = obj.vertex_groups.new(name=name)
    g.add([int(v) for v in vertices], 1.0, "REPLACE")
    return g


def _nearest_vertex(mesh, faces, bary):
    """The vertex of each surface point's face with the largest weight."""
    return mesh.F[faces, np.argmax(bary, axis=1)]


def annotate_from_bones(skin_obj, arm_obj, palm_axis="Z", root=None, prefix=""):
    """Draw a first set of annotations on ``skin_obj`` from the armature's
    rest bones: an axis patch '<finger> axis' per finger chain and 'palm
    axis' along the palm side of the root bone, and marker
    vertex groups 'tip <finger>' and 'knuckle <finger>' (one vertex each).
    Returns {finger: axis patch name}."""
    from ...contact_edit.ae import AEPatch
    from ...solvers.retarget.annotate import finger_axis, finger_markers
    if palm_axis not in PALM_AXES:
        raise ContactEditError(f"palm_axis must be one of {sorted(PALM_AXES)}, got {palm_axis!r}")
    rest = surface(skin_obj)
    to_local = np.linalg.inv(np.array(skin_obj.matrix_world))
    r, chains = finger_chains(arm_obj, root)
    out = {}
    palm = _finger(arm_obj, "palm", [r], palm_axis, to_local)
    try:
        ax = finger_axis(rest, palm)
    except ContactEditError:
        ax = None                                  # no skin on the palm side of the root bone
    if ax is not None:
        st = ax.walk()
        out["palm"] = store.add_patch(skin_obj, AEPatch.from_points(rest, st.faces, st.bary, axis=ax,
                                                                    name=f"{prefix}palm axis")).name
    for name, chain in chains:
        fb = _finger(arm_obj, name, chain, palm_axis, to_local)
        ax = finger_axis(rest, fb)
        st = ax.walk()
        pf, pb = finger_markers(rest, fb)
        v = _nearest_vertex(rest, pf, pb)
        _vertex_group(skin_obj, f"{prefix}tip {name}", v[:1])
        _vertex_group(skin_obj, f"{prefix}knuckle {name}", v[1:])
        a = store.add_patch(skin_obj, AEPatch.from_points(rest, st.faces, st.bary, axis=ax,
                                                          name=f"{prefix}{name} axis"))
        out[name] = a.name
    return out


def bone_markers(skin_obj, arm_obj, per_bone=8, name="markers"):
    """Area markers spread over the skin: for every deform bone with skin,
    ``per_bone`` vertices it dominates (farthest-point sampled), all in the
    vertex group ``name``.  Returns the vertex count."""
    from ...solvers.retarget.problem import sample_vertices
    from ..bridge.rig import _weights
    rest = surface(skin_obj)
    names = [b.name for b in arm_obj.data.bones if b.use_deform]
    W = _weights(skin_obj, names, rest.n_vertices)
    dom = np.argmax(W, axis=1)
    has = W.max(axis=1) > 0
    picked = []
    for i in range(len(names)):
        own = np.flatnonzero((dom == i) & has)
        if len(own) >= per_bone:
            picked.append(own[sample_vertices(rest.V[own], per_bone)])
    if not picked:
        raise ContactEditError(f"{skin_obj.name} has no vertices weighted to {arm_obj.name}'s deform bones")
    v = np.unique(np.concatenate(picked))
    _vertex_group(skin_obj, name, v)
    return len(v)


def copy_by_topology(src_obj, dst_obj, names=None, groups=()):
    """Copy patches (``names``, default all) and vertex groups (``groups``,
    default none; None = all) from ``src_obj`` to ``dst_obj``, a mesh with the same
    triangles (e.g. the rest hand and its vertex-animated bake): the same
    (face, barycentric) points, the axis re-drawn through the same axis
    points (first, middle, last) on the destination's geometry."""
    from ...contact_edit.ae import AEPatch
    a, b = surface(src_obj), surface(dst_obj)
    if a.n_faces != b.n_faces or not np.array_equal(a.F, b.F):
        raise ContactEditError(f"{src_obj.name} and {dst_obj.name} do not share one topology")
    out = []
    for it in src_obj.contact_edit.patches:
        if names is not None and it.name not in names:
            continue
        p = read(src_obj, it)
        pts = surface_points(src_obj, it)
        st = p.axis.walk()
        k = sorted({0, st.count // 2, st.count - 1})
        axis = [(int(st.faces[i]), st.bary[i]) for i in k]
        out.append(store.add_patch(dst_obj, AEPatch.from_points(b, pts.faces, pts.bary, axis=axis,
                                                                 name=it.name)).name)
    for g in src_obj.vertex_groups:
        if groups is not None and g.name not in groups:
            continue
        idx = [v.index for v in src_obj.data.vertices if any(x.group == g.index for x in v.groups)]
        _vertex_group(dst_obj, g.name, idx)
        out.append(g.name)
    return out
