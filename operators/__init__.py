# SPDX-License-Identifier: GPL-3.0-or-later
"""Everything that imports bpy: storage, operators, gizmos, drawing, panels."""
import bpy
from bpy.app.handlers import persistent

from . import draw, gizmos, grasp_ops, panel, patch_ops, patches, props, tools

_modules = (props, panel, grasp_ops, patch_ops, tools, draw, gizmos)   # tools after their operators


@persistent
def _geometry_updated(scene, depsgraph):
    patches.geometry_updated(depsgraph)


@persistent
def _drop_caches(*_args):
    """Numpy caches of Blender data are rebuilt after undo and file loads."""
    patches.clear_cache()
    draw._axis_cache.clear()


def register():
    for m in _modules:
        m.register()
    for h in (bpy.app.handlers.load_post, bpy.app.handlers.undo_post, bpy.app.handlers.redo_post):
        h.append(_drop_caches)
    bpy.app.handlers.depsgraph_update_post.append(_geometry_updated)


def unregister():
    if _geometry_updated in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(_geometry_updated)
    for h in (bpy.app.handlers.load_post, bpy.app.handlers.undo_post, bpy.app.handlers.redo_post):
        if _drop_caches in h:
            h.remove(_drop_caches)
    for m in reversed(_modules):
        m.unregister()
