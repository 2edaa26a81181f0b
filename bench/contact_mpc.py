# SPDX-License-Identifier: GPL-3.0-or-later
"""ContactMPC benchmark and study (thesis ch. 7, issue 16) on the doorknob task (and the hand-off).

Bench (default):
* one planning step (S samples x H horizon steps, ``mujoco.rollout``) at the
  budget and the thesis sizes vs threads (1, 2): wall time (median of
  ``--repeats``) and rollout throughput (sample-steps per second), from a
  state in the middle of the grasp;
* ``mujoco.rollout`` vs a Python loop of ``mj_step`` (``mj_setState`` per
  sample) on the same samples and controls, with the largest state
  difference between the two;
* the real-time factor of the whole controller (simulation + planning) at
  the budget settings over the first ``--seconds`` of simulated time.
Prints a Markdown table; ``--write docs/benchmarks.md`` puts it there.

Study (``--study``): the doorknob task (its retargeted demonstration) x
{ours, no contact term, joint-space sampling} (``--variants``: a subset) x
``--seeds`` at the budget settings (same samples, horizon and replanning
interval for every variant; no per-variant tuning), plus the open-loop
replay of the demonstration as a reference; writes the TTF / completion
table into ``docs/contact_mpc.md`` (``--write``, block
``contact_mpc_study_doorknob_retargeted``), the box plot
``docs/images/contact_mpc_doorknob_retargeted_ttf.png`` and the raw numbers
to ``out/contact_mpc_study_doorknob_retargeted.json``.  ``--thesis`` uses the thesis settings
(§7.3) instead and prints the estimated cost first; ``--seeds 50 --thesis``
is the thesis protocol.

``--task handoff`` (and ``--task pour``: ``assets/mpc_pour.py``, the table
reporting the bottle's end tilt instead of the end error) runs the same study (same settings and weights) on the
pick-up and hand-off task (``assets/mpc_handoff.py``, the committed
demonstration ``assets/mpc_demos/handoff.npz``), into the block
``contact_mpc_study_handoff``, ``docs/images/contact_mpc_handoff_ttf.png`` and
``out/contact_mpc_study_handoff.json``; its table reports, instead of the door
and knob angles, the runs that dropped the mug, the median distance of the
mug's end position from the demonstrated second location and the median
largest lift.  The bench itself stays on the doorknob.
"""
import argparse
import copy
import json
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "bench"))


def setup():
    from extpath import load_extension
    load_extension()
    from contact_edit_ext.assets import mpc_tasks
    from contact_edit_ext.solvers.sim import mpc
    return mpc_tasks, mpc


def _doorknob_line(c):
    return f"door {c['door_max_deg']:5.1f} deg  knob {c['knob_max_deg']:5.1f} deg"


def _free_line(c):
    return (f"end {100 * c['final_position_error_m']:5.1f} cm  lift {100 * c['lift_m']:5.1f} cm  "
            f"dropped {c['dropped']}")


def _doorknob_cols(rs):
    return (f"{np.median([r['door_max_deg'] for r in rs]):.1f} | "
            f"{np.median([r['knob_max_deg'] for r in rs]):.1f}")


def _free_cols(rs):
    return (f"{sum(r['dropped'] for r in rs)}/{len(rs)} | "
            f"{100 * np.median([r['final_position_error_m'] for r in rs]):.1f} | "
            f"{100 * np.median([r['lift_m'] for r in rs]):.1f}")


def _handoff(path=None):
    sys.path.insert(0, str(ROOT))
    from assets import mpc_handoff
    return mpc_handoff.handoff_task(path or mpc_handoff.DEMO)


def _pour(path=None):
    sys.path.insert(0, str(ROOT))
    from assets import mpc_pour
    return mpc_pour.pour_task(path or mpc_pour.DEMO)


def _pour_line(c):
    return f"tilt {c['tilt_deg']:5.1f} deg  lift {100 * c['lift_m']:5.1f} cm  dropped {c['dropped']}"


def _pour_cols(rs):
    return (f"{sum(r['dropped'] for r in rs)}/{len(rs)} | {np.median([r['tilt_deg'] for r in rs]):.1f} | "
            f"{100 * np.median([r['lift_m'] for r in rs]):.1f}")


# task -> (builder(mpc_tasks, demonstration path or None), title, per-run line, table header columns,
# table columns, default block / file suffix)
TASKS = {
    "doorknob": (lambda mpc_tasks, path=None: mpc_tasks.doorknob_task(path=path), "Doorknob", _doorknob_line,
                 "door max (deg, median) | knob max (deg, median)", _doorknob_cols, "_doorknob_retargeted"),
    "handoff": (lambda mpc_tasks, path=None: _handoff(path), "Hand-off", _free_line,
                "dropped | end error (cm, median) | lift max (cm, median)", _free_cols, "_handoff"),
    "pour": (lambda mpc_tasks, path=None: _pour(path), "Pour", _pour_line,
             "dropped | end tilt (deg, median) | lift max (cm, median)", _pour_cols, "_pour"),
}


def _grasp_state(task, mpc, settings, seconds=2.6):
    """Full physics state after ``seconds`` of open-loop replay (fingers on the knob)."""
    import mujoco
    model = copy.copy(task.model)
    model.opt.timestep = settings.sim_timestep
    data = mujoco.MjData(model)
    data.qpos[:] = task.qpos0
    scale = task.fps / settings.slowdown
    for _ in range(int(seconds / settings.sim_timestep)):
        data.ctrl[:] = task.spline.evaluate([data.time * scale])[0]
        mujoco.mj_step(model, data)
    state = np.empty(mujoco.mj_stateSize(model, mpc.sampling.STATE))
    mujoco.mj_getState(model, data, state, mpc.sampling.STATE)
    return state, float(data.time)


def _python_loop(planner, state, control):
    import mujoco
    m, d = planner.model, planner.datas[0]
    S, H, _ = control.shape
    out = np.empty((S, H, planner.nstate))
    for s in range(S):
        mujoco.mj_setState(m, d, state, planner_state())
        d.qacc_warmstart[:] = 0.0
        for h in range(H):
            d.ctrl[:] = control[s, h]
            mujoco.mj_step(m, d)
            mujoco.mj_getState(m, d, out[s, h], planner_state())
    return out


def planner_state():
    import mujoco
    return mujoco.mjtState.mjSTATE_FULLPHYSICS


def bench(repeats, seconds):
    mpc_tasks, mpc = setup()
    task = mpc_tasks.doorknob_task()
    rows = []
    budget = mpc.BUDGET
    state, t = _grasp_state(task, mpc, budget)
    policy = mpc.pca_curves(task.spline, task.root)
    for label, s in (("budget", budget), ("thesis", mpc.THESIS.replace(slowdown=budget.slowdown))):
        for threads in (1, 2):
            st = s.replace(threads=threads)
            with mpc.Planner(task, st.plan_timestep, threads) as planner:
                walls = []
                for r in range(repeats if label == "budget" else max(1, repeats // 3)):
                    plan = planner.plan(state, t, policy, st, np.random.default_rng(r))
                    walls.append(plan.wall)
            w = float(np.median(walls))
            H = int(round(st.horizon / st.plan_timestep))
            rows.append((f"plan step, {label} ({st.samples} x {H})", threads, f"{w * 1000:.0f} ms",
                         f"{st.samples * H / w / 1000:.1f} k"))
    # rollout vs a Python loop of mj_step, same samples and controls
    s = budget.replace(threads=1)
    H = int(round(s.horizon / s.plan_timestep))
    scale = task.fps / s.slowdown
    frames = (t + s.plan_timestep * np.arange(H)) * scale
    samples = mpc.perturb(policy, frames[0], frames[-1], s.samples, s.sigma, 0.0, np.random.default_rng(0))
    control = policy.values(frames, samples.control, samples.root_control)
    with mpc.Planner(task, s.plan_timestep, 1) as planner:
        t0 = time.perf_counter()
        a, _ = planner.rollout(state, control)
        t_roll = time.perf_counter() - t0
        t0 = time.perf_counter()
        b = _python_loop(planner, state, control)
        t_loop = time.perf_counter() - t0
    diff = float(np.abs(a - b).max())
    rows.append((f"mujoco.rollout, {s.samples} x {H}", 1, f"{t_roll * 1000:.0f} ms",
                 f"{s.samples * H / t_roll / 1000:.1f} k"))
    rows.append((f"Python mj_step loop, same samples (max state diff {diff:.1e})", 1, f"{t_loop * 1000:.0f} ms",
                 f"{s.samples * H / t_loop / 1000:.1f} k"))
    # the whole controller
    run = mpc.track(task, budget, duration=seconds)
    rtf = run.realtime_factor
    what = "the whole run" if seconds is None else f"first {seconds:g} s"
    rows.append((f"controller, budget settings, {what} ({run.time[-1]:.1f} s simulated, "
                 f"{len(run.plan_wall)} plans)", budget.threads, f"{run.wall:.1f} s",
                 f"real-time factor {rtf:.3f} ({1 / rtf:.1f} s wall per s); planning "
                 f"{run.plan_wall.sum() / run.wall * 100:.0f} % of the wall time"))
    lines = ["### ContactMPC (doorknob task, Allegro + door, `bench/contact_mpc.py`)", "",
             f"Budget settings: {budget.samples} samples, {budget.horizon:g} s horizon, planning timestep "
             f"{budget.plan_timestep * 1000:g} ms, replanning every {budget.replan_ms:g} ms, slowed "
             f"{budget.slowdown:g}x; thesis sizes: {mpc.THESIS.samples} samples x {mpc.THESIS.horizon:g} s. "
             "Throughput = sample-steps (planning model) per second of wall time. Measured on the shared "
             "2-core machine (other jobs running).", "",
             "| what | threads | wall | throughput / note |", "|---|---|---|---|"]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    return "\n".join(lines)


VARIANTS = ("ours", "no contact term", "joint space")


def _variant(mpc, base, name):
    if name == "ours":
        return base
    if name == "no contact term":
        return base.replace(weights=mpc.CostWeights(object=base.weights.object, contact=0.0,
                                                    velocity=base.weights.velocity))
    return base.replace(space="joint")


def study(seeds, thesis, out_json, png, overrides=None, task_name="doorknob", variants=VARIANTS, demo=None):
    mpc_tasks, mpc = setup()
    build, title, line, _, _, _ = TASKS[task_name]
    task = build(mpc_tasks, demo)
    base = (mpc.THESIS if thesis else mpc.BUDGET).replace(**(overrides or {}))
    sim_seconds = task.spline.domain[1] / task.fps * base.slowdown
    # estimate from the measured cost of one planning-model step
    st, t = _grasp_state(task, mpc, base)
    with mpc.Planner(task, base.plan_timestep, base.threads) as planner:
        p = planner.plan(st, t, mpc.pca_curves(task.spline, task.root), base.replace(samples=8, horizon=0.2),
                         np.random.default_rng(0))
    step = p.wall / p.steps * base.threads
    est = base.estimate(sim_seconds, step) * len(variants) * seeds
    print(f"estimated planning cost: {est / 60:.1f} min for {len(variants)} variants x {seeds} seeds "
          f"({sim_seconds:.1f} s simulated each, {step * 1e6:.0f} us per planning step)", flush=True)
    runs = []
    ref = mpc.track(task, base.replace(samples=2, sigma2=0.0, horizon=base.plan_timestep))
    runs.append({"variant": "open loop (reference)", "seed": 0, "ttf": ref.ttf.percent, **ref.completion,
                 "wall": ref.wall})
    for name in variants:
        for seed in range(seeds):
            r = mpc.track(task, _variant(mpc, base, name).replace(seed=seed))
            runs.append({"variant": name, "seed": seed, "ttf": r.ttf.percent, "failed": r.ttf.failed,
                         "fail_time": r.ttf.fail_time, **r.completion, "wall": r.wall,
                         "improved": float((r.best > 0).mean()), "rtf": r.realtime_factor})
            pathlib.Path(out_json).parent.mkdir(parents=True, exist_ok=True)
            pathlib.Path(out_json).write_text(json.dumps({"runs": runs}, indent=1, default=float))   # so far
            print(f"{name:16s} seed {seed}: TTF {r.ttf.percent:5.1f} %  completed {r.completion['completed']}  "
                  f"{line(r.completion)}  "
                  f"wall {r.wall:5.1f} s", flush=True)
    pathlib.Path(out_json).parent.mkdir(parents=True, exist_ok=True)
    settings = {k: (v if not hasattr(v, "__dataclass_fields__") else vars(v)) for k, v in vars(base).items()}
    pathlib.Path(out_json).write_text(json.dumps({"settings": settings, "runs": runs}, indent=1, default=float))
    _plot(runs, png, base, seeds, title, variants)
    return _table(runs, base, seeds, sim_seconds, task_name, variants)


def _plot(runs, png, base, seeds, title="Doorknob", variants=VARIANTS):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    data = [[r["ttf"] for r in runs if r["variant"] == v] for v in variants]
    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=110)
    box = ax.boxplot(data, patch_artist=True, widths=0.5)
    colours = dict(zip(VARIANTS, ("#5aa05a", "#5a7fc0", "#c05a5a")))
    for patch, v in zip(box["boxes"], variants):
        c = colours[v]
        patch.set_facecolor(c)
    for i, d in enumerate(data):
        ax.plot(np.full(len(d), i + 1) + np.linspace(-0.08, 0.08, len(d)), d, "k.", ms=4)
    ax.set_xticks(np.arange(1, len(variants) + 1), list(variants))
    ax.set_ylabel("time to failure (% of contact span)")
    ax.set_ylim(-5, 105)
    ax.set_title(f"{title}, {seeds} seeds, {base.samples} samples, {base.horizon:g} s horizon, "
                 f"replan {base.replan_ms:g} ms", fontsize=9)
    fig.tight_layout()
    pathlib.Path(png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png)


def _table(runs, base, seeds, sim_seconds, task_name="doorknob", variants=VARIANTS):
    _, _, _, header, cols, _ = TASKS[task_name]
    lines = [f"Settings: {base.samples} samples, {base.horizon:g} s horizon, simulation timestep "
             f"{base.sim_timestep * 1000:g} ms, planning timestep {base.plan_timestep * 1000:g} ms, replanning every "
             f"{base.replan_ms:g} ms, demonstration slowed {base.slowdown:g}x ({sim_seconds:.1f} s simulated), "
             f"σ² = {base.sigma2:g} per PC control point (joint space: σ = {base.joint_sigma_deg:g}° per DOF), "
             f"root σ = {base.sigma_root:g}, weights λ_o = {base.weights.object:g}, λ_c = {base.weights.contact:g}, "
             f"λ_v = {base.weights.velocity:g}, {base.threads} threads; seeds 0..{seeds - 1}.", "",
             f"| variant | runs | TTF median (%) | TTF min-max (%) | completed | {header} | wall per run (s) |",
             "|---|---|---|---|---|" + "---|" * (header.count("|") + 1) + "---|"]
    for v in ("open loop (reference)",) + tuple(variants):
        rs = [r for r in runs if r["variant"] == v]
        ttf = np.array([r["ttf"] for r in rs])
        done = sum(r["completed"] for r in rs)
        lines.append(f"| {v} | {len(rs)} | {np.median(ttf):.1f} | {ttf.min():.1f}-{ttf.max():.1f} | "
                     f"{done}/{len(rs)} | {cols(rs)} | {np.median([r['wall'] for r in rs]):.0f} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--write", help="Markdown file to put the table into (bench: docs/benchmarks.md; "
                                    "study: docs/contact_mpc.md)")
    ap.add_argument("--repeats", type=int, default=5, help="planning steps timed per row (bench)")
    ap.add_argument("--seconds", type=float, default=None,
                    help="simulated seconds of the real-time-factor run (default: the whole demonstration)")
    ap.add_argument("--study", action="store_true", help="run the TTF study instead of the bench")
    ap.add_argument("--seeds", type=int, default=5, help="seeds per variant (study)")
    ap.add_argument("--thesis", action="store_true", help="the thesis settings (§7.3) instead of the budget")
    ap.add_argument("--samples", type=int, help="study: override the number of samples")
    ap.add_argument("--horizon", type=float, help="study: override the horizon (s)")
    ap.add_argument("--replan-ms", type=float, help="study: override the replanning interval (ms)")
    ap.add_argument("--name", help="study: the Markdown block's name (default contact_mpc_study[_thesis])")
    ap.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS), metavar="VARIANT",
                    help="study: the variants to run (default all: %(choices)s)")
    ap.add_argument("--task", choices=sorted(TASKS), default="doorknob",
                    help="study: the task (default doorknob; handoff: assets/mpc_demos/handoff.npz)")
    ap.add_argument("--demo", default=None, help="study: the demonstration .npz (default the task's committed one)")
    ap.add_argument("--json", default=None, help="study: raw numbers (default out/contact_mpc_study<_task>.json)")
    ap.add_argument("--png", default=None, help="study: the box plot (default docs/images/contact_mpc<_task>_ttf.png)")
    a = ap.parse_args(argv)
    suffix = TASKS[a.task][5]
    thesis = "_thesis" if a.thesis else ""                 # a thesis-settings study keeps the budget one's files
    a.json = a.json or str(ROOT / "out" / f"contact_mpc_study{thesis}{suffix}.json")
    a.png = a.png or str(ROOT / "docs" / "images" / f"contact_mpc{suffix}{thesis}_ttf.png")
    from _report import write_block
    if a.study:
        over = {k: v for k, v in (("samples", a.samples), ("horizon", a.horizon), ("replan_ms", a.replan_ms))
                if v is not None}
        body = study(a.seeds, a.thesis, a.json, a.png, over, a.task, tuple(a.variants), a.demo)
        name = a.name or ("contact_mpc_study_thesis" if a.thesis else "contact_mpc_study") + suffix
    else:
        body = bench(a.repeats, a.seconds)
        name = "contact_mpc"
    print(body)
    if a.write:
        write_block(a.write, name, body)


if __name__ == "__main__":
    main()
