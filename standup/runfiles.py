"""Reading a finished run folder back (``standup report``, ``simulate``, ``export``): every file and
field checked, so a truncated, empty or wrongly shaped file is refused naming the file and the field
(:class:`standup.pipeline.InputError`, exit 2) instead of failing deep inside a stage."""
from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import numpy as np

from hoap3.userfiles import read_user_text

from .pipeline import InputError

__all__ = ["run_dir", "load_results", "load_trajectory", "load_problem"]


def run_dir(path) -> Path:
    run = Path(path)
    if not run.exists():
        raise InputError(f"{run}: no such run folder")
    if not run.is_dir():
        raise InputError(f"{run}: not a run folder (a file, not a folder)")
    return run


def load_results(run: Path, required: bool = True) -> dict | None:
    """``run/results.json`` as a dict (None if absent and not ``required``)."""
    path = run / "results.json"
    if not path.exists():
        if required:
            raise InputError(f"{run} is not a run folder (no results.json)")
        return None
    text = read_user_text(path, "results file (JSON)", InputError, empty_ok=False)
    try:
        res = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}:{exc.lineno}: not valid JSON ({exc.msg}; truncated?)") from None
    if not isinstance(res, dict):
        raise InputError(f"{path}: expected a JSON object of results, got {type(res).__name__}")
    checks = res.get("checks", {})
    if not isinstance(checks, dict):
        raise InputError(f"{path}: \"checks\" must be an object of named checks, got {type(checks).__name__}")
    for name, check in checks.items():      # a check's verdict is a boolean: "false" or NaN must not pass
        if not (isinstance(check, dict) and isinstance(check.get("passed"), bool)):
            got = check.get("passed") if isinstance(check, dict) else check
            raise InputError(f"{path}: checks.{name}.passed must be true or false, got {got!r}")
    return res


def identification_fit(ident: dict, where="results.json") -> dict:
    """The identified fit in results.json's ``identification`` (``ls.as_dict()``: its ``method``, the
    parameters, the RMSE...): the key ``fit``, whatever the method; results of earlier versions stored
    it as ``least_squares``, also for ``--method de``.  {} if there is none.  A fit of the wrong
    kind (not an object; a parameter, RMSE or mass that is not a finite number) is an InputError
    naming ``where``'s field, not a silent "not identified"."""
    if ident is None or ident == {}:
        return {}
    if not isinstance(ident, dict):
        raise InputError(f"{where}: \"identification\" must be an object, got {type(ident).__name__}")
    key = "fit" if "fit" in ident else "least_squares" if "least_squares" in ident else None
    if key is None:
        return {}
    fit = ident[key]
    if not isinstance(fit, dict):
        raise InputError(f"{where}: identification.{key} must be an object (the fitted parameters, method, RMSE), "
                         f"got {type(fit).__name__} {fit!r:.60}")
    names = ident.get("names") or [k for k in fit if k[:1] in "lmcdI" and k[1:].isdigit()]
    for k in [*names, "rmse_mm", "total_mass_kg"]:
        if k in fit and not (isinstance(fit[k], (int, float)) and not isinstance(fit[k], bool)
                             and math.isfinite(fit[k])):
            raise InputError(f"{where}: identification.{key}.{k} = {fit[k]!r}: expected a finite number")
    return fit


def _vector(path, res, key, n, positive=False, increasing=False):
    v = res.get(key)
    if not (isinstance(v, list) and len(v) == n and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                        and math.isfinite(x) for x in v)):
        raise InputError(f"{path}: \"problem\" field {key!r} must be {n} finite numbers, got {v!r}")
    if positive and not all(x > 0 for x in v):
        raise InputError(f"{path}: \"problem\" field {key!r} = {v}: must be > 0")
    if increasing and not all(a < b for a, b in zip(v, v[1:])):
        raise InputError(f"{path}: \"problem\" field {key!r} = {v}: must increase")
    return np.array(v, dtype=float)


def run_model(run: Path, res: dict | None):
    """The :class:`derive.Model` a run folder was made with: its config.toml's [model] (name, root), else
    results.json "problem" "model", else the default model (runs made before models were named)."""
    from derive import DEFAULT_MODEL, Model, ModelError
    cfg_path = run / "config.toml"
    pr = (res or {}).get("problem")
    pr = pr if isinstance(pr, dict) else {}
    if cfg_path.is_file():
        from .config import ConfigError, config_model, load_config
        try:
            model = config_model(load_config(cfg_path), str(cfg_path))
        except ConfigError as exc:
            raise InputError(str(exc)) from None
    else:
        name = pr.get("model", DEFAULT_MODEL)
        try:
            model = Model.load(name)
        except ModelError as exc:
            raise InputError(f"{run / 'results.json'}: \"problem\" model {name!r}: {exc}") from None
    # the run's record must be of this model: a config.toml edited afterwards, or results of another
    # model, would deploy a plan on the wrong model's controller
    path = run / "results.json"
    recorded = (res or {}).get("model")
    if "model" in pr and pr["model"] != model.name:
        raise InputError(f"{path}: the plan was made for model {pr['model']!r}, but {cfg_path.name} names "
                         f"{model.name!r}: the run's files disagree")
    if isinstance(recorded, dict) and recorded.get("hash") not in (None, model.hash):
        raise InputError(f"{path}: the run was made with model {recorded.get('name')!r} of hash "
                         f"{str(recorded.get('hash'))[:16]}; {model.name!r} now has {model.hash[:16]} (regenerated or "
                         "edited since): re-run the plan")
    if isinstance(pr.get("params"), list) and len(pr["params"]) != model.n_params:
        raise InputError(f"{path}: \"problem\" params has {len(pr['params'])} values; model {model.name} takes "
                         f"{model.n_params} ({', '.join(model.param_names)})")
    return model


def load_problem(run: Path, res: dict, model=None) -> dict:
    """The fields of results.json "problem" that a re-play needs: params (the model's layout), u_max
    (one per joint, > 0), support (2, increasing), seat_off in [0, 1); and "model" (:func:`run_model`)."""
    from derive import ParamError
    model = run_model(run, res) if model is None else model
    path = run / "results.json"
    pr = res.get("problem")
    if not isinstance(pr, dict):
        raise InputError(f"{path}: no \"problem\" object (the run did not finish its OCP stage?)")
    if "model" in pr and pr["model"] != model.name:
        raise InputError(f"{path}: \"problem\" was solved for model {pr['model']!r}, the run's config.toml names "
                         f"{model.name!r}")
    out = {"model": model, "params": _vector(path, pr, "params", model.n_params),
           "u_max": _vector(path, pr, "u_max", model.n, positive=True),
           "support": _vector(path, pr, "support", 2, increasing=True)}
    so = pr.get("seat_off")
    if not (isinstance(so, (int, float)) and not isinstance(so, bool) and 0 <= so < 1):
        raise InputError(f"{path}: \"problem\" field 'seat_off' = {so!r}: must be a number in [0, 1)")
    out["seat_off"] = float(so)
    try:
        model.pack(model.unpack(out["params"]), where=f"{path}: \"problem\" field 'params' (model {model.name})")
    except ParamError as exc:
        raise InputError(str(exc)) from None
    return out


def load_trajectory(run: Path, res: dict | None, model=None):
    """The run's deployed OCP trajectory (results.json "deployed", else the only OCP one; a named plan
    that is missing, or several unnamed ones, are refused): its path,
    transcription and arrays t (K,), q, qd, qdd (K, N: the run's model, :func:`run_model`), zmp (K,), checked."""
    model = run_model(run, res) if model is None else model
    method = None
    if res is not None:
        dep = res.get("deployed")
        method = dep.get("method") if isinstance(dep, dict) else None
        if method is not None and not (isinstance(method, str) and method.replace("_", "").isalnum()):
            raise InputError(f"{run / 'results.json'}: \"deployed\" method {method!r} is not a trajectory name")
    if method:
        path = run / f"trajectory_{method}.npz"
        if not path.is_file():        # never fall back on another plan than the one deployed
            raise InputError(f"{run / 'results.json'} names the deployed plan {method!r}, but {path.name} "
                             f"is {'not a file' if path.exists() else 'missing'}")
    else:
        trajs = sorted(run.glob("trajectory_ocp_*.npz"))
        if not trajs:
            raise InputError(f"{run} holds no OCP trajectory (trajectory_ocp_*.npz); run `standup solve` first")
        if len(trajs) > 1:
            raise InputError(f"{run}: no deployed plan named in results.json and {len(trajs)} OCP trajectories "
                             f"({', '.join(p.name for p in trajs)}): which one is meant is not known")
        path = trajs[0]
    transcription = path.stem.replace("trajectory_ocp_", "").replace("chair_", "")
    if transcription not in ("trapezoidal", "hermite_simpson"):
        raise InputError(f"{path}: unknown transcription {transcription!r} in the file name")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: np.asarray(z[k], dtype=float) for k in ("t", "q", "qd", "qdd", "zmp") if k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{path}: not a readable .npz trajectory ({type(exc).__name__}: {exc}; truncated?)") from None
    missing = [k for k in ("t", "q", "qd", "qdd", "zmp") if k not in data]
    if missing:
        raise InputError(f"{path}: missing array(s) {', '.join(missing)}")
    t = data["t"]
    if t.ndim != 1 or t.size < 3:
        raise InputError(f"{path}: t must be a vector of >= 3 samples, got shape {t.shape}")
    if not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0) or not t[0] == 0.0:
        raise InputError(f"{path}: t must start at 0 s, be finite and increase")
    if transcription == "hermite_simpson" and t.size % 2 == 0:
        raise InputError(f"{path}: a Hermite-Simpson trajectory has an odd number of points, got {t.size}")
    for k in ("q", "qd", "qdd"):
        if data[k].shape != (t.size, model.n):
            raise InputError(f"{path}: {k} must have shape ({t.size}, {model.n}) like t (model {model.name}: "
                             f"{model.n} joints), got {data[k].shape}")
        bad = ~np.isfinite(data[k]).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"{path}: {k} is not finite at sample {i} (t = {t[i]:.3f} s)")
    if data["zmp"].shape != t.shape:
        raise InputError(f"{path}: zmp must have shape {t.shape} like t, got {data['zmp'].shape}")
    _check_ends(path, res, data, model)
    return path, transcription, data


#: [rad], [rad/s]: how far a stored plan may end from the run's standing posture and from rest (the OCP
#: meets both as bounds, to the solver's tolerance)
END_TOLERANCE = 1e-4


def _check_ends(path, res, data, model) -> None:
    """A plan that does not end standing at rest (a truncated or swapped file) is never deployed."""
    pr = (res or {}).get("problem")
    q_end = pr.get("q_end_deg") if isinstance(pr, dict) else None
    if isinstance(q_end, list) and len(q_end) == model.n:
        off = np.abs(data["q"][-1] - np.radians(np.asarray(q_end, dtype=float)))
        if not np.all(off <= END_TOLERANCE):
            j = int(np.argmax(off))
            raise InputError(f"{path}: the plan ends {np.degrees(off[j]):.3f} deg off the run's standing posture "
                             f"({model.link_names[j]}; results.json \"problem\" q_end_deg): truncated or not "
                             "this run's plan")
    if not np.all(np.abs(data["qd"][-1]) <= END_TOLERANCE):
        raise InputError(f"{path}: the plan does not end at rest (|q'| up to {np.abs(data['qd'][-1]).max():.3g} rad/s "
                         "at its last sample): truncated?")
