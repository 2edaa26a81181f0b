# SPDX-License-Identifier: GPL-3.0-or-later
"""The MuJoCo Preview panel and its operators (build, hold test, bake, live,
export): ``settings`` (the scene's PropertyGroup), ``scene`` (Blender <->
``solvers.sim``), ``rollout`` (plain runs, no bpy), ``bake``, ``ops``,
``live``, ``panel``."""
from . import live, ops, panel, settings

modules = (settings, ops, live, panel)
