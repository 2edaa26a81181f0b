# SPDX-License-Identifier: GPL-3.0-or-later
"""Contact maps and datasets through the operators and the command line, on
the default mug: a vertex-colour map and an image texture over its UVs give
the thresholded regions (IoU by area >= 0.95, a ring with its hole), bad
input leaves the scene as it was, export -> clear -> import re-creates the
same patches and pairs, and the sub-commands export / import-contacts /
import-dataset with their JSON and exit codes."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from contact_edit_ext.assets.objects import MUG                         # noqa: E402
from contact_edit_ext.contact_edit import contact_maps as cm           # noqa: E402
from contact_edit_ext.contact_edit import dataset as dsm               # noqa: E402
from contact_edit_ext.operators.store import patches                   # noqa: E402

SCENE = ROOT / "assets" / "default_scene.blend"
ops = bpy.ops.contact_edit
pytestmark = pytest.mark.usefixtures("registered")
R, H = MUG["radius"], MUG["height"]


@pytest.fixture
def mug():
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    return bpy.data.objects["CE_Mug"]


def _outer(mesh):
    """The outer wall of the mug (radial normals), away from the rim and foot."""
    V, N = mesh.V, mesh.vertex_normals
    rho = np.hypot(V[:, 0], V[:, 1])
    radial = (N[:, 0] * V[:, 0] + N[:, 1] * V[:, 1]) / np.maximum(rho, 1e-9)
    return (radial > 0.7) & (rho > R - 0.004) & (V[:, 2] > 0.012) & (V[:, 2] < H - 0.008)


def _thermal(mesh, a0, z0, radius=0.0, ring=0.0, width=0.008):
    a, z = np.arctan2(mesh.V[:, 1], mesh.V[:, 0]), mesh.V[:, 2]
    d = np.hypot(R * np.angle(np.exp(1j * (a - a0))), z - z0)
    val = np.exp(-(d / radius) ** 2) if ring == 0 else np.exp(-((d - ring) / width) ** 2)
    return np.where(_outer(mesh), val, 0.0)


def _faces_of(mesh, vertices):
    inside = np.zeros(mesh.n_vertices, bool)
    inside[vertices] = True
    return inside[mesh.F].all(axis=1)


def _patch_vertices(obj, item):
    f, b = patches.surface_points(obj, item)
    return patches.surface(obj).nearest_vertices(f, b)


def _state(obj):
    return [(it.name, it.axis_json, patches._get(it, "r", np.float32).tobytes(),
             patches._get(it, "theta", np.float32).tobytes(), patches._get(it, "face", np.int32).tobytes(),
             patches._get(it, "bary", np.float32, 3).tobytes(), patches._get(it, "co", np.float32, 3).tobytes(),
             patches.pair_indices(it).tobytes(),
             patches._get(it, "missed", bool).tobytes(), tuple(it.color),
             it.paired_object.name if it.paired_object else "") for it in obj.contact_edit.patches]


def test_vertex_colour_map_gives_the_thresholded_regions(mug, tmp_path):
    mesh = patches.surface(mug)
    vals = np.maximum(_thermal(mesh, np.pi / 2, 0.05, radius=0.012),
                      _thermal(mesh, np.pi, 0.05, ring=0.016))
    att = mug.data.color_attributes.new("thermal", "FLOAT_COLOR", "POINT")
    att.data.foreach_set("color", np.repeat(vals[:, None], 4, axis=1).astype(np.float32).ravel())
    rep_path = tmp_path / "map.json"
    assert ops.import_contact_map(object=mug.name, source="COLOR_ATTRIBUTE", attribute="thermal", threshold=0.5,
                                  min_area=2e-5, name="Thermal", report_path=str(rep_path)) == {"FINISHED"}
    rep = json.loads(rep_path.read_text())
    assert rep["patches"] == ["Thermal", "Thermal.001"] and rep["dropped"] == 0
    assert sorted(r["loops"] for r in rep["regions"]) == [1, 2]               # the ring keeps its hole
    expect = (vals[mesh.F] >= 0.5).all(axis=1)
    got = np.zeros(mesh.n_faces, bool)
    for reg, item in zip(rep["regions"], mug.contact_edit.patches):
        faces = _faces_of(mesh, _patch_vertices(mug, item))
        assert reg["area"] == pytest.approx(cm.face_areas(mesh)[faces].sum(), rel=0.05)
        assert reg["missed"] == 0 and reg["axis_points"] >= 2
        got |= faces
    assert cm.area_iou(mesh, expect, got) >= 0.95
    # report-only Boundary model: the loops in the report, nothing stored
    assert ops.import_contact_map(object=mug.name, attribute="thermal", model="BOUNDARY", min_area=2e-5,
                                  report_path=str(rep_path)) == {"FINISHED"}
    rep = json.loads(rep_path.read_text())
    assert len(mug.contact_edit.patches) == 2 and rep["patches"] == []
    ring = next(r for r in rep["regions"] if r["loops"] == 2)
    assert ring["boundary"]["model"] == "Boundary" and ring["boundary"]["kinds"] == ["outer", "inner"]
    # the same map as a face-corner float attribute (averaged per vertex): the same regions
    vi = np.empty(len(mug.data.loops), np.int32)
    mug.data.loops.foreach_get("vertex_index", vi)
    corner = mug.data.attributes.new("thermal_corner", "FLOAT", "CORNER")
    corner.data.foreach_set("value", vals[vi].astype(np.float32))
    path2 = tmp_path / "corner.json"
    assert ops.import_contact_map(object=mug.name, source="FLOAT_ATTRIBUTE", attribute="thermal_corner",
                                  model="BOUNDARY", min_area=2e-5, report_path=str(path2)) == {"FINISHED"}
    assert [r["area"] for r in json.loads(path2.read_text())["regions"]] == [r["area"] for r in rep["regions"]]


def _cylinder_uvs(obj, mesh):
    """u = azimuth / 2 pi, v = z / H / 2 on the outer wall; everything else
    maps to the image's black top half (v >= 0.75)."""
    me = obj.data
    vi = np.empty(len(me.loops), np.int32)
    me.loops.foreach_get("vertex_index", vi)
    a = np.mod(np.arctan2(mesh.V[:, 1], mesh.V[:, 0]) / (2 * np.pi), 1.0)
    outer = _outer(mesh)
    v = np.where(outer, 0.5 * mesh.V[:, 2] / H, 0.8 + 0.1 * mesh.V[:, 2] / H)
    uv = np.stack([a[vi], v[vi]], axis=1)
    start = np.empty(len(me.polygons), np.int32)
    me.polygons.foreach_get("loop_start", start)
    tri = uv[:, 0].reshape(-1, 3)                                     # every polygon is a triangle
    seam = tri.max(axis=1) - tri.min(axis=1) > 0.5
    tri[seam] = np.where(tri[seam] < 0.5, tri[seam] + 1.0, tri[seam])
    uv[:, 0] = tri.reshape(-1)
    layer = me.uv_layers.new(name="Cylinder")
    layer.data.foreach_set("uv", uv.astype(np.float32).ravel())
    me.uv_layers.active = layer


def test_texture_map_over_the_uvs(mug):
    mesh = patches.surface(mug)
    _cylinder_uvs(mug, mesh)
    Hh, Ww = 256, 512
    vv, uu = (np.arange(Hh) + 0.5) / Hh, (np.arange(Ww) + 0.5) / Ww
    du = np.angle(np.exp(2j * np.pi * (uu[None, :] - 0.25))) * R
    img = np.exp(-((du / 0.013) ** 2 + ((2 * vv[:, None] * H - 0.05) / 0.013) ** 2)) * (vv[:, None] < 0.75)
    image = bpy.data.images.new("CE_Thermal", Ww, Hh, float_buffer=True)
    image.pixels.foreach_set(np.repeat(img[:, :, None], 4, axis=2).astype(np.float32).ravel())
    assert ops.import_contact_map(object=mug.name, source="IMAGE", image="CE_Thermal", threshold=0.5,
                                  min_area=1e-5) == {"FINISHED"}
    assert len(mug.contact_edit.patches) == 1
    truth = _thermal(mesh, np.pi / 2, 0.05, radius=0.013)
    got = _faces_of(mesh, _patch_vertices(mug, mug.contact_edit.patches[0]))
    assert cm.area_iou(mesh, (truth[mesh.F] >= 0.5).all(axis=1), got) >= 0.95


def test_bad_input_leaves_the_scene_as_it_was(mug, tmp_path):
    mesh = patches.surface(mug)
    att = mug.data.color_attributes.new("thermal", "FLOAT_COLOR", "POINT")
    vals = _thermal(mesh, np.pi / 2, 0.05, radius=0.012)
    att.data.foreach_set("color", np.repeat(vals[:, None], 4, axis=1).astype(np.float32).ravel())
    assert ops.import_contact_map(object=mug.name, attribute="thermal") == {"FINISHED"}
    before, n_images = _state(mug), len(bpy.data.images)
    np.save(tmp_path / "short.npy", vals[:100])
    bad = np.array(vals)
    bad[3] = np.nan
    np.save(tmp_path / "nan.npy", bad)
    cases = [(dict(attribute="thermal", threshold=2.0), "lower the threshold"),
             (dict(attribute="thermal", min_area=1.0), "minimum area"),
             (dict(attribute="nope"), "no colour attribute 'nope'"),
             (dict(source="FLOAT_ATTRIBUTE"), "no float attribute"),
             (dict(source="FILE", filepath=str(tmp_path / "short.npy")), "has 100 values but the mesh has"),
             (dict(source="FILE", filepath=str(tmp_path / "nan.npy")), "NaN or infinite"),
             (dict(source="FILE", filepath=str(tmp_path / "none.npz")), "no such file"),
             (dict(attribute="thermal", threshold=float("nan")), "threshold"),
             (dict(attribute="thermal", name=" "), "name")]
    for props, message in cases:
        with pytest.raises(RuntimeError, match=message):
            ops.import_contact_map(object=mug.name, **props)
        assert _state(mug) == before and len(bpy.data.images) == n_images, props
    image = bpy.data.images.new("CE_Thermal", 8, 8)
    with pytest.raises(RuntimeError, match="no UV map"):
        ops.import_contact_map(object=mug.name, source="IMAGE", image=image.name)
    mug.data.uv_layers.new(name="UV")
    (tmp_path / "broken.png").write_bytes(b"not a png")
    n_images = len(bpy.data.images)
    for image, message in [(str(tmp_path / "missing.png"), "no image file"), ("CE_Nothing", "no image file"),
                           (str(tmp_path / "broken.png"), "no image file|no pixels"),
                           (image.name, "lower the threshold")]:             # a black image
        with pytest.raises(RuntimeError, match=message):
            ops.import_contact_map(object=mug.name, source="IMAGE", image=image)
        assert len(bpy.data.images) == n_images, image
    assert _state(mug) == before


@pytest.fixture
def paired(mug):
    from assets.contacts import default_mug_pairs
    from contact_edit_ext.operators import bridge
    hand = bpy.data.objects["CE_Hand"]
    pairs = default_mug_pairs(bridge.surface_mesh(hand), bridge.surface_mesh(mug), mug.location,
                              names=("thumb tip", "index tip", "middle tip"))
    patches.store_pairs(hand, mug, pairs)
    patches.add_group(hand, [hand.contact_edit.patches[0].uid, hand.contact_edit.patches[1].uid])
    return hand, mug


def test_export_clear_import_round_trip(paired, tmp_path):
    hand, mug = paired
    bpy.data.objects["CE_HandRig"]["contact_edit_report"] = json.dumps({"status": "converged",
                                                                        "contact_distance": {"mean": 0.0012}})
    before = {o.name: _state(o) for o in (hand, mug)}
    rep = tmp_path / "export.json"
    assert ops.export_dataset(filepath=str(tmp_path / "set"), format="BOTH", report_path=str(rep)) == {"FINISHED"}
    r = json.loads(rep.read_text())
    assert [p[-4:] for p in r["written"]] == ["json", ".npz"] and sorted(r["objects"]) == ["CE_Hand", "CE_Mug"]
    (ps,) = r["pair_sets"]
    assert ps["hand"] == "CE_Hand" and ps["object"] == "CE_Mug" and ps["n_pairs"] > 100
    ds = dsm.read(r["written"][0])
    assert dsm.same(ds, dsm.read(r["written"][1]))                         # JSON and npz hold the same
    (pose,) = ds.poses
    assert ds.metrics["solves"]["CE_HandRig"]["contact_distance"]["mean"] == 0.0012
    assert pose.armature == "CE_HandRig" and len(pose.dofs) == len(pose.theta) >= 26
    for o in (hand, mug):                                                  # clear
        for i in reversed(range(len(o.contact_edit.patches))):
            patches.remove(o, i)
    for path in r["written"]:
        assert ops.import_dataset(filepath=path, report_path=str(rep)) == {"FINISHED"}
        ir = json.loads(rep.read_text())
        assert ir["patches"] == 6 and ir["pairs"] == 3 and ir["groups"] == 1
        after = {o.name: _state(o) for o in (hand, mug)}
        for name in before:
            for a, b in zip(before[name], after[name]):
                assert a == b                                              # bit-identical, the axis too
        assert len(hand.contact_edit.groups) == 1
    again = tmp_path / "again"
    assert ops.export_dataset(filepath=str(again), format="NPZ", poses=False) == {"FINISHED"}
    ds2 = dsm.read(str(again) + ".npz")
    for p, q in zip(ds.patches, ds2.patches):
        assert dsm.same(p.params["points"], q.params["points"]) and dsm.same(p.pairs, q.pairs)
        assert np.array_equal(p.faces, q.faces) and np.array_equal(p.bary, q.bary)
        assert np.array_equal(p.positions, q.positions)                       # stored as exported


def test_import_refuses_other_meshes(paired, tmp_path):
    hand, mug = paired
    assert ops.export_dataset(filepath=str(tmp_path / "set"), format="JSON") == {"FINISHED"}
    before = {o.name: _state(o) for o in (hand, mug)}
    ds = dsm.read(tmp_path / "set.json")
    ds.meshes[[m.object for m in ds.meshes].index("CE_Mug")].n_vertices += 1
    dsm.write(ds, tmp_path / "bad", "JSON")
    with pytest.raises(RuntimeError, match="CE_Mug has 12694 vertices .* it is not the same mesh"):
        ops.import_dataset(filepath=str(tmp_path / "bad.json"))
    with pytest.raises(RuntimeError, match="no such file"):
        ops.import_dataset(filepath=str(tmp_path / "missing.json"))
    with pytest.raises(RuntimeError, match="no object 'CE_Box'"):
        ops.import_dataset(filepath=str(tmp_path / "set.json"), objects="CE_Box")
    assert {o.name: _state(o) for o in (hand, mug)} == before


def test_cli_sub_commands(paired, tmp_path, capsys):
    from contact_edit_ext.operators.cli import main
    hand, mug = paired
    mesh = patches.surface(mug)
    vals = _thermal(mesh, np.pi / 2, 0.05, radius=0.012)
    np.save(tmp_path / "map.npy", vals)
    out = tmp_path / "imp.json"
    n = len(mug.contact_edit.patches)
    assert main(["import-contacts", "--object", "CE_Mug", "--source", "file", "--map-file",
                 str(tmp_path / "map.npy"), "--name", "Capture", "--out", str(out)]) == 0
    env = json.loads(out.read_text())
    assert env["ok"] and env["command"] == "import-contacts" and env["result"]["patches"] == ["Capture"]
    assert len(mug.contact_edit.patches) == n + 1 and env["result"]["regions"][0]["loops"] == 1
    before = _state(mug)
    capsys.readouterr()
    for argv, code, message in [
            (["import-contacts", "--source", "file"], 2, "--object"),
            (["import-contacts", "--object", "CE_Nope"], 2, "no object with the contact map called 'CE_Nope'"),
            (["import-contacts", "--object", "CE_Mug", "--source", "file"], 2, "needs --map-file"),
            (["import-contacts", "--object", "CE_Mug", "--source", "file", "--map-file", str(tmp_path / "map.npy"),
              "--threshold", "5"], 3, "lower the threshold")]:
        assert main(argv + ["--out", str(out)]) == code, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
        env = json.loads(out.read_text())
        assert env["ok"] is False and env["exit_code"] == code
        assert _state(mug) == before
    exp = tmp_path / "exp.json"
    assert main(["export", "--dataset", str(tmp_path / "cli_set"), "--format", "npz", "--out", str(exp)]) == 0
    res = json.loads(exp.read_text())["result"]
    assert res["written"] == [str(tmp_path / "cli_set.npz")] and res["metrics"]["patches"] == 7
    assert main(["export", "--dataset", str(tmp_path / "x"), "--objects", "CE_Nope", "--out", str(exp)]) == 2
    assert not (tmp_path / "x.json").exists() and not (tmp_path / "x.npz").exists()
    for i in reversed(range(len(mug.contact_edit.patches))):
        patches.remove(mug, i)
    assert main(["import-dataset", "--dataset", str(tmp_path / "cli_set.npz"), "--objects", "CE_Mug",
                 "--out", str(exp)]) == 0
    assert json.loads(exp.read_text())["result"]["patches"] == 4 and _state(mug)[-1][0] == "Capture"
    assert main(["import-dataset", "--dataset", str(tmp_path / "nope.npz"), "--out", str(exp)]) == 2
