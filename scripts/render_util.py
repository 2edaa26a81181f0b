# SPDX-License-Identifier: GPL-3.0-or-later
"""Small headless-rendering helpers for the demo and the docs pictures
(bpy module, Cycles CPU)."""
import numpy as np


def dots(P, N, radius):
    """One mesh of small octahedra at points P, lifted along normals N."""
    base = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]]) * radius
    tri = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    V = (P[:, None, :] + 0.5 * radius * N[:, None, :] + base[None]).reshape(-1, 3)
    F = (tri[None] + 6 * np.arange(len(P))[:, None, None]).reshape(-1, 3)
    return V, F


def add_mesh(bpy, name, V, F, color, smooth=True):
    from contact_edit_ext.operators.bridge import mesh_from_arrays
    me = mesh_from_arrays(bpy, name, V, F, smooth=smooth)
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*color, 1)
    bsdf.inputs["Roughness"].default_value = 0.55
    me.materials.append(mat)
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def stage(bpy, target, offset, lens=50, clip=0.005, sun=(0.7, 0.2, -0.6), strength=0.7):
    """Camera looking at ``target`` from ``target + offset``, a sun, a grey world."""
    import mathutils
    sc = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    sc.collection.objects.link(cam)
    target = np.asarray(target, float)
    cam.location = tuple(target + np.asarray(offset, float))
    cam.rotation_euler = (mathutils.Vector(target.tolist()) - cam.location).to_track_quat("-Z", "Y").to_euler()
    cam.data.lens = lens
    cam.data.clip_start = clip
    sc.camera = cam
    light = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    light.data.energy = 3.5
    light.rotation_euler = sun
    sc.collection.objects.link(light)
    world = bpy.data.worlds.new("World")
    world.use_nodes = True
    bg = world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (0.85, 0.85, 0.87, 1)
    bg.inputs["Strength"].default_value = strength
    sc.world = world
    return cam


def render(bpy, path, samples=16, size=(640, 480)):
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"
    sc.cycles.device = "CPU"
    sc.cycles.samples = samples
    sc.render.resolution_x, sc.render.resolution_y = size
    sc.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
