# SPDX-License-Identifier: GPL-3.0-or-later
"""Grasp: scene settings, the solve's Blender I/O, and the operators."""
from . import ops, settings

modules = (settings, ops)
