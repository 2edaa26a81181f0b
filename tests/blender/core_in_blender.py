# SPDX-License-Identifier: GPL-3.0-or-later
"""Runs inside a real Blender (--background): enable the installed extension,
import the core through it and perform a transfer.  Prints one RESULT line."""
import json
import sys

import addon_utils
import bpy
import numpy as np

mod = "bl_ext.user_default.contact_edit"
out = {"blender": bpy.app.version_string, "python": sys.version.split()[0]}
addon_utils.enable(mod, default_set=True)
out["panel_registered"] = hasattr(bpy.types, "CONTACTEDIT_PT_main")
import importlib  # noqa: E402
core = importlib.import_module(mod + ".contact_edit")
import potpourri3d  # noqa: E402
out["potpourri3d"] = potpourri3d.__file__



def surface_of(me):
    """SurfaceMesh of a Blender mesh's loop triangles (bulk foreach_get)."""
    me.calc_loop_triangles()
    V = np.zeros(len(me.vertices) * 3)
    me.vertices.foreach_get("co", V)
    F = np.zeros(len(me.loop_triangles) * 3, np.int32)
    me.loop_triangles.foreach_get("vertices", F)
    return core.SurfaceMesh(V.reshape(-1, 3), F.reshape(-1, 3))


bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=5, radius=1.0)
sphere = surface_of(bpy.context.active_object.data)
f, b = sphere.closest_points(np.array([[0.0, 0.0, 1.0]]))
rng = np.random.default_rng(1)
P = np.column_stack([rng.uniform(-0.3, 0.3, 300), rng.uniform(-0.15, 0.15, 300), np.ones(300)])
P /= np.linalg.norm(P, axis=1, keepdims=True)
pf, pb = sphere.closest_points(P)
patch = core.AEPatch.from_points(sphere, pf, pb)
bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=4, radius=2.0, location=(5, 0, 0))
target = surface_of(bpy.context.active_object.data)
s = target.closest_points([[0, 0, 2.0]])
t = target.closest_points([[0.3, 0, 2.0]])
moved = patch.transfer(target, (s[0][0], s[1][0]), (t[0][0], t[1][0]))
Q = target.positions(*moved.reconstruct())
out["transferred"] = int(len(moved.pairing[0]))
out["on_target_radius_err"] = float(np.abs(np.linalg.norm(Q, axis=1) - 2.0).max())
rf, rb = patch.reconstruct()
out["roundtrip_max_err_h"] = float(np.linalg.norm(sphere.positions(rf, rb) - sphere.positions(pf, pb),
                                                  axis=1).max() / sphere.mean_edge_length)
addon_utils.disable(mod, default_set=True)
out["panel_unregistered"] = not hasattr(bpy.types, "CONTACTEDIT_PT_main")
print("RESULT " + json.dumps(out))
