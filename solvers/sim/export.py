# SPDX-License-Identifier: GPL-3.0-or-later
"""Export a built scene as MJCF that runs outside Blender.

``MjSpec.to_xml`` writes meshes given by vertex arrays (``uservert`` /
``userface``, which is how every collider here is made) *inline* in the
``<asset><mesh vertex=... face=...>`` elements, so the export is one
self-contained XML file: there are no mesh files to write.  MuJoCo 4.0's
writer prints 6 significant digits (positions, quaternions, mesh vertices),
so the reloaded model reproduces body poses to ~1e-6 of the scene's size,
not bit-exactly (a binary mesh file would not help: MuJoCo's STL/MSH are
float32).  The keyframe ``pose`` holds the grasp's qpos and actuator
targets.
"""
import pathlib

from ...contact_edit.errors import ContactEditError


def export_mjcf(scene, path):
    """Write ``scene`` (a :class:`~.scene.SimScene`) to ``path`` (.xml);
    returns the path.  Reload with ``mujoco.MjModel.from_xml_path(path)``."""
    path = pathlib.Path(path)
    if path.suffix.lower() != ".xml":
        raise ContactEditError(f"MJCF export needs a .xml path, got {str(path)!r}")
    try:
        xml = scene.spec.to_xml()
    except ValueError as e:
        raise ContactEditError(f"MuJoCo could not write the scene: {e}") from None
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(xml)
    return path
