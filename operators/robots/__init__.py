# SPDX-License-Identifier: GPL-3.0-or-later
"""Robot hands from URDF / MJCF: ``importer`` (MuJoCo model -> armature,
rigid links, wrapper) and ``ops`` (``contact_edit.import_robot_hand``)."""
from . import ops

modules = (ops,)
