# SPDX-License-Identifier: GPL-3.0-or-later
"""The MuJoCo Preview panel and its operators (build, hold test, bake, live,
export, track motion): ``settings`` (the scene's PropertyGroup), ``scene`` (Blender <->
``solvers.sim``), ``rollout`` (plain runs, no bpy), ``bake``, ``ops``,
``live``, ``track`` (ContactMPC), ``panel``."""
from . import live, ops, panel, settings, track

modules = (settings, ops, live, track, panel)
