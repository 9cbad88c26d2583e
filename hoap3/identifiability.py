"""What the ZMP of one or several runs determines about the identified parameters: the identifiability
analysis (singular values, flat and weakest directions, per-parameter intervals, identified or not)
and the moving-block bootstrap.  Re-exported by :mod:`hoap3.identify`."""
from __future__ import annotations

import casadi as ca
import numpy as np

from .identify import (Bounds, Prior, _held, _kind, _resolve, _scales, _setup, as_runs, fit_names,
                       identify_lsq, labels, on_bounds)
from . import identify as _identify
from .robot import Robot, load_robot

__all__ = ["identifiability", "bootstrap"]


def identifiability(data, theta, zmp_mode: str = "eq1", robot: Robot | None = None,
                    profile_steps: int = 21, model=None, p_ref=None, fit=None, run_weights: str = "sample",
                    weights=None, bounds: "Bounds | None" = None, total_mass: float | None = None,
                    rise: float = 0.01, max_relative: float = 0.25, prior: dict | None = None) -> dict:
    """What the ZMP of one run or several (stacked as in :func:`identify_lsq`, same ``run_weights`` and
    ``weights``) determines about theta (:func:`fit_names` of ``model``).

    * singular values of the residual Jacobian dr/dtheta (K x n, parameters scaled by their values,
      or a size of their kind near zero, so the numbers compare) over the parameters the ZMP depends
      on (``held``: those it does not): the smallest is ~0 and its direction is the mass scaling
      (masses and inertias together): ``mass_scale`` says it is not identified, fixed by the total mass;
    * ``flat_directions``: the directions of the singular values below 1e-8 of the largest (the
      components >= 0.05 of each, by label); a chain with COM offsets and inertias has more than the
      scale (the ZMP sees each link's mass, first moment and inertia about its joint only in
      combinations), and ``scale_in_flat_space`` (1: the scale is one of them);
    * the same with the scale fixed (directions tangent to sum(m) = const);
    * a profile of the RMSE along the weakest remaining direction: the parameter change that costs
      only 1 % more RMSE;
    * ``intervals``: per parameter its value, an interval and whether it is identified.  The interval
      is the range over which the RMSE rises by at most ``rise`` (1 %) with the other parameters
      re-fitted, from the local linearisation (``method`` ``linearised``); a parameter whose interval
      is wider than ``max_relative`` (25 %) of its size is not identified, and when it moves along the
      weakest direction (component >= 0.3) its interval is the profile's along that direction
      (``method`` ``profile``: exact RMSE, no linearisation; ``at least`` when the profile's +-50 %
      log-steps end inside the 1 %).  Not identified too: a parameter on a bound of ``bounds`` (default
      :class:`Bounds`), in a flat direction (interval unbounded), or held.
      ``prior``: a fit's ``extra["prior"]`` (:func:`identify_lsq` with a :class:`Prior`): the intervals
      are then those of the fit's objective, data and prior (the prior's curvature added to J'J), and
      the identified flag says what data and prior together determine.
    """
    robot, model, p, prob, _ = _setup(data, model, robot, zmp_mode, p_ref, None)
    bounds = Bounds() if bounds is None else bounds
    names, labs = fit_names(model), labels(model)
    held = _held(model, p, fit)
    theta = np.asarray(theta, dtype=float)
    w = prob.weights(run_weights, weights)
    wdm = ca.DM(w)
    use = [j for j in range(len(names)) if labs[j] not in held]
    sc = _scales(names, theta)
    J = (np.asarray(prob.jac(theta)) * sc)[:, use] * np.sqrt(w)[:, None]   # relative sensitivity: d r / d (theta / scale)
    _, s, vt = np.linalg.svd(J, full_matrices=False)
    kinds = [_kind(names[j]) for j in use]
    scale_dir = np.array([theta[j] / sc[j] if k in ("m", "I") else 0.0 for j, k in zip(use, kinds)])
    scale_dir /= np.linalg.norm(scale_dir)
    cos_scale = float(abs(vt[-1] @ scale_dir))
    flat = s <= 1e-8 * s[0]             # exactly flat directions (the scale, and any other the model has)
    flat_dirs = [{labs[j]: float(v) for j, v in zip(use, row) if abs(v) >= 0.05} for row in vt[flat]]
    # tangent space of sum(m) = const, in scaled coordinates: w . dx = 0 with w_j = scale_j for masses
    wm = np.array([sc[j] if k == "m" else 0.0 for j, k in zip(use, kinds)])
    basis = np.linalg.svd(wm[None, :])[2][1:].T        # (n, n - 1) orthonormal, orthogonal to wm
    _, s_red, vt_red = np.linalg.svd(J @ basis, full_matrices=False)
    weak = np.zeros(len(names))
    weak[use] = basis @ vt_red[-1]                     # weakest direction, d (theta / scale)
    positive = np.array([_kind(n) in ("l", "m") and v > 0 for n, v in zip(names, theta)])
    r0, umax = prob.evaluate(theta, wdm)
    steps = np.linspace(-0.5, 0.5, profile_steps)

    def moved(a):       # log steps for the positive kinds (as a relative change), linear for the others
        return np.where(positive, theta * np.exp(a * weak * sc / np.where(positive, theta, 1.0)), theta + a * weak * sc)

    prof = [prob.evaluate(moved(a), wdm)[0] for a in steps]
    ok = [a for a, r in zip(steps, prof) if r <= (1 + rise) * r0]
    mass = float(sum(theta[j] for j, n in enumerate(names) if _kind(n) == "m")) if total_mass is None else float(total_mass)
    nid = on_bounds(theta, bounds, mass, umax, model=model, held=held)
    # linearised intervals with the scale fixed and the active bounds held (a parameter on its bound, the
    # lengths' sum on its maximum): d SSE = dx' H dx, H = (J B)' (J B), B the free directions; the largest
    # move of parameter j (the others re-fitted) within d SSE = ((1 + rise)^2 - 1) SSE
    rows = [wm]
    for i, j in enumerate(use):
        if labs[j] in nid:
            rows.append(np.eye(len(use))[i])
    il = [i for i, k in enumerate(kinds) if k == "l"]
    sum_key = "+".join(labs[use[i]] for i in il)
    if sum_key in nid:
        rows.append(np.array([sc[j] if k == "l" else 0.0 for j, k in zip(use, kinds)]))
    P = np.zeros((len(use), len(use)))     # the prior's curvature in SSE units: s^2 (scale / sigma)^2
    if prior:
        s2 = (float(prior["noise_mm"]) * 1e-3) ** 2
        sig = np.array([prior["sigma"][labs[j]] for j in use])
        P = np.diag(s2 * (sc[use] / sig) ** 2)

    def local(C):
        free_b = np.linalg.svd(C)[2][np.linalg.matrix_rank(C):].T
        if not free_b.shape[1]:
            return np.zeros((len(use), len(use))), np.zeros(len(use), bool), np.zeros(len(use), bool)
        lam, vec = np.linalg.eigh((J @ free_b).T @ (J @ free_b) + free_b.T @ P @ free_b)
        seen = lam > 1e-12 * lam.max()
        cov = free_b @ (vec[:, seen] / lam[seen]) @ vec[:, seen].T @ free_b.T
        flat_ = np.abs(free_b @ vec[:, ~seen]).max(axis=1) >= 0.05 if (~seen).any() else np.zeros(len(use), bool)
        return cov, flat_, np.linalg.norm(free_b, axis=1) > 1e-9

    cov, unseen, movable = local(np.array(rows))
    k_eff, sigma2 = _effective_samples(prob, theta, w)
    cov_scale, _, _ = local(wm[None, :])        # only the scale fixed: how far a parameter on a bound could move
    dsse = ((1 + rise) ** 2 - 1) * r0 ** 2 * w.sum()
    lo_p, hi_p = (moved(min(ok)), moved(max(ok))) if ok else (theta, theta)
    ends = bool(ok) and (min(ok) == steps[0] or max(ok) == steps[-1])
    intervals = {}
    for j, lab in enumerate(labs):
        v = float(theta[j])
        if lab in held:
            intervals[lab] = {"value": v, "lo": v, "hi": v, "method": "held", "identified": False, "why": held[lab]}
            continue
        i = use.index(j)
        half = float(np.sqrt(dsse * cov[i, i]) * sc[j])
        row = {"value": v, "lo": v - half, "hi": v + half, "method": "linearised", "identified": True, "why": "",
               "se": float(np.sqrt(sigma2 * cov[i, i]) * sc[j]),
               "se_unconstrained": float(np.sqrt(sigma2 * cov_scale[i, i]) * sc[j])}
        if not movable[i] and lab not in nid:
            row.update(identified=False, why="fixed by the constraints (the total mass and the parameters on their "
                                             "bounds), not by the data")
        elif unseen[i]:
            row.update(lo=-np.inf, hi=np.inf, identified=False, why="along a direction the ZMP does not see (flat)")
        elif half > max_relative * sc[j]:
            row.update(identified=False, why=f"the RMSE rises by {rise * 100:g} % only at +-{half / sc[j] * 100:.0f} % "
                                             "(weakly determined)")
            if abs(weak[j]) >= 0.3 and ok:
                a, b = sorted((float(lo_p[j]), float(hi_p[j])))
                row.update(lo=a, hi=b, method="profile" + (" (at least)" if ends else ""),
                           why=f"along the weakest direction (component {weak[j]:+.2f}): " + row["why"])
        if row["identified"] and _kind(names[j]) == "l" and sum_key in nid:
            row["why"] = f"given {sum_key} on {nid[sum_key]} (the sum is not identified)"
        if lab in nid:          # one-sided: from the bound into the box, the parameter freed (scale fixed)
            h0 = float(np.sqrt(dsse * cov_scale[i, i]) * sc[j])
            lo, hi = (v - h0, v) if "upper" in nid[lab] else (v, v + h0)
            row.update(lo=lo, hi=hi, method="linearised, one-sided (on its bound)", identified=False,
                       why=f"on {nid[lab]}")
        intervals[lab] = row
    return {"parameters": [labs[j] for j in use], "held": held,
            "singular_values": s.tolist(), "scale_direction_cosine": cos_scale,
            "flat_directions": flat_dirs,
            "scale_in_flat_space": float(np.linalg.norm(vt[flat] @ scale_dir)) if flat.any() else 0.0,
            "singular_values_scale_fixed": s_red.tolist(), "condition_scale_fixed": float(s_red[0] / s_red[-1]),
            "weakest_direction": {labs[j]: float(weak[j]) for j in use},
            "profile_step": steps.tolist(), "profile_rmse": prof,
            "weak_range_1pct": [float(min(ok)), float(max(ok))] if ok else [0.0, 0.0],
            "mass_scale": {"identified": False, "total_mass_kg": mass,
                           "why": "the ZMP does not change when all masses (and inertias) scale together: fixed "
                                  f"by the total mass {mass:.3f} kg"},
            "intervals": intervals, "interval_rise": rise, "runs": list(prob.labels),
            "standard_errors": {"effective_samples": k_eff, "samples": int(np.count_nonzero(w)),
                                "what": "se of each interval: the linearised covariance sigma^2 (J'J)^-1 with the "
                                        "total mass fixed and the active bounds held (as the intervals), "
                                        "se_unconstrained: the bounds not held (what the data alone determine); "
                                        "sigma^2 = SSE / (K_eff - n) with K_eff the effective sample count (the "
                                        "residual of a smoothed, quantised ZMP is correlated in time, not white)"},
            "intervals_with_prior": bool(prior)}


def _effective_samples(prob, theta, w) -> tuple[float, float]:
    """(effective sample count, sigma^2 of the weighted residual per effective sample) of a fit: per run,
    K / (1 + 2 sum rho_lag) over the lags before the residual's autocorrelation first drops below 0.05
    (at most 200 lags, the ZMP's 0.4 s at 2 ms); sigma^2 = SSE_w / (K_eff - n) with n the parameters."""
    r = np.asarray(prob.residual(theta), dtype=float).ravel()
    k_eff = 0.0
    for sl in prob.slices:
        x = r[sl][w[sl] > 0]
        if x.size < 4 or not np.all(np.isfinite(x)):
            k_eff += x.size
            continue
        x = x - x.mean()
        den = float(x @ x)
        rho_sum = 0.0
        for lag in range(1, min(200, x.size - 1)):
            rho = float(x[:-lag] @ x[lag:]) / den if den > 0 else 0.0
            if rho < 0.05:
                break
            rho_sum += rho
        k_eff += x.size / (1.0 + 2.0 * rho_sum)
    sse = float(np.sum(w * r ** 2))
    n = int(np.size(theta))
    return float(k_eff), sse / max(k_eff - n, 1.0)


def _bootstrap_fit(job: dict):
    """One bootstrap refit (a module-level function so that a process pool can run it)."""
    from derive import Model
    kw = dict(job["kw"])
    kw["model"] = Model.load(kw.pop("model_name"), root=kw.pop("model_root"))
    # the caller's compile settings, in a worker process too (module settings do not travel with the job)
    keep = _identify.COMPILED, _identify.CACHE_DIR
    _identify.COMPILED, _identify.CACHE_DIR = job.get("compiled", keep[0]), job.get("cache_dir", keep[1])
    try:
        res = identify_lsq(job["data"], theta0=job["theta0"], weights=job["weights"], **kw)
    finally:
        _identify.COMPILED, _identify.CACHE_DIR = keep
    return res.theta if res.success else None


def bootstrap(data, theta0, n: int = 20, block_s: float = 0.2, seed: int = 0,
              zmp_mode: str = "eq1", robot: Robot | None = None, total_mass: float | None = None, model=None,
              p_ref=None, fit=None, map=map, prior: Prior | None = None, run_weights: str = "sample") -> dict:
    """Moving-block bootstrap over the window of each run: refit by least squares on ``n`` resamples
    of contiguous blocks of ``block_s`` seconds (within each run, as many samples as it has), as
    per-sample multiplicities on the same stacked problem (one solver for all refits); returns the
    mean, std and 5-95 % range of each parameter.  ``map``: how the refits run (default the builtin
    map, in this process; an executor's ``map`` runs them elsewhere: each job is a picklable dict)."""
    robot = robot or load_robot()
    model, p = _resolve(model, robot, zmp_mode, p_ref)
    labs = labels(model)
    runs = as_runs(data)
    rng = np.random.default_rng(seed)
    offset, plans = 0, []
    for r in runs:
        k = int((r.window & np.isfinite(r.zmp)).sum())
        dt = float(np.median(np.diff(r.t)))
        b = max(2, min(k, int(round(block_s / dt))))
        plans.append((offset, k, b))
        offset += k
    jobs = []
    kw = dict(zmp_mode=zmp_mode, total_mass=total_mass, model_name=model.name, model_root=str(model.root), p_ref=p,
              fit=fit, prior=prior, run_weights=run_weights)   # plain data: a job may be pickled to a worker
    for _ in range(n):
        counts = np.zeros(offset)
        for off, k, b in plans:
            pick = rng.choice(np.arange(0, k - b + 1), size=int(np.ceil(k / b)))
            sel = np.concatenate([np.arange(s, s + b) for s in pick])[:k]
            np.add.at(counts, off + sel, 1.0)
        jobs.append({"data": runs if len(runs) > 1 else runs[0], "theta0": theta0, "weights": counts, "kw": kw,
                     "compiled": _identify.COMPILED, "cache_dir": _identify.CACHE_DIR})
    fits = np.array([t for t in map(_bootstrap_fit, jobs) if t is not None])
    if fits.size == 0:
        return {"n": 0}
    return {"n": int(len(fits)), "block_s": block_s,
            "mean": dict(zip(labs, fits.mean(0).tolist())),
            "std": dict(zip(labs, fits.std(0, ddof=1).tolist())),
            "p05": dict(zip(labs, np.percentile(fits, 5, axis=0).tolist())),
            "p95": dict(zip(labs, np.percentile(fits, 95, axis=0).tolist()))}
