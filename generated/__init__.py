"""The generated C code of every model in ``derive/models.toml``, and helpers to build and load it.

This folder is written by ``python -m derive`` (never by hand, except this file); ``python -m derive
--check`` fails when it differs from what the derivation produces now.

>>> import generated
>>> generated.sources("fatip3")          # the .c files to compile into firmware
>>> lib = generated.load("fatip3")       # compile with gcc -O2 and load through ctypes
>>> lib.inverse_dynamics(q, qd, qdd, p)  # -> (tau, u)
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import json
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["ROOT", "models", "manifest", "model_dir", "sources", "build_shared", "load", "CModel",
           "STRICT_CFLAGS", "BuildError"]

ROOT = Path(__file__).resolve().parent
#: The flags the tests build every generated file with.
STRICT_CFLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror")


class BuildError(RuntimeError):
    """The C compiler failed; the message carries its command line and output."""


def models(root: Path = ROOT) -> list[str]:
    """Names of the generated models under ``root``."""
    return sorted(p.parent.name for p in Path(root).glob("*/*.json"))


def model_dir(name: str, root: Path = ROOT) -> Path:
    """The folder of model ``name`` (``root`` lets you use code generated elsewhere)."""
    d = Path(root) / name
    if not (d / f"{name}.json").is_file():
        raise FileNotFoundError(f"no generated model {name!r} in {root} (have: {', '.join(models(root)) or 'none'}); "
                                "add it to derive/models.toml and run `python -m derive`")
    return d


def manifest(name: str, root: Path = ROOT) -> dict:
    """Parameter layout, function signatures and the hash of what produced the model's code."""
    return json.loads((model_dir(name, root) / f"{name}.json").read_text())


def sources(name: str, root: Path = ROOT) -> list[Path]:
    """The C files to compile for model ``name`` (public API and CasADi code)."""
    d = model_dir(name, root)
    return [d / f"{name}.c", d / f"{name}_casadi.c"]


def build_shared(name: str, out_dir: str | Path | None = None, cflags=("-O2",), cc: str = "gcc",
                 extra_sources=(), root: Path = ROOT) -> Path:
    """Compile the model (plus ``extra_sources``) into a shared library and return its path.

    The library's file name carries a hash of sources and flags, so a rebuild happens only when
    either changed.
    """
    srcs = [*sources(name, root), *map(Path, extra_sources)]
    flags = [*STRICT_CFLAGS, *cflags, "-fPIC", "-shared", f"-I{model_dir(name, root)}"]
    key = hashlib.sha256("\0".join([cc, *flags, *(s.read_text() for s in srcs)]).encode()).hexdigest()[:16]
    out_dir = Path(out_dir) if out_dir else Path(tempfile.gettempdir()) / "standup-build"
    out_dir.mkdir(parents=True, exist_ok=True)
    lib = out_dir / f"lib{name}-{key}.so"
    if lib.exists():
        return lib
    if shutil.which(cc) is None:
        raise BuildError(f"C compiler {cc!r} not found on PATH")
    tmp = lib.with_name(f"{lib.stem}.{os.getpid()}.tmp.so")      # concurrent builds never share a file
    cmd = [cc, *flags, *map(str, srcs), "-o", str(tmp), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"{' '.join(cmd)}\n{proc.stdout}{proc.stderr}")
    tmp.replace(lib)
    return lib


class CModel:
    """ctypes access to one compiled model's public C API, with numpy in and out."""

    def __init__(self, name: str, lib_path: str | Path, root: Path = ROOT):
        self.name = name
        self.manifest = manifest(name, root)
        self.lib = ctypes.CDLL(str(lib_path))
        self.nq = self.manifest["spec"]["n_links"]
        self.np = len(self.manifest["params"])
        dptr = ctypes.POINTER(ctypes.c_double)
        self._fns = {}
        for key, info in self.manifest["functions"].items():
            fn = getattr(self.lib, info["c_name"])
            fn.restype = ctypes.c_int
            fn.argtypes = [dptr] * (len(info["inputs"]) + len(info["outputs"]))
            self._fns[key] = (fn, info)
        self.lib[f"{name}_check_params"].argtypes = [dptr]
        self.lib[f"{name}_check_params"].restype = ctypes.c_int

    def call(self, key: str, *inputs) -> tuple[int, list[np.ndarray]]:
        """Call a generated function by its key (id, fd, zmp, com, terms, lin); returns (status, outputs)."""
        fn, info = self._fns[key]
        args = []
        if len(inputs) != len(info["inputs"]):
            raise ValueError(f"{info['c_name']} takes {len(info['inputs'])} inputs "
                             f"({', '.join(i for i, _ in info['inputs'])}), got {len(inputs)}")
        for (iname, size), value in zip(info["inputs"], inputs):
            arr = np.ascontiguousarray(value, dtype=float).reshape(-1)
            if arr.size != size:
                raise ValueError(f"{info['c_name']}: input {iname} needs {size} values, got {arr.size}")
            args.append(arr)
        outs = [np.zeros(size) for _, size in info["outputs"]]
        dptr = ctypes.POINTER(ctypes.c_double)
        status = fn(*[a.ctypes.data_as(dptr) for a in args + outs])
        return status, outs

    def check_params(self, p) -> int:
        arr = np.ascontiguousarray(p, dtype=float)
        return self.lib[f"{self.name}_check_params"](arr.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))


def load(name: str, cflags=("-O2",), out_dir=None, root: Path = ROOT) -> CModel:
    """Compile (if needed) and load the generated C of model ``name``."""
    return CModel(name, build_shared(name, out_dir=out_dir, cflags=cflags, root=root), root)
