"""Cross-validation of the pendulum identification: does the identified model predict the ZMP of a run
it has not seen, better than the reference set (Table I)?

Leave-one-run-out over several runs; with a single run, ``blocks`` contiguous blocks of its window
instead (fit on the other blocks, predict the held-out one), labelled as such: blocks of one run are not
independent runs (same robot state, same sensor drift), so they say less than held-out runs.
Each fold is the joint least-squares (or DE) fit on the stacked samples of the other runs with the
held-out samples at weight 0, on one problem built once (:func:`hoap3.identify.identify_lsq`'s
``weights``): the folds cost a solve each, not a build.
"""
from __future__ import annotations

import csv
import io
import time
from dataclasses import dataclass, field, replace

import numpy as np

from .atomic import save_figure
from .identify import (Bounds, Prior, _problem_for, _resolve, _theta_ref, as_runs, identify_de, identify_lsq,
                       labels)
from .robot import Robot, load_robot

__all__ = ["CVFold", "CVResult", "cross_validate", "plot_cv"]

#: a held-out RMSE within 1 % of another is the same (the folds' fits converge to 1e-10; 1 % is what a
#: user could notice in a ZMP plot of a few mm)
_SAME = 0.01


@dataclass
class CVFold:
    """One held-out run (or block): its prediction RMSE [mm] for each model, the fits, the series."""
    label: str
    kind: str                       # "run" or "block"
    samples: int
    rmse_identified_mm: float
    rmse_reference_mm: float
    fit_rmse_mm: float              # the fold's fit on its training samples
    theta: np.ndarray
    rmse_prior_mm: float | None = None
    theta_prior: np.ndarray | None = None
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    measured: np.ndarray = field(default_factory=lambda: np.zeros(0))
    predicted: dict = field(default_factory=dict)     # model label -> (ZMP [m] over the held-out samples, RMSE [mm])


@dataclass
class CVResult:
    """Cross-validation of an identification: one :class:`CVFold` per held-out run (or block)."""
    method: str
    kind: str                       # "leave-one-run-out" or "contiguous blocks of one run"
    reference: str                  # label of the reference set (e.g. "Table I")
    folds: list
    names: tuple
    prior: str | None = None
    wall_time: float = 0.0

    def mean(self, key: str) -> float:
        """Sample-weighted RMS over the folds of a per-fold RMSE (``rmse_identified_mm``, ...)."""
        k = np.array([f.samples for f in self.folds], dtype=float)
        v = np.array([getattr(f, key) for f in self.folds], dtype=float)
        return float(np.sqrt(np.sum(k * v ** 2) / k.sum()))

    def rows(self) -> list[dict]:
        """Table rows: one per held-out run/block, then ``all`` (the RMS over all held-out samples)."""
        out = []
        for f in self.folds + [None]:
            row = {"held_out": f.label if f else "all", "kind": f.kind if f else self.kind,
                   "samples": f.samples if f else sum(x.samples for x in self.folds),
                   "identified_mm": f.rmse_identified_mm if f else self.mean("rmse_identified_mm"),
                   "reference_mm": f.rmse_reference_mm if f else self.mean("rmse_reference_mm")}
            if self.prior:
                row["prior_mm"] = f.rmse_prior_mm if f else self.mean("rmse_prior_mm")
            row["fit_mm"] = f.fit_rmse_mm if f else self.mean("fit_rmse_mm")
            out.append(row)
        return out

    def _header(self) -> list[str]:
        h = ["held-out " + ("run" if self.kind == "leave-one-run-out" else "block"), "kind", "samples",
             f"identified ({self.method}) mm", f"{self.reference} mm"]
        if self.prior:
            h.append(f"identified with prior {self.prior} mm")
        return h + ["fit on the others mm"]

    def markdown(self) -> str:
        lines = [f"Cross-validation ({self.kind}): ZMP prediction RMSE on the held-out samples",
                 "", "| " + " | ".join(self._header()) + " |", "|" + "---|" * len(self._header())]
        for r in self.rows():
            vals = [str(v) if isinstance(v, (str, int)) else f"{v:.2f}" for v in r.values()]
            lines.append("| " + " | ".join(vals) + " |")
        return "\n".join(lines + ["", self.verdict()])

    def csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(list(self.rows()[0].keys()))
        for r in self.rows():
            w.writerow([v if isinstance(v, (str, int)) else f"{v:.4f}" for v in r.values()])
        return buf.getvalue()

    def verdict(self) -> str:
        """Whether the identified model predicts the held-out samples better than the reference, and
        (with a prior) whether the prior helps, with the numbers."""
        a, b = self.mean("rmse_identified_mm"), self.mean("rmse_reference_mm")
        wins = sum(f.rmse_identified_mm < f.rmse_reference_mm for f in self.folds)
        s = (f"held-out RMSE {a:.2f} mm identified vs {b:.2f} mm {self.reference} ({wins} of {len(self.folds)} "
             f"{'runs' if self.kind == 'leave-one-run-out' else 'blocks'} better)")
        if self.prior:
            c = self.mean("rmse_prior_mm")
            s += (f"; with the prior {self.prior}: {c:.2f} mm: the prior "
                  + ("helps" if c < a * (1 - _SAME) else "does not help" if c > a * (1 + _SAME) else "changes nothing")
                  + f" ({(c - a) / a * 100:+.1f} %)")
        return s

    def as_dict(self) -> dict:
        return {"method": self.method, "kind": self.kind, "reference": self.reference, "prior": self.prior,
                "rows": self.rows(), "verdict": self.verdict(), "wall_time_s": self.wall_time,
                "folds": [{"held_out": f.label, "theta": dict(zip(self.names, np.asarray(f.theta).tolist())),
                           **({"theta_prior": dict(zip(self.names, np.asarray(f.theta_prior).tolist()))}
                              if f.theta_prior is not None else {})} for f in self.folds]}


def _windowed_t(runs) -> np.ndarray:
    return np.concatenate([r.t[r.window & np.isfinite(r.zmp)] for r in runs])


def cross_validate(runs, method: str = "lsq", prior: Prior | None = None, blocks: int = 3, model=None,
                   robot: Robot | None = None, p_ref=None, zmp_mode: str = "eq1", fit=None,
                   total_mass: float | None = None, bounds: Bounds = Bounds(), run_weights: str = "sample",
                   reference: str | None = None, de_options: dict | None = None) -> CVResult:
    """Leave-one-run-out cross-validation of :func:`identify_lsq` (``method="lsq"``) or
    :func:`identify_de` (``"de"``, ``de_options`` passed on) over ``runs`` (a list of
    :class:`IdentificationData`; one run: ``blocks`` contiguous blocks of its window).  Per held-out
    run: the ZMP prediction RMSE of the model fitted on the others and of the reference set
    ``reference`` (a robot.toml set of the model; default ``table1`` when the model has it, else its
    first), and with ``prior`` that of the fit with the prior too.  Other arguments as the fits'."""
    if method not in ("lsq", "de"):
        raise ValueError(f"method = {method!r}: use 'lsq' or 'de'")
    t0 = time.perf_counter()
    runs = as_runs(runs)
    robot = robot or load_robot()
    model, p = _resolve(model, robot, zmp_mode, p_ref)
    sets = robot.parameter_sets(model)
    ref_name = reference or ("table1" if "table1" in sets else next(iter(sets)))
    if ref_name not in sets:
        raise ValueError(f"reference {ref_name!r}: model {model.name}'s parameter sets are {', '.join(sets)}")
    ref_label = "Table I" if ref_name == "table1" else f"robot.toml {model.name}.{ref_name}"
    prob = _problem_for(runs, zmp_mode, model, p)
    mass = float(np.sum(model.masses(p))) if total_mass is None else float(total_mass)
    theta_ref = _theta_ref(model, robot.model_params(model, ref_name), mass)
    t_all = _windowed_t(runs)
    if len(runs) > 1:
        kind = "leave-one-run-out"
        held = [(lab, "run", s) for lab, s in zip(prob.labels, prob.slices)]
    else:
        if not (isinstance(blocks, (int, np.integer)) and 2 <= blocks <= prob.k // 20):
            raise ValueError(f"blocks = {blocks!r}: one run is split into 2..{prob.k // 20} contiguous blocks "
                             f"(its window holds {prob.k} samples)")
        kind = f"contiguous blocks of one run ({blocks} blocks)"
        edges = np.linspace(0, prob.k, blocks + 1).round().astype(int)
        held = [(f"block {i + 1}/{blocks} of {prob.labels[0]} ({t_all[a]:.2f}..{t_all[b - 1]:.2f} s)", "block", slice(a, b))
                for i, (a, b) in enumerate(zip(edges[:-1], edges[1:]))]
    kw = dict(model=model, p_ref=p, zmp_mode=zmp_mode, fit=fit, total_mass=total_mass, bounds=bounds,
              robot=robot, run_weights=run_weights)
    res_ref = np.asarray(prob.residual(theta_ref)).ravel()
    folds = []
    for lab, k, s in held:
        mask = np.ones(prob.k)
        mask[s] = 0.0
        if method == "lsq":
            res = identify_lsq(runs, weights=mask, _problem=prob, **kw)
        else:
            res = identify_de(runs, weights=mask, **{**kw, **(de_options or {})})
        r = np.asarray(prob.residual(res.theta)).ravel()
        f = CVFold(lab, k, int(s.stop - s.start), float(np.sqrt(np.mean(r[s] ** 2)) * 1e3),
                   float(np.sqrt(np.mean(res_ref[s] ** 2)) * 1e3), res.rmse * 1e3, res.theta,
                   t=t_all[s], measured=prob.z[s],
                   predicted={})
        f.predicted = {f"identified ({method})": (prob.z[s] + r[s], f.rmse_identified_mm),
                       ref_label: (prob.z[s] + res_ref[s], f.rmse_reference_mm)}
        if prior is not None:
            pri = prior if prior.noise_mm is not None else replace(prior, noise_mm=res.rmse * 1e3)
            rp = identify_lsq(runs, weights=mask, _problem=prob, prior=pri, **kw)
            r2 = np.asarray(prob.residual(rp.theta)).ravel()
            f.rmse_prior_mm = float(np.sqrt(np.mean(r2[s] ** 2)) * 1e3)
            f.theta_prior = rp.theta
            f.predicted[f"with prior {prior.describe()}"] = (prob.z[s] + r2[s], f.rmse_prior_mm)
        folds.append(f)
    return CVResult("least squares" if method == "lsq" else "DE", kind, ref_label, folds, tuple(labels(model)),
                    prior.describe() if prior is not None else None, time.perf_counter() - t0)


def plot_cv(cv: CVResult, path, robot: Robot | None = None):
    """Measured vs predicted ZMP of each held-out run (or block), one panel each, with the sole's limits."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    robot = robot or load_robot()
    n = len(cv.folds)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.3 * n + 0.6), squeeze=False)
    for ax, f in zip(axes[:, 0], cv.folds):
        ax.plot(f.t, f.measured * 1e3, color="0.35", lw=1.2, label="measured (FSR)")
        for (lab, (z, e)), style in zip(f.predicted.items(), ["-", "--", ":"]):
            ax.plot(f.t, z * 1e3, style, lw=1.4, label=f"{lab}: RMSE {e:.1f} mm")
        for lim in robot.support:
            ax.axhline(lim * 1e3, color="m", ls=":", lw=1.0)
        ax.set_title(f"held out: {f.label}", fontsize=9)
        ax.set_ylabel("ZMP (mm)")
        ax.legend(fontsize=7, loc="lower right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"Cross-validation, {cv.kind}" + ("" if cv.kind == "leave-one-run-out" else ": NOT independent runs")
                 + "\nmeasured vs predicted ZMP of each held-out " + ("run" if cv.kind == "leave-one-run-out" else "block"),
                 fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    return path
