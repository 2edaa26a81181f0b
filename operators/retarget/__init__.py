# SPDX-License-Identifier: GPL-3.0-or-later
"""The Retarget panel and its operators (thesis ch. 6): import, extract
contacts, transfer, solve, refine, fit, bake, metrics, run."""
import bpy
from bpy.app.handlers import persistent

from . import annotate_ops, importer, ops, panel, settings, state


@persistent
def _file_loaded(*_args):
    state.clear()


class _Handlers:
    @staticmethod
    def register():
        for c in importer.classes:
            bpy.utils.register_class(c)
        bpy.app.handlers.load_post.append(_file_loaded)

    @staticmethod
    def unregister():
        if _file_loaded in bpy.app.handlers.load_post:
            bpy.app.handlers.load_post.remove(_file_loaded)
        for c in reversed(importer.classes):
            bpy.utils.unregister_class(c)


modules = (settings, ops, annotate_ops, _Handlers, panel)
