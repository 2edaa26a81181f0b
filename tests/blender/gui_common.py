# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared by the real-window test scripts: the 3D view of the first window
and an atomic JSON state writer (read by the xdotool driver and the test)."""
import json
import os

import bpy


def state_path(default):
    """The state file named after '--' on Blender's command line."""
    import sys
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    return args[0] if args else default


def view3d():
    """(window, VIEW_3D area, its WINDOW region) of the first window."""
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return win, area, region


def save_state(path, state):
    with open(path + ".tmp", "w") as f:
        json.dump(state, f)
    os.replace(path + ".tmp", path)
