# SPDX-License-Identifier: GPL-3.0-or-later
"""Run by test_extension.py in a fresh interpreter (python -S):
argv = zip path, isolated site dir (bpy + numpy only).  Installs the zip into
BLENDER_USER_EXTENSIONS, enables/disables it twice, then runs a transfer with
the core imported through the installed extension.  Prints one JSON line."""
import json
import sys

zip_path, site_dir = sys.argv[1], sys.argv[2]
sys.path.insert(0, site_dir)

import bpy  # noqa: E402  (must come first: it puts Blender's modules on sys.path)
import addon_utils  # noqa: E402
import numpy as np  # noqa: E402

out = {}
res = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                               enable_on_install=True)
out["install"] = sorted(res)
mod = "bl_ext.user_default.contact_edit"
out["enabled_after_install"] = mod in bpy.context.preferences.addons
cycles = []
for _ in range(2):
    addon_utils.disable(mod, default_set=True)
    off = hasattr(bpy.types, "CONTACTEDIT_PT_main")
    addon_utils.enable(mod, default_set=True)
    on = hasattr(bpy.types, "CONTACTEDIT_PT_main")
    cycles.append([off, on])
out["cycles"] = cycles

import importlib  # noqa: E402
core = importlib.import_module(mod + ".contact_edit")
import potpourri3d, igl, scipy, trimesh, nlopt  # noqa: E402,F401
out["wheel_paths"] = {m.__name__: m.__file__ for m in (potpourri3d, igl, scipy, trimesh, nlopt)}
out["ext_site"] = bpy.utils.user_resource("EXTENSIONS", path=".local")

# a real transfer through the installed extension: plane patch -> cylinder
import trimesh.creation  # noqa: E402
n = 41
t = np.linspace(-1, 1, n)
X, Y = np.meshgrid(t, t)
V = np.column_stack([X.ravel(), Y.ravel(), np.zeros(n * n)])
idx = np.arange(n * n).reshape(n, n)
F = np.vstack([np.column_stack([idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()]),
               np.column_stack([idx[:-1, :-1].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()])])
plane = core.SurfaceMesh(V, F)
rng = np.random.default_rng(0)
P = np.column_stack([rng.uniform(-0.2, 0.2, 200), rng.uniform(-0.1, 0.1, 200), np.zeros(200)])
f, b = plane.closest_points(P)
patch = core.AEPatch.from_points(plane, f, b)
cyl = trimesh.creation.cylinder(radius=0.4, height=2.0, sections=96)
cyl = trimesh.remesh.subdivide_to_size(cyl.vertices, cyl.faces, 0.04)
target = core.SurfaceMesh(*cyl)
s = target.closest_points([[0.4, 0, 0]])
tw = target.closest_points([[0.4, 0, 0.3]])
moved = patch.transfer(target, (s[0][0], s[1][0]), (tw[0][0], tw[1][0]))
Q = target.positions(*moved.reconstruct())
out["transfer_points"] = int(len(moved.pairing[0]))
out["transfer_max_radius_err"] = float(np.abs(np.linalg.norm(Q[:, :2], axis=1) - 0.4).max())
rf, rb = patch.reconstruct()
out["roundtrip_max_err"] = float(np.linalg.norm(plane.positions(rf, rb) - P, axis=1).max())
addon_utils.disable(mod, default_set=True)
out["disabled_clean"] = not hasattr(bpy.types, "CONTACTEDIT_PT_main")
print("RESULT " + json.dumps(out))
