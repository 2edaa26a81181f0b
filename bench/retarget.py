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
  the ratio to beat;
* end to end (``--sequence 700``): the generated reach-grasp-lift-release
  source motion, 700 frames, through ``pipeline.run`` with 2 processes.

Targets (issue 12): <= 20 ms per pass-2 frame per core (timed with one
BLAS thread: OPENBLAS_NUM_THREADS=1 unless set).  Prints a table;
``--write FILE`` puts it into docs/benchmarks.md.
"""
import argparse
import json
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


def end_to_end(n_frames=700, n_control=80, workers=2):
    """The generated reach-grasp-lift-release (assets/retarget_scene.py, 120
    fps) retargeted onto the same hand with the pipeline on arrays
    (``pipeline.run``: contacts, transfer, pass 1, pass 2 in ``workers``
    processes, refinement, fit; no bake): tip/knuckle markers and one chart
    per finger and the palm drawn from the bones.  Returns a dict of timings
    and quality numbers."""
    import tempfile
    import bpy
    import contact_edit_ext
    if not hasattr(bpy.types.Scene, "contact_edit_retarget"):
        sys.modules.pop("contact_edit_ext.operators", None)     # the real operators package this time
        contact_edit_ext.register()
    from assets import retarget_scene
    from contact_edit_ext.operators import bridge
    from contact_edit_ext.operators.retarget import annotations as ann
    from contact_edit_ext.operators.retarget.annotate_ops import pair_by_name
    from contact_edit_ext.operators.retarget.sequence import read_sequence
    from contact_edit_ext.solvers.retarget import pipeline, refine
    t0 = time.perf_counter()
    sc = retarget_scene.build(pathlib.Path(tempfile.mkdtemp()), n_frames=n_frames, n_control=n_control,
                              targets=False, save=False)
    ob = bpy.data.objects
    hand, arm, src = ob[sc.objects["same_hand"]], ob[sc.objects["same_rig"]], ob[sc.objects["source"]]
    fingers = ann.annotate_from_bones(hand, arm)
    ann.copy_by_topology(hand, src, groups=[f"{k} {f}" for f in fingers for k in ("tip", "knuckle")])
    s = bpy.context.scene.contact_edit_retarget
    s.source, s.object, s.table, s.target_rig, s.target_hand = src, ob[sc.objects["object"]], \
        ob[sc.objects["table"]], arm, hand
    pair_by_name(s)
    rig = bridge.rig_from_blender(arm, hand)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    seq = read_sequence(bpy.context, src, s.object, s.table)
    atlas = ann.atlas_from_settings(bpy.context, s)
    markers = ann.markers_from_settings(s)
    t_read = time.perf_counter() - t0
    res = pipeline.run(seq, rig, atlas, markers, pipeline.RetargetOptions(workers=workers, n_control=n_control))
    fitted = res.spline.evaluate(np.arange(seq.n_frames))
    rot = np.array([k == "rot" for k in res.kinds])
    contact = res.contacts.per_frame > 0
    err = np.abs(fitted - sc.motion.theta)[contact][:, rot]
    return {"frames": seq.n_frames, "dofs": rig.n_dofs, "build_s": t_build, "read_s": t_read,
            "timings": res.timings, "refine": res.stats["refine"],
            "fitted_max_err": float(err.max()), "fitted_median_err": float(np.median(err)),
            "violations": int((refine.acceleration(fitted, seq.fps, res.kinds) > 500.0).sum()),
            "pairs_per_frame": float(res.contacts.per_frame[contact].mean())}


TIPS = ["tip thumb", "tip index", "tip middle", "tip ring"]     # thumb first (DexPilot)
PALM = "knuckle middle"


def targets_comparison(images=None, n_frames=48, n_control=18, fps=30.0, every=4, rounds=3,
                       scales=("explicit", "auto")):
    """Ours vs fingertip IK vs DexPilot vs the authors' setup on the two
    different targets (the test data of tests/bpy_module/test_retarget_targets.py):
    ``retarget_run`` EXEC, then the baselines from our fitted root with our
    refinement and fit, the authors' per-frame solve (LD_MMA) from our
    pass-1 root, each measured on our transferred contacts; ours as the plain
    fit (``correct_iterations=0``) and as ``retarget_run`` bakes it by default
    (``refine.correct`` on that fit); once per chart
    chart-scale mode in ``scales`` (the panel's Chart Scales: 'explicit' =
    lambda = 1, 'auto' = ``annotate.auto_scales``).  Writes
    ``retarget_<target>[_auto].png`` plots into ``images`` when given.
    Returns {"<target>, <mode>": {method: summary}}."""
    import tempfile
    import bpy
    import contact_edit_ext
    if not hasattr(bpy.types.Scene, "contact_edit_retarget"):
        sys.modules.pop("contact_edit_ext.operators", None)
        contact_edit_ext.register()
    from assets import retarget_scene
    from contact_edit_ext.operators.retarget import annotations as ann, state
    from contact_edit_ext.operators.retarget.annotate_ops import pair_by_name
    from contact_edit_ext.solvers.retarget import baselines, metrics, passes, pipeline, refine
    sc = retarget_scene.build(pathlib.Path(tempfile.mkdtemp()), n_frames=n_frames, n_control=n_control, fps=fps,
                              save=False)
    ob = bpy.data.objects
    hand, arm, src = ob[sc.objects["same_hand"]], ob[sc.objects["same_rig"]], ob[sc.objects["source"]]
    fingers = ann.annotate_from_bones(hand, arm)
    ann.copy_by_topology(hand, src, groups=[f"{k} {f}" for f in fingers for k in ("tip", "knuckle")])
    out = {}
    for role in ("variant", "robot"):
        ann.annotate_from_bones(ob[sc.objects[f"{role}_hand"]], ob[sc.objects[f"{role}_rig"]])
    for mode, role in ((m, r) for m in scales for r in ("variant", "robot")):
        key = f"{role}, {'auto scales' if mode == 'auto' else 'λ = 1'}"
        rig_ob, skin_ob = ob[sc.objects[f"{role}_rig"]], ob[sc.objects[f"{role}_hand"]]
        s = bpy.context.scene.contact_edit_retarget
        s.source, s.object, s.table, s.target_rig, s.target_hand = src, ob[sc.objects["object"]], \
            ob[sc.objects["table"]], rig_ob, skin_ob
        s.chart_scales = mode.upper()                     # the panel's Chart Scales
        pair_by_name(s)
        rep_path = pathlib.Path(tempfile.mkdtemp()) / "run.json"
        t0 = time.perf_counter()
        bpy.ops.contact_edit.retarget_run(n_control=n_control, measure_every=every, rounds=rounds,
                                          correct_iterations=0, chart_scales=mode.upper(), report_path=str(rep_path))
        t_run = time.perf_counter() - t0
        sess = state.session(bpy.context)
        prob, res, rig, seq = sess.problem, sess.result, sess.rig, sess.seq
        kinds = res.kinds
        F = len(res.frames)
        ours = res.spline.evaluate(np.arange(F))
        lo, hi = pipeline.fit_bounds(rig)
        names = list(sess.markers.names)
        tips = [names.index(n) for n in TIPS]
        # "ours" is the plain fit (Curve Correction 0); the curve retarget_run and pipeline.run bake by default:
        # the fit's control points solved for Eq. 6.3 over all frames (refine.correct)
        corrected = refine.correct(prob, res.spline, lo, hi, threshold=500.0).evaluate(np.arange(F))
        curves = {"ours": ours, "ours, corrected curve": corrected}
        for name, B in (("fingertip IK", baselines.fingertip_from_markers(prob, tips)),
                        ("DexPilot", baselines.dexpilot_from_markers(prob, tips, names.index(PALM)))):
            curves[name] = baselines.smoothed(B, ours, n_control, lo, hi, rounds=rounds)[0]
        t0 = time.perf_counter()
        auth = passes.run_frames(prob, np.arange(F), res.theta_root, res.theta_root, method="authors")
        t_auth = (time.perf_counter() - t0) / F
        curves["authors' setup (per frame, unsmoothed)"] = auth.thetas
        out[key] = {}
        per = {}
        for name, th in curves.items():
            viol = (refine.acceleration(th, prob.fps, kinds) > 500.0).sum(axis=1)
            m = metrics.retarget_metrics(rig, th, prob, seq, violations=viol, every=every, self_intersection=False)
            out[key][name] = m.summary
            per[name] = m.per_frame
        rep = json.loads(rep_path.read_text())
        out[key]["_run_s"], out[key]["_authors_ms"] = t_run, t_auth * 1e3
        out[key]["_pass2_ms"] = rep["solve"]["pass2_per_frame_ms"]
        out[key]["_scales"] = {k: (round(v["radial_scale"], 3), round(v["axis_scale"], 3))
                               for k, v in rep["transfer"]["per_chart"].items()}
        if images:
            _plot(pathlib.Path(images) / f"retarget_{role}{'_auto' if mode == 'auto' else ''}.png", key, per, every)
    return out


def _plot(path, role, per, every):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.4))
    for name, p in per.items():
        f = np.arange(len(p["contact_mean"]))
        ax[0].plot(f, p["contact_mean"] * 1e3, label=name)
        m = np.isfinite(p["object_percent"])
        ax[1].plot(f[m], p["object_percent"][m], marker="o", ms=3, label=name)
    ax[0].set(xlabel="frame", ylabel="contact distance, mean (mm)", title=f"{role}: contact distance")
    ax[1].set(xlabel=f"frame (every {every}th measured)", ylabel="% of hand volume",
              title=f"{role}: hand-object intersection")
    ax[0].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def comparison_table(out):
    rows = ["| target | method | contact distance mean (mm) | normal alignment | hand-object % (mean / max) | "
            "table % max | acc. violations | marker error mean (mm) |", "|---|---|---|---|---|---|---|---|"]
    for role, methods in out.items():
        for name, s in methods.items():
            if name.startswith("_"):
                continue
            rows.append(f"| {role} | {name} | {s['contact']['mean'] * 1e3:.2f} | {s['contact']['normal_alignment']:.2f} "
                        f"| {s['object']['mean_percent']:.2f} / {s['object']['max_percent']:.2f} | "
                        f"{s['table']['max_percent']:.2f} | {int(s['violations']['sum'])} | "
                        f"{s['marker']['mean'] * 1e3:.1f} |")
    return "\n".join(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--contacts", type=int, default=500)
    ap.add_argument("--authors-frames", type=int, default=3)
    ap.add_argument("--write", help="write the Markdown table to this file")
    ap.add_argument("--sequence", type=int, default=700, help="frames of the end-to-end run (0: skip)")
    ap.add_argument("--targets", help="run the variant/robot comparison and write its table and plots "
                    "(retarget_*.png) into this directory")
    args = ap.parse_args(argv)
    if args.targets:
        setup()
        out = targets_comparison(args.targets)
        print(comparison_table(out))
        print(json.dumps({r: {k: v for k, v in m.items() if k.startswith("_")} for r, m in out.items()}))
        return 0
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
    if args.sequence:
        e = end_to_end(args.sequence, n_control=max(18, min(80, args.sequence // 8)))
        T = e["timings"]
        steps = ", ".join(f"{k[:-2]} {v:.1f} s" for k, v in T.items() if k != "total_s")
        lines += ["", f"End to end, {e['frames']} frames at 120 fps of the generated reach-grasp-lift-release "
                  f"(assets/retarget_scene.py) onto the same hand ({e['dofs']} DOF; tip and knuckle markers, "
                  f"a chart per finger and the palm; {e['pairs_per_frame']:.0f} transferred pairs per contact "
                  f"frame), `pipeline.run` with 2 processes, no bake: **{T['total_s']:.1f} s** "
                  f"(target <= 60 s; {steps}; reading the {e['frames']} evaluated frames and the atlas "
                  f"{e['read_s']:.1f} s more).  Refinement: {e['refine']['rounds']} rounds, "
                  f"{e['refine']['invalid_samples']} samples left out; fitted curves vs the generating angles on "
                  f"contact frames: median {e['fitted_median_err']:.3f}, max {e['fitted_max_err']:.3f} rad; "
                  f"acceleration violations left on the fitted curves: {e['violations']}."]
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
