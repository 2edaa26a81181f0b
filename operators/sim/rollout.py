# SPDX-License-Identifier: GPL-3.0-or-later
"""Plain simulation runs of a built ``solvers.sim.SimScene`` (no bpy): the
hand's actuators hold the pose it was built at while the object is free
under gravity.  Used by Simulate bakes and by live mode; the hold test
itself is ``solvers.sim.hold``.

Times in seconds of simulated time; states recorded at ``fps`` per second
(plus t = 0), the same fields as ``solvers.sim.hold.SimTrajectory``."""
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ...contact_edit.errors import ContactEditError


@dataclass
class Recording:
    """A recorded run: ``times`` (T,) s, ``theta`` (T, D) rig units,
    ``base`` (T, 6) floating-base qpos (slides m, hinges rad),
    ``object_poses`` name -> (T, 7) position m + quaternion wxyz, ``qpos``
    (T, nq) the full MuJoCo state."""
    times: np.ndarray
    theta: np.ndarray
    base: np.ndarray
    object_poses: dict = field(default_factory=dict)
    qpos: np.ndarray = None


def record(sim, data):
    """One sample of ``data``: (theta (D,), base (6,), {name: (7,)}, qpos)."""
    poses = {n: data.qpos[a:a + 7].copy() for n, a in sim.object_qpos.items()}
    return sim.theta_of(data).copy(), data.qpos[sim.base_qpos].copy(), poses, data.qpos.copy()


def frame_steps(sim, fps, frames):
    """Cumulative simulation steps (frames + 1,) at which frames 0..frames
    are recorded: frame k at step round(k / (fps x timestep)), so frame
    times stay within half a step of k / fps at any frame rate."""
    if not fps > 0:
        raise ContactEditError(f"The frame rate must be > 0, got {fps!r}")
    return np.round(np.arange(frames + 1) / (fps * sim.model.opt.timestep)).astype(np.int64)


def simulate(sim, duration, fps, progress=None, stop=None):
    """Run ``duration`` s from the scene's current data (``sim.data``,
    advanced in place), recording at the frame times k / fps (to half a
    step).  ``progress(t)`` is called per frame, ``stop()`` -> True ends
    early.  Returns a :class:`Recording` and the wall time (s)."""
    if not duration > 0:
        raise ContactEditError(f"The simulated duration must be > 0 s, got {duration!r}")
    at = frame_steps(sim, fps, int(np.floor(duration * fps + 1e-6)))
    m, d = sim.model, sim.data
    samples = [record(sim, d)]
    times = [d.time]
    t0 = time.perf_counter()
    for n in np.diff(at):
        if stop is not None and stop():
            break
        if n > 0:
            mujoco.mj_step(m, d, nstep=int(n))
        samples.append(record(sim, d))
        times.append(d.time)
        if progress is not None:
            progress(d.time)
    wall = time.perf_counter() - t0
    if not np.isfinite(d.qpos).all():
        raise ContactEditError("The simulation became unstable (non-finite state): try a smaller timestep")
    rec = Recording(times=np.array(times), theta=np.array([s[0] for s in samples]),
                    base=np.array([s[1] for s in samples]),
                    object_poses={k: np.array([s[2][k] for s in samples]) for k in sim.object_qpos},
                    qpos=np.array([s[3] for s in samples]))
    return rec, wall


@dataclass
class Pin:
    """The start of a grasp, as the hold test closes it: the object held in
    place (qpos address ``qadr``, dof address ``vadr``, ``pose`` (7,)) for
    ``until`` s while the actuator targets ramp from ``ctrl0`` (the opened
    hand) to ``ctrl1`` (the solved pose + squeeze) over ``ramp`` s."""
    qadr: int
    vadr: int
    pose: np.ndarray
    until: float
    ctrl0: np.ndarray
    ctrl1: np.ndarray
    ramp: float


def grasp_start(sim, theta, object_name, hold):
    """Put ``sim.data`` at the hold test's opened hand (no hull inside the
    object) and return the :class:`Pin` that closes it onto the held object
    (``hold``: ``solvers.sim.hold.HoldSettings``: close_s, close_ramp,
    squeeze_m)."""
    from ...solvers.sim.hold import open_pose, squeeze_targets
    m, d = sim.model, sim.data
    body, qadr = sim.object_body[object_name], sim.object_qpos[object_name]
    mujoco.mj_resetData(m, d)
    d.qpos[:] = sim.qpos(theta)
    mujoco.mj_fwdPosition(m, d)
    target = squeeze_targets(sim, d, np.asarray(theta, float), body, hold)
    th_open, base_open, _, _ = open_pose(sim, d, np.asarray(theta, float), body, hold)
    mujoco.mj_resetData(m, d)
    d.qpos[:] = sim.qpos(th_open, base_open)
    d.ctrl[:] = sim.ctrl(th_open, base_open)
    mujoco.mj_forward(m, d)
    return Pin(qadr=qadr, vadr=int(m.jnt_dofadr[m.body_jntadr[body]]), pose=d.qpos[qadr:qadr + 7].copy(),
               until=float(hold.close_s), ctrl0=d.ctrl.copy(), ctrl1=sim.ctrl(target, base_open),
               ramp=max(float(hold.close_ramp * hold.close_s), m.opt.timestep))


def _step(sim, n, pin, t):
    """n steps from simulated time t (s); while ``pin`` holds, one at a time
    with the object put back and the targets ramped."""
    m, d = sim.model, sim.data
    dt = m.opt.timestep
    k = 0
    if pin is not None:
        while k < n and t + k * dt < pin.until - 1e-9:
            u = min(1.0, (t + (k + 1) * dt) / pin.ramp)
            d.ctrl[:] = pin.ctrl0 + u * (pin.ctrl1 - pin.ctrl0)
            mujoco.mj_step(m, d)
            d.qpos[pin.qadr:pin.qadr + 7] = pin.pose
            d.qvel[pin.vadr:pin.vadr + 6] = 0.0
            k += 1
        if k:
            d.ctrl[:] = pin.ctrl1
            mujoco.mj_forward(m, d)
    if n > k:
        mujoco.mj_step(m, d, nstep=n - k)


class Stepper:
    """Live stepping in real time: :meth:`advance` runs the simulation up to
    the wall-clock time since :meth:`start` (at most ``max_lag`` s behind:
    a slow viewport makes the simulation slower than real time, never a
    burst).  ``sim_time`` s simulated, ``steps`` taken, ``wall`` s spent in
    mj_step.  With a :class:`Pin` the run starts by closing the hand on
    the held object (see :func:`grasp_start`)."""

    def __init__(self, sim, max_lag=0.1, clock=time.perf_counter, pin=None):
        self.sim, self.max_lag, self.clock, self.pin = sim, max_lag, clock, pin
        self.sim_time, self.steps, self.wall, self.ticks = 0.0, 0, 0.0, 0
        self._t0 = None

    def start(self):
        self._t0 = self.clock()
        return self

    def advance(self, until=None):
        """Step to ``until`` s of simulated time since the stepper was made
        (default: the wall clock since :meth:`start`, at most ``max_lag``
        ahead of the simulation); returns the steps taken."""
        dt = self.sim.model.opt.timestep
        if until is None:
            goal = min(self.clock() - self._t0, self.sim_time + self.max_lag)
            n = int(np.floor((goal - self.sim_time) / dt + 1e-4))     # dt is float32 in the model
        else:
            n = int(np.round((until - self.sim_time) / dt))
        if n > 0:
            t = time.perf_counter()
            _step(self.sim, n, self.pin, self.sim_time)
            self.wall += time.perf_counter() - t
            self.steps += n
            self.sim_time = self.steps * dt
        self.ticks += 1
        if not np.isfinite(self.sim.data.qpos).all():
            raise ContactEditError("The simulation became unstable (non-finite state): try a smaller timestep")
        return n
