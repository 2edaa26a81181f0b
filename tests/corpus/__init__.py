# SPDX-License-Identifier: GPL-3.0-or-later
"""A corpus of our own hard and broken meshes (issue: robustness).

:mod:`.geometry` makes valid but hard meshes (coarse irregular bumpy blobs,
higher genus, voxel wrappers of multi-part hands); :mod:`.defects` makes
meshes with each defect class a user's asset can have.  Everything is
procedural and seeded; nothing here needs ``../shared``.
"""
