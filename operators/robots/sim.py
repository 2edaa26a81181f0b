# SPDX-License-Identifier: GPL-3.0-or-later
"""The MuJoCo scene of an imported robot hand (the Blender side of
``solvers.robot.sim``): a hand whose rig has coupled joints (URDF mimic,
closed loops) is simulated from the file it was imported from, so MuJoCo
keeps its couplings exactly; an open-chain hand uses the generic builder
(``solvers.sim.build_scene``: a body per bone, hulls of the rigid parts)."""
import os

from ...contact_edit.errors import ContactEditError
from .importer import robot_info


def robot_scene_for(arm, rig, theta, objects=(), settings=None):
    """``solvers.robot.sim.RobotSimScene`` of the armature ``arm`` (its
    numpy ``rig`` at ``theta``, the ``SimObject`` s, ``SimSettings``) when
    it is an imported robot hand with coupled joints, else None."""
    info = robot_info(arm)
    if not info or not getattr(rig, "driven", None):
        return None
    path = info.get("source", "")
    if not os.path.isfile(path):
        raise ContactEditError(f"{arm.name}: its coupled joints are simulated from the robot file it was "
                               f"imported from, {path or '(none)'}, which is missing; import the hand again")
    from ...solvers.robot.sim import robot_scene
    return robot_scene(path, rig, theta, info["joints"], objects, settings)
