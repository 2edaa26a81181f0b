# SPDX-License-Identifier: GPL-3.0-or-later
"""Robot hands from URDF or MJCF, compiled by MuJoCo, as plain arrays.

:func:`load_robot` parses the file with ``mujoco.MjSpec`` (MJCF as is; a
URDF gets the ``<mujoco><compiler balanceinertia="true"
discardvisual="false" strippath="false"/></mujoco>`` extension element
that real URDF hands need), compiles it and reads the
compiled ``MjModel`` at ``qpos0``: bodies (parent, world frame), joints
(hinge/slide anchor and axis in world, range), the link meshes (world
(V, F) per body: every mesh geom, visual and collision, flagged, plus
primitives meshed here; the importer takes the visual meshes) and the
couplings (equality constraints; URDF mimic joints arrive as joint
equalities).  :func:`loop_relations` fits the joints of closed loops
(four-bar linkages) as polynomials of the loop's driver, from MuJoCo's
own solution of the loop.
:func:`robot_bones` lays out the armature the Blender importer builds (one
bone per joint, bone X = joint axis, head at the joint anchor) and
:func:`robot_skeleton` the same as a numpy :class:`~.rig.Skeleton`, so the
FK of the imported rig can be checked against MuJoCo's own kinematics.

World frame = MuJoCo's world at ``qpos0``, metres, radians.  A bone angle
(or slide length) is ``qpos - qpos0`` of its joint, sign +1.

Modules: ``model`` (load / compile, the arrays), ``layout`` (the armature,
joint map, skeleton, couplings as bone channels), ``loops`` (closed-loop
fits), ``meshes`` (primitives, decimation).
"""
from .layout import (RobotBone, _hand_size, _link_target, _perp, channel_couplings, channels_of,  # noqa: F401
                     joint_bounds, joint_dofs, joint_map, qpos_of, robot_bones, robot_skeleton)
from .loops import LoopFit, _actuated, loop_relations  # noqa: F401
from .meshes import cluster_decimate, primitive_mesh  # noqa: F401
from .model import (EQ_KINDS, HINGE, SLIDE, Coupling, RobotBody, RobotJoint, RobotMesh,  # noqa: F401
                    RobotModel, _ancestors, _chain, _couplings, _frame, _urdf_spec, compile_robot,
                    load_robot)
