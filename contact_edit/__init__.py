# SPDX-License-Identifier: GPL-3.0-or-later
"""ContactEdit core (no bpy): surfaces, geodesics and the three contact models."""
from .errors import ContactEditError
from .mesh import SurfaceMesh
from .pointcloud import PointCloud
from .points import SurfacePoints
from .axis import Axis
from .ae import AEPatch
from .spe import SPEPatch, SPEGroup
from .boundary import BoundaryPatch
from .track import BoundaryTrack
from .group import PatchGroup
from .models import OPERATIONS
from .convert import convert, group
from .geodesics import trace, log_map, shoot
from .paths import GeodesicPath, shortest_path, transport
from .sampling import near_stroke, sample_band
from . import tangent
from .repair import map_to_repaired
from .triangulate import triangulate

__all__ = ["ContactEditError", "SurfaceMesh", "PointCloud", "Axis", "AEPatch", "SPEPatch",
           "SPEGroup", "BoundaryPatch", "BoundaryTrack", "PatchGroup", "OPERATIONS", "convert",
           "group", "trace", "shortest_path", "log_map", "transport", "shoot", "tangent",
           "SurfacePoints", "sample_band", "near_stroke", "GeodesicPath", "map_to_repaired", "triangulate"]
