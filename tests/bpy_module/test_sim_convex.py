# SPDX-License-Identifier: GPL-3.0-or-later
"""The MuJoCo Preview's convex decomposition in Blender: non-convex objects
collide as their convex parts (CoACD), cached on the object (moving it
keeps the cache, editing the mesh renews it, the .blend keeps it), the
default mug and scissors from the library the extension ships; the mug,
now 115 g instead of the 277 g of its filled hull, still holds."""
import json
import pathlib
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
pytest.importorskip("coacd")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from contact_edit_ext.operators.sim import convex, scene as sc     # noqa: E402
from contact_edit_ext.operators.sim.settings import settings, sim_settings   # noqa: E402

SCENE = ROOT / "assets" / "default_scene.blend"
NAMES = dict(armature="CE_HandRig", hand="CE_Hand")


def build(tmp_path, target, name="build"):
    path = tmp_path / f"{name}.json"
    assert bpy.ops.contact_edit.sim_build(**NAMES, target=target, report_path=str(path)) == {"FINISHED"}
    return json.loads(path.read_text())


def test_the_mug_collides_as_its_library_parts_and_still_holds(registered, tmp_path):
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    mug = bpy.data.objects["CE_Mug"]
    assert convex.PROP not in mug
    rep = build(tmp_path, "CE_Mug")
    d = rep["decomposition"]["CE_Mug"]
    assert d["parts"] == 16 and d["source"] == "library" and not d["convex"] and d["time_s"] < 2.0
    assert rep["geoms"] - rep["hand_hulls"] >= 16                    # one collider per part
    assert 0.09 < rep["mass_kg"]["CE_Mug"] < 0.14                     # 115 g (the filled hull: 277 g)
    again = build(tmp_path, "CE_Mug", "again")
    assert again["decomposition"]["CE_Mug"]["source"] == "object"    # cached on the object now
    mug.location.x += 0.05                                            # moved: the cache holds, the parts move
    mug.rotation_euler.z += 0.3
    bpy.context.view_layer.update()
    read = sc.read_scene(bpy.context, NAMES["armature"], NAMES["hand"], "CE_Mug", sim_settings(settings(bpy.context)))
    assert read.decomposition["CE_Mug"]["source"] == "object"
    parts, _ = convex.object_parts(mug, sim_settings(settings(bpy.context)))
    P = np.vstack(parts)
    V = np.array([mug.matrix_world @ v.co for v in mug.data.vertices])
    assert np.all(P >= V.min(axis=0) - 1e-3) and np.all(P <= V.max(axis=0) + 1e-3)   # on the moved mug
    assert np.abs(P.max(axis=0) - V.max(axis=0)).max() < 2e-3
    # the convex box: one hull, and OFF gives the mug one hull too
    assert build(tmp_path, "CE_Box", "box")["decomposition"]["CE_Box"]["convex"] is True
    settings(bpy.context).decompose = "OFF"
    off = build(tmp_path, "CE_Mug", "off")
    assert off["decomposition"]["CE_Mug"]["parts"] == 1 and off["mass_kg"]["CE_Mug"] > 0.25


def test_a_new_object_is_computed_renewed_when_edited_and_saved_with_the_blend(registered, tmp_path):
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    mug = bpy.data.objects["CE_Mug"]
    bpy.ops.mesh.primitive_torus_add(major_radius=0.03, minor_radius=0.008, major_segments=24, minor_segments=10,
                                     location=tuple(mug.location))
    ring = bpy.context.active_object
    ring.name = "Ring"
    settings(bpy.context).decompose_threshold = 0.1
    rep = build(tmp_path, ring.name)
    d = rep["decomposition"]["Ring"]
    assert d["source"] == "computed" and 4 <= d["parts"] <= 16
    key = ring[convex.PROP]["key"]
    ring.data.vertices[0].co.z += 0.003                               # an edit: a new key, computed again
    assert build(tmp_path, ring.name, "edited")["decomposition"]["Ring"]["source"] == "computed"
    assert ring[convex.PROP]["key"] != key
    path = tmp_path / "ring.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    assert build(tmp_path, "Ring", "reloaded")["decomposition"]["Ring"]["source"] == "object"
    ring = bpy.data.objects["Ring"]
    ring[convex.PROP]["points"] = [1.0, 2.0]                           # damaged: computed again, not an error
    assert build(tmp_path, "Ring", "damaged")["decomposition"]["Ring"]["source"] == "computed"
