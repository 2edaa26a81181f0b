# SPDX-License-Identifier: GPL-3.0-or-later
"""Retargeting hand-object motions between different hands (thesis ch. 6), no bpy.

``atlas`` (contact transfer through corresponding axial curves, Eq. 6.1-6.2),
``problem``/``pose``/``passes`` (the per-frame pose Eq. 6.3-6.8 in two passes),
``refine`` (finite-acceleration refinement), ``spline`` (the bounded cubic
B-spline fit and its Bezier keys), ``metrics`` (intersection volumes, contact
errors), ``baselines`` (fingertip IK, DexPilot), ``grab`` (the GRAB-derived
.npz format), ``pipeline`` (the steps joined).  Import the modules directly."""
