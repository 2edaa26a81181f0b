# SPDX-License-Identifier: GPL-3.0-or-later
"""Link meshes: MuJoCo primitives meshed (:func:`primitive_mesh`) and
large link meshes decimated for Blender (:func:`cluster_decimate`).
Units of the input (metres)."""
import numpy as np

from ...contact_edit.errors import ContactEditError


def primitive_mesh(kind, size):
    """(V, F) of a MuJoCo primitive geom in its own frame (``size`` as in
    ``geom_size``: half-extents / radius, half-length), or None for planes
    and height fields."""
    import mujoco
    import trimesh
    T = mujoco.mjtGeom
    if kind == int(T.mjGEOM_BOX):
        mesh = trimesh.creation.box(extents=2.0 * size)
    elif kind == int(T.mjGEOM_SPHERE):
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif kind == int(T.mjGEOM_CAPSULE):
        mesh = trimesh.creation.capsule(height=2.0 * size[1], radius=size[0], count=[16, 8])
    elif kind == int(T.mjGEOM_CYLINDER):
        mesh = trimesh.creation.cylinder(radius=size[0], height=2.0 * size[1], sections=24)
    elif kind == int(T.mjGEOM_ELLIPSOID):
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.vertices *= size
    else:
        return None
    return np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)


def cluster_decimate(V, F, max_faces):
    """(V, F) with about ``max_faces`` triangles or fewer by vertex
    clustering: vertices snapped to a grid whose cell (m) follows from the
    surface area (2 triangles per cell face), merged to their cluster mean,
    collapsed and repeated faces dropped.  Deviation <= one cell; the input
    is returned when it is small enough (or ``max_faces`` is 0)."""
    V, F = np.asarray(V, float), np.asarray(F, np.int64)
    if not max_faces or len(F) <= max_faces:
        return V, F
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
    cell = np.sqrt(2.0 * area / max_faces)
    for _ in range(8):
        key = np.floor((V - V.min(axis=0)) / cell).astype(np.int64)
        _, inv = np.unique(key, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        n = int(inv.max()) + 1
        W = np.bincount(inv, minlength=n).astype(float)
        C = np.column_stack([np.bincount(inv, V[:, a], minlength=n) for a in range(3)]) / W[:, None]
        G = inv[F]
        keep = (G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 0] != G[:, 2])
        G = G[keep]
        _, first = np.unique(np.sort(G, axis=1), axis=0, return_index=True)
        G = G[np.sort(first)]
        if len(G) <= max_faces:
            used = np.unique(G)
            remap = np.full(n, -1, np.int64)
            remap[used] = np.arange(len(used))
            return C[used], remap[G]
        cell *= 1.25
    raise ContactEditError("Internal: the link mesh could not be decimated")   # pragma: no cover
