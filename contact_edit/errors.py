# SPDX-License-Identifier: GPL-3.0-or-later
"""The one exception type the core raises for bad input."""


class ContactEditError(ValueError):
    """An input the core cannot work with, described so an artist can fix it.

    Raised *before* anything is changed: the mesh, the patch and the scene stay
    as they were.  Operators report ``str(err)`` in Blender's status bar.
    """
