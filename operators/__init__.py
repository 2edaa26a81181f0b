# SPDX-License-Identifier: GPL-3.0-or-later
"""Everything that imports bpy: panels, operators, preferences."""
import bpy

from . import grasp_ops, panel

_modules = (panel, grasp_ops)


def register():
    for m in _modules:
        m.register()


def unregister():
    for m in reversed(_modules):
        m.unregister()
