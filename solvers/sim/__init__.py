# SPDX-License-Identifier: GPL-3.0-or-later
"""MuJoCo scene building from plain arrays (no bpy): the hand rig as bodies,
hinge/slide joints and position actuators on a floating base, skin hulls as
colliders, objects as free convex bodies, a ground plane, MJCF export.
See docs/sim.md."""
from .export import export_mjcf
from .objects import SimObject, SimSettings
from .scene import SimScene, build_scene, load_scene, scene_from_model

__all__ = ["SimObject", "SimScene", "SimSettings", "build_scene", "export_mjcf", "load_scene",
           "scene_from_model"]
