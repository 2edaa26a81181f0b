# SPDX-License-Identifier: GPL-3.0-or-later
"""The bridge between Blender data and numpy: the only place that reads or
writes meshes and rigs for the core and the solvers.

``mesh`` (mesh datablocks, rest and posed surfaces), ``rig`` (armatures,
poses), ``controls`` (production rigs solved through their control bones),
``parts`` (rigid multi-part hands).  The names are re-exported here.
"""
from .mesh import (mesh_arrays, mesh_from_arrays, surface_mesh, transform,  # noqa: F401
                   world_arrays)
from .rig import OBJECT_ROOT, get_pose, key_pose, rig_from_blender, set_pose  # noqa: F401
from .parts import make_wrapper, rig_from_rigid_parts, rigid_parts, voxel_union  # noqa: F401
from .controls import control_rig_from_blender, needs_controls  # noqa: F401
