# SPDX-License-Identifier: GPL-3.0-or-later
"""Value types of the hold test (``hold.py``): its settings, the per-phase
verdicts, the result with its JSON report, and the recorded trajectory.

Units: metres, seconds, degrees for reported rotations, radians / scene
units for theta (the rig's own units).  Poses are world space; the object's
displacement and rotation are measured *relative to the hand* (the root
bone's body frame) against the object-in-hand pose at the release.
"""
from dataclasses import dataclass, field

import numpy as np

from ...contact_edit.errors import ContactEditError

VERDICTS = ("held", "slipped", "dropped")
AXIS_DIRECTIONS = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0),
                   "+z": (0, 0, 1), "-z": (0, 0, -1)}


@dataclass
class HoldSettings:
    """The hold test's phases and thresholds (SI units).

    * ``close_s`` s: the welded object, the fingers driven from the opened
      pose to the solved pose plus ``squeeze_m`` (m, along the contact
      normals, through the pose Jacobian's pseudo-inverse); targets ramp over
      the first ``close_ramp`` fraction of the phase.  3 mm: with 2 mm the
      robot pinches' verdicts (test_robot_hold.py) flipped between held and
      slipped with sub-millimetre changes of the solved pose; with 3 mm every
      one held at each intersection weight from 30 to 100 and under
      0.02 rad of noise on the pose (docs/robots.md);
    * ``settle_s`` s under gravity, the object released;
    * ``lift_m`` m raised along world +Z in ``lift_s`` s (smoothstep);
    * ``disturb`` axis names, each ``disturb_s`` s with the wrist fixed and
      gravity turned along that axis (``disturb_accel`` m/s^2, None: the
      magnitude of the model's gravity) — the disturbance protocol used to
      validate grasp datasets;
    * verdict thresholds: held = moved < ``held_m`` and turned <
      ``held_deg`` relative to the hand; ``dropped`` = no hand contact left;
    * opening (see ``hold.open_pose``): at most ``open_step_m`` m of
      motion per check, ``open_margin_m`` m of clearance, at most
      ``open_iterations`` checks;
    * ``monitor_s`` s between contact / penetration samples, ``record_fps``
      frames per second of the recorded trajectory (None: no recording).
    """
    close_s: float = 0.3
    close_ramp: float = 0.7
    squeeze_m: float = 0.003
    settle_s: float = 0.5
    lift_m: float = 0.1
    lift_s: float = 0.5
    disturb: tuple = ("+x", "-x", "+y", "-y", "+z", "-z")
    disturb_s: float = 0.25
    disturb_accel: float = None
    held_m: float = 0.01
    held_deg: float = 10.0
    open_step_m: float = 0.002
    open_margin_m: float = 0.0005
    open_iterations: int = 200
    monitor_s: float = 0.01
    record_fps: float = 24.0

    def check(self):
        for name in ("close_s", "settle_s", "lift_s", "disturb_s", "monitor_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ContactEditError(f"Hold test: {name} must be a duration >= 0 s, got {v!r}")
        if not (self.open_step_m > 0 and self.open_margin_m >= 0 and self.open_iterations >= 1):
            raise ContactEditError("Hold test: the opening needs open_step_m > 0, open_margin_m >= 0 "
                                   "and open_iterations >= 1")
        if not 0 < self.close_ramp <= 1:
            raise ContactEditError(f"Hold test: close_ramp must be in (0, 1], got {self.close_ramp!r}")
        bad = [a for a in self.disturb if a not in AXIS_DIRECTIONS]
        if bad:
            raise ContactEditError(f"Hold test: unknown disturbance axes {bad}; use {list(AXIS_DIRECTIONS)}")
        if not (self.held_m > 0 and self.held_deg > 0):
            raise ContactEditError("Hold test: the held thresholds must be > 0")
        if self.record_fps is not None and not self.record_fps > 0:
            raise ContactEditError(f"Hold test: record_fps must be > 0, got {self.record_fps!r}")
        return self

    def phase_plan(self):
        """[(name, duration s)] in order: close, settle, lift, disturb ±axes."""
        plan = [("close", self.close_s), ("settle", self.settle_s), ("lift", self.lift_s)]
        return plan + [(f"disturb {a}", self.disturb_s) for a in self.disturb]


@dataclass
class PhaseResult:
    """One phase: its verdict, the object's displacement (m) and rotation
    (deg) relative to the hand at the end of the phase, hand-object
    contacts then, the deepest hand-object penetration (m) sampled during
    it, and its start/end simulated time (s)."""
    name: str
    verdict: str
    displacement_m: float
    rotation_deg: float
    contacts: int
    max_penetration_m: float
    start_s: float = 0.0
    end_s: float = 0.0

    def to_dict(self):
        return {"name": self.name, "verdict": self.verdict, "displacement_m": float(self.displacement_m),
                "rotation_deg": float(self.rotation_deg), "contacts": int(self.contacts),
                "max_penetration_m": float(self.max_penetration_m)}


@dataclass
class SimTrajectory:
    """Simulated motion sampled for a bake: ``times`` (T,) s from the start
    of the close phase, ``theta`` (T, D) in the rig's units (the root bone's
    DOFs included), ``base`` (T, 6) the floating base (slides m, hinges
    rad: world offsets of the root on top of theta), ``qpos`` (T, nq) the
    full MuJoCo state, ``objects`` name -> (T, 7) world position m +
    quaternion w x y z of each free object's body (its hull centroid frame)."""
    times: np.ndarray
    theta: np.ndarray
    base: np.ndarray
    qpos: np.ndarray
    objects: dict = field(default_factory=dict)

    def __len__(self):
        return len(self.times)


@dataclass
class HoldResult:
    """The hold test's outcome: ``phases`` [PhaseResult], ``held`` (every
    phase held), ``timings`` s (``open_s``, ``simulate_s``, ``total_s``,
    ``simulated_s`` and ``realtime_factor`` = simulated / wall), the
    ``trajectory`` (None when not recorded), ``open_rad`` the largest
    finger DOF change of the opening (rig units, radians for hinges) and
    ``retreat_m`` the wrist's retreat before closing, ``stopped`` when the stop flag ended it early."""
    phases: list
    held: bool
    timings: dict
    trajectory: SimTrajectory = None
    open_rad: float = 0.0
    retreat_m: float = 0.0
    stopped: bool = False

    def verdict(self, name):
        """The verdict of the phase ``name``."""
        for p in self.phases:
            if p.name == name:
                return p.verdict
        raise ContactEditError(f"The hold test has no phase {name!r}")

    def to_dict(self):
        """The JSON report: {"phases": [...], "held": bool, "timings": {...}}."""
        return {"phases": [p.to_dict() for p in self.phases], "held": bool(self.held),
                "timings": {k: float(v) for k, v in self.timings.items()},
                "open_rad": float(self.open_rad), "retreat_m": float(self.retreat_m),
                "stopped": bool(self.stopped)}


def relative_pose(hand_pos, hand_mat, obj_pos, obj_mat):
    """(p (3,), R (3, 3)): the object's pose in the hand frame."""
    Rh = np.asarray(hand_mat).reshape(3, 3)
    Ro = np.asarray(obj_mat).reshape(3, 3)
    return Rh.T @ (np.asarray(obj_pos) - np.asarray(hand_pos)), Rh.T @ Ro


def drift(ref, now):
    """(displacement m, rotation deg) between two relative poses (p, R)."""
    d = float(np.linalg.norm(now[0] - ref[0]))
    c = (np.trace(ref[1].T @ now[1]) - 1.0) / 2.0
    return d, float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def verdict(displacement, rotation, contacts, settings):
    """'held' / 'slipped' / 'dropped' per the issue's definition."""
    if contacts == 0:
        return "dropped"
    if displacement < settings.held_m and rotation < settings.held_deg:
        return "held"
    return "slipped"
