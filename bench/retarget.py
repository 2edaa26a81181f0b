# SPDX-License-Identifier: GPL-3.0-or-later
"""Retargeting pose benchmark: the per-frame solve of thesis Eq. 6.3 on the
default hand (26 DOF) with ~500 contacts, markers and a table.

A motion of known poses (the fingers close and open while the wrist moves)
gives per frame the contacts (object points = the posed pad points, object
normals = -hand normals), 16 virtual markers and a table just under the
hand; it is retargeted onto the same hand:

* pass 1 (root only, frames in order) and pass 2 (full pose from the
  pass-1 root) per-frame times on one core, the recovery error;
* pass 2 with 2 worker processes: the speed-up (spawn start-up included);
* the thesis authors' setup (NLopt LD_MMA, forward differences step 1e-3,
  100 evaluations, no bounds, unsquared distances) on the first frames, as
  the ratio to beat.

Targets (issue 12): <= 20 ms per pass-2 frame per core (timed with one
BLAS thread: OPENBLAS_NUM_THREADS=1 unless set).  Prints a table;
``--write FILE`` puts it into docs/benchmarks.md.
"""
import argparse
import os
import pathlib
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")     # per-core timing (small matrices: threads only cost)
import numpy as np  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "bench"))


def setup():
    import types
    from extpath import load_extension
    load_extension()
    import bpy
    # only the Blender <-> numpy bridge is needed: skip the operators package's registration imports
    if "contact_edit_ext.operators" not in sys.modules:
        ops = types.ModuleType("contact_edit_ext.operators")
        ops.__path__ = [str(ROOT / "operators")]
        sys.modules["contact_edit_ext.operators"] = ops
    from contact_edit_ext.operators import bridge
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "assets" / "default_scene.blend"))
    arm, hand_obj = bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"]
    return bridge.rig_from_blender(arm, hand_obj)


def motion(rig, F, seed=0):
    """(F, D) known poses: the root drifts and turns, the fingers close and
    open between 15 % and 60 % of their flexion range."""
    rng = np.random.default_rng(seed)
    from contact_edit_ext.solvers.retarget.problem import default_root_dofs
    root = default_root_dofs(rig)
    t = np.linspace(0.0, 1.0, F)
    close = 0.5 - 0.5 * np.cos(2 * np.pi * t)
    th = np.tile(rig.rest_theta, (F, 1))
    for k in root:
        d = rig.dofs[k]
        amp = 0.03 if d.kind == "loc" else 0.25
        th[:, k] += amp * np.sin(2 * np.pi * t * rng.uniform(0.5, 1.0) + rng.uniform(0, np.pi))
    for k, d in enumerate(rig.dofs):
        if k in root:
            continue
        lo, hi = rig.lower[k], rig.upper[k]
        if d.axis == 0:
            th[:, k] = lo + (hi - lo) * (0.15 + rng.uniform(0.25, 0.45) * close)
        else:
            th[:, k] = np.clip(rig.rest_theta[k] + rng.uniform(-0.15, 0.15) * (hi - lo) * close, lo, hi)
    return th


def pads(rig, n, seed=0):
    """n surface points on the palm side of the finger bones (faces whose
    dominant bone is a finger bone and whose normal faces its Z axis)."""
    rng = np.random.default_rng(seed)
    X, Fc = rig.X, rig.faces
    fn = np.cross(X[Fc[:, 1]] - X[Fc[:, 0]], X[Fc[:, 2]] - X[Fc[:, 0]])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    dom = rig.dominant_bone()[Fc[:, 0]]
    z = (rig.arm_world[:3, :3] @ rig.rest[:, :3, 2].T).T
    ok = (np.asarray(rig.parent)[dom] >= 0) & ((fn * z[dom]).sum(axis=1) > 0.5)
    faces = rng.choice(np.flatnonzero(ok), n, replace=False)
    return faces, rng.dirichlet([2, 2, 2], n), dom[faces]


def build_problem(rig, F, n_contacts, seed=0):
    from contact_edit_ext.solvers.retarget.problem import Box, FrameContacts, RetargetProblem
    th = motion(rig, F, seed)
    pf, pb, groups = pads(rig, n_contacts, seed)
    rng = np.random.default_rng(seed + 1)
    mv = rng.choice(len(rig.X), 16, replace=False)
    mf = np.array([np.argwhere(rig.faces == v)[0, 0] for v in mv])
    mb = (rig.faces[mf] == mv[:, None]).astype(float)
    contacts, mx, low = [], [], []
    for t in th:
        P, U = rig.points(t, pf, pb)
        contacts.append(FrameContacts(pf, pb, P, -U, groups=groups))
        mx.append(rig.points(t, mf, mb)[0])
        low.append(rig.skin(t)[0][:, 2].min())
    V = rig.skin(th[0])[0]
    c = V.mean(axis=0)
    top = min(low) - 0.002                                     # a table 2 mm under the lowest skin point
    M = np.eye(4)
    M[:3, 3] = (c[0], c[1], top - 0.02)
    table = Box(M, np.array([0.5, 0.5, 0.02]))
    prob = RetargetProblem(rig, 120.0, mf, mb, np.stack(mx), np.ones(16), contacts, table=table)
    return prob, th


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--contacts", type=int, default=500)
    ap.add_argument("--authors-frames", type=int, default=3)
    ap.add_argument("--write", help="write the Markdown table to this file")
    args = ap.parse_args(argv)
    rig = setup()
    from contact_edit_ext.solvers.retarget import passes, pose
    prob, truth = build_problem(rig, args.frames, args.contacts)
    F = prob.n_frames
    t0, c0 = time.perf_counter(), time.process_time()
    roots = passes.pass1_root(prob)
    t_pass1, c_pass1 = time.perf_counter() - t0, time.process_time() - c0
    r1 = passes.pass2(prob, roots, workers=1, result=True)
    r2 = passes.pass2(prob, roots, workers=2, result=True)
    same = float(np.abs(r1.thetas - r2.thetas).max())
    err = np.abs(r1.thetas - truth)
    rot = np.array([d.kind == "rot" for d in rig.dofs])
    nA = min(args.authors_frames, F)
    authors = [pose.solve_frame(prob, f, roots[f], roots[f], method="authors") for f in range(nA)]
    t_auth = np.array([a.cpu for a in authors])
    d_auth = np.array([a.contact_distance["mean"] for a in authors])
    per, wall = r1.cpu * 1e3, r1.times * 1e3
    rows = [
        f"| pass 1 (root, in order, {passes.PASS1['max_pairs']}-pair subset) | 1 | {c_pass1 / F * 1e3:.1f} (mean) | "
        f"{t_pass1 / F * 1e3:.1f} | {t_pass1:.2f} | - | - |",
        f"| pass 2 (full pose, LM, {pose.MAX_PAIRS}-pair subset) | 1 | {np.median(per):.1f} "
        f"(95th pct {np.percentile(per, 95):.1f}) | {np.median(wall):.1f} | {r1.wall:.2f} | "
        f"{np.nanmean(r1.contact_mean) * 1e3:.4f} | {np.median(r1.iterations):.0f} |",
        f"| pass 2, 2 worker processes (spawn included) | 2 | - | - | {r2.wall:.2f} | "
        f"{np.nanmean(r2.contact_mean) * 1e3:.4f} | - |",
        f"| authors' setup (LD_MMA, forward diff. 1e-3, 100 evals, no bounds), first {nA} frames | 1 | "
        f"{np.median(t_auth) * 1e3:.0f} | - | - | {d_auth.mean() * 1e3:.3f} | 100 |",
    ]
    head = ["| step | processes | CPU per frame (ms, median) | wall per frame (ms) | wall (s) | mean contact "
            "distance, all pairs (mm) | iterations / frame |", "|---|---|---|---|---|---|---|"]
    lines = [f"Default hand: {rig.n_dofs} DOF, {len(rig.X)} skin vertices; {F} frames at 120 fps of a known "
             f"motion with {args.contacts} contact pairs per frame, 16 markers and a table "
             f"({len(prob.table_vertices)} sampled vertices), retargeted onto the same hand.  Target: <= 20 ms "
             "per pass-2 frame per core (CPU time of the process, one BLAS thread; the wall time includes other "
             f"jobs on this shared machine, load average {os.getloadavg()[0]:.1f}).", "", "\n".join(head + rows), "",
             f"Pass 2 speed-up with 2 processes: {r1.wall / r2.wall:.2f}x (workers agree to {same:.1e}).  "
             f"Recovery of the generating poses: max {err[:, rot].max():.4f} rad on rotations, "
             f"{err[:, ~rot].max() * 1e3:.3f} mm on locations.  Authors' setup per frame / ours: "
             f"{np.median(t_auth) / np.median(r1.cpu):.0f}x the CPU time, "
             f"{d_auth.mean() / max(np.nanmean(r1.contact_mean[:nA]), 1e-12):.0f}x the contact distance."]
    text = "\n".join(lines)
    print(text)
    if args.write:
        from _report import write_block
        from core import machine
        write_block(args.write, "bench/retarget.py", f"## Retargeting pose (`make bench`, bench/retarget.py)\n\n"
                    f"Machine: {machine()}.\n\n{text}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
