# SPDX-License-Identifier: GPL-3.0-or-later
"""What a ContactMPC task hands the controller (a value type, no logic
beyond lookups).

Frames are demonstration frames at ``fps`` (frame 0 = the motion's first
frame); the controller runs the demonstration slowed down, sim time
t (s) <-> frame ``t * fps / slowdown``.  World frame, metres, radians.
"""
from dataclasses import dataclass

import mujoco
import numpy as np

from ....contact_edit.errors import ContactEditError
from ...retarget.spline import CubicSpline


@dataclass(frozen=True)
class MPCTask:
    """A tracking task.

    * ``model``: the MjModel (the controller copies it and sets the
      timesteps); its actuators (position PD) are the spline's DOF columns
      in order; ``qpos0`` (nq,) the initial configuration;
    * ``spline``: the retargeted (or scripted) motion, one column per
      actuator; ``root`` the root (wrist) columns, which follow their
      spline;
    * ``object_qpos`` (n_o,) qpos addresses of the object configuration
      q_o and ``object_demo`` (F, n_o) the demonstrated q̂_o per frame;
    * ``hand_sensor`` / ``object_sensor`` (P,) sensordata addresses of the
      framepos sensors of the expected contact points (pair p: a site on
      the hand, a site on the object), ``expected`` (F, P) bool, the pairs
      expected in contact at each frame;
    * ``hand_geoms`` / ``object_geoms``: geom ids for "the hand touches the
      object" (time to failure); ``hand_dofs`` qvel addresses of the agent;
    * ``completion``: callable(qpos (N, nq)) -> dict of bools/numbers."""
    name: str
    model: mujoco.MjModel
    qpos0: np.ndarray
    spline: CubicSpline
    root: np.ndarray
    fps: float
    object_qpos: np.ndarray
    object_demo: np.ndarray
    hand_sensor: np.ndarray
    object_sensor: np.ndarray
    expected: np.ndarray
    hand_geoms: np.ndarray
    object_geoms: np.ndarray
    hand_dofs: np.ndarray
    completion: object = None

    def __post_init__(self):
        m = self.model
        if self.spline.n_dofs != m.nu:
            raise ContactEditError(f"Task {self.name!r}: the motion has {self.spline.n_dofs} DOFs but the model "
                                   f"has {m.nu} actuators")
        F = len(self.object_demo)
        if self.expected.shape != (F, len(self.hand_sensor)) or len(self.object_sensor) != len(self.hand_sensor):
            raise ContactEditError(f"Task {self.name!r}: expected contacts must be (frames, pairs) = "
                                   f"({F}, {len(self.hand_sensor)}), got {self.expected.shape}")

    @property
    def n_frames(self):
        return len(self.object_demo)

    def frame_index(self, frames):
        """Nearest demonstration frame (clamped) of fractional ``frames``."""
        return np.clip(np.rint(np.asarray(frames, float)).astype(np.int64), 0, self.n_frames - 1)

    def object_target(self, frames):
        """q̂_o at fractional frames, (m, n_o), linear between frames."""
        f = np.clip(np.asarray(frames, float), 0, self.n_frames - 1)
        x = np.arange(self.n_frames)
        return np.stack([np.interp(f, x, c) for c in self.object_demo.T], axis=-1)

    def expected_at(self, frames):
        """(m, P) bool: the expected pairs at the nearest frames."""
        return self.expected[self.frame_index(frames)]
