# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): our own n-gon triangulation on the default hand after a partial
subdivide (Blender's loop triangles give slivers there), and the Repair Mesh
operator on a mesh with each defect class (the original untouched, the copy
valid, stored patches mapped onto it)."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from contact_edit_ext.contact_edit import AEPatch, ContactEditError, SurfaceMesh   # noqa: E402
from contact_edit_ext.operators.bridge.mesh import (mesh_arrays, mesh_from_arrays,  # noqa: E402
                                                    mesh_triangles, triangle_polygons)
from contact_edit_ext.operators.bridge.surfaces import PosedSurface, surface  # noqa: E402
from contact_edit_ext.operators.store import patches                      # noqa: E402

SCENE = ROOT / "assets" / "default_scene.blend"
ops = bpy.ops.contact_edit
pytestmark = pytest.mark.usefixtures("registered")


def _subdivide_some(obj, step=97, cuts=2):
    import bmesh
    me = obj.data
    bm = bmesh.new()
    bm.from_mesh(me)
    bm.edges.ensure_lookup_table()
    bmesh.ops.subdivide_edges(bm, edges=[bm.edges[i] for i in range(0, 2000, step)], cuts=cuts,
                              use_grid_fill=False)
    bm.to_mesh(me)
    bm.free()
    me.update()


def _blender_triangles(me):
    me.calc_loop_triangles()
    T = np.empty(3 * len(me.loop_triangles), np.int32)
    me.loop_triangles.foreach_get("vertices", T)
    P = np.empty(len(me.loop_triangles), np.int32)
    me.loop_triangles.foreach_get("polygon_index", P)
    return T.reshape(-1, 3).astype(np.int64), P.astype(np.int64)


def test_subdivided_hand_is_usable():
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    hand = bpy.data.objects["CE_Hand"]
    fp0 = surface(hand).fingerprint
    V0, F0 = mesh_arrays(hand.data)
    assert np.array_equal(F0, np.asarray(_blender_triangles(hand.data)[0]))   # triangles kept as they are
    _subdivide_some(hand)
    me = hand.data
    sizes = np.empty(len(me.polygons), np.int32)
    me.polygons.foreach_get("loop_total", sizes)
    assert (sizes > 3).sum() >= 40                                            # n-gons with collinear corners
    T, P = _blender_triangles(me)
    V = np.asarray(mesh_arrays(me)[0])
    with pytest.raises(ContactEditError, match="sliver|degenerate"):
        SurfaceMesh(V, T)                                                    # what Blender gives
    V, F, tp = mesh_triangles(me)
    mesh = SurfaceMesh(V, F)                                                 # ours is valid
    assert np.array_equal(tp, P) and np.array_equal(tp, triangle_polygons(me))   # same polygon numbering
    from contact_edit_ext.contact_edit.validation import face_quality
    assert face_quality(V, F).min() > 1e-3
    tri = sizes[tp] == 3
    assert np.array_equal(F[tri], T[tri])                                    # untouched triangles
    rest = surface(hand)
    assert rest.fingerprint == mesh.fingerprint != fp0                       # (re-project needed)
    # a ray hit on each n-gon maps into one of that polygon's triangles
    posed = PosedSurface(hand)
    for p in np.flatnonzero(sizes > 3)[:10]:
        t = np.flatnonzero(tp == p)[0]
        hit = posed.V[F[t]].mean(0)
        f, b = posed.from_hit(int(p), hit)
        assert tp[f] == p and np.linalg.norm(posed.positions([f], b[None])[0] - hit) < 1e-9
    # the artist's loop on it: paint, pack, translate (no solve)
    from assets.hand import skeleton
    bone = [x for x in skeleton() if x["name"] == "index.03"][0]
    S = bone["head"] + np.linspace(0.2, 0.8, 6)[:, None] * (bone["tail"] - bone["head"]) + 0.02 * bone["z"]
    f, b = rest.closest_points(S)
    S = rest.positions(f, b)
    assert ops.paint(object=hand.name, stroke=[{"name": "", "co": tuple(p)} for p in S],
                     radius=0.004, spacing=0.001) == {"FINISHED"}
    item = patches.item_at(hand, -1)
    p = patches.read(hand, item)
    assert p.count > 30
    rf, rb = p.reconstruct()
    assert np.linalg.norm(rest.positions(rf, rb) - patches.positions(item), axis=1).max() < 1e-5


def test_quads_split_like_blender():
    """A quad mesh keeps Blender's triangles (so its fingerprint): diagonal
    0-2 unless the quad folds over it."""
    rng = np.random.default_rng(0)
    import bmesh
    me = bpy.data.meshes.new("quads")
    bm = bmesh.new()
    for _ in range(200):
        P = rng.normal(size=(4, 3)) * [1, 1, 0.3] + np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]) * 1.5
        bm.faces.new([bm.verts.new(p) for p in P])
    bm.to_mesh(me)
    bm.free()
    V, F, tp = mesh_triangles(me)
    T, P = _blender_triangles(me)
    assert np.array_equal(tp, P)
    same = (np.sort(F, 1) == np.sort(T, 1)).all(1)
    assert same.mean() >= 0.99, same.mean()
    bpy.data.meshes.remove(me)


# ---------------------------------------------------------------- the operator
def _sphere(n=400):
    from scipy.spatial import ConvexHull
    i = np.arange(n) + 0.5
    phi, th = np.arccos(1 - 2 * i / n), np.pi * (1 + 5 ** 0.5) * i
    P = np.column_stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)])
    F = ConvexHull(P).simplices
    c = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    F[np.einsum("ij,ij->i", c, P[F].mean(1)) < 0] = F[np.einsum("ij,ij->i", c, P[F].mean(1)) < 0][:, [0, 2, 1]]
    return P, F


def _defects():
    """A sphere with one of each defect class; returns (V, F, expected kinds).
    (A face repeating a vertex cannot be stored in a Blender mesh: its
    validate() drops it; the unit tests cover that class.)"""
    V, F = _sphere()
    h = np.linalg.norm(V[F[:, 1]] - V[F[:, 0]], axis=1).mean()
    n = len(V)
    a, b, c = F[10]
    extra_v = [0.5 * (V[a] + V[b]) + 1e-9 * h * np.array([0.2, 0.3, 0.9]),    # n: a cap sliver apex
               V[0] * 1.2 + [0.05, 0, 0], V[0] * 1.2 + [0, 0.05, 0],           # n+1, n+2: a pinned fan
               0.5 * (V[F[40, 0]] + V[F[40, 1]]) * 1.1,                         # n+3: a fin tip
               V[F[60, 1]] + 1e-9]                                              # n+4: near-duplicate
    F2 = F.copy()
    F2[3] = F2[3][[0, 2, 1]]                                                    # flipped face
    F2[60] = [F2[60, 0], n + 4, F2[60, 2]]                                      # uses the duplicate
    Fe = [[a, b, n], [b, c, n], [c, a, n],                                      # fan around the apex
          [0, n + 1, n + 2],                                                    # non-manifold vertex 0
          [F[40, 0], F[40, 1], n + 3]]                                          # non-manifold edge
    F2 = np.vstack([np.delete(F2, 10, axis=0), Fe])
    Vs, Fs = _sphere(40)
    V2 = np.vstack([V, extra_v, 0.1 * Vs + [3, 0, 0]])
    F2 = np.vstack([F2, Fs + n + len(extra_v)])                                  # a second small part
    return V2, F2, {"weld", "flip", "non_manifold_vertex", "non_manifold_edge",
                    "flipped_face", "dropped_component", "unreferenced_vertex"}


def test_repair_operator(tmp_path):
    bpy.ops.wm.read_homefile(use_empty=True)
    V, F, kinds = _defects()
    me = mesh_from_arrays(bpy, "Broken", V, F)
    obj = bpy.data.objects.new("Broken", me)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = (0.5, 0, 0)
    bpy.context.view_layer.update()
    V0, F0 = mesh_arrays(me)
    with pytest.raises(ContactEditError):
        surface(obj)
    # a stored patch on the broken mesh (as if made before it broke): its rest positions
    good = SurfaceMesh.repaired(V0, F0)
    rng = np.random.default_rng(0)
    c = good.V[100]
    near = np.flatnonzero(np.linalg.norm(good.V[good.F].mean(1) - c, axis=1) < 0.4)
    fi = rng.choice(near, 80)
    bi = rng.dirichlet([2, 2, 2], 80)
    item = patches.add_patch(obj, AEPatch.from_points(good, fi, bi, name="Pad"))
    item.fingerprint = "old"
    P_stored = patches.positions(item)
    out = tmp_path / "repair.json"
    assert ops.repair_mesh(object="Broken", report_path=str(out)) == {"FINISHED"}
    V1, F1 = mesh_arrays(me)                                                  # the original: unchanged
    assert np.array_equal(V1, V0) and np.array_equal(F1, F0) and obj.contact_edit.patches[0].fingerprint == "old"
    new = bpy.data.objects["Broken.repaired"]
    assert np.allclose(np.array(new.matrix_world), np.array(obj.matrix_world))
    rep = json.loads(out.read_text())
    assert kinds <= {e["kind"] for e in rep["changes"]}, rep["changes"]
    assert rep["copy"] == new.name and rep["patches"][0]["name"] == "Pad"
    mesh = surface(new)                                                       # valid
    h = mesh.mean_edge_length
    assert mesh.n_faces == len(_sphere()[1]) + 2                 # the apex's fan of 3, its cap flipped
    it = patches.item_at(new, 0)
    p = patches.read(new, it)
    assert p.count == 80 and rep["patches"][0]["max_offset"] < 0.1 * h
    rf, rb = p.reconstruct()
    assert np.linalg.norm(mesh.positions(rf, rb) - P_stored, axis=1).max() < 0.1 * h
    # a solve-free operation on the copy
    assert ops.rotate(object=new.name, angle=0.3) == {"FINISHED"}
    # a clean mesh needs no repair and gets no copy
    assert ops.repair_mesh(object=new.name) == {"FINISHED"}
    assert "Broken.repaired.repaired" not in bpy.data.objects
    with pytest.raises(RuntimeError, match="No object named"):
        ops.repair_mesh(object="Nope")
