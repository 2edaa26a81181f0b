# SPDX-License-Identifier: GPL-3.0-or-later
"""The optimisation back-ends of the grasp solver (``solvers.grasp``): NLopt
(gradient-based LD_* methods and the derivative-free LN_BOBYQA) and the
Levenberg-Marquardt least squares of mujoco.  Each runs on a
``GraspObjective`` (``obj``: value/gradient or residuals/Jacobian of Eq. 5.1
on the free DOFs, bounds ``obj.lower``/``obj.upper``) from ``x0`` and
returns (best x (free DOFs), status, iterations).

NLopt specifics: the objective is scaled by 1/f(theta0), the
gradient is written in place, exceptions in the objective are stored and
re-raised, the best point is tracked by us, and BOBYQA's steps are clipped
into the bounds (SLSQP quits after one evaluation when f(theta0) is large;
an exception in the callback becomes a generic NLopt failure; force_stop
and roundoff raise; BOBYQA may step outside the bounds).
"""
import numpy as np

from ..contact_edit.errors import ContactEditError


def solve_nlopt(obj, x0, method, max_iter, callback, history, gradient, fd_step, ftol_rel,
                 xtol_rel, stop_flag):
    import nlopt
    alg = getattr(nlopt, method)
    n = len(x0)
    opt = nlopt.opt(alg, n)
    f0, _ = obj.value_grad(x0, need_grad=False)
    scale = 1.0 / max(f0, 1e-300)
    best = {"f": f0, "x": x0.copy()}
    failure = []

    def evaluate(x, grad):
        try:
            x = np.clip(x, obj.lower, obj.upper)
            if grad.size:
                if gradient == "analytic":
                    f, g = obj.value_grad(x)
                else:
                    f, _ = obj.value_grad(x, need_grad=False)
                    g = np.empty(n)
                    for k in range(n):
                        xk = x.copy()
                        xk[k] += fd_step
                        g[k] = (obj.value_grad(xk, need_grad=False)[0] - f) / fd_step
                grad[:] = g * scale
            else:
                f, _ = obj.value_grad(x, need_grad=False)
            if f < best["f"]:
                best["f"], best["x"] = f, x.copy()
            history.append((obj.n_eval, f))
            stop = callback(obj.full(x), f, obj.n_eval) if callback else False
            if stop or (stop_flag is not None and stop_flag.is_set()):
                opt.force_stop()
            return f * scale
        except Exception as e:          # NLopt would turn this into a generic failure
            failure.append(e)
            opt.force_stop()
            return np.inf

    opt.set_min_objective(evaluate)
    opt.set_lower_bounds(obj.lower)
    opt.set_upper_bounds(obj.upper)
    opt.set_maxeval(int(max_iter))
    opt.set_ftol_rel(ftol_rel)
    opt.set_xtol_rel(xtol_rel)
    if method == "LN_BOBYQA":
        opt.set_initial_step(np.minimum(0.1 * (obj.upper - obj.lower), 0.2))
    status = "success"
    try:
        opt.optimize(x0)
        code = opt.last_optimize_result()
        status = {nlopt.MAXEVAL_REACHED: "max_iter", nlopt.FTOL_REACHED: "converged",
                  nlopt.XTOL_REACHED: "converged", nlopt.SUCCESS: "converged",
                  nlopt.STOPVAL_REACHED: "converged",
                  nlopt.FORCED_STOP: "stopped"}.get(code, f"nlopt code {code}")
    except nlopt.ForcedStop:
        status = "stopped"
    except nlopt.RoundoffLimited:
        status = "roundoff_limited"
    except (ValueError, RuntimeError) as e:
        if not failure:                 # else: our own exception, re-raised below
            status = f"failed: {e}"
    if failure:
        e = failure[0]
        if isinstance(e, ContactEditError):
            raise e
        raise ContactEditError(f"The solver stopped on an error: {e}") from e
    if status.startswith("failed") and best["f"] >= f0:
        raise ContactEditError(f"The solver ({method}) {status}")
    return best["x"], status, obj.n_eval


def solve_lm(obj, x0, max_iter, callback, history):
    try:
        from mujoco import minimize
    except ImportError:
        raise ContactEditError("The Levenberg-Marquardt solver needs the mujoco package") from None
    def residual(x):
        x = np.asarray(x, float)
        if x.ndim == 1:
            return obj.residuals(x)
        return np.stack([obj.residuals(x[:, j]) for j in range(x.shape[1])], axis=1)

    def jacobian(x, r):
        return obj.residual_jacobian(np.asarray(x, float).reshape(-1))[1]

    class _Stop(Exception):
        pass

    state = {"it": 0, "x": x0.copy()}

    def it_cb(trace):
        state["it"] = len(trace)
        last = trace[-1]
        x = np.asarray(last.candidate, float).reshape(-1)
        f = 2.0 * float(last.objective)          # mujoco's quadratic norm is |r|^2 / 2
        state["x"] = x
        history.append((len(trace), f))
        if callback and callback(obj.full(x), f, len(trace)):
            raise _Stop()

    try:
        x, trace = minimize.least_squares(x0.astype(float), residual, bounds=[obj.lower, obj.upper],
                                          jacobian=jacobian, max_iter=int(max_iter), verbose=0,
                                          iter_callback=it_cb, xtol=1e-8, gtol=1e-8)
        status = "converged" if len(trace) < max_iter else "max_iter"
        return np.asarray(x).reshape(-1), status, len(trace)
    except _Stop:
        return state["x"], "stopped", state["it"]
