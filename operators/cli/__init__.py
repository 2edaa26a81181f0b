# SPDX-License-Identifier: GPL-3.0-or-later
"""``blender --background --command contact_edit <sub> ...``: ContactEdit's
command line for batch jobs and pipelines (JSON in and out, exit codes).

The same entry without a Blender binary, for scripts using the bpy module:
``from <ext>.operators.cli import main; main(["solve", "scene.blend", ...])``.
Each feature's sub-commands live in a module of their own (imported below,
which registers them in :data:`app.COMMANDS`)."""
import bpy

from . import app, commands  # noqa: F401  (commands: registers the sub-commands)
from .app import main  # noqa: F401

_handle = None


def _execute(argv):
    return app.main(argv)


def register():
    global _handle
    reg = getattr(bpy.utils, "register_cli_command", None)        # Blender 4.2+
    if reg is not None and _handle is None:
        _handle = reg(app.PROG, _execute)


def unregister():
    global _handle
    if _handle is not None:
        bpy.utils.unregister_cli_command(_handle)
        _handle = None

