# SPDX-License-Identifier: GPL-3.0-or-later
"""Everything that imports bpy, by feature: ``store`` (the data in the
.blend and its only writer), ``bridge`` (Blender data <-> numpy), ``patches``
and ``grasp`` (operators), ``ui`` (panels, tools, gizmos, overlays, keymap),
``modal`` (the interactive tools' state machines), ``cli`` (the
``blender --command contact_edit`` command line)."""
import bpy
from bpy.app.handlers import persistent

from . import animation, cli, design, grasp, io, patches, retarget, robots, sim, ui
from .bridge import surfaces
from .store import props

_modules = (props, *grasp.modules, *patches.modules, *ui.modules, *retarget.modules, *robots.modules, *sim.modules,
            *io.modules, *animation.modules, *design.modules, cli)


@persistent
def _geometry_updated(scene, depsgraph):
    surfaces.geometry_updated(depsgraph)


@persistent
def _drop_caches(*_args):
    """Numpy caches of Blender data are rebuilt after undo and file loads."""
    surfaces.clear_cache()
    ui.overlay.clear_cache()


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
