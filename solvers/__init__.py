# SPDX-License-Identifier: GPL-3.0-or-later
"""Solvers (no bpy): rig kinematics, grasp solver, retargeting, MuJoCo.

Empty until the grasp-solver issue lands."""
