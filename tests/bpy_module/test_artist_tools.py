# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): the artist tools through EXEC with explicit properties (what a
batch script does), the stored patch data across save/reload, the
fingerprint / re-project path, and the modal state machines as plain
objects."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from contact_edit_ext.contact_edit import ContactEditError             # noqa: E402
from contact_edit_ext.operators.store import patches                   # noqa: E402
from contact_edit_ext.operators.modal import ClickState, DragState, StrokeState  # noqa: E402

SCENE = ROOT / "assets" / "default_scene.blend"
ops = bpy.ops.contact_edit
pytestmark = pytest.mark.usefixtures("registered")


@pytest.fixture
def scene():
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    return bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]


def pad_stroke(bone="index.03", n=6):
    """World points along the palm-side pad of a finger bone (the hand rests
    at the origin, palm toward -Z)."""
    from assets.hand import skeleton
    b = [x for x in skeleton() if x["name"] == bone][0]
    t = np.linspace(0.2, 0.8, n)[:, None]
    P = b["head"] + t * (b["tail"] - b["head"]) + 0.02 * b["z"]
    hand = bpy.data.objects["CE_Hand"]
    mesh = patches.surface(hand)
    f, bb = mesh.closest_points(P)
    return mesh.positions(f, bb)


def paint(obj, stroke, **kw):
    return ops.paint(object=obj.name, stroke=[{"name": "", "co": tuple(p)} for p in stroke], **kw)


def stored(obj, i=-1):
    item = patches.item_at(obj, i)
    return item, patches.read(obj, item)


def test_paint_add_erase_and_errors(scene):
    hand, mug = scene
    S = pad_stroke()
    assert paint(hand, S, radius=0.004, spacing=0.0008) == {"FINISHED"}
    item, p = stored(hand)
    n0 = p.count
    assert n0 > 100                                          # dense: ~1 point per spacing^2
    P = patches.positions(item)
    from scipy.spatial import cKDTree
    dense = np.vstack([a + t * (b - a) for a, b in zip(S[:-1], S[1:]) for t in np.linspace(0, 1, 50)[:, None]])
    assert cKDTree(dense).query(P)[0].max() <= 0.004 + 2e-5          # inside the band
    assert paint(hand, pad_stroke("index.02"), mode="ADD") == {"FINISHED"}     # the next pad
    assert stored(hand)[1].count > n0
    assert len(hand.contact_edit.patches) == 1
    with pytest.raises(RuntimeError, match="separate islands"):
        paint(hand, pad_stroke("middle.03"), mode="ADD")                   # another finger
    assert paint(hand, pad_stroke("index.02"), mode="ERASE", radius=0.005) == {"FINISHED"}
    assert stored(hand)[1].count < n0 + 5
    before = stored(hand)[1].count
    with pytest.raises(RuntimeError, match="does not touch"):
        paint(hand, [(5.0, 5.0, 5.0)])
    assert stored(hand)[1].count == before and len(hand.contact_edit.patches) == 1


def test_patch_from_blender_selections(scene):
    hand, _ = scene
    me = hand.data
    V = np.empty(3 * len(me.vertices))
    me.vertices.foreach_get("co", V)
    V = V.reshape(-1, 3)
    tip = pad_stroke("ring.03")[3]
    sel = np.linalg.norm(V - tip, axis=1) < 0.006
    me.vertices.foreach_set("select", sel)
    assert ops.patch_from_selection(object=hand.name, source="SELECTED", name="Ring") == {"FINISHED"}
    assert stored(hand)[1].count == sel.sum() and stored(hand)[0].name == "Ring"
    vg = hand.vertex_groups.new(name="pad")
    vg.add(np.flatnonzero(sel).tolist(), 0.9, "REPLACE")
    assert ops.patch_from_selection(object=hand.name, source="VERTEX_GROUP", group="pad") == {"FINISHED"}
    assert stored(hand)[1].count == sel.sum()
    att = me.color_attributes.new("contact", "FLOAT_COLOR", "POINT")
    col = np.zeros((len(V), 4), np.float32)
    col[sel] = 1.0
    att.data.foreach_set("color", col.ravel())
    assert ops.patch_from_selection(object=hand.name, source="ATTRIBUTE", attribute="contact") == {"FINISHED"}
    assert stored(hand)[1].count == sel.sum()
    with pytest.raises(RuntimeError, match="no vertex group"):
        ops.patch_from_selection(object=hand.name, source="VERTEX_GROUP", group="nope")


def test_axis_drag_rotate_bend(scene):
    hand, _ = scene
    paint(hand, pad_stroke(), radius=0.004)
    item, p = stored(hand)
    h = p.mesh.mean_edge_length
    S = pad_stroke()
    assert ops.new_axis(object=hand.name, start=tuple(S[0]), end=tuple(S[-1])) == {"FINISHED"}
    item, q = stored(hand)
    a = q.mesh.positions(*q.axis_points())
    assert np.linalg.norm(a[0] - S[0]) < h and np.linalg.norm(a[-1] - S[-1]) < h
    assert q.count == p.count
    assert ops.default_axis(object=hand.name) == {"FINISHED"}
    # drag a_1 onto the middle finger
    dst = pad_stroke("middle.03")[2]
    assert ops.drag(object=hand.name, location=tuple(dst)) == {"FINISHED"}
    item, d = stored(hand)
    assert np.linalg.norm(d.mesh.positions(*d.axis_points())[0] - dst) < h
    # rotate: distances to a_1 are kept, the patch turns
    P0 = patches.positions(item)
    a1 = d.mesh.positions(*d.axis_points())[0]
    assert ops.rotate(object=hand.name, angle=0.6) == {"FINISHED"}
    item, r = stored(hand)
    P1 = patches.positions(item)
    d0, d1 = np.linalg.norm(P0 - a1, axis=1), np.linalg.norm(P1 - a1, axis=1)
    assert np.median(np.abs(d1 - d0) / np.maximum(d0, 1e-9)) < 0.1     # geodesic distances kept
    assert np.median(np.linalg.norm(P1 - P0, axis=1)) > 5e-4
    m = r.axis.count
    if m >= 3:
        t0 = json.loads(item.axis_json)["turning"][0]
        assert ops.bend(object=hand.name, axis_point=1, angle=0.3) == {"FINISHED"}
        assert json.loads(stored(hand)[0].axis_json)["turning"][0] == pytest.approx(t0 + 0.3, abs=1e-6)
    with pytest.raises(RuntimeError, match="cannot bend|intermediate axis point"):
        ops.bend(object=hand.name, axis_point=10 ** 4, angle=0.3)


def test_transfer_pairs_break_group_delete_duplicate(scene):
    hand, mug = scene
    paint(hand, pad_stroke("index.03"), radius=0.004)
    paint(hand, pad_stroke("index.02"), radius=0.004)
    loc = np.array(mug.location)
    start, toward = loc + [-0.042, 0, 0.05], loc + [-0.042, 0.01, 0.05]
    assert ops.transfer(object=hand.name, patches="0", target=mug.name, start=tuple(start),
                        toward=tuple(toward)) == {"FINISHED"}
    src, tgt = hand.contact_edit.patches[0], mug.contact_edit.patches[0]
    assert src.paired_object == mug and tgt.paired_object == hand and src.paired_uid == tgt.uid
    ps, pt = patches.pair_indices(src), patches.pair_indices(tgt)
    ok = np.flatnonzero(ps >= 0)
    assert len(ok) > 0.95 * len(ps) and np.array_equal(pt[ps[ok]], ok)
    # the transferred patch is mirrored onto the mug wall
    Q = patches.positions(tgt) @ np.eye(3) + 0
    r = np.linalg.norm(Q[:, :2], axis=1)
    assert np.abs(r - 0.041).max() < 0.002                          # mug radius 41 mm (object space)
    assert ops.break_pairing(object=hand.name, index=0) == {"FINISHED"}
    assert src.paired_object is None and mug.contact_edit.patches[0].paired_object is None
    assert (patches.pair_indices(mug.contact_edit.patches[0]) == -1).all()
    # a group transfers and drags as one
    assert ops.group(object=hand.name, patches="0,1") == {"FINISHED"}
    A0 = [patches.positions(hand.contact_edit.patches[i]).mean(axis=0) for i in (0, 1)]
    hand.contact_edit.active_index = 0
    dst = pad_stroke("index.03")[4]
    assert ops.drag(object=hand.name, location=tuple(dst)) == {"FINISHED"}
    A1 = [patches.positions(hand.contact_edit.patches[i]).mean(axis=0) for i in (0, 1)]
    assert np.linalg.norm(A1[1] - A0[1]) > 1e-3                     # the second member moved too
    assert ops.transfer(object=hand.name, patches="", target=mug.name, start=tuple(start),
                        toward=tuple(toward)) == {"FINISHED"}
    assert len(mug.contact_edit.patches) == 3 and len(mug.contact_edit.groups) == 1
    assert ops.ungroup(object=hand.name, index=0) == {"FINISHED"}
    assert len(hand.contact_edit.groups) == 0
    assert ops.duplicate_patch(object=hand.name, index=0) == {"FINISHED"}
    assert len(hand.contact_edit.patches) == 3 and hand.contact_edit.patches[2].paired_object is None
    partner = hand.contact_edit.patches[0].paired_uid
    assert ops.delete_patch(object=hand.name, index=0) == {"FINISHED"}
    assert patches.find(mug, partner)[1].paired_object is None
    with pytest.raises(RuntimeError, match="another object"):
        ops.transfer(object=hand.name, target=hand.name, start=tuple(start), toward=tuple(toward))


def test_presets_same_mesh_and_by_transfer(scene, tmp_path, monkeypatch):
    from contact_edit_ext.operators.store import presets
    monkeypatch.setattr(presets, "preset_dir", lambda: str(tmp_path))
    hand, mug = scene
    paint(hand, pad_stroke("index.03"))
    paint(hand, pad_stroke("middle.03"))
    assert ops.save_preset(object=hand.name, patches="all", name="two tips") == {"FINISHED"}
    assert (tmp_path / "two tips.json").exists()
    assert ops.apply_preset(object=hand.name, name="two tips") == {"FINISHED"}
    assert len(hand.contact_edit.patches) == 4
    a, b = patches.positions(hand.contact_edit.patches[0]), patches.positions(hand.contact_edit.patches[2])
    assert np.abs(a - b).max() < 1e-6
    loc = np.array(mug.location)
    with pytest.raises(RuntimeError, match="two transfer clicks"):
        ops.apply_preset(object=mug.name, name="two tips")
    assert ops.apply_preset(object=mug.name, name="two tips", use_clicks=True, start=tuple(loc + [-0.042, 0, 0.05]),
                            toward=tuple(loc + [-0.042, 0.01, 0.05])) == {"FINISHED"}
    assert len(mug.contact_edit.patches) == 2


def test_stored_patches_survive_save_and_reload(scene, tmp_path):
    hand, mug = scene
    paint(hand, pad_stroke())
    loc = np.array(mug.location)
    ops.transfer(object=hand.name, target=mug.name, start=tuple(loc + [-0.042, 0, 0.05]),
                 toward=tuple(loc + [-0.042, 0.01, 0.05]))
    item = hand.contact_edit.patches[0]
    before = (patches.positions(item), item.axis_json, patches.pair_indices(item))
    rec = stored(hand)[1].reconstruct()
    path = str(tmp_path / "patches.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    hand2 = bpy.data.objects["CE_Hand"]
    item2 = hand2.contact_edit.patches[0]
    assert np.array_equal(patches.positions(item2), before[0])
    assert item2.axis_json == before[1] and np.array_equal(patches.pair_indices(item2), before[2])
    assert item2.paired_object == bpy.data.objects["CE_Mug"]
    f2, b2 = stored(hand2)[1].reconstruct()
    assert np.array_equal(f2, rec[0]) and np.abs(b2 - rec[1]).max() < 1e-5     # float32 storage
    # appending the object into another file brings its patches along
    bpy.ops.wm.read_factory_settings(use_empty=True)
    with bpy.data.libraries.load(path) as (src, dst):
        dst.objects = ["CE_Hand"]
    appended = dst.objects[0]
    bpy.context.scene.collection.objects.link(appended)
    assert len(appended.contact_edit.patches) == 1
    assert np.array_equal(patches.positions(appended.contact_edit.patches[0]), before[0])
    assert stored(appended)[1].count == len(before[0])
    bpy.ops.wm.open_mainfile(filepath=path)
    hand2 = bpy.data.objects["CE_Hand"]
    # the grasp solver reads the artist's pairs directly
    paint(hand2, pad_stroke("thumb.03"))
    ops.transfer(object=hand2.name, target="CE_Mug", patches="1", start=tuple(loc + [0.0, -0.042, 0.07]),
                 toward=tuple(loc + [0.01, -0.042, 0.07]))
    assert ops.solve_grasp(armature="CE_HandRig", hand="CE_Hand") == {"FINISHED"}
    rep = json.loads(bpy.data.objects["CE_HandRig"]["contact_edit_report"])
    assert rep["contact_distance"]["mean"] < 0.01


def test_topology_change_is_reprojected():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=4, radius=0.05)
    ball = bpy.context.active_object
    P = np.array([[0, 0, 0.05], [0.006, 0, 0.0496], [0, 0.006, 0.0496], [0.006, 0.006, 0.049]])
    f, b = patches.surface(ball).closest_points(P)
    S = patches.surface(ball).positions(f, b)
    assert ops.paint(object=ball.name, stroke=[{"name": "", "co": tuple(p)} for p in S], radius=0.006,
                     spacing=0.001) == {"FINISHED"}
    P0 = patches.positions(ball.contact_edit.patches[0])
    import bmesh
    bm = bmesh.new()
    bm.from_mesh(ball.data)
    bmesh.ops.subdivide_edges(bm, edges=bm.edges[:], cuts=1, use_grid_fill=True)
    bm.to_mesh(ball.data)
    bm.free()
    with pytest.raises(ContactEditError, match="Re-project"):     # reading alone refuses
        patches.read(ball, ball.contact_edit.patches[0])
    assert ops.reproject(object=ball.name) == {"FINISHED"}
    item, p = stored(ball)
    assert item.fingerprint == patches.surface(ball).fingerprint
    assert np.linalg.norm(patches.positions(item) - P0, axis=1).max() < 0.002     # closest points
    assert ops.rotate(object=ball.name, angle=0.2) == {"FINISHED"}


def test_modal_state_machines_without_a_window(scene):
    s = StrokeState(spacing=0.01)
    s.press((0, 0, 0))
    assert not s.move((0.004, 0, 0)) and s.move((0.012, 0, 0)) and s.move((0.03, 0, 0))
    assert len(s.release()) == 3 and not s.active
    s.cancel()
    assert s.cancelled and s.points == []
    hand, mug = scene

    class Hit:
        def __init__(self, ob, world):
            self.object, self.world = ob, world
    c = ClickState(2, hand.name)
    assert c.click(Hit(hand, (0, 0, 1))) == ("more", None)
    assert c.click(Hit(hand, (0, 0, 2))) == ("done", None) and c.done
    assert c.points == [(0.0, 0.0, 1.0), (0.0, 0.0, 2.0)]
    t = ClickState(2, hand.name, other=True)
    status, msg = t.click(None)                       # a click on empty space says why
    assert status == "miss" and "Nothing under the mouse" in msg
    status, msg = t.click(Hit(hand, (0, 0, 1)))       # ...and so does one on the source itself
    assert status == "wrong" and hand.name in msg and not t.points
    assert t.click(Hit(mug, (0, 0, 1)))[0] == "more" and t.click(Hit(mug, (0, 0, 2)))[0] == "done"
    assert t.target == mug.name
    paint(hand, pad_stroke())
    item, p = stored(hand)
    d = DragState(p.copy())
    dst = pad_stroke("middle.03")[2]
    f, b = patches.surface(hand).closest_points(dst[None])
    pf, pb = d.move(f[0], b[0])
    preview = p.mesh.positions(pf, pb)
    assert d.moved and len(preview) == p.count
    assert np.linalg.norm(preview.mean(axis=0) - patches.positions(item).mean(axis=0)) > 0.005
    back = d.cancel()
    assert not d.moved and np.allclose(back.mesh.positions(*back.reconstruct()), patches.positions(item),
                                       atol=1e-6)


def test_overlay_geometry_is_computed_without_a_gpu(scene):
    from contact_edit_ext.operators.ui import overlay as draw
    hand, mug = scene
    paint(hand, pad_stroke())
    loc = np.array(mug.location)
    ops.transfer(object=hand.name, target=mug.name, start=tuple(loc + [-0.042, 0, 0.05]),
                 toward=tuple(loc + [-0.042, 0.01, 0.05]))
    geo = draw.overlay_geometry(bpy.context)
    kinds = [g[0] for g in geo]
    assert kinds.count("points") == 2 and "strip" in kinds and "handle" in kinds and "lines" in kinds


def test_group_across_fingers_moves_and_transfers_as_one(scene):
    """Fig. 5.6: fingertips of different fingers grouped (the link between
    them is a long geodesic over the finger web, built from legs), dragged
    and transferred as one; each member keeps its shape."""
    hand, mug = scene
    paint(hand, pad_stroke("index.03"))
    paint(hand, pad_stroke("thumb.03"))
    n = [len(it.points) for it in hand.contact_edit.patches]
    assert ops.group(object=hand.name, patches="0,1") == {"FINISHED"}
    P0 = [patches.positions(it) for it in hand.contact_edit.patches]
    hand.contact_edit.active_index = 0
    assert ops.rotate(object=hand.name, angle=0.05) == {"FINISHED"}
    P1 = [patches.positions(it) for it in hand.contact_edit.patches]
    for a, b in zip(P0, P1):                       # members keep their shape (pairwise distances)
        i, j = np.random.default_rng(0).integers(0, len(a), (2, 200))
        da, db = np.linalg.norm(a[i] - a[j], axis=1), np.linalg.norm(b[i] - b[j], axis=1)
        assert np.median(np.abs(da - db)) < 5e-4
    assert np.linalg.norm(P1[1].mean(axis=0) - P0[1].mean(axis=0)) > 1e-3    # the thumb swung along
    loc = np.array(mug.location)
    assert ops.transfer(object=hand.name, target=mug.name, start=tuple(loc + [-0.042, 0, 0.05]),
                        toward=tuple(loc + [-0.042, 0.01, 0.05])) == {"FINISHED"}
    assert [len(it.points) for it in mug.contact_edit.patches] == n
    assert len(mug.contact_edit.groups) == 1


def test_rays_are_cast_in_the_main_region_under_the_mouse():
    """A tool started from the sidebar button gets the sidebar as its
    region; its rays must come from the 3D View's main region under the
    mouse (and none while the mouse is over the sidebar)."""
    from types import SimpleNamespace as NS
    from contact_edit_ext.operators.modal import view_under_mouse
    main = NS(type="WINDOW", x=0, y=0, width=1000, height=800, data="rv3d")
    side = NS(type="UI", x=1000, y=0, width=300, height=800, data=None)
    area = NS(regions=[NS(type="HEADER", x=0, y=800, width=1300, height=30, data=None), main, side])
    region, rv3d, xy = view_under_mouse(area, NS(mouse_x=420, mouse_y=300))
    assert region is main and rv3d == "rv3d" and xy == (420, 300)
    assert view_under_mouse(area, NS(mouse_x=1100, mouse_y=300)) is None
    assert view_under_mouse(None, NS(mouse_x=1, mouse_y=1)) is None
    overlap = NS(type="UI", x=800, y=0, width=200, height=800, data=None)   # Region Overlap: over the view
    area.regions.append(overlap)
    assert view_under_mouse(area, NS(mouse_x=900, mouse_y=300)) is None    # a click on the sidebar
    assert view_under_mouse(area, NS(mouse_x=420, mouse_y=300))[0] is main


def test_a_stale_patch_is_drawn_at_its_stored_positions():
    """After a topology change (before Re-project) the stored triangles no
    longer mean anything: the overlay's points come from the stored rest
    positions, and editing still asks for Re-project."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=4, radius=0.05)
    ball = bpy.context.active_object
    P = np.array([[0, 0, 0.05], [0.006, 0, 0.0496], [0, 0.006, 0.0496]])
    f, b = patches.surface(ball).closest_points(P)
    ops.paint(object=ball.name, stroke=[{"name": "", "co": tuple(p)} for p in patches.surface(ball).positions(f, b)],
              radius=0.006, spacing=0.001)
    item = ball.contact_edit.patches[0]
    P0 = patches.positions(item)
    import bmesh
    bm = bmesh.new()
    bm.from_mesh(ball.data)
    bmesh.ops.subdivide_edges(bm, edges=bm.edges[:], cuts=1, use_grid_fill=True)
    bm.to_mesh(ball.data)
    bm.free()
    mesh = patches.surface(ball)
    assert item.fingerprint != mesh.fingerprint
    drawn = mesh.positions(*patches.surface_points(ball, item))
    assert np.linalg.norm(drawn - P0, axis=1).max() < 0.002                 # on the new mesh, where it was
    with pytest.raises(ContactEditError, match="Re-project"):     # reading refuses; the operators
        patches.read(ball, item)                                  # re-project first (test_atomic_edits)
    n = len(item.points)
    assert ops.paint(object=ball.name, stroke=[{"name": "", "co": tuple(P[0])}], mode="ADD") == {"FINISHED"}
    assert item.fingerprint == mesh.fingerprint and len(item.points) > n
