# SPDX-License-Identifier: GPL-3.0-or-later
"""ContactEdit core (no bpy): surfaces, geodesics and contact models."""
from .errors import ContactEditError
from .mesh import SurfaceMesh
from .axis import Axis
from .ae import AEPatch
from .group import PatchGroup
from .geodesics import trace, shortest_path, log_map, transport, shoot
from . import tangent

__all__ = ["ContactEditError", "SurfaceMesh", "Axis", "AEPatch", "PatchGroup",
           "trace", "shortest_path", "log_map", "transport", "shoot", "tangent"]
