# SPDX-License-Identifier: GPL-3.0-or-later
"""ContactEdit: pose hands by drawing contact areas (Blender extension).

Only register()/unregister() touch bpy, so the extension root also loads as a
plain package outside Blender (``<pkg>.contact_edit``, ``<pkg>.solvers``).
"""


def register():
    from . import operators
    operators.register()


def unregister():
    from . import operators
    operators.unregister()
