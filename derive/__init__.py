"""Symbolic model of a planar humanoid chain (the paper's FATIP) and its C code generation.

The model object the rest of the tool chain takes is :class:`derive.Model` (``Model.load("fatip3")``).

Typical use::

    from derive import ModelSpec, derive, casadi_functions, pack_params
    spec = ModelSpec(name="fatip3", n_links=3)
    sym = derive(spec)               # SymPy: H, C, G, ZMP, COM, joint torques
    fns = casadi_functions(sym)      # CasADi Functions; the parameters p are a runtime input
    p = pack_params(spec, {"g": 9.80665, "h": 0.04, "m": [0.505, 0.5, 3.9], "l": [0.167, 0.26, 0.264]})
    tau, u = fns["id"](q, qd, qdd, p)

The generated C and :attr:`Model.functions` use the recursive Newton-Euler form built straight from the
spec (``ne_functions(spec)``, :mod:`derive.newton_euler`); the SymPy Lagrangian above is the reference
it is tested against.  Regenerate the C code with ``python -m derive`` (``--check`` to verify it is up
to date).
"""
from .spec import ModelSpec, SpecError, load_specs
from .lagrange import SymbolicModel, derive
from .casadi_model import FUNCTION_IO, cached_derive, cached_functions, casadi_functions, interleave
from .params import ParamError, pack_params, unpack_params
from .model import DEFAULT_MODEL, Model, ModelError
from .ne_casadi import ne_functions
from .linearize import OperatingPoint, linearize, max_acceleration_point

__all__ = ["ModelSpec", "SpecError", "load_specs", "SymbolicModel", "derive", "FUNCTION_IO",
           "casadi_functions", "cached_derive", "cached_functions", "interleave", "ParamError", "pack_params", "unpack_params",
           "OperatingPoint", "linearize", "max_acceleration_point",
           "Model", "ModelError", "DEFAULT_MODEL", "ne_functions"]
