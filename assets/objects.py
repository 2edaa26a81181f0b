# SPDX-License-Identifier: GPL-3.0-or-later
"""The default objects, as closed trimesh parts (no bpy).

``OBJECTS[name]() -> (parts, remesh)``: overlapping closed parts whose union
is the object; ``remesh`` is the voxel size (metres) build.py unions them at,
or None when the single part is used as is.  Units are metres, each object's
origin at the centre of its base (it stands on z = 0).
"""
import numpy as np


def box():
    import trimesh
    m = trimesh.creation.box(extents=(0.06, 0.045, 0.10))
    m.apply_translation((0, 0, 0.05))
    return [m], 0.0022


def sphere():
    import trimesh
    m = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    m.apply_translation((0, 0, 0.04))
    return [m], None


def cylinder():
    import trimesh
    m = trimesh.creation.cylinder(radius=0.03, height=0.12, sections=96)
    m.apply_translation((0, 0, 0.06))
    return [m], 0.002


MUG = dict(radius=0.041, height=0.095, wall=0.0055, bottom=0.007,
           handle_radius=0.027, handle_tube=0.0068)


def mug():
    """A mug: a lathed cup (open at the top) and a torus handle on +X: genus 1."""
    import trimesh
    R, H, w, b = MUG["radius"], MUG["height"], MUG["wall"], MUG["bottom"]
    profile = np.array([[0.0, 0.0], [R - 0.004, 0.0], [R, 0.004], [R, H], [R - w, H],
                        [R - w, b + 0.003], [R - w - 0.003, b], [0.0, b]])
    cup = trimesh.creation.revolve(profile, sections=96)
    handle = trimesh.creation.torus(major_radius=MUG["handle_radius"],
                                    minor_radius=MUG["handle_tube"], major_sections=64,
                                    minor_sections=24)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))
    handle.vertices[:, 0] *= 0.75          # a D-shaped loop, not a full ring
    handle.apply_translation((R + 0.010, 0.0, 0.52 * H))
    return [cup, handle], 0.0024


def scissors():
    """A scissor handle: two finger rings joined by a bar: genus 2."""
    import trimesh
    parts = []
    for x, (a, b) in ((-0.022, (0.015, 0.012)), (0.022, (0.017, 0.013))):
        ring = trimesh.creation.torus(major_radius=1.0, minor_radius=0.25, major_sections=64,
                                      minor_sections=20)
        V = np.asarray(ring.vertices, float)
        V[:, 0] *= a
        V[:, 1] *= b
        V[:, 2] *= 0.016
        ring.vertices = V
        ring.apply_translation((x, 0.0, 0.01))
        parts.append(ring)
    bar = trimesh.creation.box(extents=(0.018, 0.009, 0.008))
    bar.apply_translation((0.0, 0.0, 0.01))
    return parts + [bar], 0.0014


def rock(seed=3):
    """An irregular bumpy scan-like shape: a sphere with smooth random bumps."""
    import trimesh
    m = trimesh.creation.icosphere(subdivisions=5, radius=1.0)
    V = np.asarray(m.vertices, float)
    rng = np.random.default_rng(seed)
    r = np.ones(len(V))
    for amp, freq in ((0.12, 1.5), (0.06, 3.0), (0.025, 6.0)):
        for _ in range(6):
            d = rng.normal(size=3)
            d /= np.linalg.norm(d)
            r += amp / 6 * np.sin(freq * (V @ d) * np.pi + rng.uniform(0, 2 * np.pi))
    V = V * r[:, None] * np.array([0.045, 0.035, 0.03])
    out = trimesh.Trimesh(V, np.asarray(m.faces), process=False)
    out.apply_translation((0, 0, -V[:, 2].min()))
    return [out], None


OBJECTS = {"CE_Box": box, "CE_Sphere": sphere, "CE_Cylinder": cylinder, "CE_Mug": mug,
           "CE_Scissors": scissors, "CE_Rock": rock}
