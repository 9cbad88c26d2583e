"""The checks of :class:`ocp.collocation.OCPConfig`'s fields (its ``__post_init__``): a ValueError
naming the field, the value and what is allowed; the Ipopt options (``OCPConfig.ipopt``) checked
against Ipopt itself, each bad one named."""
from __future__ import annotations

import math
import numbers
import os
import re

import numpy as np

from . import SOLVERS, coarse_intervals_problem
from .kl import VARIANTS
from .problem import MAX_DURATION_S

__all__ = ["check_ocp_config", "check_ipopt_options", "lifts_by_default"]

#: how CasADi's refusal of an option reads (the line of its message kept)
_REFUSALS = ("Unknown option", "No such", "type mismatch", "Illegal type", "Invalid option")
#: checked option sets (their repr), so that equal configurations are checked once
_CHECKED_IPOPT: set = set()


def lifts_by_default(model) -> bool:
    """Whether the OCP of ``model`` (a derive.Model) is lifted when ``OCPConfig.lifted`` is None (joint
    torques and ZMP as variables): for models with COM offsets or inertias, not for point masses."""
    return bool(model.spec.com_offset or model.spec.inertia)


def _number(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def _flag(cfg, name: str, none_ok: bool = False) -> None:
    v = getattr(cfg, name)
    if isinstance(v, (bool, np.bool_)) or (none_ok and v is None):
        return
    allowed = "True, False or None (None: " + ("the model's default)" if name == "lifted" else "default)") \
        if none_ok else "True or False"
    raise ValueError(f"{name} = {v!r}: need {allowed}, not a {type(v).__name__} (a string such as 'no' would "
                     f"switch it on)")


def check_ocp_config(cfg, env_compiled: str) -> None:
    """ValueError naming the first field of ``cfg`` (an OCPConfig) that is wrong."""
    if cfg.transcription not in ("trapezoidal", "hermite_simpson"):
        raise ValueError(f"transcription = {cfg.transcription!r}: use 'trapezoidal' or 'hermite_simpson'")
    if not (isinstance(cfg.n_intervals, int) and not isinstance(cfg.n_intervals, bool) and cfg.n_intervals >= 2):
        raise ValueError(f"n_intervals = {cfg.n_intervals!r}: need an integer >= 2")
    for name in ("free_time", "chair"):
        _flag(cfg, name)
    _flag(cfg, "lifted", none_ok=True)
    if not (_number(cfg.regularisation) and cfg.regularisation >= 0):         # written so that NaN fails
        raise ValueError("regularisation must be >= 0")
    if not cfg.regularisation < math.inf:
        raise ValueError(f"regularisation = {cfg.regularisation!r}: need a finite number >= 0")
    if not (_number(cfg.seat_clearance_m) and cfg.seat_clearance_m >= 0
            and _number(cfg.seat_clearance_after) and 0 <= cfg.seat_clearance_after <= 1):
        raise ValueError("seat_clearance_m must be >= 0 and seat_clearance_after in [0, 1]")
    if not cfg.seat_clearance_m < math.inf:
        raise ValueError(f"seat_clearance_m = {cfg.seat_clearance_m!r}: need a finite height [m]")
    if cfg.kl_variant not in VARIANTS:
        raise ValueError(f"kl_variant = {cfg.kl_variant!r}: choose one of {', '.join(VARIANTS)}")
    if cfg.solver not in SOLVERS:
        raise ValueError(f"solver = {cfg.solver!r}: use 'ipopt', 'fatrop', 'riccati' or 'auto' (riccati where the "
                         f"structure allows, else Ipopt)")
    if cfg.compiled not in ("no", "yes", "cached"):
        src = f" (from ${env_compiled})" if cfg.compiled == os.environ.get(env_compiled) else ""
        raise ValueError(f"compiled = {cfg.compiled!r}{src}: use 'no', 'yes' or 'cached'")
    if not (isinstance(cfg.workers, int) and not isinstance(cfg.workers, bool) and cfg.workers >= 0):
        raise ValueError(f"workers = {cfg.workers!r}: need an integer >= 0 (0: one per CPU core)")
    why = coarse_intervals_problem(cfg.coarse_intervals, cfg.n_intervals, cfg.solver, cfg.transcription)
    if why:
        raise ValueError(f"coarse_intervals = {cfg.coarse_intervals!r}: {why}")
    if not (_number(cfg.tol) and 0 < cfg.tol < 1):       # NaN fails
        raise ValueError(f"tol = {cfg.tol!r}: need Ipopt's tolerance, a number in (0, 1)")
    if not (isinstance(cfg.max_iter, int) and not isinstance(cfg.max_iter, bool) and cfg.max_iter >= 0):
        raise ValueError(f"max_iter = {cfg.max_iter!r}: need an integer >= 0 (0: only evaluate the start)")
    if not (isinstance(cfg.print_level, int) and not isinstance(cfg.print_level, bool) and 0 <= cfg.print_level <= 12):
        raise ValueError(f"print_level = {cfg.print_level!r}: need Ipopt's print level, an integer in [0, 12]")
    try:
        lo, hi = cfg.duration_bounds
    except (TypeError, ValueError):
        lo = hi = math.nan
    if not (_number(lo) and _number(hi) and 0 < lo < hi <= MAX_DURATION_S):
        raise ValueError(f"duration_bounds = {cfg.duration_bounds!r}: need 0 < lower < upper <= {MAX_DURATION_S:g} "
                         f"[s], finite (ocp.problem.MAX_DURATION_S)")
    if not (_number(cfg.friction) and 0 < cfg.friction < math.inf):
        raise ValueError(f"friction = {cfg.friction!r}: need a finite coefficient > 0")
    if not isinstance(cfg.ipopt, dict):
        raise ValueError(f"ipopt = {cfg.ipopt!r}: need a dict of options, e.g. {{'ipopt.max_iter': 50}}")
    bad_keys = [k for k in cfg.ipopt if not isinstance(k, str)]
    if bad_keys:
        raise ValueError(f"ipopt: option names must be strings, got {bad_keys!r}")


def check_ipopt_options(opts: dict) -> None:
    """``opts`` (``StandupOCP.solver_options``: the defaults and ``OCPConfig.ipopt`` over them) as
    CasADi's ``nlpsol("ipopt")`` takes them: Ipopt's own options spelled ``"ipopt.<name>"``
    (``"ipopt.max_iter"``), CasADi's options of the solver bare (``"print_time"``).  Tried on a
    one-variable NLP (a few ms, once per option set; StandupOCP does it before building when
    ``OCPConfig.ipopt`` is not empty); a ValueError names every option Ipopt or CasADi refuses (an
    unknown name, a value of the wrong type or one Ipopt does not take) and the spelling to use."""
    key = repr(sorted(opts.items(), key=lambda kv: kv[0]))
    if key in _CHECKED_IPOPT:
        return
    import casadi as ca
    from .threads import BUILD_LOCK
    x = ca.SX.sym("x")
    nlp = {"x": x, "f": x * x}
    base = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}

    def refusal(o: dict) -> str | None:
        try:
            with BUILD_LOCK:
                ca.nlpsol("check_options", "ipopt", nlp, {**base, **o})
        except RuntimeError as exc:      # CasADi's message, its source file prefixes dropped
            lines = [re.sub(r"^\S*\.(cpp|hpp):\d+:\s*", "", ln.strip()) for ln in str(exc).splitlines() if ln.strip()]
            return next((ln for ln in lines if any(w in ln for w in _REFUSALS)), lines[-1] if lines else "refused")
        return None

    if refusal(opts) is None:
        _CHECKED_IPOPT.add(key)
        return
    faults = []
    for name, value in opts.items():
        why = refusal({name: value})
        if why is None:
            continue
        if "type" in why:
            hint = f"a value of the wrong type ({type(value).__name__})"
        elif not name.startswith("ipopt."):
            hint = f"Ipopt's own options are spelled 'ipopt.{name}'" if refusal({f"ipopt.{name}": value}) is None \
                else "not an Ipopt option ('ipopt.<name>') nor a CasADi nlpsol option"
        elif "No such" in why:
            hint = "Ipopt has no such option"
        else:
            hint = "a value Ipopt does not take (Ipopt prints the allowed ones)"
        faults.append(f"{name!r} = {value!r}: {hint} ({why.rstrip('.:')})")
    if not faults:          # only their combination is refused
        faults.append(f"together: {refusal(opts)}")
    raise ValueError("ipopt options refused: " + "; ".join(faults) + ". Ipopt's options are spelled "
                     "'ipopt.<name>' (e.g. 'ipopt.max_iter': 50; https://coin-or.github.io/Ipopt/OPTIONS.html), "
                     "CasADi's nlpsol options bare (e.g. 'print_time': False)")
