# SPDX-License-Identifier: GPL-3.0-or-later
"""Closed loops (four-bar linkages) of a robot hand: each free loop joint
fitted as a polynomial of the loop's driver from MuJoCo's own solution of
the loop (:func:`loop_relations`).  Bone channels (qpos - qpos0), radians
or metres."""
from dataclasses import dataclass

import numpy as np

from .layout import _hand_size, joint_bounds
from .model import compile_robot


@dataclass(frozen=True)
class LoopFit:
    """A joint of a closed loop (connect/weld coupling) expressed through
    the loop's driver: theta_joint = sum polycoef[i] theta_driver^i (bone
    channels, qpos - qpos0), fitted to MuJoCo's own solution of the loop in
    free motion (no gravity, no contacts, springs acting) over the driver's
    range; ``max_error`` (rad or m) is the largest fit residual."""
    loop: str
    joint: str
    driver: str
    polycoef: tuple
    max_error: float


def _actuated(m):
    """Indices of joints an actuator moves (directly or through a fixed tendon)."""
    import mujoco
    out = set()
    for a in range(m.nu):
        t, i = int(m.actuator_trntype[a]), int(m.actuator_trnid[a, 0])
        if t == int(mujoco.mjtTrn.mjTRN_JOINT):
            out.add(i)
        elif t == int(mujoco.mjtTrn.mjTRN_TENDON):
            w0, nw = int(m.tendon_adr[i]), int(m.tendon_num[i])
            out.update(int(m.wrap_objid[w]) for w in range(w0, w0 + nw)
                       if int(m.wrap_type[w]) == int(mujoco.mjtWrap.mjWRAP_JOINT))
    return out


def loop_relations(model, samples=11, degree=4, max_steps=3000):
    """:class:`LoopFit` for every free joint of every closed loop: the
    loop's driver is its actuated joint (else its first joint), followed
    through joint couplings to the free joint that drives it; the other
    loop joints not already joint-coupled are fitted."""
    import mujoco
    loops = [c for c in model.couplings if c.kind in ("connect", "weld") and c.joints]
    if not loops:
        return []
    names = {j.name: j for j in model.joints}
    coupled = {c.driven: c.driver for c in model.couplings if c.kind == "joint" and c.driver in names}

    def root(j):
        seen = set()
        while j in coupled and j not in seen:
            seen.add(j)
            j = coupled[j]
        return j

    m0 = model.mjmodel
    act = {m0.joint(i).name for i in _actuated(m0)}
    plan = []                                        # (loop, driver root, passive joints)
    for c in loops:
        drv = next((j for j in c.joints if j in act), c.joints[-1])
        r = root(drv)
        passive = [j for j in c.joints if j not in coupled and j != r]
        plan.append((c.name, r, passive))
    spec, _ = compile_robot(model.path)
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | \
        int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    roots = sorted({r for _, r, _ in plan})
    for r in roots:
        e = spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1=r, data=[0.0] * 12)
        e.name = f"_ce_pin_{r}"
    m = spec.compile()
    d = mujoco.MjData(m)
    pins = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"_ce_pin_{r}") for r in roots]
    size = _hand_size(model)
    ranges = [np.linspace(*joint_bounds(model, [j.name for j in model.joints].index(r), size), samples)
              for r in roots]
    rows = []
    for k in range(samples):                          # continuation: each sample starts from the last
        for e, rng in zip(pins, ranges):
            m.eq_data[e, 0] = rng[k]
        for step in range(max_steps):
            mujoco.mj_step(m, d)
            if step > 20 and np.abs(d.qvel).max() < 1e-7:
                break
        rows.append(np.array(d.qpos))
    Q = np.array(rows)
    out = []
    for loop, r, passive in plan:
        x = Q[:, names[r].qposadr] - names[r].qpos0
        for j in passive:
            y = Q[:, names[j].qposadr] - names[j].qpos0
            coef = np.polynomial.polynomial.polyfit(x, y, degree)
            err = float(np.abs(np.polynomial.polynomial.polyval(x, coef) - y).max())
            out.append(LoopFit(loop, j, r, tuple(float(c) for c in coef), err))
    return out
