# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): every operator completes or leaves the scene exactly as it was.

Erasing paired points keeps both sides consistent (and the solve runs);
presets apply all-or-nothing; damaged stored or preset JSON is a clear
error that changes nothing; a failure in the middle of any write is rolled
back; the pack's per-point ``missed`` flags are stored, survive a real
save/reload and show in the panel and the overlay; a patch whose mesh
changed is re-projected (with a report) instead of refused."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from contact_edit_ext.contact_edit import ContactEditError            # noqa: E402
from contact_edit_ext.operators.store import patches, snapshot        # noqa: E402

SCENE = ROOT / "assets" / "default_scene.blend"
pytestmark = pytest.mark.usefixtures("registered")


@pytest.fixture
def scene():
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    return bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]


def pad_stroke(bone="index.03", t=np.linspace(0.2, 0.8, 6)):
    from assets.hand import skeleton
    b = [x for x in skeleton() if x["name"] == bone][0]
    P = b["head"] + np.asarray(t)[:, None] * (b["tail"] - b["head"]) + 0.02 * b["z"]
    mesh = patches.surface(bpy.data.objects["CE_Hand"])
    return mesh.positions(*mesh.closest_points(P))


def paint(obj, stroke, **kw):
    return bpy.ops.contact_edit.paint(object=obj.name, stroke=[{"name": "", "co": tuple(p)} for p in stroke],
                                      **kw)


def transfer(hand, mug, patches_spec="0", **kw):
    loc = np.array(mug.location)
    return bpy.ops.contact_edit.transfer(object=hand.name, patches=patches_spec, target=mug.name,
                                         start=tuple(loc + [-0.042, 0, 0.05]),
                                         toward=tuple(loc + [-0.042, 0.01, 0.05]), **kw)


def consistent(a, b):
    """Both sides of a pairing point at each other, in range."""
    pa, pb = patches.pair_indices(a), patches.pair_indices(b)
    assert pa.max() < len(pb) and pb.max() < len(pa)
    ok = np.flatnonzero(pa >= 0)
    assert np.array_equal(pb[pa[ok]], ok)
    assert (pb >= 0).sum() == len(ok)
    return len(ok)


# ------------------------------------------------------------ erasing paired points
@pytest.mark.parametrize("side", ["hand", "object"])
def test_erasing_part_of_a_paired_patch_keeps_both_sides_consistent(scene, side):
    hand, mug = scene
    assert paint(hand, pad_stroke()) == {"FINISHED"}
    assert transfer(hand, mug) == {"FINISHED"}
    h, m = hand.contact_edit.patches[0], mug.contact_edit.patches[0]
    n_pairs = consistent(h, m)
    obj, item = (hand, h) if side == "hand" else (mug, m)
    obj.contact_edit.active_index = 0
    P = patches.positions(item)
    centre = obj.matrix_world @ __import__("mathutils").Vector(P[len(P) // 2])
    n0 = len(item.points)
    assert paint(obj, [tuple(centre)], mode="ERASE", radius=0.0015) == {"FINISHED"}
    assert 2 < len(item.points) < n0
    left = consistent(h, m)
    assert 0 < left < n_pairs
    # the pairs still solve (a short SLSQP run)
    assert bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand=hand.name, max_iter=15) == {"FINISHED"}


def test_pairs_already_out_of_range_are_dropped_on_erase(scene):
    """A pairing damaged before (the partner's indices past the end) is
    repaired on the next erase instead of staying corrupt."""
    hand, mug = scene
    paint(hand, pad_stroke())
    transfer(hand, mug)
    h, m = hand.contact_edit.patches[0], mug.contact_edit.patches[0]
    pm = patches.pair_indices(m)
    pm[:5] = len(h.points) + 100                       # damaged: past the end
    m.points.foreach_set("pair_index", pm.astype(np.int32))
    hand.contact_edit.active_index = 0
    c = hand.matrix_world @ __import__("mathutils").Vector(patches.positions(h)[0])
    assert paint(hand, [tuple(c)], mode="ERASE", radius=0.0015) == {"FINISHED"}
    consistent(h, m)


# ------------------------------------------------------------ presets all-or-nothing
def _preset(tmp_path, monkeypatch, hand):
    from contact_edit_ext.operators.store import presets
    monkeypatch.setattr(presets, "preset_dir", lambda: str(tmp_path))
    paint(hand, pad_stroke("index.03"))
    paint(hand, pad_stroke("middle.03"))
    assert bpy.ops.contact_edit.save_preset(object=hand.name, patches="all", name="two") == {"FINISHED"}
    path = tmp_path / "two.json"
    return path, json.loads(path.read_text())


@pytest.mark.parametrize("damage, match", [
    (lambda d: d["patches"][1].update(color=["r", "g", "b"]), r"patch 1 .*color must be 3 numbers"),
    (lambda d: d["patches"][1].update(name=7), "patch 1: the name is not a string"),
    (lambda d: d["patches"][1]["axis"].update(lengths=[1e9]), r"patch 1 .*"),
    (lambda d: d["patches"][1].pop("axis"), r"patch 1 .*"),
    (lambda d: d["patches"][1]["points"].update(axis_index=[-1] * 3), r"patch 1 .*"),
    (lambda d: d.update(patches=[d["patches"][0], 3]), "patch 1 is a int, not a dict"),
    (lambda d: d.update(patches={}), "no list of patches"),
])
def test_a_preset_with_a_bad_second_patch_changes_nothing(scene, tmp_path, monkeypatch, damage, match):
    hand, _ = scene
    path, data = _preset(tmp_path, monkeypatch, hand)
    damage(data)
    path.write_text(json.dumps(data))
    before = snapshot.state()
    with pytest.raises(RuntimeError, match=match):
        bpy.ops.contact_edit.apply_preset(object=hand.name, name="two")
    assert snapshot.same(snapshot.state(), before)
    assert len(hand.contact_edit.patches) == 2


@pytest.mark.parametrize("text", ["{not json", "[1, 2]", "", '{"patches": [{"model": "AE"}]}'])
def test_corrupt_preset_json_is_a_clear_error(scene, tmp_path, monkeypatch, text):
    hand, _ = scene
    path, _ = _preset(tmp_path, monkeypatch, hand)
    path.write_text(text)
    before = snapshot.state()
    with pytest.raises(RuntimeError, match="Preset 'two'") as e:
        bpy.ops.contact_edit.apply_preset(object=hand.name, name="two")
    assert "Internal error" not in str(e.value)
    assert snapshot.same(snapshot.state(), before)


def test_a_failure_in_the_middle_of_writing_is_rolled_back(scene, tmp_path, monkeypatch):
    """Whatever an operator wrote before it failed is put back (here: the
    second of two preset patches fails while being stored)."""
    hand, _ = scene
    _preset(tmp_path, monkeypatch, hand)
    before = snapshot.state()
    real, calls = patches.write, []

    def failing(*a, **k):
        calls.append(1)
        if len(calls) == 2:
            raise ContactEditError("simulated failure while storing")
        return real(*a, **k)
    monkeypatch.setattr(patches, "write", failing)
    with pytest.raises(RuntimeError, match="simulated failure"):
        bpy.ops.contact_edit.apply_preset(object=hand.name, name="two")
    assert len(calls) == 2
    monkeypatch.setattr(patches, "write", real)
    assert snapshot.same(snapshot.state(), before)
    assert len(hand.contact_edit.patches) == 2 and hand.contact_edit.next_uid == 3


# ------------------------------------------------------------ damaged stored data
@pytest.mark.parametrize("axis_json, match", [("{oops", "not valid JSON"), ("[]", "not a dict"),
                                              ('{"start_face": 0}', "KeyError")])
def test_damaged_stored_axis_is_a_clear_error(scene, axis_json, match):
    hand, _ = scene
    paint(hand, pad_stroke())
    hand.contact_edit.patches[0].axis_json = axis_json
    before = snapshot.state()
    with pytest.raises(RuntimeError, match=f"Patch 'Patch' on CE_Hand has damaged stored data.*{match}") as e:
        bpy.ops.contact_edit.rotate(object=hand.name, angle=0.3)
    assert "Internal error" not in str(e.value)
    assert snapshot.same(snapshot.state(), before)


def test_operator_numbers_are_validated(scene):
    hand, _ = scene
    paint(hand, pad_stroke())
    before = snapshot.state()
    with pytest.raises(RuntimeError, match=r"Angle \(angle\) must be a number in \[-25.1327, 25.1327\] "
                                           r"\(finite\), got nan"):
        bpy.ops.contact_edit.rotate(object=hand.name, angle=float("nan"))
    with pytest.raises(RuntimeError, match=r"Location \(location\) must be a number.*got values"):
        bpy.ops.contact_edit.drag(object=hand.name, location=(float("inf"), 0, 0))
    with pytest.raises(RuntimeError, match=r"Radius \(radius\) must be a number in \[1e-05, 10\]"):
        paint(hand, pad_stroke(), radius=float("nan"))
    assert snapshot.same(snapshot.state(), before)
    # Blender clamps to the properties' ranges: the smallest spacing is refused by the work limit, fast
    with pytest.raises(RuntimeError, match="increase the spacing"):
        paint(hand, pad_stroke(), spacing=1e-9)
    assert snapshot.same(snapshot.state(), before)


# ------------------------------------------------------------ per-point flags
def test_missed_flags_are_stored_reloaded_shown_and_drawn(scene, tmp_path):
    from contact_edit_ext.operators.ui import overlay, panels
    hand, mug = scene
    paint(hand, pad_stroke())
    item = hand.contact_edit.patches[0]
    p = patches.read(hand, item)
    n = p.count
    flags = np.zeros(n, bool)
    flags[[1, 5, 9]] = True
    p.missed = flags
    p.pack_error = np.where(flags, 0.4, 0.001)
    patches.write(hand, item, p)
    assert np.array_equal(patches.missed(item), flags)
    assert panels.patch_quality(item) == [("3 points could not be embedded", "ERROR")]
    path = str(tmp_path / "flags.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    hand = bpy.data.objects["CE_Hand"]
    item = hand.contact_edit.patches[0]
    assert np.array_equal(patches.missed(item), flags)
    q = patches.read(hand, item)
    if hasattr(q, "missed"):                                  # the core carries the flags
        assert np.array_equal(q.missed, flags)
        assert np.allclose(q.pack_error[flags], 0.4, atol=1e-6)
    # an edit keeps them (the points keep their order)
    assert bpy.ops.contact_edit.rotate(object=hand.name, angle=0.2) == {"FINISHED"}
    assert np.array_equal(patches.missed(hand.contact_edit.patches[0]), flags)
    geo = overlay.overlay_geometry(bpy.context)
    warn = [g for g in geo if g[0] == "missed"]
    assert len(warn) == 1 and len(warn[0][1]) == 3 and warn[0][2] == overlay.MISSED_COLOR
    pts = [g for g in geo if g[0] == "points"][0][1]
    assert np.allclose(warn[0][1], pts[flags])
    assert panels.patch_quality(hand.contact_edit.patches[0])[0][0].startswith("3 points")
    flags[:] = False
    q = patches.read(hand, hand.contact_edit.patches[0])
    q.missed = flags
    patches.write(hand, hand.contact_edit.patches[0], q)
    assert panels.patch_quality(hand.contact_edit.patches[0]) == []


def test_the_panel_draws_the_missed_count(scene):
    from contact_edit_ext.operators.ui import panels
    hand, _ = scene
    paint(hand, pad_stroke())
    item = hand.contact_edit.patches[0]
    m = np.zeros(len(item.points), bool)
    m[0] = True
    item.points.foreach_set("missed", m)
    labels = []

    class Box:
        def label(self, text="", icon="NONE"):
            labels.append(text)

        def operator(self, *a, **k):
            return type("P", (), {})()

    class Layout:
        def box(self):
            return Box()
    panels.CONTACTEDIT_PT_main._active(None, Layout(), hand, item)
    assert "1 point could not be embedded" in labels


# ------------------------------------------------------------ changed meshes
def _subdivided_ball():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=4, radius=0.05)
    ball = bpy.context.active_object
    P = np.array([[0, 0, 0.05], [0.006, 0, 0.0496], [0, 0.006, 0.0496], [0.006, 0.006, 0.049]])
    mesh = patches.surface(ball)
    S = mesh.positions(*mesh.closest_points(P))
    assert paint(ball, S, radius=0.006, spacing=0.001) == {"FINISHED"}
    item = ball.contact_edit.patches[0]
    P0, A0 = patches.positions(item), np.array(json.loads(item.axis_co))
    import bmesh
    bm = bmesh.new()
    bm.from_mesh(ball.data)
    bmesh.ops.subdivide_edges(bm, edges=bm.edges[:], cuts=1, use_grid_fill=True)
    bm.to_mesh(ball.data)
    bm.free()
    return ball, P0, A0


def test_a_changed_mesh_is_reprojected_with_a_report_instead_of_refused():
    ball, P0, A0 = _subdivided_ball()
    item = ball.contact_edit.patches[0]
    mesh = patches.surface(ball)
    assert item.fingerprint != mesh.fingerprint
    with pytest.raises(ContactEditError, match="Re-project"):      # reading alone (e.g. drawing) refuses
        patches.read(ball, item)
    message = patches.refresh(ball)
    assert message.startswith(f"The mesh of {ball.name} changed: re-projected 1 patch(es) ('Patch')")
    h_moved = float(message.rsplit("displacement ", 1)[1].split(" h")[0])
    assert 0 <= h_moved < 1.0
    assert item.fingerprint == mesh.fingerprint and patches.refresh(ball) == ""
    assert np.linalg.norm(patches.positions(item) - P0, axis=1).max() < 0.002
    # the artist's axis is kept (through the stored axis points), not replaced by a default one
    A1 = np.array(json.loads(item.axis_co))
    assert np.linalg.norm(A1[[0, -1]] - A0[[0, -1]], axis=1).max() < 0.5 * mesh.mean_edge_length


def test_operators_reproject_a_changed_mesh_and_finish():
    ball, P0, _ = _subdivided_ball()
    assert bpy.ops.contact_edit.rotate(object=ball.name, angle=0.2) == {"FINISHED"}
    item = ball.contact_edit.patches[0]
    assert item.fingerprint == patches.surface(ball).fingerprint
    assert np.linalg.norm(patches.positions(item) - P0, axis=1).max() > 1e-4           # rotated
