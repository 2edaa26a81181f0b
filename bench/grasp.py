# SPDX-License-Identifier: GPL-3.0-or-later
"""Grasp-solver benchmark: the default hand (26 DOF) on the mug, ~2000 pairs.

Three problems, each solved by every method:
* ``rest``  — the full solve from the rest pose (after the wrist-only stage
  the main job runs first, which is timed separately);
* ``drag``  — a re-solve from the solution after the index-tip patch was
  dragged 5 mm over the mug (prior = last solution, thesis 5.3.4);
* the thesis authors' setup: LD_MMA with forward differences, maxeval 100;
  and MMA + forward differences run until it reaches SLSQP's objective
  (or a time cap) for the speed-up ratio.

Prints a table of time, evaluations, final objective and the relative gap to
the best objective found; ``--write FILE`` puts it into docs/benchmarks.md.
Targets (issue 5): default solve <= 0.15 s, drag re-solve <= 50 ms, gap <=
1e-6, >= 50x faster than MMA + finite differences to the same objective.
"""
import argparse
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "bench"))

METHODS = [("LD_SLSQP", "analytic"), ("LM", "analytic"), ("LD_LBFGS", "analytic"),
           ("LD_MMA", "analytic"), ("LN_BOBYQA", "-"), ("LD_MMA", "forward")]


def setup(density):
    from extpath import load_extension
    load_extension()
    import bpy
    from contact_edit_ext.operators import bridge
    from assets.contacts import default_mug_pairs
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "assets" / "default_scene.blend"))
    arm, hand_obj, mug_obj = (bpy.data.objects[n] for n in ("CE_HandRig", "CE_Hand", "CE_Mug"))
    rig = bridge.rig_from_blender(arm, hand_obj)
    hand, mug = bridge.surface_mesh(hand_obj), bridge.surface_mesh(mug_obj)
    pairs = default_mug_pairs(hand, mug, mug_obj.location, density=density)
    return rig, hand, mug, pairs


def run(rig, pairs, mug, theta0, prior, method, gradient, max_iter, locked=None, **kw):
    from contact_edit_ext.contact_edit.pairing import gather
    from contact_edit_ext.solvers import grasp
    hf, hb, q, m, w = gather(pairs, mug)
    wp = grasp.default_prior_weights(rig)
    gradient = "analytic" if gradient == "-" else gradient        # derivative-free methods ignore it
    return grasp.solve(rig, hf, hb, q, m, theta0=theta0, prior=prior, locked=locked,
                       weights={"distance": w, "normal": w, "prior": wp}, method=method,
                       gradient=gradient, max_iter=max_iter, **kw)


def drag_step(pairs, mug, name="index tip", step=0.001):
    """The pairs with the named object patch moved ``step`` along its a_1 direction."""
    from contact_edit_ext.contact_edit.geodesics import trace
    out = []
    for p in pairs:
        if p.name == name:
            q = p.obj.copy()
            ax = q.axis
            res = trace(mug, [ax.start_face], ax.start_bary[None], ax.start_dir[None], [step])
            q.translate(res.faces[0], res.bary[0])
            p = type(p)(p.name, p.hand, q, p.pairing, p.weight)
        out.append(p)
    return out


def live_rows(rig, pairs, mug, ref, events=12):
    """Live solve: a 1 mm drag step per event of the index-tip object patch;
    per subset size the per-event re-solve time and the contact distance of
    the full pair set after the last event, against a full SLSQP solve of
    the same final contacts."""
    from contact_edit_ext.contact_edit.pairing import gather
    from contact_edit_ext.solvers import grasp
    from contact_edit_ext.solvers.live import LiveSolver
    states = [pairs]
    for _ in range(events):
        states.append(drag_step(states[-1], mug))
    arrays = [gather(prs, mug) for prs in states[1:]]
    groups = np.concatenate([np.full(len(p.pairing[0]), i) for i, p in enumerate(pairs)])
    hf, hb, q, m, w = arrays[-1]
    wp = grasp.default_prior_weights(rig)
    full = grasp.solve(rig, hf, hb, q, m, theta0=ref.theta, prior=ref.theta,
                       weights={"distance": w, "normal": w, "prior": wp}, method="LD_SLSQP", max_iter=3000)
    d_full = np.linalg.norm(rig.points(full.theta, hf, hb)[0] - q, axis=1).mean()
    rows = []
    for max_pairs, its in ((None, 3), (800, 3), (400, 3), (400, 2), (200, 3)):
        live = LiveSolver(rig, ref.theta, iterations=its, max_pairs=max_pairs)
        times = []
        for a in arrays:
            t = time.perf_counter()
            live.step(a[0], a[1], a[2], a[3], weights=a[4], groups=groups)
            times.append(time.perf_counter() - t)
        d = np.linalg.norm(rig.points(live.theta, hf, hb)[0] - q, axis=1).mean()
        rows.append(f"| {'all' if max_pairs is None else max_pairs} | {its} | {np.median(times) * 1e3:.1f} | "
                    f"{np.percentile(times, 95) * 1e3:.1f} | {d * 1e3:.3f} | {(d - d_full) * 1e3:+.3f} |")
    head = [f"Live solve ({events} events of a 1 mm drag of the index-tip patch over the mug; budget 20 ms per "
            f"re-solve; full SLSQP solve of the last contacts: mean contact distance {d_full * 1e3:.3f} mm, "
            f"{full.time * 1e3:.0f} ms).", "",
            "| pairs solved | LM iterations / event | median (ms) | 95th pct (ms) | mean contact distance, all "
            "pairs (mm) | vs full solve (mm) |", "|---|---|---|---|---|---|"]
    return "\n".join(head + rows)


def median_time(fn, repeats):
    best = None
    times = []
    for _ in range(repeats):
        r = fn()
        times.append(r.time)
        best = r
    return best, float(np.median(times))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--density", type=float, default=1.25, help="patch point density (1.25 -> ~2000 pairs)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--mma-cap", type=float, default=60.0, help="time cap (s) for MMA + differences")
    ap.add_argument("--write", help="write the Markdown table to this file")
    args = ap.parse_args(argv)
    rig, hand, mug, pairs = setup(args.density)
    n_pairs = sum(len(p.pairing[0]) for p in pairs)
    root = rig.dof_index(["wrist"])
    fingers = np.setdiff1d(np.arange(rig.n_dofs), root)
    rest = rig.rest_theta
    stage1, t_stage1 = median_time(lambda: run(rig, pairs, mug, rest, rest, "LD_SLSQP", "analytic", 500,
                                               locked=fingers), args.repeats)
    start = stage1.theta
    # the drag: move the index tip's object patch 5 mm along its own axis direction
    ref = run(rig, pairs, mug, start, rest, "LD_SLSQP", "analytic", 2000)
    dragged = drag_step(pairs, mug, step=0.005)
    problems = {"rest": (pairs, start, rest), "drag": (dragged, ref.theta, ref.theta)}
    rows, results = [], {}
    for pname, (prs, th0, prior) in problems.items():
        for method, grad in METHODS:
            cap = 100 if grad == "forward" else (200 if method == "LM" else 3000)
            reps = 1 if (grad == "forward" or method in ("LN_BOBYQA", "LD_MMA")) else args.repeats
            r, t = median_time(lambda: run(rig, prs, mug, th0, prior, method, grad, cap), reps)
            results[(pname, method, grad)] = (r, t)
    for pname in problems:
        best = min(r.objective["total"] for (p, _, _), (r, _) in results.items() if p == pname)
        for method, grad in METHODS:
            r, t = results[(pname, method, grad)]
            gap = (r.objective["total"] - best) / best
            label = method + (" + forward diff., maxeval 100" if grad == "forward" else "")
            rows.append(f"| {pname} | {label} | {t * 1e3:.1f} | {r.evaluations} | "
                        f"{r.objective['total']:.6g} | {gap:.1e} | {r.contact_distance['mean'] * 1e3:.2f} |")
    # MMA + differences to SLSQP's objective
    slsqp, t_slsqp = results[("rest", "LD_SLSQP", "analytic")]
    target = slsqp.objective["total"] * (1 + 1e-6)
    t0 = time.perf_counter()
    hit = {}

    def cb(theta, f, n):
        if f <= target and "t" not in hit:
            hit["t"], hit["n"] = time.perf_counter() - t0, n
            return True
        return time.perf_counter() - t0 > args.mma_cap
    mma = run(rig, pairs, mug, start, rest, "LD_MMA", "forward", 10 ** 7, callback=cb, ftol_rel=0, xtol_rel=0)
    if "t" in hit:
        speed = f"MMA + forward differences reached SLSQP's objective (+1e-6) in {hit['t']:.2f} s / " \
                f"{hit['n']} evaluations: SLSQP is {hit['t'] / t_slsqp:.0f}x faster"
    else:
        speed = (f"MMA + forward differences did not reach SLSQP's objective (+1e-6) in {args.mma_cap:.0f} s "
                 f"({mma.evaluations} evaluations, objective {mma.objective['total']:.6g}): SLSQP is more "
                 f"than {args.mma_cap / t_slsqp:.0f}x faster")
    head = ["| problem | method | time (ms) | evaluations | objective | rel. gap to best | mean contact distance (mm) |",
            "|---|---|---|---|---|---|---|"]
    table = "\n".join(head + rows)
    lines = [f"Default hand: {rig.n_dofs} DOF, {hand.n_faces} faces; {len(pairs)} patches, {n_pairs} pairs on the mug "
             f"({mug.n_faces} faces). Wrist-only first stage (from rest, fingers locked): "
             f"{t_stage1 * 1e3:.1f} ms, {stage1.evaluations} evaluations.",
             "Targets: rest solve <= 150 ms, drag re-solve <= 50 ms, relative gap <= 1e-6, >= 50x faster "
             "than MMA + forward differences to the same objective. Median of "
             f"{args.repeats} runs for the fast methods.", "", table, "", speed + "."]
    text = "\n".join(lines) + "\n\n" + live_rows(rig, pairs, mug, ref)
    print(text)
    if args.write:
        from _report import write_block
        from core import machine
        write_block(args.write, "bench/grasp.py", f"## Grasp solver (`make bench`, bench/grasp.py)\n\n"
                    f"Machine: {machine()}.\n\n{text}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
